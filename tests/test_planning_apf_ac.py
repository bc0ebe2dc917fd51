"""The paper's APF-AC, equation by equation and STEP by STEP, on tiny maps with hand-computed values;
its fairness against ACO; the compiled kernels against their references.

Each reading is pinned so that a planner with it broken fails here: S never read, STEP 6 applied
after the last ant, the beta decay removed, L_jg the straight line or an exact cost-to-go."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse.csgraph as csgraph

from companion.errors import PlanningError
from companion.mission.spec import load_mission
from companion.planning import astar, colony, kernels
from companion.planning.aco import AcoParams, plan_aco
from companion.planning.apf import plan_apf, potential_field
from companion.planning.apf_ac import (
    ApfAcParams,
    angle_term,
    apf_distance,
    elite_edges,
    goal_distance_field,
    initial_pheromone,
    iteration_beta,
    learn_distances,
    plan_apf_ac,
)
from companion.planning.apf_ac_geodesic import geodesic_descent
from companion.planning.astar import plan_astar
from companion.planning.colony import STOP, ColonyRecord, build_graph, edge_amounts, walks_from_moves
from companion.planning.grid import MOVE_COST, make_grid, validate_path
from companion.planning.iaco import IacoParams, plan_iaco
from companion.planning.pheromone import DensePheromone
from companion.planning.registry import plan

from conftest import MISSIONS

R2 = math.sqrt(2.0)
INF = math.inf
E, SE, S, W = 2, 3, 4, 6  # move indices (clockwise from north)
#: a 5x5 map with a pocket open to the west; the goal (2, 4) sits behind the pocket's back wall
TRAP = [".....", ".###.", "...#.", ".###.", "....."]
TRAP_GOAL = (2, 4)
#: L_jg on TRAP by hand: the descents from row 0, row 4 and column 4 run along free cells to the goal
#: in straight steps (the walls forbid every diagonal towards it); the five cells in and west of the
#: pocket descend into its bottom (2, 2), a local minimum: unknown
TRAP_L = np.array([[6, 5, 4, 3, 2], [INF, INF, INF, INF, 1], [INF, INF, INF, INF, 0], [INF, INF, INF, INF, 1],
                   [6, 5, 4, 3, 2]])
#: the exact cost-to-go from (2, 0), round the pocket (by hand): what L_jg must not know
TRAP_EXACT_2_0 = 8.0


def _open(rows, cols):
    return make_grid(np.zeros((rows, cols), dtype=bool))


def _trap():
    return make_grid(np.array([[ch == "#" for ch in row] for row in TRAP]))


@pytest.fixture(scope="module")
def complex30():
    m = load_mission(MISSIONS / "complex-30.toml")
    return m.load_grid(), m.start, m.goal


def _walk(graph, tau, l_field, uniforms, *, angle=None, local=True, learn=2, s_dist=None, psi=2.0, punish=1.0,
          beta=8.0, detour_scale=10.0, ranking=1, fn=None):
    """One iteration of the compiled APF-AC walk (``fn``: its Python source instead); returns the
    ant buffers, the batch accumulators (reward, punishment) and eq. 4's deposit."""
    ants, steps = uniforms.shape[1], uniforms.shape[0]
    n1 = graph.done + 1
    buf = kernels.ant_buffers(ants, steps, n1, graph.done)
    if s_dist is not None:
        buf = buf._replace(s_dist=s_dist)
    reward, pun, deposit = np.zeros_like(tau), np.zeros_like(tau), np.zeros_like(tau)
    problem = kernels.ApfAcMap(graph.neighbour, MOVE_COST, np.where(graph.legal, 1.0, 0.0) if angle is None else angle,
                               np.asarray(l_field, dtype=float), graph.start, graph.goal, graph.done)
    rule = kernels.ApfAcRule(1.0, beta, ranking, detour_scale, local, learn, psi, punish, 0.001, 20.0, 1.0, 1)
    (fn or kernels.apf_ac_ants)(problem, rule, kernels.dense_pheromone(tau, reward, pun, deposit), buf, uniforms, 0)
    return buf, reward, pun, deposit


def test_step3_initial_pheromone_is_highest_on_the_start_goal_line():
    grid = _open(3, 3)
    graph = build_graph(grid, (0, 0), (2, 2))
    tau = initial_pheromone(grid, (0, 0), (2, 2), ApfAcParams(tau0=1.0, kappa=1.0), graph)
    # into (1,1): d(S,j) = d(j,G) = sqrt 2, d(S,G) = 2 sqrt 2 -> 1 + 1 = 2
    assert tau[0, SE] == pytest.approx(2.0)
    # into (0,1): d(S,j) = 1, d(j,G) = sqrt 5 -> 1 + 2 sqrt 2 / (1 + sqrt 5)
    assert tau[0, E] == pytest.approx(1.0 + 2 * R2 / (1 + math.sqrt(5)))


def _ranked(costs, ok, ranking, scale=1.0):
    """Eq. 12's distance term alone (angle 1, tau 1, alpha = beta = 1), from the walk's own ranking."""
    w = np.zeros(8)
    kernels._rank_weights(np.array(costs, dtype=float), np.ones(8), np.ones(8), np.array(ok), ranking, scale,
                          1.0, 1.0, w)
    return w


def test_eq12_distance_term_as_printed_and_against_the_best_candidate():
    costs = [2.0, 3.0, 5.0, 0, 0, 0, 0, 9.0]
    ok = [True, True, True, False, False, False, False, False]
    # printed: 1 - c / (2 + 3 + 5)
    assert _ranked(costs, ok, 0)[:3] == pytest.approx([0.8, 0.7, 0.5])
    # best: 1 / (1 + (c - 2) / 1); tabu / illegal: 0
    assert _ranked(costs, ok, 1) == pytest.approx([1.0, 0.5, 0.25, 0, 0, 0, 0, 0])
    one = [False, True] + [False] * 6
    assert _ranked(costs, one, 0)[1] == 1.0  # 1 - 3/3 would block the only move


def test_eq12_ranks_an_unknown_l_jg_like_the_worst_known_candidate():
    ok = [True, True, True] + [False] * 5
    # inf (a deadlocked descent) counts as 5, the worst known: best 1/(1 + 3), printed 1 - 5/12
    assert _ranked([2.0, INF, 5.0, 0, 0, 0, 0, 0], ok, 1)[:3] == pytest.approx([1.0, 0.25, 0.25])
    assert _ranked([2.0, INF, 5.0, 0, 0, 0, 0, 0], ok, 0)[:3] == pytest.approx([10 / 12, 7 / 12, 7 / 12])
    assert _ranked([INF] * 3 + [0] * 5, ok, 1)[:3] == pytest.approx([1.0, 1.0, 1.0])  # none known: alike


def test_eq12_decay_lowers_beta_through_the_iterations():
    p = ApfAcParams(beta=8.0, xi=1.5, beta_floor=0.25, iterations=100)
    # logistic knee at 0.19 x 1.5 = 28.5 % of the iterations, width 5 %: s = 1 / (1 + exp((N_c/N - 0.285) / 0.05))
    assert iteration_beta(p, 1) == pytest.approx(8.0 * (0.25 + 0.75 / (1 + math.exp(-5.5))))
    assert iteration_beta(p, 29) == pytest.approx(8.0 * (0.25 + 0.75 / (1 + math.exp(0.1))))
    assert iteration_beta(p, 100) == pytest.approx(2.0, abs=1e-5)  # 8 x floor
    assert iteration_beta(ApfAcParams(decay="printed"), 100) == 8.0  # exp(N_cmax/N_c - 1) cancels in eq. 1


def test_the_planner_walks_with_the_decayed_beta():
    grid = _trap()

    def run(**kw):
        return plan_apf_ac(grid, (4, 0), TRAP_GOAL, ApfAcParams(ants=30, iterations=3, **kw), np.random.default_rng(5))

    printed, constant, decayed = run(decay="printed"), run(beta_floor=1.0), run(beta_floor=0.0)
    # constant beta either way: the same walks; beta falling to 0 after the knee: other walks
    assert printed.ant_steps == constant.ant_steps and printed.lost_ants == constant.lost_ants
    assert decayed.ant_steps != constant.ant_steps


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


def test_l_jg_is_unknown_where_the_descent_deadlocks_never_a_line_through_the_wall():
    field = goal_distance_field(_trap(), TRAP_GOAL, ApfAcParams())
    assert np.array_equal(field, TRAP_L)


def test_l_jg_straight_tail_ablation_cuts_through_the_pocket_wall():
    field = goal_distance_field(_trap(), TRAP_GOAL, ApfAcParams(trap_tail="straight"))
    # (2, 0): two steps down into the pocket to (2, 2), then the straight 2 cells through its back wall
    assert field[2, 0] == 4.0 and field[1, 0] == 5.0  # (1,0) -> (2,0) -> (2,1) -> (2,2), + 2
    assert field[2, 0] < TRAP_EXACT_2_0  # what makes trap cells look close
    assert np.array_equal(field[0], TRAP_L[0])


def test_l_jg_euclidean_ablation_is_the_straight_distance_to_the_goal():
    field = goal_distance_field(_trap(), TRAP_GOAL, ApfAcParams(goal_distance="euclidean"))
    assert field[2, 0] == 4.0 and field[0, 4] == 2.0 and field[0, 0] == pytest.approx(math.hypot(2, 4))
    assert field[4, 3] == pytest.approx(math.hypot(2, 1)) and math.isinf(field[1, 1])  # blocked: inf


def test_step8_punishes_the_worst_ant_only_when_it_is_worse_than_the_best():
    graph = build_graph(_open(2, 3), (0, 0), (0, 2))
    # two ants on the same 2-cell length (east-east, and south-east then north-east is longer: not used)
    same = walks_from_moves(graph, np.array([[E, E], [E, E]], dtype=np.int8))
    record = ColonyRecord(graph, "apf-ac")
    record.add(1, same)
    params = ApfAcParams(psi=2.0, punish=0.5, elite="iteration")
    amounts = [a for _, a in elite_edges(same, record, params)]
    assert amounts == [pytest.approx(2.0 / 2.0)]  # the best ant's reward, no punishment of an equal ant
    worse = walks_from_moves(graph, np.array([[E, E], [SE, 1]], dtype=np.int8))
    record.add(2, worse)
    assert [a for _, a in elite_edges(worse, record, params)] == [pytest.approx(1.0), pytest.approx(-0.5 / (2 * R2))]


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
    l_field = np.append(goal_distance_field(grid, (2, 2), params).ravel(), np.inf)
    # 20000 ants, no local update (psi = punish = 0) and no STEP 7: every ant sees the same eq. 1
    buf, _, _, _ = _walk(graph, tau, l_field, u, angle=angle_term(grid, (2, 2), params, graph), learn=0, psi=0.0,
                      punish=0.0, detour_scale=1.0)
    share_se = float(np.mean(buf.moves[:, 0] == SE))
    assert share_se == pytest.approx(p_se, abs=0.01)
    assert share_se < 0.999  # the other two moves do get ants


def _corridor():
    """1 x 3 corridor, start in the middle: east (0, 2) is the goal, west (0, 0) a dead end."""
    return build_graph(_open(1, 3), (0, 1), (0, 2))


#: corridor L_jg: west 2 (made up), start 1, goal 0. Eq. 12 with beta 8, detour scale 10, tau 1:
#: w_E = 1, w_W = (1 / (1 + (3 - 1) / 10))^8 = 0.2326; move order N..NW puts E (2) before W (6), so a
#: draw u picks W when u (w_E + w_W) >= w_E, i.e. u >= 0.811
CORRIDOR_L = [2.0, 1.0, 0.0, INF]


def test_step6_the_next_ant_walks_on_the_pheromone_the_last_lost_ant_left():
    graph = _corridor()
    tau = np.ones((graph.done + 1, 8))
    # ant 0 draws u ~ 1: west, lost after l_m = 1 -> tau(W) = 1 - 1/1, clipped to 0.001. Ant 1 draws
    # 0.9: on the untouched table that is west too (0.9 >= 0.811); after ant 0's punishment w_W =
    # 0.001 x 0.2326 and west needs u >= 0.99977, so ant 1 goes east and arrives
    u = np.array([[1 - 1e-12, 0.9]] * 4)
    buf, _, _, deposit = _walk(graph, tau, CORRIDOR_L, u)
    assert list(buf.moves[:, 0]) == [W, E] and list(buf.arrived) == [False, True]
    assert deposit[1, E] == 1.0 and deposit.sum() == 1.0  # eq. 4: Q / L_k of the arrived ant only
    assert tau[1, W] == pytest.approx(0.001)  # eq. 10
    assert tau[1, E] == pytest.approx(1.0 + 2.0 / 1.0)  # eq. 9: + Psi / L_k
    assert buf.s_dist[1] == 1.0 and math.isinf(buf.s_dist[0])  # STEP 7: only arrived ants write S


def test_step6_batch_mode_leaves_tau_for_eq11():
    graph = _corridor()
    tau = np.ones((graph.done + 1, 8))
    u = np.array([[1 - 1e-12, 0.9]] * 4)
    buf, reward, pun, _ = _walk(graph, tau, CORRIDOR_L, u, local=False)
    assert np.all(tau == 1.0)
    assert list(buf.moves[:, 0]) == [W, W]  # the same draws, no punishment in between
    assert pun[1, W] == pytest.approx(2.0) and reward.sum() == 0.0  # two lost ants, 1/1 each
    assert math.isinf(buf.s_dist[1])  # the batch learns after the iteration (learn_distances)


@pytest.mark.parametrize("learn,field_w,s_w,move", [
    (2, 2.0, 50.0, E),  # "replace": a long walked distance overrides the field's 2
    (1, 2.0, 50.0, W),  # "min": the field's 2 stays
    (2, 20.0, 0.5, W),  # a short walked distance makes the dead end attractive
    (1, 20.0, 0.5, W),
    (0, 20.0, 0.5, E),  # "off": S is never read
    (2, INF, 0.5, W),   # an unknown L_jg is learnt from S
])
def test_step7_eq12_reads_the_walked_distances(learn, field_w, s_w, move):
    graph = _corridor()
    s = np.full(graph.done + 1, np.inf)
    s[0] = s_w
    # one ant drawing 0.9; west wins when w_W >= w_E / 9: c_W <= 1 + 10 (9^(1/8) - 1) = 3.16
    buf, _, _, _ = _walk(graph, np.ones((graph.done + 1, 8)), [field_w, 1.0, 0.0, INF], np.full((4, 1), 0.9),
                      learn=learn, s_dist=s)
    assert buf.moves[0, 0] == move


def test_step7_the_next_ant_ranks_with_the_distances_the_last_ant_walked():
    # 1 x 4 corridor, start (0, 1), goal (0, 3); made-up field: west (0, 0) 1, east (0, 2) 30
    graph = build_graph(_open(1, 4), (0, 1), (0, 3))
    tau = np.ones((graph.done + 1, 8))
    # ant 0 draws 0: east (the first move with weight), arrives in 2 moves: S(0,2) = 1, S(0,1) = 2.
    # Ant 1 draws 0.4: with S, c_E = 1 + 1 = c_W = 1 + 1, equal weights, 0.4 picks east; on the
    # field alone c_E = 31 would leave east (1 / (1 + 2.9))^8 of west's weight and 0.4 picks west
    buf, _, _, _ = _walk(graph, tau, [1.0, 9.0, 30.0, 0.0, INF], np.array([[0.0, 0.4]] * 6), psi=0.0)
    assert list(buf.arrived) == [True, True] and list(buf.s_dist[:3]) == [INF, 2.0, 1.0]
    assert buf.moves[1, 0] == E


def test_step7_matrix_s_keeps_each_cells_shortest_remaining_length():
    grid = _open(1, 4)
    graph = build_graph(grid, (0, 0), (0, 3))
    walks = walks_from_moves(graph, np.array([[E, E, E]], dtype=np.int8))
    s = np.full(graph.done + 1, np.inf)
    learn_distances(s, walks)
    assert list(s[:4]) == [3.0, 2.0, 1.0, math.inf]
    learn_distances(s, walks_from_moves(build_graph(grid, (0, 2), (0, 3)), np.array([[E]], dtype=np.int8)))
    assert list(s[:4]) == [3.0, 2.0, 1.0, math.inf]  # a second walk of the same length changes nothing
    s = np.full(graph.done + 1, np.inf)
    learn_distances(s, walks_from_moves(build_graph(grid, (0, 2), (0, 3)), np.array([[E]], dtype=np.int8)))
    lost = walks_from_moves(build_graph(grid, (0, 1), (0, 3)), np.array([[6]], dtype=np.int8))  # west: lost
    learn_distances(s, lost)
    assert list(s[:4]) == [math.inf, math.inf, 1.0, math.inf]  # a one-move arrival counts, a lost ant not


@pytest.mark.parametrize("local", [True, False])
def test_eq3_4_11_and_step8_global_update_by_hand(local):
    grid = _open(2, 3)
    graph = build_graph(grid, (0, 0), (0, 2))
    # ant A: east, east (length 2); ant B: south-east, north-east (length 2 sqrt 2); ant C: south, lost
    walks = walks_from_moves(graph, np.array([[E, E], [SE, 1], [S, STOP]], dtype=np.int8))
    params = ApfAcParams(rho=0.2, q=1.0, psi=2.0, punish=0.5, elite="iteration", tau_min=0.001)
    store = DensePheromone(np.ones((graph.done + 1, 8)))
    # what the walk sums for eq. 4 (the kernel's deposit, checked in the STEP 6 test): Q / L_k, arrived only
    store.deposit[:] = edge_amounts(graph, walks, np.where(walks.arrived, params.q / walks.lengths, 0.0))
    store.punish[0, S] = 0.3  # eq. 10's batch sum for C's edge (a batch adds it in eq. 11)
    record = ColonyRecord(graph, "apf-ac")
    record.add(1, walks)
    store.update(params, local, elite_edges(walks, record, params))
    tau = store.table
    # A (best): 0.8 + Q/2 + Psi/2; B (worst): 0.8 + Q/(2 sqrt2) - punish/(2 sqrt2); untouched: 0.8
    assert tau[0, E] == pytest.approx(0.8 + 0.5 + 1.0)
    assert tau[1, E] == pytest.approx(0.8 + 0.5 + 1.0)
    assert tau[0, SE] == pytest.approx(0.8 + 0.5 / (2 * R2))
    assert tau[4, 1] == pytest.approx(0.8 + 0.5 / (2 * R2))
    assert tau[0, S] == pytest.approx(0.8 if local else 0.8 - 0.3)  # ant by ant, STEP 6 already applied it
    assert tau[1, S] == pytest.approx(0.8)


#: every exact shortest-path routine the planner could reach for (scipy's csgraph, ours)
SHORTEST_PATHS = [(csgraph, n) for n in ("shortest_path", "dijkstra", "bellman_ford", "johnson", "floyd_warshall",
                                         "yen", "breadth_first_tree", "depth_first_tree")] + \
                 [(astar, n) for n in ("distance_to_goal", "dijkstra", "plan_astar")]


def test_apf_ac_inputs_hold_no_exact_cost_to_go(monkeypatch):
    """No shortest-path routine runs while APF-AC plans, and the L_jg it walks on is the field's: on
    the trap map it does not know the way round the pocket that the exact cost-to-go knows."""
    for mod, name in SHORTEST_PATHS:
        def forbidden(*args, _name=name, **kwargs):
            raise AssertionError(f"apf-ac called {_name}: an exact cost-to-go")
        monkeypatch.setattr(mod, name, forbidden)
    bfs = csgraph.breadth_first_order

    def order_only(*args, **kwargs):  # the reachability check: an order, no predecessors (no distances)
        assert kwargs.get("return_predecessors") is False, "BFS predecessors give distances"
        return bfs(*args, **kwargs)

    monkeypatch.setattr(csgraph, "breadth_first_order", order_only)
    seen = []
    walk = kernels.apf_ac_ants

    def recording(problem, *args):
        seen.append(np.array(problem.l_field))
        return walk(problem, *args)

    monkeypatch.setattr(kernels, "apf_ac_ants", recording)
    from companion.planning import apf_ac as module

    for mod in (module, colony, kernels):  # no copy imported by name before the spies were set
        assert not any(hasattr(mod, n) for _, n in SHORTEST_PATHS)
    r = plan_apf_ac(_trap(), (2, 0), TRAP_GOAL, ApfAcParams(ants=10, iterations=2), np.random.default_rng(0))
    assert r.success and seen
    field = seen[0][:25].reshape(5, 5)
    assert np.array_equal(field, TRAP_L)
    assert field[2, 0] != TRAP_EXACT_2_0


def test_default_apf_ac_gets_what_aco_gets(complex30):
    grid, start, goal = complex30
    ours = plan(grid, start, goal, "apf-ac", seed=1, iterations=3)
    aco = plan(grid, start, goal, "aco", seed=1, iterations=3)
    assert ours.step_limit == aco.step_limit == colony.default_max_steps(grid)
    a, b = ApfAcParams(), AcoParams()
    assert (a.ants, a.iterations, a.alpha, a.beta, a.max_steps) == (b.ants, b.iterations, b.alpha, b.beta, b.max_steps)
    validate_path(grid, ours.path, start, goal)  # the same inflated grid object for both


@pytest.mark.parametrize("other", [{"learn_distances": "off"}, {"learn_distances": "min"},
                                   {"local_update": "iteration"}, {"ranking": "printed"}, {"elite": "so-far"},
                                   {"trap_tail": "straight"}, {"goal_distance": "euclidean"}, {"kappa": 0.0}])
def test_step6_and_step7_readings_change_the_plan_on_a_trap_map(other):
    from companion.planning.mapgen import generate_map

    m = generate_map(1002)  # a tuning-set trap map, 37 x 54
    assert m.kind == "trap"

    def run(**kw):
        # constant beta (with 8 iterations the decay would leave the heuristic almost nothing) and a
        # sharp ranking, so that ants arrive within 8 iterations and S gets walked distances
        return plan_apf_ac(m.grid, m.start, m.goal, ApfAcParams(ants=20, iterations=8, beta_floor=1.0,
                                                                detour_scale=5.0, **kw), np.random.default_rng(0))

    a, b = run(), run(**other)
    assert (a.lost_ants, a.ant_steps) != (b.lost_ants, b.ant_steps)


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
def test_compiled_apf_ac_walk_matches_its_python_source():
    # dead-end pockets open towards the start: some ants get lost in them
    rows = ["0000000000000", "0111011101110", "0101010101010", "0101010101010", "0000000000000"]
    grid = make_grid(np.array([[ch == "1" for ch in r] for r in rows]))
    start, goal = (4, 0), (0, 12)
    graph = build_graph(grid, start, goal)
    params = ApfAcParams()
    l_field = np.append(goal_distance_field(grid, goal, params).ravel(), np.inf)
    angle = angle_term(grid, goal, params, graph)
    u = np.random.default_rng(4).random((60, 30))
    outs = []
    for fn in (kernels.apf_ac_ants, kernels.apf_ac_ants.py_func):
        tau = initial_pheromone(grid, start, goal, params, graph)
        buf, _, _, _ = _walk(graph, tau, l_field, u, angle=angle, psi=5.0, fn=fn)
        outs.append((buf, tau))
    (b1, t1), (b2, t2) = outs
    assert np.array_equal(b1.moves, b2.moves) and np.array_equal(b1.steps, b2.steps)
    assert np.array_equal(b1.arrived, b2.arrived)
    assert np.allclose(t1, t2) and np.array_equal(b1.s_dist, b2.s_dist)
    assert b1.arrived.any() and not b1.arrived.all()  # some ants arrive, some are lost: both branches ran


def test_in_batch_mode_step7_still_learns_after_each_iteration():
    from companion.planning.mapgen import generate_map

    m = generate_map(1002)

    def run(**kw):
        return plan_apf_ac(m.grid, m.start, m.goal, ApfAcParams(ants=20, iterations=5, beta_floor=1.0,
                                                                detour_scale=5.0, local_update="iteration", **kw),
                           np.random.default_rng(0))

    a, b = run(), run(learn_distances="off")
    assert (a.lost_ants, a.ant_steps) != (b.lost_ants, b.ant_steps)


@pytest.mark.parametrize("pheromone", ["dense", "sparse"])
def test_run_time_is_the_calls_own_and_ants_by_the_billion_are_refused(pheromone):
    import time

    grid = _trap()
    t0 = time.perf_counter()
    r = plan_apf_ac(grid, (4, 0), TRAP_GOAL, ApfAcParams(ants=5, iterations=3, pheromone=pheromone),
                    np.random.default_rng(0))
    assert 0.0 < r.runtime_s <= time.perf_counter() - t0
    with pytest.raises(PlanningError, match="ants on 25 cells would need"):
        plan_apf_ac(grid, (4, 0), TRAP_GOAL, ApfAcParams(ants=10**9, pheromone=pheromone), np.random.default_rng(0))
