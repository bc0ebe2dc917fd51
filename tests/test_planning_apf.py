"""Potential field: fields as in the paper's equations, descent, honest deadlock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.errors import PlanningError
from companion.planning.apf import ApfParams, plan_apf, potential_field, resultant_force
from companion.planning.grid import make_grid, validate_path

VARIANTS = ("classic", "improved")


def _trap_grid():
    """20x20, start bottom-left, goal top-right, a cup open to the start on the diagonal."""
    occ = np.zeros((20, 20), dtype=bool)
    occ[6, 6:13] = True  # north wall of the cup
    occ[6:13, 12] = True  # east wall of the cup
    return make_grid(occ)


@pytest.mark.parametrize("variant", VARIANTS)
def test_reaches_goal_on_open_map(variant):
    occ = np.zeros((15, 15), dtype=bool)
    occ[3:5, 2:4] = True  # off the straight line, only bends nothing
    grid = make_grid(occ)
    res = plan_apf(grid, (14, 0), (0, 14), ApfParams(variant=variant))
    assert res.success and res.algorithm == "apf"
    validate_path(grid, res.path, (14, 0), (0, 14))
    assert res.length == pytest.approx(14 * math.sqrt(2))


@pytest.mark.parametrize("variant", VARIANTS)
def test_deadlocks_in_concave_trap(variant):
    res = plan_apf(_trap_grid(), (19, 0), (0, 19), ApfParams(variant=variant))
    assert not res.success
    assert res.path == () and math.isinf(res.length)
    r, c = res.deadlock_cell
    assert 6 < r < 13 and 6 <= c < 12  # inside the cup
    assert res.message == f"deadlock in a local minimum at {r},{c}"


def test_attraction_alone_far_from_obstacles():
    grid = make_grid(np.zeros((10, 10), dtype=bool))
    f = resultant_force(grid, (0, 9), ApfParams(zeta=2.0, variant="classic"))
    assert f.shape == (10, 10, 2)
    assert f[9, 0] == pytest.approx([2.0 * -9, 2.0 * 9])  # zeta * (G - P), (d_row, d_col)
    assert (f[0, 9] == 0).all()


def test_classic_repulsion_matches_eq8():
    occ = np.zeros((9, 9), dtype=bool)
    occ[4, 4] = True
    grid = make_grid(occ)
    params = ApfParams(zeta=1.0, eta=10.0, d0=3.0, variant="classic")
    f = resultant_force(grid, (4, 8), params)
    # Cell (4, 2): obstacle 2 cells east, goal 6 cells east.
    rep = 10.0 * (1 / 2 - 1 / 3) / 2**2  # pushes west (-col)
    assert f[4, 2] == pytest.approx([0.0, 6.0 - rep])
    assert (f[4, 4] == 0).all()  # nothing on obstacle cells


def test_improved_repulsion_matches_eq15_and_vanishes_at_goal():
    occ = np.zeros((9, 9), dtype=bool)
    occ[4, 4] = True
    grid = make_grid(occ)
    params = ApfParams(zeta=1.0, eta=2.0, d0=3.0, variant="improved")
    f = resultant_force(grid, (4, 8), params)
    rep = 2.0 * 6**2 * math.exp(-(2**2))
    assert f[4, 2] == pytest.approx([0.0, 6.0 - rep])
    # An obstacle just beyond the goal (goal 2,2, obstacle 2,1, cell 2,3 one east of the goal):
    # the d(P,G)^2 factor keeps the pull dominant; the classic law pushes the vehicle away.
    occ2 = np.zeros((5, 5), dtype=bool)
    occ2[2, 1] = True
    g2 = make_grid(occ2)
    near_goal_improved = resultant_force(g2, (2, 2), ApfParams(variant="improved", eta=1.0))[2, 3]
    near_goal_classic = resultant_force(g2, (2, 2), ApfParams(variant="classic", eta=30.0))[2, 3]
    assert near_goal_improved[1] < 0  # towards the goal (west)
    assert near_goal_classic[1] > 0  # pushed east, away from the goal


def test_potential_is_infinite_on_obstacles():
    field = potential_field(_trap_grid(), (0, 19))
    assert np.isinf(field.potential[6, 6]) and np.isfinite(field.potential[0, 0])
    assert field.obstacle_distance[6, 5] == 1.0


def test_bad_params_raise():
    with pytest.raises(PlanningError, match="variant"):
        ApfParams(variant="fancy")
    with pytest.raises(PlanningError, match="d0"):
        ApfParams(d0=0)
