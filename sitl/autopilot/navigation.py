"""Straight-line waypoint navigation (a simplified AC_WPNav): a track point on the segment from the
previous to the next waypoint, an along-track speed that slows down before the end, and a
cross-track pull back onto the line. Local NED metres (north, east, depth positive down), m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(kw_only=True, slots=True)
class NavTarget:
    """What the position controllers should track this step (a value: built every control step,
    so a slots class rather than a frozen one, whose init costs twice as much; never mutated)."""

    north_m: float
    east_m: float
    depth_m: float
    vn_ff_m_s: float
    ve_ff_m_s: float
    distance_m: float          # 3-D distance from the vehicle to the destination
    horizontal_distance_m: float
    bearing_rad: float         # from the vehicle to the destination
    # A fast waypoint (passed at a corner speed) whose along-track point reached the end: AC_WPNav
    # then reports the destination reached whatever the distance (its "fast_waypoint" branch).
    passed_end: bool = False


class WaypointNav:
    """Segment follower. ``speed_m_s`` horizontal, ``accel_m_s2`` for the stopping profile."""

    def __init__(self) -> None:
        self.origin_ne = (0.0, 0.0)
        self.dest = (0.0, 0.0, 0.0)
        self.speed_m_s = 1.0
        self.accel_m_s2 = 2.5
        self.pos_p = 1.0
        self.end_speed_m_s = 0.0
        self.active = False

    def set_destination(self, *, origin_ne: tuple[float, float], north_m: float, east_m: float, depth_m: float,
                        speed_m_s: float, accel_m_s2: float, pos_p: float, end_speed_m_s: float = 0.0) -> None:
        """``end_speed_m_s``: speed to pass the destination at (0 = stop there; a corner speed when
        the next leg is known)."""
        self.origin_ne = origin_ne
        self.end_speed_m_s = max(0.0, min(end_speed_m_s, speed_m_s))
        self.dest = (north_m, east_m, depth_m)
        self.speed_m_s = max(speed_m_s, 0.05)
        self.accel_m_s2 = max(accel_m_s2, 0.1)
        self.pos_p = max(pos_p, 0.1)
        self.active = True

    def update(self, north_m: float, east_m: float, depth_m: float) -> NavTarget:
        on, oe = self.origin_ne
        dn_, de_, dd_ = self.dest
        sn, se = dn_ - on, de_ - oe
        length = math.hypot(sn, se)
        to_n, to_e = dn_ - north_m, de_ - east_m
        hdist = math.hypot(to_n, to_e)
        dist = math.sqrt(hdist * hdist + (dd_ - depth_m) ** 2)
        bearing = math.atan2(to_e, to_n)
        if length < 1e-6:
            return NavTarget(north_m=dn_, east_m=de_, depth_m=dd_, vn_ff_m_s=0.0, ve_ff_m_s=0.0,
                             distance_m=dist, horizontal_distance_m=hdist, bearing_rad=bearing)
        un, ue = sn / length, se / length
        along = (north_m - on) * un + (east_m - oe) * ue
        along = min(max(along, 0.0), length)
        remaining = length - along
        # Speed profile: cruise, then the slower of the braking curve (down to the end speed) and
        # the position-P approach.
        ve2 = self.end_speed_m_s * self.end_speed_m_s
        v = min(self.speed_m_s, math.sqrt(ve2 + 2.0 * self.accel_m_s2 * remaining),
                self.end_speed_m_s + self.pos_p * remaining)
        tn, te = on + un * along, oe + ue * along
        return NavTarget(north_m=tn, east_m=te, depth_m=dd_, vn_ff_m_s=un * v, ve_ff_m_s=ue * v,
                         distance_m=dist, horizontal_distance_m=hdist, bearing_rad=bearing,
                         passed_end=self.end_speed_m_s > 0.0 and remaining <= 0.0)
