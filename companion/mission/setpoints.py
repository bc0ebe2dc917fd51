"""Guided streaming maths: line-of-sight look-ahead along the waypoint polyline (pure).

Line-of-sight guidance (Fossen, *Handbook of Marine Craft Hydrodynamics*, ch. 12 "enclosure-based"
LOS): project the vehicle onto the path, then aim at the point ``lookahead_m`` further along it.
The progress along the path never moves backwards, so a path that doubles back cannot pull the
target behind the vehicle. Frame: local NED metres (north_m, east_m) of the mission map; yaw in
radians from north, clockwise (NED heading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, kw_only=True)
class LosParams:
    """Look-ahead distance and goal acceptance radius, metres."""

    lookahead_m: float = 2.0
    acceptance_radius_m: float = 0.5

    def __post_init__(self) -> None:
        if not (self.lookahead_m > 0 and math.isfinite(self.lookahead_m)):
            raise ValueError(f"look-ahead must be a positive number of metres, got {self.lookahead_m}")
        if not (self.acceptance_radius_m > 0 and math.isfinite(self.acceptance_radius_m)):
            raise ValueError(f"acceptance radius must be a positive number of metres, got {self.acceptance_radius_m}")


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


class LosGuidance:
    """Stateful look-ahead follower over a fixed polyline (NED metres).

    The target runs ``lookahead_m`` ahead of the vehicle's projection on the *current* segment but
    never past that segment's end: the vehicle is led into each corner instead of across it (a
    look-ahead point on the next leg would cut the corner by up to half the look-ahead, into the
    obstacles the planner kept clear of). The next segment starts when the vehicle is within the
    acceptance radius of the corner or has passed it (Fossen's circle-of-acceptance switching).
    """

    def __init__(self, points_ne, params: LosParams = LosParams()) -> None:
        pts = np.asarray(points_ne, dtype=float).reshape(-1, 2)
        if len(pts) == 0:
            raise ValueError("guidance needs at least one path point")
        # Zero-length legs (repeated points) carry no direction: drop them.
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-9]) if len(pts) > 1 else [True]
        self.points = pts[np.asarray(keep, dtype=bool)]
        self.params = params
        self._s = arc_lengths(self.points)
        self.length_m = float(self._s[-1])
        self.progress_m = 0.0
        self.segment = 0

    @property
    def goal(self) -> np.ndarray:
        return self.points[-1]

    def _on_segment(self, k: int, pos: np.ndarray) -> tuple[float, float, float]:
        """(t in [0, 1] unclamped, arc length of the foot, cross-track) on segment k."""
        a, b = self.points[k], self.points[k + 1]
        ab = b - a
        length = float(np.hypot(*ab))
        t = float(np.dot(pos - a, ab) / (length * length))
        tc = min(max(t, 0.0), 1.0)
        foot = a + tc * ab
        return t, float(self._s[k] + tc * length), float(np.hypot(*(pos - foot)))

    def update(self, north_m: float, east_m: float) -> Setpoint:
        """Setpoint for a vehicle at (north_m, east_m)."""
        pos = np.array([north_m, east_m], dtype=float)
        radius = self.params.acceptance_radius_m
        n_seg = len(self.points) - 1
        if n_seg == 0:
            to_goal = float(np.hypot(*(self.goal - pos)))
            return Setpoint(north_m=float(self.goal[0]), east_m=float(self.goal[1]), yaw_rad=0.0, along_m=0.0,
                            cross_track_m=to_goal, done=to_goal <= radius)
        while self.segment < n_seg - 1:
            t, _, _ = self._on_segment(self.segment, pos)
            corner = self.points[self.segment + 1]
            if float(np.hypot(*(corner - pos))) <= radius or t >= 1.0:
                self.segment += 1
                self.progress_m = max(self.progress_m, float(self._s[self.segment]))
            else:
                break
        _, along, cross = self._on_segment(self.segment, pos)
        self.progress_m = max(self.progress_m, along)
        end = float(self._s[self.segment + 1])
        target, yaw = point_at(self.points, min(self.progress_m + self.params.lookahead_m, end))
        to_goal = float(np.hypot(*(self.goal - pos)))
        done = to_goal <= radius
        if float(np.hypot(*(target - pos))) > 1e-6 and not done:
            # Head for the target itself: LOS steering, not only the path tangent.
            yaw = math.atan2(target[1] - pos[1], target[0] - pos[0])
        return Setpoint(north_m=float(target[0]), east_m=float(target[1]), yaw_rad=yaw, along_m=self.progress_m,
                        cross_track_m=cross, done=done)
