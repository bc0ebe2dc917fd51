"""The danger gap end to end: a grid that keeps it where the free space allows, and a report of
where a planned path still passes closer.

Terms (metres): *clearance* is the distance from the path's centre line to the nearest raw
obstacle cell square; the *hull gap* is clearance minus the vehicle radius; a pass is dangerous
where the hull gap is below the *danger gap* (``[vehicle] danger_clearance_m``, the same number the
emulator counts dangerous passes with).

How every planner keeps the gap: by inflation. The planners search a grid whose obstacles are
grown by ``radius + danger gap + safety margin`` (:func:`safe_grid`). Where that inflation
disconnects start and goal, the fallback opens a corridor: the cells of the route that is legal
at the widest inflation still connecting them (the bottleneck clearance, never below the vehicle
radius) and that uses as few cells inside the full inflation as possible. Only those cells are
opened, so the planner keeps the full inflation everywhere else and the plan reports (with
:func:`close_passes`) the places the corridor forces below the gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from companion.errors import NoPathError
from companion.planning.geo import GeoOrigin, cell_to_ned
from companion.planning.grid import MOVE_COST, MOVES, Cell, GridMap, make_grid

if TYPE_CHECKING:
    from companion.planning.result import PlanResult

_EPS = 1e-9


@dataclass(frozen=True, kw_only=True)
class SafeGrid:
    """The grid to plan on and how it came about.

    Attributes:
        grid: planner grid (``grid.inflation_m`` is the requested inflation).
        requested_m: the requested inflation (radius + danger gap + margin), metres.
        bottleneck_m: the widest inflation that still connects start and goal, capped at
            ``requested_m`` (equal to it when no fallback was needed), metres.
        opened: cells inside the requested inflation that the fallback corridor opened.
    """

    grid: GridMap
    requested_m: float
    bottleneck_m: float
    opened: tuple[Cell, ...] = ()

    @property
    def fallback(self) -> bool:
        return bool(self.opened)


def _gap_candidates(low_m: float, high_m: float, cell_size_m: float, rows: int, cols: int) -> list[float]:
    """Inflations in [low, high] at which the set of inflated cells can change (ascending).

    A free cell stays free under inflation r exactly when its centre's distance to every obstacle
    square is >= r (see :func:`companion.planning.grid.inflation_structure`); those distances are
    ``hypot(max(i - 0.5, 0), max(j - 0.5, 0)) * cell`` for whole offsets i, j.
    """
    reach = min(int(math.ceil(high_m / cell_size_m + 0.5)), max(rows, cols))
    i = np.arange(reach + 1)
    gi = np.maximum(i - 0.5, 0.0)
    gaps = np.unique(np.round(np.hypot(gi[:, None], gi[None, :]).ravel() * cell_size_m, 12))
    out = [float(g) for g in gaps if low_m - _EPS <= g <= high_m + _EPS]
    if not out or out[-1] < high_m - _EPS:
        out.append(float(high_m))
    if out[0] > low_m + _EPS:
        out.insert(0, float(low_m))
    return out


def _graph(grid: GridMap, penalty: np.ndarray | None = None, side_penalty: np.ndarray | None = None) -> csr_matrix:
    """Legal moves as a sparse graph; ``penalty[cell]`` is added for the target cell and, on a
    diagonal move, ``side_penalty`` for each side cell (it too must be free: no corner cutting)."""
    rows, cols = grid.shape
    r, c, k = np.nonzero(grid.move_mask())
    tr, tc = r + MOVES[k, 0], c + MOVES[k, 1]
    w = MOVE_COST[k].astype(float)
    if penalty is not None:
        w = w + penalty[tr, tc]
    if side_penalty is not None:
        diagonal = (MOVES[k, 0] != 0) & (MOVES[k, 1] != 0)
        w = w + np.where(diagonal, side_penalty[r, tc] + side_penalty[tr, c], 0.0)
    return csr_matrix((w, (r * cols + c, tr * cols + tc)), shape=(rows * cols, rows * cols))


def _connected(grid: GridMap, start: Cell, goal: Cell) -> bool:
    if not (grid.is_free(start) and grid.is_free(goal)):
        return False
    cols = grid.cols
    d = dijkstra(_graph(grid), indices=start[0] * cols + start[1], unweighted=True)
    return bool(np.isfinite(d[goal[0] * cols + goal[1]]))


def safe_grid(occupied: np.ndarray, start: Cell, goal: Cell, *, cell_size_m: float, inflation_m: float,
              min_inflation_m: float, keep_m: float | None = None, origin: GeoOrigin | None = None, name: str = "") -> SafeGrid:
    """The planner grid for start -> goal (cells) that keeps ``inflation_m`` where space allows.

    ``min_inflation_m`` (the vehicle radius) is the least clearance the fallback accepts;
    ``keep_m`` (radius + danger gap, default ``inflation_m``) the clearance it gives up last: the
    corridor first avoids cells closer than ``keep_m``, then cells closer than ``inflation_m``.

    Raises:
        InvalidEndpointError: start or goal off the map, in an obstacle or within ``min_inflation_m``.
        NoPathError: no route keeps even ``min_inflation_m``.
    """
    start = (int(start[0]), int(start[1]))
    goal = (int(goal[0]), int(goal[1]))
    min_inflation_m = min(min_inflation_m, inflation_m)
    full = make_grid(occupied, cell_size_m=cell_size_m, inflation_m=inflation_m, origin=origin, name=name)
    if _connected(full, start, goal):
        return SafeGrid(grid=full, requested_m=inflation_m, bottleneck_m=inflation_m)
    floor = make_grid(occupied, cell_size_m=cell_size_m, inflation_m=min_inflation_m, origin=origin, name=name)
    floor.check_endpoint(start, "start")
    floor.check_endpoint(goal, "goal")
    if not _connected(floor, start, goal):
        raise NoPathError(f"goal {goal[0]},{goal[1]} is not reachable from start {start[0]},{start[1]} with the "
                          f"vehicle's {min_inflation_m:g} m radius clear of obstacles")
    # Largest candidate inflation that still connects (monotone: more inflation, fewer free cells).
    cands = _gap_candidates(min_inflation_m, inflation_m, cell_size_m, *full.shape)
    lo, hi = 0, len(cands) - 1  # cands[lo] connects, cands[hi] does not
    best = floor
    while hi - lo > 1:
        mid = (lo + hi) // 2
        g = make_grid(occupied, cell_size_m=cell_size_m, inflation_m=cands[mid], origin=origin, name=name)
        if _connected(g, start, goal):
            lo, best = mid, g
        else:
            hi = mid
    # Corridor: the route on the bottleneck grid that opens the fewest cells closer than keep_m,
    # then the fewest inside the full inflation, then the shortest.
    rows, cols = full.shape
    keep = full if keep_m is None or keep_m >= inflation_m else make_grid(occupied, cell_size_m=cell_size_m,
                                                                           inflation_m=max(keep_m, min_inflation_m))
    # Each tier costs more than any number of the tiers below: a margin cell (inside the full
    # inflation, gap kept) < a side cell closer than keep_m (opened for a diagonal step the path
    # does not stop on) < a path cell closer than keep_m.
    margin_cost = 4.0 * rows * cols
    side_cost = 4.0 * rows * cols * margin_cost
    danger_cost = 4.0 * rows * cols * side_cost
    danger = keep.inflated & ~keep.occupied
    margin = full.inflated & ~danger
    penalty = np.where(danger, danger_cost, np.where(margin, margin_cost, 0.0))
    side_penalty = np.where(danger, side_cost, np.where(margin, margin_cost, 0.0))
    _, pred = dijkstra(_graph(best, penalty, side_penalty), indices=start[0] * cols + start[1],
                       return_predecessors=True)
    route: list[Cell] = []
    u = goal[0] * cols + goal[1]
    while u >= 0:
        route.append(divmod(int(u), cols))
        u = pred[u]
    route.reverse()
    opened: set[Cell] = set()
    for a, b in zip(route, route[1:]):
        # A diagonal step also needs both side cells free (no corner cutting).
        for cell in (a, b, (a[0], b[1]), (b[0], a[1])):
            if full.inflated[cell] and not full.occupied[cell]:
                opened.add(cell)
    inflated = full.inflated.copy()
    for r, c in opened:
        inflated[r, c] = False
    grid = GridMap(full.occupied.copy(), inflated, cell_size_m, origin, float(inflation_m), name)
    return SafeGrid(grid=grid, requested_m=inflation_m, bottleneck_m=cands[lo], opened=tuple(sorted(opened)))


def obstacle_edge_cells(occupied: np.ndarray) -> np.ndarray:
    """(row, col) of the obstacle cells with a free 4-neighbour or on the border, int ``[n, 2]``:
    the interior cells of a blob are never the closest to a point outside it."""
    occ = np.asarray(occupied, dtype=bool)
    padded = np.pad(occ, 1, constant_values=False)
    interior = padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    return np.argwhere(occ & ~interior)


class ObstacleDistance:
    """Exact distance from points (continuous cell-index frame: cell (r, c) is the unit square
    centred at (r, c)) to the nearest raw obstacle square, in cells; ``inf`` without obstacles."""

    def __init__(self, occupied: np.ndarray) -> None:
        from scipy.spatial import cKDTree

        self.centres = obstacle_edge_cells(occupied).astype(float)
        self._tree = cKDTree(self.centres) if len(self.centres) else None

    def __call__(self, points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if self._tree is None:
            return np.full(len(pts), math.inf)
        k = min(16, len(self.centres))
        dc, idx = self._tree.query(pts, k=k)
        dc, idx = dc.reshape(len(pts), k), idx.reshape(len(pts), k)
        out: np.ndarray = self._square_distance(pts[:, None, :], self.centres[idx]).min(axis=1)
        # Any square nearer than the nearest centre's has its centre within dc0 + sqrt(2)/2; where
        # the k found do not cover that ball, ask the tree for all of it.
        unsure: Any = np.flatnonzero(dc[:, -1] <= dc[:, 0] + math.sqrt(0.5) + 1e-9) if k < len(self.centres) else []
        for i in unsure:
            near = self._tree.query_ball_point(pts[i], dc[i, 0] + math.sqrt(0.5) + 1e-9)
            out[i] = self._square_distance(pts[i], self.centres[near]).min()
        return out

    @staticmethod
    def _square_distance(p: np.ndarray, centres: np.ndarray) -> np.ndarray:
        d = np.maximum(np.abs(p - centres) - 0.5, 0.0)
        dist: np.ndarray = np.hypot(d[..., 0], d[..., 1])
        return dist


@dataclass(frozen=True, kw_only=True)
class ClosePass:
    """A stretch of the planned path whose hull gap is below the danger gap.

    ``north_m``/``east_m``/``cell``: where on it the gap is smallest (local NED, metres);
    ``hull_gap_m``: that gap; ``from_m``/``to_m``: the stretch, metres along the path.
    """

    north_m: float
    east_m: float
    cell: Cell
    hull_gap_m: float
    from_m: float
    to_m: float

    def to_json(self) -> dict[str, Any]:
        return {"north_m": round(self.north_m, 3), "east_m": round(self.east_m, 3),
                "cell": [int(self.cell[0]), int(self.cell[1])], "hull_gap_m": round(self.hull_gap_m, 3),
                "from_m": round(self.from_m, 3), "to_m": round(self.to_m, 3)}

    def describe(self) -> str:
        return (f"{self.hull_gap_m:.2f} m at north {self.north_m:.1f} m, east {self.east_m:.1f} m "
                f"(cell {self.cell[0]},{self.cell[1]}; {self.from_m:.1f}-{self.to_m:.1f} m along the path)")


@dataclass(frozen=True, kw_only=True)
class GapReport:
    """Hull gap of a planned polyline against the danger gap (metres)."""

    danger_clearance_m: float
    vehicle_radius_m: float
    min_hull_gap_m: float
    close_passes: tuple[ClosePass, ...] = ()

    @property
    def keeps_gap(self) -> bool:
        return not self.close_passes

    def warning(self) -> str | None:
        """One line naming the closest place (and how many there are), or None when the gap is kept."""
        if self.keeps_gap:
            return None
        worst = min(self.close_passes, key=lambda p: p.hull_gap_m)
        more = len(self.close_passes) - 1
        return (f"no route keeps the {self.danger_clearance_m:g} m danger gap: the path passes with a hull gap of "
                f"{worst.describe()}" + (f", and {more} more place{'s' if more > 1 else ''} below the gap"
                                         if more else ""))


def close_passes(grid: GridMap, points: Sequence[Cell], *, vehicle_radius_m: float, danger_clearance_m: float,
                 step_cells: float = 0.02) -> GapReport:
    """Where the polyline through cell centres ``points`` has a hull gap below ``danger_clearance_m``.

    The polyline is sampled every ``step_cells`` (clearance is 1-Lipschitz, so a stretch shallower
    than half a step may be missed; 0.02 cells is 1 cm on a 0.5 m map). The map border is not an obstacle.
    """
    s = grid.cell_size_m
    pts = np.asarray([tuple(map(int, p)) for p in points], dtype=float).reshape(-1, 2)
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    samples, along = [], []
    offset = 0.0
    for a, b in zip(pts, pts[1:]):
        seg = float(np.hypot(*(b - a)))
        n = max(int(math.ceil(seg / step_cells)), 1)
        t = np.linspace(0.0, 1.0, n + 1)
        samples.append(a + t[:, None] * (b - a))
        along.append(offset + t * seg)
        offset += seg
    p = np.vstack(samples)
    dist_along = np.concatenate(along) * s
    gap = ObstacleDistance(grid.occupied)(p) * s - vehicle_radius_m
    min_gap = float(gap.min()) if len(gap) else math.inf
    below = gap < danger_clearance_m - _EPS
    found: list[ClosePass] = []
    if below.any():
        edges = np.flatnonzero(np.diff(np.concatenate([[0], below.astype(np.int8), [0]])))
        for first, end in zip(edges[::2], edges[1::2]):
            i = first + int(np.argmin(gap[first:end]))
            north, east = cell_to_ned(p[i, 0], p[i, 1], grid.rows, s)
            cell = (int(round(p[i, 0])), int(round(p[i, 1])))
            found.append(ClosePass(north_m=north, east_m=east, cell=cell, hull_gap_m=float(gap[i]),
                                   from_m=float(dist_along[first]), to_m=float(dist_along[end - 1])))
    return GapReport(danger_clearance_m=danger_clearance_m, vehicle_radius_m=vehicle_radius_m,
                     min_hull_gap_m=min_gap, close_passes=tuple(found))


def with_gap_report(result: PlanResult, report: GapReport) -> PlanResult:
    """``result`` (a :class:`~companion.planning.result.PlanResult`) carrying ``report``'s figures."""
    return replace(result, min_hull_gap_m=report.min_hull_gap_m,
                   close_passes=tuple(p.to_json() for p in report.close_passes))
