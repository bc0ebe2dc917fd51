"""Guided streaming maths: line-of-sight look-ahead along the waypoint polyline (pure).

Line-of-sight guidance (Fossen, *Handbook of Marine Craft Hydrodynamics*, ch. 12 "enclosure-based"
LOS): project the vehicle onto the path, then aim at the point ``lookahead_m`` further along it.
The progress along the path never moves backwards, so a path that doubles back cannot pull the
target behind the vehicle. Frame: local NED metres (north_m, east_m) of the mission map; yaw in
radians from north, clockwise (NED heading).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from companion.errors import ParameterError


@dataclass(frozen=True, kw_only=True)
class LosParams:
    """Look-ahead distance and goal acceptance radius, metres."""

    lookahead_m: float = 2.0
    acceptance_radius_m: float = 0.5

    def __post_init__(self) -> None:
        if not (self.lookahead_m > 0 and math.isfinite(self.lookahead_m)):
            raise ParameterError(f"look-ahead must be a positive number of metres, got {self.lookahead_m}")
        if not (self.acceptance_radius_m > 0 and math.isfinite(self.acceptance_radius_m)):
            raise ParameterError(f"acceptance radius must be a positive number of metres, got {self.acceptance_radius_m}")


@dataclass(frozen=True, kw_only=True)
class Setpoint:
    """One guidance output: target position (NED m), heading (rad), arc length, goal reached."""

    north_m: float
    east_m: float
    yaw_rad: float
    along_m: float
    cross_track_m: float
    done: bool


def arc_lengths(points: np.ndarray) -> np.ndarray:
    """Cumulative length at each vertex of an ``[n, 2]`` polyline, metres."""
    seg = np.hypot(*np.diff(points, axis=0).T) if len(points) > 1 else np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(seg)])


def project(points: np.ndarray, position: np.ndarray, *, min_along_m: float = 0.0,
            max_along_m: float = math.inf) -> tuple[float, float]:
    """Closest point of the polyline to ``position`` with arc length in [min_along_m, max_along_m].

    The window keeps a path that later passes close by from capturing the projection.

    Returns (arc length of that point, distance to it), metres. Vectorised over segments.
    """
    s = arc_lengths(points)
    if len(points) == 1:
        return 0.0, float(np.hypot(*(position - points[0])))
    a, b = points[:-1], points[1:]
    ab = b - a
    seg_len = np.hypot(*ab.T)
    safe = np.where(seg_len > 0, seg_len, 1.0)
    t = np.clip(((position - a) * ab).sum(axis=1) / safe**2, 0.0, 1.0)
    # Monotonic progress: on the segment holding min_along_m, stay at or after it; segments
    # wholly behind it are out.
    t = np.maximum(t, np.clip((min_along_m - s[:-1]) / safe, 0.0, 1.0))
    t = np.where(seg_len > 0, t, 0.0)
    valid = (s[1:] >= min_along_m - 1e-9) & (s[:-1] <= max_along_m)
    along = s[:-1] + t * seg_len
    foot = a + t[:, None] * ab
    dist = np.hypot(*(position - foot).T)
    dist = np.where(valid, dist, np.inf)
    k = int(np.argmin(dist))
    return float(along[k]), float(dist[k])


def point_at(points: np.ndarray, along_m: float) -> tuple[np.ndarray, float]:
    """Point at arc length ``along_m`` (clamped to the ends) and the path heading there (rad)."""
    s = arc_lengths(points)
    if len(points) == 1:
        return points[0].copy(), 0.0
    along_m = float(np.clip(along_m, 0.0, s[-1]))
    k = int(np.clip(np.searchsorted(s, along_m, side="right") - 1, 0, len(points) - 2))
    # Skip zero-length segments so the heading is defined.
    while k < len(points) - 2 and s[k + 1] - s[k] <= 0:
        k += 1
    seg = points[k + 1] - points[k]
    length = float(np.hypot(*seg))
    frac = 0.0 if length == 0 else (along_m - s[k]) / length
    return points[k] + frac * seg, math.atan2(seg[1], seg[0])


#: Closer than this (m) to the target, the heading is the path's, not the bearing to the target.
AT_TARGET_M = 1e-6
# A squared distance this far (relative) from a limit's square decides the comparison with the
# limit by itself: its rounding error (a few 1e-16) cannot cross the limit, np.hypot's neither.
_MARGIN = 1e-9


def _squared_bounds(limit_m: float) -> tuple[float, float]:
    """(limit^2 (1 - margin), limit^2 (1 + margin)) for :func:`_distance`; a limit so small that
    its square loses precision gets bounds that decide nothing."""
    if not limit_m >= 1e-100:
        return -1.0, math.inf
    sq = limit_m * limit_m
    return sq * (1.0 - _MARGIN), sq * (1.0 + _MARGIN)


def _distance(dn: float, de: float, bounds: tuple[float, float]) -> float:
    """``np.hypot(dn, de)`` (m) as far as a comparison with the limit of ``bounds`` goes: 0.0 when
    it is certainly below the limit, inf when certainly above, else np.hypot itself (NaN stays NaN).
    Saves the ufunc call on the usual far-from-the-limit case."""
    d2 = dn * dn + de * de
    if d2 < bounds[0]:
        return 0.0
    if d2 > bounds[1]:
        return math.inf
    return float(np.hypot(dn, de))


_AT_TARGET_SQ = _squared_bounds(AT_TARGET_M)


class LosGuidance:
    """Stateful look-ahead follower over a fixed polyline (NED metres).

    The target runs ``lookahead_m`` ahead of the vehicle's projection on the *current* segment but
    never past that segment's end: the vehicle is led into each corner instead of across it (a
    look-ahead point on the next leg would cut the corner by up to half the look-ahead, into the
    obstacles the planner kept clear of). The next segment starts when the vehicle is within the
    acceptance radius of the corner or has passed it (Fossen's circle-of-acceptance switching).

    The path is fixed (``points`` is read-only): its per-segment constants are computed once, and
    :meth:`update` (run at the control rate) does scalar arithmetic on them. Every float is the one
    the array formulas (:func:`point_at`, numpy per segment) give: the same operations in the same
    order, ``np.dot`` and ``np.hypot`` kept where Python's own would round differently.
    """

    def __init__(self, points_ne, params: LosParams = LosParams()) -> None:
        pts = np.asarray(points_ne, dtype=float).reshape(-1, 2)
        if len(pts) == 0:
            raise ParameterError("guidance needs at least one path point")
        # Zero-length legs (repeated points) carry no direction: drop them.
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-9]) if len(pts) > 1 else [True]
        self.points = pts[np.asarray(keep, dtype=bool)]
        self.points.setflags(write=False)  # the cached segment constants below describe these points
        self.params = params
        cum = arc_lengths(self.points)
        self.length_m = float(cum[-1])
        self.progress_m = 0.0
        self.segment = 0
        self._cum = cum.tolist()
        self._xy = self.points.tolist()
        # Per segment k: its vector as an array (for np.dot, which may fuse a multiply-add), its
        # components, length (np.hypot of the vector, as point_at), length squared and heading.
        self._ab = [self.points[k + 1] - self.points[k] for k in range(len(self.points) - 1)]
        self._seg = []
        for ab in self._ab:
            ab.setflags(write=False)
            length = float(np.hypot(*ab))
            self._seg.append((float(ab[0]), float(ab[1]), length, length * length, math.atan2(ab[1], ab[0])))
        self._radius_sq = _squared_bounds(params.acceptance_radius_m)

    @property
    def goal(self) -> np.ndarray:
        return self.points[-1]

    def _t(self, k: int, dn: float, de: float) -> float:
        """Position along segment k (0 at its start, 1 at its end; unclamped) of the point
        (dn, de) metres from the segment's start."""
        return float(np.dot(np.array((dn, de)), self._ab[k])) / self._seg[k][3]

    def _point_at(self, along_m: float) -> tuple[float, float, float]:
        """:func:`point_at` on this path: (north_m, east_m, heading rad)."""
        cum, xy = self._cum, self._xy
        last = len(xy) - 1
        if last == 0:
            return xy[0][0], xy[0][1], 0.0
        along_m = min(max(along_m, 0.0), cum[-1])
        k = min(max(bisect.bisect_right(cum, along_m) - 1, 0), last - 1)
        while k < last - 1 and cum[k + 1] - cum[k] <= 0:
            k += 1
        dn, de, length, _, heading = self._seg[k]
        frac = 0.0 if length == 0 else (along_m - cum[k]) / length
        return xy[k][0] + frac * dn, xy[k][1] + frac * de, heading

    def update(self, north_m: float, east_m: float) -> Setpoint:
        """Setpoint for a vehicle at (north_m, east_m); None (unknown) counts as NaN."""
        pn = math.nan if north_m is None else float(north_m)
        pe = math.nan if east_m is None else float(east_m)
        radius = self.params.acceptance_radius_m
        xy, cum = self._xy, self._cum
        n_seg = len(xy) - 1
        gn, ge = xy[-1]
        if n_seg == 0:
            to_goal = float(np.hypot(gn - pn, ge - pe))
            return Setpoint(north_m=gn, east_m=ge, yaw_rad=0.0, along_m=0.0, cross_track_m=to_goal,
                            done=to_goal <= radius)
        k = self.segment
        t = None  # on segment k, once computed
        while k < n_seg - 1:
            an, ae = xy[k]
            t = self._t(k, pn - an, pe - ae)
            cn, ce = xy[k + 1]
            if t >= 1.0 or _distance(cn - pn, ce - pe, self._radius_sq) <= radius:
                k += 1
                t = None
                self.segment = k
                self.progress_m = max(self.progress_m, cum[k])
            else:
                break
        an, ae = xy[k]
        if t is None:
            t = self._t(k, pn - an, pe - ae)
        dn, de, length, _, _ = self._seg[k]
        tc = min(max(t, 0.0), 1.0)
        fn, fe = an + tc * dn, ae + tc * de
        along = cum[k] + tc * length
        cross = float(np.hypot(pn - fn, pe - fe))
        self.progress_m = max(self.progress_m, along)
        tn, te, yaw = self._point_at(min(self.progress_m + self.params.lookahead_m, cum[k + 1]))
        done = _distance(gn - pn, ge - pe, self._radius_sq) <= radius
        if _distance(tn - pn, te - pe, _AT_TARGET_SQ) > AT_TARGET_M and not done:
            # Head for the target itself: LOS steering, not only the path tangent.
            yaw = math.atan2(te - pe, tn - pn)
        return Setpoint(north_m=tn, east_m=te, yaw_rad=yaw, along_m=self.progress_m, cross_track_m=cross,
                        done=done)
