"""The autopilot's horizontal position estimate: a steady-state Kalman filter that integrates the
measured velocity (DVL) and corrects with the absolute position fix (USBL-like), standing in for
ArduSub's EKF3, which fuses the same two sources.

Without it the controllers would see every sample of the position sensor's white noise: at the
100 Hz control rate 2 cm of noise through ``PSC_POSXY_P`` (and the velocity feed-forward) is a
thrust noise of several newtons that the mixer couples into yaw. The filter's model per axis is
``x_k = x_{k-1} + dt v_meas + w`` (process noise from the velocity noise, ``(sigma_v dt)^2``) with
measurement ``z = x + n`` (``sigma_p^2``); its gain is the model's steady-state Kalman gain, so the
estimate follows the velocity at once and the fix only pulls slowly (time constant
``dt / gain``, ~4 s for 2 cm and 5 mm/s at 100 Hz). Metres, seconds, local NED.
"""

from __future__ import annotations

import math

import numpy as np

from companion.errors import ParameterError
from sitl import kernel as K


def steady_state_gain(velocity_noise_m_s: float, position_noise_m: float, dt_s: float) -> float:
    """Steady-state Kalman gain (0..1) of the random-walk model in the module docstring."""
    if position_noise_m <= 0.0:
        return 1.0
    q = (velocity_noise_m_s * dt_s) ** 2
    r = position_noise_m ** 2
    if q <= 0.0:
        return 0.0
    p_prior = 0.5 * (q + math.sqrt(q * q + 4.0 * q * r))
    return p_prior / (p_prior + r)


class PositionFilter:
    """North/east position estimate (m) from velocity (m/s) and position fixes, time injected.

    ``velocity_noise_m_s`` / ``position_noise_m``: the sensors' 1-sigma noise the filter is tuned
    for (as EKF3's EK3_VELNE_M_NSE / EK3_POSNE_M_NSE). The first update takes the fix as is.
    The state is a small array (layout F of :mod:`sitl.kernel`) stepped by the compiled
    :func:`sitl.kernel.filter_update`, which the emulator's fused per-step estimate also calls.
    """

    def __init__(self, *, velocity_noise_m_s: float, position_noise_m: float) -> None:
        if velocity_noise_m_s < 0.0 or position_noise_m < 0.0:
            raise ParameterError("sensor noise must be >= 0")
        self.velocity_noise_m_s = float(velocity_noise_m_s)
        self.position_noise_m = float(position_noise_m)
        self._gain_dt = -math.inf  # the interval the gain is for (none yet)
        self._gain = 1.0
        self.state = np.zeros(K.F_SIZE)
        """North, east (m), primed flag: what the compiled update reads and writes."""

    @property
    def north_m(self) -> float:
        return float(self.state[K.F_NORTH])

    @property
    def east_m(self) -> float:
        return float(self.state[K.F_EAST])

    def reset(self, north_m: float, east_m: float) -> None:
        self.state[K.F_NORTH], self.state[K.F_EAST] = float(north_m), float(east_m)
        self.state[K.F_PRIMED] = 1.0

    def gain_for(self, dt_s: float) -> float:
        """The steady-state gain for an update interval ``dt_s`` (s, > 0), recomputed only when
        the interval changed by more than 1 ns (the control period's float jitter is far below)."""
        if abs(dt_s - self._gain_dt) > 1e-9:
            self._gain = steady_state_gain(self.velocity_noise_m_s, self.position_noise_m, dt_s)
            self._gain_dt = dt_s
        return self._gain

    def update(self, *, north_m: float, east_m: float, vn_m_s: float, ve_m_s: float,
               dt_s: float) -> tuple[float, float]:
        """Predict with the velocity over ``dt_s``, correct with the fix; returns (north, east)."""
        # The gain only matters (and is only computed) for a primed filter and a positive interval.
        gain = self.gain_for(dt_s) if dt_s > 0.0 and self.state[K.F_PRIMED] else 0.0
        K.filter_update(self.state, float(north_m), float(east_m), float(vn_m_s), float(ve_m_s), float(dt_s), gain)
        return self.north_m, self.east_m
