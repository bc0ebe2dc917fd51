"""The pure answer to a ground station's command to component 191 (companion.gcs_commands)."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as M

from companion.gcs_commands import answer, goal_of

GOAL = (33.81, -118.39, 2.0)


def _never(lat, lon, depth):
    return None


def test_a_good_goal_is_accepted_and_flown_at_its_depth_or_the_cruise_depth():
    r = answer(M.MAV_CMD_USER_1, GOAL, refusal=_never, flying=False)
    assert r.result == M.MAV_RESULT_ACCEPTED and r.fly == GOAL and "planning" in r.text
    nan = answer(M.MAV_CMD_USER_1, (33.81, -118.39, math.nan), refusal=_never, flying=False)
    assert nan.fly == (33.81, -118.39, None)


def test_a_bad_goal_is_denied_with_the_planners_reason_even_while_flying():
    r = answer(M.MAV_CMD_USER_1, GOAL, refusal=lambda *g: "depth 5000 m is below the limit", flying=True)
    assert r.result == M.MAV_RESULT_DENIED and r.fly is None and "5000" in r.text


def test_a_good_goal_while_flying_is_temporarily_rejected():
    r = answer(M.MAV_CMD_USER_1, GOAL, refusal=_never, flying=True)
    assert r.result == M.MAV_RESULT_TEMPORARILY_REJECTED and r.fly is None


def test_without_a_mission_a_goal_is_denied():
    assert answer(M.MAV_CMD_USER_1, GOAL, refusal=None, flying=False).result == M.MAV_RESULT_DENIED


def test_user2_aborts_only_a_running_flight_and_others_are_unsupported():
    assert answer(M.MAV_CMD_USER_2, GOAL, refusal=_never, flying=True).abort
    idle = answer(M.MAV_CMD_USER_2, GOAL, refusal=_never, flying=False)
    assert idle.result == M.MAV_RESULT_ACCEPTED and not idle.abort and "nothing running" in idle.text
    assert answer(M.MAV_CMD_USER_3, GOAL, refusal=_never, flying=False).result == M.MAV_RESULT_UNSUPPORTED


def test_goals_come_from_command_long_and_command_int():
    long = M.MAVLink_command_long_message(1, 191, M.MAV_CMD_USER_1, 0, 0, 0, 0, 0, 33.81, -118.39, 2.5)
    cint = M.MAVLink_command_int_message(1, 191, 0, M.MAV_CMD_USER_1, 0, 0, 0, 0, 0, 0, 338100000, -1183900000, 2.5)
    assert goal_of(long) == (33.81, -118.39, 2.5)
    assert goal_of(cint) == (33.81, -118.39, 2.5)


def test_the_companion_takes_its_links_and_answers_a_gcs_over_them():
    """Companion(config, links=...) routes over links it is given (in-memory pairs here)."""
    import threading
    import time

    from companion.config import CompanionConfig
    from companion.mavlink.link import memory_pair
    from companion.runtime import Companion

    master, autopilot = memory_pair("master", "autopilot")
    gcs, station = memory_pair("gcs", "station")
    c = Companion(CompanionConfig(gcs=()), links=[master, gcs], log=lambda text: None)
    worker = threading.Thread(target=c.run, daemon=True)
    worker.start()
    mav = M.MAVLink(None, 255, 190)
    try:
        station.send(bytes(M.MAVLink_command_long_message(1, 191, M.MAV_CMD_USER_2, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)))
        acks = []
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and not acks:
            acks += [m for _, m, _, _ in station.read() if m.get_type() == "COMMAND_ACK"]
            time.sleep(0.02)
        assert acks and acks[0].command == M.MAV_CMD_USER_2 and acks[0].result == M.MAV_RESULT_ACCEPTED
    finally:
        c.stop()
        worker.join(5)
        autopilot.close()
        station.close()
