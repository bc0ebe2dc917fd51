"""Planner dispatch by name and mission [planner] keys -> parameters (A* and APF only)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.errors import PlanningError
from companion.planning.apf import ApfParams
from companion.planning.grid import make_grid
from companion.planning.registry import build_params, plan


def test_dispatch_by_name():
    grid = make_grid(np.zeros((6, 6), dtype=bool))
    assert plan(grid, (5, 0), (0, 5), "astar").algorithm == "astar"
    assert plan(grid, (5, 0), (0, 5), "apf").algorithm == "apf"


def test_shared_keys_are_ignored_by_planners_without_them():
    params = {"seed": 3, "ants": 40, "iterations": 100, "algorithm": "apf"}
    assert build_params("apf", params) == ApfParams()
    assert build_params("astar", params) is None


def test_top_level_field_and_own_table_apply():
    p = build_params("apf", {"d0": 4.0, "apf": {"variant": "classic", "eta": 5.0}})
    assert (p.d0, p.variant, p.eta) == (4.0, "classic", 5.0)


def test_unknown_keys_are_named():
    with pytest.raises(PlanningError, match="'alhpa'"):
        build_params("apf", {"alhpa": 1.0})
    with pytest.raises(PlanningError, match="unknown parameter 'gain' for planner apf"):
        build_params("apf", {"apf": {"gain": 1.0}})


def test_wrong_kind_of_value_is_named():
    with pytest.raises(PlanningError, match="'d0'"):
        build_params("apf", {"d0": "far"})
    with pytest.raises(PlanningError, match="seed"):
        plan(make_grid(np.zeros((3, 3), dtype=bool)), (0, 0), (2, 2), "apf", params={"seed": -1})


def test_unknown_algorithm():
    with pytest.raises(PlanningError, match="unknown algorithm 'dijkstra'"):
        build_params("dijkstra")
