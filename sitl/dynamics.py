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
compiled with precomputed matrices (:mod:`sitl.kernel`, the simulation's inner loop); a test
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


def model_array(params: VehicleParams) -> np.ndarray:
    """The model's constants flat for the compiled loop (layout: the ``P_*`` indices of
    :mod:`sitl.kernel`): M and M^-1 row-major, damping, weight, buoyancy, centres, height."""
    m = params.mass_matrix()
    return np.concatenate([m.ravel(), np.linalg.inv(m).ravel(), params.linear_damping, params.quadratic_damping,
                           [params.weight_n, params.buoyancy_n], params.cog_m, params.cob_m,
                           [params.height_m]]).astype(float)


class FastModel:
    """The same equations as :func:`derivative`, compiled (:func:`sitl.kernel.accel`) on
    precomputed matrices: nu_dot from the quantities the integrator already has (it also needs R
    for the current and the NED velocity)."""

    def __init__(self, params: VehicleParams) -> None:
        self.params = model_array(params)
        self._out = np.empty(6)

    def accel(self, down: float, cf: float, sf: float, ct: float, st: float,
              ur: float, vr: float, wr: float, p: float, q: float, r: float,
              tau) -> tuple[float, float, float, float, float, float]:
        """nu_dot for depth ``down``, roll/pitch cosines/sines, water-relative velocity, wrench tau."""
        from sitl.kernel import accel

        accel(self.params, down, cf, sf, ct, st, ur, vr, wr, p, q, r, np.asarray(tau, dtype=float), self._out)
        return tuple(self._out.tolist())
