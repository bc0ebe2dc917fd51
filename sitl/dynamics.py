"""Pure 6-DOF vehicle model in Fossen's form:

    M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r + g(eta) = f tau,     eta_dot = J(eta) nu

* ``eta`` = (north, east, down, roll, pitch, yaw): NED position (m) and ZYX Euler angles (rad).
* ``nu`` = (u, v, w, p, q, r): body-frame linear (m/s) and angular (rad/s) velocity.
* ``nu_r = nu - (R^T v_current, 0)``: velocity relative to the water (current given in NED, m/s).
* ``M = M_RB + M_A``; ``C`` is the rigid-body plus added-mass Coriolis/centripetal matrix in
  Fossen's (2011, eq. 3.46) form for a symmetric M, evaluated at ``nu_r`` (the usual simplified
  current model: the water's own acceleration is neglected); ``D = diag(d_lin + d_quad |nu_r|)``.
* ``g(eta)`` (Fossen eq. 4.6) uses W and f B, where ``f`` is the submerged fraction: 0 with the
  hull fully above the surface, 1 fully below, linear over the hull height around depth 0. The
  thruster wrench ``tau`` is also scaled by ``f`` (thrusters in air push nothing), so a positively
  buoyant vehicle floats at the surface and cannot fly out of it.

:func:`derivative` is the plain numpy reference. :class:`FastModel` evaluates the same equations
on Python floats with precomputed matrices (several times faster for 6-vectors than numpy); a test
checks both agree. Euler angles are singular at pitch +-90 degrees, which this vehicle never reaches.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.vehicle import VehicleParams, skew


def rotation_body_to_ned(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R (3 x 3) with v_ned = R @ v_body, ZYX Euler angles in radians."""
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    cp, sp = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
        [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
        [-st, ct * sf, ct * cf],
    ])


def euler_rate_matrix(roll: float, pitch: float) -> np.ndarray:
    """T (3 x 3) with (roll, pitch, yaw)_dot = T @ (p, q, r)."""
    cf, sf = math.cos(roll), math.sin(roll)
    ct, tt = math.cos(pitch), math.tan(pitch)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def submerged_fraction(down_m: float, height_m: float) -> float:
    """Fraction of the hull below the surface: 0 at down <= -h/2, 1 at down >= +h/2."""
    f = down_m / height_m + 0.5
    return 0.0 if f < 0.0 else 1.0 if f > 1.0 else f


def coriolis(mass_matrix: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) for a symmetric 6 x 6 mass matrix (Fossen 2011, eq. 3.46)."""
    a = mass_matrix[:3] @ nu
    b = mass_matrix[3:] @ nu
    sa, sb = skew(a), skew(b)
    return np.block([[np.zeros((3, 3)), -sa], [-sa, -sb]])


def restoring(eta: np.ndarray, weight_n: float, buoyancy_n: float, cog_m, cob_m) -> np.ndarray:
    """g(eta): gravity and buoyancy wrench in the body frame (Fossen 2011, eq. 4.6)."""
    roll, pitch = eta[3], eta[4]
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    w, b = weight_n, buoyancy_n
    xg, yg, zg = cog_m
    xb, yb, zb = cob_m
    return np.array([
        (w - b) * st,
        -(w - b) * ct * sf,
        -(w - b) * ct * cf,
        -(yg * w - yb * b) * ct * cf + (zg * w - zb * b) * ct * sf,
        (zg * w - zb * b) * st + (xg * w - xb * b) * ct * cf,
        -(xg * w - xb * b) * ct * sf - (yg * w - yb * b) * st,
    ])


def derivative(eta, nu, tau, current_ned, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """(eta_dot, nu_dot) of the model in the module docstring.

    ``tau``: thruster wrench (X, Y, Z in N; K, M, N in N m, body frame) when fully submerged;
    ``current_ned``: water velocity (m/s, NED).
    """
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    r = rotation_body_to_ned(eta[3], eta[4], eta[5])
    nu_r = nu.copy()
    nu_r[:3] -= r.T @ np.asarray(current_ned, dtype=float)
    m = params.mass_matrix()
    damping = np.asarray(params.linear_damping) + np.asarray(params.quadratic_damping) * np.abs(nu_r)
    f = submerged_fraction(eta[2], params.height_m)
    g = restoring(eta, params.weight_n, f * params.buoyancy_n, params.cog_m, params.cob_m)
    rhs = f * np.asarray(tau, dtype=float) - coriolis(m, nu_r) @ nu_r - damping * nu_r - g
    nu_dot = np.linalg.solve(m, rhs)
    eta_dot = np.concatenate([r @ nu[:3], euler_rate_matrix(eta[3], eta[4]) @ nu[3:]])
    return eta_dot, nu_dot


def seabed_limit(seabed_depth_m: float, height_m: float) -> float:
    """Deepest allowed centre depth (m): the hull bottom rests on the seabed."""
    return seabed_depth_m - 0.5 * height_m


class FastModel:
    """The same equations as :func:`derivative` on Python floats, matrices precomputed once.

    ``accel`` returns nu_dot as a 6-tuple; the kinematics are done by the integrator (which also
    needs R for the current and the NED velocity).
    """

    def __init__(self, params: VehicleParams) -> None:
        m = params.mass_matrix()
        self.m_rows = tuple(tuple(float(x) for x in row) for row in m)
        self.minv = tuple(float(x) for x in np.linalg.inv(m).ravel())
        self.d_lin = tuple(float(x) for x in params.linear_damping)
        self.d_quad = tuple(float(x) for x in params.quadratic_damping)
        self.weight = float(params.weight_n)
        self.buoyancy = float(params.buoyancy_n)
        self.cog = tuple(float(x) for x in params.cog_m)
        self.cob = tuple(float(x) for x in params.cob_m)
        self.height = float(params.height_m)

    def accel(self, down: float, cf: float, sf: float, ct: float, st: float,
              ur: float, vr: float, wr: float, p: float, q: float, r: float,
              tau: tuple) -> tuple[float, float, float, float, float, float]:
        """nu_dot for depth ``down``, roll/pitch cosines/sines, water-relative velocity, wrench tau."""
        (m00, m01, m02, m03, m04, m05), (m10, m11, m12, m13, m14, m15), (m20, m21, m22, m23, m24, m25), \
            (m30, m31, m32, m33, m34, m35), (m40, m41, m42, m43, m44, m45), (m50, m51, m52, m53, m54, m55) = self.m_rows
        # a = M11 nu1 + M12 nu2, b = M21 nu1 + M22 nu2; C nu = [nu2 x a ; nu1 x a + nu2 x b]
        a0 = m00 * ur + m01 * vr + m02 * wr + m03 * p + m04 * q + m05 * r
        a1 = m10 * ur + m11 * vr + m12 * wr + m13 * p + m14 * q + m15 * r
        a2 = m20 * ur + m21 * vr + m22 * wr + m23 * p + m24 * q + m25 * r
        b0 = m30 * ur + m31 * vr + m32 * wr + m33 * p + m34 * q + m35 * r
        b1 = m40 * ur + m41 * vr + m42 * wr + m43 * p + m44 * q + m45 * r
        b2 = m50 * ur + m51 * vr + m52 * wr + m53 * p + m54 * q + m55 * r
        c0 = q * a2 - r * a1
        c1 = r * a0 - p * a2
        c2 = p * a1 - q * a0
        c3 = vr * a2 - wr * a1 + q * b2 - r * b1
        c4 = wr * a0 - ur * a2 + r * b0 - p * b2
        c5 = ur * a1 - vr * a0 + p * b1 - q * b0
        dl0, dl1, dl2, dl3, dl4, dl5 = self.d_lin
        dq0, dq1, dq2, dq3, dq4, dq5 = self.d_quad
        f = down / self.height + 0.5
        f = 0.0 if f < 0.0 else 1.0 if f > 1.0 else f
        w = self.weight
        b = f * self.buoyancy
        xg, yg, zg = self.cog
        xb, yb, zb = self.cob
        wb = w - b
        ym = yg * w - yb * b
        zm = zg * w - zb * b
        xm = xg * w - xb * b
        g0 = wb * st
        g1 = -wb * ct * sf
        g2 = -wb * ct * cf
        g3 = -ym * ct * cf + zm * ct * sf
        g4 = zm * st + xm * ct * cf
        g5 = -xm * ct * sf - ym * st
        t0, t1, t2, t3, t4, t5 = tau
        f0 = f * t0 - c0 - (dl0 + dq0 * abs(ur)) * ur - g0
        f1 = f * t1 - c1 - (dl1 + dq1 * abs(vr)) * vr - g1
        f2 = f * t2 - c2 - (dl2 + dq2 * abs(wr)) * wr - g2
        f3 = f * t3 - c3 - (dl3 + dq3 * abs(p)) * p - g3
        f4 = f * t4 - c4 - (dl4 + dq4 * abs(q)) * q - g4
        f5 = f * t5 - c5 - (dl5 + dq5 * abs(r)) * r - g5
        i = self.minv
        return (
            i[0] * f0 + i[1] * f1 + i[2] * f2 + i[3] * f3 + i[4] * f4 + i[5] * f5,
            i[6] * f0 + i[7] * f1 + i[8] * f2 + i[9] * f3 + i[10] * f4 + i[11] * f5,
            i[12] * f0 + i[13] * f1 + i[14] * f2 + i[15] * f3 + i[16] * f4 + i[17] * f5,
            i[18] * f0 + i[19] * f1 + i[20] * f2 + i[21] * f3 + i[22] * f4 + i[23] * f5,
            i[24] * f0 + i[25] * f1 + i[26] * f2 + i[27] * f3 + i[28] * f4 + i[29] * f5,
            i[30] * f0 + i[31] * f1 + i[32] * f2 + i[33] * f3 + i[34] * f4 + i[35] * f5,
        )
