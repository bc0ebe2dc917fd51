"""The ADRC executor against the in-process emulator in lockstep (vehicle time only, no sockets)."""

from __future__ import annotations

import pytest
from exec_harness import Lockstep, Wire, distance_ne, route_for

from companion.executors.adrc import AdrcExecutor, AdrcSettings, pilot_input
from companion.executors.base import GCS_TOOK_CONTROL, ExecutorSettings
from companion.mavlink.link import mavlink as M
from companion.vehicle_state import MODES

SIMPLE = "missions/simple-20.toml"
SCENE = "missions/scene-2.toml"  # the full flight: 25 m through a door, a third of simple-20's 71 m
OVERRIDE = "RC_CHANNELS_OVERRIDE"


def _flight(adrc: AdrcSettings = AdrcSettings(), mission: str = SIMPLE, **kw):
    route, spec = route_for(mission)
    ls = Lockstep(mission, **kw)
    ls.origin = spec.origin
    controls: list = []
    ex = AdrcExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                      settings=ExecutorSettings(mission_timeout_s=200.0), adrc=adrc,
                      on_control=lambda *a, **detail: controls.append(a))
    ls.start(ex)
    return ls, ex, route, controls


def _overrides(ls, since: int = 0) -> list:
    return [m for m in ls.sent[since:] if m.get_type() in (OVERRIDE, "MANUAL_CONTROL")]


@pytest.fixture(scope="module")
def flown():
    ls, ex, route, controls = _flight(mission=SCENE)
    ls.run(200.0)
    return ls, ex, route, controls


def test_a_full_mission_flown_with_adrc_reaches_the_goal_without_collision(flown):
    ls, ex, route, _ = flown
    assert ex.outcome.success, ex.outcome
    assert distance_ne((ls.state.north_m, ls.state.east_m), route.goal_ned) < 1.0
    assert abs(ls.state.depth_m - route.goal_ned[2]) < 0.3
    assert ls.emu.summary()["collisions"] == 0
    assert ls.state.custom_mode == MODES["POSHOLD"]  # handed over to the autopilot at the goal


def test_adrc_flies_in_manual_and_asks_for_its_streams_at_the_control_rate():
    ls, ex, _, _ = _flight()
    for mid in (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
        assert ex.streams_hz[mid] == 50.0
    ls.run(20.0, until=lambda: ex.overriding)
    assert ls.state.custom_mode == MODES["MANUAL"] and ls.state.armed
    start, t0 = len(ls.sent), ls.now
    ls.run(10.0)
    assert len(_overrides(ls, start)) / (ls.now - t0) == pytest.approx(50.0, rel=0.03)


def test_every_override_sets_every_channel_and_never_zero(flown):
    ls, _, _, _ = flown
    sent = _overrides(ls)
    assert len(sent) > 1000
    for m in sent:
        ch = [getattr(m, f"chan{i}_raw") for i in range(1, 19)]
        assert all(1100 <= c <= 1900 for c in ch[:6]), ch
        assert ch[6:] == [65535] * 12
    assert [getattr(sent[-1], f"chan{i}_raw") for i in range(1, 7)] == [1500] * 6  # neutral at the goal


def test_controller_state_is_reported_for_each_axis(flown):
    _, ex, _, controls = flown
    axes = {c[0] for c in controls}
    assert axes == {"yaw", "depth", "roll", "pitch"}
    assert len(controls) == 4 * ex.steps
    depth = [c for c in controls if c[0] == "depth"]
    assert depth[-1][1] == pytest.approx(2.0) and len(depth[-1][3]) == 3  # reference, ESO z1..z3


def test_a_mode_change_seen_on_the_vehicle_stops_the_overrides_at_once():
    ls, ex, _, _ = _flight()
    ls.run(30.0, until=lambda: ex.steps > 100)
    assert ls.emu.ap.set_mode(MODES["ALT_HOLD"])  # as a GCS's DO_SET_MODE does
    ls.run(3.0, until=lambda: ex.done)  # the next HEARTBEAT tells
    assert ex.outcome.reason == GCS_TOOK_CONTROL
    start = len(ls.sent)
    ls.run(3.0)
    assert _overrides(ls, start) == []


def test_stopped_from_outside_the_executor_sends_nothing_more():
    ls, ex, _, _ = _flight()
    ls.run(30.0, until=lambda: ex.steps > 100)
    ex.stop(GCS_TOOK_CONTROL)  # what the run loop does when it routes a GCS's mode change
    start = len(ls.sent)
    ls.run(2.0)
    assert ls.sent[start:] == []


def test_autopilot_link_loss_stops_the_overrides_at_once():
    ls, ex, _, _ = _flight()
    ls.run(30.0, until=lambda: ex.steps > 100)
    cut = {"on": True}
    ls.drop = lambda direction, msg: cut["on"] and direction == "down"
    ls.alive = False
    start = len(ls.sent)
    ls.run(2.0)
    assert _overrides(ls, start) == [] and not ex.overriding


def test_gcs_heartbeat_loss_while_overriding_holds_depth():
    ls, ex, _, _ = _flight(adrc=AdrcSettings(gcs_timeout_s=2.0, gcs_loss_action="hold"))
    beat_until = {"t": 15.0}
    while not ex.done and ls.now < 40.0:
        if ls.now < beat_until["t"]:
            ex.on_gcs_heartbeat(255, ls.now)
        ex.on_gcs_heartbeat(254, ls.now)  # another GCS does not count
        ls.run(0.1)
    assert ex.outcome is not None and not ex.outcome.success
    assert "ground station 255 lost" in ex.outcome.reason and "ALT_HOLD" in ex.outcome.reason
    assert ls.state.custom_mode == MODES["ALT_HOLD"]
    last = [m for m in ls.sent if m.get_type() == OVERRIDE][-1]
    assert [getattr(last, f"chan{i}_raw") for i in range(1, 7)] == [1500] * 6
    start = len(ls.sent)
    ls.run(2.0)
    assert _overrides(ls, start) == []


def test_no_gcs_ever_heard_means_no_gcs_loss_action():
    ls, ex, _, _ = _flight(adrc=AdrcSettings(gcs_timeout_s=1.0))
    ls.run(15.0)
    assert not ex.done and ex.overriding


def test_manual_control_option_drives_the_vehicle_too():
    ls, ex, _, _ = _flight(adrc=AdrcSettings(message="manual_control"))
    ls.run(20.0)
    sent = _overrides(ls)
    assert sent and {m.get_type() for m in sent} == {"MANUAL_CONTROL"}
    assert all(m.enabled_extensions == 0b11 and 0 <= m.z <= 1000 for m in sent)
    assert ls.state.depth_m > 1.0  # ArduSub's joystick gain halves the authority, but it dives


def test_pilot_input_is_neutral_where_no_effort_is_given_and_ignores_nan():
    m = pilot_input({"yaw": 0.5, "forward": float("nan")})
    assert [getattr(m, f"chan{i}_raw") for i in range(1, 9)] == [1500, 1500, 1500, 1700, 1500, 1500, 65535, 65535]
    mc = pilot_input({"throttle": -1.0, "pitch": 0.25}, message="manual_control")
    assert (mc.z, mc.s, mc.x) == (0, 250, 0)


# -- the emulator's side of the rule (as ArduSub) -------------------------------------------------------

def test_emulator_takes_overrides_only_from_sysid_mygcs_and_counts_them_as_gcs_contact():
    from sitl.emulator import Emulator, EmulatorConfig

    # FS_PILOT_INPUT off (ArduSub compiles it out of SITL): only the GCS failsafe watches here.
    emu = Emulator(EmulatorConfig(seed=1, param_overrides={"FS_PILOT_INPUT": 0}))
    wire = Wire()
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    emu.handle(wire(hb, (255, 190)))
    arm = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    emu.handle(wire(arm, (255, 190)))
    assert emu.ap.armed
    texts: list[str] = []
    override = pilot_input({"throttle": 0.0})
    for i in range(100 * 12):  # 12 s of overrides from 255 and no heartbeat: no GCS failsafe
        if i % 2 == 0:
            emu.handle(wire(override, (255, 191)))
        texts += [m.text for m in emu.step() if m.get_type() == "STATUSTEXT"]
    assert emu.ap.armed and not any("GCS Failsafe" in t for t in texts), texts
    for _ in range(100 * 7):  # overrides from another id do not count
        emu.handle(wire(override, (200, 191)))
        texts += [m.text for m in emu.step() if m.get_type() == "STATUSTEXT"]
    assert any("GCS Failsafe" in t for t in texts)


def test_controller_state_lands_on_control_topics_in_the_mcap_log(tmp_path):
    from companion.recording.reader import open_log
    from companion.recording.recorder import Recorder

    route, spec = route_for(SIMPLE)
    ls = Lockstep(SIMPLE)
    ls.origin = spec.origin
    recorder = Recorder(tmp_path, name="adrc")
    ex = AdrcExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                      on_control=recorder.record_control)  # what `companion run` passes
    ls.start(ex)
    ls.run(8.0)
    recorder.close()
    log = open_log(recorder.path)
    channels = log.channels()
    assert ex.steps > 100
    for axis in ("yaw", "depth", "roll", "pitch"):
        assert channels[f"/control/{axis}"].count == ex.steps
    last = list(log.iter_messages(["/control/depth"]))[-1].json()
    assert last["reference"] == pytest.approx(2.0) and len(last["eso"]) == 3


def test_an_operator_abort_leaves_neutral_sticks_and_then_nothing():
    ls, ex, _, _ = _flight()
    ls.run(30.0, until=lambda: ex.steps > 100)
    last = ex.stop("aborted by operator (USER_2)", neutral=True)
    assert len(last) == 1 and [getattr(last[0], f"chan{i}_raw") for i in range(1, 7)] == [1500] * 6
    start = len(ls.sent)
    ls.run(1.0)
    assert ls.sent[start:] == []
