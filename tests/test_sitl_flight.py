"""The emulated vehicle flies: GUIDED, AUTO, MANUAL, depth hold, battery, failsafes. The emulator
runs in process (``sitl_local``): these are the autopilot's behaviours over MAVLink; the process and
its UDP link are tested in tests/test_sitl_link.py, test_sitl_mavproxy.py and test_sitl_mavsdk.py.

Positions come from LOCAL_POSITION_NED (metres from the EKF origin = home), headings from ATTITUDE.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_harness import angle_diff
from test_sitl_missions import upload

M = mavlink
POS_ONLY = 0b0000_1101_1111_1000   # ignore velocity, acceleration, yaw rate; use position + yaw
POS_ONLY_NO_YAW = 0b0000_1111_1111_1000
VEL_ONLY = 0b0000_1101_1100_0111


def _position(gcs, timeout_s=3.0):
    return gcs.recv("LOCAL_POSITION_NED", timeout_s)


def _fly_until(gcs, predicate, sim_s, speedup):
    """Read LOCAL_POSITION_NED until ``predicate(msg)`` or ``sim_s`` simulated seconds (bounded)."""
    first = _position(gcs)
    msg = first
    while msg is not None and (msg.time_boot_ms - first.time_boot_ms) / 1000.0 < sim_s:
        if predicate(msg):
            return msg
        msg = _position(gcs)
    return None


@pytest.mark.sitl_speedup(20)
def test_guided_position_target_is_reached_within_the_acceptance_radius(sitl_local):
    _, gcs = sitl_local
    assert gcs.arm().result == M.MAV_RESULT_ACCEPTED
    assert gcs.set_mode("GUIDED").result == M.MAV_RESULT_ACCEPTED
    target = (8.0, -4.0, 2.0)
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY_NO_YAW, *target,
                                               0, 0, 0, 0, 0, 0, 0, 0)

    def near(m):
        return math.dist((m.x, m.y, m.z), target) < 2.0  # WPNAV_RADIUS 200 cm

    assert _fly_until(gcs, near, 60.0, 20) is not None
    # and it settles there (position hold at the target)
    settled = _fly_until(gcs, lambda m: math.dist((m.x, m.y, m.z), target) < 0.5, 60.0, 20)
    assert settled is not None


@pytest.mark.sitl_speedup(20)
def test_guided_velocity_target_times_out_after_three_seconds(sitl_local):
    _, gcs = sitl_local
    gcs.arm()
    gcs.set_mode("GUIDED")
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, VEL_ONLY, 0, 0, 0,
                                               0.5, 0.0, 0.0, 0, 0, 0, 0, 0)
    first = _position(gcs)
    moving = _fly_until(gcs, lambda m: m.vx > 0.1, 3.0, 20)
    assert moving is not None
    # no further setpoints: 3 s after the last one the target velocity is zero and it stops
    stopped = _fly_until(gcs, lambda m: abs(m.vx) < 0.03 and m.time_boot_ms - first.time_boot_ms > 4000, 15.0, 20)
    assert stopped is not None and stopped.x > 0.1


@pytest.mark.sitl_speedup(20)
def test_auto_flies_the_mission_to_the_end_reporting_each_item(sitl_local):
    _, gcs = sitl_local
    home = gcs.recv("HOME_POSITION", 3) or (gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
                                           and gcs.recv("HOME_POSITION", 3))
    lat0, lon0 = home.latitude, home.longitude
    dlat = int(round(6.0 / 111_000 * 1e7))     # ~6 m north
    items = [
        dict(frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=M.MAV_CMD_NAV_WAYPOINT, param1=0, param2=0,
             param3=0, param4=math.nan, x=lat0 + dlat, y=lon0, z=-1.5),
        dict(frame=M.MAV_FRAME_MISSION, command=M.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=0.7, param3=-1,
             param4=0, x=0, y=0, z=0.0),
        dict(frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=M.MAV_CMD_NAV_WAYPOINT, param1=2, param2=1.0,
             param3=0, param4=math.nan, x=lat0 + dlat, y=lon0 + int(round(6.0 / 92_500 * 1e7)), z=-2.5),
        dict(frame=M.MAV_FRAME_MISSION, command=M.MAV_CMD_NAV_DELAY, param1=2, param2=-1, param3=-1, param4=-1,
             x=0, y=0, z=0.0),
        dict(frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=M.MAV_CMD_NAV_WAYPOINT, param1=0, param2=0,
             param3=0, param4=0, x=lat0, y=lon0, z=-1.0),
    ]
    assert upload(gcs, items)[0].type == M.MAV_MISSION_ACCEPTED
    assert gcs.arm().result == M.MAV_RESULT_ACCEPTED
    assert gcs.set_mode("AUTO").result == M.MAV_RESULT_ACCEPTED
    reached = []
    while len(reached) < len(items):
        msg = gcs.recv("MISSION_ITEM_REACHED", 10)
        assert msg is not None, f"stalled after {reached}"
        reached.append(msg.seq)
    assert reached == list(range(1, len(items) + 1))
    cur = gcs.recv("MISSION_CURRENT", 3, cond=lambda m: m.mission_state == M.MISSION_STATE_COMPLETE)
    assert cur is not None
    pos = _position(gcs)
    assert math.hypot(pos.x, pos.y) < 2.5 and abs(pos.z - 1.0) < 0.6


def test_manual_forward_thrust_moves_along_the_heading(sitl_local):
    _, gcs = sitl_local
    att = gcs.recv("ATTITUDE", 3)
    start = _position(gcs)
    gcs.arm()
    gcs.manual = (800, 0, 500, 0)   # forward, neutral throttle
    moved = _fly_until(gcs, lambda m: math.hypot(m.x - start.x, m.y - start.y) > 3.0, 30.0, 10)
    gcs.manual = None
    assert moved is not None
    course = math.atan2(moved.y - start.y, moved.x - start.x)
    assert abs(angle_diff(course, att.yaw)) < math.radians(15)


def test_manual_down_throttle_dives(sitl_local):
    _, gcs = sitl_local
    start = _position(gcs)
    gcs.arm()
    gcs.manual = (0, 0, 100, 0)     # z < 500: descend
    deeper = _fly_until(gcs, lambda m: m.z > start.z + 1.5, 20.0, 10)
    gcs.manual = None
    assert deeper is not None
    hud = gcs.recv("VFR_HUD", 2)
    assert hud.alt < -1.0   # depth is negative altitude


@pytest.mark.sitl_args("--current", "0.3,0.2", "--current-std", "0")
@pytest.mark.sitl_speedup(20)
def test_depth_hold_holds_under_a_current(sitl_local):
    _, gcs = sitl_local
    gcs.arm()
    assert gcs.set_mode("ALT_HOLD").result == M.MAV_RESULT_ACCEPTED
    # ArduSub takes a depth target in ALT_HOLD from SET_POSITION_TARGET_GLOBAL_INT (alt only).
    gcs.mav.set_position_target_global_int_send(0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b1111_1111_1011,
                                                0, 0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0)
    at_depth = _fly_until(gcs, lambda m: abs(m.z - 3.0) < 0.1, 30.0, 20)
    assert at_depth is not None
    depths, drift0 = [], (at_depth.x, at_depth.y)
    msg = at_depth
    while msg is not None and msg.time_boot_ms - at_depth.time_boot_ms < 30_000:
        depths.append(msg.z)
        msg = _position(gcs)
    assert max(abs(d - 3.0) for d in depths) < 0.2
    assert math.hypot(msg.x - drift0[0], msg.y - drift0[1]) > 3.0   # the current did push it


def test_battery_drains_under_thrust(sitl_local):
    _, gcs = sitl_local
    first = gcs.recv("BATTERY_STATUS", 3)
    gcs.arm()
    gcs.manual = (1000, 0, 500, 0)
    later = None
    for _ in range(60):
        later = gcs.recv("BATTERY_STATUS", 3)
        if later.current_consumed > first.current_consumed + 50:
            break
    gcs.manual = None
    assert later.current_consumed > first.current_consumed + 50
    assert later.voltages[0] < first.voltages[0] and later.current_battery > first.current_battery


def test_gcs_heartbeat_loss_disarms_with_ardusub_text(sitl_local):
    _, gcs = sitl_local
    gcs.arm()
    assert gcs.recv("HEARTBEAT", 3, cond=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None
    gcs.hb_interval_s = math.inf    # go silent
    text = gcs.recv("STATUSTEXT", 15, cond=lambda m: "heartbeat lost" in m.text)
    assert text is not None and text.text == "MYGCS: 255, heartbeat lost"
    assert gcs.recv("HEARTBEAT", 5, cond=lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None


def test_pilot_input_timeout_disarms(sitl_local):
    _, gcs = sitl_local
    gcs.arm()
    for _ in range(3):
        gcs.mav.manual_control_send(1, 300, 0, 500, 0, 0)
    rc = gcs.recv("RC_CHANNELS", 3, cond=lambda m: m.chan5_raw > 1500)
    assert rc is not None           # pilot input seen; now the joystick goes, GCS heartbeats go on
    text = gcs.recv("STATUSTEXT", 15, cond=lambda m: m.text == "Lost manual control")
    assert text is not None
    hb = gcs.recv("HEARTBEAT", 5, cond=lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None


def test_low_battery_warns_and_reports_critical(sitl_local):
    _, gcs = sitl_local
    assert gcs.set_param("BATT_LOW_VOLT", 20.0).param_value == 20.0
    text = gcs.recv("STATUSTEXT", 15, cond=lambda m: m.text.startswith("Battery 1 is low"))
    assert text is not None
    hb = gcs.recv("HEARTBEAT", 3, cond=lambda m: m.system_status == M.MAV_STATE_CRITICAL)
    assert hb is not None


def test_mission_file_places_home_at_the_start_and_reports_dangerous_passes():
    from companion.mission.spec import load_mission
    from companion.planning.geo import ned_to_geodetic
    from conftest import MISSIONS
    from sitl_harness import LocalGcs, LocalVehicle

    mission = MISSIONS / "complex-30.toml"
    spec = load_mission(mission)
    lat, lon, _ = ned_to_geodetic(*spec.start_ned(), 0.0, spec.origin)
    proc = LocalVehicle("--mission", str(mission))
    gcs = LocalGcs(proc, speedup=20)
    try:
        assert gcs.wait_heartbeat() is not None
        assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == M.MAV_RESULT_ACCEPTED
        home = gcs.recv("HOME_POSITION", 3)
        assert abs(home.latitude - lat * 1e7) <= 1 and abs(home.longitude - lon * 1e7) <= 1 and home.altitude == 0
        gcs.arm()
        gcs.manual = (1000, 0, 500, 0)  # full ahead, towards the goal, into the first obstacles
        text = gcs.recv("STATUSTEXT", 30, cond=lambda m: m.text.startswith("SIM: "))
        gcs.manual = None
        assert text is not None
    finally:
        gcs.close()
        summary = proc.stop()
    assert summary is not None and summary["dangerous_passes"] >= 1
    assert summary["min_clearance_m"] < 0.5 and summary["final_pose"]["north_m"] > spec.start_ned()[0]


def test_guided_global_int_target_is_reached(sitl_local):
    _, gcs = sitl_local
    gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    home = gcs.recv("HOME_POSITION", 3)
    gcs.arm()
    assert gcs.set_mode("GUIDED").result == M.MAV_RESULT_ACCEPTED
    lat = home.latitude - int(round(5.0 / 111_000 * 1e7))   # ~5 m south, 1.5 m deep
    gcs.mav.set_position_target_global_int_send(0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POS_ONLY_NO_YAW,
                                                lat, home.longitude, -1.5, 0, 0, 0, 0, 0, 0, 0, 0)
    reached = gcs.recv("GLOBAL_POSITION_INT", 10, cond=lambda m: abs(m.lat - lat) < 100 and abs(m.relative_alt + 1500) < 300)
    assert reached is not None
