"""A log-odds occupancy grid from scanning-sonar echoes, on the planner's cells: pure numpy.

Cells are the mission map's (``[row, col]``, row 0 = north, ``cell_size_m``; frames as
:func:`companion.planning.geo.cell_to_ned`). Each ping is a beam from the vehicle's pose at the
ping's time (:class:`PoseHistory`) along bearing ``yaw + head angle`` (gradians, 0 = the bow,
clockwise). The first echo above ``threshold`` is a hit: the cells the beam's width covers at that
range gain ``hit_logodds``; the cells along the beam before the first echo above the lower
``free_threshold`` (a target only part of the beam meets, the seabed), from ``min_range_m`` on,
lose ``miss_logodds`` (seen free); behind the hit the beam is in the target's shadow and nothing is
learnt. Without an echo the beam is free to ``max_range_m``. Log-odds stay within
``[min_logodds, max_logodds]`` so a cell can change its mind, and :meth:`OccupancyGrid.decay`
pulls every cell back towards the prior (0, unknown) with time constant ``decay_s``: the trace of
a moving obstacle fades where the sonar no longer sees it, so the diver's old place opens again.

Reference: Thrun, Burgard, Fox, *Probabilistic Robotics* (2005), ch. 9 (occupancy grid mapping
with the inverse sensor model in log-odds form).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

GRAD = 2.0 * math.pi / 400.0


@dataclass(frozen=True, kw_only=True)
class OccupancyParams:
    """Inverse sensor model and thresholds (log-odds, metres, u8 intensity, seconds)."""

    threshold: int = 70             # echo intensity (0..255) that counts as a hard target
    free_threshold: int = 40        # any echo this strong ends the free stretch (a target the beam
                                    # only grazes, the seabed): above the speckle, below a hit
    min_range_m: float = 0.75       # the Ping360's near limit (ring-down)
    beam_width_deg: float = 2.0
    hit_logodds: float = 0.9
    miss_logodds: float = 0.35
    min_logodds: float = -2.0
    max_logodds: float = 3.5
    occupied_logodds: float = 0.8   # above this a cell is an obstacle (p > 0.69)
    free_logodds: float = -0.3      # below this a cell is seen free
    decay_s: float = 60.0           # time constant back towards unknown


@dataclass(frozen=True)
class Pose:
    """The vehicle's pose (mission frame: north_m, east_m, depth_m; yaw_rad from north, clockwise)."""

    time_s: float
    north_m: float
    east_m: float
    depth_m: float
    yaw_rad: float


class PoseHistory:
    """Recent poses by time: :meth:`at` interpolates (yaw the short way), clamps at the ends."""

    def __init__(self, keep_s: float = 10.0) -> None:
        self.keep_s = keep_s
        self._t: list[float] = []
        self._p: list[Pose] = []

    def add(self, pose: Pose) -> None:
        if self._t and pose.time_s <= self._t[-1]:
            if pose.time_s == self._t[-1]:
                self._p[-1] = pose
            return
        self._t.append(pose.time_s)
        self._p.append(pose)
        cut = bisect.bisect_left(self._t, pose.time_s - self.keep_s)
        if cut > 0:
            del self._t[:cut], self._p[:cut]

    def at(self, time_s: float) -> Pose | None:
        if not self._t:
            return None
        i = bisect.bisect_left(self._t, time_s)
        if i == 0:
            return self._p[0]
        if i >= len(self._t):
            return self._p[-1]
        a, b = self._p[i - 1], self._p[i]
        f = (time_s - a.time_s) / (b.time_s - a.time_s)
        dyaw = (b.yaw_rad - a.yaw_rad + math.pi) % (2.0 * math.pi) - math.pi
        return Pose(time_s, a.north_m + f * (b.north_m - a.north_m), a.east_m + f * (b.east_m - a.east_m),
                    a.depth_m + f * (b.depth_m - a.depth_m), a.yaw_rad + f * dyaw)


def first_echo_m(samples: np.ndarray, bin_m: float, threshold: int, min_range_m: float) -> float | None:
    """Range (m) of the first echo at or above ``threshold`` beyond ``min_range_m`` (None: none).

    The samples are averaged over three bins first: a hard target's echo spans several bins (the
    pulse's length), a speckle spike one, so diffuse returns plus noise (the seabed) do not pass
    for targets."""
    s = np.asarray(samples, dtype=float)
    if len(s) >= 3:
        s = np.convolve(s, np.ones(3) / 3.0, mode="same")
    start = int(math.ceil(min_range_m / bin_m))
    above = np.flatnonzero(s[start:] >= threshold)
    if above.size == 0:
        return None
    return (start + int(above[0]) + 0.5) * bin_m


class OccupancyGrid:
    """Log-odds per cell (float ``[rows, cols]``, 0 = unknown); see the module docstring."""

    def __init__(self, rows: int, cols: int, cell_size_m: float, params: OccupancyParams = OccupancyParams()) -> None:
        self.rows, self.cols = int(rows), int(cols)
        self.cell_size_m = float(cell_size_m)
        self.params = params
        self.logodds = np.zeros((self.rows, self.cols), dtype=np.float64)
        self.updates = 0
        self.hits = 0

    def cells_of(self, north_m: np.ndarray, east_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows, cols, on-map mask) of points in metres."""
        s = self.cell_size_m
        r = self.rows - 1 - np.floor(np.asarray(north_m) / s).astype(np.int64)
        c = np.floor(np.asarray(east_m) / s).astype(np.int64)
        ok = (r >= 0) & (r < self.rows) & (c >= 0) & (c < self.cols)
        return r, c, ok

    def _add(self, north_m: np.ndarray, east_m: np.ndarray, value: float) -> None:
        r, c, ok = self.cells_of(north_m, east_m)
        if not ok.any():
            return
        flat = np.unique(r[ok] * self.cols + c[ok])  # each cell once per beam
        lo = self.logodds.reshape(-1)
        p = self.params
        lo[flat] = np.clip(lo[flat] + value, p.min_logodds, p.max_logodds)

    def integrate(self, pose: Pose, angle_grad: float, samples: np.ndarray, bin_m: float) -> tuple[float, float] | None:
        """One ping from ``pose`` at head angle ``angle_grad``: misses before the first echo, a hit
        at it. Returns the echo point (north_m, east_m) or None."""
        p = self.params
        max_range = bin_m * len(samples)
        hit = first_echo_m(samples, bin_m, p.threshold, p.min_range_m)
        bearing = pose.yaw_rad + angle_grad * GRAD
        weak = first_echo_m(samples, bin_m, p.free_threshold, p.min_range_m)
        free_to = max_range if weak is None else weak - 0.75 * self.cell_size_m
        step = self.cell_size_m / 2.0
        if free_to > p.min_range_m:
            t = np.arange(p.min_range_m, free_to, step)
            self._add(pose.north_m + t * math.cos(bearing), pose.east_m + t * math.sin(bearing), -p.miss_logodds)
        self.updates += 1
        if hit is None:
            return None
        # The beam's width at that range: its arc sampled at most half a cell apart.
        half = math.radians(p.beam_width_deg) / 2.0
        n_arc = max(1, int(math.ceil(2.0 * half * hit / step)) + 1)
        b = bearing + np.linspace(-half, half, n_arc)
        self._add(pose.north_m + hit * np.cos(b), pose.east_m + hit * np.sin(b), p.hit_logodds)
        self.hits += 1
        return pose.north_m + hit * math.cos(bearing), pose.east_m + hit * math.sin(bearing)

    def decay(self, dt_s: float) -> None:
        """Pull every cell towards unknown over ``dt_s`` seconds (time constant ``decay_s``)."""
        if dt_s > 0.0 and math.isfinite(self.params.decay_s):
            self.logodds *= math.exp(-dt_s / self.params.decay_s)

    def occupied(self) -> np.ndarray:
        """bool ``[rows, cols]``: cells the sonar says hold an obstacle."""
        return self.logodds > self.params.occupied_logodds

    def seen_free(self) -> np.ndarray:
        return self.logodds < self.params.free_logodds

    def probability(self) -> np.ndarray:
        """Occupancy probability per cell (0.5 = unknown)."""
        return 1.0 / (1.0 + np.exp(-self.logodds))
