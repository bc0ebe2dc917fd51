"""Executors on a fake clock: scripted vehicle messages, or the in-process emulator in lockstep."""

from __future__ import annotations

import math

import pytest
from exec_harness import Lockstep, Scripted, commands_in, distance_ne, route_for, seeded_drop

from companion.executors.auto import AutoExecutor
from companion.executors.base import GCS_TOOK_CONTROL, ExecutorSettings
from companion.executors.guided import GuidedExecutor
from companion.executors.hold import HoldExecutor
from companion.mavlink.command import CommandClient
from companion.mavlink.link import mavlink as M
from companion.vehicle_state import MODES, VehicleState

SIMPLE = "missions/simple-20.toml"
SCENE = "missions/scene-2.toml"  # a whole flight: 25 m through a door (simple-20: 71 m, 3x the vehicle seconds)


# -- the command client ------------------------------------------------------------------------------

def _ack(wire, command, result):
    return wire(M.MAVLink_command_ack_message(command, result, 0, 0, 1, 191), (1, 1))


def test_command_is_resent_with_rising_confirmation_then_ends_without_ack():
    c = CommandClient(target_system=1, target_component=1, timeout_s=1.0, retries=2)
    pending, first = c.send(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, now=0.0)
    resent = c.on_tick(1.0) + c.on_tick(1.5) + c.on_tick(2.0)
    assert [m.confirmation for m in first + resent] == [0, 1, 2]
    assert not pending.done and c.on_tick(3.0) == []
    assert pending.done and pending.result.result is None and pending.result.attempts == 3
    assert pending.result.name == "no COMMAND_ACK"


def test_command_result_carries_the_mav_result():
    from exec_harness import Wire

    wire = Wire()
    c = CommandClient(target_system=1, target_component=1)
    pending, _ = c.send(M.MAV_CMD_DO_SET_MODE, 1, 4, now=0.0)
    c.on_message(_ack(wire, M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_ACCEPTED), 0.1)  # another command's
    assert not pending.done
    c.on_message(_ack(wire, M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_DENIED), 0.2)
    assert pending.result.result == M.MAV_RESULT_DENIED and not pending.result.accepted
    assert str(pending.result) == "MAV_CMD_DO_SET_MODE: MAV_RESULT_DENIED"


def test_in_progress_ack_keeps_waiting_without_resending():
    from exec_harness import Wire

    wire = Wire()
    c = CommandClient(target_system=1, target_component=1, timeout_s=1.0)
    pending, _ = c.send(M.MAV_CMD_MISSION_START, now=0.0)
    c.on_message(_ack(wire, M.MAV_CMD_MISSION_START, M.MAV_RESULT_IN_PROGRESS), 0.9)
    assert c.on_tick(1.5) == [] and not pending.done
    c.on_message(_ack(wire, M.MAV_CMD_MISSION_START, M.MAV_RESULT_ACCEPTED), 1.6)
    assert pending.result.accepted and pending.result.attempts == 1


# -- vehicle state -----------------------------------------------------------------------------------

def test_vehicle_state_keeps_attitude_rates_depth_rate_and_velocity_in_si_units():
    s = Scripted()
    s.executor = HoldExecutor(s.state)
    s.vehicle(M.MAVLink_attitude_message(1500, 0.1, -0.2, 3.0, 0.01, 0.02, -0.3))
    s.vehicle(M.MAVLink_global_position_int_message(1520, 338103130, -1183938670, -1500, -1500, 10, -20, 25, 0))
    s.vehicle(M.MAVLink_local_position_ned_message(1540, 1.0, 2.0, 1.5, 0.4, -0.3, 0.25))
    st = s.state
    assert (st.roll_rad, st.pitch_rad, st.yaw_rad) == pytest.approx((0.1, -0.2, 3.0))
    assert (st.roll_rate_rad_s, st.pitch_rate_rad_s, st.yaw_rate_rad_s) == pytest.approx((0.01, 0.02, -0.3))
    assert st.depth_m == pytest.approx(1.5) and st.depth_rate_m_s == pytest.approx(0.25)
    assert (st.vn_m_s, st.ve_m_s, st.vd_m_s) == pytest.approx((0.4, -0.3, 0.25))
    assert st.local_ned == pytest.approx((1.0, 2.0, 1.5)) and st.speed_m_s == pytest.approx(0.5)
    assert st.time_boot_ms == 1540


def test_vehicle_state_keeps_the_last_heartbeat_that_showed_the_state_before_a_change():
    s = Scripted()
    s.heartbeat(MODES["GUIDED"], armed=True)
    s.now = 1.0
    s.heartbeat(MODES["GUIDED"], armed=True)
    s.now = 2.0
    s.heartbeat(MODES["GUIDED"], armed=False)
    s.now = 3.0
    s.heartbeat(MODES["GUIDED"], armed=False)  # no change: the change is still the one seen at 2 s
    assert (s.state.heartbeat_s, s.state.before_change_s) == (3.0, 1.0)


# -- scripted vehicle: refusals, a GCS taking over, link loss ------------------------------------------------

def _guided(s: Scripted, route) -> GuidedExecutor:
    ex = GuidedExecutor(s.state, plan=lambda st: route, settings=ExecutorSettings(setpoint_rate_hz=10.0),
                        link_alive=s.link_alive)
    s.state.origin = (33.810313, -118.393867, 0.0)  # no origin handshake
    s.heartbeat(MODES["MANUAL"])
    s.position()
    s.state.north_m, s.state.east_m = 0.0, 0.0
    s.start(ex)
    return ex


def _to_streaming(s: Scripted, ex: GuidedExecutor) -> None:
    assert commands_in(s.sent, M.MAV_CMD_DO_SET_MODE)
    s.ack(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)
    s.heartbeat(MODES["GUIDED"])
    s.ack(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED)
    assert commands_in(s.sent, M.MAV_CMD_COMPONENT_ARM_DISARM)
    s.ack(M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_ACCEPTED)
    s.heartbeat(MODES["GUIDED"], armed=True)
    s.advance(0.5)
    assert ex.setpoints_sent >= 4


def _streaming() -> tuple[Scripted, GuidedExecutor]:
    """A scripted vehicle and a GUIDED executor streaming setpoints to it, armed."""
    s = Scripted()
    ex = _guided(s, _route())
    _to_streaming(s, ex)
    return s, ex


def _route():
    from companion.executors.base import Route

    return Route(waypoints_ned=((0.0, 0.0, 2.0), (20.0, 0.0, 2.0)), acceptance_radius_m=0.5, cruise_speed_m_s=0.5)


def test_arming_refused_ends_with_the_autopilots_reason_and_mav_result():
    s = Scripted()
    ex = _guided(s, _route())
    s.ack(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)
    s.heartbeat(MODES["GUIDED"])
    s.ack(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED)
    s.text("PreArm: Leak detected")
    s.ack(M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_FAILED)
    s.advance(0.2)
    assert ex.done and not ex.outcome.success
    assert ex.outcome.reason == "autopilot refused to arm: PreArm: Leak detected"
    assert ex.outcome.result.result == M.MAV_RESULT_FAILED
    assert ex.setpoints_sent == 0


def test_mode_refused_without_text_names_the_mav_result():
    s = Scripted()
    ex = _guided(s, _route())
    s.ack(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_DENIED)
    s.advance(0.2)
    assert ex.outcome.reason == "autopilot refused GUIDED: MAV_RESULT_DENIED"
    assert ex.outcome.result.result == M.MAV_RESULT_DENIED


def test_no_ack_at_all_is_retried_then_reported():
    s = Scripted()
    ex = _guided(s, _route())
    s.advance(8.0)
    assert len(commands_in(s.sent, M.MAV_CMD_DO_SET_MODE)) == 5
    assert ex.outcome.reason == "autopilot refused GUIDED: no COMMAND_ACK" and ex.outcome.result.result is None


def test_a_mode_change_shown_by_the_heartbeat_counts_when_its_ack_is_lost():
    s = Scripted()
    ex = _guided(s, _route())
    s.heartbeat(MODES["GUIDED"])  # no COMMAND_ACK: the HEARTBEAT is the truth (as QGC and MAVProxy take it)
    s.ack(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED)
    s.heartbeat(MODES["GUIDED"], armed=True)  # nor for arming
    s.advance(0.5)
    assert not ex.done and ex.setpoints_sent >= 1
    assert len(commands_in(s.sent, M.MAV_CMD_DO_SET_MODE)) == 1
    assert len(commands_in(s.sent, M.MAV_CMD_COMPONENT_ARM_DISARM)) == 1


def test_mode_change_by_a_gcs_stops_the_setpoints_at_once():
    s, ex = _streaming()
    sent = ex.setpoints_sent
    assert s.heartbeat(MODES["ALT_HOLD"], armed=True) == []
    assert ex.outcome.reason == GCS_TOOK_CONTROL
    assert s.advance(2.0) == [] and ex.setpoints_sent == sent


def test_link_loss_pauses_setpoints_and_recovery_resumes_them():
    s, ex = _streaming()
    s.alive = False
    s.advance(0.2)
    paused = ex.setpoints_sent
    assert s.advance(2.0) == [] and not ex.done
    s.alive = True
    s.advance(0.5)
    assert ex.setpoints_sent >= paused + 4 and not ex.done


def test_disarm_while_heard_fails_the_mission():
    s, ex = _streaming()
    s.heartbeat(MODES["GUIDED"], armed=False)
    s.advance(0.2)
    assert ex.outcome.reason == "the vehicle disarmed during the mission"


def test_a_failsafes_words_name_the_disarm_even_when_read_seconds_before_its_heartbeat():
    s, ex = _streaming()
    s.heartbeat(MODES["GUIDED"], armed=True)
    s.now += 0.9
    s.text("GCS Failsafe")
    s.now += 3.5  # the companion read nothing for 3.5 s (a loaded machine): longer than REASON_WINDOW_S
    s.heartbeat(MODES["GUIDED"], armed=False)
    s.advance(0.1)
    assert ex.outcome.reason == "the vehicle disarmed during the mission: autopilot said 'GCS Failsafe'"


def test_words_from_before_the_last_armed_heartbeats_do_not_name_a_disarm():
    s, ex = _streaming()
    s.text("Leak detected")
    for _ in range(4):  # four more armed heartbeats, 1 s apart: the words were not about this disarm
        s.advance(1.0)
        s.heartbeat(MODES["GUIDED"], armed=True)
    s.heartbeat(MODES["GUIDED"], armed=False)
    s.advance(0.1)
    assert ex.outcome.reason == "the vehicle disarmed during the mission"


def test_no_position_estimate_is_refused_with_a_reason():
    s = Scripted()
    ex = GuidedExecutor(s.state, plan=lambda st: _route(), settings=ExecutorSettings(position_timeout_s=1.0),
                        link_alive=s.link_alive)
    s.state.origin = (33.8, -118.4, 0.0)
    s.heartbeat(MODES["MANUAL"])
    s.start(ex)
    s.advance(1.5)
    assert "no position estimate" in ex.outcome.reason


def test_hold_falls_back_to_guided_at_the_vehicles_position_when_poshold_is_refused():
    s = Scripted()
    s.heartbeat(MODES["GUIDED"], armed=True)
    s.position(north_m=3.0, east_m=-1.0, depth_m=1.5)
    ex = HoldExecutor(s.state)
    s.start(ex)
    s.ack(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_FAILED)
    s.advance(0.2)
    s.ack(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)
    s.heartbeat(MODES["GUIDED"], armed=True)
    targets = [m for m in s.sent if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert ex.done and ex.outcome.success
    assert len(targets) == 1 and (targets[0].x, targets[0].y, targets[0].z) == pytest.approx((3.0, -1.0, 1.5))


# -- against the in-process emulator, in lockstep ------------------------------------------------------

MISSION_TYPES = ("MISSION_COUNT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ITEM_INT", "MISSION_ACK")


def test_auto_mission_upload_survives_30_percent_loss_each_way_and_reaches_the_goal():
    route, spec = route_for(SIMPLE, auto_items=True)
    ls = Lockstep(SIMPLE, drop=seeded_drop(0.3, seed=7, types=MISSION_TYPES))
    ls.origin = spec.origin
    missions: list = []
    ex = AutoExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                      settings=ExecutorSettings(mission_timeout_s=200.0), on_mission=missions.append)
    ls.start(ex)
    ls.run(240.0)
    assert ex.outcome is not None and ex.outcome.success, ex.outcome
    assert len(missions) == 1 and len(missions[0]) == len(route.items)
    assert distance_ne((ls.state.north_m, ls.state.east_m), route.goal_ned) < 2.0
    assert ls.emu.summary()["collisions"] == 0


def test_guided_in_lockstep_reaches_the_goal_without_wall_clock():
    route, spec = route_for(SCENE)
    ls = Lockstep(SCENE)
    ls.origin = spec.origin
    ex = GuidedExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                        settings=ExecutorSettings(mission_timeout_s=200.0, setpoint_rate_hz=10.0))
    ls.start(ex)
    ls.run(240.0)
    assert ex.outcome.success, ex.outcome
    assert distance_ne((ls.state.north_m, ls.state.east_m), route.goal_ned) < 1.0
    assert abs(ls.state.depth_m - route.goal_ned[2]) < 0.5
    assert ls.emu.summary()["collisions"] == 0
    assert math.isfinite(ex.setpoints_sent) and ex.setpoints_sent > 100


def test_a_gcs_mode_change_on_the_vehicle_ends_the_lockstep_flight():
    route, spec = route_for(SIMPLE)
    ls = Lockstep(SIMPLE)
    ls.origin = spec.origin
    ex = GuidedExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive)
    ls.start(ex)
    ls.run(30.0, until=lambda: ex.setpoints_sent > 20)
    assert ls.emu.ap.set_mode(MODES["ALT_HOLD"])  # as a GCS's DO_SET_MODE would
    ls.run(3.0)
    assert ex.outcome.reason == GCS_TOOK_CONTROL


def test_vehicle_state_is_plain_data():
    st = VehicleState()
    assert st.local_ned is None and st.speed_m_s == 0.0


def test_the_requested_modes_heartbeat_overtaking_its_ack_is_not_a_takeover():
    s = Scripted()
    s.heartbeat(MODES["GUIDED"], armed=True)
    ex = HoldExecutor(s.state)
    ex.expected_mode = MODES["GUIDED"]  # as after a flight
    s.start(ex)
    s.heartbeat(MODES["POSHOLD"], armed=True)  # before the ACK: it confirms the mode, no takeover
    assert ex.done and ex.outcome.success
    s.ack(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)  # the late ACK changes nothing
    assert ex.outcome.success
