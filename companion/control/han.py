"""Han's nonlinear ADRC building blocks (Han, IEEE TIE 56(3), 2009), as small pure functions.

* :func:`fhan`: the discrete time-optimal synthesis function; ``fhan(x1, x2, r, h)`` is the
  acceleration (bounded by r) that brings x1 to 0 fastest given x1' = x2 on the grid step h.
* :func:`fal`: the power law ``|e|^alpha sgn(e)`` made linear (slope delta^(alpha - 1)) inside
  ``|e| <= delta`` so it has a finite gain at 0.
* :func:`td_step`: the tracking differentiator v1 -> r, v2 -> r' with acceleration <= r0.
* :func:`nleso_step`: the third-order ESO with fal on the output error.
* :func:`nlsef_fal`, :func:`nlsef_fhan`: the nonlinear state error feedback laws.
"""

from __future__ import annotations

import math


def sign(x: float) -> float:
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0


def fsg(x: float, d: float) -> float:
    """(sgn(x + d) - sgn(x - d)) / 2: 1 inside |x| < d, 0 outside."""
    return 0.5 * (sign(x + d) - sign(x - d))


def fhan(x1: float, x2: float, r: float, h: float) -> float:
    """Han's fhan(x1, x2, r, h) (2009, eq. 18): r = acceleration bound, h = filter/step factor (s)."""
    d = r * h * h
    a0 = h * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + sign(y) * (a1 - d) * 0.5
    s_y = fsg(y, d)
    a = (a0 + y - a2) * s_y + a2
    s_a = fsg(a, d)
    return -r * (a / d) * s_a - r * sign(a) * (1.0 - s_a)


def fal(e: float, alpha: float, delta: float) -> float:
    """e / delta^(1 - alpha) for |e| <= delta, else |e|^alpha sgn(e)."""
    if abs(e) <= delta:
        return float(e / delta ** (1.0 - alpha))
    return float(math.copysign(abs(e) ** alpha, e))


def td_step(v1: float, v2: float, r: float, r0: float, h0: float, h: float,
            rate_limit: float | None = None) -> tuple[float, float]:
    """Tracking differentiator step: v1 += h v2, v2 += h fhan(v1 - r, v2, r0, h0); |v2| <= rate_limit."""
    v1n = v1 + h * v2
    v2n = v2 + h * fhan(v1 - r, v2, r0, h0)
    if rate_limit is not None:
        v2n = max(-rate_limit, min(rate_limit, v2n))
    return v1n, v2n


def nleso_step(z: tuple[float, float, float], y: float, u: float, b0: float, h: float,
               betas: tuple[float, float, float], delta: float) -> tuple[float, float, float]:
    """Euler step of Han's ESO: e = z1 - y; z1' = z2 - b1 e; z2' = z3 - b2 fal(e, 1/2, d) + b0 u;
    z3' = -b3 fal(e, 1/4, d)."""
    z1, z2, z3 = z
    b1, b2, b3 = betas
    e = z1 - y
    return (z1 + h * (z2 - b1 * e), z2 + h * (z3 - b2 * fal(e, 0.5, delta) + b0 * u),
            z3 - h * b3 * fal(e, 0.25, delta))


def nlsef_fal(e1: float, e2: float, k1: float, k2: float, alpha1: float, alpha2: float, delta1: float,
              delta2: float) -> float:
    """u0 = k1 fal(e1, alpha1, delta1) + k2 fal(e2, alpha2, delta2), 0 < alpha1 < 1 < alpha2."""
    return k1 * fal(e1, alpha1, delta1) + k2 * fal(e2, alpha2, delta2)


def nlsef_fhan(e1: float, e2: float, r: float, c: float, h1: float) -> float:
    """u0 = -fhan(e1, c e2, r, h1): e = reference - estimate; r bounds |u0| (units / s^2)."""
    return -fhan(e1, c * e2, r, h1)
