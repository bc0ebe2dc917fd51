"""Headless MAVProxy drives the emulator: mode change, arm, ``wp load`` of a QGC WPL 110 file."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from lab.processes import stop_process
from test_sitl_missions import download

M = mavlink
WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t33.810313\t-118.393867\t0.000000\t1
1\t0\t3\t16\t0\t0\t0\t0\t33.810400\t-118.393867\t-1.500000\t1
2\t0\t3\t16\t0\t0\t0\t0\t33.810400\t-118.393800\t-2.000000\t1
3\t0\t3\t178\t1\t0.5\t-1\t0\t0\t0\t0\t1
"""


def _mavproxy() -> str | None:
    found = shutil.which("mavproxy.py")
    if found:
        return found
    local = Path(sys.executable).with_name("mavproxy.py")
    return str(local) if local.exists() else None


def _start_mavproxy(port: int, tmp_path: Path, stdout=subprocess.PIPE) -> subprocess.Popen:
    """Headless MAVProxy on ``port`` (skips the test when it is not installed)."""
    exe = _mavproxy()
    if exe is None:
        pytest.skip("mavproxy.py not found (pip install MAVProxy, in the 'test' extra)")
    return subprocess.Popen([sys.executable, exe, "--master", f"udpout:127.0.0.1:{port}", "--nowait",
                             "--state-basedir", str(tmp_path / "mavproxy")],
                            stdin=subprocess.PIPE, stdout=stdout, stderr=subprocess.STDOUT, text=True,
                            cwd=tmp_path)


@pytest.mark.sitl_speedup(5)
def test_mavproxy_sets_mode_arms_and_loads_a_mission(sitl, tmp_path):
    proc, observer = sitl
    wpl = tmp_path / "mission.txt"
    wpl.write_text(WPL)
    mp = _start_mavproxy(proc.port, tmp_path)
    try:
        def say(line: str) -> None:
            mp.stdin.write(line + "\n")
            mp.stdin.flush()

        # MAVProxy heartbeats at 1 Hz wall clock = 0.2 Hz simulated at 5x: faster, for the GCS failsafe.
        say("set heartbeat 10")
        hb = observer.recv("HEARTBEAT", 15)
        assert hb is not None
        # MAVProxy knows ArduSub's mode names only once it has seen the vehicle (on a loaded
        # machine that can take seconds): ask again until the mode changes, within a bound.
        seen, deadline = None, time.monotonic() + 30
        while seen is None and time.monotonic() < deadline:
            say("mode ALT_HOLD")
            seen = observer.wait_mode("ALT_HOLD", 3)
        assert seen is not None
        say("arm throttle")
        armed = observer.recv("HEARTBEAT", 15, cond=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert armed is not None and mavutil.mode_mapping_sub[armed.custom_mode] == "ALT_HOLD"
        say(f"wp load {wpl}")
        deadline = time.monotonic() + 20
        items = []
        while time.monotonic() < deadline:
            observer.recv("HEARTBEAT", 1.0)
            items = download(observer)
            if len(items) == 4:
                break
        assert len(items) == 4
        assert [(i.command, i.frame) for i in items[1:]] == [(16, 3), (16, 3), (178, 3)]
        assert items[1].x == 338104000 and items[2].y == -1183938000 and items[2].z == pytest.approx(-2.0)
    finally:
        stop_process(mp)


@pytest.mark.sitl_speedup(1)
def test_mavproxy_connects_without_a_fence_breach_and_gets_the_parameters_after_one_ftp_refusal(sitl, tmp_path):
    proc, _ = sitl
    mp = _start_mavproxy(proc.port, tmp_path)
    lines: list[str] = []
    try:
        t0 = time.monotonic()
        deadline = t0 + 60
        got = None
        while time.monotonic() < deadline:  # MAVProxy tries MAVFTP first, then PARAM_REQUEST_LIST
            line = mp.stdout.readline()
            if not line:
                break
            lines.append(line)
            if line.startswith("Received ") and "parameters" in line:
                got = time.monotonic() - t0
                break
        assert got is not None, "".join(lines[-30:])
        # ArduPilot's geofence health bit is set unless a fence is breached (we emulate none):
        # a cleared bit made MAVProxy say "fence breach" on every connect.
        assert not any("fence breach" in ln for ln in lines), "".join(lines)
        # The FTP refusal comes at once: no "FTP: request timed out" (twice, ~13 s, before the NAK).
        assert not any("timed out" in ln for ln in lines), "".join(lines)
    finally:
        stop_process(mp)


def test_mavproxy_sends_the_companion_a_goal_with_the_documented_long_user_1_form(tmp_path):
    """docs/user-guide.md and the README: `set target_component 191`, `long USER_1 0 0 0 0 LAT LON DEPTH`."""
    import os

    from companion.mavlink.ports import free_udp_port
    from lab.launch import EmulatorProcess

    vehicle, listen = free_udp_port(), free_udp_port()
    emulator = EmulatorProcess("--mission", "scene-2", port=vehicle, speedup=5.0)
    companion = subprocess.Popen([sys.executable, "-m", "companion", "run", "--master", f"udpout:127.0.0.1:{vehicle}",
                                  "--gcs", f"udpout:127.0.0.1:{free_udp_port()}", "--gcs-listen",
                                  f"udpin:127.0.0.1:{listen}", "--mission", "scene-2", "--no-log"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                 env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    mp = None
    try:
        deadline = time.monotonic() + 120
        line = ""
        while time.monotonic() < deadline and "mission complete" not in line:  # USER_1 waits for it
            line = companion.stderr.readline()
            assert line, "the companion ended early"
        mp = _start_mavproxy(listen, tmp_path, stdout=(tmp_path / "mavproxy.txt").open("w"))
        mp.stdin.write("set target_component 191\nlong USER_1 0 0 0 0 33.8103693 -118.3938535 2.0\n")
        mp.stdin.flush()
        said = ""
        while time.monotonic() < deadline and "USER_1 goal" not in said:
            said = companion.stderr.readline()
        assert "USER_1 goal 33.81036" in said and "depth 2 m" in said, said
        acked = time.monotonic() + 10
        while time.monotonic() < acked and "COMMAND_ACK: USER_1" not in (tmp_path / "mavproxy.txt").read_text():
            time.sleep(0.1)  # MAVProxy prints the ACK as it reads it
    finally:
        for proc in (mp, companion):
            if proc is not None:
                stop_process(proc)
        emulator.stop()
    assert "COMMAND_ACK: USER_1: ACCEPTED" in (tmp_path / "mavproxy.txt").read_text()
