"""Pure autopilot pieces of the emulator: mixer, mission sequencer and item checks, stream
scheduling, controllers, failsafes, arming and mode rules (no sockets, no processes)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.planning.geo import GeoOrigin
from sitl.autopilot import modes
from sitl.autopilot.autopilot import Autopilot, BatteryReading, Estimate
from sitl.autopilot.controllers import DepthController, Pid, PidGains
from sitl.autopilot.failsafe import DISARM, Failsafes
from sitl.autopilot.interface import MavlinkInterface
from sitl.autopilot.mission import MissionItem, MissionSequencer, validate_item
from sitl.autopilot.motors import make_mixer
from sitl.autopilot.params import Params
from sitl.autopilot.streams import StreamScheduler
from sitl.thrusters import mix

HOME = GeoOrigin(lat_deg=33.810313, lon_deg=-118.393867)


def test_fast_mixer_matches_the_reference_mixer(rng):
    fast = make_mixer("vectored_6dof")
    for inputs in rng.uniform(-1.3, 1.3, size=(200, 6)):
        np.testing.assert_allclose(fast(*inputs), mix(*inputs, frame="vectored_6dof"), atol=1e-9)


def _wp(seq=0, **kw):
    base = dict(seq=seq, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=M.MAV_CMD_NAV_WAYPOINT,
                x=338103130, y=-1183938670, z=-1.0)
    base.update(kw)
    return MissionItem(**base)


def test_sequencer_runs_do_items_at_once_and_nav_items_until_verified():
    log, done = [], []
    verified = {"ok": False}
    seq = MissionSequencer(start=lambda it: log.append(("start", it.seq)), verify=lambda it: verified["ok"],
                           reached=lambda s: log.append(("reached", s)), finished=lambda: done.append(True))
    seq.replace_items([_wp(), _wp(), MissionItem(seq=0, frame=2, command=M.MAV_CMD_DO_CHANGE_SPEED, param2=1),
                       _wp()])
    assert seq.start_mission(restart=True)
    seq.update()
    assert log == [("start", 1)] and seq.current_seq == 1
    verified["ok"] = True
    seq.update()
    assert log[1:] == [("reached", 1), ("start", 2), ("reached", 2), ("start", 3)]
    seq.update()
    assert log[-1] == ("reached", 3) and done == [True] and seq.complete and not seq.running


def test_sequencer_do_jump_repeats_the_given_times():
    starts = []
    seq = MissionSequencer(start=lambda it: starts.append(it.seq), verify=lambda it: True, reached=lambda s: None,
                           finished=lambda: None)
    seq.replace_items([_wp(), _wp(), MissionItem(seq=0, frame=2, command=M.MAV_CMD_DO_JUMP, param1=1, param2=2)])
    seq.start_mission(restart=True)
    for _ in range(10):
        seq.update()
    assert starts == [1, 1, 1]


@pytest.mark.parametrize("item,code", [
    (_wp(param4=math.nan), M.MAV_MISSION_ACCEPTED),                         # NaN yaw: keep yaw behaviour
    (_wp(param1=math.nan), M.MAV_MISSION_INVALID_PARAM1),
    (_wp(param1=-1.0), M.MAV_MISSION_INVALID_PARAM1),
    (_wp(param2=-3.0), M.MAV_MISSION_INVALID_PARAM2),
    (_wp(y=1_900_000_000), M.MAV_MISSION_INVALID_PARAM6_Y),
    (_wp(z=math.inf), M.MAV_MISSION_INVALID_PARAM7),
    (_wp(frame=M.MAV_FRAME_LOCAL_NED), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (_wp(command=59999), M.MAV_MISSION_UNSUPPORTED),
])
def test_mission_item_checks(item, code):
    assert validate_item(item) == code


def test_streams_follow_ardusub_default_rates():
    sched = StreamScheduler(Params())
    counts: dict[int, int] = {}
    for i in range(1000):           # 10 s at 100 Hz
        for mid in sched.due(i * 0.01):
            counts[mid] = counts.get(mid, 0) + 1
    assert counts[M.MAVLINK_MSG_ID_HEARTBEAT] == 10
    assert counts[M.MAVLINK_MSG_ID_ATTITUDE] == 100            # EXTRA1 10 Hz
    assert counts[M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] in (30, 31)  # POSITION 3 Hz
    assert counts[M.MAVLINK_MSG_ID_SYS_STATUS] == 20            # EXT_STAT 2 Hz


def test_message_interval_minus_one_stops_and_zero_restores():
    sched = StreamScheduler(Params())
    assert sched.set_message_interval(M.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert all(M.MAVLINK_MSG_ID_ATTITUDE not in sched.due(i * 0.01) for i in range(200))
    assert sched.set_message_interval(M.MAVLINK_MSG_ID_ATTITUDE, 0)
    assert sum(M.MAVLINK_MSG_ID_ATTITUDE in sched.due(2 + i * 0.01) for i in range(100)) == 10
    assert not sched.set_message_interval(12345, 100000)


def test_pid_integrator_is_clamped():
    pid = Pid(PidGains(kp=0.0, ki=1.0, imax=0.3))
    for _ in range(1000):
        pid.update(1.0, 0.01)
    assert pid.integrator == pytest.approx(0.3)


def test_depth_controller_removes_a_constant_disturbance():
    """1-D vehicle: depth'' = -(k u) - c depth' + w (down positive); w is a sinking force."""
    ctl = DepthController(Params())
    depth, rate, dt = 1.0, 0.0, 0.01
    for _ in range(6000):
        u = ctl.update(target_depth_m=2.0, depth_m=depth, down_speed_m_s=rate, dt=dt)
        acc = -2.0 * u - 1.5 * rate + 0.1
        rate += acc * dt
        depth += rate * dt
    assert depth == pytest.approx(2.0, abs=0.01) and abs(rate) < 0.01


def test_gcs_failsafe_needs_a_gcs_seen_and_armed():
    fs = Failsafes(Params())
    assert fs.update(100.0, armed=True, gcs_last_s=None, pilot_last_s=None, voltage_v=16, consumed_mah=0) == []
    assert fs.update(100.0, armed=False, gcs_last_s=1.0, pilot_last_s=None, voltage_v=16, consumed_mah=0) == []
    events = fs.update(100.0, armed=True, gcs_last_s=1.0, pilot_last_s=None, voltage_v=16, consumed_mah=0)
    assert [e.text for e in events] == ["MYGCS: 255, heartbeat lost", "GCS Failsafe"]
    assert events[1].action == DISARM and fs.active


def _autopilot(position: bool = True) -> Autopilot:
    ap = Autopilot(Params(), mix=make_mixer("vectored_6dof"), home=HOME, position_available=position)
    ap.update(0.0, 0.01, Estimate(position_ok=position), BatteryReading())
    return ap


def test_position_modes_refused_without_position():
    ap = _autopilot(position=False)
    assert not ap.set_mode(modes.GUIDED)
    texts = [m.text for m in ap.drain()]
    assert texts == ["Mode change failed: GUIDED requires position"]
    assert ap.set_mode(modes.ALT_HOLD) and ap.mode.name == "ALT_HOLD"


def test_force_arm_skips_failing_checks():
    ap = _autopilot()
    ap.params.set("BATT_ARM_VOLT", 30.0)
    assert not ap.arm()
    assert any(m.text.startswith("PreArm: Battery") for m in ap.drain())
    assert ap.arm(force=True) and ap.armed


def test_origin_is_accepted_once_per_boot():
    ap = _autopilot(position=False)
    assert ap.origin is None
    assert ap.set_origin(10.0, 20.0, 0.0)
    assert not ap.set_origin(11.0, 21.0, 0.0)
    assert ap.origin.lat_deg == 10.0
    # The core queues an event; its MAVLink interface turns it into the message.
    assert [m.get_type() for m in MavlinkInterface(ap).drain()] == ["GPS_GLOBAL_ORIGIN"]


def test_disarmed_outputs_are_neutral():
    ap = _autopilot()
    pwm = ap.update(1.0, 0.01, Estimate(depth_m=3.0), BatteryReading())
    assert pwm == [1500.0] * 8


def test_uploading_while_running_restarts_at_item_one():
    starts = []
    seq = MissionSequencer(start=lambda it: starts.append(it.command), verify=lambda it: False,
                           reached=lambda s: None, finished=lambda: None)
    seq.replace_items([_wp(), _wp()])
    seq.start_mission(restart=True)
    seq.replace_items([_wp(), MissionItem(seq=0, frame=2, command=M.MAV_CMD_NAV_DELAY, param1=5)])
    assert seq.running and starts == [M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_DELAY]


def _emulator_at_depth(depth_target_m: float = 3.0):
    """An in-process emulator, armed, brought to ``depth_target_m`` in ALT_HOLD."""
    from sitl.emulator import Emulator, EmulatorConfig

    emu = Emulator(EmulatorConfig(seed=2, heading_deg=0.0, current_std_m_s=0.0))
    emu.ap.arm(force=True)
    emu.ap.set_mode(modes.ALT_HOLD)
    emu.ap.mode.depth_target_m = depth_target_m
    for _ in range(3000):
        emu.step()
    assert abs(emu.sim.eta[2] - depth_target_m) < 0.15
    return emu


def _gcs_msg(msg):
    """Stamp a message as sent by the GCS (system 255) the way the parser would."""
    enc = M.MAVLink(None, srcSystem=255, srcComponent=190)
    return M.MAVLink(None).parse_buffer(msg.pack(enc))[0]


def test_set_attitude_target_thrust_above_half_climbs_in_guided():
    emu = _emulator_at_depth(3.0)
    assert emu.ap.set_mode(modes.GUIDED)
    start = emu.sim.eta[2]
    for _ in range(30):  # 3 s, refreshed at 10 Hz (attitude targets level after 1 s)
        emu.handle(_gcs_msg(M.MAVLink_set_attitude_target_message(0, 1, 1, 0, [1, 0, 0, 0], 0, 0, 0, 0.8)))
        for _ in range(10):
            emu.step()
    assert emu.sim.eta[2] < start - 0.5
    assert abs(math.degrees(emu.sim.eta[3])) < 3 and abs(math.degrees(emu.sim.eta[4])) < 3


def test_surface_mode_climbs_to_the_surface():
    emu = _emulator_at_depth(3.0)
    assert emu.ap.set_mode(modes.SURFACE)
    for _ in range(1500):
        emu.step()
    assert emu.sim.eta[2] < 0.4


@pytest.mark.parametrize("no_position", [False, True])
def test_the_emulator_estimate_is_the_sensor_sample_shifted_and_filtered(no_position):
    # Emulator.estimate builds the Estimate from one compiled call's record, positionally: each
    # field must be the sample's (sitl.sensors' field order) or the position filter's, by name.
    from sitl import kernel
    from sitl.autopilot.position_filter import PositionFilter
    from sitl.emulator import Emulator, EmulatorConfig

    emu = Emulator(EmulatorConfig(seed=4, mission_file="missions/scene-2.toml", no_position=no_position))
    emu.ap.arm(force=True)
    emu.ap.set_mode(modes.ALT_HOLD)
    ref = PositionFilter(velocity_noise_m_s=0.005, position_noise_m=0.02)
    ref.state[:] = emu.position_filter.state
    sim = emu.sim
    for _ in range(300):  # across a block of sensor normals
        emu.step()
        sim.advance_steps(emu.ap.pwm, 4)  # on to a new time without an estimate
        t0, row, filt = emu._estimate_time_s, int(sim._I[kernel.I_SENSOR_ROW]), emu.position_filter.state.copy()
        blocks = sim.sensor_normals
        est = emu.estimate()
        if sim.sensor_normals is blocks:  # replay the same sample through the reference path
            sim._I[kernel.I_SENSOR_ROW] = row
            (depth, pressure, temperature, roll, pitch, yaw, p, q, r, north, east, _down, vn, ve,
             vd) = sim.sense_values()
        else:
            continue
        assert (est.depth_m, est.pressure_pa, est.temperature_c) == (depth, pressure, temperature)
        assert (est.roll_rad, est.pitch_rad, est.yaw_rad, est.p_rad_s, est.q_rad_s, est.r_rad_s) == (
            roll, pitch, yaw, p, q, r)
        assert est.vd_m_s == vd and est.time_s == sim.time_s and est.position_ok is not no_position
        if no_position:
            assert (est.north_m, est.east_m, est.vn_m_s, est.ve_m_s) == (0.0, 0.0, 0.0, 0.0)
        else:
            ref.state[:] = filt
            expected = ref.update(north_m=north - emu.start_ne[0], east_m=east - emu.start_ne[1], vn_m_s=vn,
                                  ve_m_s=ve, dt_s=est.time_s - t0)
            assert est.time_s - t0 > 0.0 and (est.north_m, est.east_m, est.vn_m_s, est.ve_m_s) == (*expected, vn, ve)
