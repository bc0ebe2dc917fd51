"""Cell path -> waypoints: collinear drop, line-of-sight shortcut, clearance, frames."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from companion.errors import PlanningError
from companion.mission.spec import load_mission
from companion.planning.astar import plan_astar
from companion.planning.geo import GeoOrigin, cell_to_ned
from companion.planning.grid import make_grid
from companion.planning.waypoints import (
    drop_collinear,
    line_of_sight,
    make_waypoints,
    polyline_clearance,
    supercover,
)

HOME = GeoOrigin(lat_deg=33.810313, lon_deg=-118.393867)
MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def test_drop_collinear_keeps_only_turns():
    path = [(5, 0), (5, 1), (5, 2), (4, 3), (3, 4), (2, 4), (1, 4)]
    assert drop_collinear(path) == [(5, 0), (5, 2), (3, 4), (1, 4)]


def test_supercover_includes_corner_contacts():
    cells = {tuple(c) for c in supercover((0, 0), (2, 2)).tolist()}
    # The diagonal passes exactly through the corners shared with (1,0), (0,1), (2,1), (1,2).
    assert cells == {(0, 0), (1, 1), (2, 2), (1, 0), (0, 1), (2, 1), (1, 2)}
    assert {tuple(c) for c in supercover((0, 0), (0, 3)).tolist()} == {(0, 0), (0, 1), (0, 2), (0, 3)}


def test_diagonal_shortcut_blocked_by_corner_contact():
    occ = np.zeros((3, 3), dtype=bool)
    occ[1, 0] = True  # touches the diagonal (0,0)-(2,2) only at a corner
    assert not line_of_sight(make_grid(occ), (0, 0), (2, 2))


def test_open_map_staircase_becomes_one_segment():
    grid = make_grid(np.zeros((10, 10), dtype=bool))
    path = [(9, 0), (9, 1), (8, 2), (8, 3), (7, 4), (7, 5), (6, 6)]
    plan = make_waypoints(grid, path, depth_m=2.0)
    assert plan.cells == ((9, 0), (6, 6))
    assert plan.turns == 0
    assert plan.length_m == pytest.approx(math.hypot(3, 6))
    assert math.isinf(plan.min_clearance_m)  # no obstacles, the border does not count


def test_no_simplify_keeps_every_cell():
    grid = make_grid(np.zeros((10, 10), dtype=bool))
    path = [(9, 0), (9, 1), (8, 2), (8, 3)]
    plan = make_waypoints(grid, path, depth_m=1.0, simplify=False)
    assert plan.cells == tuple(path) and plan.turns == 2


def test_shortcut_never_crosses_obstacle():
    occ = np.zeros((9, 9), dtype=bool)
    occ[2:7, 4] = True
    grid = make_grid(occ)
    res = plan_astar(grid, (4, 0), (4, 8))
    plan = make_waypoints(grid, res.path, depth_m=2.0)
    for a, b in zip(plan.cells, plan.cells[1:]):
        assert line_of_sight(grid, a, b)
    assert plan.min_clearance_m > 0
    assert plan.length_m <= res.length + 1e-9


@pytest.mark.parametrize("mission", ["simple-20", "complex-30", "scene-1", "scene-3"])
def test_shortcut_keeps_inflated_clearance(mission):
    spec = load_mission(MISSIONS / f"{mission}.toml")
    grid = spec.load_grid()
    res = plan_astar(grid, spec.start, spec.goal)
    raw = polyline_clearance(grid, res.path)
    plan = make_waypoints(grid, res.path, depth_m=spec.cruise_depth_m)
    assert len(plan.waypoints) < len(res.path)
    assert plan.min_clearance_m >= min(grid.inflation_m, raw) - 1e-9
    assert plan.length_m <= res.length * grid.cell_size_m + 1e-9


def test_clearance_hand_made_case():
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 2] = True  # square rows 1.5..2.5, cols 1.5..2.5 (cell units)
    grid = make_grid(occ, cell_size_m=0.5)
    # Along row 0: 1.5 cells above the square's north edge -> 0.75 m.
    assert polyline_clearance(grid, [(0, 0), (0, 4)]) == pytest.approx(0.75)
    # (4,0) -> (0,1): closest to the corner (1.5, 1.5) at |(-4,1) x (-2.5,1.5)| / sqrt(17) cells.
    assert polyline_clearance(grid, [(4, 0), (0, 1)]) == pytest.approx(0.5 * 3.5 / math.sqrt(17))
    # A segment through the obstacle has no clearance.
    assert polyline_clearance(grid, [(2, 0), (2, 4)]) == 0.0
    # Single point: distance to the nearest square edge.
    assert polyline_clearance(grid, [(2, 0)]) == pytest.approx(0.75)


def test_waypoint_frames_with_origin():
    grid = make_grid(np.zeros((4, 6), dtype=bool), cell_size_m=0.5, origin=HOME)
    plan = make_waypoints(grid, [(3, 0), (3, 1), (3, 2), (2, 3)], depth_m=2.5)
    first = plan.waypoints[0]
    assert (first.north_m, first.east_m) == cell_to_ned(3, 0, 4, 0.5) == (0.25, 0.25)
    assert first.depth_m == 2.5
    assert first.lat == pytest.approx(HOME.lat_deg + 0.25 / 110_900, abs=1e-7)
    assert first.lon > HOME.lon_deg
    assert set(first.to_json()) >= {"north_m", "east_m", "lat", "lon", "depth_m"}


def test_waypoints_without_origin_have_no_lat_lon():
    grid = make_grid(np.zeros((3, 3), dtype=bool))
    plan = make_waypoints(grid, [(2, 0), (1, 1)], depth_m=0.0)
    assert all(w.lat is None and w.lon is None for w in plan.waypoints)


def test_empty_path_is_an_error():
    with pytest.raises(PlanningError, match="empty path"):
        make_waypoints(make_grid(np.zeros((3, 3), dtype=bool)), [], depth_m=1.0)
