"""APF-AC's sparse pheromone store plans exactly what the dense table plans, and stores less."""

from __future__ import annotations

import numpy as np
import pytest

from companion.errors import PlanningError
from companion.mission.spec import load_mission
from companion.planning.apf_ac import ApfAcParams, plan_apf_ac
from companion.planning.colony import build_graph
from companion.planning.grid import make_grid
from companion.planning.pheromone import DensePheromone, SparsePheromone
from companion.planning.registry import plan

from conftest import MISSIONS


@pytest.fixture(scope="module")
def complex30():
    m = load_mission(MISSIONS / "complex-30.toml")
    return m.load_grid(), m.start, m.goal


def _pockets():
    """A 40 x 40 map of dead-end pockets: many ants get lost, so rows are made, grown and released."""
    occ = np.zeros((40, 40), dtype=bool)
    for c in range(3, 37, 4):
        occ[2:36, c] = True
        occ[2, c:c + 3] = True
    return make_grid(occ), (39, 0), (0, 39)


def _both(grid, start, goal, **kw):
    out = []
    for store in ("dense", "sparse"):
        stats: dict = {}
        r = plan_apf_ac(grid, start, goal, ApfAcParams(pheromone=store, **kw), np.random.default_rng(5),
                        store_stats=stats)
        out.append((r, stats))
    return out


def _same_plan(a, b):
    assert (a.path, a.length, a.lost_ants, a.ant_steps, a.convergence_iteration) == \
           (b.path, b.length, b.lost_ants, b.ant_steps, b.convergence_iteration)
    assert a.best_length_per_iteration == b.best_length_per_iteration
    assert a.iteration_best_length == b.iteration_best_length


@pytest.mark.parametrize("local_update", ["ant", "iteration"])
def test_the_sparse_store_plans_what_the_dense_one_plans(complex30, local_update):
    (d, _), (s, _) = _both(*complex30, iterations=40, local_update=local_update)
    assert d.lost_ants > 0  # the punishment path ran too
    _same_plan(d, s)


def test_the_sparse_store_keeps_fewer_cells_where_ants_get_lost():
    grid, start, goal = _pockets()
    (d, ds), (s, ss) = _both(grid, start, goal, iterations=40)
    _same_plan(d, s)
    assert d.lost_ants > 0  # the punishment path ran: rows were made for lost walks
    n1 = grid.rows * grid.cols + 1
    assert ds == {"store": "dense", "cells": n1, "peak_rows": n1, "peak_bytes": 4 * 8 * 8 * n1}  # 4 tables
    assert ss["store"] == "sparse" and ss["cells"] == n1 and set(ss) == set(ds)
    assert 0 < ss["peak_rows"] < ds["peak_rows"] and ss["peak_bytes"] < ds["peak_bytes"]


def _tiny_stores():
    grid = make_grid(np.zeros((3, 4), dtype=bool))
    graph = build_graph(grid, (0, 0), (2, 3))
    rng = np.random.default_rng(1)
    cell_tau = 1.0 + rng.random(graph.done)  # an uneven start, like STEP 3's ellipse
    tau = graph.per_move(cell_tau.reshape(3, 4), fill=1.0)
    tau[graph.done] = 1.0
    dense = DensePheromone(tau)
    sparse = SparsePheromone(graph.neighbour, graph.done, np.append(cell_tau, 1.0), 1.0, batch=False, capacity=1)
    return graph, dense, sparse


def test_a_sparse_update_is_the_dense_update_bit_for_bit():
    graph, dense, sparse = _tiny_stores()
    params = ApfAcParams(rho=0.3, tau_min=0.001)
    assert np.array_equal(np.where(graph.legal, sparse.dense(), 0), np.where(graph.legal, dense.dense(), 0))
    path = (np.array([0, 1, 2]), np.array([2, 2, 3]))
    for it in range(30):
        elite = [(path, 0.7)] if it < 3 else []
        if it == 1:
            elite.append(((np.array([4, 5]), np.array([2, 0])), -0.4))
        for store in (dense, sparse):
            store.update(params, True, elite)
        assert np.array_equal(sparse.dense()[:-1][graph.legal[:-1]], dense.dense()[:-1][graph.legal[:-1]]), it


def test_rows_back_at_the_background_are_released():
    graph, _, sparse = _tiny_stores()
    params = ApfAcParams(rho=0.3, tau_min=0.001)
    sparse.update(params, True, [((np.array([0, 1]), np.array([2, 2])), 0.5)])
    assert sparse.n_rows == 2  # grown from one row
    for _ in range(40):  # 0.7^40: everything down at tau_min, the background too
        sparse.update(params, True, [])
    assert sparse.n_rows == 0 and np.all(sparse.slot == -1)
    assert np.all(sparse.dense() == 0.001)


def test_the_store_is_a_planner_parameter():
    grid, start, goal = _pockets()
    r = plan(grid, start, goal, "apf-ac", seed=1, params={"pheromone": "sparse", "iterations": 5})
    assert r.ant_steps > 0
    with pytest.raises(PlanningError, match="pheromone must be one of dense, sparse"):
        ApfAcParams(pheromone="csr")
