"""APF-AC geodesic (ours, not the paper's): an ant colony guided by the exact cost-to-go.

It is the APF-AC machinery (angle term of eq. 13-16, STEP 3 pheromone, eq. 9-11 updates) with one
change that gives it information the other ant planners never get: L_jg of eq. 12 is the exact
obstacle-aware distance to the goal, :func:`companion.planning.astar.distance_to_goal` (the
wavefront potential of Barraquand, Langlois, Latombe, "Numerical potential field techniques for
robot path planning", IEEE Trans. SMC 22(2), 1992: a potential field without local minima), and
moves into cells from which the goal is unreachable are pruned. Walking downhill on that field
alone, with no ants at all, already gives an optimal path; the colony adds nothing but noise and
run time. It is useful as our improvement next to A*, never as the paper's APF-AC
(:mod:`companion.planning.apf_ac`).

* Distance term: ``h_ij = 1 / (1 + (c_ij - min_s c_is) / detour_scale)``, c = l_ij + L_jg over the
  legal moves (precomputed per edge, so one static weight table per iteration).
* Angle term ``a_ij = ((1 + cos theta_ij) / 2 + eps) / (1 + eps)`` (STEP 4), eta = h a.
* Decay of beta with the logistic knee at 0.19 xi (see :func:`companion.planning.apf_ac.heuristic_decay`).
* Update after all ants walked together (batch): ``tau <- (1 - rho) tau + (Q + Psi) / L_k`` on
  arrived ants, ``- punish / l_m`` on lost ants, ``+Psi / L_best`` (best so far), ``-punish / L_worst``,
  clipped to ``[tau_min, tau_max]``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from companion.errors import NoPathError, PlanningError
from companion.planning.apf import ApfParams
from companion.planning.astar import distance_to_goal
from companion.planning.apf_ac import angle_term, heuristic_decay, initial_pheromone
from companion.planning.colony import (
    ColonyGraph,
    ColonyRecord,
    add_on_edges,
    build_graph,
    check_common,
    check_numbers,
    step_limit,
    edge_amounts,
    walk_ants,
    weight_table,
)
from companion.planning.grid import MOVE_COST, MOVES, Cell, GridMap, path_length
from companion.planning.result import PlanResult


@dataclass(frozen=True, kw_only=True)
class ApfAcGeodesicParams:
    """APF-AC geodesic parameters (Table 1 defaults; lengths in cells).

    Attributes:
        ants, iterations, alpha, beta: as in eq. 1 (Table 1: 40, 100, 1, 8).
        xi: heuristic decline coefficient (eq. 12); knee of the decay at 0.19 xi of the iterations.
        beta_floor: fraction of beta kept after the decay.
        rho: evaporation coefficient (eq. 3/11).
        q: ant-cycle deposit constant Q (Q / L).
        psi: reward constant Psi of eq. 9 (local and best-ant reward).
        punish: scale of eq. 10's punishment (1 = as printed, ``1 / l_m``).
        tau0: base initial pheromone; kappa: weight of the start/goal ellipse (STEP 3).
        tau_min, tau_max: pheromone bounds.
        angle_floor: eps of the angle term (see module docstring).
        apf: gains of the improved potential field (eq. 13-16).
        max_steps: moves per ant before it counts as lost; None = 4 x (rows + cols).
    """

    ants: int = 40
    iterations: int = 100
    alpha: float = 1.0
    beta: float = 8.0
    xi: float = 1.3
    beta_floor: float = 0.75
    rho: float = 0.2
    q: float = 1.0
    psi: float = 2.0
    punish: float = 1.0
    tau0: float = 1.0
    kappa: float = 1.0
    tau_min: float = 0.05
    tau_max: float = 20.0
    angle_floor: float = 5.0
    detour_scale: float = 3.0
    apf: ApfParams = field(default_factory=lambda: ApfParams(variant="improved"))
    max_steps: int | None = None

    def __post_init__(self) -> None:
        check_common(self.ants, self.iterations, self.alpha, self.beta, self.rho, self.max_steps, "apf-ac-geodesic")
        check_numbers(self, "apf-ac-geodesic", positive=("xi", "q", "tau0", "tau_min", "tau_max", "detour_scale"),
                      non_negative=("psi", "punish", "kappa", "angle_floor"))
        if not 0 <= self.beta_floor <= 1:
            raise PlanningError(f"apf-ac-geodesic beta_floor must be in [0, 1], got {self.beta_floor!r}")
        if not self.tau_min < self.tau_max:
            raise PlanningError("apf-ac-geodesic tau_min must be below tau_max")


def apf_heuristic(grid: GridMap, goal: Cell, params: ApfAcGeodesicParams, graph: ColonyGraph,
                  geodesic: np.ndarray) -> np.ndarray:
    """eta per edge ``[cells + 1, 8]`` (distance term x angle term), 0 on illegal moves.

    ``geodesic`` is the exact distance-to-goal field (cells), used as L_jg.
    """
    l_goal = np.where(np.isfinite(geodesic), geodesic, 0.0)
    cost = graph.per_move(l_goal, fill=np.inf) + MOVE_COST[None, :]
    # eq. 12 ranks l_ij + L_jg among the candidates; measured against the best candidate so the
    # ranking survives large distances (see the module docstring)
    cost = np.where(graph.legal, cost, np.inf)
    best = cost.min(axis=1, keepdims=True)
    with np.errstate(invalid="ignore"):
        excess = np.where(graph.legal, cost - best, 0.0)
    h = 1.0 / (1.0 + excess / params.detour_scale)
    a = angle_term(grid, goal, params, graph)  # STEP 4, shared with the paper's APF-AC
    eta = h * a
    eta[~graph.legal] = 0.0
    return eta


def plan_apf_ac_geodesic(grid: GridMap, start: Cell, goal: Cell, params: ApfAcGeodesicParams,
                         rng: np.random.Generator) -> PlanResult:
    """Plan ``start`` -> ``goal`` (cells ``(row, col)``) with APF-AC geodesic (ours).

    Returns ``success=False`` with a message when no ant ever reached the goal. Raises
    :class:`InvalidEndpointError` / :class:`NoPathError` for bad endpoints or an unreachable goal.
    """
    t0 = time.perf_counter()
    start = (int(start[0]), int(start[1]))
    goal = (int(goal[0]), int(goal[1]))
    grid.check_endpoint(start, "start")
    grid.check_endpoint(goal, "goal")
    dist = exact_distance(grid, start, goal)
    graph = build_graph(grid, start, goal, enterable=np.isfinite(dist))
    eta = apf_heuristic(grid, goal, params, graph, dist)
    log_eta = np.log(np.where(eta > 0, eta, 1.0))
    tau = initial_pheromone(grid, start, goal, params, graph)
    max_steps = step_limit(grid, params.max_steps)
    record = ColonyRecord(graph, "apf-ac-geodesic", max_steps)
    last_beta = None
    eta_beta = eta
    for it in range(1, params.iterations + 1):
        beta_eff = params.beta * heuristic_decay(it, params.iterations, params.xi, params.beta_floor)
        if last_beta is None or abs(beta_eff - last_beta) > 1e-3 * params.beta:
            eta_beta = np.exp(beta_eff * log_eta)  # recomputed only when the exponent moved
            last_beta = beta_eff
        walks = walk_ants(graph, weight_table(graph, tau, eta_beta, params.alpha), params.ants, rng, max_steps)
        record.add(it, walks)
        lengths = np.maximum(walks.lengths, 1e-9)
        # eq. 3/4 + eq. 9 for arrived ants, eq. 10 for lost ants, together eq. 11
        per_ant = np.where(walks.arrived, (params.q + params.psi) / lengths, -params.punish / lengths)
        per_ant[walks.steps == 0] = 0.0
        tau *= 1.0 - params.rho
        tau += edge_amounts(graph, walks, per_ant)
        # STEP 8: best-so-far ant rewarded (eq. 9), the iteration's worst arrived ant punished (eq. 10)
        best = record.best_edges()
        if best is not None and record.best_length > 0:
            add_on_edges(tau, best, params.psi / record.best_length)
        if walks.arrived.sum() > 1:
            worst = int(np.argmax(np.where(walks.arrived, walks.lengths, -math.inf)))
            if walks.lengths[worst] > record.best_length + 1e-9:
                n = int(walks.steps[worst])
                add_on_edges(tau, (walks.cells[worst, :n], walks.moves[worst, :n].astype(np.int64)),
                             -params.punish / float(walks.lengths[worst]))
        np.clip(tau, params.tau_min, params.tau_max, out=tau)
    return record.result(time.perf_counter() - t0)


def geodesic_descent(grid: GridMap, start: Cell, goal: Cell) -> PlanResult:
    """The "field descent alone" baseline: no ants, walk downhill on the exact cost-to-go.

    Each step takes the legal move minimising ``l_ij + L_jg`` with L the field
    :func:`companion.planning.astar.distance_to_goal` (straight moves first on ties). The field is
    exact, so this is an optimal path: what APF-AC geodesic's guidance holds before any ant walks.
    """
    t0 = time.perf_counter()
    start = (int(start[0]), int(start[1]))
    goal = (int(goal[0]), int(goal[1]))
    dist = exact_distance(grid, start, goal)
    mask = grid.move_mask()
    path = [start]
    cell = start
    order = np.argsort(MOVE_COST, kind="stable")
    while cell != goal:
        best, nxt = math.inf, cell
        for k in order:
            if mask[cell[0], cell[1], k]:
                r, c = cell[0] + int(MOVES[k, 0]), cell[1] + int(MOVES[k, 1])
                v = MOVE_COST[k] + dist[r, c]
                if v < best - 1e-12:
                    best, nxt = v, (r, c)
        cell = nxt
        path.append(cell)
    return PlanResult(algorithm="field-descent", path=tuple(path), length=path_length(path),
                      runtime_s=time.perf_counter() - t0, success=True)


def exact_distance(grid: GridMap, start: Cell, goal: Cell) -> np.ndarray:
    """The exact cost-to-go field (cells, ``[rows, cols]``); :class:`NoPathError` when unreachable."""
    dist = distance_to_goal(grid, goal)
    if not math.isfinite(dist[int(start[0]), int(start[1])]):
        raise NoPathError(f"goal {goal[0]},{goal[1]} is not reachable from start {start[0]},{start[1]}")
    return dist
