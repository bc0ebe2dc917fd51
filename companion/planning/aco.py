"""Traditional ant colony optimisation on the grid (paper section 2.1, eq. 1-4).

* transition, eq. 1: ``p_ij ~ tau_ij^alpha * eta_ij^beta`` over the legal, not yet visited
  neighbours (tabu list), ``eta_ij = 1 / d(j, G)`` with d the Euclidean distance in cells from
  the candidate cell j to the goal (eq. 2 applied to the goal, as grid ACO codes do; ``d`` is
  floored at 0.1 cell so the goal itself gets a large finite value).
* pheromone: uniform ``tau0`` on every directed edge; after each iteration evaporation and the
  ant-cycle deposit, eq. 3/4: ``tau <- (1 - rho) tau + sum_k Q / L_k`` on the edges of ant k,
  only for ants that reached the goal.
* ants that reach a dead end (every neighbour visited or blocked) or use up ``max_steps`` are lost
  and deposit nothing. No help to avoid dead ends: the lost ants are part of the comparison.

Reference: M. Dorigo, V. Maniezzo, A. Colorni, "Ant System: optimization by a colony of
cooperating agents", IEEE Trans. SMC-B 26(1), 1996.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from companion.planning.colony import (
    ColonyRecord,
    build_graph,
    check_common,
    check_numbers,
    step_limit,
    edge_amounts,
    inverse_goal_distance,
    require_reachable,
    walk_ants,
    weight_table,
)
from companion.planning.grid import Cell, GridMap
from companion.planning.result import PlanResult


@dataclass(frozen=True, kw_only=True)
class AcoParams:
    """Traditional ACO parameters (paper Table 1 defaults; lengths in cells).

    Attributes:
        ants: ants per iteration (m).
        iterations: iterations (N_cmax).
        alpha: pheromone exponent.
        beta: heuristic exponent.
        rho: evaporation coefficient, 0 < rho < 1.
        q: deposit constant Q of the ant-cycle model (Q / L).
        tau0: uniform initial pheromone per edge.
        max_steps: moves per ant before it counts as lost; None = 4 x (rows + cols).
    """

    ants: int = 40
    iterations: int = 100
    alpha: float = 1.0
    beta: float = 8.0
    rho: float = 0.3
    q: float = 1.0
    tau0: float = 1.0
    max_steps: int | None = None

    def __post_init__(self) -> None:
        check_common(self.ants, self.iterations, self.alpha, self.beta, self.rho, self.max_steps, "aco")
        check_numbers(self, "aco", positive=("q", "tau0"))


def plan_aco(grid: GridMap, start: Cell, goal: Cell, params: AcoParams, rng: np.random.Generator) -> PlanResult:
    """Plan ``start`` -> ``goal`` (cells ``(row, col)``) with the traditional ant colony.

    Returns ``success=False`` with a message when no ant ever reached the goal. Raises
    :class:`InvalidEndpointError` / :class:`NoPathError` for bad endpoints or an unreachable goal.
    """
    t0 = time.perf_counter()
    graph = build_graph(grid, start, goal)
    require_reachable(grid, start, goal)
    eta_beta = inverse_goal_distance(graph, grid.shape, goal) ** params.beta
    tau = np.full((graph.done + 1, 8), float(params.tau0))
    max_steps = step_limit(grid, params.max_steps)
    record = ColonyRecord(graph, "aco", max_steps)
    for it in range(1, params.iterations + 1):
        walks = walk_ants(graph, weight_table(graph, tau, eta_beta, params.alpha), params.ants, rng, max_steps)
        record.add(it, walks)
        deposit = np.where(walks.arrived, params.q / np.maximum(walks.lengths, 1e-9), 0.0)
        tau *= 1.0 - params.rho
        tau += edge_amounts(graph, walks, deposit)
    return record.result(time.perf_counter() - t0)
