"""A command's ``main(argv)`` run in a child forked from this process, behind the part of
:class:`subprocess.Popen`'s interface a launcher uses (``pid``, ``poll``, ``wait``, ``terminate``,
``kill``, ``send_signal``, text ``stdout``/``stderr`` pipes).

Why: a fresh ``python -m sitl`` spends ~2 s of CPU importing numpy, scipy, numba and pymavlink and
loading its compiled kernels before it simulates anything; a process that has already imported
them forks a child that starts in milliseconds. The child is a real process all the same (its own
memory, sockets, signals and exit status), running the same ``main`` from its argument list on.

The child starts as close to a fresh interpreter as a fork allows:
- its stdin is ``/dev/null`` and stdout/stderr are new pipes (unbuffered, as ``PYTHONUNBUFFERED``);
- every other file descriptor the parent had open is closed, so no socket, pipe or port of the
  parent is held open behind its back; the parent's objects are frozen out of the garbage collector
  first, so none of them later closes a descriptor number the child has reused;
- signal dispositions are Python's defaults; faulthandler is off;
- it ends as an interpreter does (non-daemon threads joined, its own ``atexit`` handlers run, none
  of the parent's, streams flushed), with ``main``'s return value, ``SystemExit`` code, 1 after an
  uncaught exception (traceback on stderr), or the signal for an uncaught ``KeyboardInterrupt``.

Not for start-up time or memory figures: the child inherits the parent's imports and pages. Linux
and other POSIX systems only (``os.fork``).
"""

from __future__ import annotations

import atexit
import faulthandler
import gc
import io
import os
import select
import signal
import subprocess
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import IO, Callable

AVAILABLE = hasattr(os, "fork")
"""Whether this platform can fork (no on Windows)."""


def _max_fd() -> int:
    try:
        return int(os.sysconf("SC_OPEN_MAX"))
    except (ValueError, OSError):
        return 4096


def _text_stream(fd: int, *, write: bool) -> io.TextIOWrapper:
    """The child's std stream on ``fd`` (writes unbuffered, as with ``PYTHONUNBUFFERED``)."""
    raw = io.FileIO(fd, "w" if write else "r", closefd=False)
    if write:
        return io.TextIOWrapper(raw, encoding="utf-8", errors="backslashreplace", write_through=True)
    return io.TextIOWrapper(io.BufferedReader(raw), encoding="utf-8")


def _exit_code(exc: SystemExit) -> int:
    code = exc.code
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


class ForkedProcess:
    """``main(argv)`` in a forked child (see the module docstring).

    Args:
        main: the command's entry point; called with ``argv`` (the arguments after the program).
        argv: its command-line arguments.
        program: ``sys.argv[0]`` in the child (argparse names the program from it when unset).
        cwd: the child's working directory (default: ours).
        in_child: called in the child before ``main`` (e.g. ``prctl(PR_SET_PDEATHSIG)``).
    """

    def __init__(self, main: Callable[[list[str]], int | None], argv: list[str], *, program: str,
                 cwd: str | Path | None = None, in_child: Callable[[], None] | None = None) -> None:
        if not AVAILABLE:
            raise OSError("this platform cannot fork")
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        try:
            pid = os.fork()
        except OSError:
            for fd in (out_r, out_w, err_r, err_w):
                os.close(fd)
            raise
        if pid == 0:  # pragma: no cover - runs in the child, which never returns from here
            self._child(main, list(argv), program, cwd, in_child, out_w, err_w)
        os.close(out_w)
        os.close(err_w)
        self.pid = pid
        self.args = [program, *argv]
        self.returncode: int | None = None
        self.stdout: IO[str] = open(out_r, encoding="utf-8")  # noqa: SIM115  (closed with the pipe)
        self.stderr: IO[str] = open(err_r, encoding="utf-8")  # noqa: SIM115
        try:
            self._pidfd: int | None = os.pidfd_open(pid)
        except (AttributeError, OSError):
            self._pidfd = None
        self._lock = threading.Lock()

    @staticmethod
    def _child(main, argv, program, cwd, in_child, out_w, err_w) -> None:  # pragma: no cover
        code = 1
        try:
            faulthandler.disable()
            gc.freeze()  # the parent's objects are never collected here (their descriptors close below)
            atexit._clear()  # the parent's exit handlers are not this process's
            devnull = os.open(os.devnull, os.O_RDONLY)
            os.dup2(devnull, 0)
            os.dup2(out_w, 1)
            os.dup2(err_w, 2)
            os.closerange(3, _max_fd())
            sys.stdin = _text_stream(0, write=False)
            sys.stdout = _text_stream(1, write=True)
            sys.stderr = _text_stream(2, write=True)
            sys.__stdin__, sys.__stdout__, sys.__stderr__ = sys.stdin, sys.stdout, sys.stderr
            for sig in (signal.SIGTERM, signal.SIGCHLD, signal.SIGALRM, signal.SIGHUP, signal.SIGQUIT,
                        signal.SIGUSR1, signal.SIGUSR2):
                signal.signal(sig, signal.SIG_DFL)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            signal.signal(signal.SIGPIPE, signal.SIG_IGN)  # as the interpreter sets it at start
            sys.argv = [program, *argv]
            if cwd is not None:
                os.chdir(cwd)
            if in_child is not None:
                in_child()
            try:
                result = main(argv)
                code = 0 if result is None else int(result) & 0xFF
            except SystemExit as exc:
                code = _exit_code(exc)
            except KeyboardInterrupt:
                code = -signal.SIGINT
            except BaseException:
                traceback.print_exc()
                code = 1
            threading._shutdown()  # as the interpreter does at exit: join non-daemon threads, ...
            atexit._run_exitfuncs()  # ... then run the exit handlers registered here
        except BaseException:
            try:
                traceback.print_exc()
            except BaseException:
                pass
        finally:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            except BaseException:
                pass
            if code == -signal.SIGINT:  # an uncaught Ctrl-C ends the process by the signal itself
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                os.kill(os.getpid(), signal.SIGINT)
            os._exit(code)

    # -- the Popen interface ---------------------------------------------------------------------------
    def poll(self) -> int | None:
        """The exit status (negative: killed by that signal), or None while the child runs."""
        with self._lock:
            if self.returncode is None:
                try:
                    pid, status = os.waitpid(self.pid, os.WNOHANG)
                except ChildProcessError:
                    pid, status = self.pid, 0  # reaped elsewhere (a SIGCHLD handler): nothing to know
                if pid == self.pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
                    if self._pidfd is not None:
                        os.close(self._pidfd)
                        self._pidfd = None
            return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the child to exit; :class:`subprocess.TimeoutExpired` after ``timeout`` seconds."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            pidfd = self._pidfd
            if pidfd is not None:
                try:
                    select.select([pidfd], [], [], 0.5 if left is None else min(left, 0.5))
                except (OSError, ValueError):
                    time.sleep(0.005)  # closed by a concurrent poll(): the loop finds the status
            else:
                time.sleep(0.005 if left is None else min(left, 0.005))
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)
