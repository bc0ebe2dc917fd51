"""The paper's APF-AC, equation by equation and STEP by STEP, on tiny maps with hand-computed values;
its fairness against ACO; the compiled kernels against their references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.mission.spec import load_mission
from companion.planning import astar, colony, kernels
from companion.planning.aco import AcoParams, plan_aco
from companion.planning.apf import plan_apf, potential_field
from companion.planning.apf_ac import (
    ApfAcParams,
    angle_term,
    apf_distance,
    distance_term,
    global_update,
    initial_pheromone,
    learn_distances,
    plan_apf_ac,
    printed_decay,
)
from companion.planning.apf_ac_geodesic import geodesic_descent
from companion.planning.astar import plan_astar
from companion.planning.colony import STOP, ColonyRecord, build_graph, walks_from_moves
from companion.planning.grid import MOVE_COST, make_grid, validate_path
from companion.planning.iaco import IacoParams, plan_iaco
from companion.planning.registry import plan

from conftest import MISSIONS

R2 = math.sqrt(2.0)
E, SE, S, W = 2, 3, 4, 6  # move indices (clockwise from north)


def _open(rows, cols):
    return make_grid(np.zeros((rows, cols), dtype=bool))


@pytest.fixture(scope="module")
def complex30():
    m = load_mission(MISSIONS / "complex-30.toml")
    return m.load_grid(), m.start, m.goal


def test_step3_initial_pheromone_is_highest_on_the_start_goal_line():
    grid = _open(3, 3)
    graph = build_graph(grid, (0, 0), (2, 2))
    tau = initial_pheromone(grid, (0, 0), (2, 2), ApfAcParams(tau0=1.0, kappa=1.0), graph)
    # into (1,1): d(S,j) = d(j,G) = sqrt 2, d(S,G) = 2 sqrt 2 -> 1 + 1 = 2
    assert tau[0, SE] == pytest.approx(2.0)
    # into (0,1): d(S,j) = 1, d(j,G) = sqrt 5 -> 1 + 2 sqrt 2 / (1 + sqrt 5)
    assert tau[0, E] == pytest.approx(1.0 + 2 * R2 / (1 + math.sqrt(5)))


def test_eq12_distance_term_as_printed_and_against_the_best_candidate():
    costs = np.array([2.0, 3.0, 5.0, 0, 0, 0, 0, 9.0])
    allowed = np.array([True, True, True, False, False, False, False, False])
    # printed: 1 - c / (2 + 3 + 5)
    assert distance_term(costs, allowed, "printed", 1.0)[:3] == pytest.approx([0.8, 0.7, 0.5])
    # best: 1 / (1 + (c - 2) / 1)
    assert distance_term(costs, allowed, "best", 1.0)[:3] == pytest.approx([1.0, 0.5, 0.25])
    assert distance_term(costs, allowed, "best", 1.0)[7] == 0.0  # tabu / illegal: no weight
    one = np.zeros(8, dtype=bool)
    one[1] = True
    assert distance_term(costs, one, "printed", 1.0)[1] == 1.0  # 1 - 3/3 would block the only move


def test_eq12_decay_as_printed_scales_every_candidate_alike():
    assert printed_decay(1, 100) == pytest.approx(math.exp(99.0))
    assert printed_decay(100, 100) == pytest.approx(1.0)


def test_step4_angle_term_follows_the_resultant_force():
    grid = _open(3, 3)
    graph = build_graph(grid, (0, 0), (2, 2))
    a = angle_term(grid, (2, 2), ApfAcParams(angle_floor=1.0), graph)
    # no obstacles: F = zeta (G - P) points south-east from (0,0)
    assert a[0, SE] == pytest.approx(1.0)
    assert a[0, E] == pytest.approx(((1 + 1 / R2) / 2 + 1) / 2)  # 45 degrees off
    centre = 4  # (1,1): the NW move points against the force
    assert a[centre, 7] == pytest.approx(0.5)  # (0 + 1) / (1 + 1)


def test_eq13_16_field_descent_length_is_lj_g():
    grid = _open(3, 3)
    pf = potential_field(grid, (2, 2), ApfAcParams().apf)
    lg = apf_distance(grid, (2, 2), pf.potential)
    assert lg[0, 0] == pytest.approx(2 * R2)  # two diagonal steps
    assert lg[0, 1] == pytest.approx(R2 + 1)  # diagonal to (1,2), then south
    assert lg[2, 2] == 0.0


def test_eq1_first_move_frequencies_match_the_hand_computed_probabilities():
    grid = _open(3, 3)
    params = ApfAcParams(kappa=1.0, angle_floor=1.0, detour_scale=1.0)
    # by hand: c_SE = sqrt2 + L(1,1) = 2 sqrt2, c_E = c_S = 1 + L(0,1) = 2 + sqrt2
    h_e = 1.0 / (1.0 + (2 + R2 - 2 * R2))
    a_e = ((1 + 1 / R2) / 2 + 1) / 2
    tau_se, tau_e = 2.0, 1.0 + 2 * R2 / (1 + math.sqrt(5))
    w_se, w_e = tau_se * 1.0**8, tau_e * (h_e * a_e) ** 8
    p_se = w_se / (w_se + 2 * w_e)
    graph = build_graph(grid, (0, 0), (2, 2))
    tau = initial_pheromone(grid, (0, 0), (2, 2), params, graph)
    u = np.random.default_rng(1).random((12, 20000)) * (1 - 1e-12)
    moves = np.full((20000, 12), STOP, dtype=np.int8)
    l_field = np.append(apf_distance(grid, (2, 2), potential_field(grid, (2, 2), params.apf).potential).ravel(),
                        np.inf)
    # 20000 ants, no local update (psi = punish = 0) and no STEP 7: every ant sees the same eq. 1
    kernels.apf_ac_iteration(graph.neighbour, MOVE_COST, tau, angle_term(grid, (2, 2), params, graph), l_field, np.full(10, np.inf), 0, 8, 9, u,
                             1.0, 8.0, 1, 1.0, True, False, 0.0, 0.0, 0.001, 20.0, moves,
                             np.zeros(10, dtype=np.int64), np.zeros((10, 8)), np.zeros((10, 8)), 1.0,
                             np.zeros((10, 8)))
    share_se = float(np.mean(moves[:, 0] == SE))
    assert share_se == pytest.approx(p_se, abs=0.01)
    assert share_se < 0.999  # the other two moves do get ants


def _corridor():
    """1 x 3 corridor, start in the middle: east is the goal, west a dead end."""
    grid = _open(1, 3)
    graph = build_graph(grid, (0, 1), (0, 2))
    return grid, graph


def _one_iteration(graph, tau, uniforms, local, learn=True, psi=2.0, punish=1.0):
    ants = uniforms.shape[1]
    moves = np.full((ants, uniforms.shape[0]), STOP, dtype=np.int8)
    s_dist = np.full(graph.done + 1, np.inf)
    reward, pun = np.zeros_like(tau), np.zeros_like(tau)
    out = kernels.apf_ac_iteration(graph.neighbour, MOVE_COST, tau,
                                   np.where(graph.legal, 1.0, 0.0), np.array([2.0, 1.0, 0.0, np.inf]), s_dist,
                                   graph.start, graph.goal, graph.done, uniforms, 1.0, 8.0, 1, 10.0, local, learn,
                                   psi, punish, 0.001, 20.0, moves, np.zeros(graph.done + 1, dtype=np.int64),
                                   reward, pun, 1.0, np.zeros_like(tau))
    return out, moves, s_dist, reward, pun


def test_step6_local_update_ant_by_ant_rewards_and_punishes_before_the_next_ant():
    _, graph = _corridor()
    tau = np.ones((graph.done + 1, 8))
    # ant 0 draws u ~ 1 -> the last allowed move (west, the dead end); ant 1 draws 0 -> east, the goal
    u = np.array([[1 - 1e-12, 0.0]] * 4)
    (steps, arrived, lengths, _), moves, s_dist, _, _ = _one_iteration(graph, tau, u, local=True)
    assert list(arrived) == [False, True] and list(lengths) == [1.0, 1.0]
    assert moves[0, 0] == W and moves[1, 0] == E
    assert tau[1, W] == pytest.approx(0.001)  # eq. 10: 1 - 1/l_m = 0, clipped at tau_min
    assert tau[1, E] == pytest.approx(1.0 + 2.0 / 1.0)  # eq. 9: +Psi/L_k
    assert s_dist[1] == 1.0 and math.isinf(s_dist[0])  # STEP 7: only arrived ants record distances


def test_step6_batch_mode_leaves_tau_for_eq11():
    _, graph = _corridor()
    tau = np.ones((graph.done + 1, 8))
    u = np.array([[1 - 1e-12, 0.0]] * 4)
    _, _, s_dist, reward, pun = _one_iteration(graph, tau, u, local=False)
    assert np.all(tau == 1.0)
    assert reward[1, E] == pytest.approx(2.0) and pun[1, W] == pytest.approx(1.0)
    assert math.isinf(s_dist[1])  # the batch learns after the iteration (learn_distances)


def test_step7_matrix_s_keeps_each_cells_shortest_remaining_length():
    grid = _open(1, 4)
    graph = build_graph(grid, (0, 0), (0, 3))
    walks = walks_from_moves(graph, np.array([[E, E, E]], dtype=np.int8))
    s = np.full(graph.done + 1, np.inf)
    learn_distances(s, walks)
    assert list(s[:4]) == [3.0, 2.0, 1.0, math.inf]


def test_eq3_4_11_and_step8_global_update_by_hand():
    grid = _open(2, 3)
    graph = build_graph(grid, (0, 0), (0, 2))
    # ant A: east, east (length 2); ant B: south-east, north-east (length 2 sqrt 2)
    walks = walks_from_moves(graph, np.array([[E, E], [SE, 1]], dtype=np.int8))
    params = ApfAcParams(rho=0.2, q=1.0, psi=2.0, punish=1.0, elite="iteration", tau_min=0.001)
    tau = np.ones((graph.done + 1, 8))
    record = ColonyRecord(graph, "apf-ac")
    record.add(1, walks)
    global_update(tau, graph, walks, record, params, None)
    # A's edges: 0.8 + Q/2 + Psi/2 (best ant); B's edges: 0.8 + Q/(2 sqrt2) - 1/(2 sqrt2) (worst ant)
    assert tau[0, E] == pytest.approx(0.8 + 0.5 + 1.0)
    assert tau[1, E] == pytest.approx(0.8 + 0.5 + 1.0)
    assert tau[0, SE] == pytest.approx(0.8)
    assert tau[0, S] == pytest.approx(0.8)  # untouched edge: evaporation only


def test_default_apf_ac_gets_what_aco_gets(complex30, monkeypatch):
    grid, start, goal = complex30

    def forbidden(*args, **kwargs):
        raise AssertionError("the default apf-ac must not use the exact distance field")

    monkeypatch.setattr(astar, "distance_to_goal", forbidden)
    from companion.planning import apf_ac as module

    for mod in (module, colony, kernels):  # nor a copy imported by name before the spy was set
        assert not hasattr(mod, "distance_to_goal")
    ours = plan(grid, start, goal, "apf-ac", seed=1, iterations=3)
    aco = plan(grid, start, goal, "aco", seed=1, iterations=3)
    assert ours.step_limit == aco.step_limit == colony.default_max_steps(grid)
    a, b = ApfAcParams(), AcoParams()
    assert (a.ants, a.iterations, a.alpha, a.beta, a.max_steps) == (b.ants, b.iterations, b.alpha, b.beta, b.max_steps)
    validate_path(grid, ours.path, start, goal)  # the same inflated grid object for both


def test_literal_apf_ac_gets_through_the_concave_trap_where_apf_deadlocks(complex30):
    grid, start, goal = complex30
    apf = plan_apf(grid, start, goal)
    assert not apf.success and apf.deadlock_cell is not None
    r = plan_apf_ac(grid, start, goal, ApfAcParams(iterations=12), np.random.default_rng(3))
    assert r.success
    validate_path(grid, r.path, start, goal)


def test_field_descent_alone_gives_the_astar_length(complex30):
    grid, start, goal = complex30
    r = geodesic_descent(grid, start, goal)
    validate_path(grid, r.path, start, goal)
    assert r.length == pytest.approx(plan_astar(grid, start, goal).length)


@pytest.mark.parametrize("local_update", ["ant", "iteration"])
def test_both_update_modes_plan_valid_paths(complex30, local_update):
    grid, start, goal = complex30
    r = plan_apf_ac(grid, start, goal, ApfAcParams(iterations=8, local_update=local_update),
                    np.random.default_rng(2))
    assert r.success
    validate_path(grid, r.path, start, goal)
    assert r.ant_steps > 0


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")
@pytest.mark.parametrize("planner", ["aco", "iaco"])
def test_compiled_walk_matches_the_numpy_reference(complex30, planner):
    grid, start, goal = complex30
    run = {"aco": lambda: plan_aco(grid, start, goal, AcoParams(iterations=6), np.random.default_rng(9)),
           "iaco": lambda: plan_iaco(grid, start, goal, IacoParams(iterations=6), np.random.default_rng(9))}[planner]
    with colony.use_engine("numpy"):
        ref = run()
    with colony.use_engine("numba"):
        fast = run()
    assert fast.path == ref.path and fast.lost_ants == ref.lost_ants and fast.ant_steps == ref.ant_steps
    assert fast.iteration_best_length == ref.iteration_best_length


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")
def test_compiled_apf_ac_iteration_matches_its_python_source():
    # dead-end pockets open towards the start: some ants get lost in them
    rows = ["0000000000000", "0111011101110", "0101010101010", "0101010101010", "0000000000000"]
    grid = make_grid(np.array([[ch == "1" for ch in r] for r in rows]))
    start, goal = (4, 0), (0, 12)
    graph = build_graph(grid, start, goal)
    params = ApfAcParams()
    l_field = np.append(apf_distance(grid, goal, potential_field(grid, goal, params.apf).potential).ravel(), np.inf)
    angle = angle_term(grid, goal, params, graph)
    u = np.random.default_rng(4).random((60, 30))
    outs = []
    no_slot = np.zeros(0, dtype=np.int64)
    for fn in (kernels.apf_ac_ants, kernels.apf_ac_ants.py_func):
        tau = initial_pheromone(grid, start, goal, params, graph)
        s = np.full(graph.done + 1, np.inf)
        moves = np.full((30, 60), STOP, dtype=np.int8)
        res = (np.zeros(30, dtype=np.int64), np.zeros(30, dtype=bool), np.zeros(30))
        fn(graph.neighbour, MOVE_COST, tau, no_slot, no_slot, no_slot, tau[0], 0.0, angle, l_field, s, graph.start,
           graph.goal, graph.done, u, 1.0, 8.0, 1, 10.0, True, True, 5.0, 1.0, 0.001, 20.0, moves,
           np.zeros(graph.done + 1, dtype=np.int64), np.zeros_like(tau), np.zeros_like(tau), 1.0,
           np.zeros_like(tau), 0, *res, np.full((30, 60), graph.done, dtype=np.int64))
        outs.append((res, moves, tau, s))
    (r1, m1, t1, s1), (r2, m2, t2, s2) = outs
    assert np.array_equal(m1, m2) and np.array_equal(r1[0], r2[0]) and np.array_equal(r1[1], r2[1])
    assert np.allclose(t1, t2) and np.array_equal(s1, s2)
    assert r1[1].any() and not r1[1].all()  # some ants arrive, some are lost: both branches ran
