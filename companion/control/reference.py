"""Reference shaping shared by the controllers: a slew-rate limiter and angle unwrapping.

Angles: the controllers work on an unwrapped copy of a wrapped angle (rad) so that the observer
and filters never see a 2 pi jump; a new reference is taken the short way round from the current
tracked reference.
"""

from __future__ import annotations

import math

from companion.control.controller import wrap_pi


class Unwrapper:
    """Turns a wrapped angle sequence (rad, any 2 pi branch) into a continuous one."""

    __slots__ = ("value",)

    def __init__(self, start: float = 0.0) -> None:
        self.value = start

    def reset(self, angle: float) -> None:
        self.value = angle

    def update(self, angle: float) -> float:
        self.value += wrap_pi(angle - self.value)
        return self.value


def near(angle: float, anchor: float) -> float:
    """The 2 pi branch of ``angle`` (rad) closest to ``anchor``."""
    return anchor + wrap_pi(angle - anchor)


class SlewLimiter:
    """Reference shaping: the tracked reference moves towards the target with speed <= ``rate``
    and acceleration <= ``accel`` (units/s, units/s^2; None = unlimited).

    With both limits it is ArduPilot's square-root shaping: the desired speed is
    min(rate, sqrt(2 accel |error|)) towards the target (so it brakes in time and arrives without
    overshoot), reached with at most ``accel``. With only ``rate`` it is a plain slew-rate limit;
    with neither, steps pass. :attr:`value`, :attr:`rate_now` and :attr:`accel_now` are the
    tracked reference and its first two derivatives (the ADRC laws use them as feed-forward).

    With ``bandwidth`` (rad/s, and ``accel``) small errors are shaped linearly instead: a
    critically damped second-order filter with both poles at -bandwidth (r'' = bw^2 (target - r)
    - 2 bw r'), its speed and acceleration still limited, braking still by sqrt(2 accel |error|).
    Without it, the time-optimal profile's acceleration is +-accel at every step for a target
    that jitters by millimetres (a line-of-sight heading on a noisy position fix does): the
    feed-forward then chatters at the loop rate (it did: +-0.026 yaw effort, step after step).
    """

    __slots__ = ("rate", "accel", "value", "rate_now", "accel_now", "bandwidth")

    def __init__(self, rate: float | None, start: float = 0.0, accel: float | None = None,
                 bandwidth: float | None = None) -> None:
        self.rate = rate
        self.accel = accel
        self.bandwidth = bandwidth
        self.value = start
        self.rate_now = 0.0
        self.accel_now = 0.0

    def reset(self, value: float) -> None:
        self.value = value
        self.rate_now = 0.0
        self.accel_now = 0.0

    def update(self, target: float, dt: float) -> float:
        error = target - self.value
        if self.accel is None:
            step = error
            if self.rate is not None:
                limit = self.rate * dt
                step = limit if step > limit else -limit if step < -limit else step
                self.rate_now = step / dt
            else:
                self.rate_now = 0.0  # an unlimited step has no usable slope
            self.accel_now = 0.0
            self.value += step
            return self.value
        a = self.accel
        if self.bandwidth is not None:
            return self._linear(error, a, self.bandwidth, dt)
        # The speed from which braking at ``a`` in whole steps of dt stops exactly on the target:
        # n steps cover a dt^2 n (n + 1) / 2, so n = sqrt(1/4 + 2 |e| / (a dt^2)) - 1/2.
        n = math.sqrt(0.25 + 2.0 * abs(error) / (a * dt * dt)) - 0.5
        v_want = math.copysign(n * a * dt, error)
        if self.rate is not None:
            v_want = max(-self.rate, min(self.rate, v_want))
        dv = max(-a * dt, min(a * dt, v_want - self.rate_now))
        v = self.rate_now + dv
        step = v * dt
        if (error > 0.0 and step > error) or (error < 0.0 and step < error):
            # arrived: stop on the target (the braking profile left little speed to lose)
            step, v = error, 0.0
            dv = max(-a * dt, min(a * dt, -self.rate_now))
        self.accel_now = dv / dt
        self.rate_now = v
        self.value += step
        return self.value


    def _linear(self, error: float, a: float, bw: float, dt: float) -> float:
        v_want = 0.5 * bw * error
        brake = math.sqrt(2.0 * a * abs(error))
        if abs(v_want) > brake:
            v_want = math.copysign(brake, error)
        if self.rate is not None:
            v_want = max(-self.rate, min(self.rate, v_want))
        acc = max(-a, min(a, 2.0 * bw * (v_want - self.rate_now)))
        self.accel_now = acc
        self.rate_now += acc * dt
        self.value += self.rate_now * dt
        return self.value


def is_finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
