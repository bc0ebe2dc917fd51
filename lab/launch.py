"""The one way to run the emulator as a child process (``python -m sitl``): the demo, the
benchmarks and the tests' harness all start it here and get its summary back as a record.

The child writes its final summary to a JSON file (``--summary FILE``) as well as to the last
stdout line; this reads the file, so nothing depends on what else was printed. Its stdout and
stderr are drained by two threads (no pipe ever fills up and stalls it) and kept as text.
On Linux the child gets SIGTERM when its parent dies (``PR_SET_PDEATHSIG``), so a parent
killed with SIGKILL (or a test runner hitting its timeout) leaves no emulator spinning on a port.
"""

from __future__ import annotations

import ctypes
import functools
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Callable

from companion.errors import CompanionError, ParameterError
from lab import forked
from lab.processes import stop_process

REPO = Path(__file__).resolve().parents[1]
_PR_SET_PDEATHSIG = 1

DEFAULT_LAUNCH = "exec"
"""How :class:`EmulatorProcess` starts the emulator when not told: ``"exec"``. The test suite sets
``"fork"`` in its own processes (``tests/conftest.py``), where some fifty starts would each spend
~2 s importing and loading what the test process has loaded already."""
LAUNCHES = ("exec", "fork")


@functools.cache
def _loaded_emulator_main() -> Callable[[list[str]], int]:
    """``sitl.__main__.main``, after importing the emulator and loading its compiled kernels here
    (once per process), so that every child forked from this process starts with them."""
    import sitl.__main__ as sitl_main
    from sitl.warm_up import warm_up

    warm_up()
    return sitl_main.main


def _fork_emulator(argv: list[str], cwd: str | Path | None) -> forked.ForkedProcess:
    """``python -m sitl ARGV`` as a child forked from this process."""
    return forked.ForkedProcess(_loaded_emulator_main(), argv, program=str(REPO / "sitl" / "__main__.py"),
                                cwd=cwd, in_child=die_with_parent_hook())


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def die_with_parent_hook() -> Callable[[], None] | None:
    """A ``preexec_fn`` for :class:`subprocess.Popen` that ties the child's life to ours (Linux)."""
    return _die_with_parent if sys.platform.startswith("linux") else None


def speedup_arg(value: float | str) -> str:
    """The ``--speedup`` spelling of a speed-up factor (``inf`` -> ``max``)."""
    if isinstance(value, str):
        return value
    return "max" if math.isinf(value) else f"{value:g}"


@dataclass(frozen=True)
class EmulatorSummary(Mapping):
    """The emulator's final summary (vehicle time; metres, Wh, degrees). Reads as the JSON
    mapping too (``summary["collisions"]``), with every key the emulator wrote."""

    time_s: float
    distance_m: float
    energy_wh: float
    collisions: int
    dangerous_passes: int
    min_clearance_m: float | None
    final_pose: Mapping[str, float]
    battery: Mapping[str, float]
    mode: str
    armed: bool
    data: Mapping[str, Any] = field(repr=False)
    """Everything the emulator wrote (also ``wall_s``, ``cpu_s``, ``messages_sent``, ...)."""

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> EmulatorSummary:
        return cls(time_s=data["time_s"], distance_m=data["distance_m"], energy_wh=data["energy_wh"],
                   collisions=data["collisions"], dangerous_passes=data["dangerous_passes"],
                   min_clearance_m=data.get("min_clearance_m"), final_pose=data["final_pose"],
                   battery=data["battery"], mode=data.get("mode", ""), armed=bool(data.get("armed", False)),
                   data=dict(data))

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.data)

    def __len__(self) -> int:
        return len(self.data)


class EmulatorProcess:
    """``python -m sitl --listen 127.0.0.1:PORT --speedup N [args]`` as a child process.

    Args:
        args: further ``companion-sitl`` flags (``--mission``, ``--seed``, ``--duration``, ...).
        port: UDP port to listen on (127.0.0.1).
        speedup: speed-up factor (``inf`` or ``"max"``: as fast as possible).
        cwd: working directory of the child (default: ours, so paths the user gave mean what they meant).
        launch: ``"exec"`` (a fresh interpreter, as a user starts it) or ``"fork"`` (a child forked
            from this process after it has loaded the emulator once: ~2 s of CPU less per start, see
            :mod:`lab.forked`; start-up and memory figures then mean nothing; exec where the
            platform cannot fork). Default :data:`DEFAULT_LAUNCH`.
    """

    def __init__(self, *args: str, port: int, speedup: float | str = 1.0, cwd: str | Path | None = None,
                 launch: str | None = None) -> None:
        launch = launch or DEFAULT_LAUNCH
        if launch not in LAUNCHES:
            raise ParameterError(f"launch must be one of {', '.join(LAUNCHES)}, got {launch!r}")
        self.port = port
        self._summary_dir = tempfile.TemporaryDirectory(prefix="sitl-summary-")
        self._summary_path = Path(self._summary_dir.name) / "summary.json"
        argv = ["--listen", f"127.0.0.1:{port}", "--speedup", speedup_arg(speedup), "--summary", str(self._summary_path),
                *args]
        self._lines: list[str] = []
        self._errors: list[str] = []
        self._started = threading.Event()
        self.started_at: float | None = None
        """``time.perf_counter()`` when the startup line arrived (the simulation loop starts then)."""
        try:
            if launch == "fork" and forked.AVAILABLE:
                self.proc = _fork_emulator(argv, cwd)
            else:
                env = dict(os.environ, PYTHONUNBUFFERED="1")
                env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
                self.proc = subprocess.Popen([sys.executable, "-m", "sitl", *argv], stdout=subprocess.PIPE,
                                             stderr=subprocess.PIPE, text=True, env=env,
                                             cwd=None if cwd is None else str(cwd), preexec_fn=die_with_parent_hook())
        except OSError as exc:
            self._summary_dir.cleanup()
            raise CompanionError(f"cannot start the emulator: {exc.strerror or exc}") from None
        self._pumps = [threading.Thread(target=self._pump, args=(self.proc.stdout, self._lines, False), daemon=True),
                       threading.Thread(target=self._pump, args=(self.proc.stderr, self._errors, True), daemon=True)]
        for t in self._pumps:
            t.start()
        self.summary: EmulatorSummary | None = None

    def _pump(self, stream: IO[str], sink: list[str], is_stderr: bool) -> None:
        for line in stream:
            if is_stderr and not self._started.is_set():
                self.started_at = time.perf_counter()
                self._started.set()
            sink.append(line.rstrip("\n"))
        self._started.set()  # exited before printing: nobody waits forever

    @property
    def stdout(self) -> str:
        return "\n".join(self._lines)

    @property
    def stderr(self) -> str:
        return "\n".join(self._errors)

    @property
    def errors(self) -> list[str]:
        """stderr lines so far."""
        return list(self._errors)

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def exit_reason(self) -> str | None:
        """None while running; else what ended it, for a user: exit status (the signal by name)
        and its last stderr line, e.g. "the emulator exited with status -9 (SIGKILL); its last
        stderr line: '...'"."""
        code = self.proc.poll()
        if code is None:
            return None
        for t in self._pumps:
            t.join(1.0)  # the pipes close with the process: take its last words first
        status = f"status {code}"
        if code < 0:
            try:
                status += f" ({signal.Signals(-code).name})"
            except ValueError:
                pass
        last = next((line.strip() for line in reversed(self._errors) if line.strip()), "")
        return f"the emulator exited with {status}" + (f"; its last stderr line: {last!r}" if last else
                                                       "; it printed nothing on stderr")

    def wait_started(self, timeout_s: float = 30.0) -> str | None:
        """The startup line (stderr), or None if the emulator exited or stayed silent."""
        self._started.wait(timeout_s)
        return self._errors[0] if self._errors and self.started_at is not None else None

    def wait(self, timeout_s: float | None = None) -> EmulatorSummary | None:
        """Wait for the emulator to exit by itself (``--duration``); its summary (None on failure)."""
        self.proc.wait(timeout_s)
        return self._finish()

    def stop(self, timeout_s: float = 10.0) -> EmulatorSummary | None:
        """SIGTERM (SIGKILL after ``timeout_s``), wait, and return the summary (None without one)."""
        stop_process(self.proc, timeout_s=timeout_s, drain=False)  # the pump threads read its pipes
        return self._finish()

    def _finish(self) -> EmulatorSummary | None:
        for t in self._pumps:
            t.join(2.0)
        if self.summary is None:
            try:
                self.summary = EmulatorSummary.from_json(json.loads(self._summary_path.read_text()))
            except (OSError, ValueError, KeyError):
                self.summary = None
            self._summary_dir.cleanup()
        return self.summary
