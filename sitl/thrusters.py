"""ArduSub AP_Motors6DOF mixing, the T200-class thruster model and the allocation matrix.

Mixing follows ``AP_Motors6DOF::output_armed_stabilizing_vectored[_6dof]``: per-motor factors for
(roll, pitch, yaw, throttle, forward, lateral), inputs in -1..1, output PWM = 1500 + 400 * out
clipped to 1100..1900. ArduSub conventions: throttle +1 ascends, forward +1 goes ahead, lateral +1
goes right, yaw +1 turns clockwise seen from above (positive NED yaw rate), roll +1 puts the right
side down, pitch +1 lifts the nose.

Thruster model (Blue Robotics T200 workbook, September 2019, fits in ``../shared/notes``): deadband,
forward/reverse asymmetric thrust curves T = a x + b x^2 (x = microseconds beyond the deadband
edge) scaled to the workbook's maximum thrust at the supply voltage, electrical power
P = k |T|^1.5, and a first-order lag (time constant 0.076 s, von Benzon et al. 2022's identified T200 pole)
applied by the simulation.

Sign convention: a thruster's scalar thrust is positive along its ``direction`` unit vector (body
frame) when its PWM is above 1500 (the direction includes the ESC direction, so the factor
tables apply unchanged). Its ``propeller_sign`` says whether that is the propeller's efficient
(forward-curve, +1) or weak (reverse-curve, -1) direction: counter-rotating propellers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.battery import interp
from sitl.errors import SimulationError

PWM_MIN_US = 1100.0
PWM_MAX_US = 1900.0
PWM_NEUTRAL_US = 1500.0

#: AP_Motors6DOF factors per motor: (roll, pitch, yaw, throttle, forward, lateral).
FACTORS: dict[str, np.ndarray] = {
    "vectored": np.array([
        (0, 0, 1, 0, -1, 1),
        (0, 0, -1, 0, -1, -1),
        (0, 0, -1, 0, 1, 1),
        (0, 0, 1, 0, 1, -1),
        (1, 0, 0, -1, 0, 0),
        (-1, 0, 0, -1, 0, 0),
    ], dtype=float),
    "vectored_6dof": np.array([
        (0, 0, 1, 0, -1, 1),
        (0, 0, -1, 0, -1, -1),
        (0, 0, -1, 0, 1, 1),
        (0, 0, 1, 0, 1, -1),
        (1, -1, 0, -1, 0, 0),
        (-1, -1, 0, -1, 0, 0),
        (1, 1, 0, -1, 0, 0),
        (-1, 1, 0, -1, 0, 0),
    ], dtype=float),
}
#: AP_Motors6DOF ``forward_coupling_direction`` for the 6-thruster vectored frame.
_FORWARD_COUPLING_DIRECTION = np.array([-1, -1, 1, 1, 0, 0], dtype=float)

# T200 workbook table rows (V): max forward / reverse thrust (N), deadband edges (us), power k (W/N^1.5).
T200_VOLTAGES_V = (10.0, 12.0, 14.0, 16.0, 20.0)
T200_FWD_MAX_N = (28.7, 36.4, 44.4, 51.4, 65.9)
T200_REV_MAX_N = (22.6, 28.6, 34.5, 39.9, 49.4)
T200_DEADBAND_LOW_US = (1460.0, 1464.0, 1468.0, 1472.0, 1476.0)
T200_DEADBAND_HIGH_US = (1540.0, 1536.0, 1532.0, 1528.0, 1528.0)
T200_K_FWD = (0.87, 0.91, 0.94, 1.00, 1.16)
T200_K_REV = (1.24, 1.32, 1.37, 1.45, 1.78)
# Curve shape T = a x + b x^2 fitted at 12 V and 16 V; only the ratio c = b x_max / a is used
# (the scale comes from the max-thrust column), interpolated in voltage between the two fits.
_SHAPE_V = (12.0, 16.0)
_SHAPE_C_FWD = (1.33e-4 * (1900 - 1536) / 0.0550, 1.96e-4 * (1900 - 1528) / 0.0706)
_SHAPE_C_REV = (0.98e-4 * (1464 - 1100) / 0.0453, 1.46e-4 * (1472 - 1100) / 0.0573)


@dataclass(frozen=True)
class T200Curve:
    """T200 coefficients at one supply voltage (see :func:`t200_curve`)."""

    voltage_v: float
    deadband_low_us: float
    deadband_high_us: float
    fwd_max_n: float
    rev_max_n: float
    c_fwd: float
    c_rev: float
    k_fwd: float
    k_rev: float


def t200_curve(voltage_v: float) -> T200Curve:
    """Interpolate the workbook rows at ``voltage_v`` (clamped to the measured 10..20 V)."""
    v = min(max(float(voltage_v), T200_VOLTAGES_V[0]), T200_VOLTAGES_V[-1])
    vs = T200_VOLTAGES_V

    # numpy.interp's arithmetic on one float (sitl.battery.interp): the simulation re-evaluates
    # the curve whenever the pack voltage moved 20 mV, a few times a second under load.
    def at(col) -> float:
        return interp(v, vs, col)

    return T200Curve(
        voltage_v=v,
        deadband_low_us=at(T200_DEADBAND_LOW_US), deadband_high_us=at(T200_DEADBAND_HIGH_US),
        fwd_max_n=at(T200_FWD_MAX_N), rev_max_n=at(T200_REV_MAX_N),
        c_fwd=interp(v, _SHAPE_V, _SHAPE_C_FWD), c_rev=interp(v, _SHAPE_V, _SHAPE_C_REV),
        k_fwd=at(T200_K_FWD), k_rev=at(T200_K_REV),
    )


def motor_pwm(pwm_us, propeller_signs=None):
    """PWM as the T200 curve sees it: mirrored about 1500 us for reversed-handedness propellers
    (``propeller_signs`` -1), whose efficient direction is then below 1500 us."""
    p = np.asarray(pwm_us, dtype=float)
    if propeller_signs is None:
        return p
    signs = np.asarray(propeller_signs, dtype=float)
    return np.where(signs < 0, 2.0 * PWM_NEUTRAL_US - p, p)


def pwm_to_thrust(pwm_us, voltage_v: float, propeller_signs=None):
    """Steady-state T200 thrust (N) along each thruster's direction for PWM (us) at ``voltage_v``.

    Positive above 1500 us. A normal propeller (sign +1, the default) uses the strong forward
    curve above 1500 us; a reversed-handedness one (sign -1, spun the other way so it still
    pushes along its direction above 1500 us) uses the weak reverse curve there. PWM is clipped
    to 1100..1900; inside the deadband the thrust is 0. Accepts scalars or arrays.
    """
    c = t200_curve(voltage_v)
    p = np.clip(motor_pwm(pwm_us, propeller_signs), PWM_MIN_US, PWM_MAX_US)
    xf = np.maximum(p - c.deadband_high_us, 0.0) / (PWM_MAX_US - c.deadband_high_us)
    xr = np.maximum(c.deadband_low_us - p, 0.0) / (c.deadband_low_us - PWM_MIN_US)
    thrust = (c.fwd_max_n * (xf + c.c_fwd * xf * xf) / (1.0 + c.c_fwd)
              - c.rev_max_n * (xr + c.c_rev * xr * xr) / (1.0 + c.c_rev))
    if propeller_signs is not None:
        thrust = thrust * np.asarray(propeller_signs, dtype=float)
    return float(thrust) if thrust.ndim == 0 else thrust


def pwm_list_to_thrust(pwm_us, curve: T200Curve) -> list[float]:
    """T200 thrust of normal propellers (:func:`pwm_to_thrust` without signs) for a short sequence
    with a precomputed curve, in plain floats (the simulation's per-step path; a few times faster
    than numpy for 8 thrusters). Mirror the PWM with :func:`motor_pwm` for reversed propellers."""
    lo, hi = curve.deadband_low_us, curve.deadband_high_us
    span_f, span_r = PWM_MAX_US - hi, lo - PWM_MIN_US
    fmax, rmax = curve.fwd_max_n / (1.0 + curve.c_fwd), curve.rev_max_n / (1.0 + curve.c_rev)
    cf, cr = curve.c_fwd, curve.c_rev
    out = []
    for p in pwm_us:
        p = PWM_MIN_US if p < PWM_MIN_US else PWM_MAX_US if p > PWM_MAX_US else p
        if p > hi:
            x = (p - hi) / span_f
            out.append(fmax * (x + cf * x * x))
        elif p < lo:
            x = (lo - p) / span_r
            out.append(-rmax * (x + cr * x * x))
        else:
            out.append(0.0)
    return out


def curve_array(curve: T200Curve) -> np.ndarray:
    """``curve`` flat for the compiled loop (layout: the ``C_*`` indices of :mod:`sitl.kernel`),
    the constants :func:`pwm_list_to_thrust` derives."""
    lo, hi = curve.deadband_low_us, curve.deadband_high_us
    return np.array([lo, hi, PWM_MAX_US - hi, lo - PWM_MIN_US, curve.fwd_max_n / (1.0 + curve.c_fwd),
                     curve.rev_max_n / (1.0 + curve.c_rev), curve.c_fwd, curve.c_rev])


def thrust_to_power(thrust_n, voltage_v: float, propeller_signs=None):
    """Electrical power (W) of a T200 producing ``thrust_n`` (N along its direction):
    P = k(V) |T|^1.5 with k from the forward fit when the propeller turns in its efficient
    direction (thrust sign times propeller sign >= 0), else the reverse fit. Scalars or arrays."""
    c = t200_curve(voltage_v)
    t = np.asarray(thrust_n, dtype=float)
    if propeller_signs is not None:
        t = t * np.asarray(propeller_signs, dtype=float)
    power = np.where(t >= 0.0, c.k_fwd, c.k_rev) * np.abs(t) ** 1.5
    return float(power) if power.ndim == 0 else power


def lag_factor(dt_s: float, time_constant_s: float) -> float:
    """Exact discrete first-order lag gain: T <- T + alpha (T_target - T), alpha = 1 - exp(-dt/tau)."""
    if time_constant_s <= 0:
        return 1.0
    return 1.0 - math.exp(-dt_s / time_constant_s)


def allocation_matrix(positions_m, directions) -> np.ndarray:
    """Allocation matrix B (6 x n) so that the body wrench tau = B @ thrust.

    ``positions_m``: (n, 3) thruster positions relative to the body origin (m, body x fwd, y right,
    z down); ``directions``: (n, 3) unit force directions for positive thrust. Rows: X, Y, Z (N),
    K, M, N (N m) = r x F.
    """
    r = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    if r.shape != d.shape:
        raise SimulationError(f"{len(r)} thruster positions but {len(d)} directions")
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return np.vstack([d.T, np.cross(r, d).T])


def mix_outputs(roll: float, pitch: float, yaw: float, throttle: float, forward: float, lateral: float,
                frame: str = "vectored_6dof", *, forward_vertical_coupling: float = 1.0) -> np.ndarray:
    """AP_Motors6DOF normalised motor outputs (-1..1 per motor) for inputs in -1..1."""
    try:
        f = FACTORS[frame]
    except KeyError:
        raise SimulationError(f"unknown frame {frame!r}; expected one of {', '.join(FACTORS)}") from None
    inputs = [min(max(float(x), -1.0), 1.0) for x in (roll, pitch, yaw, throttle, forward, lateral)]
    roll, pitch, yaw, throttle, forward, lateral = inputs
    if frame == "vectored_6dof":
        # Vertical (roll/pitch/throttle) and horizontal (yaw/forward/lateral) groups are each
        # normalised by their largest |output| when it exceeds 1, then summed and clipped.
        rpt = f[:, 0] * roll + f[:, 1] * pitch + f[:, 3] * throttle
        yfl = f[:, 2] * yaw + f[:, 4] * forward + f[:, 5] * lateral
        out = rpt / max(1.0, float(np.abs(rpt).max())) + yfl / max(1.0, float(np.abs(yfl).max()))
    else:
        rpy = f[:, 0] * roll + f[:, 1] * pitch + f[:, 2] * yaw
        # ArduSub limits the "rear" vectored thruster (by travel direction) as throttle rises,
        # to decouple forward and vertical motion (MOT_FV_CPLNG_K).
        limit = max(0.0, 1.0 - forward_vertical_coupling * abs(throttle))
        fwd = np.full(len(f), forward)
        if forward != 0.0:
            rear = (_FORWARD_COUPLING_DIRECTION != 0) & ((forward < 0) == (_FORWARD_COUPLING_DIRECTION < 0))
            fwd[rear] = min(max(forward, -limit), limit)
        out = rpy + f[:, 3] * throttle + f[:, 4] * fwd + f[:, 5] * lateral
    return np.clip(out, -1.0, 1.0)


def mix(roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0, throttle: float = 0.0,
        forward: float = 0.0, lateral: float = 0.0, frame: str = "vectored_6dof") -> np.ndarray:
    """Motor PWM (us, float array of n motors) for ArduSub inputs in -1..1 (see module docstring)."""
    out = mix_outputs(roll, pitch, yaw, throttle, forward, lateral, frame)
    return np.clip(PWM_NEUTRAL_US + 400.0 * out, PWM_MIN_US, PWM_MAX_US)
