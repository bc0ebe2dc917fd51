"""Run a command line in this process: ``companion`` (:func:`companion.cli.main`) or
``companion-sitl`` (:func:`sitl.__main__.main`) with stdout and stderr captured, in a given folder.

A ``python -m companion`` child spends ~0.6 s of CPU importing before it parses a flag; in process
the test pays that once per worker. What the tests check (exit code, the stderr lines, stdout) is
what ``main`` returns and prints; argparse's ``SystemExit`` is its exit code, as the interpreter
would make it. A few tests per entry point still start the real process (the entry point itself,
a closed pipe, nothing printed at import or exit)."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
from pathlib import Path


def run_cli(*args: str, module: str = "companion", cwd: str | Path | None = None) -> subprocess.CompletedProcess:
    """``python -m MODULE ARGS`` run in process from ``cwd``; a CompletedProcess like subprocess.run's."""
    if module == "companion":
        from companion.cli import main
    elif module == "sitl":
        from sitl.__main__ import main
    else:
        raise ValueError(f"no in-process entry point for {module!r}")
    out, err = io.StringIO(), io.StringIO()
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}  # the emulator sets its own
    here = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(args))
            except SystemExit as exc:  # argparse (--help, usage errors); as the interpreter maps it
                if exc.code is None or isinstance(exc.code, int):
                    code = exc.code or 0
                else:
                    print(exc.code, file=err)
                    code = 1
    finally:
        os.chdir(here)
        for s, h in handlers.items():
            signal.signal(s, h)
    return subprocess.CompletedProcess([module, *args], int(code), out.getvalue(), err.getvalue())
