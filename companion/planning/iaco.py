"""The paper's comparison algorithm, "reference [40]": an improved ant colony for AUV path planning.

The paper names only the four improvements of [40] (section 2.5): (1) non-uniform initial
pheromone, (2) an optimised pheromone update, (3) transfer factors in the transition probability,
(4) AUV motion characteristics. [40] itself is not in our material, so each point takes a
well-known published form (all lengths in cells, pheromone per directed edge as in
:mod:`companion.planning.colony`):

1. **Initial pheromone** concentrated on a band along the straight start-goal segment:
   ``tau0(i,j) = tau0 (1 + kappa exp(-(d_line(j) / w)^2))``, d_line the distance of the target cell
   j from segment S-G, ``w = band_width`` cells (the "guide line" start-up of many grid IACO
   papers; APF-AC's own STEP 3 uses start/goal ellipses instead).
2. **Pheromone update**: Best-Worst Ant System (Cordon, Fernandez de Viana, Herrera 2000) inside
   Max-Min bounds (Stutzle & Hoos 2000): evaporation ``rho``, ant-cycle ``Q / L`` for arrived ants,
   an elitist ``sigma Q / L_best`` on the best-so-far path, ``-Q / L_worst`` on the iteration's worst
   arrived path, then ``tau`` clipped to ``[tau_min, tau_max]``. The bounds are ours (the paper
   gives none for [40]). ``tau_min = 0.001`` (a 1:20000 range): with the earlier 0.05, edges into
   dead-end pockets never faded below 5 % of the start value and IACO lost more ants than ACO on
   complex-30 (1028 against 644 over seeds 0-9), the opposite of the paper's Table 3 (577 against
   3126); with 0.001 it loses 300 and converges earlier than ACO, as the paper reports for [40].
3. **Transfer factors**: the Ant Colony System pseudo-random proportional rule (Dorigo &
   Gambardella 1997): with probability ``q0`` an ant takes its best-weighted move, otherwise it
   samples eq. 1; ``q0`` falls linearly from ``q0_start`` to ``q0_end`` over the iterations (exploit
   early, explore later). The distance factor is ``eta = 1 / d(j, G)`` (Euclidean, as the ACO).
4. **AUV motion**: a turning-angle factor ``((1 + cos phi) / 2 + eps) / (1 + eps)`` with exponent
   ``gamma``, phi the heading change between the previous and the candidate move (0 for straight
   on, pi for reversing), as in the corner-turning heuristics of AUV ACO papers (e.g. the smooth
   ACO for dam inspection, PMC10980943): fewer and gentler turns.

No dead-end help: lost ants are counted as for the ACO.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from companion.errors import PlanningError
from companion.planning.colony import (
    ColonyRecord,
    add_on_edges,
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
from companion.planning.grid import MOVE_COST, MOVES, Cell, GridMap
from companion.planning.result import PlanResult


@dataclass(frozen=True, kw_only=True)
class IacoParams:
    """Reference-[40] IACO parameters (Table 1 defaults where they apply; lengths in cells).

    Attributes:
        ants, iterations, alpha, beta: eq. 1 (40, 100, 1, 8).
        rho: evaporation coefficient.
        q: ant-cycle deposit constant Q.
        sigma: elitist weight on the best-so-far path.
        tau0, kappa, band_width: initial pheromone base, band boost and band width (cells).
        tau_min, tau_max: Max-Min bounds.
        q0_start, q0_end: ACS exploitation probability at the first and last iteration.
        gamma, turn_floor: exponent and floor eps of the turning-angle factor.
        max_steps: moves per ant before it counts as lost; None = 4 x (rows + cols).
    """

    ants: int = 40
    iterations: int = 100
    alpha: float = 1.0
    beta: float = 8.0
    rho: float = 0.3
    q: float = 1.0
    sigma: float = 5.0
    tau0: float = 1.0
    kappa: float = 1.0
    band_width: float = 3.0
    tau_min: float = 0.001
    tau_max: float = 20.0
    q0_start: float = 0.5
    q0_end: float = 0.1
    gamma: float = 2.0
    turn_floor: float = 0.1
    max_steps: int | None = None

    def __post_init__(self) -> None:
        check_common(self.ants, self.iterations, self.alpha, self.beta, self.rho, self.max_steps, "iaco")
        check_numbers(self, "iaco", positive=("q", "tau0", "band_width", "tau_min", "tau_max"),
                      non_negative=("sigma", "kappa", "gamma", "turn_floor"))
        for name in ("q0_start", "q0_end"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v < 1):
                raise PlanningError(f"iaco {name} must be in [0, 1), got {v!r}")
        if not self.tau_min < self.tau_max:
            raise PlanningError("iaco tau_min must be below tau_max")


def turn_factor(gamma: float, floor: float) -> np.ndarray:
    """``[9, 8]`` factor by previous move (row 8 = none yet) and candidate move."""
    unit = MOVES / MOVE_COST[:, None]
    cos = unit @ unit.T
    f = (((1.0 + cos) / 2.0 + floor) / (1.0 + floor)) ** gamma
    return np.vstack([f, np.ones((1, 8))])


def segment_distance(shape: tuple[int, int], a: Cell, b: Cell) -> np.ndarray:
    """Distance (cells) of every cell centre from the segment a-b: ``[rows, cols]``."""
    rr, cc = np.indices(shape, dtype=float)
    ar, ac = float(a[0]), float(a[1])
    vr, vc = float(b[0]) - ar, float(b[1]) - ac
    vv = vr * vr + vc * vc
    t = np.zeros(shape) if vv == 0 else np.clip(((rr - ar) * vr + (cc - ac) * vc) / vv, 0.0, 1.0)
    dist: np.ndarray = np.hypot(rr - (ar + t * vr), cc - (ac + t * vc))
    return dist


def plan_iaco(grid: GridMap, start: Cell, goal: Cell, params: IacoParams, rng: np.random.Generator) -> PlanResult:
    """Plan ``start`` -> ``goal`` (cells ``(row, col)``) with the reference-[40] IACO.

    Returns ``success=False`` with a message when no ant ever reached the goal. Raises
    :class:`InvalidEndpointError` / :class:`NoPathError` for bad endpoints or an unreachable goal.
    """
    t0 = time.perf_counter()
    graph = build_graph(grid, start, goal)
    require_reachable(grid, start, goal)
    rows, cols = grid.shape
    eta_beta = inverse_goal_distance(graph, (rows, cols), goal) ** params.beta
    band = params.tau0 * (1.0 + params.kappa * np.exp(-((segment_distance((rows, cols), start, goal)
                                                          / params.band_width) ** 2)))
    tau = np.clip(graph.per_move(band, fill=params.tau0), params.tau_min, params.tau_max)
    turn = turn_factor(params.gamma, params.turn_floor) if params.gamma > 0 else None
    max_steps = step_limit(grid, params.max_steps)
    record = ColonyRecord(graph, "iaco", max_steps)
    n_it = params.iterations
    for it in range(1, n_it + 1):
        frac = 0.0 if n_it == 1 else (it - 1) / (n_it - 1)
        q0 = params.q0_start + (params.q0_end - params.q0_start) * frac
        walks = walk_ants(graph, weight_table(graph, tau, eta_beta, params.alpha), params.ants, rng,
                          max_steps, turn=turn, q0=q0)
        record.add(it, walks)
        lengths = np.maximum(walks.lengths, 1e-9)
        tau *= 1.0 - params.rho
        tau += edge_amounts(graph, walks, np.where(walks.arrived, params.q / lengths, 0.0))
        best = record.best_edges()
        if best is not None and params.sigma > 0 and record.best_length > 0:
            add_on_edges(tau, best, params.sigma * params.q / record.best_length)
        if walks.arrived.sum() > 1:
            worst = int(np.argmax(np.where(walks.arrived, walks.lengths, -math.inf)))
            if walks.lengths[worst] > record.best_length + 1e-9:
                n = int(walks.steps[worst])
                add_on_edges(tau, (walks.cells[worst, :n], walks.moves[worst, :n].astype(np.int64)),
                             -params.q / float(walks.lengths[worst]))
        np.clip(tau, params.tau_min, params.tau_max, out=tau)
    return record.result(time.perf_counter() - t0)
