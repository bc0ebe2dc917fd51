"""The autopilot's motor output stage: AP_Motors6DOF mixing, in plain Python floats for speed.

The reference implementation is :func:`sitl.thrusters.mix` (numpy); this module runs the same
factor table (``sitl.thrusters.FACTORS``) for the ``vectored_6dof`` frame without numpy, because the
mixer runs every control step (a test checks both agree). Other frames use the reference.
"""

from __future__ import annotations

from typing import Callable

from sitl.thrusters import FACTORS, PWM_MAX_US, PWM_MIN_US, PWM_NEUTRAL_US, mix


def make_mixer(frame: str) -> Callable[..., list[float]]:
    """``mixer(roll, pitch, yaw, throttle, forward, lateral) -> PWM list (us)``, inputs -1..1."""
    if frame != "vectored_6dof":
        return lambda *a: [float(v) for v in mix(*a, frame=frame)]
    cols = [tuple(float(x) for x in col) for col in FACTORS[frame].T]
    c_roll, c_pitch, c_yaw, c_thr, c_fwd, c_lat = cols
    vertical = tuple(zip(c_roll, c_pitch, c_thr))
    horizontal = tuple(zip(c_yaw, c_fwd, c_lat))

    def mixer(roll: float, pitch: float, yaw: float, throttle: float, forward: float, lateral: float) -> list[float]:
        r, p, y, t, f, lat = [-1.0 if v < -1.0 else 1.0 if v > 1.0 else v
                              for v in map(float, (roll, pitch, yaw, throttle, forward, lateral))]
        # Vertical (roll/pitch/throttle) and horizontal (yaw/forward/lateral) groups are each
        # scaled down by their largest |output| above 1, then summed and clipped (AP_Motors6DOF).
        rpt = [fr * r + fp * p + ft * t for fr, fp, ft in vertical]
        yfl = [fy * y + ff * f + fl * lat for fy, ff, fl in horizontal]
        s1 = max(1.0, max(rpt), -min(rpt))
        s2 = max(1.0, max(yfl), -min(yfl))
        out = []
        for a, b in zip(rpt, yfl):
            o = a / s1 + b / s2
            o = -1.0 if o < -1.0 else 1.0 if o > 1.0 else o
            pwm = PWM_NEUTRAL_US + 400.0 * o
            out.append(PWM_MIN_US if pwm < PWM_MIN_US else PWM_MAX_US if pwm > PWM_MAX_US else pwm)
        return out

    return mixer
