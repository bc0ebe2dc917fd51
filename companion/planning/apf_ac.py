"""The paper's improved artificial potential field ant colony (APF-AC), section 2.3-2.4, STEPs 1-9.

Everything is in cells; pheromone is per directed edge ``tau[cell, k]`` (see
:mod:`companion.planning.colony`), moves k index :data:`~companion.planning.grid.MOVES`. The
planner sees what ACO and IACO see: the inflated grid, start, goal, the same step limit. It never
calls the exact distance field (that is :mod:`companion.planning.apf_ac_geodesic`, ours).

Each piece and the sentence it implements ("..." quotes the paper; *choice* marks where the text is
silent or contradicts itself, every choice is a parameter):

* eq. 1 + tabu list: ``p_ij ~ tau_ij^alpha eta_ij^beta`` over ``allowed_k``, the legal neighbours
  not yet visited ("must add the selected path point to the taboo table").
* STEP 2 "calculate the Euclidean distance between each path node and the endpoint to determine
  the initial heuristic information distribution": the Euclidean d(j, G) is what the field of
  eq. 5/14 is built on; ``goal_distance="euclidean"`` uses it directly as L_jg (ablation).
* eq. 13-16 + STEP 4 "calculate the magnitude and direction of the potential field resultant force
  on the node ... and calculate the angle between the resultant force and each optional node":
  F'(i) from :func:`companion.planning.apf.potential_field` (improved variant); *choice* (no
  formula): the angle term ``a_ij = ((1 + cos theta_ij) / 2 + eps) / (1 + eps)``, eps =
  ``angle_floor``; it multiplies eq. 12's distance term inside eta.
* eq. 12, L_jg "the distance from the node j to the target point g obtained using the artificial
  potential field method": the length of the improved-field descent from j
  (:func:`apf_distance`, the rule of :func:`companion.planning.apf.plan_apf`). *choice*
  (``trap_tail``): the text does not say what L_jg is where the descent deadlocks in a local
  minimum m != G (section 2.2: "it is prone to deadlock in global planning"). ``"unknown"``
  (default): the field gives no distance there, L_jg is unknown until STEP 7's S knows it; eq. 12
  then ranks an unknown candidate like the worst known one of the step (all alike when none is
  known). Every known L_jg is then the length of a walkable descent path, never through an
  obstacle. ``"straight"`` (ablation): the descent continues with the straight d(m, G), which cuts
  through the walls of the trap and makes trap cells look close.
* eq. 12's ranking ``1 - (l_ij + L_jg) / sum_{s in allowed_k} (l_is + L_sg)``: ``ranking="printed"``
  uses it as printed over the allowed (non-tabu) candidates. With 8 candidates tens of cells from
  the goal it is ~7/8 for every move, so even beta = 8 barely separates them;
  ``ranking="best"`` (*choice*) keeps the same quantity c = l_ij + L_jg but measures it against the
  best legal neighbour, ``1 / (1 + (c_ij - min_s c_is) / detour_scale)``; the tabu list still removes
  visited candidates from eq. 1. Measured against the best *legal* neighbour the row of a cell does
  not depend on the ant, so the compiled walk caches ``eta^beta`` per cell until beta (each
  iteration) or a neighbour's L_jg (STEP 7) changes: 7x less kernel time than ranking every step.
* eq. 12's decay ``exp(N_cmax / N_c - 1)`` multiplies every candidate of a step alike, so it cancels
  in eq. 1, and the xi the text describes ("By setting xi, the inflection point position can be
  adjusted") is not in the formula. ``decay="printed"`` applies it as printed (no effect);
  ``decay="exponent"`` (*choice*) lets "the role of heuristic information diminish" as an exponent:
  ``beta_eff = beta (floor + (1 - floor) s(N_c))``, logistic s with its knee at ``0.19 xi`` of the
  iterations (xi 1.2-1.5 -> 23-29 %, "the first 20%-30% of the iteration"; xi > 1 moves it right).
* STEP 3 "the unbalanced allocation of the pheromone is carried out according to the starting and
  target points' positions" (no formula, *choice*): ``tau0 (1 + kappa d(S,G) / (d(S,j) + d(j,G)))``,
  highest on the straight line S-G.
* STEP 6 "when an ant has finished searching the path ... pheromone rewards are given to the ants
  who have established a complete path [eq. 9] ... punishment ... to the lost ants [eq. 10]. Then
  turn back to step 3 and start the search process for the next ant": ``local_update="ant"``
  applies ``+psi / L_k`` (eq. 9) or ``-punish / l_m`` (eq. 10, l_m the lost ant's walked length) to
  the ant's edges right after it, so the next ant sees it; ``"iteration"`` sums them and adds them
  in eq. 11 after all ants (a batch; measured side by side in ``companion bench planning``).
  *choice* on eq. 10/11's sign: eq. 10 accumulates ``-1/l_m`` and eq. 11 subtracts the sum again,
  which would reward lost ants; the text says "suppress", so the net effect is ``-1/l_m``.
* STEP 7 "Create a distance matrix S to reserve the actual distance between the path node and the
  target point that each ant passes through, and realize the role of dynamically adjusting the
  heuristic information ... according to formula (12)": S[j] = the shortest remaining walked length
  from j to the goal of any arrived ant so far. *choice* (``learn_distances``) of how S adjusts
  eq. 12: ``"replace"`` (default): the walked distance replaces the field's L_jg wherever S knows
  it ("the actual distance"); ``"min"``: ``L_jg = min(S[j], field)`` (the shorter of two walkable
  lengths); ``"off"``: S is kept but never read (ablation). Updated with the local update (per
  ant or per iteration).
* eq. 3/4/11 + STEP 8 "the global pheromone volatility coefficient is determined according to
  formula (3). The pheromone of the path of the best ant is updated according to formula (9), and
  the path of the worst ant is updated according to formula (10)": ``tau <- (1 - rho) tau + sum_k
  Q / L_k`` over arrived ants, then ``+psi / L_best`` on the best ant and ``-punish / L_worst`` on
  the iteration's longest arrived ant. *choice* (``elite``): the best ant is the best-so-far path
  (``"so-far"``) or the iteration's best (``"iteration"``, default: the tuning search's choice).
  *choice*: ``tau_min <= tau <= tau_max`` after every update (the text never says how tau stays
  positive); ``tau_min = 0.001`` so punished dead-end edges really fade.
* Defaults of the parameters the paper does not give were tuned on the generated tuning maps
  only (:mod:`companion.planning.mapgen`, ``TRAIN_SEEDS``); the search, its seeds and the figures
  on the disjoint test maps are in docs/planning.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from companion.errors import PlanningError
from companion.planning import kernels
from companion.planning.apf import ApfParams, potential_field
from companion.planning.colony import (
    STOP,
    ColonyGraph,
    ColonyRecord,
    Walks,
    build_graph,
    check_common,
    check_numbers,
    check_walk_memory,
    step_limit,
    edge_amounts,
    require_reachable,
)
from companion.planning.grid import MOVE_COST, MOVES, Cell, GridMap
from companion.planning.pheromone import (PHEROMONE_STORES, DensePheromone, SparsePheromone, apply_update,
                                          initial_capacity)
from companion.planning.result import PlanResult

TRAP_TAILS = ("unknown", "straight")
#: STEP 7 readings, by the code the kernel takes (index = code)
LEARN_MODES = ("off", "min", "replace")


@dataclass(frozen=True, kw_only=True)
class ApfAcParams:
    """APF-AC parameters (paper Table 1 where it gives them; lengths in cells). The defaults of the
    parameters the paper does not give come from a random search on the tuning maps only
    (``companion bench planning --tune``, seeds in docs/planning-tuning.json).

    Attributes:
        ants, iterations, alpha, beta: eq. 1 (Table 1: 40, 100-200, 1, 8).
        xi: heuristic decline coefficient (Table 1: 1.2-1.5); knee of the decay at 0.19 xi.
        beta_floor: fraction of beta kept after the decay (``decay="exponent"``).
        decay: ``"exponent"`` or ``"printed"`` (cancels in eq. 1, see the module docstring).
        rho: evaporation coefficient (eq. 3/11).
        q: ant-cycle deposit constant Q (eq. 4, Q / L).
        psi: reward constant Psi of eq. 9 (local and best-ant reward).
        punish: scale of eq. 10's punishment (1 = as printed, ``1 / l_m``).
        tau0, kappa: base initial pheromone and weight of the start/goal ellipse (STEP 3).
        tau_min, tau_max: pheromone bounds.
        angle_floor: eps of the angle term (STEP 4); large = weak force guidance.
        goal_distance: L_jg from ``"potential"`` (field descent length) or ``"euclidean"`` (STEP 2).
        trap_tail: L_jg where the descent deadlocks: ``"unknown"`` (until S knows it) or
            ``"straight"`` (d(m, G) from the local minimum m, through obstacles).
        ranking: eq. 12's distance term ``"printed"`` or ``"best"`` (against the best candidate).
        detour_scale: cells of extra c_ij that halve the ``"best"`` ranking.
        local_update: STEP 6 ``"ant"`` (ant by ant, as the paper says) or ``"iteration"`` (batch).
        learn_distances: STEP 7, how S enters eq. 12: ``"replace"`` the field's L_jg where S knows
            a walked distance, ``"min"`` of the two, or ``"off"``.
        elite: STEP 8's best ant, ``"iteration"`` or ``"so-far"``.
        apf: gains of the improved potential field (eq. 13-16).
        max_steps: moves per ant before it counts as lost; None = 4 x (rows + cols), as for ACO.
        pheromone: the store, ``"dense"`` or ``"sparse"`` (:mod:`companion.planning.pheromone`);
            the same plan either way, a memory/time trade.
    """

    ants: int = 40
    iterations: int = 100
    alpha: float = 1.0
    beta: float = 8.0
    xi: float = 1.452
    beta_floor: float = 0.159
    decay: Literal["exponent", "printed"] = "exponent"
    rho: float = 0.066
    q: float = 1.0
    psi: float = 4.312
    punish: float = 0.209
    tau0: float = 1.0
    kappa: float = 0.758
    tau_min: float = 0.001
    tau_max: float = 20.0
    angle_floor: float = 0.802
    goal_distance: Literal["potential", "euclidean"] = "potential"
    trap_tail: Literal["unknown", "straight"] = "unknown"
    ranking: Literal["best", "printed"] = "best"
    detour_scale: float = 16.173
    local_update: Literal["ant", "iteration"] = "ant"
    learn_distances: Literal["replace", "min", "off"] = "replace"
    elite: Literal["iteration", "so-far"] = "iteration"
    apf: ApfParams = field(default_factory=lambda: ApfParams(variant="improved"))
    max_steps: int | None = None
    pheromone: Literal["dense", "sparse"] = "dense"

    def __post_init__(self) -> None:
        check_common(self.ants, self.iterations, self.alpha, self.beta, self.rho, self.max_steps, "apf-ac")
        check_numbers(self, "apf-ac", positive=("xi", "q", "tau0", "tau_min", "tau_max", "detour_scale"),
                      non_negative=("psi", "punish", "kappa", "angle_floor"))
        if not 0 <= self.beta_floor <= 1:
            raise PlanningError(f"apf-ac beta_floor must be in [0, 1], got {self.beta_floor!r}")
        for name, allowed in (("decay", ("exponent", "printed")), ("goal_distance", ("potential", "euclidean")),
                              ("ranking", ("best", "printed")), ("local_update", ("ant", "iteration")),
                              ("elite", ("iteration", "so-far")), ("pheromone", PHEROMONE_STORES),
                              ("trap_tail", TRAP_TAILS), ("learn_distances", LEARN_MODES)):
            if getattr(self, name) not in allowed:
                raise PlanningError(f"apf-ac {name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        if not self.tau_min < self.tau_max:
            raise PlanningError("apf-ac tau_min must be below tau_max")


def heuristic_decay(iteration: int, iterations: int, xi: float, floor: float) -> float:
    """Fraction of beta used in 1-based ``iteration`` (1 early, ``floor`` late; knee 0.19 xi)."""
    knee, width = 0.19 * xi, 0.05
    x = (iteration / iterations - knee) / width
    s = 1.0 / (1.0 + math.exp(min(x, 700.0)))
    return floor + (1.0 - floor) * s


def iteration_beta(params: ApfAcParams, iteration: int) -> float:
    """Eq. 1's beta in 1-based ``iteration``: decayed (``decay="exponent"``) or constant (``"printed"``:
    ``exp(N_cmax / N_c - 1)`` multiplies every candidate of a step alike and cancels in eq. 1)."""
    if params.decay == "printed":
        return float(params.beta)
    return float(params.beta) * heuristic_decay(iteration, params.iterations, params.xi, params.beta_floor)


def apf_distance(grid: GridMap, goal: Cell, potential: np.ndarray, trap_tail: str = "unknown") -> np.ndarray:
    """L_jg: length (cells) of the potential-field descent from every cell to the goal.

    Each cell's descent step goes to the legal neighbour of lowest potential when that is lower
    (the rule of :func:`companion.planning.apf.plan_apf`, without the visited set since the
    potential strictly falls). Chains are summed by pointer doubling. A descent that ends in a
    local minimum m != goal (the APF deadlock) gets ``inf`` (unknown, ``trap_tail="unknown"``) or
    ``len + d(m, G)`` (``"straight"``, a line through whatever lies between); blocked cells ``inf``.
    """
    rows, cols = grid.shape
    n = rows * cols
    mask = grid.move_mask().reshape(n, 8)
    rr, cc = np.divmod(np.arange(n), cols)
    tr = np.clip(rr[:, None] + MOVES[None, :, 0], 0, rows - 1)
    tc = np.clip(cc[:, None] + MOVES[None, :, 1], 0, cols - 1)
    u = potential.reshape(n)
    # ties: prefer the straight (shorter) step, as plan_apf does
    cand = np.where(mask, u[tr * cols + tc] + 1e-9 * MOVE_COST[None, :], np.inf)
    k = np.argmin(cand, axis=1)
    best = cand[np.arange(n), k]
    moves = best < u
    nxt = np.where(moves, tr[np.arange(n), k] * cols + tc[np.arange(n), k], np.arange(n))
    acc = np.where(moves, MOVE_COST[k], 0.0)
    for _ in range(int(math.ceil(math.log2(max(n, 2)))) + 1):
        acc = acc + acc[nxt]
        nxt = nxt[nxt]
    g = int(goal[0]) * cols + int(goal[1])
    er, ec = np.divmod(nxt, cols)
    trapped = nxt != g
    tail = np.hypot(er - goal[0], ec - goal[1]) if trap_tail == "straight" else np.inf
    extra = np.where(trapped, tail, 0.0)
    out = (acc + extra).reshape(rows, cols)
    out[grid.inflated] = np.inf
    return out


def goal_distance_field(grid: GridMap, goal: Cell, params: ApfAcParams) -> np.ndarray:
    """Per-cell L_jg before any ant walked (cells; ``inf`` on blocked cells)."""
    if params.goal_distance == "euclidean":
        rr, cc = np.indices(grid.shape, dtype=float)
        out = np.hypot(rr - goal[0], cc - goal[1])
        out[grid.inflated] = np.inf
        return out
    pf = potential_field(grid, goal, params.apf)
    return apf_distance(grid, goal, pf.potential, params.trap_tail)


def angle_term(grid: GridMap, goal: Cell, params: ApfAcParams, graph: ColonyGraph) -> np.ndarray:
    """STEP 4: ``a_ij = ((1 + cos theta) / 2 + eps) / (1 + eps)`` per edge ``[cells + 1, 8]``.

    theta is the angle between the resultant force F'(i) of eq. 16 at the current cell i and move
    k; a cell without force (the goal) gives every move 1. Illegal moves get 0.
    """
    force = potential_field(grid, goal, params.apf).force.reshape(-1, 2)
    norm = np.linalg.norm(force, axis=1)
    unit_moves = MOVES / MOVE_COST[:, None]
    cos = np.ones((graph.done + 1, 8))
    nz = np.flatnonzero(norm > 0)
    cos[nz] = (force[nz] / norm[nz, None]) @ unit_moves.T
    eps = params.angle_floor
    a = ((1.0 + cos) / 2.0 + eps) / (1.0 + eps)
    a[~graph.legal] = 0.0
    return a


def initial_cell_pheromone(grid: GridMap, start: Cell, goal: Cell, params) -> np.ndarray:
    """STEP 3 per cell j ``[rows, cols]``: ``tau0 (1 + kappa d(S,G) / (d(S,j) + d(j,G)))``."""
    rr, cc = np.indices(grid.shape, dtype=float)
    d_s = np.hypot(rr - start[0], cc - start[1])
    d_g = np.hypot(rr - goal[0], cc - goal[1])
    d_sg = max(math.hypot(goal[0] - start[0], goal[1] - start[1]), 1.0)
    return params.tau0 * (1.0 + params.kappa * d_sg / np.maximum(d_s + d_g, 1e-9))


def initial_pheromone(grid: GridMap, start: Cell, goal: Cell, params, graph: ColonyGraph) -> np.ndarray:
    """STEP 3: per edge, :func:`initial_cell_pheromone` at the target cell j (tau0 on illegal moves)."""
    tau = graph.per_move(initial_cell_pheromone(grid, start, goal, params), fill=params.tau0)
    tau[graph.done] = params.tau0
    return np.clip(tau, params.tau_min, params.tau_max)


def learn_distances(s_dist: np.ndarray, walks: Walks) -> None:
    """STEP 7 after a batch: each arrived ant's remaining walked length to the goal, kept if smaller."""
    for ant in np.flatnonzero(walks.arrived & (walks.steps > 0)):
        n = int(walks.steps[ant])
        rest = np.cumsum(MOVE_COST[walks.moves[ant, :n][::-1].astype(np.int64)])[::-1]
        cells = walks.cells[ant, :n]
        np.minimum.at(s_dist, cells, rest)


def elite_edges(walks: Walks, record: ColonyRecord, params: ApfAcParams) -> list[tuple[tuple[np.ndarray, np.ndarray], float]]:
    """STEP 8's paths and amounts: ``+psi / L_best`` on the best ant (``elite``), ``-punish / L_worst``
    on the iteration's longest arrived ant (when longer than its best)."""
    out: list[tuple[tuple[np.ndarray, np.ndarray], float]] = []
    arrived = np.flatnonzero(walks.arrived & (walks.steps > 0))
    if arrived.size:
        if params.elite == "so-far":
            best = record.best_edges()
            best_len = record.best_length
        else:
            ant = int(arrived[np.argmin(walks.lengths[arrived])])
            n = int(walks.steps[ant])
            best = (walks.cells[ant, :n], walks.moves[ant, :n].astype(np.int64))
            best_len = float(walks.lengths[ant])
        if best is not None and best_len > 0:
            out.append((best, params.psi / best_len))
        worst = int(arrived[np.argmax(walks.lengths[arrived])])
        if arrived.size > 1 and walks.lengths[worst] > walks.lengths[arrived].min() + 1e-9:
            n = int(walks.steps[worst])
            out.append(((walks.cells[worst, :n], walks.moves[worst, :n].astype(np.int64)),
                        -params.punish / float(walks.lengths[worst])))
    return out


def global_update(tau: np.ndarray, graph: ColonyGraph, walks: Walks, record: ColonyRecord, params: ApfAcParams,
                  local_sum: np.ndarray | None, deposit: np.ndarray | None = None) -> None:
    """Eq. 3/4/11 and STEP 8 on a dense table, in place: evaporation, ``Q / L_k`` (``deposit`` when
    the kernel summed it already), the batch's local sums, best and worst ant."""
    if deposit is None:
        lengths = np.maximum(walks.lengths, 1e-9)
        deposit = edge_amounts(graph, walks, np.where(walks.arrived, params.q / lengths, 0.0))
    apply_update(tau, lambda cells: cells, params, deposit, local_sum, elite_edges(walks, record, params))


def plan_apf_ac(grid: GridMap, start: Cell, goal: Cell, params: ApfAcParams, rng: np.random.Generator, *,
                store_stats: dict | None = None) -> PlanResult:
    """Plan ``start`` -> ``goal`` (cells ``(row, col)``) with the paper's APF-AC (STEPs 1-9).

    Returns ``success=False`` with a message when no ant ever reached the goal. Raises
    :class:`InvalidEndpointError` / :class:`NoPathError` for bad endpoints or an unreachable goal
    (the reachability check is input validation, the ants learn nothing from it).
    ``params.pheromone`` picks the store (:mod:`companion.planning.pheromone`); the plan is the same.
    ``store_stats``, when given, receives the store's peak rows and bytes.
    """
    t0 = time.perf_counter()
    graph = build_graph(grid, start, goal)
    start, goal = graph.cell(graph.start), graph.cell(graph.goal)
    require_reachable(grid, start, goal)
    max_steps = step_limit(grid, params.max_steps)
    check_walk_memory(params.ants, graph.done + 1, max_steps, True)
    l_field = np.append(goal_distance_field(grid, goal, params).ravel(), np.inf)
    angle = angle_term(grid, goal, params, graph)
    local = params.local_update == "ant"
    n1 = graph.done + 1
    store: DensePheromone | SparsePheromone
    if params.pheromone == "sparse":
        cell_tau = np.clip(initial_cell_pheromone(grid, start, goal, params), params.tau_min, params.tau_max)
        store = SparsePheromone(graph.neighbour, graph.done, np.append(cell_tau.ravel(), params.tau0),
                                float(np.clip(params.tau0, params.tau_min, params.tau_max)), not local,
                                initial_capacity(max_steps, n1))
    else:
        store = DensePheromone(initial_pheromone(grid, start, goal, params, graph))
    ranking = 0 if params.ranking == "printed" else 1
    learn = LEARN_MODES.index(params.learn_distances)
    record = ColonyRecord(graph, "apf-ac", max_steps)
    problem = kernels.ApfAcMap(graph.neighbour, MOVE_COST, angle, l_field, graph.start, graph.goal, graph.done)
    buf = kernels.ant_buffers(params.ants, max_steps, n1, graph.done)
    for it in range(1, params.iterations + 1):
        rule = kernels.ApfAcRule(float(params.alpha), iteration_beta(params, it), ranking, float(params.detour_scale),
                                 local, learn, float(params.psi), float(params.punish), float(params.tau_min),
                                 float(params.tau_max), float(params.q), it)
        uniforms = rng.random((max_steps, params.ants))
        buf.moves.fill(STOP)
        buf.cells.fill(graph.done)
        store.clear(not local)
        ant = 0
        while ant < params.ants:
            ant = kernels.apf_ac_ants(problem, rule, store.arrays(), buf, uniforms, ant)
            if ant < params.ants:
                store.grow()
        used = int(buf.steps.max(initial=0))
        walks = Walks(moves=buf.moves[:, :used].copy(), cells=buf.cells[:, :used].copy(), steps=buf.steps.copy(),
                      arrived=buf.arrived.copy(), lengths=buf.lengths.copy())
        record.add(it, walks)
        if not local and learn:
            learn_distances(buf.s_dist, walks)
        store.update(params, local, elite_edges(walks, record, params))
    if store_stats is not None:
        store_stats.update(store.stats())
    return record.result(time.perf_counter() - t0)
