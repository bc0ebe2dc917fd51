"""The seeded map generator: same seed, same map; every map has a path; tuning and test sets apart."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.errors import PlanningError
from companion.planning.astar import plan_astar
from companion.planning.mapgen import KINDS, MAX_SIDE, MIN_SIDE, TEST_SEEDS, TRAIN_SEEDS, generate_map, map_set


def test_same_seed_same_map():
    a, b = generate_map(1234), generate_map(1234)
    assert np.array_equal(a.grid.occupied, b.grid.occupied)
    assert (a.start, a.goal, a.kind, a.optimum) == (b.start, b.goal, b.kind, b.optimum)
    assert not np.array_equal(a.grid.occupied, generate_map(1235).grid.occupied)


@pytest.mark.parametrize("kind", KINDS)
def test_every_map_has_a_path_and_far_apart_endpoints(kind):
    for seed in range(20):
        m = generate_map(seed, kind)
        assert m.kind == kind
        assert MIN_SIDE <= m.grid.rows <= MAX_SIDE and MIN_SIDE <= m.grid.cols <= MAX_SIDE
        assert m.optimum == pytest.approx(plan_astar(m.grid, m.start, m.goal).length)  # A* reaches the goal
        diagonal = math.hypot(m.grid.rows - 1, m.grid.cols - 1)
        assert math.hypot(m.goal[0] - m.start[0], m.goal[1] - m.start[1]) >= 0.6 * diagonal
        if kind == "random":
            assert 0.08 <= m.grid.occupied.mean() <= 0.40


def test_trap_maps_hold_a_trap_on_the_straight_line():
    # the straight start-goal line crosses an obstacle on every trap map: the optimum is no line
    for seed in range(10):
        m = generate_map(seed, "trap")
        straight = math.hypot(m.goal[0] - m.start[0], m.goal[1] - m.start[1])
        assert m.optimum > straight * 1.03


def test_tuning_and_test_sets_are_disjoint_and_at_least_50_maps_each():
    assert len(TRAIN_SEEDS) >= 50 and len(TEST_SEEDS) >= 50
    assert not set(TRAIN_SEEDS) & set(TEST_SEEDS)
    train, test = map_set("train", 8), map_set("test", 8)
    assert [m.seed for m in train] == list(TRAIN_SEEDS[:8]) and [m.seed for m in test] == list(TEST_SEEDS[:8])
    seen = {m.grid.occupied.tobytes() for m in train}
    assert not any(m.grid.occupied.tobytes() in seen for m in test)
    assert {m.kind for m in map_set("train", 50)} == set(KINDS)


@pytest.mark.parametrize("call", [lambda: generate_map(-1), lambda: generate_map(1, "maze"),
                                  lambda: map_set("validation"), lambda: map_set("train", 0)])
def test_bad_requests_are_refused(call):
    with pytest.raises(PlanningError):
        call()
