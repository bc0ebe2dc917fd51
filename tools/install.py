"""``python3 tools/install.py VENV ARGS...``: ``pip install ARGS`` into the virtual environment VENV
(made when missing), by uv where it can be had, else by pip. The Makefile's set-up.

uv installs in parallel and from its cache. It does not byte-compile what it installs: its
``--compile-bytecode`` compiled every module of every package (pymavlink's 44 MB of generated
dialects among them), ~20 s of CPU, more than the rest of ``make demo``'s set-up; the Makefile lets
Python write the bytecode of what the commands import instead (``UV_COMPILE_BYTECODE=1``, uv's own
variable, turns it back on). uv does not read pip's configuration files nor
its ``PIP_*`` variables; this script reads them through pip (``pip config list``) and hands uv the same
indexes, find-links folders, constraints, certificate and timeout, and lets uv pick across all
indexes as pip does (``--index-strategy unsafe-best-match``). A pip setting it cannot carry over
faithfully means pip installs instead, saying which setting. ``UW_INSTALLER=pip`` asks for pip.

uv is used when it is on PATH or importable by this interpreter or the venv's; otherwise pip puts it
into the venv, and if that fails too (no wheel for this platform, no network) pip does the install.

Written for any Python 3: it runs first, to refuse an interpreter older than requires-python in one line.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: pip settings that only change pip's own output or checks (or name the file pip read them from): nothing to carry over.
_IGNORED = {"disable-pip-version-check", "no-color", "progress-bar", "root-user-action", "no-input", "quiet",
            "verbose", "no-cache-dir", "cache-dir", "no-python-version-warning", "compile", "no-compile",
            "break-system-packages", "require-virtualenv", "log", "retries", "exists-action", "use-feature",
            "no-warn-script-location", "no-warn-conflicts", "config-file"}


def check_python() -> None:
    need = tuple(map(int, re.search(r'requires-python\D*(\d+)\.(\d+)', (REPO / "pyproject.toml").read_text()).groups()))
    if sys.version_info[:2] < need:
        sys.exit("make: %s is Python %d.%d; uw-companion needs %d.%d or newer: make PYTHON=python%d.%d ..."
                 % (sys.executable, *sys.version_info[:2], *need, *need))


def python_with_pip() -> str | None:
    """This interpreter if it has pip, else the one its venv was made from, if that has."""
    for python in (sys.executable, os.path.join(sys.base_prefix, "bin", "python3")):
        if subprocess.run([python, "-m", "pip", "--version"], capture_output=True).returncode == 0:
            return python
    return None


def pip_settings(python: str | None) -> dict[str, str]:
    """pip's effective settings (files and ``PIP_*`` variables) as ``python``'s pip reads them, name ->
    value: a variable wins over the files, an ``install`` section over ``global``."""
    out = subprocess.run([python, "-m", "pip", "config", "list"], capture_output=True, text=True) if python else None
    if out is None or out.returncode != 0:
        return {}
    rank = {"global": 0, "install": 1, ":env:": 2}
    found: dict[str, tuple[int, str]] = {}
    for line in out.stdout.splitlines():
        key, sep, value = line.partition("=")
        section, _, name = key.partition(".")
        if not sep or section not in rank:
            continue
        value = value.strip()
        if value[:1] in "'\"":
            value = value[1:-1]
        if name not in found or rank[section] >= found[name][0]:
            found[name] = (rank[section], value)
    return {name: value for name, (_, value) in found.items()}


def uv_options(settings: dict[str, str]) -> tuple[list[str], dict[str, str]] | str:
    """uv's command-line options and environment for pip's ``settings``, or the reason it has none."""
    args = ["--index-strategy", "unsafe-best-match"]  # pip takes the best match over all indexes
    env: dict[str, str] = {}
    lists = {"extra-index-url": "--extra-index-url", "find-links": "--find-links", "constraint": "--constraint",
             "trusted-host": "--allow-insecure-host", "only-binary": "--only-binary", "no-binary": "--no-binary"}
    for name, value in settings.items():
        if name in _IGNORED:
            continue
        if name in lists:
            for item in value.split():
                args += [lists[name], item]
        elif name == "index-url":
            args += ["--index-url", value]
        elif name == "no-index" and value.lower() in ("1", "true", "yes", "on"):
            args.append("--no-index")
        elif name == "pre" and value.lower() in ("1", "true", "yes", "on"):
            args += ["--prerelease", "allow"]
        elif name == "cert":
            env["SSL_CERT_FILE"] = value
        elif name in ("timeout", "default-timeout"):
            env["UV_HTTP_TIMEOUT"] = value
        elif name == "proxy":
            env["HTTPS_PROXY"] = env["HTTP_PROXY"] = value
        else:
            return f"pip's setting {name}={value} has no faithful uv equivalent here"
    return args, env


def find_uv(*pythons: str) -> list[str] | None:
    """The command that runs uv: on PATH, else a ``uv`` module one of ``pythons`` imports."""
    if shutil.which("uv"):
        return ["uv"]
    for python in pythons:
        if subprocess.run([python, "-m", "uv", "--version"], capture_output=True).returncode == 0:
            return [python, "-m", "uv"]
    return None


def main(argv: list[str]) -> int:
    check_python()
    if len(argv) < 2:
        sys.exit("usage: tools/install.py VENV PIP-INSTALL-ARGS...")
    venv, args = Path(argv[0]), argv[1:]
    python = str(venv / "bin" / "python")
    if not os.path.exists(python):
        subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    what = " ".join(args)
    reason = "UW_INSTALLER=pip" if os.environ.get("UW_INSTALLER") == "pip" else None
    uv = None
    if reason is None:
        pip = python_with_pip()
        options = uv_options(pip_settings(pip))
        if isinstance(options, str):
            reason = options
        else:
            uv = find_uv(sys.executable, python)
            if uv is None and pip:  # pip (>= 22.3, for --python) puts uv into the venv
                subprocess.run([pip, "-m", "pip", "--python", python, "install", "--quiet", "uv"], capture_output=True)
                uv = find_uv(python)
            reason = None if uv else "uv could not be installed"
    if uv is not None:
        uv_args, uv_env = options
        print(f"set-up: uv installs {what} into {venv}", flush=True)
        command = [*uv, "pip", "install", "--quiet", "--python", python, *uv_args, *args]
        return subprocess.run(command, env={**os.environ, **uv_env}).returncode
    print(f"set-up: pip installs {what} into {venv} ({reason})", flush=True)
    pip = python_with_pip()
    if pip and subprocess.run([pip, "-m", "pip", "--python", python, "--version"], capture_output=True).returncode == 0:
        run_pip = [pip, "-m", "pip", "--python", python]  # this pip, installing into the venv (pip >= 22.3)
    else:
        if subprocess.run([python, "-m", "pip", "--version"], capture_output=True).returncode != 0:
            subprocess.run([python, "-m", "ensurepip", "--default-pip"], check=True, capture_output=True)
        run_pip = [python, "-m", "pip"]
    # -qq: warnings about the configured indexes too; errors still show
    return subprocess.run([*run_pip, "install", "-qq", "--disable-pip-version-check", *args]).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
