"""The emulator's setpoint and pilot-input decoding (sitl.autopilot.setpoints): pure functions from
a MAVLink message to a plain record, as ArduSub reads SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET,
MANUAL_CONTROL and RC_CHANNELS_OVERRIDE."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from sitl.autopilot import setpoints as sp
from sitl.autopilot.state import Estimate

POSITION = 0b100111111000          # position + yaw (velocity, acceleration, yaw rate ignored)
VELOCITY = 0b100111000111          # velocity + yaw
POSVEL = 0b100111000000
ACCEL = 0b110000111111             # acceleration only: not followed
HERE = Estimate(north_m=10.0, east_m=-4.0, depth_m=3.0, yaw_rad=math.pi / 2)


def local(frame=M.MAV_FRAME_LOCAL_NED, mask=POSITION, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, yaw=0.0, rate=0.0):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0, yaw,
                                                           rate)


def test_a_local_position_target_is_taken_as_given_and_ignored_velocities_are_never_stored():
    t = sp.decode_local_ned(local(x=5.0, y=6.0, z=2.0, vx=99.0, yaw=0.3), HERE)
    assert t == sp.PositionTarget(kind="position", north_m=5.0, east_m=6.0, depth_m=2.0, yaw_rad=0.3)


def test_a_body_offset_target_is_rotated_by_the_heading_and_its_yaw_is_relative():
    t = sp.decode_local_ned(local(frame=M.MAV_FRAME_BODY_OFFSET_NED, x=2.0, z=0.5, yaw=0.1), HERE)
    assert (t.north_m, t.east_m, t.depth_m) == pytest.approx((10.0, -2.0, 3.5))  # facing east: ahead = east
    assert t.yaw_rad == pytest.approx(math.pi / 2 + 0.1)


def test_a_velocity_target_holds_the_current_position_as_its_position():
    t = sp.decode_local_ned(local(mask=VELOCITY, x=123.0, vx=0.5, vy=-0.2, vz=0.1), HERE)
    assert t.kind == "velocity" and (t.north_m, t.east_m, t.depth_m) == (10.0, -4.0, 3.0)
    assert (t.vn_m_s, t.ve_m_s, t.vd_m_s) == (0.5, -0.2, 0.1)


def test_position_and_velocity_together_are_a_posvel_target():
    assert sp.decode_local_ned(local(mask=POSVEL, x=1.0, vx=0.2), HERE).kind == "posvel"


@pytest.mark.parametrize("msg", [local(mask=ACCEL), local(frame=M.MAV_FRAME_GLOBAL_INT)])
def test_acceleration_targets_and_other_frames_are_not_followed(msg):
    assert sp.decode_local_ned(msg, HERE) is None


@pytest.mark.parametrize("msg", [local(x=math.nan), local(x=200_000.0), local(mask=VELOCITY, vx=60.0),
                                 local(yaw=math.inf)])
def test_malformed_local_targets_are_refused(msg):
    assert sp.decode_local_ned(msg, HERE) is sp.REFUSED


def _global(frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask=POSITION, lat=338103130, lon=-1183938670, alt=-2.0,
            vx=0.0):
    return M.MAVLink_set_position_target_global_int_message(0, 1, 1, frame, mask, lat, lon, alt, vx, 0, 0, 0, 0, 0,
                                                            0, 0)


def test_a_global_target_is_placed_by_the_given_frame_and_relative_altitude_counts_from_home():
    seen = []

    def to_ned(lat, lon, alt):
        seen.append((lat, lon, alt))
        return 7.0, 8.0, 0.0

    t = sp.decode_global_int(_global(alt=-2.0), to_ned=to_ned, home_alt_m=-0.5)
    assert seen == [pytest.approx((33.810313, -118.393867, 0.0))]
    assert (t.north_m, t.east_m, t.depth_m) == (7.0, 8.0, 2.5)
    absolute = sp.decode_global_int(_global(frame=M.MAV_FRAME_GLOBAL_INT, alt=-2.0), to_ned=to_ned, home_alt_m=-0.5)
    assert absolute.depth_m == 2.0


def test_a_global_target_outside_the_globe_is_refused():
    assert sp.decode_global_int(_global(lat=950_000_000), to_ned=lambda *a: (0, 0, 0), home_alt_m=0) is sp.REFUSED


def test_alt_hold_takes_only_the_altitude_of_a_global_target_as_a_depth():
    assert sp.decode_althold_depth(_global(alt=-2.5)) == 2.5
    assert sp.decode_althold_depth(_global(mask=POSITION | 0b100)) is None
    assert sp.decode_althold_depth(_global(alt=math.nan)) is sp.REFUSED


def _attitude(q, thrust=0.5, mask=0):
    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, 0, 0, 0, thrust)


def test_an_attitude_target_gives_euler_angles_and_its_thrust_unless_ignored():
    half = math.sqrt(0.5)
    t = sp.decode_attitude_target(_attitude([half, 0, 0, half], thrust=0.7))
    assert (t.roll_rad, t.pitch_rad, t.yaw_rad, t.thrust) == pytest.approx((0.0, 0.0, math.pi / 2, 0.7))
    assert sp.decode_attitude_target(_attitude([1, 0, 0, 0], mask=sp.THRUST_IGNORE)).thrust is None


@pytest.mark.parametrize("q, thrust", [([0, 0, 0, 0], 0.5), ([math.nan, 0, 0, 1], 0.5), ([1, 0, 0, 0], math.inf)])
def test_a_zero_or_non_finite_attitude_target_is_refused(q, thrust):
    assert sp.decode_attitude_target(_attitude(q, thrust)) is sp.REFUSED


def test_manual_control_maps_the_axes_to_rc_channels_with_the_joystick_gain():
    msg = M.MAVLink_manual_control_message(1, 1000, -500, 500, 0, 0)
    assert sp.manual_control_channels(msg, gain=0.5, thr_gain=1.0) == {0: 1500, 1: 1500, 2: 1500, 3: 1500,
                                                                       4: 1700, 5: 1400}
    full = M.MAVLink_manual_control_message(1, 1000, 0, 1000, 0, 0)
    assert sp.manual_control_channels(full, gain=1.0, thr_gain=4.0)[2] == 1900  # clamped to 1100..1900


def test_manual_control_pitch_and_roll_come_only_from_enabled_extensions():
    msg = M.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0, enabled_extensions=0b01, s=1000, t=1000)
    ch = sp.manual_control_channels(msg, gain=0.5, thr_gain=1.0)
    assert (ch[0], ch[1]) == (1700, 1500)


def test_rc_override_leaves_releases_and_sets_channels_as_mavlink_says():
    msg = M.MAVLink_rc_channels_override_message(1, 1, 65535, 0, 1600, 1500, 65535, 65535, 65535, 65535,
                                                 0, 65534, 1700, 65535, 0, 0, 0, 0, 0, 0)
    assert sp.rc_override_channels(msg) == {1: 1500, 2: 1600, 3: 1500, 9: 1500, 10: 1700}
