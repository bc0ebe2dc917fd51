"""Thruster deadband inverse on ArduSub's axis efforts.

A T200's ESC ignores PWM within about +-32 us of 1500 (1468..1532 us at 14 V, Blue Robotics
workbook), i.e. +-0.08 effort when one axis acts alone. A loop with integral action (PID's I, the
ADRC observer's f) then hunts around the deadband: the output creeps through it, the vehicle
jumps, the output creeps back. The inverse adds the deadband to a non-zero effort so the thrust
starts at once. The thrusters are shared: ArduSub's 6DOF mixer feeds (roll, pitch, throttle) to
the vertical and (yaw, forward, lateral) to the horizontal thrusters, so an axis is compensated
only by the part of the deadband the other efforts of its group have not already crossed. Near
zero the added offset ramps in over ``ramp`` (effort) so sensor noise does not chatter across it.
"""

from __future__ import annotations

GROUPS = (("roll", "pitch", "throttle"), ("yaw", "forward", "lateral"))
#: T200 deadband as an effort (32 us / 400 us at 14 V).
T200_DEADBAND_EFFORT = 0.08


def deadband_inverse(efforts: dict[str, float], deadband: float = T200_DEADBAND_EFFORT,
                     ramp: float = 0.02, inputs: tuple[str, ...] = ("yaw", "forward", "lateral")) -> dict[str, float]:
    """Efforts (ArduSub input name -> -1..1) with the deadband added where the thrusters need it."""
    if deadband <= 0.0:
        return dict(efforts)
    out = dict(efforts)
    for group in GROUPS:
        mags = None  # |effort| per member, once the group has a driven input to compensate
        for i, name in enumerate(group):
            if name not in inputs:
                continue
            e = efforts.get(name)
            if e is None or e == 0.0:
                continue
            if mags is None:
                mags = [abs(efforts.get(n) or 0.0) for n in group]
            other = 0.0  # the other members' sum, added in group order (as sum() would)
            for j, m in enumerate(mags):
                if j != i:
                    other += m
            share = max(0.0, 1.0 - other / deadband)
            mag = abs(e)
            add = deadband * share * min(1.0, mag / ramp)
            out[name] = min(1.0, mag + add) * (1.0 if e > 0 else -1.0)
    return out
