"""A sound PID baseline (issue 13): the emulated BlueROV2 cruises straight without a yaw
oscillation, flown in process through the sans-I/O Emulator with the messages a GCS or the
companion sends; plus the pieces that made it so (ArduSub's rate-PID filter placement, the
position estimate)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl import cruise
from sitl.autopilot.controllers import Pid, PidGains
from sitl.autopilot.params import Params
from sitl.autopilot.position_filter import PositionFilter, steady_state_gain

CRUISE_SPEED_M_S = 0.8
YAW_BAND_DEG = 0.5        # the target: yaw within +-0.5 deg in a steady cruise
THRUST_SWING_N = 2.0      # "no sustained oscillation": the oscillating baseline swung ~10 N


@pytest.fixture(scope="module")
def flights():
    """The two steady cruises of the issue, flown once for the module."""
    return {"althold": cruise.althold_cruise(forward_pwm=cruise.ALTHOLD_PWM_FOR_0_8_M_S),
            "guided": cruise.guided_cruise(speed_m_s=CRUISE_SPEED_M_S)}


@pytest.mark.parametrize("mode", ["althold", "guided"])
def test_cruise_is_at_0_8_m_s(flights, mode):
    assert flights[mode].speed_m_s == pytest.approx(CRUISE_SPEED_M_S, abs=0.05)


@pytest.mark.parametrize("mode", ["althold", "guided"])
def test_cruise_holds_yaw_within_half_a_degree(flights, mode):
    assert flights[mode].yaw_error_deg < YAW_BAND_DEG


@pytest.mark.parametrize("mode", ["althold", "guided"])
def test_cruise_thrusters_do_not_swing(flights, mode):
    assert flights[mode].thrust_swing_n < THRUST_SWING_N


def test_heading_step_at_rest_settles_without_hunting_widely():
    # The T200 deadband (+-32 us, 8 % of the yaw command) with little yaw damping leaves a slow
    # creep at rest; the baseline hunted +-4 deg at 0.15 Hz.
    step = cruise.heading_step_at_rest(step_deg=30.0)
    assert step.yaw_error_deg < 3.0
    assert step.yaw_peak_hz < 0.1


def test_rate_pid_filters_the_target_not_the_measurement():
    """AC_PID placement (ATC_RAT_YAW_FLTT 5 Hz, FLTE 0): a gyro step reaches the output at once,
    a target step is smoothed."""
    gains = PidGains(kp=1.0, filt_t_hz=5.0)
    measured, targeted = Pid(gains), Pid(gains)
    measured.update_all(0.0, 0.0, 0.01)
    targeted.update_all(0.0, 0.0, 0.01)
    assert measured.update_all(0.0, 1.0, 0.01) == pytest.approx(-1.0)
    first = targeted.update_all(1.0, 0.0, 0.01)
    alpha = 0.01 / (0.01 + 1.0 / (2.0 * math.pi * 5.0))
    assert first == pytest.approx(alpha)


def test_rate_pid_parameters_are_ardusubs_defaults():
    p = Params()
    assert (p["ATC_RAT_YAW_FLTT"], p["ATC_RAT_YAW_FLTE"], p["ATC_RAT_YAW_FLTD"]) == (5.0, 0.0, 5.0)
    assert (p["ATC_RAT_RLL_FLTT"], p["ATC_RAT_RLL_FLTE"], p["ATC_RAT_RLL_FLTD"]) == (30.0, 0.0, 30.0)
    assert (p["PSC_VELXY_FLTE"], p["PSC_VELXY_FLTD"]) == (5.0, 5.0)


def test_position_filter_removes_the_fix_noise_and_keeps_up_with_the_motion():
    rng = np.random.default_rng(7)
    f = PositionFilter(velocity_noise_m_s=0.005, position_noise_m=0.02)
    dt, v = 0.01, 0.8
    errors = []
    for k in range(6000):
        true_n = v * k * dt
        n, _ = f.update(north_m=true_n + 0.02 * rng.standard_normal(), east_m=0.02 * rng.standard_normal(),
                        vn_m_s=v + 0.005 * rng.standard_normal(), ve_m_s=0.005 * rng.standard_normal(), dt_s=dt)
        if k > 2000:
            errors.append(n - true_n)
    errors = np.array(errors)
    assert abs(errors.mean()) < 0.002       # no lag behind a moving vehicle
    assert errors.std() < 0.2 * 0.02         # most of the 2 cm fix noise is gone


def test_position_filter_takes_the_first_fix_and_ignores_a_zero_interval():
    f = PositionFilter(velocity_noise_m_s=0.005, position_noise_m=0.02)
    assert f.update(north_m=3.0, east_m=-1.0, vn_m_s=1.0, ve_m_s=1.0, dt_s=0.0) == (3.0, -1.0)
    assert f.update(north_m=9.0, east_m=9.0, vn_m_s=1.0, ve_m_s=1.0, dt_s=0.0) == (3.0, -1.0)
    k = steady_state_gain(0.005, 0.02, 0.01)
    n = 3.0 + 0.01 * 0.5
    e = -1.0 + 0.01 * -0.5
    assert f.update(north_m=3.1, east_m=-1.2, vn_m_s=0.5, ve_m_s=-0.5, dt_s=0.01) == (n + k * (3.1 - n),
                                                                                      e + k * (-1.2 - e))


def test_position_filter_gain_is_the_steady_state_kalman_gain():
    k = steady_state_gain(0.005, 0.02, 0.01)
    q, r = (0.005 * 0.01) ** 2, 0.02 ** 2
    p = q  # iterate the Riccati recursion to its fixed point
    for _ in range(100000):
        prior = p + q
        gain = prior / (prior + r)
        p = (1.0 - gain) * prior
    assert k == pytest.approx(gain, rel=1e-6)
    assert steady_state_gain(0.005, 0.0, 0.01) == 1.0
