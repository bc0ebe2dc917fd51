"""Per-vehicle constants the companion's controllers need: input gains b0 (with the yaw gain's
schedule over the forward effort), effort limits and the surge speed feed-forward.

The numbers are the emulator presets' (``sitl.vehicle``) as the control bench measures them
(``companion bench control --identify``: a chirp on each axis in MANUAL at 50 Hz over MAVLink,
the model k e^(-s T) / ((s^2 + a s + c)(tau s + 1)) fitted, k = b0), so the companion needs no
emulator code; tests/test_control_vehicles.py checks them against the presets. b0 is the
small-signal input gain (units / s^2 per unit effort) with the horizontal deadband inverse in
the path, which is what the loop sees: for depth about half the secant at half effort the
companion used before (the vertical T200s' curve is flat near zero), for yaw the same at rest
and 1.9 times as much in cruise (the horizontal thrusters then run where their curve is steep).

Surge: the steady speed (m/s) at each forward effort, from the preset's T200 thrust at the 4S
pack's 15.6 V and its surge drag X_u u + X_u|u| u |u| (the executor inverts it for its
feed-forward; a PI loop takes the rest).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Mapping

from companion.control.plant import AXES, AxisPlant
from companion.errors import ControlError


@dataclass(frozen=True, kw_only=True)
class VehicleControl:
    """One vehicle (units: b0 in axis units / s^2 per effort, inertia kg or kg m^2, m/s).

    b0: axis -> small-signal input gain at rest. inertia: axis -> inertia with added mass (for
    :class:`AxisPlant`). yaw_b0_vs_forward: (|forward effort|, yaw b0) points, increasing.
    surge_speed: (forward effort, steady surge speed) points, increasing. max_horizontal_effort:
    |forward| and |lateral| limit (room left for yaw on the same thrusters).
    """

    name: str
    b0: Mapping[str, float]
    inertia: Mapping[str, float]
    yaw_b0_vs_forward: tuple[tuple[float, float], ...]
    surge_speed: tuple[tuple[float, float], ...]
    max_horizontal_effort: float

    def plant(self, axis: str) -> AxisPlant:
        """The :class:`AxisPlant` with this vehicle's b0 for ``axis``."""
        i = self.inertia[axis]
        return AxisPlant(axis=axis, inertia=i, force_per_effort=self.b0[axis] * i)

    @property
    def axes(self) -> tuple[str, ...]:
        """The axes the thrusters can drive (AXES order; the 6-thruster BlueROV2 has no pitch)."""
        return tuple(a for a in AXES if a in self.b0)

    def plants(self) -> dict[str, AxisPlant]:
        return {axis: self.plant(axis) for axis in self.axes}

    def yaw_b0(self, forward_effort: float) -> float:
        """Yaw b0 at forward effort ``forward_effort`` (either sign), linearly interpolated."""
        return _interp(abs(forward_effort), self.yaw_b0_vs_forward)

    def forward_effort_for(self, speed_m_s: float) -> float:
        """The forward effort whose steady surge speed is ``speed_m_s`` (either sign; the
        feed-forward), within +-1."""
        inverse = tuple((v, e) for e, v in self.surge_speed)
        return math.copysign(min(1.0, _interp(abs(speed_m_s), ((0.0, 0.0),) + inverse)), speed_m_s)


def _interp(x: float, points: tuple[tuple[float, float], ...]) -> float:
    xs = [p[0] for p in points]
    if x <= xs[0]:
        return points[0][1]
    if x >= xs[-1]:
        (x0, y0), (x1, y1) = points[-2], points[-1]
    else:
        j = bisect.bisect_right(xs, x)
        (x0, y0), (x1, y1) = points[j - 1], points[j]
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


# Identified with `companion bench control --identify` (seed 0, 1-min load ~3 on 2 CPUs); the
# inertias are the presets' mass-matrix diagonals.
VEHICLES: dict[str, VehicleControl] = {
    "bluerov2-heavy": VehicleControl(
        name="bluerov2-heavy",
        b0={"yaw": 35.3, "depth": 3.52, "roll": 55.05, "pitch": 37.28},
        inertia={"yaw": 0.592, "depth": 32.18, "roll": 0.449, "pitch": 0.365},
        yaw_b0_vs_forward=((0.0, 35.3), (0.25, 41.6), (0.5, 52.7), (0.8, 65.6)),
        surge_speed=((0.1, 0.079), (0.2, 0.221), (0.3, 0.325), (0.4, 0.417), (0.5, 0.503), (0.6, 0.585),
                     (0.7, 0.665), (0.8, 0.743), (0.9, 0.82), (1.0, 0.897)),
        max_horizontal_effort=0.9,
    ),
    "paper-auv": VehicleControl(
        name="paper-auv",
        b0={"yaw": 30.6, "depth": 6.3, "roll": 34.98, "pitch": 27.98},
        inertia={"yaw": 0.704 + 0.3, "depth": 18.0, "roll": 0.560 + 0.25, "pitch": 0.560 + 0.25},
        yaw_b0_vs_forward=((0.0, 30.6), (0.25, 38.9), (0.5, 49.5), (0.8, 62.8)),
        surge_speed=((0.1, 0.128), (0.2, 0.382), (0.3, 0.57), (0.4, 0.737), (0.5, 0.894), (0.6, 1.044),
                     (0.7, 1.19), (0.8, 1.334), (0.9, 1.475), (1.0, 1.614)),
        max_horizontal_effort=0.9,
    ),
}


def vehicle_control(name: str) -> VehicleControl:
    """The constants of vehicle ``name`` (one of :data:`VEHICLES`)."""
    try:
        return VEHICLES[name]
    except KeyError:
        raise ControlError(f"unknown vehicle {name!r} for control; choose one of {', '.join(VEHICLES)}") from None


#: The default vehicle's four axis models (its b0 at rest).
BLUEROV2_HEAVY: Mapping[str, AxisPlant] = VEHICLES["bluerov2-heavy"].plants()
