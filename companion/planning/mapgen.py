"""Seeded map generator for planner tuning and testing: the paper's kinds of maps, never seen twice.

One integer seed gives one map (``numpy.random.default_rng(seed)``; same seed, same map):

* ``"random"``: independent obstacle cells at a density of 10-35 %, plus a few 2x2-4x4 blocks;
* ``"trap"``: 1-4 concave U-shaped traps (the configuration that deadlocks a potential field),
  their open side towards the start so that the straight line start-goal runs into them, on a
  5-15 % random clutter;
* ``"rooms"``: a grid of rooms whose walls have one or two doors each, corridors between them, and
  a little clutter (the indoor/harbour kind of map, many dead ends).

Sides are 20-64 cells (rows and columns drawn apart). Start and goal sit in opposite corner regions
(the paper's set-up), on free cells at least 0.6 x the map diagonal apart. Every map has a path: the
generator checks it with A* and redraws (from the same generator, so still one map per seed) when
the goal is unreachable. The A* length is kept as the map's optimum.

The tuning set (:data:`TRAIN_SEEDS`) and the test set (:data:`TEST_SEEDS`) are disjoint seed ranges:
parameters are tuned on the first only, figures reported on the second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.errors import NoPathError, PlanningError
from companion.planning.grid import Cell, GridMap, make_grid

KINDS = ("random", "trap", "rooms")
#: seeds of the tuning set and of the test set (disjoint ranges)
TRAIN_SEEDS = range(1000, 1100)
TEST_SEEDS = range(5000, 5100)
SETS = {"train": TRAIN_SEEDS, "test": TEST_SEEDS}
MIN_SIDE, MAX_SIDE = 20, 64
#: redraws before a seed is declared unusable (never reached in the seed ranges above)
MAX_TRIES = 50


@dataclass(frozen=True, eq=False)
class GeneratedMap:
    """One generated planning problem (cells ``(row, col)``, lengths in cells)."""

    name: str
    seed: int
    kind: str
    grid: GridMap
    start: Cell
    goal: Cell
    optimum: float


def _random_occupancy(rng: np.random.Generator, rows: int, cols: int) -> np.ndarray:
    density = rng.uniform(0.10, 0.35)
    occ = rng.random((rows, cols)) < density * 0.85
    for _ in range(int(rng.integers(2, 6))):
        h, w = (int(v) for v in rng.integers(2, 5, size=2))
        r, c = int(rng.integers(0, rows - h)), int(rng.integers(0, cols - w))
        occ[r:r + h, c:c + w] = True
    return occ


def _trap_occupancy(rng: np.random.Generator, rows: int, cols: int, start: Cell, goal: Cell) -> np.ndarray:
    occ = rng.random((rows, cols)) < rng.uniform(0.05, 0.15)
    # a unit vector from start to goal; traps open towards the start, their back towards the goal
    dr, dc = goal[0] - start[0], goal[1] - start[1]
    norm = math.hypot(dr, dc)
    ur, uc = dr / norm, dc / norm
    for _ in range(int(rng.integers(1, 5))):
        t = rng.uniform(0.3, 0.75)
        side = rng.uniform(-0.15, 0.15) * min(rows, cols)
        cr = int(round(start[0] + t * dr - side * uc))
        cc = int(round(start[1] + t * dc + side * ur))
        size = int(rng.integers(6, max(7, min(rows, cols) // 2)))
        depth = int(rng.integers(max(3, size // 2), size + 1))
        # the U: a back wall across the line start-goal, two arms towards the start
        back_r, back_c = cr + ur * depth / 2, cc + uc * depth / 2
        for s in np.linspace(-size / 2, size / 2, 2 * size + 1):
            occ[_clip(back_r - s * uc, rows), _clip(back_c + s * ur, cols)] = True
        for arm in (-size / 2, size / 2):
            for d in np.linspace(0, depth, 2 * depth + 1):
                occ[_clip(back_r - arm * uc - d * ur, rows), _clip(back_c + arm * ur - d * uc, cols)] = True
    return occ


def _clip(x: float, n: int) -> int:
    return int(min(max(round(x), 0), n - 1))


def _rooms_occupancy(rng: np.random.Generator, rows: int, cols: int) -> np.ndarray:
    occ = np.zeros((rows, cols), dtype=bool)
    room = int(rng.integers(6, 12))
    wall_rows = list(range(room, rows - 3, room))
    wall_cols = list(range(room, cols - 3, room))
    for r in wall_rows:
        occ[r, :] = True
    for c in wall_cols:
        occ[:, c] = True
    # doors: every wall segment between two crossings gets one or two gaps
    edges_r = [0] + wall_rows + [rows]
    edges_c = [0] + wall_cols + [cols]
    for r in wall_rows:
        for a, b in zip(edges_c[:-1], edges_c[1:]):
            for _ in range(int(rng.integers(1, 3))):
                if b - a > 2:
                    c = int(rng.integers(a + 1, b - 1))
                    occ[r, c:c + 2] = False
    for c in wall_cols:
        for a, b in zip(edges_r[:-1], edges_r[1:]):
            for _ in range(int(rng.integers(1, 3))):
                if b - a > 2:
                    r = int(rng.integers(a + 1, b - 1))
                    occ[r:r + 2, c] = False
    # a few walls closed again (dead-end rooms) and some clutter
    occ |= rng.random((rows, cols)) < rng.uniform(0.0, 0.08)
    return occ


def _endpoints(rng: np.random.Generator, rows: int, cols: int) -> tuple[Cell, Cell]:
    """Start near one corner, goal near the opposite one (which pair of corners: drawn)."""
    m_r, m_c = max(2, rows // 8), max(2, cols // 8)
    a = (int(rng.integers(0, m_r)), int(rng.integers(0, m_c)))
    b = (rows - 1 - int(rng.integers(0, m_r)), cols - 1 - int(rng.integers(0, m_c)))
    if rng.random() < 0.5:  # the other diagonal
        a, b = (a[0], cols - 1 - a[1]), (b[0], cols - 1 - b[1])
    return (a, b) if rng.random() < 0.5 else (b, a)


def generate_map(seed: int, kind: str | None = None) -> GeneratedMap:
    """The map of ``seed`` (kind drawn from the seed unless given); same seed, same map.

    Raises :class:`PlanningError` for a bad seed or kind.
    """
    from companion.planning.astar import plan_astar

    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise PlanningError(f"map seed must be a non-negative integer, got {seed!r}")
    if kind is not None and kind not in KINDS:
        raise PlanningError(f"map kind must be one of {', '.join(KINDS)}, got {kind!r}")
    rng = np.random.default_rng(seed)
    kind = kind or KINDS[int(rng.integers(0, len(KINDS)))]
    rows, cols = (int(v) for v in rng.integers(MIN_SIDE, MAX_SIDE + 1, size=2))
    for _ in range(MAX_TRIES):
        start, goal = _endpoints(rng, rows, cols)
        if kind == "random":
            occ = _random_occupancy(rng, rows, cols)
        elif kind == "trap":
            occ = _trap_occupancy(rng, rows, cols, start, goal)
        else:
            occ = _rooms_occupancy(rng, rows, cols)
        for r, c in (start, goal):  # endpoints and their neighbours free: no walled-in start
            occ[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] = False
        if math.hypot(goal[0] - start[0], goal[1] - start[1]) < 0.6 * math.hypot(rows - 1, cols - 1):
            continue
        grid = make_grid(occ, name=f"gen-{kind}-{seed}")
        try:
            optimum = plan_astar(grid, start, goal).length
        except NoPathError:
            continue
        return GeneratedMap(f"{kind}-{rows}x{cols}-s{seed}", seed, kind, grid, start, goal, optimum)
    raise PlanningError(f"map seed {seed}: no connected {kind} map in {MAX_TRIES} draws")


def map_set(name: str, count: int | None = None) -> list[GeneratedMap]:
    """The first ``count`` maps (all when None) of set ``"train"`` or ``"test"``."""
    if name not in SETS:
        raise PlanningError(f"map set must be one of {', '.join(SETS)}, got {name!r}")
    seeds = SETS[name]
    if count is not None and not 1 <= count <= len(seeds):
        raise PlanningError(f"map count must be 1..{len(seeds)}, got {count}")
    return [generate_map(s) for s in seeds[:count]]
