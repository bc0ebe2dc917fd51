"""A*: optimal lengths on the MovingAI scenarios, valid paths, unreachable goals."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from companion.errors import InvalidEndpointError, NoPathError
from companion.planning.astar import distance_to_goal, octile_distance, plan_astar
from companion.planning.grid import load_map, make_grid, path_length, validate_path

# (map, scenario row numbers): rows spread over each file's buckets, short to long.
SCENARIOS = {
    "empty-32-32": (1, 200),
    "random-32-32-20": (3, 150, 300),
    "maze-32-32-2": (0, 100, 250),
    "maze-32-32-4": (5, 300),
    "room-32-32-4": (2, 120, 333),
    "room-64-64-8": (7, 500, 900),
    "random-64-64-20": (11, 700),
    "Berlin_1_256": (0, 400),
}


def _scenario_rows(shared: Path):
    for name, picks in SCENARIOS.items():
        folder = shared / "benchmarks" / "movingai"
        lines = (folder / f"{name}-random-1.scen").read_text().splitlines()[1:]
        for i in picks:
            f = lines[i].split("\t")
            sx, sy, gx, gy = (int(v) for v in f[4:8])
            yield name, folder / f"{name}.map", (sy, sx), (gy, gx), float(f[8])


def test_astar_matches_movingai_optimum(shared_dir):
    grids = {}
    checked = 0
    for name, map_path, start, goal, optimum in _scenario_rows(shared_dir):
        grid = grids.setdefault(name, load_map(map_path))
        res = plan_astar(grid, start, goal)
        assert res.success and res.algorithm == "astar"
        assert res.length == pytest.approx(optimum, abs=1e-6), (name, start, goal)
        validate_path(grid, res.path, start, goal)
        assert path_length(res.path) == pytest.approx(res.length, abs=1e-9)
        checked += 1
    assert checked == 20


def test_distance_to_goal_agrees_with_astar(shared_dir):
    grid = load_map(shared_dir / "benchmarks/movingai/room-32-32-4.map")
    rows = list(_scenario_rows(shared_dir))
    for name, _, start, goal, optimum in rows:
        if name != "room-32-32-4":
            continue
        dist = distance_to_goal(grid, goal)
        assert dist[start] == pytest.approx(optimum, abs=1e-6)
        assert dist[goal] == 0.0
        assert np.isinf(dist[grid.inflated]).all()


def test_open_grid_length_is_octile():
    grid = make_grid(np.zeros((10, 15), dtype=bool))
    res = plan_astar(grid, (9, 0), (2, 14))
    assert res.length == pytest.approx(octile_distance((9, 0), (2, 14)))
    assert len(res.path) == 15


def test_start_equals_goal():
    grid = make_grid(np.zeros((3, 3), dtype=bool))
    res = plan_astar(grid, (1, 1), (1, 1))
    assert res.path == ((1, 1),) and res.length == 0.0


def test_walled_goal_raises_no_path():
    occ = np.zeros((6, 6), dtype=bool)
    occ[1:4, 1:4] = True
    occ[2, 2] = False  # a free cell sealed inside a ring of obstacles
    grid = make_grid(occ)
    with pytest.raises(NoPathError, match="not reachable"):
        plan_astar(grid, (5, 5), (2, 2))
    assert math.isinf(distance_to_goal(grid, (2, 2))[5, 5])


def test_diagonal_gap_is_not_a_passage():
    # Two obstacles touching at a corner seal the top-left cell: no corner cutting.
    occ = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], dtype=bool)
    with pytest.raises(NoPathError):
        plan_astar(make_grid(occ), (2, 2), (0, 0))


def test_blocked_endpoint_raises():
    occ = np.zeros((4, 4), dtype=bool)
    occ[0, 0] = True
    with pytest.raises(InvalidEndpointError, match="start 0,0 is inside an obstacle"):
        plan_astar(make_grid(occ), (0, 0), (3, 3))
    with pytest.raises(InvalidEndpointError, match="goal 4,0 is off the map"):
        plan_astar(make_grid(occ), (3, 3), (4, 0))
