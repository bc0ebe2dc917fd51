"""What the controllers know about the vehicle: per axis, the double-integrator model
``y'' = b0 u + f`` (u = normalised effort -1..1, f = everything else, the ADRC "total disturbance").

b0 = (force or moment per unit effort) / (inertia including added mass). The force per unit effort
is the secant at half effort (the T200's deadband and quadratic curve make the slope at zero about
a third of the mean; half effort is where the loops mostly work). :func:`plant_from_vehicle`
derives the four axes from a vehicle description (mass matrix and a function that gives the body
wrench for a set of efforts); :data:`BLUEROV2_HEAVY` holds the result for the emulator's preset at
the 14.8 V nominal pack voltage; :mod:`companion.control.vehicles` holds each vehicle's, so the
companion needs no emulator code.

Axes and their measurement: ``yaw``, ``roll``, ``pitch`` (rad; ZYX Euler, FRD body, NED),
``depth`` (m, positive down). :data:`AXIS_EFFORT` says which ArduSub input drives each and with
which sign: a positive controller output always accelerates the measurement positively, so depth
(positive down) drives throttle (+1 ascends) negated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Protocol, Sequence

from companion.control.controller import check_axis
from companion.errors import ControlError

AXES = ("yaw", "depth", "roll", "pitch")

#: axis -> (ArduSub input name, sign): effort on that input = sign * controller output.
AXIS_EFFORT: dict[str, tuple[str, float]] = {
    "roll": ("roll", 1.0),      # roll +1 puts the right side down = positive roll
    "pitch": ("pitch", 1.0),    # pitch +1 lifts the nose = positive pitch
    "yaw": ("yaw", 1.0),        # yaw +1 turns clockwise seen from above = positive yaw rate
    "depth": ("throttle", -1.0),  # throttle +1 ascends = negative depth acceleration
}
#: ArduSub's six inputs in the order the factor tables use them.
INPUTS = ("roll", "pitch", "yaw", "throttle", "forward", "lateral")
#: axis -> index of its degree of freedom in (X, Y, Z, K, M, N).
_DOF = {"roll": 3, "pitch": 4, "yaw": 5, "depth": 2}
#: axis -> (speed, acceleration) limits of the shaped reference (units/s, units/s^2) that every
#: controller's ``for_axis`` uses: ArduSub-like pilot limits (PILOT_ACCEL_Z 100 cm/s^2; yaw
#: 60 deg/s, 90 deg/s^2; lean 90 deg/s, 180 deg/s^2), depth speed 0.5 m/s (the Heavy climbs ~0.8).
REFERENCE_LIMITS: dict[str, tuple[float, float]] = {
    "yaw": (math.radians(60.0), math.radians(90.0)),
    "depth": (0.5, 1.0),
    "roll": (math.radians(90.0), math.radians(180.0)),
    "pitch": (math.radians(90.0), math.radians(180.0)),
}
#: axis -> bandwidth (rad/s) of the linear zone of the reference shaping (SlewLimiter's
#: ``bandwidth``): what a jittering reference (a line-of-sight heading) is filtered with.
REFERENCE_BANDWIDTH: dict[str, float] = {"yaw": 2.0, "depth": 2.0, "roll": 3.0, "pitch": 3.0}
#: axis -> controller bandwidth wc (rad/s) of the two ADRCs' defaults (docs/control.md: how).
DESIGN_BANDWIDTH: dict[str, float] = {"yaw": 2.0, "depth": 4.0, "roll": 1.5, "pitch": 1.5}
#: the effort at which the force per unit effort is taken (secant).
SECANT_EFFORT = 0.5


@dataclass(frozen=True, kw_only=True)
class AxisPlant:
    """One axis as the controllers model it.

    inertia: mass or moment of inertia including added mass (kg or kg m^2).
    force_per_effort: force (N) or moment (N m) per unit effort, secant at half effort.
    """

    axis: str
    inertia: float
    force_per_effort: float

    def __post_init__(self) -> None:
        check_axis(self.axis, AXES)
        if not (self.inertia > 0 and math.isfinite(self.inertia)):
            raise ControlError(f"{self.axis}: inertia must be positive, got {self.inertia!r}")
        if not (self.force_per_effort > 0 and math.isfinite(self.force_per_effort)):
            raise ControlError(f"{self.axis}: force per unit effort must be positive, got {self.force_per_effort!r}")

    @property
    def b0(self) -> float:
        """Input gain: measurement units / s^2 per unit effort."""
        return self.force_per_effort / self.inertia


class VehicleDescription(Protocol):
    """The part of a vehicle parameter set the derivation reads (``sitl.vehicle.VehicleParams`` fits)."""

    name: str

    def mass_matrix(self) -> Any: ...


def plant_from_vehicle(vehicle: VehicleDescription, wrench: Callable[[Sequence[float]], Sequence[float]],
                       ) -> dict[str, AxisPlant]:
    """The four :class:`AxisPlant` of a vehicle.

    ``wrench(efforts)`` returns the steady body wrench (X, Y, Z N; K, M, N N m) for the six ArduSub
    inputs (:data:`INPUTS` order, each -1..1): the mixer and thruster curves of the vehicle.
    Inertia is the diagonal of the mass matrix (rigid body + added mass) for the axis's DOF. An
    axis the thrusters cannot drive (no force or moment) gets no plant.
    """
    m = vehicle.mass_matrix()
    plants = {}
    for axis in AXES:
        name, sign = AXIS_EFFORT[axis]
        dof = _DOF[axis]
        efforts = [0.0] * 6
        efforts[INPUTS.index(name)] = SECANT_EFFORT
        force = float(wrench(efforts)[dof])
        if abs(force) < 1e-9:
            continue  # no authority on this axis (the 6-thruster frame has no pitch): no plant
        # depth is positive down while throttle pushes up: the sign makes the force positive.
        per_effort = sign * force / SECANT_EFFORT
        plants[axis] = AxisPlant(axis=axis, inertia=float(m[dof][dof]), force_per_effort=per_effort)
    return plants


def default_plant(axis: str) -> AxisPlant:
    """The default vehicle's (the BlueROV2 Heavy of :mod:`companion.control.vehicles`) model of ``axis``."""
    from companion.control.vehicles import vehicle_control

    try:
        return vehicle_control("bluerov2-heavy").plants()[axis]
    except KeyError:
        raise ControlError(f"unknown control axis {axis!r}; choose one of {', '.join(AXES)}") from None
