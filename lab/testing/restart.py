"""Crash and restart between real processes on loopback (for tests and ``companion bench reliability``).

``companion run --mission M --execute auto --once --log-dir D`` flies against the emulator process;
mid-mission its whole process group (the companion and its log writer, as a power cut or the OOM
killer would) gets SIGKILL. Then ``companion log info`` reads the unfinished log, and the same
command is started again: it should find the vehicle armed in AUTO flying the planned mission,
attach without uploading, and follow it to the end.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from lab.errors import HarnessError
from lab.testing.link_cut import DEFAULT_MISSION
from lab.testing.wait import wait_until

#: Where ``python -m companion`` runs: the folder holding this ``companion`` package (a checkout or site-packages).
REPO = Path(__file__).resolve().parents[2]

COUNTERS = "/companion/link_counters"


@dataclass
class RestartResult:
    killed_log: Path | None = None
    info_code: int | None = None          # ``companion log info`` on the killed run's log
    info: dict = field(default_factory=dict)  # its --json output
    restart_code: int | None = None       # the second run's exit code (0: mission completed)
    restart_stderr: str = ""
    restart_sent: set[str] = field(default_factory=set)  # topics of frames the restarted companion sent
    summary: dict = field(default_factory=dict)  # the emulator's
    seconds: float = 0.0

    @property
    def attach_line(self) -> str:
        return next((ln for ln in self.restart_stderr.splitlines() if "attached to the vehicle" in ln), "")

    @property
    def uploaded_again(self) -> bool:
        return bool({"mavlink/1/191/MISSION_COUNT", "mavlink/1/191/MISSION_ITEM_INT"} & self.restart_sent)


def _pump(stream, sink: queue.Queue) -> None:
    for line in stream:
        sink.put(line)
    sink.put(None)


def _start(port: int, log_dir: Path, mission: str) -> tuple[subprocess.Popen, queue.Queue]:
    from companion.mavlink.ports import free_udp_port

    proc = subprocess.Popen([sys.executable, "-m", "companion", "run", "--master", f"udpout:127.0.0.1:{port}",
                             "--gcs", f"udpout:127.0.0.1:{free_udp_port()}", "--mission", mission,
                             "--execute", "auto", "--once", "--log-dir", str(log_dir)],
                            cwd=log_dir.parent, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own process group: the log writer is in it too
    err: queue.Queue = queue.Queue()
    threading.Thread(target=_pump, args=(proc.stderr, err), daemon=True).start()
    return proc, err


def _until(err: queue.Queue, seen: list[str], text: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            line = err.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            break
        if line is None:
            raise HarnessError("the companion ended early:\n" + "".join(seen))
        seen.append(line)
        if text in line:
            return
    raise HarnessError(f"no {text!r} in {timeout_s:g} s:\n" + "".join(seen))


def counters_on_disk(log_dir: Path) -> bool:
    """The running companion's log, as far as written, holds link counters with traffic in."""
    from companion.errors import LogFileError
    from companion.recording.reader import open_log

    try:
        log = open_log(next(log_dir.glob("*.mcap")))
        return any(m.json()["links"]["master"]["frames_in"] > 0 for m in log.iter_messages([COUNTERS]))
    except (StopIteration, LogFileError, KeyError, ValueError):
        return False


def _kill_group(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.wait(10)


def kill_and_restart(work_dir: str | Path, *, mission: str = DEFAULT_MISSION, speedup: float = 2.0,
                     kill_at: str = "AUTO: heading for item 2", seed: int = 1,
                     timeout_s: float = 120.0) -> RestartResult:
    """SIGKILL ``companion run`` (its process group) once its stderr shows ``kill_at`` and its log
    holds link counters, read the log back, restart the same command and let it end."""
    from companion.mavlink.ports import free_udp_port
    from companion.recording.reader import open_log
    from lab.launch import EmulatorProcess

    work = Path(work_dir)
    first, second = work / "killed", work / "restarted"
    out = RestartResult()
    t0 = time.monotonic()
    emulator = EmulatorProcess("--mission", mission, "--seed", str(seed), port=free_udp_port(), speedup=f"{speedup:g}")
    try:
        # The companion waits a fixed 20 s for a heartbeat once it has planned: on a loaded machine
        # an emulator still starting then (or one that could not bind its port) failed the run as
        # "no heartbeat". Its startup line says its socket is bound.
        if emulator.wait_started(timeout_s) is None:
            raise HarnessError(f"the emulator did not start: {emulator.exit_reason() or 'no startup line'}")
        proc, err = _start(emulator.port, first, mission)
        seen: list[str] = []
        try:
            _until(err, seen, kill_at, timeout_s)
            # Recorded while running: the point of periodic counters.
            if not wait_until(lambda: counters_on_disk(first), 30, poll_s=0.2):
                raise HarnessError("no link counters reached the log while the companion ran")
        finally:
            _kill_group(proc)  # the companion and its log writer, mid-mission
        out.killed_log = next(first.glob("*.mcap"))
        info = subprocess.run([sys.executable, "-m", "companion", "log", "info", str(out.killed_log), "--json"],
                              cwd=out.killed_log.parent, capture_output=True, text=True, timeout=60)
        out.info_code = info.returncode
        out.info = json.loads(info.stdout) if info.returncode == 0 else {"error": info.stderr.strip()}

        proc, err = _start(emulator.port, second, mission)
        again: list[str] = []
        try:
            out.restart_code = proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            pass
        finally:
            _kill_group(proc)
        while (line := err.get(timeout=10)) is not None:
            again.append(line)
        out.restart_stderr = "".join(again)
        logs = list(second.glob("*.mcap"))
        if logs:
            out.restart_sent = {m.topic for m in open_log(logs[0]).iter_messages(prefix="mavlink/1/191/")}
    finally:
        summary = emulator.stop()
        out.summary = dict(summary) if summary else {}
        out.seconds = time.monotonic() - t0
    return out
