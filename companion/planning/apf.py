"""Artificial potential field (APF) on the grid: the classic field and the paper's improved one.

All distances are in **cells** (cell-centre to cell-centre, Euclidean); force vectors are given in
the grid's index frame as ``(d_row, d_col)`` components, i.e. ``+row`` = south and ``+col`` = east,
the same frame as :data:`companion.planning.grid.MOVES`, so ``cos(angle)`` between a force and
move ``k`` is ``force . MOVES[k] / (|force| |MOVES[k]|)``.

Fields (paper section 2.2 and 2.3(3), P = cell centre, G = goal, d_obs = distance from P to the
nearest cell centre of an *inflated* obstacle, the cells a planner must avoid, by
``scipy.ndimage.distance_transform_edt``; the map border is not an obstacle):

* attraction, eq. 5/6: ``U_att = 0.5 zeta d(P,G)^2``, ``F_att = zeta d(P,G) n_PG = zeta (G - P)``.
* classic repulsion, eq. 7/8 (``d_obs <= d0``, else 0):
  ``U_rep = 0.5 eta (1/d_obs - 1/d0)^2``, ``F_rep = eta (1/d_obs - 1/d0) / d_obs^2 n_OP``.
* improved repulsion, eq. 14/15 (``d_obs <= d0``, else 0):
  ``U''_rep = 0.5 eta d(P,G)^2 exp(-d_obs^2)``, ``F'_r = eta d(P,G)^2 exp(-d_obs^2) n_OP``.
  Eq. 15 is used as printed: it is the paper's stated force, not the exact gradient of eq. 14
  (that would add a term along n_PG); what matters is that it vanishes at the goal (eq. 15's point:
  the goal is reachable even with obstacles around it).
* resultant, eq. 16: ``F = F_att + F_rep``.

``n_OP`` is the unit vector from the nearest obstacle cell centre to P.

:func:`plan_apf` descends the *potential* ``U = U_att + U_rep`` greedily over legal moves (8
neighbours, no corner cutting, never revisiting a cell). When no unvisited neighbour has a lower
potential than the current cell the descent is in a local minimum: the result is an honest failure
(``success=False``, ``deadlock_cell``), never a made-up path.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import ndimage

from companion.errors import PlanningError
from companion.planning.grid import MOVE_COST, MOVES, Cell, GridMap, path_length
from companion.planning.result import PlanResult

Variant = Literal["classic", "improved"]

#: Repulsive gain used when ``ApfParams.eta`` is None: the two laws scale very differently
#: (eq. 15 carries the factor d(P,G)^2), so one number cannot suit both.
DEFAULT_ETA = {"classic": 30.0, "improved": 0.1}


@dataclass(frozen=True, kw_only=True)
class ApfParams:
    """Potential-field gains (distances in cells).

    Attributes:
        zeta: attractive gain (eq. 5/6).
        eta: repulsive gain (eq. 7/8 or 14/15); None = :data:`DEFAULT_ETA` for the variant.
        d0: influence distance of obstacles, cells (repulsion is zero beyond it).
        variant: ``"classic"`` (eq. 7/8) or ``"improved"`` (eq. 14/15).
        max_steps: bound on descent steps for :func:`plan_apf`; None = rows * cols.
    """

    zeta: float = 1.0
    eta: float | None = None
    d0: float = 3.0
    variant: Variant = "improved"
    max_steps: int | None = None

    def __post_init__(self) -> None:
        if self.variant not in ("classic", "improved"):
            raise PlanningError(f"apf variant must be 'classic' or 'improved', got {self.variant!r}")
        for name in ("zeta", "d0"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0 and math.isfinite(v)):
                raise PlanningError(f"apf {name} must be a positive number, got {v!r}")
        if self.eta is not None and (isinstance(self.eta, bool) or not isinstance(self.eta, (int, float))
                                     or not (self.eta >= 0 and math.isfinite(self.eta))):
            raise PlanningError(f"apf eta must be a non-negative number, got {self.eta!r}")
        if self.max_steps is not None and (isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int)
                                           or self.max_steps < 1):
            raise PlanningError(f"apf max_steps must be a positive integer, got {self.max_steps!r}")

    @property
    def repulsive_gain(self) -> float:
        """The eta actually used (explicit value or the variant's default)."""
        return float(DEFAULT_ETA[self.variant] if self.eta is None else self.eta)


@dataclass(frozen=True, eq=False)
class PotentialField:
    """Every per-cell quantity of the field, arrays ``[rows, cols]`` unless stated.

    Attributes:
        potential: ``U_att + U_rep``; ``inf`` on blocked (inflated) cells.
        force: resultant force ``[rows, cols, 2]`` as (d_row, d_col), raw (not normalised), in
            gain x cells units; zero on blocked cells and at the goal.
        goal_distance: Euclidean d(P, G), cells.
        obstacle_distance: d(P, P_obs) to the nearest inflated obstacle cell centre, cells
            (``inf`` on a map without obstacles, 0 on obstacle cells).
    """

    potential: np.ndarray
    force: np.ndarray
    goal_distance: np.ndarray
    obstacle_distance: np.ndarray


def obstacle_distance(grid: GridMap) -> tuple[np.ndarray, np.ndarray]:
    """Distance (cells) from every cell centre to the nearest inflated obstacle cell centre.

    Returns ``(distance [rows, cols], nearest [2, rows, cols])`` where ``nearest`` holds the row and
    column of that obstacle cell. Without obstacles distance is ``inf`` and nearest is the cell itself.
    """
    blocked = grid.inflated
    if not blocked.any():
        idx = np.indices(grid.shape)
        return np.full(grid.shape, math.inf), idx
    dist, nearest = ndimage.distance_transform_edt(~blocked, return_indices=True)
    return dist.astype(float), nearest


def potential_field(grid: GridMap, goal: Cell, params: ApfParams = ApfParams()) -> PotentialField:
    """Compute potential and resultant force of ``params.variant`` at every cell (vectorised)."""
    rows, cols = grid.shape
    rr, cc = np.indices((rows, cols), dtype=float)
    to_goal = np.stack([goal[0] - rr, goal[1] - cc], axis=-1)  # (d_row, d_col) from P to G
    d_goal = np.hypot(to_goal[..., 0], to_goal[..., 1])
    d_obs, nearest = obstacle_distance(grid)
    from_obs = np.stack([rr - nearest[0], cc - nearest[1]], axis=-1)  # from obstacle O to P
    eta = params.repulsive_gain
    zeta = float(params.zeta)

    u_att = 0.5 * zeta * d_goal**2
    f_att = zeta * to_goal  # zeta * d(P,G) * unit(P->G)

    inside = (d_obs <= params.d0) & (d_obs > 0)
    safe_d = np.where(inside, d_obs, 1.0)
    n_op = from_obs / safe_d[..., None]
    if params.variant == "classic":
        u_rep = np.where(inside, 0.5 * eta * (1.0 / safe_d - 1.0 / params.d0) ** 2, 0.0)
        mag = np.where(inside, eta * (1.0 / safe_d - 1.0 / params.d0) / safe_d**2, 0.0)
    else:
        decay = np.exp(-(safe_d**2))
        u_rep = np.where(inside, 0.5 * eta * d_goal**2 * decay, 0.0)
        mag = np.where(inside, eta * d_goal**2 * decay, 0.0)
    force = f_att + mag[..., None] * n_op
    blocked = grid.inflated
    force[blocked] = 0.0
    force[goal[0], goal[1]] = 0.0
    potential = np.where(blocked, math.inf, u_att + u_rep)
    for a in (potential, force, d_goal, d_obs):
        a.setflags(write=False)
    return PotentialField(potential=potential, force=force, goal_distance=d_goal, obstacle_distance=d_obs)


def resultant_force(grid: GridMap, goal: Cell, params: ApfParams = ApfParams()) -> np.ndarray:
    """Resultant force (eq. 16) at every cell: float ``[rows, cols, 2]`` = (d_row, d_col), raw.

    Not normalised (divide by ``np.linalg.norm(f, axis=-1, keepdims=True)`` for directions; the norm
    is 0 on blocked cells and at the goal). Defaults to the improved field (eq. 15).
    """
    return potential_field(grid, goal, params).force


def plan_apf(grid: GridMap, start: Cell, goal: Cell, params: ApfParams = ApfParams()) -> PlanResult:
    """Greedy descent of the potential from ``start`` to ``goal``; cells ``(row, col)``.

    Each step moves to the legal, not yet visited neighbour with the lowest potential, and only if
    that potential is lower than the current cell's. Failure (local minimum, step limit) returns
    ``success=False`` with ``deadlock_cell``, an empty ``path`` and a ``message``; bad endpoints raise
    :class:`InvalidEndpointError`.
    """
    t0 = time.perf_counter()
    start = (int(start[0]), int(start[1]))
    goal = (int(goal[0]), int(goal[1]))
    grid.check_endpoint(start, "start")
    grid.check_endpoint(goal, "goal")
    field = potential_field(grid, goal, params)
    u = field.potential
    mask = grid.move_mask()
    rows, cols = grid.shape
    max_steps = params.max_steps if params.max_steps is not None else rows * cols
    visited = np.zeros(grid.shape, dtype=bool)
    cell = start
    visited[cell] = True
    path = [cell]
    deadlock: Cell | None = None
    message = ""
    while cell != goal:
        if len(path) > max_steps:
            deadlock = cell
            message = f"step limit of {max_steps} reached at {cell[0]},{cell[1]}"
            break
        legal = mask[cell[0], cell[1]]
        nr = cell[0] + MOVES[:, 0]
        nc = cell[1] + MOVES[:, 1]
        cand = np.full(8, math.inf)
        ok = legal.copy()
        ok[ok] &= ~visited[nr[ok], nc[ok]]
        cand[ok] = u[nr[ok], nc[ok]]
        # Among equal potentials prefer the straight step (shorter), then the lower move index.
        order = np.lexsort((np.arange(8), MOVE_COST, cand))
        k = int(order[0])
        if not ok[k] or not cand[k] < u[cell[0], cell[1]]:
            deadlock = cell
            message = f"deadlock in a local minimum at {cell[0]},{cell[1]}"
            break
        cell = (int(nr[k]), int(nc[k]))
        visited[cell] = True
        path.append(cell)
    runtime = time.perf_counter() - t0
    if deadlock is not None:
        return PlanResult(algorithm="apf", path=(), length=math.inf, runtime_s=runtime, success=False,
                          deadlock_cell=deadlock, message=message)
    return PlanResult(algorithm="apf", path=tuple(path), length=path_length(path), runtime_s=runtime,
                      success=True)
