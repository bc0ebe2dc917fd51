"""The autopilot's motor output stage: AP_Motors6DOF mixing, compiled (numba) for speed.

The reference implementation is :func:`sitl.thrusters.mix` (numpy); this module runs the same
factor table (``sitl.thrusters.FACTORS``) for the ``vectored_6dof`` frame in one compiled call,
because the mixer runs every control step (a test checks both agree; numpy costs ~1 us per small
array operation, a Python-float loop over 8 motors ~5 us). Other frames use the reference.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from sitl.kernel import njit
from sitl.thrusters import FACTORS, PWM_MAX_US, PWM_MIN_US, PWM_NEUTRAL_US, mix


# Explicit signature: an int or bool input is converted at the call (no float() per input every
# step, no new compilation mid-flight).
@njit("void(float64[:, ::1], float64, float64, float64, float64, float64, float64, float64[::1])", cache=True)
def _mix_6dof(factors, roll, pitch, yaw, throttle, forward, lateral, out):  # pragma: no cover - compiled
    """PWM per motor into ``out[:n]`` (``out`` has 2 n entries; the upper half is scratch)."""
    n = factors.shape[0]
    r = -1.0 if roll < -1.0 else 1.0 if roll > 1.0 else roll
    p = -1.0 if pitch < -1.0 else 1.0 if pitch > 1.0 else pitch
    y = -1.0 if yaw < -1.0 else 1.0 if yaw > 1.0 else yaw
    t = -1.0 if throttle < -1.0 else 1.0 if throttle > 1.0 else throttle
    f = -1.0 if forward < -1.0 else 1.0 if forward > 1.0 else forward
    lat = -1.0 if lateral < -1.0 else 1.0 if lateral > 1.0 else lateral
    # Vertical (roll/pitch/throttle) and horizontal (yaw/forward/lateral) groups are each
    # scaled down by their largest |output| above 1, then summed and clipped (AP_Motors6DOF).
    s1 = 1.0
    s2 = 1.0
    for k in range(n):
        a = factors[k, 0] * r + factors[k, 1] * p + factors[k, 3] * t
        b = factors[k, 2] * y + factors[k, 4] * f + factors[k, 5] * lat
        out[k] = a
        out[n + k] = b
        if abs(a) > s1:
            s1 = abs(a)
        if abs(b) > s2:
            s2 = abs(b)
    for k in range(n):
        o = out[k] / s1 + out[n + k] / s2
        o = -1.0 if o < -1.0 else 1.0 if o > 1.0 else o
        pwm = PWM_NEUTRAL_US + 400.0 * o
        out[k] = PWM_MIN_US if pwm < PWM_MIN_US else PWM_MAX_US if pwm > PWM_MAX_US else pwm


def make_mixer(frame: str) -> Callable[..., list[float]]:
    """``mixer(roll, pitch, yaw, throttle, forward, lateral) -> PWM list (us)``, inputs -1..1."""
    if frame != "vectored_6dof":
        return lambda *a: [float(v) for v in mix(*a, frame=frame)]
    factors = np.ascontiguousarray(FACTORS[frame], dtype=float)
    n = len(factors)
    out = np.empty(2 * n)
    pwm = out[:n]  # the result's view, made once

    def mixer(roll: float, pitch: float, yaw: float, throttle: float, forward: float, lateral: float) -> list[float]:
        _mix_6dof(factors, roll, pitch, yaw, throttle, forward, lateral, out)
        return pwm.tolist()

    mixer(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # load or compile the kernel now, not in the first control period
    return mixer
