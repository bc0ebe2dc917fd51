"""Exact A* on the 8-connected grid (octile heuristic) and exact distance-to-goal fields.

The reference planner every benchmark compares against: with the octile heuristic (admissible and
consistent for straight cost 1, diagonal cost sqrt 2) A* returns a shortest path. Moves follow
:meth:`GridMap.move_mask` (no corner cutting). Lengths are in cells.

Reference: Hart, Nilsson, Raphael, "A Formal Basis for the Heuristic Determination of Minimum
Cost Paths", IEEE Trans. SSC 4(2), 1968.
"""

from __future__ import annotations

import heapq
import math
import time

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from companion.errors import NoPathError
from companion.planning.grid import MOVE_COST, MOVES, SQRT2, Cell, GridMap
from companion.planning.result import PlanResult


def octile_distance(a: Cell, b: Cell) -> float:
    """Shortest 8-connected distance between two cells on an empty grid, in cells."""
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return (SQRT2 - 1.0) * min(dr, dc) + max(dr, dc)


def plan_astar(grid: GridMap, start: Cell, goal: Cell) -> PlanResult:
    """Shortest start-to-goal path on ``grid`` (cells ``(row, col)``; length in cells).

    Raises:
        InvalidEndpointError: start or goal off the map or inside an (inflated) obstacle.
        NoPathError: the goal is not reachable from the start.
    """
    t0 = time.perf_counter()
    start = (int(start[0]), int(start[1]))
    goal = (int(goal[0]), int(goal[1]))
    grid.check_endpoint(start, "start")
    grid.check_endpoint(goal, "goal")
    rows, cols = grid.shape
    mask = grid.move_mask()
    # Flattened indices keep the inner loop on plain ints: each cell's legal moves are one 8-bit
    # code, and the 256 codes map to ready-made (offset, cost) lists.
    offsets = [int(dr) * cols + int(dc) for dr, dc in MOVES]
    costs = [float(c) for c in MOVE_COST]
    codes = (mask.reshape(rows * cols, 8) * (1 << np.arange(8))).sum(axis=1).tolist()
    by_code = [[(offsets[k], costs[k]) for k in range(8) if code >> k & 1] for code in range(256)]
    s = start[0] * cols + start[1]
    g_idx = goal[0] * cols + goal[1]
    gr, gc = goal
    k_diag = SQRT2 - 1.0

    g_cost = {s: 0.0}
    parent = {s: -1}
    closed: set[int] = set()
    # Ties on f broken by larger g (deeper nodes first), which expands far fewer nodes on open maps.
    heap = [(octile_distance(start, goal), 0.0, s)]
    found = False
    while heap:
        _, neg_g, u = heapq.heappop(heap)
        if u in closed:
            continue
        if u == g_idx:
            found = True
            break
        closed.add(u)
        gu = g_cost[u]
        for off, cost in by_code[codes[u]]:
            v = u + off
            if v in closed:
                continue
            nv = gu + cost
            old = g_cost.get(v)
            if old is not None and nv >= old - 1e-12:
                continue
            g_cost[v] = nv
            parent[v] = u
            vr, vc = divmod(v, cols)
            dr, dc = abs(vr - gr), abs(vc - gc)
            h = k_diag * (dr if dr < dc else dc) + (dr if dr > dc else dc)
            heapq.heappush(heap, (nv + h, -nv, v))
    if not found:
        raise NoPathError(f"goal {goal[0]},{goal[1]} is not reachable from start {start[0]},{start[1]}")
    path: list[Cell] = []
    u = g_idx
    while u != -1:
        path.append(divmod(u, cols))
        u = parent[u]
    path.reverse()
    return PlanResult(
        algorithm="astar",
        path=tuple((int(r), int(c)) for r, c in path),
        length=float(g_cost[g_idx]),
        runtime_s=time.perf_counter() - t0,
        success=True,
    )


def move_graph(grid: GridMap) -> csr_matrix:
    """Sparse adjacency of legal moves: entry (u, v) = step cost in cells, u/v = row*cols+col."""
    rows, cols = grid.shape
    mask = grid.move_mask()
    r, c, k = np.nonzero(mask)
    u = r * cols + c
    v = (r + MOVES[k, 0]) * cols + (c + MOVES[k, 1])
    return csr_matrix((MOVE_COST[k], (u, v)), shape=(rows * cols, rows * cols))


def distance_to_goal(grid: GridMap, goal: Cell) -> np.ndarray:
    """Exact shortest-path distance (cells) from every cell to ``goal``; ``inf`` where unreachable.

    float ``[rows, cols]``; blocked cells are ``inf``. Moves are symmetric (a legal move is legal
    backwards too), so one Dijkstra from the goal gives every cell's distance to it.
    """
    grid.check_endpoint((int(goal[0]), int(goal[1])), "goal")
    rows, cols = grid.shape
    dist = dijkstra(move_graph(grid), directed=True, indices=int(goal[0]) * cols + int(goal[1]))
    out = np.asarray(dist, dtype=float).reshape(rows, cols)
    out[grid.inflated] = math.inf
    return out
