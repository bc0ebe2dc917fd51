"""D* Lite: incremental shortest paths on the 8-connected grid while the map changes and the
start moves (replanning in flight, issue 25).

The search runs from the goal back towards the start (``g``: cost-to-goal, ``rhs``: its one-step
lookahead), so when the vehicle moves only the key modifier ``km`` grows, and when cells change
only the vertices whose edges changed are updated and the queue repairs what they affect. Moves
and costs are :class:`~companion.planning.grid.GridMap`'s (straight 1, diagonal sqrt 2, no corner
cutting), the heuristic is the octile distance (consistent), so each path is a shortest path on
the grid it was given, the same length as A*'s on it.

Reference: S. Koenig, M. Likhachev, "D* Lite", AAAI 2002, Fig. 3 (the version with ``km``); a
changed vertex's ``rhs`` is recomputed from all its successors (the paper's UpdateVertex), which
handles edges that got cheaper and dearer alike. Lengths in cells.
"""

from __future__ import annotations

import heapq
import math
import time

import numpy as np

from companion.errors import NoPathError, ParameterError
from companion.planning.grid import MOVE_COST, MOVES, SQRT2, Cell, GridMap
from companion.planning.result import PlanResult

INF = math.inf
KEY_EPS = 1e-9  # keys closer than this are equal (sums of 1 and sqrt 2 in different orders)


class DStarLite:
    """One D* Lite search towards ``goal``; :meth:`update` tells it the new grid and start,
    :meth:`plan` returns the shortest path from the start on the latest grid."""

    def __init__(self, grid: GridMap, start: Cell, goal: Cell) -> None:
        grid.check_endpoint(goal, "goal")
        self.rows, self.cols = grid.shape
        self.goal = (int(goal[0]), int(goal[1]))
        self.start = (int(start[0]), int(start[1]))
        n = self.rows * self.cols
        self.g = [INF] * n
        self.rhs = [INF] * n
        self.km = 0.0
        self._mask = grid.move_mask()
        self._codes = self._move_codes(self._mask)
        cols = self.cols
        self._offsets = [int(dr) * cols + int(dc) for dr, dc in MOVES]
        self._costs = [float(c) for c in MOVE_COST]
        self._by_code = [[(self._offsets[k], self._costs[k]) for k in range(8) if code >> k & 1]
                         for code in range(256)]
        self._heap: list[tuple[float, float, int]] = []
        self._key: dict[int, tuple[float, float]] = {}
        gi = self._idx(self.goal)
        self.rhs[gi] = 0.0
        self._push(gi)
        self.expansions = 0

    # -- helpers ------------------------------------------------------------------------------------
    @staticmethod
    def _move_codes(mask: np.ndarray) -> list[int]:
        rows, cols, _ = mask.shape
        codes: list[int] = (mask.reshape(rows * cols, 8) * (1 << np.arange(8))).sum(axis=1).tolist()
        return codes

    def _idx(self, cell: Cell) -> int:
        return cell[0] * self.cols + cell[1]

    def _h(self, u: int) -> float:
        """Octile distance (cells) from the start to vertex ``u``."""
        ur, uc = divmod(u, self.cols)
        dr, dc = abs(ur - self.start[0]), abs(uc - self.start[1])
        return (SQRT2 - 1.0) * min(dr, dc) + max(dr, dc)

    def _calc_key(self, u: int) -> tuple[float, float]:
        m = min(self.g[u], self.rhs[u])
        return (m + self._h(u) + self.km, m)

    def _push(self, u: int) -> None:
        k = self._calc_key(u)
        self._key[u] = k
        heapq.heappush(self._heap, (k[0], k[1], u))

    def _top(self) -> tuple[tuple[float, float], int] | None:
        heap, keys = self._heap, self._key
        while heap:
            k1, k2, u = heap[0]
            if keys.get(u) == (k1, k2):
                return (k1, k2), u
            heapq.heappop(heap)  # stale: the vertex was re-keyed or removed
        return None

    def _update_vertex(self, u: int) -> None:
        if u != self._goal_idx:
            best = INF
            g = self.g
            for off, cost in self._by_code[self._codes[u]]:
                v = g[u + off] + cost
                if v < best:
                    best = v
            self.rhs[u] = best
        if self.g[u] != self.rhs[u]:
            self._push(u)
        else:
            self._key.pop(u, None)

    @property
    def _goal_idx(self) -> int:
        return self.goal[0] * self.cols + self.goal[1]

    def _compute(self) -> None:
        s = self._idx(self.start)
        g, rhs = self.g, self.rhs
        by_code, codes = self._by_code, self._codes
        while True:
            top = self._top()
            if top is None:
                break
            k_old, u = top
            k_start = self._calc_key(s)
            # Ties with the start's key (to rounding: octile sums differ in the last bit) are
            # expanded too (the paper stops at <): a vertex left inconsistent at the start's key
            # could otherwise lead the path extraction into a region whose costs are stale.
            if not (k_old[0] <= k_start[0] + KEY_EPS or rhs[s] != g[s]):
                break
            self.expansions += 1
            k_new = self._calc_key(u)
            if k_old < k_new:
                self._push(u)
            elif g[u] > rhs[u]:
                g[u] = rhs[u]
                self._key.pop(u, None)
                for off, _ in by_code[codes[u]]:
                    self._update_vertex(u + off)
            else:
                g[u] = INF
                self._update_vertex(u)
                for off, _ in by_code[codes[u]]:
                    self._update_vertex(u + off)

    # -- the interface ----------------------------------------------------------------------------------
    def update(self, grid: GridMap, start: Cell) -> int:
        """The vehicle is at ``start`` and the map is now ``grid`` (same shape); returns how many
        vertices had an edge change."""
        if grid.shape != (self.rows, self.cols):
            raise ParameterError(f"grid shape changed from {(self.rows, self.cols)} to {grid.shape}")
        start = (int(start[0]), int(start[1]))
        old_start = self.start
        self.start = start
        # km grows by how far the start moved (keys stay lower bounds): h from the old start.
        dr, dc = abs(start[0] - old_start[0]), abs(start[1] - old_start[1])
        self.km += (SQRT2 - 1.0) * min(dr, dc) + max(dr, dc)
        mask = grid.move_mask()
        changed = np.flatnonzero((mask != self._mask).any(axis=2).ravel())
        self._mask = mask
        self._codes = self._move_codes(mask)
        for u in changed.tolist():
            self._update_vertex(u)  # rhs from its successors on the new moves (none: inf)
        return int(changed.size)

    def plan(self) -> PlanResult:
        """The shortest path from the start to the goal on the latest grid (NoPathError if none)."""
        t0 = time.perf_counter()
        grid_start = self.start
        s = self._idx(grid_start)
        if self._codes[s] == 0 and s != self._goal_idx:
            raise NoPathError(f"start {grid_start[0]},{grid_start[1]} has no legal move (inside an obstacle's inflation)")
        self._compute()
        if not math.isfinite(self.g[s]) and s != self._goal_idx:
            raise NoPathError(f"goal {self.goal[0]},{self.goal[1]} is not reachable from {grid_start[0]},{grid_start[1]}")
        path = [grid_start]
        u = s
        g = self.g
        limit = self.rows * self.cols
        while u != self._goal_idx and len(path) <= limit:
            best, nxt = INF, -1
            for off, cost in self._by_code[self._codes[u]]:
                v = u + off
                c = cost + g[v]
                if c < best:
                    best, nxt = c, v
            if nxt < 0:
                raise NoPathError("D* Lite: the path broke off (no successor with a finite cost)")
            u = nxt
            path.append(divmod(u, self.cols))
        length = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(path, path[1:]))
        return PlanResult(algorithm="dstar-lite", path=tuple((int(r), int(c)) for r, c in path), length=length,
                          runtime_s=time.perf_counter() - t0, success=True)


def plan_dstar_lite(grid: GridMap, start: Cell, goal: Cell) -> PlanResult:
    """A one-off D* Lite search (the first plan of a :class:`DStarLite`): the shortest path."""
    grid.check_endpoint(start, "start")
    return DStarLite(grid, start, goal).plan()
