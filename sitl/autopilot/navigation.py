"""Straight-line waypoint navigation (a simplified AC_WPNav): a track point on the segment from the
previous to the next waypoint, an along-track speed that slows down before the end, and a
cross-track pull back onto the line. Local NED metres (north, east, depth positive down), m/s.
The step's arithmetic is compiled (:func:`sitl.autopilot.control_kernel.waypoint`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sitl.autopilot import control_kernel as K
from sitl.autopilot.slots import Slot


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
    """Segment follower. ``speed_m_s`` horizontal, ``accel_m_s2`` for the stopping profile.

    The segment and its speeds live in ``slots`` (``control_kernel.N_SIZE`` values, layout N_*; a
    fresh array when not given), where the compiled step (:func:`~sitl.autopilot.control_kernel.waypoint`)
    reads them."""

    def __init__(self, *, slots: np.ndarray | None = None) -> None:
        self.slots = slots if slots is not None else np.zeros(K.N_SIZE)
        self.slots[K.N_TWO] = 2.0
        self._out = np.zeros(K.T_SIZE)
        self.origin_ne = (0.0, 0.0)
        self.dest = (0.0, 0.0, 0.0)
        self.speed_m_s = 1.0
        self.accel_m_s2 = 2.5
        self.pos_p = 1.0
        self.end_speed_m_s = 0.0
        self.active = False

    @property
    def origin_ne(self) -> tuple[float, float]:
        """The segment's start (north, east m)."""
        return float(self.slots[K.N_ORIGIN_N]), float(self.slots[K.N_ORIGIN_E])

    @origin_ne.setter
    def origin_ne(self, value: tuple[float, float]) -> None:
        self.slots[K.N_ORIGIN_N], self.slots[K.N_ORIGIN_E] = value

    @property
    def dest(self) -> tuple[float, float, float]:
        """The destination (north, east, depth m)."""
        s = self.slots
        return float(s[K.N_DEST_N]), float(s[K.N_DEST_E]), float(s[K.N_DEST_D])

    @dest.setter
    def dest(self, value: tuple[float, float, float]) -> None:
        self.slots[K.N_DEST_N], self.slots[K.N_DEST_E], self.slots[K.N_DEST_D] = value

    speed_m_s = Slot(K.N_SPEED, "Cruise speed along the segment (m/s).")
    accel_m_s2 = Slot(K.N_ACCEL, "Deceleration of the stopping profile (m/s^2).")
    pos_p = Slot(K.N_POS_P, "Position gain of the final approach (1/s).")
    end_speed_m_s = Slot(K.N_END_SPEED, "Speed to pass the destination at (m/s; 0 = stop there).")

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
        """The target for a vehicle at (north, east, depth) m: the track point on the segment, the
        along-track feed-forward velocity (cruise, then braking to the end speed) and the distances."""
        K.waypoint(self.slots, north_m, east_m, depth_m, self._out, 0)
        return target_from(self._out.tolist())


def target_from(values: list[float]) -> NavTarget:
    """The :class:`NavTarget` of a navigator step's report ``values`` (``control_kernel.T_*`` order)."""
    north, east, depth, vn_ff, ve_ff, dist, hdist, bearing, passed = values
    return NavTarget(north_m=north, east_m=east, depth_m=depth, vn_ff_m_s=vn_ff, ve_ff_m_s=ve_ff, distance_m=dist,
                     horizontal_distance_m=hdist, bearing_rad=bearing, passed_end=passed != 0.0)
