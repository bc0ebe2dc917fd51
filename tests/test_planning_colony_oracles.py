"""ACO and IACO against step-by-step oracles written from their module docstrings.

Each oracle rebuilds the planner edge by edge in plain Python loops (eq. 1-4 for ACO; [40]'s four
points as read in companion/planning/iaco.py for IACO) and walks its ants through the shared walk
engine with the same generator, so every pheromone value the planner computes decides the same
moves: any change to an initial value, a heuristic, a schedule or an update shows up as another
path, another lost-ant count or other iteration lengths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.planning.aco import AcoParams, plan_aco
from companion.planning.colony import build_graph, default_max_steps, walk_ants
from companion.planning.grid import MOVE_COST, MOVES, make_grid
from companion.planning.iaco import IacoParams, plan_iaco

#: pockets open towards the start (some ants get lost) and two ways round the wall
MAP = ["000000000", "011101110", "010101010", "000000000", "001111100", "000000000"]
START, GOAL = (5, 0), (0, 8)


def _grid():
    return make_grid(np.array([[ch == "1" for ch in row] for row in MAP]))


def _edges(graph):
    """(cell, k, target row, target col) of every legal move."""
    for c in range(graph.done):
        for k in range(8):
            if graph.legal[c, k]:
                yield c, k, int(graph.target_rc[c, k, 0]), int(graph.target_rc[c, k, 1])


def _eta(graph, goal, beta):
    eta = np.zeros((graph.done + 1, 8))
    for c, k, r, col in _edges(graph):
        eta[c, k] = (1.0 / max(math.hypot(r - goal[0], col - goal[1]), 0.1)) ** beta
    return eta


def _weights(graph, tau, eta, alpha):
    w = np.zeros_like(tau)
    for c, k, _, _ in _edges(graph):
        if c != graph.goal:
            w[c, k] = tau[c, k] ** alpha * eta[c, k]
    return w


def _walked(walks, ant):
    return [(int(walks.cells[ant, t]), int(walks.moves[ant, t])) for t in range(int(walks.steps[ant]))]


def _summary(lost, steps, its):
    return (lost, steps, *its)


def _aco_oracle(grid, p, rng):
    graph = build_graph(grid, START, GOAL)
    tau = np.full((graph.done + 1, 8), p.tau0)
    eta = _eta(graph, GOAL, p.beta)
    lost = steps = 0
    its = []
    for _ in range(p.iterations):
        walks = walk_ants(graph, _weights(graph, tau, eta, p.alpha), p.ants, rng, default_max_steps(grid))
        lost += int((~walks.arrived).sum())
        steps += int(walks.steps.sum())
        its.append(min([walks.lengths[a] for a in range(p.ants) if walks.arrived[a]], default=math.inf))
        tau *= 1.0 - p.rho
        for a in range(p.ants):
            if walks.arrived[a]:
                for c, k in _walked(walks, a):
                    tau[c, k] += p.q / walks.lengths[a]
    return _summary(lost, steps, its)


def _segment(r, c, a, b):
    vr, vc = b[0] - a[0], b[1] - a[1]
    vv = vr * vr + vc * vc
    t = 0.0 if vv == 0 else min(max(((r - a[0]) * vr + (c - a[1]) * vc) / vv, 0.0), 1.0)
    return math.hypot(r - (a[0] + t * vr), c - (a[1] + t * vc))


def _iaco_oracle(grid, p, rng):
    graph = build_graph(grid, START, GOAL)
    tau = np.full((graph.done + 1, 8), p.tau0)
    for c, k, r, col in _edges(graph):
        tau[c, k] = p.tau0 * (1.0 + p.kappa * math.exp(-((_segment(r, col, START, GOAL) / p.band_width) ** 2)))
    tau = np.minimum(np.maximum(tau, p.tau_min), p.tau_max)
    eta = _eta(graph, GOAL, p.beta)
    turn = np.ones((9, 8))
    for prev in range(8):
        for k in range(8):
            cos = float(MOVES[prev] @ MOVES[k]) / (MOVE_COST[prev] * MOVE_COST[k])
            turn[prev, k] = (((1.0 + cos) / 2.0 + p.turn_floor) / (1.0 + p.turn_floor)) ** p.gamma
    best, best_edges = math.inf, []
    lost = steps = 0
    its = []
    for it in range(1, p.iterations + 1):
        q0 = p.q0_start + (p.q0_end - p.q0_start) * (it - 1) / max(p.iterations - 1, 1)
        walks = walk_ants(graph, _weights(graph, tau, eta, p.alpha), p.ants, rng, default_max_steps(grid),
                          turn=turn, q0=q0)
        lost += int((~walks.arrived).sum())
        steps += int(walks.steps.sum())
        arrived = [a for a in range(p.ants) if walks.arrived[a]]
        its.append(min([walks.lengths[a] for a in arrived], default=math.inf))
        if arrived:
            a = min(arrived, key=lambda x: walks.lengths[x])
            if walks.lengths[a] < best - 1e-9:
                best, best_edges = float(walks.lengths[a]), _walked(walks, a)
        tau *= 1.0 - p.rho
        for a in arrived:
            for c, k in _walked(walks, a):
                tau[c, k] += p.q / walks.lengths[a]
        for c, k in best_edges:  # elitist: the best-so-far path
            tau[c, k] += p.sigma * p.q / best
        if len(arrived) > 1:
            worst = max(arrived, key=lambda x: walks.lengths[x])
            if walks.lengths[worst] > best + 1e-9:
                for c, k in _walked(walks, worst):
                    tau[c, k] -= p.q / walks.lengths[worst]
        tau = np.minimum(np.maximum(tau, p.tau_min), p.tau_max)
    return _summary(lost, steps, its)


def _planned(r):
    return _summary(r.lost_ants, r.ant_steps, r.iteration_best_length)


@pytest.mark.parametrize("params", [AcoParams(ants=12, iterations=6), AcoParams(ants=8, iterations=5, alpha=2.0,
                                                                              beta=3.0, rho=0.5, q=3.0, tau0=0.5)])
def test_aco_matches_its_oracle(params):
    grid = _grid()
    ours = plan_aco(grid, START, GOAL, params, np.random.default_rng(3))
    assert _planned(ours) == pytest.approx(_aco_oracle(grid, params, np.random.default_rng(3)))
    assert ours.lost_ants > 0 and ours.success  # both outcomes of a walk occur


@pytest.mark.parametrize("params", [
    IacoParams(ants=12, iterations=6),
    IacoParams(ants=10, iterations=5, alpha=2.0, beta=3.0, rho=0.5, q=2.0, sigma=2.0, tau0=0.005, kappa=2.0,
               band_width=1.5, tau_min=0.01, tau_max=3.0, q0_start=0.3, q0_end=0.0, gamma=1.0, turn_floor=0.3),
])
def test_iaco_matches_its_oracle(params):
    grid = _grid()
    ours = plan_iaco(grid, START, GOAL, params, np.random.default_rng(4))
    assert _planned(ours) == pytest.approx(_iaco_oracle(grid, params, np.random.default_rng(4)))
    assert ours.lost_ants > 0 and ours.success


def test_the_oracles_see_a_changed_parameter():
    # the comparison has teeth: another rho gives other walks
    grid = _grid()
    a = _aco_oracle(grid, AcoParams(ants=12, iterations=6), np.random.default_rng(3))
    b = _aco_oracle(grid, AcoParams(ants=12, iterations=6, rho=0.6), np.random.default_rng(3))
    assert a != b
