"""Sensor models: depth/pressure (Bar30 class), attitude and gyro (ICM-20602 class), position and
velocity (DVL/USBL-ish). White Gaussian noise from an injected generator, plus a constant depth offset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sitl.environment import SURFACE_PRESSURE_PA
from sitl.geodesy import wrap_pi


@dataclass(frozen=True, kw_only=True)
class SensorParams:
    """Noise standard deviations (SI units) and the depth sensor's constant offset (m)."""

    depth_noise_m: float = 0.003
    depth_offset_m: float = 0.01
    attitude_noise_rad: float = 1e-3
    gyro_noise_rad_s: float = 7e-4
    position_noise_m: float = 0.02
    velocity_noise_m_s: float = 0.005
    temperature_noise_c: float = 0.01


@dataclass(slots=True)
class Measurement:
    """One noisy sample. Depth positive down (m); pressure absolute (Pa); angles ZYX Euler (rad,
    yaw wrapped to -pi..pi); gyro body rates (rad/s); position local NED (m); velocity NED (m/s).
    The field order is :func:`sample_values`'s."""

    depth_m: float
    pressure_pa: float
    temperature_c: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    gyro_p_rad_s: float
    gyro_q_rad_s: float
    gyro_r_rad_s: float
    north_m: float
    east_m: float
    down_m: float
    velocity_north_m_s: float
    velocity_east_m_s: float
    velocity_down_m_s: float


class TruthState(Protocol):
    """What :func:`measure` reads: ground-truth pose and velocities."""

    eta: np.ndarray
    nu: np.ndarray
    velocity_ned: np.ndarray


def measure(sim_state: TruthState, rng: np.random.Generator, params: SensorParams, *,
            water_density_kg_m3: float = 1025.0, gravity_m_s2: float = 9.81,
            water_temperature_c: float = 15.0) -> Measurement:
    """Sample every sensor once from the true state (one draw of 14 normals from ``rng``)."""
    return Measurement(*sample_values(rng.standard_normal(14).tolist(), _floats(sim_state.eta), _floats(sim_state.nu),
                                      _floats(sim_state.velocity_ned), params, water_density_kg_m3, gravity_m_s2,
                                      water_temperature_c))


def sample_values(n: list[float], eta: list[float], nu: list[float], vel: list[float], params: SensorParams,
                  water_density_kg_m3: float, gravity_m_s2: float, water_temperature_c: float) -> tuple[float, ...]:
    """:func:`measure` on the true eta, nu and NED velocity (Python floats) given its 14 standard
    normals ``n`` (drawn in that order), as a tuple in :class:`Measurement`'s field order: the
    reference that the emulator's compiled sample (:func:`sitl.kernel.sense`) follows operation for operation."""
    depth = eta[2] + params.depth_offset_m + params.depth_noise_m * n[0]
    pa, pos, vs = params.attitude_noise_rad, params.position_noise_m, params.velocity_noise_m_s
    gy = params.gyro_noise_rad_s
    return (
        depth,
        SURFACE_PRESSURE_PA + water_density_kg_m3 * gravity_m_s2 * max(depth, 0.0),
        water_temperature_c + params.temperature_noise_c * n[1],
        eta[3] + pa * n[2],
        eta[4] + pa * n[3],
        wrap_pi(eta[5] + pa * n[4]),
        nu[3] + gy * n[5],
        nu[4] + gy * n[6],
        nu[5] + gy * n[7],
        eta[0] + pos * n[8],
        eta[1] + pos * n[9],
        eta[2] + pos * n[10],
        vel[0] + vs * n[11],
        vel[1] + vs * n[12],
        vel[2] + vs * n[13],
    )


def _floats(values) -> list[float]:
    return values.tolist() if isinstance(values, np.ndarray) else [float(x) for x in values]
