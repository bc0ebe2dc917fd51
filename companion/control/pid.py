"""A PID with ArduPilot's AC_PID structure: the baseline the ADRC controllers are compared with.

``AC_PID::update_all`` (ArduPilot libraries/AC_PID/AC_PID.cpp), step by step:

1. target filter (FLTT, Hz): ``target_f += a_T (target - target_f)``;
2. error filter (FLTE, Hz): ``error_f += a_E ((target_f - measurement) - error_f)``;
3. derivative of the filtered error, filtered (FLTD, Hz);
4. integrator ``I += ki error_f dt`` clamped to +-IMAX, and while the output was saturated last
   step it may only shrink (AC_PID's ``limit`` flag = anti-windup);
5. output = kp error_f + I + kd derivative + ff target_f.

Each filter is AC_PID's first-order low-pass ``a = dt / (dt + 1 / (2 pi f))``; 0 Hz = no filter.
The first step after a reset takes target and error unfiltered and the derivative as 0, as AC_PID's
``reset_filter``. The slew-rate limiter (SMAX) and notch filters of newer AC_PID are left out.

Single loop on the measured angle or depth (the :class:`~companion.control.controller.Controller`
protocol gives no rate measurement). :meth:`PID.for_axis` designs the gains on the ADRCs' model and
bandwidth (the baseline the bench compares); :meth:`PID.ardusub` collapses ArduSub's own cascade
(angle P -> rate PID, PSC z) and default gains into this loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from companion.control.controller import ControlSnapshot, StepBase, check_axis, check_positive, clamp, step_snapshot
from companion.control.plant import AXES, REFERENCE_BANDWIDTH, REFERENCE_LIMITS, AxisPlant, default_plant
from companion.control.reference import SlewLimiter, Unwrapper, near
from companion.errors import ControlError


def lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    """AC_PID's ``calc_lowpass_alpha_dt``: dt / (dt + 1 / (2 pi f)); 1 (no filter) for f <= 0."""
    if cutoff_hz <= 0.0:
        return 1.0
    return dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))


@dataclass(frozen=True, kw_only=True)
class PidGains:
    """AC_PID gains; output in effort units (-1..1), error in the axis unit (rad or m).

    kp: effort per unit error. ki: effort per unit error per s. kd: effort per unit error rate
    (units/s). ff: effort per unit of (filtered) target; 0 for angle and depth loops, where the
    target's value says nothing about the effort needed. imax: integrator limit (effort).
    filt_t_hz / filt_e_hz / filt_d_hz: target, error and derivative low-pass cut-offs (Hz, 0 = off).
    output_limit: |output| <= this (effort). rate_limit, accel_limit: reference shaping before the
    target filter (units/s, units/s^2, None = off), as the ADRC controllers have it.
    ref_bandwidth: the reference shaping's linear-zone bandwidth (rad/s, see SlewLimiter).
    b0: the input gain the gains were designed for (units/s^2 per effort; None: not known, no
    gain scheduling). angle: wrap the error to [-pi, pi) and take new references the short way round (yaw).

    Tuning (ArduPilot's wiki order): raise kp until it rings, halve it; add kd with a 5..20 Hz
    derivative filter to damp; ki about kp/10 per s with imax a few times the steady effort.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    ff: float = 0.0
    imax: float = 1.0
    filt_t_hz: float = 0.0
    filt_e_hz: float = 0.0
    filt_d_hz: float = 20.0
    output_limit: float = 1.0
    rate_limit: float | None = None
    accel_limit: float | None = None
    ref_bandwidth: float | None = None
    b0: float | None = None
    angle: bool = False

    def __post_init__(self) -> None:
        check_positive("PID accel_limit", self.accel_limit, allow_none=True)
        for name in ("kp", "ki", "kd", "ff", "imax", "filt_t_hz", "filt_e_hz", "filt_d_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ControlError(f"PID {name} must be a finite number >= 0, got {v!r}")
        check_positive("PID output_limit", self.output_limit)
        check_positive("PID rate_limit", self.rate_limit, allow_none=True)
        check_positive("PID ref_bandwidth", self.ref_bandwidth, allow_none=True)


class PID(StepBase):
    """AC_PID step object (see the module docstring). :attr:`disturbance` is always 0."""

    def __init__(self, gains: PidGains) -> None:
        self.gains = gains
        self._limiter = SlewLimiter(gains.rate_limit, accel=gains.accel_limit, bandwidth=gains.ref_bandwidth)
        self._unwrap = Unwrapper()
        self._started = False
        self.integrator = 0.0
        self._target = 0.0
        self._error = 0.0
        self._derivative = 0.0
        self._limited = False
        self._snap = ControlSnapshot(0.0, 0.0, 0.0, 0.0, 0.0)
        self.gain_scale = 1.0
        """kp, ki and kd are multiplied by this: gains.b0 / the scheduled b0 (:meth:`schedule_b0`)."""

    def schedule_b0(self, b0: float) -> None:
        """Gain scheduling: the gains, designed for ``gains.b0``, scaled for input gain ``b0``."""
        if self.gains.b0 is None:
            raise ControlError("this PID's gains name no design b0 to schedule against")
        if not (math.isfinite(b0) and b0 != 0.0):
            raise ControlError(f"PID b0 must be a finite non-zero input gain, got {b0!r}")
        self.gain_scale = self.gains.b0 / b0

    @classmethod
    def for_axis(cls, axis: str, plant: AxisPlant | None = None, **overrides: Any) -> "PID":
        """A PID for ``axis`` (yaw, depth, roll, pitch) designed on the ADRCs' model: on
        y'' = b0 u the closed loop's three poles at -wc (:data:`PID_BANDWIDTH`), i.e. kp = 3 wc^2 / b0,
        ki = wc^3 / b0, kd = 3 wc / b0, with a 10 Hz derivative filter and imax = 0.5 effort;
        the reference is shaped with :data:`~companion.control.plant.REFERENCE_LIMITS` as for
        the ADRCs. b0 from ``plant`` (default: the BlueROV2 Heavy); ``overrides`` replace fields.
        """
        check_axis(axis, AXES)
        b0 = (plant or default_plant(axis)).b0
        wc = PID_BANDWIDTH[axis]
        rate, accel = REFERENCE_LIMITS[axis]
        g: dict[str, Any] = dict(kp=3.0 * wc * wc / b0, ki=wc ** 3 / b0, kd=3.0 * wc / b0, imax=0.5, filt_d_hz=10.0, b0=b0,
                 rate_limit=rate, accel_limit=accel, ref_bandwidth=REFERENCE_BANDWIDTH[axis], angle=axis != "depth")
        g.update(overrides)
        return cls(PidGains(**g))

    @classmethod
    def ardusub(cls, axis: str, plant: AxisPlant | None = None, **overrides: Any) -> "PID":
        """ArduSub's default gains for ``axis`` collapsed into one loop on the measurement.

        ArduSub's cascades collapse as follows (u = effort, e = error, v = measured rate):
        attitude: u = RAT_P (ANG_P e - v) + RAT_I int(ANG_P e) + RAT_D d/dt(ANG_P e - v) ->
        kp = ANG_P RAT_P, kd = RAT_P + ANG_P RAT_D, ki = ANG_P RAT_I, imax = RAT_IMAX, D filter =
        the rate loop's FLTD (FLTT for yaw). depth: throttle = ACCZ_P VELZ_P (POSZ_P e - v) / 1000
        (cm), effort = 2 throttle -> kp = 2.4 /m, kd = 0.8 /(m/s), ki = 0.48 /(m s),
        imax = 2 ACCZ_IMAX / 1000 = 0.2. The gains were tuned on real BlueROV2s (which have yaw
        damping the emulator's preset lacks); ``plant`` scales kp, ki, kd by the default BlueROV2
        Heavy's b0 over this vehicle's. The reference is shaped as in :meth:`for_axis`.
        """
        check_axis(axis, AXES)
        rate, accel = REFERENCE_LIMITS[axis]
        g: dict[str, Any] = dict(ARDUSUB_EQUIVALENT[axis], rate_limit=rate, accel_limit=accel, ref_bandwidth=REFERENCE_BANDWIDTH[axis])
        if plant is not None:
            scale = default_plant(axis).b0 / plant.b0
            for k in ("kp", "ki", "kd"):
                g[k] *= scale
        g.update(overrides)
        return cls(PidGains(**g))

    # -- Controller protocol ------------------------------------------------------------------------
    @property
    def disturbance(self) -> float:
        return 0.0

    def reset(self, measurement: float, output: float = 0.0) -> None:
        """Bumpless: target = measurement, integrator = ``output`` (clamped to imax), filters primed
        on the next step (AC_PID's reset_filter)."""
        g = self.gains
        self._unwrap.reset(measurement)
        self._limiter.reset(measurement)
        self.integrator = clamp(output, -g.imax, g.imax)
        self._target = measurement
        self._error = 0.0
        self._derivative = 0.0
        self._limited = False
        self._primed = False
        self._started = True

    def update(self, reference: float, measurement: float, dt: float) -> float:
        y = self._begin(reference, measurement, dt)
        if y is None:
            return 0.0
        g = self.gains
        r = near(reference, self._limiter.value) if g.angle else reference
        target_in = self._limiter.update(r, dt)
        if not self._primed:
            self._primed = True
            self._target = target_in
            self._error = self._target - y
            self._derivative = 0.0
        else:
            last = self._error
            self._target += lowpass_alpha(g.filt_t_hz, dt) * (target_in - self._target)
            self._error += lowpass_alpha(g.filt_e_hz, dt) * ((self._target - y) - self._error)
            self._derivative += lowpass_alpha(g.filt_d_hz, dt) * ((self._error - last) / dt - self._derivative)
        k = self.gain_scale
        if g.ki > 0.0:
            e, i = self._error, self.integrator
            if not self._limited or (i > 0.0 > e) or (i < 0.0 < e):
                self.integrator = clamp(i + k * g.ki * e * dt, -g.imax, g.imax)
        else:
            self.integrator = 0.0
        raw = k * (g.kp * self._error + g.kd * self._derivative) + self.integrator + g.ff * self._target
        out = clamp(raw, -g.output_limit, g.output_limit)
        self._limited = out != raw
        self._snap = step_snapshot(reference, self._target, measurement, y, out, raw, angle=g.angle)
        return out

    def snapshot(self) -> ControlSnapshot:
        return self._snap


#: axis -> pole-placement bandwidth (rad/s) of :meth:`PID.for_axis` (docs/control.md: why).
PID_BANDWIDTH: dict[str, float] = {"yaw": 2.0, "depth": 2.0, "roll": 2.0, "pitch": 2.0}

# ArduSub 4.5 defaults (AC_AttitudeControl_Sub.h, AC_PosControl.cpp; ../shared/notes/physics-control.md
# s. 6) collapsed into one loop as in PID.for_axis.
_ANG_P = 6.0
ARDUSUB_EQUIVALENT: dict[str, dict[str, Any]] = {
    "roll": dict(kp=_ANG_P * 0.135, ki=_ANG_P * 0.090, kd=0.135 + 0.0036 * _ANG_P, imax=0.444, filt_d_hz=30.0,
                 angle=True),
    "pitch": dict(kp=_ANG_P * 0.135, ki=_ANG_P * 0.090, kd=0.135 + 0.0036 * _ANG_P, imax=0.444, filt_d_hz=30.0,
                 angle=True),
    "yaw": dict(kp=_ANG_P * 0.180, ki=_ANG_P * 0.018, kd=0.180, imax=0.222, filt_d_hz=5.0, angle=True),
    # PSC_ACCZ output is throttle (0..1, hover 0.5); AP_Motors6DOF's bidirectional throttle is
    # 2 (throttle - 0.5), hence the factor 2 into effort units.
    "depth": dict(kp=2.0 * 0.5 * 8.0 * 3.0 * 100.0 / 1000.0, ki=2.0 * 0.1 * 8.0 * 3.0 * 100.0 / 1000.0,
                  kd=2.0 * 0.5 * 8.0 * 100.0 / 1000.0, imax=2.0 * 100.0 / 1000.0, filt_d_hz=5.0),
}
