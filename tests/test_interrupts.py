"""Interrupted runs (issue 24 item 4): a Ctrl-C while ``companion run`` is still starting, and a
``kill -9`` of it, leave no traceback and no empty log file. Real processes; the Ctrl-C goes to the
whole process group, as a terminal sends it (the log writer child is in that group too)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.mavlink.ports import free_udp_port
from companion.recording.reader import open_log

REPO = Path(__file__).resolve().parents[1]


def _start(log_dir: Path, cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    # Nothing answers on the master port: the companion waits for an autopilot, as a user's does.
    argv = [sys.executable, "-m", "companion", "run", "--master", f"udpout:127.0.0.1:{free_udp_port()}",
            "--gcs", f"udpout:127.0.0.1:{free_udp_port()}", "--log-dir", str(log_dir)]
    return subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,  # its own group, to signal as a terminal does
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _logs_are_whole(log_dir: Path) -> list[str]:
    """Problems with the log files left in ``log_dir`` (an empty or unreadable ``.mcap``)."""
    problems = []
    for f in sorted(log_dir.glob("*.mcap")):
        if f.stat().st_size == 0:
            problems.append(f"{f.name} is empty")
            continue
        try:
            open_log(f)
        except Exception as exc:  # noqa: BLE001 - reported with its name
            problems.append(f"{f.name}: {exc}")
    return problems


@pytest.mark.parametrize("delay_s", [0.1, 0.2, 0.3, 0.45, 0.6, 0.9])
def test_ctrl_c_while_companion_run_starts_exits_130_without_a_traceback_or_an_empty_log(tmp_path, delay_s):
    log_dir = tmp_path / "logs"
    proc = _start(log_dir, tmp_path)
    time.sleep(delay_s)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    if "init_import_site" in err:
        pytest.skip("the Ctrl-C came while the interpreter itself was starting (before any code of ours)")
    assert "Traceback" not in err, err
    # 130 from us; CPython 3.11 sometimes ends a run whose Ctrl-C hit a nested code run (an import
    # inside C) by re-raising SIGINT on itself after we returned 130: a shell shows 130 for both.
    assert proc.returncode in (130, -signal.SIGINT), err
    assert "companion: interrupted" in err
    assert not log_dir.exists() or _logs_are_whole(log_dir) == []


def test_kill_9_of_companion_run_leaves_its_log_writer_quiet_and_the_log_readable(tmp_path):
    log_dir = tmp_path / "logs"
    proc = _start(log_dir, tmp_path)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not any(f.stat().st_size for f in log_dir.glob("*.mcap")):
        time.sleep(0.05)  # the writer has written the file's start: the companion is running
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)  # the companion alone; its writer sees the pipe close
    err = proc.stderr.read()  # to EOF: the writer shares the stderr and holds it until it has finished
    proc.wait(10)
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    logs = list(log_dir.glob("*.mcap"))
    assert len(logs) == 1 and _logs_are_whole(log_dir) == []
    assert open_log(logs[0]).complete  # the writer finished the file: summary and footer


def test_stopping_an_exec_launched_emulator_leaves_its_pipes_to_the_launchers_readers():
    # `companion bench missions` printed "Exception in thread ... ValueError: I/O operation on
    # closed file": stopping the child drained and closed its pipes under the launcher's own reader
    # threads (a race), which also lost the lines those threads had not read yet.
    from lab.launch import EmulatorProcess

    emulator = EmulatorProcess(port=free_udp_port(), speedup="max", launch="exec")
    emulator.wait_started(timeout_s=60)
    assert emulator.stop() is not None
    assert not emulator.proc.stdout.closed and not emulator.proc.stderr.closed  # only its readers touch them
    assert emulator.stdout.splitlines()[-1].startswith('{"time_s"')  # the readers got the last line
