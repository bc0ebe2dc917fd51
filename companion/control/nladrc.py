"""Nonlinear ADRC (Han 2009): tracking differentiator (fhan), ESO with fal, NLSEF with fal or fhan.

Per step (h = dt): the TD moves (v1, v2) towards the reference with acceleration <= ``r0`` and
speed <= ``rate_limit``; the ESO (Euler, Han's form, see :func:`companion.control.han.nleso_step`)
estimates (y, y', f) from the measurement and the last *saturated* u; the NLSEF makes
u0 from e1 = v1 - z1, e2 = v2 - z2 and ``u = (u0 - z3) / b0`` is clipped to ``output_limit``.

Gains from bandwidths (our choice, so that one set of numbers tunes both ADRCs): inside the fal
linear zones (|e| <= delta) the ESO and the fal-NLSEF equal the linear ADRC with the same wc, wo:
beta = (3 wo, 3 wo^2 delta^(1/2), wo^3 delta^(3/4)), k1 = wc^2 delta1^(1 - alpha1),
k2 = 2 wc delta2^(1 - alpha2). Outside, fal's exponents (1/2, 1/4 in the ESO; alpha1 < 1 < alpha2
in the NLSEF) lower the gain on large errors (less observer peaking, softer response to big steps)
and Han's "small error, large gain" property holds relative to a linear law matched at large errors.

Tuning rules: as the linear ADRC for wc, wo and b0; delta a few times the measurement noise and
below the errors you care about (too small: the fal gains blow up near zero and noise chatters
through; too large: it is just the linear ADRC); r0 about the acceleration the axis can reach
(b0 x a usable effort); td_h0_s >= dt, larger values smooth the reference; the Euler ESO needs
wo dt well below 1 (keep <= 0.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from companion.control.adrc import AdrcBase
from companion.control.controller import check_axis, check_positive, clamp
from companion.control.han import nleso_step, nlsef_fal, nlsef_fhan, td_step
from companion.control.plant import AXES, DESIGN_BANDWIDTH, REFERENCE_LIMITS, AxisPlant, default_plant
from companion.control.reference import near
from companion.errors import ControlError


@dataclass(frozen=True, kw_only=True)
class NonlinearAdrcGains:
    """b0: input gain (units / s^2 per unit effort). wc, wo: controller and observer bandwidths (rad/s).
    r0: TD acceleration bound (units / s^2). td_h0_s: TD filter factor (s, >= dt is used).
    rate_limit: TD speed bound (units/s, None = only r0). delta_eso: fal linear zone of the ESO
    (units). nlsef: "fal" or "fhan". alpha1, alpha2, delta1, delta2: fal-NLSEF exponents and linear
    zones (units, units/s). fhan_c, fhan_h1_s: fhan-NLSEF damping factor and precision factor (s);
    the fhan law's acceleration bound is b0 * output_limit. output_limit: |u| bound (effort).
    angle: the measurement is an angle (rad)."""

    b0: float
    wc: float
    wo: float
    r0: float
    td_h0_s: float = 0.04
    rate_limit: float | None = None
    delta_eso: float = 0.05
    nlsef: str = "fal"
    alpha1: float = 0.75
    alpha2: float = 1.25
    delta1: float = 0.05
    delta2: float = 0.1
    fhan_c: float = 0.5
    fhan_h1_s: float = 0.1
    output_limit: float = 1.0
    angle: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.b0) and self.b0 != 0.0):
            raise ControlError(f"ADRC b0 must be a finite non-zero input gain, got {self.b0!r}")
        for name in ("wc", "wo", "r0", "td_h0_s", "delta_eso", "delta1", "delta2", "fhan_c", "fhan_h1_s",
                     "output_limit"):
            check_positive(f"NLADRC {name}", getattr(self, name))
        check_positive("NLADRC rate_limit", self.rate_limit, allow_none=True)
        if self.nlsef not in ("fal", "fhan"):
            raise ControlError(f"NLADRC nlsef must be 'fal' or 'fhan', got {self.nlsef!r}")
        if not (0.0 < self.alpha1 < 1.0 < self.alpha2):
            raise ControlError(f"NLADRC needs 0 < alpha1 < 1 < alpha2, got {self.alpha1}, {self.alpha2}")

    @property
    def betas(self) -> tuple[float, float, float]:
        wo, d = self.wo, self.delta_eso
        return 3.0 * wo, 3.0 * wo * wo * d ** 0.5, wo ** 3 * d ** 0.75

    @property
    def k1(self) -> float:
        return float(self.wc * self.wc * self.delta1 ** (1.0 - self.alpha1))

    @property
    def k2(self) -> float:
        return float(2.0 * self.wc * self.delta2 ** (1.0 - self.alpha2))


# The linear ADRC's bandwidths (below the thruster lag; wo h = 0.2..0.24 for the Euler observer,
# within its <= 0.3); the TD's speed and acceleration bounds are the axis's reference limits; fal
# zones a few times the noise.
DEFAULTS: dict[str, dict[str, Any]] = {
    "yaw": dict(wo=10.0, delta_eso=0.02, delta1=0.03, delta2=0.1, angle=True),
    "depth": dict(wo=13.0, delta_eso=0.02, delta1=0.05, delta2=0.1),
    "roll": dict(wo=12.0, delta_eso=0.02, delta1=0.03, delta2=0.1, angle=True),
    "pitch": dict(wo=12.0, delta_eso=0.02, delta1=0.03, delta2=0.1, angle=True),
}


class NonlinearADRC(AdrcBase):
    """Han's second-order ADRC step object (see the module docstring). :attr:`disturbance` = z3
    (measurement units / s^2)."""

    def __init__(self, gains: NonlinearAdrcGains) -> None:
        super().__init__(gains)
        self._betas = gains.betas
        self._v = (0.0, 0.0)

    @classmethod
    def for_axis(cls, axis: str, plant: AxisPlant | None = None, **overrides: Any) -> "NonlinearADRC":
        """Defaults for ``axis`` (yaw, depth, roll, pitch), b0 from ``plant`` (default BlueROV2 Heavy);
        the TD's speed and acceleration bounds are the axis's reference limits."""
        check_axis(axis, AXES)
        rate, accel = REFERENCE_LIMITS[axis]
        g: dict[str, Any] = dict(DEFAULTS[axis], wc=DESIGN_BANDWIDTH[axis], b0=(plant or default_plant(axis)).b0, rate_limit=rate,
                 r0=accel)
        g.update(overrides)
        return cls(NonlinearAdrcGains(**g))

    def _reset_reference(self, measurement: float) -> None:
        self._v = (measurement, 0.0)

    def update(self, reference: float, measurement: float, dt: float) -> float:
        y = self._begin(reference, measurement, dt)
        if y is None:
            return 0.0
        g, b0 = self.gains, self.b0
        v1, v2 = self._v
        r = near(reference, v1) if g.angle else reference
        self._v = v1, v2 = td_step(v1, v2, r, g.r0, max(g.td_h0_s, dt), dt, g.rate_limit)
        self._z = z1, z2, z3 = nleso_step(self._z, y, self._u, b0, dt, self._betas, g.delta_eso)
        e1, e2 = v1 - z1, v2 - z2
        if g.nlsef == "fal":
            u0 = nlsef_fal(e1, e2, g.k1, g.k2, g.alpha1, g.alpha2, g.delta1, g.delta2)
        else:
            u0 = nlsef_fhan(e1, e2, abs(b0) * g.output_limit, g.fhan_c, g.fhan_h1_s)
        u = (u0 - z3) / b0
        out = clamp(u, -g.output_limit, g.output_limit)
        self._u = out
        self._record(reference, v1, measurement, y, out, u, z3)
        return out
