"""The companion against the real emulator process over loopback UDP (bounded, sped-up)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil
from cli_harness import run_cli
from mission_helpers import scene2_leg
from sitl_harness import REPO, SitlProcess, free_udp_port

from companion.runtime import MODES, Companion, CompanionConfig
from lab.testing.wait import first_match, request_until_answered, wait_until
from lab.processes import stop_process

M = mavutil.mavlink
MISSION = str(REPO / "missions" / "scene-2.toml")
SPEEDUP = 20.0


class Running:
    """A Companion in a background thread, with its log lines captured."""

    def __init__(self, config: CompanionConfig) -> None:
        self.lines: list[str] = []
        self.companion = Companion(config, log=self.lines.append)
        self.code: int | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        self.code = self.companion.run()

    def wait(self, timeout_s: float) -> int | None:
        self.thread.join(timeout_s)
        return self.code

    def wait_for(self, cond, timeout_s: float) -> bool:
        return wait_until(cond, timeout_s, poll_s=0.02)

    def stop(self) -> None:
        self.companion.stop()
        self.thread.join(10)


@pytest.fixture
def emulator(request):
    marker = request.node.get_closest_marker("sitl_args")
    proc = SitlProcess("--mission", MISSION, "--seed", "1", *(marker.args if marker else ()), speedup=SPEEDUP)
    yield proc
    if proc.proc.poll() is None:
        try:
            os.kill(proc.proc.pid, signal.SIGCONT)  # a test may have left it stopped
        except ProcessLookupError:
            pass
    proc.stop()


def _config(port: int, **kw) -> CompanionConfig:
    base = dict(master=f"udpout:127.0.0.1:{port}", gcs=(f"udpout:127.0.0.1:{free_udp_port()}",),
                setpoint_rate_hz=50.0, connect_timeout_s=20.0, mission_timeout_s=60.0)
    base.update(kw)
    return CompanionConfig(**base)


def _goal_distance(summary: dict, mission: str = MISSION) -> float:
    from companion.mission.spec import load_mission

    gn, ge = load_mission(mission).goal_ned()
    pose = summary["final_pose"]
    return math.hypot(pose["north_m"] - gn, pose["east_m"] - ge)


#: Emulator speed-up per executor. GUIDED streams setpoints on the wall clock: at 5x its 50 Hz make the
#: 10 Hz a vehicle gets in real time (at 20x the vehicle would see 2.5 Hz, sparser than any real
#: companion sends). ADRC runs on the vehicle's own 50 Hz ATTITUDE: 5x is 250 overrides a second of
#: wall clock, which the companion keeps up with on a loaded machine.
# adrc at 2x: the companion's overrides are the autopilot's pilot input, and the pilot-input
# failsafe (FS_PILOT_TIMEOUT 3 s of vehicle time) must not fire when a loaded test machine stalls
# the companion for a moment (0.6 s of wall clock at 5x, 1.5 s at 2x).
FLOWN_SPEEDUP = {"auto": SPEEDUP, "guided": 5.0, "adrc": 2.0}


@pytest.fixture(scope="module")
def through_the_door(tmp_path_factory) -> str:
    """scene-2's map with a shorter leg that still goes through the wall's door: from 5 m west of
    the wall to 4 m east of it (a 14 m waypoint line instead of 25 m; the vehicle seconds of a flight
    at 2x are the slowest part of this file)."""
    return scene2_leg(tmp_path_factory.mktemp("mission"), (12, 14), (12, 33), "door")


@pytest.fixture(scope="module", params=["auto", "guided", "adrc"])
def flown(request, through_the_door):
    """One mission flown per mode against a fresh emulator: (mode, Running, emulator summary)."""
    mission = through_the_door
    proc = SitlProcess("--mission", mission, "--seed", "1", speedup=FLOWN_SPEEDUP[request.param])
    try:
        run = Running(_config(proc.port, mission=mission, execute=request.param, once=True))
        code = run.wait(60)
    finally:
        summary = proc.stop()
    assert code == 0, run.lines[-5:]
    return request.param, run, summary


def test_mission_reaches_the_goal(flown, through_the_door):
    mode, run, summary = flown
    report = run.companion.reports[-1]
    assert report.success and report.mode == mode, report.reason
    assert _goal_distance(summary, through_the_door) < (2.0 if mode == "auto" else 1.5)
    if mode == "auto":
        assert any("uploaded and verified" in line for line in run.lines)
    elif mode == "guided":
        assert run.companion.setpoints_sent > 50
    else:
        assert run.companion.overrides_sent > 100 and run.companion.setpoints_sent == 0  # flown by overrides alone


def test_mission_is_flown_without_collision(flown):
    _, _, summary = flown
    assert summary["collisions"] == 0, summary


@pytest.mark.sitl_args("--no-position")
def test_no_position_estimate_refuses_auto_with_a_reason(emulator):
    run = Running(_config(emulator.port, mission=MISSION, execute="auto", once=True, position_timeout_s=1.0))
    assert run.wait(40) == 1
    assert "no position estimate" in run.companion.reports[-1].reason


@pytest.mark.sitl_args("--no-position")
def test_missing_ekf_origin_is_set_from_the_map_origin_and_logged(emulator):
    from companion.mission.spec import load_mission

    run = Running(_config(emulator.port, mission=MISSION, execute="guided", once=True, set_origin=True,
                          position_timeout_s=1.0))
    assert run.wait(40) == 1
    origin = load_mission(MISSION).origin
    assert run.companion.state.origin == pytest.approx((origin.lat_deg, origin.lon_deg, 0.0), abs=1e-7)
    assert any("SET_GPS_GLOBAL_ORIGIN" in line for line in run.lines)


class Gcs:
    """A pymavlink ground station connected to the companion's --gcs-listen port.

    A background thread heartbeats (the autopilot's GCS failsafe is 5 s of simulated time, 0.25 s
    wall at 20x) and drains the socket all the time, as a real GCS does: at 20x the telemetry
    would otherwise fill the socket buffer and the kernel would drop the very answers we wait for.
    """

    def __init__(self, port: int, sysid: int) -> None:
        import queue

        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=190)
        self._lock = threading.RLock()
        self._closed = threading.Event()
        self._queue: queue.Queue = queue.Queue()
        self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        last_hb = 0.0
        while not self._closed.is_set():
            if time.monotonic() - last_hb > 0.04:
                self.send(self.conn.mav.heartbeat_send, M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                last_hb = time.monotonic()
            m = self.conn.recv_match(blocking=True, timeout=0.02)
            if m is not None:
                self._queue.put(m)

    def send(self, fn, *args) -> None:
        with self._lock:
            fn(*args)

    def recv(self, mtype, timeout_s: float = 5.0, cond=lambda m: True):
        """The next queued message of type ``mtype`` satisfying ``cond`` (others are discarded)."""
        import queue

        def receive():
            try:
                return self._queue.get(timeout=0.05)
            except queue.Empty:
                return None

        return first_match(receive, timeout_s, lambda m: m.get_type() == mtype and cond(m))

    def request(self, fn, *args, answer: str, cond=lambda m: True):
        """Send a request (``fn(*args)``) and wait for its ``answer`` message, sending it again each
        second up to 5 times, as a ground station does; the answer, or None."""
        return request_until_answered(lambda: self.send(fn, *args), lambda t: self.recv(answer, t, cond))

    def close(self) -> None:
        self._closed.set()
        self._thread.join(2)
        self.conn.close()


def test_ground_stations_through_the_companion_see_fly_and_read_params(emulator):
    listen = free_udp_port()
    run = Running(_config(emulator.port, gcs_listen=(f"udpin:127.0.0.1:{listen}",)))
    a, b = Gcs(listen, 255), Gcs(listen, 254)
    try:
        for g in (a, b):
            hb = g.recv("HEARTBEAT", 10, lambda m: m.get_srcComponent() == 1)
            assert hb is not None and hb.type == M.MAV_TYPE_SUBMARINE and hb.get_srcSystem() == 1
        own = a.recv("HEARTBEAT", 5, lambda m: m.get_srcComponent() == 191)
        assert own.type == M.MAV_TYPE_ONBOARD_CONTROLLER and own.autopilot == M.MAV_AUTOPILOT_INVALID
        assert own.get_srcSystem() == 1
        assert a.recv("GLOBAL_POSITION_INT", 5) is not None and b.recv("ATTITUDE", 5) is not None
        # Single requests are sent again until answered, as a ground station does: under load a
        # datagram among 20x telemetry can be lost.
        ack = a.request(a.conn.mav.command_long_send, 1, 1, M.MAV_CMD_DO_SET_MODE, 0,
                        M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODES["ALT_HOLD"], 0, 0, 0, 0, 0,
                        answer="COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert b.recv("HEARTBEAT", 5, lambda m: m.get_srcComponent() == 1 and m.custom_mode == MODES["ALT_HOLD"])
        pv = b.request(b.conn.mav.param_request_read_send, 1, 1, b"WPNAV_SPEED", -1, answer="PARAM_VALUE",
                       cond=lambda m: m.param_id == "WPNAV_SPEED")
        assert pv is not None and pv.param_value == pytest.approx(100.0)
        # The companion asked for GLOBAL_POSITION_INT at 5 Hz (ArduSub's default stream is 3 Hz).
        # The rate is the median interval of the vehicle's own stamps: a datagram a loaded machine
        # drops (at 20x) doubles one interval instead of lowering the rate.
        stamps: list[int] = []
        a.recv("GLOBAL_POSITION_INT", 1.0, lambda m: stamps.append(m.time_boot_ms) and False)
        assert len(stamps) >= 5, stamps
        rate_hz = 1000.0 / float(np.median(np.diff(stamps)))
        assert rate_hz == pytest.approx(5.0, rel=0.15)
    finally:
        run.stop()
        a.close()
        b.close()


def test_user1_goal_from_a_gcs_is_planned_and_flown(emulator):
    from companion.mission.spec import load_mission
    from companion.planning.geo import ned_to_geodetic

    from companion.planning.geo import cell_to_ned

    spec = load_mission(MISSION)
    grid = spec.load_grid()
    # A free cell 2 m north of the start, and the raw obstacle cell nearest to the start.
    goal_cell = (spec.start[0] - round(2.0 / spec.cell_size_m), spec.start[1])
    assert grid.is_free(goal_cell)
    goal_n, goal_e = cell_to_ned(*goal_cell, grid.rows, spec.cell_size_m)
    lat, lon, _ = ned_to_geodetic(goal_n, goal_e, 0.0, spec.origin)
    occ = np.argwhere(grid.occupied)
    near = occ[np.argmin(np.hypot(*(occ - np.array(spec.start)).T))]
    blocked = ned_to_geodetic(*cell_to_ned(int(near[0]), int(near[1]), grid.rows, spec.cell_size_m), 0.0, spec.origin)
    listen = free_udp_port()
    run = Running(_config(emulator.port, mission=MISSION, execute="guided", gcs_listen=(f"udpin:127.0.0.1:{listen}",)))
    gcs = Gcs(listen, 255)
    try:
        # The startup mission runs first; abort it, then send a new goal.
        assert run.wait_for(lambda: run.companion.setpoints_sent > 5, 30)
        gcs.recv("HEARTBEAT", 5)
        gcs.send(gcs.conn.mav.command_long_send, 1, 191, M.MAV_CMD_USER_2, 0, 0, 0, 0, 0, 0, 0, 0)
        assert gcs.recv("COMMAND_ACK", 5, lambda m: m.command == M.MAV_CMD_USER_2).result == M.MAV_RESULT_ACCEPTED
        assert gcs.recv("HEARTBEAT", 10, lambda m: m.get_srcComponent() == 1 and m.custom_mode == MODES["POSHOLD"])
        assert run.wait_for(lambda: len(run.companion.reports) == 1, 10)
        assert not run.companion.reports[0].success
        gcs.send(gcs.conn.mav.command_long_send, 1, 191, M.MAV_CMD_USER_1, 0, 0, 0, 0, 0, blocked[0], blocked[1], 1.5)
        ack = gcs.recv("COMMAND_ACK", 5, lambda m: m.command == M.MAV_CMD_USER_1)
        assert ack is not None and ack.result == M.MAV_RESULT_DENIED
        gcs.send(gcs.conn.mav.command_long_send, 1, 191, M.MAV_CMD_USER_1, 0, 0, 0, 0, 0, lat, lon, 1.5)
        ack = gcs.recv("COMMAND_ACK", 5, lambda m: m.command == M.MAV_CMD_USER_1)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert run.wait_for(lambda: len(run.companion.reports) == 2, 40)
        report = run.companion.reports[1]
        assert report.success, report.reason
        st = run.companion.state
        assert math.hypot(st.north_m - goal_n, st.east_m - goal_e) < 1.0
        assert abs(st.depth_m - 1.5) < 0.5
    finally:
        run.stop()
        gcs.close()


@pytest.mark.parametrize("execute, speedup, counter", [("guided", SPEEDUP, "setpoints_sent"),
                                                      ("adrc", 5.0, "overrides_sent")])
def test_gcs_mode_change_stops_the_companion_at_once(execute, speedup, counter):
    proc = SitlProcess("--mission", MISSION, "--seed", "1", speedup=speedup)
    listen = free_udp_port()
    run = Running(_config(proc.port, mission=MISSION, execute=execute, gcs_listen=(f"udpin:127.0.0.1:{listen}",)))
    gcs = Gcs(listen, 255)
    sent = lambda: getattr(run.companion, counter)  # noqa: E731
    try:
        assert run.wait_for(lambda: sent() > 20, 30)
        gcs.recv("HEARTBEAT", 5)
        gcs.send(gcs.conn.mav.command_long_send, 1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                       MODES["ALT_HOLD"], 0, 0, 0, 0, 0)
        assert run.wait_for(lambda: len(run.companion.reports) == 1, 10)
        assert "took control" in run.companion.reports[0].reason
        stopped = sent()
        time.sleep(0.5)
        assert sent() == stopped
        assert gcs.recv("HEARTBEAT", 5, lambda m: m.get_srcComponent() == 1 and m.custom_mode == MODES["ALT_HOLD"])
        later = []
        gcs.recv("HEARTBEAT", 0.5, lambda m: m.get_srcComponent() == 1 and later.append(m.custom_mode) and False)
        assert later and set(later) == {MODES["ALT_HOLD"]}  # the companion did not take the mode back
    finally:
        run.stop()
        gcs.close()
        proc.stop()


def test_a_mode_request_for_another_system_does_not_stop_the_mission(emulator):
    """SET_MODE and DO_SET_MODE aimed at system 77 (which does not exist) leave the mission flying:
    the autopilot's HEARTBEAT, not someone's request, says who has control."""
    listen = free_udp_port()
    run = Running(_config(emulator.port, mission=MISSION, execute="guided", gcs_listen=(f"udpin:127.0.0.1:{listen}",)))
    gcs = Gcs(listen, 255)
    try:
        assert run.wait_for(lambda: run.companion.setpoints_sent > 20, 30)
        gcs.recv("HEARTBEAT", 5)
        gcs.send(gcs.conn.mav.set_mode_send, 77, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODES["ALT_HOLD"])
        gcs.send(gcs.conn.mav.command_long_send, 77, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                 MODES["ALT_HOLD"], 0, 0, 0, 0, 0)
        before = run.companion.setpoints_sent
        time.sleep(1.0)  # 20 s of vehicle time: about 20 autopilot heartbeats
        assert run.companion.reports == [], run.companion.reports[0].reason
        assert run.companion.setpoints_sent > before
    finally:
        run.stop()
        gcs.close()


@pytest.mark.parametrize("depth, why", [(5000.0, "depth limit"), (1e6, "depth limit"), (math.inf, "not a number"),
                                        (-math.inf, "not a number"), (49.9, "seabed"), (-3.0, "above the surface")])
def test_user1_goals_at_impossible_depths_are_denied_with_a_reason(depth, why):
    """A goal on the map but 5000 m deep, infinite, at the seabed (50 m) or above the surface is
    refused with MAV_RESULT_DENIED and a STATUSTEXT naming why (no autopilot needed)."""
    from companion.mission.spec import load_mission
    from companion.planning.geo import cell_to_ned, ned_to_geodetic

    spec = load_mission(MISSION)
    lat, lon, _ = ned_to_geodetic(*cell_to_ned(*spec.goal, spec.rows, spec.cell_size_m), 0.0, spec.origin)
    listen = free_udp_port()
    run = Running(_config(free_udp_port(), mission=MISSION, execute="guided", gcs=(),
                          gcs_listen=(f"udpin:127.0.0.1:{listen}",)))
    gcs = Gcs(listen, 255)
    try:
        assert gcs.recv("HEARTBEAT", 5, lambda m: m.get_srcComponent() == 191) is not None
        ack = gcs.request(gcs.conn.mav.command_long_send, 1, 191, M.MAV_CMD_USER_1, 0, 0, 0, 0, 0, lat, lon, depth,
                          answer="COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_USER_1)
        assert ack is not None and ack.result == M.MAV_RESULT_DENIED
        chunks: list = []  # a long STATUSTEXT comes in 50-byte chunks sharing one id
        gcs.recv("STATUSTEXT", 1.5, lambda m: chunks.append(m) and False)
        first = next(m for m in chunks if "USER_1 goal refused" in m.text)
        text = "".join(m.text for m in sorted((m for m in chunks if m.id == first.id), key=lambda m: m.chunk_seq))
        assert why in text, text
    finally:
        run.stop()
        gcs.close()


def test_an_operators_stop_survives_a_restart(emulator, tmp_path):
    """The GCS switches to POSHOLD during the startup mission; the companion that restarts (as
    systemd's Restart=on-failure would) does not fly the mission again, unless told --fly-again."""
    import dataclasses

    state = str(tmp_path / "companion-state.json")
    listen = free_udp_port()
    config = _config(emulator.port, mission=MISSION, execute="guided", gcs_listen=(f"udpin:127.0.0.1:{listen}",),
                     state_file=state)
    run = Running(config)
    gcs = Gcs(listen, 255)  # heartbeats throughout: the autopilot's GCS failsafe stays quiet
    try:
        assert run.wait_for(lambda: run.companion.setpoints_sent > 20, 30), run.lines[-5:]
        gcs.recv("HEARTBEAT", 5)
        gcs.send(gcs.conn.mav.command_long_send, 1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                 MODES["POSHOLD"], 0, 0, 0, 0, 0)
        assert run.wait_for(lambda: len(run.companion.reports) == 1, 10)
        assert os.path.exists(state), run.companion.reports[0].reason  # kept at once (a SIGKILL keeps it too)
        run.stop()
        again = Running(config)
        try:
            assert again.wait_for(lambda: again.companion.reports, 10)
            assert "an operator stopped it" in again.companion.reports[0].reason
            time.sleep(1.0)  # 20 s of vehicle time
            assert again.companion.setpoints_sent == 0 and again.companion.executor is None
        finally:
            again.stop()
        forced = Running(dataclasses.replace(config, fly_again=True))
        try:
            assert forced.wait_for(lambda: forced.companion.setpoints_sent > 5, 30), forced.lines[-5:]
            assert not os.path.exists(state)
        finally:
            forced.stop()
    finally:
        run.stop()
        gcs.close()


@pytest.fixture
def slow_emulator():
    """ADRC runs on the vehicle's 50 Hz telemetry: 5x keeps the companion's wall-clock load sane."""
    proc = SitlProcess("--mission", MISSION, "--seed", "1", speedup=5.0)
    yield proc
    proc.stop()


def test_adrc_applies_the_gcs_loss_action_when_the_ground_station_goes_quiet(slow_emulator):
    listen = free_udp_port()
    run = Running(_config(slow_emulator.port, mission=MISSION, execute="adrc", gcs_timeout_s=0.5,
                          gcs_loss_action="hold", gcs_listen=(f"udpin:127.0.0.1:{listen}",)))
    gcs = Gcs(listen, 255)
    try:
        assert run.wait_for(lambda: run.companion.overrides_sent > 50, 30)
        gcs.close()  # the operator's link drops; our overrides would hide that from the autopilot
        assert run.wait_for(lambda: len(run.companion.reports) == 1, 10)
        report = run.companion.reports[0]
        assert not report.success and "ground station 255 lost" in report.reason and "ALT_HOLD" in report.reason
        assert run.wait_for(lambda: run.companion.state.custom_mode == MODES["ALT_HOLD"], 5)
        sent = run.companion.overrides_sent
        time.sleep(0.5)
        assert run.companion.overrides_sent == sent
    finally:
        run.stop()


def test_adrc_overrides_stop_while_the_autopilot_is_silent_and_resume_after(slow_emulator):
    run = Running(_config(slow_emulator.port, mission=MISSION, execute="adrc", heartbeat_timeout_s=1.0))
    c = run.companion
    try:
        assert run.wait_for(lambda: c.overrides_sent > 50, 30)
        os.kill(slow_emulator.proc.pid, signal.SIGSTOP)
        assert run.wait_for(lambda: not c.monitor.alive, 5)
        stalled = c.overrides_sent
        time.sleep(0.5)
        assert c.overrides_sent == stalled
        # The emulator resumes where it was in vehicle time (sitl.pacing): the stall is not replayed
        # as a burst that would trip its pilot-input failsafe (3 s) before our overrides are back.
        os.kill(slow_emulator.proc.pid, signal.SIGCONT)
        assert run.wait_for(lambda: c.overrides_sent > stalled + 20, 10), run.lines[-4:]
        assert any("overrides resumed" in line for line in run.lines)
    finally:
        os.kill(slow_emulator.proc.pid, signal.SIGCONT)
        run.stop()


def test_autopilot_heartbeat_loss_stops_setpoints_and_recovery_resumes(emulator):
    gcs_port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
    run = Running(_config(emulator.port, mission=MISSION, execute="guided", heartbeat_timeout_s=1.0,
                          gcs=(f"udpout:127.0.0.1:{gcs_port}",)))
    c = run.companion
    texts: list[str] = []
    done = threading.Event()

    def read_texts() -> None:  # drain all the time, or the socket buffer fills and drops frames
        while not done.is_set():
            m = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=0.05)
            if m is not None and m.get_srcComponent() == 191:
                texts.append(m.text)

    reader = threading.Thread(target=read_texts, daemon=True)
    reader.start()
    try:
        assert run.wait_for(lambda: c.setpoints_sent > 5, 30)
        os.kill(emulator.proc.pid, signal.SIGSTOP)
        assert run.wait_for(lambda: not c.monitor.alive, 5)
        time.sleep(0.2)
        stalled = c.setpoints_sent
        time.sleep(0.6)
        assert c.setpoints_sent == stalled
        assert any("heartbeat lost" in line for line in run.lines)
        assert any("heartbeat lost" in t for t in texts), texts  # told the GCS as STATUSTEXT
        os.kill(emulator.proc.pid, signal.SIGCONT)
        assert run.wait_for(lambda: c.monitor.alive, 5)
        assert run.wait_for(lambda: c.setpoints_sent > stalled + 5, 5)
        assert any("resum" in line for line in run.lines)
    finally:
        done.set()
        reader.join(2)
        run.stop()
        gcs.close()


# -- the command line: bad input is one line and exit 2 (no emulator needed) -----------------------

def _cli(*args: str, timeout_s: float = 30.0, real: bool = False) -> subprocess.CompletedProcess:
    """``companion ARGS``: in process (``main``), or the real process with ``real=True``."""
    if not real:
        return run_cli(*args, cwd=REPO)
    return subprocess.run([sys.executable, "-m", "companion", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout_s)


@pytest.mark.parametrize("flags", [["--master", "udpout:nowhere"], ["--gcs", "tcp:localhost:99999"],
                                   ["--master", "/dev/no-such-tty:57600"], ["--gcs-listen", "bogus"]])
def test_bad_connection_strings_are_one_line_errors(flags):
    r = _cli("run", "--no-log", *flags)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("companion: error:"), r.stderr


def test_bad_mission_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('map = "nope.txt"\ncell_size_m = 1\n')
    r = _cli("run", "--no-log", "--mission", str(bad))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_unreachable_goal_is_refused_before_flying(tmp_path):
    (tmp_path / "m.txt").write_text("000\n111\n000\n")
    (tmp_path / "m.toml").write_text('map = "m.txt"\ncell_size_m = 1.0\ncruise_depth_m = 1.0\ncruise_speed_m_s = 0.5\n'
                                     '[origin]\nlat = 33.8\nlon = -118.4\n[start]\ncell = [2, 0]\n[goal]\ncell = [0, 2]\n'
                                     '[vehicle]\nradius_m = 0.2\n')
    r = _cli("run", "--no-log", "--mission", str(tmp_path / "m.toml"), "--master", f"udpout:127.0.0.1:{free_udp_port()}")
    assert r.returncode == 2 and "not reachable" in r.stderr


def test_overrides_under_the_vehicles_own_system_id_are_refused():
    r = _cli("run", "--no-log", "--execute", "adrc", "--override-sysid", "1", real=True)
    assert r.returncode == 2 and "--override-sysid 1 is the vehicle's system id" in r.stderr


def test_config_file_keys_and_flags_win(tmp_path):
    from companion.cli import build_parser
    from companion.commands.run import build_config

    cfg = tmp_path / "c.toml"
    cfg.write_text('master = "udpout:10.0.0.2:14551"\ngcs = "udpout:10.0.0.3:14550"\nexecute = "guided"\n'
                   'heartbeat-timeout = 2.5\nlog_dir = "logs"\n')
    args = build_parser().parse_args(["run", "--config", str(cfg), "--execute", "auto"])
    config, log_dir = build_config(args)
    assert config.master == "udpout:10.0.0.2:14551" and config.gcs == ("udpout:10.0.0.3:14550",)
    assert config.execute == "auto" and config.heartbeat_timeout_s == 2.5
    assert log_dir == str(tmp_path / "logs")
    cfg.write_text('mastr = "x"\n')
    r = _cli("run", "--config", str(cfg))
    assert r.returncode == 2 and "unknown key 'mastr'" in r.stderr


def test_adrc_settings_come_from_the_config_file_and_flags(tmp_path):
    from companion.cli import build_parser
    from companion.commands.run import build_config

    cfg = tmp_path / "c.toml"
    cfg.write_text('execute = "adrc"\ncontroller = "nladrc"\ngcs-loss-action = "surface"\noverride-sysid = 250\n'
                   'gcs_timeout = 2.5\n')
    args = build_parser().parse_args(["run", "--config", str(cfg), "--override-message", "manual_control",
                                      "--control-rate", "40"])
    config, _ = build_config(args)
    assert (config.execute, config.controller, config.gcs_loss_action) == ("adrc", "nladrc", "surface")
    assert (config.pilot_sysid, config.gcs_timeout_s, config.override_message, config.control_rate_hz) == \
        (250, 2.5, "manual_control", 40.0)
    args = build_parser().parse_args(["run", "--execute", "adrc", "--gcs-sysid", "200"])
    assert build_config(args)[0].pilot_sysid == 200  # one SYSID_MYGCS for commands and pilot input
    cfg.write_text('gcs-loss-action = "panic"\n')
    r = _cli("run", "--no-log", "--config", str(cfg))
    assert r.returncode == 2 and "--gcs-loss-action must be one of stop, hold, surface" in r.stderr


def test_mavproxy_and_a_script_share_the_companion(emulator, tmp_path):
    import shutil

    exe = shutil.which("mavproxy.py") or str(__import__("pathlib").Path(sys.executable).with_name("mavproxy.py"))
    if not os.path.exists(exe):
        pytest.skip("MAVProxy is not installed")
    listen, behind = free_udp_port(), free_udp_port()
    run = Running(_config(emulator.port, gcs_listen=(f"udpin:127.0.0.1:{listen}",)))
    proxy = subprocess.Popen([sys.executable, exe, f"--master=udpout:127.0.0.1:{listen}",
                              f"--out=udpout:127.0.0.1:{behind}", "--non-interactive", "--no-state",
                              "--streamrate=-1"], cwd=tmp_path, stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    script = mavutil.mavlink_connection(f"udpin:127.0.0.1:{behind}", source_system=253, source_component=190)
    direct = Gcs(listen, 254)
    try:
        hb = first_match(lambda: script.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2), 20,
                         lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 1)
        assert hb is not None and hb.type == M.MAV_TYPE_SUBMARINE  # vehicle -> companion -> MAVProxy -> script
        assert direct.recv("HEARTBEAT", 5, lambda m: m.get_srcComponent() == 1) is not None
        assert 255 in run.companion.router.gcs_sysids and 254 in run.companion.router.gcs_sysids
        # Asked again each second, as a ground station does: one request through two routers at 20x
        # on a loaded machine was once lost (a full socket buffer in MAVProxy or the script drops it).
        pv = request_until_answered(
            lambda: script.mav.param_request_read_send(1, 1, b"WPNAV_RADIUS", -1),
            lambda t: first_match(lambda: script.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2), t,
                                  lambda m: m.param_id == "WPNAV_RADIUS"), tries=10)
        assert pv is not None and pv.param_value == pytest.approx(200.0)
    finally:
        stop_process(proxy)
        script.close()
        direct.close()
        run.stop()


# -- plan checks (pure) ----------------------------------------------------------------------------

def _grid():
    import numpy as np

    from companion.planning.grid import make_grid

    occ = np.zeros((5, 5), dtype=bool)
    occ[1:4, 2] = True
    return make_grid(occ)


def test_path_through_an_obstacle_is_refused():
    from companion.errors import PlanningError
    from companion.runtime import check_path

    path = [(2, 0), (2, 1), (2, 2), (2, 3), (2, 4)]
    with pytest.raises(PlanningError, match="refusing the mission"):
        check_path(_grid(), path, (2, 0), (2, 4), [path[0], path[-1]])


def test_leg_cutting_across_an_obstacle_is_refused():
    from companion.errors import PlanningError
    from companion.runtime import check_path

    path = [(2, 1), (1, 1), (0, 1), (0, 2), (0, 3), (1, 3), (2, 3)]
    check_path(_grid(), path, (2, 1), (2, 3), path)  # the cell path itself is fine
    with pytest.raises(PlanningError, match="crosses an obstacle"):
        check_path(_grid(), path, (2, 1), (2, 3), [(2, 1), (2, 3)])

# The demo's summary and plot: tests/test_packaging.py (the installed demo, the same code, asserts
# them); the demo's default mission with --no-log: tests/test_fault_reports.py.
