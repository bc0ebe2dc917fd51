"""What the linear and the nonlinear ADRC share: the observer state (z1, z2, z3), the last applied
input, angle unwrapping, the bumpless reset and the disturbance estimate."""

from __future__ import annotations

from typing import Any

import math

from companion.errors import ControlError

from companion.control.controller import ControlSnapshot, StepBase, clamp, step_snapshot
from companion.control.reference import Unwrapper


class AdrcBase(StepBase):
    """State and protocol members common to :class:`~companion.control.ladrc.LinearADRC` and
    :class:`~companion.control.nladrc.NonlinearADRC` (``gains`` needs ``b0``, ``output_limit``)."""

    def __init__(self, gains: Any) -> None:
        self.gains = gains
        self.b0 = gains.b0
        """The input gain in use (units / s^2 per effort): ``gains.b0`` unless :meth:`schedule_b0`
        set another for the present operating point."""
        self._unwrap = Unwrapper()
        self._z = (0.0, 0.0, 0.0)
        self._u = 0.0
        self._started = False
        self._snap = ControlSnapshot(0.0, 0.0, 0.0, 0.0, 0.0)
        # The last step's step_snapshot arguments: the snapshot is built only when asked for
        # (a log wants it; the control loop alone does not).
        self._step: tuple[Any, ...] | None = None

    def schedule_b0(self, b0: float) -> None:
        """Use ``b0`` from the next step (the operating point changed the input gain: the yaw
        gain of the horizontal thrusters doubles from rest to cruise)."""
        if not (math.isfinite(b0) and b0 != 0.0):
            raise ControlError(f"ADRC b0 must be a finite non-zero input gain, got {b0!r}")
        self.b0 = b0

    @property
    def disturbance(self) -> float:
        """The ESO's z3: the total disturbance f (measurement units / s^2; / b0 = its effort)."""
        return self._z[2]

    @property
    def state(self) -> tuple[float, float, float]:
        """ESO estimates (z1 = y, z2 = y', z3 = f), unwrapped for angles."""
        return self._z

    def reset(self, measurement: float, output: float = 0.0) -> None:
        """Observer at rest at ``measurement`` with f = -b0 output, so holding the reference
        ``measurement`` starts with exactly ``output`` (bumpless)."""
        g = self.gains
        out = clamp(output, -g.output_limit, g.output_limit)
        self._unwrap.reset(measurement)
        self._reset_reference(measurement)
        self._z = (measurement, 0.0, -self.b0 * out)
        self._u = out
        self._started = True

    def _reset_reference(self, measurement: float) -> None:
        raise NotImplementedError

    def _record(self, reference: float, tracked: float, measurement: float, y: float, output: float, raw: float,
                disturbance: float) -> None:
        """Keep one step's values for :meth:`snapshot` (``tracked``, ``y``: unwrapped)."""
        self._step = (reference, tracked, measurement, y, output, raw, disturbance, self._z, self.gains.angle)

    def snapshot(self) -> ControlSnapshot:
        step = self._step
        if step is not None:
            reference, tracked, measurement, y, output, raw, disturbance, eso, angle = step
            self._snap = step_snapshot(reference, tracked, measurement, y, output, raw, angle=angle, eso=eso,
                                       disturbance=disturbance)
            self._step = None
        return self._snap
