"""Worlds that differ from the map (issue 25): ``[world]`` in mission files, the emulator's truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exec_harness import fly_guided_until_collision, route_for
from sitl_harness import REPO

from companion.errors import MissionFileError
from companion.mission.spec import load_mission
from companion.mission.world import hidden_cells
from sitl.emulator import Emulator, EmulatorConfig
from sitl.world_unknown import UnknownWorld

WALL = "missions/unknown-wall.toml"
UNKNOWN_MISSIONS = ("unknown-wall", "unknown-diver", "unknown-harbour")


@pytest.mark.parametrize("name", UNKNOWN_MISSIONS)
def test_the_straight_plan_on_the_companions_map_runs_into_an_unknown_obstacle(name):
    spec = load_mission(name)
    world = UnknownWorld(spec.world)
    route, _ = route_for(f"missions/{name}.toml")
    pts = np.array([w[:2] for w in route.waypoints_ned])
    # Sample the planned polyline every 5 cm: some point of it lies inside an obstacle the map lacks
    # (for the diver: somewhere on its path, at some time).
    samples = np.concatenate([np.linspace(a, b, int(np.hypot(*(b - a)) / 0.05) + 2) for a, b in zip(pts, pts[1:])])
    times = np.arange(0.0, 120.0, 0.5) if world.moving else [0.0]
    hits = 0
    for t in times:
        world.time_s = t
        hits += sum(world.clearance_m(n, e) == 0.0 for n, e in samples)
    assert hits > 0


def test_the_emulator_counts_a_collision_with_the_unmapped_wall():
    s = fly_guided_until_collision(WALL, 90.0).emu.summary()
    assert s["collisions"] >= 1
    hit = next(ev for ev in s["events"] if ev["kind"] == "collision")
    assert abs(hit["east_m"] - 20.0) < 1.0 and 10.0 - 0.5 < hit["north_m"] < 20.0 + 0.5  # at the wall


def test_a_moving_obstacle_follows_its_path_back_and_forth():
    o = load_mission("unknown-diver").world.unknown[0]
    assert o.moving and o.centre_at(0.0) == (24.0, 20.0)
    assert o.centre_at(10.0) == pytest.approx((21.0, 20.0))        # 0.3 m/s south
    assert o.centre_at(60.0) == pytest.approx((6.0, 20.0))         # the far end after 18 m
    assert o.centre_at(70.0) == pytest.approx((9.0, 20.0))         # and back


def test_the_emulator_sees_the_diver_where_it_is_at_the_time():
    emu = Emulator(EmulatorConfig(mission_file=REPO / "missions/unknown-diver.toml"))
    w = emu.sim.world
    emu.unknown.time_s = 30.0  # the diver at north 15 m, east 20 m
    assert w.clearance_m(15.0, 20.0) == 0.0
    assert w.clearance_m(15.0, 21.0) == pytest.approx(0.6)
    emu.unknown.time_s = 0.0
    assert w.clearance_m(15.0, 21.0) > 5.0


def test_a_low_obstacle_counts_only_for_a_vehicle_below_its_top(tmp_path):
    m = _mission(tmp_path, '[[world.unknown]]\nshape = "cylinder"\nnorth_m = 5.0\neast_m = 5.0\nradius_m = 1.0\n'
                           'top_depth_m = 4.0\n')
    world = UnknownWorld(load_mission(m).world, half_height_m=0.13, radius_m=0.37)
    world.depth_m = 2.0
    # Over its top: the hull's gap is the height above it (1.87 m), never a collision.
    assert world.clearance_m(5.0, 5.0) - 0.37 == pytest.approx(4.0 - 2.13)
    assert world.clearance_m(5.0, 9.0) - 0.37 == pytest.approx(math.hypot(3.0 - 0.37, 1.87))
    world.depth_m = 4.0
    assert world.clearance_m(5.0, 5.0) == 0.0


def test_unknown_share_hides_whole_obstacles_from_the_companion_only(tmp_path):
    m = _mission(tmp_path, "[world]\nunknown_share = 0.5\nunknown_seed = 3\n", map_name="scene-1")
    spec = load_mission(m)
    full = spec.true_grid().occupied
    known = spec.load_grid().occupied
    assert known.sum() < full.sum() and not (known & ~full).any()
    share = 1.0 - known.sum() / full.sum()
    assert 0.4 <= share <= 0.7  # whole pillars: the share is reached to the next pillar
    assert (hidden_cells(full, 0.5, 3) == (full & ~known)).all()
    emu = Emulator(EmulatorConfig(mission_file=m))
    assert (emu.sim.world.grid.occupied == full).all()  # the emulator keeps every obstacle


@pytest.mark.parametrize("body, words", [
    ('[[world.unknown]]\nshape = "cone"\nnorth_m = 1.0\neast_m = 1.0\n', "'shape' must be one of box, cylinder"),
    ('[[world.unknown]]\nshape = "box"\nnorth_m = 1.0\neast_m = 1.0\nsize_north_m = 1.0\n', "missing 'size_east_m'"),
    ('[[world.unknown]]\nshape = "cylinder"\npath = [[1.0, 1.0]]\nradius_m = 1.0\nspeed_m_s = 0.3\n',
     "'path' must be two or more"),
    ('[[world.unknown]]\nshape = "cylinder"\nnorth_m = 1.0\neast_m = 1.0\nradius = 1.0\n', "unknown key 'radius'"),
    ("[world]\nunknown_share = 1.5\n", "'unknown_share' must be 0..1"),
    ("[world.seabed]\ndepth_m = -3.0\n", "'depth_m' must be positive"),
])
def test_a_bad_world_table_is_one_clear_error(tmp_path, body, words):
    with pytest.raises(MissionFileError, match=words.replace("(", r"\(").replace("[", r"\[")):
        load_mission(_mission(tmp_path, body))


def test_a_sloping_seabed_gives_the_depth_under_each_point():
    seabed = load_mission("unknown-harbour").world.seabed
    assert seabed.depth_at(0.0, 10.0) == pytest.approx(3.0)
    assert seabed.depth_at(20.0, 10.0) == pytest.approx(5.0)


def _mission(tmp_path, world: str, map_name: str = "scene-2"):
    text = (REPO / f"missions/{map_name}.toml").read_text().replace('map = "maps/', f'map = "{REPO}/missions/maps/')
    p = tmp_path / "m.toml"
    p.write_text(text + "\n" + world)
    return p
