"""Issue 10, crash and restart: ``companion run`` SIGKILLed mid-mission (with its log writer, as a
power cut or the OOM killer would) leaves a log that reads back, with the link counters recorded
while it ran; the same command started again attaches to the vehicle, which flew on in AUTO, and
follows the mission to the end without uploading it again. Real processes on loopback."""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from sitl_harness import REPO, SitlProcess, free_udp_port

MISSION = str(REPO / "missions" / "scene-2.toml")


def _lines(stream, sink: queue.Queue) -> None:
    for line in stream:
        sink.put(line)
    sink.put(None)


def _companion(port: int, log_dir: Path) -> tuple[subprocess.Popen, queue.Queue]:
    proc = subprocess.Popen([sys.executable, "-m", "companion", "run", "--master", f"udpout:127.0.0.1:{port}",
                             "--gcs", f"udpout:127.0.0.1:{free_udp_port()}", "--mission", MISSION,
                             "--execute", "auto", "--once", "--log-dir", str(log_dir)],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own process group: the log writer is in it too
    err: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc.stderr, err), daemon=True).start()
    return proc, err


def _until(err: queue.Queue, seen: list[str], text: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            line = err.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            break
        assert line is not None, "the companion ended early:\n" + "".join(seen)
        seen.append(line)
        if text in line:
            return
    raise AssertionError(f"no {text!r} in time:\n" + "".join(seen))


def _counters_on_disk(log_dir: Path) -> bool:
    """The running companion's log, as far as written, holds link counters with traffic in."""
    from companion.errors import LogFileError
    from companion.recording.reader import open_log

    try:
        log = open_log(next(log_dir.glob("*.mcap")))
        return any(m.json()["links"]["master"]["frames_in"] > 0 for m in log.iter_messages(["/companion/link_counters"]))
    except (StopIteration, LogFileError):
        return False


def _until_on_disk(log_dir: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not _counters_on_disk(log_dir):
        assert time.monotonic() < deadline, "no link counters reached the log while the companion ran"
        time.sleep(0.2)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "companion", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=60)


def test_a_sigkilled_companions_log_reads_back_and_a_restart_attaches_without_reuploading(tmp_path):
    from companion.recording.reader import open_log

    emulator = SitlProcess("--mission", MISSION, "--seed", "1", speedup=2.0)
    first, second = tmp_path / "first", tmp_path / "second"
    try:
        proc, err = _companion(emulator.port, first)
        seen: list[str] = []
        try:
            _until(err, seen, "AUTO: heading for item 2", 120)
            _until_on_disk(first, 30)
        finally:
            os.killpg(proc.pid, signal.SIGKILL)  # the companion and its log writer, mid-mission
            proc.wait(10)
        (killed_log,) = first.glob("*.mcap")

        # The truncated log reads back: no footer, but the frames and the periodic link counters are in.
        info = _cli("log", "info", str(killed_log), "--json")
        assert info.returncode == 0, info.stderr
        summary = json.loads(info.stdout)
        assert summary["complete"] is False and summary["messages"] > 100
        assert summary["mission"]["waypoints"] >= 2
        assert summary["links"]["links"]["master"]["frames_in"] > 0  # recorded while it ran: no shutdown record
        assert _cli("log", "info", str(killed_log)).returncode == 0

        # The same command again: the vehicle is armed in AUTO flying our mission.
        proc, err = _companion(emulator.port, second)
        again: list[str] = []
        try:
            _until(err, again, "attached to the vehicle", 60)
            code = proc.wait(120)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)
        while (line := err.get(timeout=10)) is not None:
            again.append(line)
        text = "".join(again)
        assert code == 0, text[-2000:]
        assert "armed in AUTO, its mission of 7 items is the planned one, at item " in text, text
        assert "(complete)" not in text  # attached mid-mission (the vehicle had items left to fly)
        assert "uploaded and verified" not in text and "mission complete: goal reached (auto)" in text
        log = open_log(next(second.glob("*.mcap")))
        sent = {m.topic for m in log.iter_messages(prefix="mavlink/1/191/")}
        assert "mavlink/1/191/MISSION_REQUEST_LIST" in sent  # downloaded ...
        assert not {"mavlink/1/191/MISSION_COUNT", "mavlink/1/191/MISSION_ITEM_INT"} & sent  # ... never uploaded
    finally:
        summary = emulator.stop()
    assert summary is not None and summary["collisions"] == 0
