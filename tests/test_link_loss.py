"""Issue 10, link loss and restart: what the executors do when the autopilot link goes and comes
back (scripted vehicle), and a restarted companion attaching to a vehicle already flying its
mission (in-process emulator, lockstep). The real-process cuts are in tests/test_link_cuts.py."""

from __future__ import annotations

from exec_harness import Lockstep, Scripted, commands_in, distance_ne, route_for

from lab.campaign.trial import Lockstep as BareLockstep
from companion.executors.auto import AutoExecutor
from companion.executors.base import DURING_LINK_LOSS, ExecutorSettings, Route
from companion.executors.guided import GuidedExecutor
from companion.mavlink.link import mavlink as M
from companion.vehicle_state import MODES

MISSION = "missions/scene-2.toml"  # 25 m through a door (simple-20: 71 m, three times the vehicle seconds)


def _route() -> Route:
    return Route(waypoints_ned=((0.0, 0.0, 2.0), (20.0, 0.0, 2.0)), acceptance_radius_m=0.5, cruise_speed_m_s=0.5)


def _streaming_guided(on_link_loss: str = "resume") -> tuple[Scripted, GuidedExecutor]:
    s = Scripted()
    ex = GuidedExecutor(s.state, plan=lambda st: _route(), link_alive=s.link_alive,
                        settings=ExecutorSettings(setpoint_rate_hz=10.0, on_link_loss=on_link_loss))
    s.state.origin = (33.810313, -118.393867, 0.0)
    s.heartbeat(MODES["MANUAL"])
    s.position()
    s.state.north_m, s.state.east_m = 0.0, 0.0
    s.start(ex)
    s.ack(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)
    s.heartbeat(MODES["GUIDED"])
    s.ack(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED)
    s.ack(M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_ACCEPTED)
    s.heartbeat(MODES["GUIDED"], armed=True)
    s.advance(0.5)
    assert ex.setpoints_sent >= 4
    return s, ex


def _cut(s: Scripted, seconds: float = 5.0) -> int:
    """The watchdog says the link is down for ``seconds``; returns how many frames went out meanwhile."""
    s.alive = False
    return len(s.advance(seconds))


def test_guided_resumes_setpoints_when_the_link_is_back_by_default():
    s, ex = _streaming_guided()
    assert _cut(s) == 0
    s.alive = True
    s.heartbeat(MODES["GUIDED"], armed=True)
    before = ex.setpoints_sent
    s.advance(0.5)
    assert not ex.done and ex.setpoints_sent >= before + 4


def test_guided_with_on_link_loss_hold_ends_asking_the_run_loop_to_hold():
    s, ex = _streaming_guided("hold")
    assert _cut(s) == 0
    s.alive = True
    s.heartbeat(MODES["GUIDED"], armed=True)
    s.advance(0.2)
    assert ex.done and not ex.outcome.success and ex.outcome.hold
    assert "holding position (--on-link-loss hold)" in ex.outcome.reason


def test_a_disarm_during_the_outage_is_reported_as_such():
    s, ex = _streaming_guided()
    _cut(s)
    s.alive = True
    s.heartbeat(MODES["GUIDED"], armed=False)  # e.g. the pilot-input or GCS failsafe acted meanwhile
    s.advance(0.2)
    assert ex.outcome.reason == f"the vehicle disarmed during the mission: {DURING_LINK_LOSS}"
    assert not ex.outcome.hold


def test_a_mode_change_during_the_outage_is_a_failure_not_a_gcs_takeover():
    s, ex = _streaming_guided()
    _cut(s)
    s.alive = True
    s.heartbeat(MODES["ALT_HOLD"], armed=True)
    assert ex.outcome.reason == f"the autopilot switched to ALT_HOLD during the mission: {DURING_LINK_LOSS}"


# -- AUTO: the autopilot flies on; the companion re-reads where the mission is ------------------------------

def _auto_flying(ls: Lockstep, route, spec, **kw) -> tuple[AutoExecutor, list[str]]:
    lines: list[str] = []
    ex = AutoExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                      settings=ExecutorSettings(mission_timeout_s=200.0), log=lambda t, lv, g: lines.append(t), **kw)
    ls.start(ex)
    return ex, lines


def test_auto_carries_on_after_a_cut_and_rereads_the_mission_state():
    route, spec = route_for(MISSION, auto_items=True)
    cut = {"on": False}
    ls = Lockstep(MISSION, drop=lambda direction, msg: cut["on"])
    ls.origin = spec.origin
    ex, lines = _auto_flying(ls, route, spec)
    ls.run(120.0, until=lambda: ls.state.armed and (ls.state.mission_current or 0) >= 2)
    item_before = ls.state.mission_current
    cut["on"], ls.alive = True, False  # 5 s of vehicle time with nothing either way
    ls.run(5.0)
    assert not ex.done and ls.emu.ap.armed  # the autopilot flew on by itself
    sent = len(ls.sent)
    cut["on"], ls.alive = False, True
    ls.run(2.0)
    asked = [m for m in ls.sent[sent:] if m.get_type() == "COMMAND_LONG" and m.command == M.MAV_CMD_REQUEST_MESSAGE
             and int(m.param1) == M.MAVLINK_MSG_ID_MISSION_CURRENT]
    assert asked, "MISSION_CURRENT was not asked for after the cut"
    back = [t for t in lines if "autopilot link back" in t]
    assert back and "the autopilot kept flying" in back[0]
    ls.run(200.0)
    assert ex.outcome.success, ex.outcome
    assert ls.state.mission_current >= item_before
    assert distance_ne((ls.state.north_m, ls.state.east_m), route.goal_ned) < 2.0


# -- a restarted companion: attach to the vehicle already flying the planned mission --------------------------

def _restarted(ls: Lockstep, route, spec) -> tuple[BareLockstep, AutoExecutor, list[str], list]:
    """A second companion (new vehicle state, new executor) on the same emulator: the restart."""
    again = BareLockstep(ls.emu)
    again.origin = spec.origin
    lines: list[str] = []
    missions: list = []
    ex = AutoExecutor(again.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=again.link_alive,
                      settings=ExecutorSettings(mission_timeout_s=200.0), log=lambda t, lv, g: lines.append(t),
                      planned=lambda: route.items, on_mission=missions.append)
    again.start(ex)
    return again, ex, lines, missions


def _fly_then_lose_the_companion(route, spec) -> Lockstep:
    ls = Lockstep(MISSION)
    ls.origin = spec.origin
    first, _ = _auto_flying(ls, route, spec)
    ls.run(120.0, until=lambda: ls.state.armed and (ls.state.mission_current or 0) >= 2)
    assert ls.emu.ap.armed and not first.done
    ls.executor = None  # the companion is gone (SIGKILL): nothing of it runs any more
    ls.run(3.0)
    return ls


def test_a_restarted_companion_attaches_without_reuploading_and_follows_to_the_goal():
    route, spec = route_for(MISSION, auto_items=True)
    ls = _fly_then_lose_the_companion(route, spec)
    again, ex, lines, missions = _restarted(ls, route, spec)
    again.run(200.0)
    assert ex.outcome.success, ex.outcome
    assert ex.attached
    assert not [m for m in again.sent if m.get_type() in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_CLEAR_ALL")]
    assert not commands_in(again.sent, M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(missions) == 1 and len(missions[0]) == len(route.items)  # downloaded (and logged) once
    said = [t for t in lines if t.startswith("attached to the vehicle")]
    assert said and "armed in AUTO" in said[0] and "is the planned one" in said[0] and "at item " in said[0]
    assert distance_ne((again.state.north_m, again.state.east_m), route.goal_ned) < 2.0


def test_a_restarted_companion_leaves_a_different_mission_alone():
    route, spec = route_for(MISSION, auto_items=True)
    ls = _fly_then_lose_the_companion(route, spec)
    other = Route(waypoints_ned=route.waypoints_ned, acceptance_radius_m=route.acceptance_radius_m,
                  cruise_speed_m_s=route.cruise_speed_m_s, items=route.items[:-1])
    again, ex, _, _ = _restarted(ls, other, spec)
    again.run(30.0)
    assert ex.done and not ex.outcome.success
    assert "already armed in AUTO, flying a mission that is not the planned one" in ex.outcome.reason
    assert not [m for m in again.sent if m.get_type() in ("MISSION_COUNT", "MISSION_ITEM_INT")]
    assert ls.emu.ap.armed  # left flying its own mission


# -- ADRC: a 5 s cut is longer than the autopilot's pilot-input timeout ------------------------------------------

def _adrc_cut(params: dict[str, float] | None = None):
    from companion.executors.adrc import AdrcExecutor

    route, spec = route_for(MISSION)
    cut = {"on": False}
    said: list[str] = []

    def drop(direction: str, msg) -> bool:
        if cut["on"] and direction == "down" and msg.get_type() == "STATUSTEXT":
            said.append(msg.text)  # what the autopilot said while nobody heard
        return cut["on"]

    ls = Lockstep(MISSION, drop=drop, params=params)
    ls.origin = spec.origin
    ex = AdrcExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                      settings=ExecutorSettings(mission_timeout_s=200.0))
    ls.start(ex)
    ls.run(60.0, until=lambda: ex.overriding and ex.steps > 300)
    assert ex.overriding and not ex.done
    cut["on"] = True
    ls.run(3.0)          # the watchdog's heartbeat timeout (3 s)
    ls.alive = False
    ls.run(2.0)          # the rest of the 5 s cut
    cut["on"], ls.alive = False, True
    return ls, ex, route, said


def test_an_adrc_cut_longer_than_fs_pilot_timeout_disarms_and_is_reported():
    ls, ex, _, said = _adrc_cut()  # FS_PILOT_INPUT 2 (disarm), FS_PILOT_TIMEOUT 3 s: ArduSub's defaults
    ls.run(2.0)
    assert "Lost manual control" in said and not ls.emu.ap.armed
    assert ex.done and not ex.outcome.success
    assert ex.outcome.reason == f"the vehicle disarmed during the mission: {DURING_LINK_LOSS}"


def test_adrc_resumes_after_a_cut_when_the_pilot_failsafe_only_centres_the_sticks():
    # FS_PILOT_INPUT 1: warn, neutral sticks. The overrides (from SYSID_MYGCS) are GCS contact too, so
    # a cut of FS_GCS_TIMEOUT (5 s) also trips the GCS failsafe: off here, shown by the bench.
    ls, ex, route, said = _adrc_cut({"FS_PILOT_INPUT": 1, "FS_GCS_ENABLE": 0})
    assert "Lost manual control" in said and ls.emu.ap.armed
    steps = ex.steps
    ls.run(10.0)  # the controllers re-engaged where the vehicle is: 50 Hz of overrides again, still flying
    assert not ex.done and ex.overriding and ls.emu.ap.armed, ex.outcome
    assert ex.steps > steps + 400
    assert ls.state.custom_mode == MODES["MANUAL"]


# -- the emulator's GCS failsafe counts only SYSID_MYGCS, never the companion's own heartbeat ------------------

def _heartbeat(mav_type: int):
    return M.MAVLink_heartbeat_message(mav_type, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)


def test_the_emulators_gcs_contact_is_only_sysid_mygcs():
    from lab.campaign.trial import Wire
    from companion.mavlink.heartbeat import companion_heartbeat
    from sitl.emulator import Emulator, EmulatorConfig
    from sitl_harness import REPO

    emu = Emulator(EmulatorConfig(mission_file=REPO / MISSION, seed=1))
    wire = Wire()
    emu.handle(wire(companion_heartbeat(), (1, 191)))       # ours: vehicle id, component 191
    emu.handle(wire(_heartbeat(M.MAV_TYPE_GCS), (254, 190)))  # a GCS that is not SYSID_MYGCS (255)
    assert emu.ap.gcs_last_s is None
    emu.handle(wire(_heartbeat(M.MAV_TYPE_GCS), (255, 190)))
    assert emu.ap.gcs_last_s == emu.ap.now_s


def test_the_companions_heartbeats_do_not_hold_off_the_gcs_failsafe():
    from lab.campaign.trial import Wire
    from companion.mavlink.heartbeat import companion_heartbeat
    from sitl.emulator import Emulator, EmulatorConfig
    from sitl_harness import REPO

    emu = Emulator(EmulatorConfig(mission_file=REPO / MISSION, seed=1))  # FS_GCS_ENABLE 2, FS_GCS_TIMEOUT 5 s
    wire = Wire()
    emu.handle(wire(_heartbeat(M.MAV_TYPE_GCS), (255, 190)))  # the GCS was there once ...
    assert emu.ap.arm(force=True)
    texts: list[str] = []
    beat = 0.0
    while emu.time_s < 8.0 and emu.ap.armed:
        if emu.time_s >= beat:  # ... then only the companion, at 1 Hz
            emu.handle(wire(companion_heartbeat(), (1, 191)))
            beat += 1.0
        texts += [m.text for m in emu.step() if m.get_type() == "STATUSTEXT"]
    assert "GCS Failsafe" in texts and not emu.ap.armed


def test_a_bad_on_link_loss_is_a_one_line_error():
    from cli_harness import run_cli
    from sitl_harness import REPO

    r = run_cli("run", "--on-link-loss", "later", "--no-log", cwd=REPO)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--on-link-loss" in r.stderr, r.stderr
