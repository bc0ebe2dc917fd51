"""Issue 10, faults that must be reported in the autopilot's own terms: a dead autopilot process
(``companion demo``'s emulator child) and a mission ended by the autopilot (failsafe)."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time

from sitl_harness import REPO, free_udp_port


def _children(pid: int) -> list[int]:
    """Child process ids of ``pid`` (Linux /proc)."""
    out: list[int] = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/children") as f:
            out += [int(c) for c in f.read().split()]
    return out


def _lines(stream, sink: queue.Queue) -> None:
    for line in stream:
        sink.put(line)
    sink.put(None)


def test_demo_reports_an_emulator_killed_mid_mission_and_stops(tmp_path):
    demo = subprocess.Popen([sys.executable, "-m", "companion", "demo", "--speedup", "5", "--no-log",
                             "--out", str(tmp_path), "--gcs-listen", "none",
                             "--gcs", f"udpout:127.0.0.1:{free_udp_port()}"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(demo.stderr, err), daemon=True).start()
    seen: list[str] = []
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:  # until the vehicle flies the uploaded mission in AUTO
            line = err.get(timeout=deadline - time.monotonic())
            assert line is not None, "demo ended before flying:\n" + "".join(seen)
            seen.append(line)
            if "AUTO: heading for item" in line:
                break
        else:
            raise AssertionError("the mission never started:\n" + "".join(seen))
        (emulator,) = _children(demo.pid)
        os.kill(emulator, signal.SIGKILL)
        killed = time.monotonic()
        demo.wait(timeout=60)  # stderr stays with the reader thread; stdout is a few lines
        returned_s = time.monotonic() - killed
        out = demo.stdout.read()
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
    while (line := err.get(timeout=5)) is not None:
        seen.append(line)
    stderr = "".join(seen)
    assert demo.returncode == 1, stderr[-1500:]
    assert "mission failed: the emulator exited with status -9 (SIGKILL)" in stderr, stderr[-1500:]
    assert "its last stderr line: " in stderr
    assert "mission FAILED: the emulator exited with status -9 (SIGKILL)" in out
    assert "mission not finished" not in stderr + out
    assert returned_s < 20, f"demo took {returned_s:.1f} s to notice"  # hang guard, not a timing target


# -- reasons travel: the autopilot's words end the mission report (in process, lockstep) -----------------

def _auto_flight_losing_the_gcs(fs_gcs_enable: int):
    """An AUTO flight of simple-20 in lockstep with the emulator; a GCS (SYSID_MYGCS 255) beats
    once at the start and then falls silent, so the emulator's GCS failsafe acts as FS_GCS_ENABLE says."""
    from exec_harness import Lockstep, route_for

    from companion.executors.auto import AutoExecutor
    from companion.executors.base import ExecutorSettings
    from companion.mavlink.link import mavlink as M

    route, spec = route_for("missions/simple-20.toml", auto_items=True)
    ls = Lockstep("missions/simple-20.toml", params={"FS_GCS_ENABLE": fs_gcs_enable, "FS_GCS_TIMEOUT": 3.0})
    ls.origin = spec.origin
    ex = AutoExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                      settings=ExecutorSettings(mission_timeout_s=200.0))
    gcs = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)
    ls._from_vehicle(ls.emu.handle(ls.wire(gcs, (255, 190))))
    ls.start(ex)
    ls.run(120.0)
    return ex, ls


def test_a_failsafe_disarm_is_reported_in_the_autopilots_words():
    ex, ls = _auto_flight_losing_the_gcs(2)  # 2: disarm
    assert ex.outcome is not None and not ex.outcome.success
    assert ex.outcome.reason == "the vehicle disarmed during the mission: autopilot said 'GCS Failsafe'"
    assert not ls.state.armed


def test_a_failsafe_mode_change_is_a_failure_in_the_autopilots_words_not_a_gcs_takeover():
    from companion.executors.base import GCS_TOOK_CONTROL

    ex, ls = _auto_flight_losing_the_gcs(4)  # 4: SURFACE
    assert ex.outcome is not None and ex.outcome.reason != GCS_TOOK_CONTROL
    assert ex.outcome.reason == "the autopilot switched to SURFACE during the mission: autopilot said 'GCS Failsafe'"


def test_a_failsafe_reason_reaches_stderr_the_gcs_and_the_log(tmp_path):
    """Real emulator (FS_GCS_ENABLE 2: disarm) + the companion in process with a real MCAP log;
    the ground station beats until the mission flies, then falls silent but keeps listening."""
    from pymavlink import mavutil
    from sitl_harness import SitlProcess

    from companion.recording.reader import open_log
    from companion.recording.recorder import Recorder
    from companion.runtime import Companion, CompanionConfig

    M = mavutil.mavlink
    emulator = SitlProcess("--mission", str(REPO / "missions" / "scene-2.toml"), "--seed", "1", speedup=5.0)
    listen = free_udp_port()
    lines: list[str] = []
    recorder = Recorder(tmp_path, name="failsafe")
    companion = Companion(CompanionConfig(master=f"udpout:127.0.0.1:{emulator.port}", gcs=(),
                                          gcs_listen=(f"udpin:127.0.0.1:{listen}",),
                                          mission=str(REPO / "missions" / "scene-2.toml"), once=True,
                                          mission_timeout_s=120.0), log=lines.append, recorder=recorder)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listen}", source_system=255, source_component=190)
    texts: list = []
    done = threading.Event()

    def ground_station() -> None:
        last_hb = 0.0
        while not done.is_set():
            flying = any("AUTO: heading for item" in line for line in lines)
            if not flying and time.monotonic() - last_hb > 0.1:  # 0.5 s of vehicle time at 5x
                gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                last_hb = time.monotonic()
            m = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=0.02)
            if m is not None and m.get_srcComponent() == 191:
                texts.append(m)

    station = threading.Thread(target=ground_station, daemon=True)
    station.start()
    runner = threading.Thread(target=companion.run, daemon=True)
    runner.start()
    try:
        runner.join(120)
        assert not runner.is_alive(), lines[-5:]
        time.sleep(0.3)  # the last STATUSTEXT chunks in flight
    finally:
        done.set()
        companion.stop()
        runner.join(10)
        station.join(5)
        recorder.close()
        emulator.stop()
    want = "mission failed: the vehicle disarmed during the mission: autopilot said 'GCS Failsafe'"
    assert want in lines, lines[-5:]
    chunks: dict[int, list] = {}
    for m in texts:
        if m.id:
            chunks.setdefault(m.id, []).append(m)
    told = [m.text for m in texts if not m.id]
    told += ["".join(c.text for c in sorted(parts, key=lambda c: c.chunk_seq)) for parts in chunks.values()]
    assert "companion: " + want in told, told
    events = [msg.json()["message"] for msg in open_log(recorder.path).iter_messages(["/log"])]
    assert want in events


def test_a_long_statustext_goes_in_chunks_that_reassemble():
    from companion.mavlink.link import mavlink as M
    from companion.runtime import statustext_chunks

    (short,) = statustext_chunks(M.MAV_SEVERITY_INFO, "x" * 50, 7)
    assert short.id == 0 and short.text == "x" * 50
    text = "mission failed: the vehicle disarmed during the mission: autopilot said 'GCS Failsafe'"
    parts = statustext_chunks(M.MAV_SEVERITY_ERROR, text, 7)
    assert [p.chunk_seq for p in parts] == [0, 1] and {p.id for p in parts} == {7}
    assert "".join(p.text for p in parts) == text
    exact = statustext_chunks(M.MAV_SEVERITY_ERROR, "y" * 100, 8)
    assert [len(p.text) for p in exact] == [50, 50, 0]  # an empty last chunk ends a text of whole chunks
