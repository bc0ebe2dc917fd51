"""The README's `make demo` / `make test` set-up (Makefile, tools/install.py), checked on a small
wheel made here and pip configuration files written here: no package index is reached."""

from __future__ import annotations

import base64
import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_SPEC = importlib.util.spec_from_file_location("tools_install", REPO / "tools" / "install.py")
install = importlib.util.module_from_spec(_SPEC)  # tools/ is no package: the Makefile runs it as a script
_SPEC.loader.exec_module(install)

_HAS_UV = install.find_uv(sys.executable) is not None


def _wheel(folder: Path) -> Path:
    """A one-module wheel ``uwc_probe`` 1.0 in ``folder``."""
    files = {"uwc_probe.py": b"ANSWER = 42\n",
             "uwc_probe-1.0.dist-info/METADATA": b"Metadata-Version: 2.1\nName: uwc-probe\nVersion: 1.0\n",
             "uwc_probe-1.0.dist-info/WHEEL": b"Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\nTag: py3-none-any\n"}
    record = "".join(f"{name},sha256={base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b'=').decode()},"
                     f"{len(data)}\n" for name, data in files.items()) + "uwc_probe-1.0.dist-info/RECORD,,\n"
    folder.mkdir()
    path = folder / "uwc_probe-1.0-py3-none-any.whl"
    with zipfile.ZipFile(path, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
        z.writestr("uwc_probe-1.0.dist-info/RECORD", record)
    return path


def _install(tmp_path: Path, config: str, **env: str) -> subprocess.CompletedProcess:
    """tools/install.py of uwc-probe into a new venv, pip's configuration being the system's files
    plus ``config`` (no PIP_* variables)."""
    _wheel(tmp_path / "wheels")
    (tmp_path / "pip.conf").write_text(config.format(wheels=tmp_path / "wheels"))
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("PIP_", "UV_"))}
    return subprocess.run([sys.executable, str(REPO / "tools" / "install.py"), str(tmp_path / "venv"), "uwc-probe"],
                          env={**clean, "PIP_CONFIG_FILE": str(tmp_path / "pip.conf"), **env},
                          capture_output=True, text=True, timeout=180)


def _probe(tmp_path: Path) -> str:
    return subprocess.run([str(tmp_path / "venv" / "bin" / "python"), "-c", "import uwc_probe; print(uwc_probe.ANSWER)"],
                          capture_output=True, text=True, timeout=60).stdout.strip()


@pytest.mark.skipif(not _HAS_UV, reason="uv is not installed beside this interpreter")
def test_uv_installs_from_the_folders_and_indexes_pip_s_configuration_names(tmp_path):
    proc = _install(tmp_path, "[global]\nno-index = true\nfind-links = {wheels}\n")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [f"set-up: uv installs uwc-probe into {tmp_path / 'venv'}"]
    assert _probe(tmp_path) == "42"


def test_pip_installs_when_asked_to_with_the_same_configuration(tmp_path):
    proc = _install(tmp_path, "[global]\nno-index = true\nfind-links = {wheels}\n", UW_INSTALLER="pip")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [f"set-up: pip installs uwc-probe into {tmp_path / 'venv'} (UW_INSTALLER=pip)"]
    assert _probe(tmp_path) == "42"


def test_a_pip_setting_uv_cannot_honour_leaves_the_install_to_pip_and_says_which():
    assert install.uv_options({"find-links": "/w", "prefer-binary": "true"}) == \
        "pip's setting prefer-binary=true has no faithful uv equivalent here"


def test_pip_s_indexes_folders_constraints_and_certificate_reach_uv():
    args, env = install.uv_options({"extra-index-url": "file:///a/simple file:///b/simple", "find-links": "/w",
                                    "constraint": "/c.txt", "cert": "/ca.crt", "disable-pip-version-check": "1"})
    pairs = list(zip(args[::2], args[1::2]))
    assert ("--extra-index-url", "file:///a/simple") in pairs and ("--extra-index-url", "file:///b/simple") in pairs
    assert ("--find-links", "/w") in pairs and ("--constraint", "/c.txt") in pairs
    assert ("--index-strategy", "unsafe-best-match") in pairs  # pip weighs every index, as uv then does
    assert env == {"SSL_CERT_FILE": "/ca.crt"}


def test_a_pip_variable_wins_over_pip_s_files(tmp_path):
    (tmp_path / "pip.conf").write_text("[global]\nfind-links = /from-file\ntimeout = 5\n")
    env = {**{k: v for k, v in os.environ.items() if not k.startswith("PIP_")},
           "PIP_CONFIG_FILE": str(tmp_path / "pip.conf"), "PIP_FIND_LINKS": "/from-variable"}
    out = subprocess.run([sys.executable, "-c", "import install, json; print(json.dumps(install.pip_settings(install.python_with_pip())))"],
                         cwd=REPO / "tools", env=env, capture_output=True, text=True, timeout=60).stdout
    settings = json.loads(out)
    assert settings["find-links"] == "/from-variable" and settings["timeout"] == "5"


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_an_interpreter_older_than_requires_python_is_refused_in_one_line_before_any_venv(tmp_path):
    shutil.copy(REPO / "Makefile", tmp_path)
    shutil.copytree(REPO / "tools", tmp_path / "tools")
    (tmp_path / "setup.py").touch()
    pyproject = (REPO / "pyproject.toml").read_text()
    assert 'requires-python = ">=3.11"' in pyproject
    (tmp_path / "pyproject.toml").write_text(pyproject.replace('requires-python = ">=3.11"', 'requires-python = ">=3.99"'))
    proc = subprocess.run(["make", "demo", f"PYTHON={sys.executable}"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode != 0
    version = "%d.%d" % sys.version_info[:2]
    assert f"make: {sys.executable} is Python {version}; uw-companion needs 3.99 or newer" in proc.stderr
    assert not (tmp_path / ".venv").exists()


def test_where_uv_cannot_be_installed_pip_does_the_install(tmp_path):
    base = getattr(sys, "_base_executable", sys.executable)
    if install.find_uv(base) is not None:
        pytest.skip("uv is installed beside the base interpreter")
    # no-index with a folder that holds no uv wheel: pip cannot fetch uv, so pip installs the probe
    _wheel(tmp_path / "wheels")
    (tmp_path / "pip.conf").write_text(f"[global]\nno-index = true\nfind-links = {tmp_path / 'wheels'}\n")
    proc = subprocess.run([base, str(REPO / "tools" / "install.py"), str(tmp_path / "venv"), "uwc-probe"],
                          env={**{k: v for k, v in os.environ.items() if not k.startswith(("PIP_", "UV_"))},
                               "PIP_CONFIG_FILE": str(tmp_path / "pip.conf"), "PATH": os.defpath},
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == (f"set-up: pip installs uwc-probe into {tmp_path / 'venv'} "
                                            "(uv could not be installed)")
    assert _probe(tmp_path) == "42"
