"""Depth on the plan (issue 25, 2.5-D): over a charted low wreck rather than round it, keeping the
danger gap above its deck and the minimum altitude above the seabed; mission items and setpoints
carry the planned depths; the emulator counts the wreck for a vehicle below its deck."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from exec_harness import Lockstep, fly_guided_until_collision, route_for
from sitl_harness import REPO

from companion.errors import MissionFileError
from companion.executors.auto import AutoExecutor
from companion.executors.base import ExecutorSettings, Route
from companion.executors.guided import GuidedExecutor
from companion.mission.depth import allowed_depth
from companion.mission.items import items_for_mission
from companion.mission.spec import load_mission
from companion.routes import RoutePlanner

WRECK = "missions/wreck.toml"
DECK_LIMIT = 4.0 - 0.5 - 0.12 - 0.13  # the deck less the danger gap, the safety margin and half the height


def _route(spec, *, auto: bool):
    _, wp = RoutePlanner(spec).make_plan(spec.start, spec.goal, spec.cruise_depth_m)
    return Route(waypoints_ned=tuple((w.north_m, w.east_m, w.depth_m) for w in wp.waypoints),
                 acceptance_radius_m=spec.acceptance_radius_m, cruise_speed_m_s=spec.cruise_speed_m_s,
                 items=tuple(items_for_mission(wp, spec)) if auto else ()), wp


def test_the_plan_climbs_over_the_wreck_instead_of_going_round():
    spec = load_mission(WRECK)
    _, over = _route(spec, auto=False)
    depths = [w.depth_m for w in over.waypoints]
    assert min(depths) == pytest.approx(DECK_LIMIT, abs=0.01) and depths[0] == depths[-1] == 5.0
    assert max(abs(w.north_m - 15.25) for w in over.waypoints) < 0.01  # straight across
    round_spec = dataclasses.replace(spec, pass_over=False)
    _, around = _route(round_spec, auto=False)
    assert around.length_m > over.length_m + 3.0 and {w.depth_m for w in around.waypoints} == {5.0}


def test_mission_items_carry_the_planned_depths():
    spec = load_mission(WRECK)
    route, wp = _route(spec, auto=True)
    nav = [it for it in route.items[2:]]
    assert [round(-it.z, 3) for it in nav] == [round(w.depth_m, 3) for w in wp.waypoints]


@pytest.mark.parametrize("mode", ["guided", "auto"])
def test_a_flight_over_the_wreck_keeps_the_gap_above_its_deck(mode):
    spec = load_mission(WRECK)
    route, _ = _route(spec, auto=mode == "auto")
    ls = Lockstep(WRECK)
    ls.origin = spec.origin
    over_deck: list[float] = []
    norths: list[float] = []

    def watch():
        n, e, d = ls.emu.sim._eta[:3]
        norths.append(n)
        if 18.0 <= e <= 22.0 and abs(n - 15.0) < 6.0:
            over_deck.append(d)

    ls.on_step = watch
    cls = GuidedExecutor if mode == "guided" else AutoExecutor
    ex = cls(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
             settings=ExecutorSettings(mission_timeout_s=200.0))
    ls.start(ex)
    ls.run(220.0)
    s = ls.emu.summary()
    assert ex.outcome.success, ex.outcome
    assert (s["collisions"], s["dangerous_passes"]) == (0, 0), s["events"]
    assert over_deck and max(over_deck) < DECK_LIMIT + 0.3
    assert max(abs(n - 15.25) for n in norths) < 1.5  # straight over it, not round (8 m off the line)


def test_at_the_cruise_depth_the_straight_route_hits_the_wreck():
    route, _ = route_for(WRECK)  # A* at one depth, 5 m: below the deck
    assert {w[2] for w in route.waypoints_ned} == {5.0}
    assert fly_guided_until_collision(WRECK).emu.summary()["collisions"] >= 1


def test_min_altitude_keeps_the_plan_off_a_shoaling_seabed(tmp_path):
    text = (REPO / WRECK).read_text().replace('map = "maps/', f'map = "{REPO}/missions/maps/')
    text = text.replace("[world.seabed]\ndepth_m = 7.0", "[world.seabed]\ndepth_m = 2.0\nslope_east = 0.2")
    p = tmp_path / "shoal.toml"
    p.write_text(text)
    spec = load_mission(p)
    allowed = allowed_depth(spec)
    # 2 m deep at the west end, 10 m at the east: 1 m altitude and half the height off it, then a ramp.
    row = spec.rows - 1 - int(15.25 / 0.5)
    assert allowed[row, 0] == pytest.approx(2.0 + 0.05 - 1.0 - 0.13, abs=0.01)
    assert allowed[row, -1] > 5.0
    _, wp = RoutePlanner(spec).make_plan(spec.start, spec.goal, spec.cruise_depth_m)
    seabed = spec.world.seabed
    for w in wp.waypoints:
        assert w.depth_m <= seabed.depth_at(w.north_m, w.east_m) - 1.0 + 0.3  # the altitude kept (a cell's slope)


def test_a_moving_charted_obstacle_is_refused(tmp_path):
    text = (REPO / WRECK).read_text().replace('map = "maps/', f'map = "{REPO}/missions/maps/')
    text = text.replace('north_m = 15.0\neast_m = 20.0\nsize_north_m = 14.0',
                        'path = [[15.0, 20.0], [10.0, 20.0]]\nspeed_m_s = 0.2\nsize_north_m = 14.0')
    p = tmp_path / "m.toml"
    p.write_text(text)
    with pytest.raises(MissionFileError, match="a charted obstacle cannot move"):
        load_mission(p)
    assert np.isfinite(allowed_depth(load_mission(WRECK))).all()
