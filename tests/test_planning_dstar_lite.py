"""D* Lite (companion/planning/dstar_lite.py): every path is as short as A*'s on the same grid,
after the grid changed and the start moved; a change the path does not depend on costs nothing."""

from __future__ import annotations

import numpy as np
import pytest

from companion.errors import NoPathError
from companion.planning.astar import plan_astar
from companion.planning.dstar_lite import DStarLite, plan_dstar_lite
from companion.planning.grid import make_grid, validate_path


def _grid(rng, shape=(30, 30), density=0.2):
    occ = rng.random(shape) < density
    occ[0, 0] = occ[-1, -1] = False
    return make_grid(occ)


@pytest.mark.parametrize("seed", range(8))
def test_as_short_as_astar_after_changes_and_moves(seed):
    rng = np.random.default_rng(seed)
    grid = _grid(rng)
    start, goal = (0, 0), (29, 29)
    try:
        ref = plan_astar(grid, start, goal)
    except NoPathError:
        pytest.skip("no path on this random map")
    d = DStarLite(grid, start, goal)
    res = d.plan()
    validate_path(grid, res.path, start, goal)
    assert res.length == pytest.approx(ref.length)
    occ = grid.occupied.copy()
    for _ in range(5):
        # Walk a few cells along the path, then new obstacles appear (and some vanish).
        start = res.path[min(3, len(res.path) - 1)]
        flip = rng.random(occ.shape) < 0.03
        occ = occ ^ flip
        occ[start] = occ[goal] = False
        grid = make_grid(occ)
        d.update(grid, start)
        try:
            ref = plan_astar(grid, start, goal)
        except NoPathError:
            with pytest.raises(NoPathError):
                d.plan()
            return
        res = d.plan()
        validate_path(grid, res.path, start, goal)
        assert res.length == pytest.approx(ref.length)


def test_a_change_away_from_the_path_costs_no_expansion_and_one_on_it_is_repaired_exactly():
    rng = np.random.default_rng(1)
    occ = rng.random((100, 100)) < 0.15
    occ[50, 0] = occ[50, 99] = False
    d = DStarLite(make_grid(occ), (50, 0), (50, 99))
    first = d.plan()
    occ[5:8, 5:8] = True  # far from the path: nothing the start's cost depends on
    before = d.expansions
    d.update(make_grid(occ), first.path[3])
    again = d.plan()
    assert d.expansions == before and again.path == first.path[3:]
    occ[40:60, 70] = True  # a wall across the path
    d.update(make_grid(occ), again.path[5])
    res = d.plan()
    assert res.length == pytest.approx(plan_astar(make_grid(occ), again.path[5], (50, 99)).length)
    assert all(c[1] != 70 or not 40 <= c[0] < 60 for c in res.path)


def test_one_off_search_refuses_a_blocked_start():
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 2] = True
    with pytest.raises(Exception, match="start 2,2 is inside an obstacle"):
        plan_dstar_lite(make_grid(occ), (2, 2), (4, 4))
