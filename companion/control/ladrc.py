"""Linear ADRC (Gao 2003, bandwidth parametrisation), second order, with a discrete observer.

Plant model per axis: ``y'' = f + b0 u``, f the total disturbance (unmodelled dynamics, restoring
moments, buoyancy, current, coupling). The extended state x = (y, y', f) is estimated by a
discrete "current" ESO (exact ZOH model of the triple integrator, correction with the newest
measurement) whose three error poles sit at ``z = exp(-wo h)`` (Miklosovic/Gao, Herbst's
discretisation; ../shared/notes/physics-control.md s. 5):

    L = (1 - beta^3, 3/(2h) (1 - beta)^2 (1 + beta), (1 - beta)^3 / h^2),   beta = exp(-wo h).

Control law (kp = wc^2, kd = 2 wc, both closed-loop poles at -wc):

    u = (kp (r - z1) + kd (r' - z2) + r'' - z3) / b0,   then |u| <= output_limit,

where r is the shaped reference (speed and acceleration limited) and r', r'' its derivatives
(both 0 for an unshaped step, which gives Gao's law). The observer is fed the *saturated* u, so
a saturated loop does not wind up (there is no integrator in the law; the observer's f absorbs
what the actuator could not deliver). With the exact b0 on an ideal double integrator the loop
r -> y is wc^2 / (s + wc)^2: 2 % settling in 5.834 / wc s and no overshoot.

Tuning rules: wc sets the response (settling ~5.8 / wc); wo = 3..10 wc sets how fast f is found
(disturbance recovery ~ a few / wo) and how much measurement noise reaches u (grows with wo^2 for
a second-order loop); keep wc and wo below the actuator's lag pole (1 / thruster time constant)
or the unmodelled lag eats the phase margin. b0: from the plant (:mod:`companion.control.plant`);
an error in b0 is a loop-gain error, tolerated roughly within -50 %..+100 % at wo >= 5 wc.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

from companion.control.adrc import AdrcBase
from companion.control.controller import check_axis, check_positive, clamp
from companion.control.plant import AXES, DESIGN_BANDWIDTH, REFERENCE_BANDWIDTH, REFERENCE_LIMITS, AxisPlant, default_plant
from companion.control.reference import SlewLimiter, near
from companion.errors import ControlError


@dataclass(frozen=True, kw_only=True)
class LinearAdrcGains:
    """b0: input gain (measurement units / s^2 per unit effort; negative allowed for a reversed
    actuator). wc: controller bandwidth (rad/s). wo: observer bandwidth (rad/s).
    output_limit: |u| bound (effort). rate_limit, accel_limit: reference speed and acceleration
    limits (units/s, units/s^2; None = off; see :class:`~companion.control.reference.SlewLimiter`).
    angle: the measurement is an angle (rad): unwrap it and take references the short way round."""

    b0: float
    wc: float
    wo: float
    output_limit: float = 1.0
    rate_limit: float | None = None
    accel_limit: float | None = None
    ref_bandwidth: float | None = None
    angle: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.b0) and self.b0 != 0.0):
            raise ControlError(f"ADRC b0 must be a finite non-zero input gain, got {self.b0!r}")
        check_positive("ADRC accel_limit", self.accel_limit, allow_none=True)
        check_positive("ADRC wc", self.wc)
        check_positive("ADRC wo", self.wo)
        check_positive("ADRC output_limit", self.output_limit)
        check_positive("ADRC rate_limit", self.rate_limit, allow_none=True)
        check_positive("ADRC ref_bandwidth", self.ref_bandwidth, allow_none=True)

    # Cached: the gains are frozen and the control law reads both every step.
    @functools.cached_property
    def kp(self) -> float:
        return self.wc * self.wc

    @functools.cached_property
    def kd(self) -> float:
        return 2.0 * self.wc


def eso_gains(wo: float, h: float) -> tuple[float, float, float]:
    """Correction gains L of the discrete current ESO with all three error poles at exp(-wo h)."""
    beta = math.exp(-wo * h)
    c = 1.0 - beta
    return 1.0 - beta ** 3, 1.5 * c * c * (1.0 + beta) / h, c ** 3 / (h * h)


def eso_step(z: tuple[float, float, float], y: float, u: float, b0: float, h: float,
             gains: tuple[float, float, float]) -> tuple[float, float, float]:
    """One ESO step: predict with the last applied ``u`` over ``h`` s, correct with measurement ``y``."""
    z1, z2, z3 = z
    p1 = z1 + h * z2 + 0.5 * h * h * (z3 + b0 * u)
    p2 = z2 + h * (z3 + b0 * u)
    e = y - p1
    l1, l2, l3 = gains
    return p1 + l1 * e, p2 + l2 * e, z3 + l3 * e


# Observer bandwidths at 50 Hz over MAVLink: below the thruster lag's 13 rad/s (1 / 0.076 s), as
# the tuning rules above ask (docs/control.md has how they were chosen and what they replaced).
DEFAULTS: dict[str, dict[str, Any]] = {
    "yaw": dict(wo=10.0, angle=True),
    "depth": dict(wo=13.0),
    "roll": dict(wo=12.0, angle=True),
    "pitch": dict(wo=12.0, angle=True),
}


class LinearADRC(AdrcBase):
    """Second-order linear ADRC step object (see the module docstring).

    :attr:`disturbance` is the ESO's z3: the total disturbance f in measurement units / s^2
    (divide by b0 for the effort it costs).
    """

    def __init__(self, gains: LinearAdrcGains) -> None:
        super().__init__(gains)
        self._limiter = SlewLimiter(gains.rate_limit, accel=gains.accel_limit, bandwidth=gains.ref_bandwidth)
        self._h = -1.0
        self._l = (0.0, 0.0, 0.0)

    @classmethod
    def for_axis(cls, axis: str, plant: AxisPlant | None = None, **overrides: Any) -> "LinearADRC":
        """Defaults for ``axis`` (yaw, depth, roll, pitch); b0 from ``plant`` (default: the BlueROV2
        Heavy of :mod:`companion.control.plant`); ``overrides`` replace single gain fields."""
        check_axis(axis, AXES)
        rate, accel = REFERENCE_LIMITS[axis]
        g: dict[str, Any] = dict(DEFAULTS[axis], wc=DESIGN_BANDWIDTH[axis], b0=(plant or default_plant(axis)).b0, rate_limit=rate,
                 accel_limit=accel, ref_bandwidth=REFERENCE_BANDWIDTH[axis])
        g.update(overrides)
        return cls(LinearAdrcGains(**g))

    def _reset_reference(self, measurement: float) -> None:
        self._limiter.reset(measurement)

    def update(self, reference: float, measurement: float, dt: float) -> float:
        y = self._begin(reference, measurement, dt)
        if y is None:
            return 0.0
        g, b0 = self.gains, self.b0
        if dt != self._h:
            self._h, self._l = dt, eso_gains(g.wo, dt)
        self._z = z1, z2, z3 = eso_step(self._z, y, self._u, b0, dt, self._l)
        lim = self._limiter
        r_t = lim.update(near(reference, lim.value) if g.angle else reference, dt)
        u = (g.kp * (r_t - z1) + g.kd * (lim.rate_now - z2) + lim.accel_now - z3) / b0
        out = clamp(u, -g.output_limit, g.output_limit)
        self._u = out
        self._record(reference, r_t, measurement, y, out, u, z3)
        return out
