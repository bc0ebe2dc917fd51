"""Depth on a 2-D plan (2.5-D): how deep the vehicle may be over each cell, and the depths its
waypoints carry. Pure numpy.

The deepest depth allowed over a cell (m, positive down) is the smallest of

* the charted seabed (``[world.seabed]``) less the mission's minimum altitude
  (``[vehicle] min_altitude_m``) and half the vehicle's height;
* over a charted low obstacle (``[[world.known]]`` with a ``top_depth_m``), or within the keep
  distance (vehicle radius + danger gap) of it: its top less the danger gap, the safety margin
  (tracking allowance, as the horizontal inflation has it) and half the height
  (only where the mission lets the vehicle pass over, ``[vehicle] pass_over = true``; otherwise the
  obstacle is a wall on the map).

Then a ramp: the limit spreads out at ``climb_slope`` (metres of depth per metre along), so the
vehicle is at the shallower depth before it gets there, not after. A cell where even the surface
layer (``min_depth_m``) is too deep a limit to keep (a shoal) is blocked.

:func:`profile` gives a plan's waypoints their depths: the cruise depth, or the limit where it is
shallower, with a waypoint added wherever the planned depth changes along a leg (a climb over a
wreck is two waypoints, not the whole leg flown shallow). Mission items (AUTO) and setpoints
(GUIDED) carry these depths.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from companion.mission.spec import MissionSpec
    from companion.planning.grid import Cell, GridMap
    from companion.planning.waypoints import Waypoint, WaypointPlan

MIN_DEPTH_M = 0.3  # the shallowest the vehicle plans to be (just under the surface)
CLIMB_SLOPE = 0.5  # metres of depth per metre along: the ramp of a depth limit (a 27 deg climb)
HALF_HEIGHT_M = 0.13  # half the height of a BlueROV2 Heavy (the emulator's default vehicle)


def allowed_depth(mission: MissionSpec, *, half_height_m: float = HALF_HEIGHT_M, climb_slope: float = CLIMB_SLOPE) -> np.ndarray:
    """float ``[rows, cols]``: the deepest depth (m) the vehicle may be over each cell (inf: no limit)."""
    from companion.mission.world import rasterise

    rows, cols, s = mission.rows, mission.cols, mission.cell_size_m
    r, c = np.mgrid[0:rows, 0:cols]
    north = (rows - 1 - r + 0.5) * s
    east = (c + 0.5) * s
    seabed = np.asarray(mission.world.seabed.depth_at(north, east), dtype=np.float64)
    # The shallowest seabed under the cell's square (a slope): its centre less half a diagonal's rise.
    limit = seabed - mission.min_altitude_m - half_height_m
    if mission.pass_over:
        for o in mission.world.known:
            foot = rasterise([o], rows, cols, s, grow_m=mission.keep_clearance_m)
            over = o.top_depth_m - mission.danger_clearance_m - mission.safety_margin_m - half_height_m
            limit = np.where(foot, np.minimum(limit, over), limit)
    return ramp(limit, s, climb_slope)


def ramp(limit: np.ndarray, cell_size_m: float, slope: float) -> np.ndarray:
    """Spread each cell's limit to its neighbours growing ``slope`` m per m (a min-plus distance
    transform by repeated 8-neighbour relaxation, vectorised)."""
    out = np.array(limit, dtype=float)
    finite = out[np.isfinite(out)]
    if finite.size == 0:
        return out
    steps = int(math.ceil((np.nanmax(finite) - np.nanmin(finite)) / (slope * cell_size_m))) + 1
    steps = min(steps, max(out.shape))
    moves = ((1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
             (1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)), (-1, -1, math.sqrt(2)))
    for _ in range(steps):
        padded = np.pad(out, 1, constant_values=np.inf)
        new = out.copy()
        rows, cols = out.shape
        for dr, dc, d in moves:
            shifted = padded[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols] + slope * cell_size_m * d
            np.minimum(new, shifted, out=new)
        if np.array_equal(new, out):
            break
        out = new
    return out


def shoal_cells(allowed: np.ndarray, min_depth_m: float = MIN_DEPTH_M) -> np.ndarray:
    """bool: cells the vehicle cannot pass even just under the surface."""
    return allowed < min_depth_m


def profile(grid: GridMap, plan: WaypointPlan, allowed: np.ndarray, cruise_depth_m: float) -> WaypointPlan:
    """``plan`` (a :class:`~companion.planning.waypoints.WaypointPlan`) with depths: each waypoint
    at min(cruise, limit), a waypoint added where the planned depth changes along a leg."""
    from companion.planning.geo import cell_to_ned, ned_to_geodetic
    from companion.planning.waypoints import Waypoint, supercover

    wps = plan.waypoints
    if not np.isfinite(allowed).any() or np.nanmin(allowed) >= cruise_depth_m:
        return plan  # nothing is shallower than the cruise depth: the plan as it was
    planned = np.minimum(cruise_depth_m, np.maximum(allowed, MIN_DEPTH_M))
    rows = grid.rows
    s = grid.cell_size_m

    def wp_at(cell: Cell, depth: float) -> Waypoint:
        n, e = cell_to_ned(cell[0], cell[1], rows, s)
        lat = lon = None
        if grid.origin is not None:
            lat, lon, _ = ned_to_geodetic(n, e, 0.0, grid.origin)
        return Waypoint(cell=(int(cell[0]), int(cell[1])), north_m=n, east_m=e, depth_m=round(float(depth), 3),
                        lat=lat, lon=lon)

    out: list[Waypoint] = []
    for a, b in zip(wps, wps[1:]):
        cells = [(int(p[0]), int(p[1])) for p in supercover(a.cell, b.cell)]
        depths = [float(planned[r, c]) for r, c in cells]
        if not out:
            out.append(wp_at(a.cell, depths[0]))
        for k in range(1, len(cells)):
            if abs(depths[k] - depths[k - 1]) > 0.05:
                # The change of depth happens here: the shallower of the two from this cell on.
                out.append(wp_at(cells[k - 1], min(depths[k], depths[k - 1])))
        out.append(wp_at(b.cell, depths[-1]))
    # The same cell twice in a row (a change at a leg's end): keep the shallower.
    merged = [out[0]]
    for w in out[1:]:
        if w.cell == merged[-1].cell:
            merged[-1] = w if w.depth_m < merged[-1].depth_m else merged[-1]
        else:
            merged.append(w)
    return replace(plan, waypoints=tuple(merged))
