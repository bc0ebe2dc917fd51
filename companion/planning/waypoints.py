"""Cell path -> waypoints: drop collinear cells, shortcut by line of sight, measure clearance.

Geometry in this module is in the grid's continuous index frame unless a name says metres: cell
``(r, c)`` is the closed square ``[r - 0.5, r + 0.5] x [c - 0.5, c + 0.5]``, its centre is ``(r, c)``.
Metres follow :mod:`companion.planning.geo` (local NED from the map's south-west corner).

* A straight segment between two cell centres is *clear* when every cell its supercover touches
  (every cell whose closed square meets the segment, corner contacts included) is free in the
  inflated grid. Corner contacts count so a shortcut can never squeeze diagonally between two
  obstacles, the same rule as "no corner cutting" for single moves.
* Clearance is the smallest Euclidean distance from the waypoint polyline to a raw obstacle cell
  *square* (not its centre), in metres. The map border is not an obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from companion.errors import PlanningError
from companion.planning.geo import cell_to_ned, ned_to_geodetic
from companion.planning.grid import Cell, GridMap

_EPS = 1e-9


@dataclass(frozen=True, kw_only=True)
class Waypoint:
    """One waypoint: its cell, local NED metres and (when the map has an origin) WGS-84 degrees."""

    cell: Cell
    north_m: float
    east_m: float
    depth_m: float
    lat: float | None
    lon: float | None

    @property
    def alt_m(self) -> float:
        """Altitude relative to the surface at the origin (MAVLink relative alt): ``-depth_m``."""
        return -self.depth_m

    def to_json(self) -> dict[str, Any]:
        return {"cell": [int(self.cell[0]), int(self.cell[1])], "north_m": self.north_m, "east_m": self.east_m,
                "lat": self.lat, "lon": self.lon, "depth_m": self.depth_m, "alt_m": self.alt_m}


@dataclass(frozen=True, kw_only=True)
class WaypointPlan:
    """Waypoints from start to goal with the polyline's shape figures.

    Attributes:
        waypoints: start, turning points, goal.
        turns: interior waypoints where the heading changes.
        min_clearance_m: smallest distance from the polyline to a raw obstacle square, metres
            (``inf`` when the map has no obstacles).
        length_m: polyline length, metres.
    """

    waypoints: tuple[Waypoint, ...]
    turns: int
    min_clearance_m: float
    length_m: float

    @property
    def cells(self) -> tuple[Cell, ...]:
        return tuple(w.cell for w in self.waypoints)

    def to_json(self) -> dict[str, Any]:
        return {
            "waypoints": [w.to_json() for w in self.waypoints],
            "turns": self.turns,
            "min_clearance_m": self.min_clearance_m if math.isfinite(self.min_clearance_m) else None,
            "length_m": self.length_m,
        }


def drop_collinear(path: Sequence[Cell]) -> list[Cell]:
    """Keep start, goal and the points where the direction changes (exact, integer cells)."""
    pts = [(int(p[0]), int(p[1])) for p in path]
    if len(pts) <= 2:
        return pts
    out = [pts[0]]
    for prev, cur, nxt in zip(pts, pts[1:], pts[2:]):
        a = (cur[0] - prev[0], cur[1] - prev[1])
        b = (nxt[0] - cur[0], nxt[1] - cur[1])
        # Collinear and same direction: cross product zero, dot product positive.
        if a[0] * b[1] - a[1] * b[0] != 0 or a[0] * b[0] + a[1] * b[1] <= 0:
            out.append(cur)
    out.append(pts[-1])
    return out


def supercover(a: Cell, b: Cell) -> np.ndarray:
    """Every cell whose closed square meets the segment between the centres of ``a`` and ``b``.

    int ``[n, 2]`` of (row, col), corner-touching cells included. Sweeps the columns the segment
    spans; in each, the rows from the segment's lowest to highest row coordinate there.
    """
    (r0, c0), (r1, c1) = (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))
    if c0 > c1:
        (r0, c0), (r1, c1) = (r1, c1), (r0, c0)
    if c0 == c1:
        lo, hi = sorted((r0, r1))
        rows = np.arange(math.ceil(lo - 0.5 - _EPS), math.floor(hi + 0.5 + _EPS) + 1)
        return np.stack([rows, np.full_like(rows, int(c0))], axis=1)
    cols = np.arange(int(c0), int(c1) + 1)
    x_lo = np.maximum(cols - 0.5, c0)
    x_hi = np.minimum(cols + 0.5, c1)
    slope = (r1 - r0) / (c1 - c0)
    y_a = r0 + slope * (x_lo - c0)
    y_b = r0 + slope * (x_hi - c0)
    y_min = np.minimum(y_a, y_b)
    y_max = np.maximum(y_a, y_b)
    first = np.ceil(y_min - 0.5 - _EPS).astype(np.int64)
    last = np.floor(y_max + 0.5 + _EPS).astype(np.int64)
    counts = last - first + 1
    col_idx = np.repeat(cols, counts)
    starts = np.repeat(first - np.cumsum(counts) + counts, counts)
    row_idx = starts + np.arange(counts.sum())
    return np.stack([row_idx, col_idx], axis=1)


def line_of_sight(grid: GridMap, a: Cell, b: Cell) -> bool:
    """True when the segment a-b's supercover lies on the map and is free in the inflated grid."""
    cells = supercover(a, b)
    r, c = cells[:, 0], cells[:, 1]
    if (r < 0).any() or (c < 0).any() or (r >= grid.rows).any() or (c >= grid.cols).any():
        return False
    return not bool(grid.inflated[r, c].any())


def shortcut(grid: GridMap, points: Sequence[Cell]) -> list[Cell]:
    """String-pulling: from each kept point, jump to the farthest later point still in sight.

    A jump a -> b is taken when the segment passes :func:`line_of_sight` *and* keeps at least
    ``min(inflation, clearance of the stretch of path it replaces)`` from raw obstacles. The
    supercover rule alone lets a segment graze an obstacle corner when the inflation is less than
    half a cell; the second rule keeps the inflated clearance and never makes the path's clearance
    worse than the cell path it came from. Scans forward and stops at the first point out of
    sight, so the cost stays about linear in the path length.
    """
    pts = [(int(p[0]), int(p[1])) for p in points]
    if len(pts) <= 2:
        return pts
    edges = _ObstacleEdges(grid)
    inflation_cells = grid.inflation_m / grid.cell_size_m
    step_clear = [edges.segment_distance(a, b) for a, b in zip(pts, pts[1:])]
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = i + 1
        need = min(inflation_cells, step_clear[i])
        while j + 1 < len(pts):
            need_next = min(need, step_clear[j])
            if not line_of_sight(grid, pts[i], pts[j + 1]):
                break
            if edges.segment_distance(pts[i], pts[j + 1], limit=need_next) < need_next - _EPS:
                break
            need = need_next
            j += 1
        out.append(pts[j])
        i = j
    return out


def count_turns(points: Sequence[Cell]) -> int:
    """Interior points of the polyline where the heading changes."""
    if len(points) < 3:
        return 0
    p = np.asarray(points, dtype=float)
    d = np.diff(p, axis=0)
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = (d[:-1] * d[1:]).sum(axis=1)
    return int(np.count_nonzero((np.abs(cross) > _EPS) | (dot <= 0)))


def _point_box_distance(px: Any, py: Any, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    """Distance from points to unit squares centred at (bx, by); broadcasts."""
    dx = np.maximum(np.abs(px - bx) - 0.5, 0.0)
    dy = np.maximum(np.abs(py - by) - 0.5, 0.0)
    dist: np.ndarray = np.hypot(dx, dy)
    return dist


def _point_segment_distance(px: np.ndarray, py: np.ndarray, ax: float, ay: float, bx: float, by: float) -> np.ndarray:
    vx, vy = bx - ax, by - ay
    vv = vx * vx + vy * vy
    t = np.clip(((px - ax) * vx + (py - ay) * vy) / vv, 0.0, 1.0) if vv > 0 else np.zeros_like(px)
    dist: np.ndarray = np.hypot(px - (ax + t * vx), py - (ay + t * vy))
    return dist


def _segment_hits_boxes(ax: float, ay: float, bx: float, by: float, cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    """Liang-Barsky: does segment a-b meet the closed unit squares centred at (cx, cy)?"""
    t0 = np.zeros_like(cx)
    t1 = np.ones_like(cx)
    hit = np.ones(cx.shape, dtype=bool)
    for p0, d, c in ((ax, bx - ax, cx), (ay, by - ay, cy)):
        lo, hi = c - 0.5, c + 0.5
        if d == 0:
            hit &= (p0 >= lo) & (p0 <= hi)
            continue
        ta = (lo - p0) / d
        tb = (hi - p0) / d
        t0 = np.maximum(t0, np.minimum(ta, tb))
        t1 = np.minimum(t1, np.maximum(ta, tb))
    return hit & (t0 <= t1)


class _ObstacleEdges:
    """Raw obstacle cells that can be closest to anything outside them (a free 4-neighbour or
    the border), so distance queries skip the interior of obstacle blobs."""

    def __init__(self, grid: GridMap) -> None:
        from companion.planning.clearance import obstacle_edge_cells

        edges = obstacle_edge_cells(grid.occupied).astype(float)
        self.rows = edges[:, 0]
        self.cols = edges[:, 1]

    def segment_distance(self, a: Cell, b: Cell, limit: float | None = None) -> float:
        """Distance (cells) from segment a-b between cell centres to the nearest obstacle square.

        With ``limit``, only squares that could be closer than ``limit`` are examined and the
        result is exact below ``limit`` (at least ``limit`` otherwise). ``inf`` without obstacles.
        For a segment and a square that do not meet, the closest pair involves a vertex of one of
        them (both are convex): the minimum of endpoint-to-square and corner-to-segment distances.
        """
        orow, ocol = self.rows, self.cols
        ar, ac = float(a[0]), float(a[1])
        br, bc = float(b[0]), float(b[1])
        if limit is not None and orow.size:
            m = limit + 0.5 + 1e-6
            near = ((orow >= min(ar, br) - m) & (orow <= max(ar, br) + m)
                    & (ocol >= min(ac, bc) - m) & (ocol <= max(ac, bc) + m))
            orow, ocol = orow[near], ocol[near]
        if orow.size == 0:
            return math.inf
        if _segment_hits_boxes(ar, ac, br, bc, orow, ocol).any():
            return 0.0
        d = np.minimum(_point_box_distance(ar, ac, orow, ocol), _point_box_distance(br, bc, orow, ocol))
        for dr, dc in ((-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5)):
            d = np.minimum(d, _point_segment_distance(orow + dr, ocol + dc, ar, ac, br, bc))
        return float(d.min())


def polyline_clearance(grid: GridMap, points: Sequence[Cell]) -> float:
    """Smallest distance (metres) from the polyline through the cell centres to a raw obstacle square.

    The map border is not an obstacle; ``inf`` when the map has no obstacles.
    """
    edges = _ObstacleEdges(grid)
    pts = [(int(p[0]), int(p[1])) for p in points]
    if len(pts) == 1:
        pts = pts * 2
    best = min((edges.segment_distance(a, b) for a, b in zip(pts, pts[1:])), default=math.inf)
    return best * grid.cell_size_m


def make_waypoints(grid: GridMap, path: Sequence[Cell], *, depth_m: float, simplify: bool = True) -> WaypointPlan:
    """Turn a cell path (start..goal) into waypoints at ``depth_m`` metres below the surface.

    ``simplify`` drops collinear cells and shortcuts by line of sight; without it every path cell
    is a waypoint. lat/lon are None when the grid has no geodetic origin; altitude = -depth.
    """
    if len(path) == 0:
        raise PlanningError("cannot make waypoints from an empty path")
    if not (math.isfinite(depth_m) and depth_m >= 0):
        raise PlanningError(f"waypoint depth must be a non-negative number of metres, got {depth_m}")
    cells = [(int(p[0]), int(p[1])) for p in path]
    if simplify:
        # The second pass drops shortcut ends that happen to lie on one straight line.
        cells = drop_collinear(shortcut(grid, drop_collinear(cells)))
    arr = np.asarray(cells, dtype=float).reshape(-1, 2)
    north, east = cell_to_ned(arr[:, 0], arr[:, 1], grid.rows, grid.cell_size_m)
    north = np.atleast_1d(north)
    east = np.atleast_1d(east)
    lats: list[float | None]
    lons: list[float | None]
    if grid.origin is not None:
        lat, lon, _ = ned_to_geodetic(north, east, np.zeros_like(north), grid.origin)
        lats = [float(v) for v in np.atleast_1d(lat)]
        lons = [float(v) for v in np.atleast_1d(lon)]
    else:
        lats = lons = [None] * len(cells)
    wps = tuple(
        Waypoint(cell=c, north_m=float(n), east_m=float(e), depth_m=float(depth_m), lat=la, lon=lo)
        for c, n, e, la, lo in zip(cells, north, east, lats, lons)
    )
    length = float(np.hypot(*np.diff(arr, axis=0).T).sum()) * grid.cell_size_m if len(cells) > 1 else 0.0
    return WaypointPlan(waypoints=wps, turns=count_turns(cells), min_clearance_m=polyline_clearance(grid, cells),
                        length_m=length)
