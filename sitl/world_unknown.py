"""The obstacles the companion's map lacks and the seabed under the pool: geometry, no I/O.

:class:`UnknownWorld` holds a mission's ``[[world.unknown]]`` boxes and cylinders
(:mod:`companion.mission.world`) at a time (``time_s``, vehicle seconds: moving ones follow their
path) and a vehicle depth (``depth_m``): an obstacle counts only where it reaches that deep
(its top, ``top_depth_m``, above the vehicle's lower side), so a vehicle may pass over a low one.
Frames: the mission's local NED (metres north and east of the map's south-west corner).

Two queries: :meth:`clearance_m` (distance from a point to the nearest obstacle, 0 inside one: the
emulator's collision and dangerous-pass count, as for the map's obstacles) and
:meth:`ray_ranges` (where horizontal rays first meet an obstacle: the sonar's echoes), both
exact for the shapes (circles and rotated rectangles in plan), vectorised over rays with numpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.mission.world import Seabed, UnknownObstacle, WorldSpec


class UnknownWorld:
    """Unknown obstacles at ``time_s`` for a vehicle at ``depth_m`` (set by the emulator each
    control period; the vehicle's ``half_height_m`` decides whether it clears a low top)."""

    def __init__(self, spec: WorldSpec, *, half_height_m: float = 0.13, radius_m: float = 0.37) -> None:
        # The charted ones ([[world.known]]) too: the emulator's world has every obstacle.
        self.obstacles: tuple[UnknownObstacle, ...] = spec.known + spec.unknown
        self.seabed: Seabed = spec.seabed
        self.half_height_m = float(half_height_m)
        self.radius_m = float(radius_m)
        self.time_s = 0.0
        self.depth_m = 0.0

    @property
    def has_obstacles(self) -> bool:
        return bool(self.obstacles)

    @property
    def moving(self) -> bool:
        return any(o.moving for o in self.obstacles)

    def centres(self) -> list[tuple[float, float]]:
        """Each obstacle's centre (north_m, east_m) at :attr:`time_s`."""
        return [o.centre_at(self.time_s) for o in self.obstacles]

    def _reaches(self, o: UnknownObstacle, depth_m: float) -> bool:
        return o.top_depth_m < depth_m + self.half_height_m

    def clearance_m(self, north_m: float, east_m: float) -> float:
        """Metres from (north, east) to the nearest obstacle (0 inside one, inf without any). For
        an obstacle whose top is below the vehicle the hull's gap is 3-D (over it: the height
        above its top): the value is then ``radius_m`` + that gap, so that clearance less the
        hull radius (what the emulator counts with) is the 3-D gap, never a collision."""
        best = math.inf
        for o in self.obstacles:
            cn, ce = o.centre_at(self.time_s)
            dn, de = north_m - cn, east_m - ce
            if o.shape == "cylinder":
                d = max(math.hypot(dn, de) - o.radius_m, 0.0)
            else:
                c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
                u = dn * c + de * s
                v = -dn * s + de * c
                d = math.hypot(max(abs(u) - 0.5 * o.size_north_m, 0.0), max(abs(v) - 0.5 * o.size_east_m, 0.0))
            if not self._reaches(o, self.depth_m):
                above = o.top_depth_m - (self.depth_m + self.half_height_m)
                d = self.radius_m + math.hypot(max(d - self.radius_m, 0.0), above)
            best = min(best, d)
        return best

    def ray_ranges(self, north_m: float, east_m: float, bearings_rad: np.ndarray, *, depth_m: float,
                   vertical_half_rad: float) -> np.ndarray:
        """First range (m) at which each horizontal ray from (north, east) at ``bearings_rad``
        (from north, clockwise) meets an obstacle inside the beam's vertical spread (depth
        ``depth_m`` +- range tan ``vertical_half_rad``); inf where none."""
        b = np.asarray(bearings_rad, dtype=float)
        dn, de = np.cos(b), np.sin(b)
        best = np.full(b.shape, np.inf)
        spread = math.tan(vertical_half_rad)
        for o in self.obstacles:
            cn, ce = o.centre_at(self.time_s)
            on, oe = north_m - cn, east_m - ce
            if o.shape == "cylinder":
                t = _ray_circle(on, oe, dn, de, o.radius_m)
            else:
                c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
                t = _ray_box(on * c + oe * s, -on * s + oe * c, dn * c + de * s, -dn * s + de * c,
                             0.5 * o.size_north_m, 0.5 * o.size_east_m)
            # The beam's lower edge reaches the obstacle's top only from some range on.
            visible = o.top_depth_m <= depth_m + t * spread
            best = np.where(visible & (t < best), t, best)
        return best

    def seabed_depth_m(self, north_m: Any, east_m: Any) -> Any:
        """Seabed depth (m) below each point (floats or arrays)."""
        return self.seabed.depth_at(north_m, east_m)


def _ray_circle(on: float, oe: float, dn: np.ndarray, de: np.ndarray, r: float) -> np.ndarray:
    """Ray parameter (m) of the first meeting with a circle of radius ``r`` at the origin, for rays
    from (on, oe) along unit (dn, de); 0 from inside, inf where missed."""
    bq = on * dn + oe * de
    cq = on * on + oe * oe - r * r
    if cq <= 0.0:
        return np.zeros_like(dn)
    disc = bq * bq - cq
    t = -bq - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)


def _ray_box(ou: float, ov: float, du: np.ndarray, dv: np.ndarray, hu: float, hv: float) -> np.ndarray:
    """Slab method: first ray parameter (m) inside the box |u| <= hu, |v| <= hv; 0 from inside,
    inf where missed."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_u = np.where(du != 0.0, 1.0 / du, np.inf)
        inv_v = np.where(dv != 0.0, 1.0 / dv, np.inf)
        t1u, t2u = (-hu - ou) * inv_u, (hu - ou) * inv_u
        t1v, t2v = (-hv - ov) * inv_v, (hv - ov) * inv_v
        # A ray parallel to a slab: inside it (all t) or outside (none).
        par_u = du == 0.0
        par_v = dv == 0.0
        in_u = abs(ou) <= hu
        in_v = abs(ov) <= hv
        lo_u = np.where(par_u, -np.inf if in_u else np.inf, np.minimum(t1u, t2u))
        hi_u = np.where(par_u, np.inf if in_u else -np.inf, np.maximum(t1u, t2u))
        lo_v = np.where(par_v, -np.inf if in_v else np.inf, np.minimum(t1v, t2v))
        hi_v = np.where(par_v, np.inf if in_v else -np.inf, np.maximum(t1v, t2v))
    t_in = np.maximum(lo_u, lo_v)
    t_out = np.minimum(hi_u, hi_v)
    hit = (t_in <= t_out) & (t_out >= 0.0)
    return np.where(hit, np.maximum(t_in, 0.0), np.inf)


def rasterise(world: UnknownWorld, rows: int, cols: int, cell_size_m: float, *, samples: int = 4) -> np.ndarray:
    """bool ``[rows, cols]`` (row 0 = north): the cells of the obstacles reaching ``world.depth_m``
    at ``world.time_s`` (the true world on the planner's cells, for a reference plan that knows it)."""
    from companion.mission.world import rasterise as cells_of

    reaching = [o for o in world.obstacles if world._reaches(o, world.depth_m)]
    return cells_of(reaching, rows, cols, cell_size_m, time_s=world.time_s, samples=samples)
