"""The interface every feedback controller in :mod:`companion.control` offers, and its log record.

A controller is a pure step object: ``update(reference, measurement, dt) -> output`` with its state
inside and no clock, socket or file. Units: ``reference`` and ``measurement`` in the axis's unit
(rad for roll, pitch, yaw; m positive down for depth), ``dt`` in s, ``output`` a normalised effort
(-1..1, ArduSub's stick range) that accelerates the measurement in its positive sense (see
:data:`companion.control.plant.AXIS_EFFORT` for how an axis maps onto an RC channel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Protocol, Sequence, runtime_checkable

from companion.errors import ControlError

if TYPE_CHECKING:
    from companion.control.reference import Unwrapper


@dataclass(frozen=True, slots=True)
class ControlSnapshot:
    """One controller step for logging (``/control/{axis}`` in the MCAP log).

    reference: the commanded reference; tracked_reference: after the rate limit / tracking
    differentiator; measurement; error = tracked_reference - measurement (wrapped for angles);
    output: the (saturated) effort sent; eso: observer states (z1, z2, z3) for ADRC, () for PID;
    disturbance: estimated total disturbance in measurement units / s^2 (0 for PID);
    saturated: the output hit its limit. raw_output: the effort before that limit (NaN: unknown).
    """

    reference: float
    tracked_reference: float
    measurement: float
    error: float
    output: float
    eso: tuple[float, ...] = ()
    disturbance: float = 0.0
    saturated: bool = False
    raw_output: float = math.nan


@runtime_checkable
class Controller(Protocol):
    """What an executor needs from a single-axis controller."""

    def update(self, reference: float, measurement: float, dt: float) -> float:
        """One step: the output effort (-1..1) for ``reference`` and ``measurement`` after ``dt`` s.
        A non-finite reference or measurement gives 0 (neutral) and leaves the state untouched, as
        ArduPilot's AC_PID; a dt that is not a positive number raises ControlError."""
        ...

    def reset(self, measurement: float, output: float = 0.0) -> None:
        """Start afresh at ``measurement`` so the next update with reference = measurement returns
        ``output`` (bumpless hand-over from whatever drove the axis before; a PID carries it in
        its integrator, so it needs ki > 0 and |output| <= imax)."""
        ...

    @property
    def disturbance(self) -> float:
        """Estimated total disturbance (measurement units / s^2); 0 where the controller has none."""
        ...

    def snapshot(self) -> ControlSnapshot:
        """The last step's values, for logging."""
        ...


class StepBase:
    """What every controller's ``update`` starts with (needs ``gains.angle``, ``_started``,
    ``_unwrap``, ``reset``): :meth:`_begin`."""

    # Declared for the type checker only (no class attribute: each controller sets its own).
    gains: Any
    _started: bool
    _unwrap: Unwrapper
    reset: Callable[[float], None]

    def _begin(self, reference: float, measurement: float, dt: float) -> float | None:
        """Check the step's inputs (a bad dt raises :class:`ControlError`); None when the reference or
        the measurement is not finite (neutral output, state untouched); else start the controller
        at the measurement on its first step and return the measurement, unwrapped for angles."""
        if not step_inputs_usable(reference, measurement, dt):
            return None
        if not self._started:
            self.reset(measurement)
        return self._unwrap.update(measurement) if self.gains.angle else measurement


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi) (rad)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def clamp(value: float, lo: float, hi: float) -> float:
    return lo if value < lo else hi if value > hi else value


def check_axis(axis: str, axes: Sequence[str]) -> None:
    if axis not in axes:
        raise ControlError(f"unknown control axis {axis!r}; choose one of {', '.join(axes)}")


def step_snapshot(reference: float, tracked: float, measurement: float, y: float, output: float, raw: float, *,
                  angle: bool, eso: tuple[float, ...] = (), disturbance: float = 0.0) -> ControlSnapshot:
    """The snapshot of one step: ``tracked`` and ``y`` are the (unwrapped) tracked reference and
    measurement, ``raw`` the output before its limit."""
    err = tracked - y
    return ControlSnapshot(reference=reference, tracked_reference=wrap_pi(tracked) if angle else tracked,
                           measurement=measurement, error=wrap_pi(err) if angle else err, output=output, eso=eso,
                           disturbance=disturbance, saturated=output != raw, raw_output=raw)


def check_dt(dt: float) -> None:
    """A step needs a positive, finite dt (s)."""
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ControlError(f"controller step dt must be a positive number of seconds, got {dt!r}")


def step_inputs_usable(reference: float, measurement: float, dt: float) -> bool:
    """Check ``dt`` (a bad one is a :class:`ControlError`); False when the reference or the
    measurement is not finite: the step then gives neutral output and leaves the state untouched,
    as AC_PID does."""
    check_dt(dt)
    return math.isfinite(reference) and math.isfinite(measurement)


def check_positive(name: str, value: float | None, *, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if value is None or not (value > 0.0 and math.isfinite(value)):
        raise ControlError(f"{name} must be a positive finite number, got {value!r}")
