"""Physics sanity tests for the SITL core (dynamics, thrusters, battery, environment, sensors).

Short simulated runs (a few hundred to ~12 000 fixed steps each) with fixed seeds.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from sitl.errors import SimulationError
from companion.planning.grid import make_grid
from sitl import battery
from sitl.dynamics import FastModel, derivative, rotation_body_to_ned
from sitl.environment import CurrentProcess, EnvironmentParams, World
from sitl.sensors import SensorParams, measure
from sitl.simulation import Simulation
from sitl.thrusters import (FACTORS, T200_FWD_MAX_N, T200_REV_MAX_N, mix, mix_outputs, pwm_list_to_thrust,
                            pwm_to_thrust, t200_curve, thrust_to_power)
from sitl.vehicle import PRESETS, bluerov2_heavy, paper_auv, preset

CALM = EnvironmentParams(current_std_m_s=0.0)
NEUTRAL_PWM = [1500.0] * 8
AXES = ("roll", "pitch", "yaw", "throttle", "forward", "lateral")


def make_sim(vehicle=None, env=CALM, seed=1, **kw) -> Simulation:
    return Simulation(vehicle or bluerov2_heavy(), env, np.random.default_rng(seed), **kw)


# ---------------------------------------------------------------- dynamics


def test_fast_model_matches_numpy_reference(rng):
    # Off-centre centre of gravity exercises every coupling term of M, C and g.
    vehicle = replace(paper_auv(), cog_m=(0.01, -0.02, 0.03), cob_m=(0.005, 0.01, -0.04))
    fast = FastModel(vehicle)
    for _ in range(20):
        eta = rng.normal(size=6) * [5, 5, 0.2, 0.3, 0.3, 3]
        nu = rng.normal(size=6) * [1, 0.5, 0.3, 0.5, 0.5, 0.5]
        tau = rng.normal(size=6) * 30
        current = rng.normal(size=3) * 0.3
        _, nu_dot = derivative(eta, nu, tau, current, vehicle)
        r = rotation_body_to_ned(*eta[3:])
        nu_r = nu[:3] - r.T @ current
        got = fast.accel(eta[2], math.cos(eta[3]), math.sin(eta[3]), math.cos(eta[4]), math.sin(eta[4]),
                         *nu_r, *nu[3:], tuple(tau))
        np.testing.assert_allclose(got, nu_dot, rtol=1e-9, atol=1e-9)


def test_simulation_step_is_semi_implicit_euler_on_the_reference_model():
    vehicle = bluerov2_heavy()
    env = replace(CALM, current_mean_ned_m_s=(0.3, -0.2, 0.0))
    sim = make_sim(vehicle, env, depth_m=2.0, yaw_rad=0.7)
    sim.advance(mix(forward=0.6, yaw=0.4, throttle=-0.3, roll=0.2), 2.0 * vehicle.thruster_time_constant_s)
    eta0, nu0, tau = sim.eta, sim.nu, sim.wrench
    sim.step(mix(forward=0.6, yaw=0.4, throttle=-0.3, roll=0.2))
    tau_next = sim.wrench
    assert np.abs(tau_next - tau).max() > 0  # the thrust is still ramping
    _, nu_dot = derivative(eta0, nu0, tau_next, sim.current_ned_m_s, vehicle)
    nu1 = nu0 + sim.dt_s * nu_dot
    np.testing.assert_allclose(sim.nu, nu1, rtol=1e-9, atol=1e-12)
    eta_dot, _ = derivative(eta0, nu1, tau_next, sim.current_ned_m_s, vehicle)
    np.testing.assert_allclose(sim.eta, eta0 + sim.dt_s * eta_dot, rtol=1e-9, atol=1e-12)


def test_neutral_buoyancy_holds_depth_without_thrust():
    heavy = bluerov2_heavy()
    sim = make_sim(replace(heavy, buoyancy_n=heavy.weight_n), depth_m=5.0)
    sim.advance(NEUTRAL_PWM, 20.0)
    assert abs(sim.eta[2] - 5.0) < 1e-6
    assert np.abs(sim.eta[3:5]).max() < 1e-9 and np.abs(sim.nu).max() < 1e-9


def test_bluerov2_heavy_sinks_at_its_modelled_rate():
    sim = make_sim(depth_m=5.0)  # net buoyancy -1 N
    sim.advance(NEUTRAL_PWM, 15.0)
    # Terminal heave speed where 33 w + 190 w^2 = 1 N.
    expected = (-33.0 + math.sqrt(33.0**2 + 4 * 190.0)) / (2 * 190.0)
    assert sim.velocity_ned[2] == pytest.approx(expected, rel=0.02)


def test_positively_buoyant_vehicle_floats_at_the_surface():
    auv = paper_auv()  # net buoyancy +1 N
    sim = make_sim(auv, depth_m=2.0)
    sim.advance(NEUTRAL_PWM, 60.0)
    assert -auv.height_m / 2 < sim.eta[2] < auv.height_m / 2
    assert abs(sim.velocity_ned[2]) < 0.01


@pytest.mark.parametrize(("name", "low", "high"), [("bluerov2-heavy", 0.85, 1.5), ("paper-auv", 1.5, 2.0)])
def test_terminal_surge_under_full_forward_thrust(name, low, high):
    sim = make_sim(PRESETS[name](), depth_m=5.0)
    sim.advance(mix(forward=1.0), 12.0)
    u1 = sim.nu[0]
    sim.advance(mix(forward=1.0), 1.0)
    assert low <= sim.nu[0] <= high
    assert abs(sim.nu[0] - u1) < 0.01  # settled
    assert abs(sim.nu[1]) < 1e-6 and abs(sim.nu[5]) < 1e-6
    assert abs(sim.eta[4]) < math.radians(5)


def test_yaw_rate_settles_under_constant_yaw_input():
    sim = make_sim(depth_m=5.0)
    sim.advance(mix(yaw=0.3), 8.0)
    r1 = sim.nu[5]
    sim.advance(mix(yaw=0.3), 2.0)
    assert r1 > 0.3  # clockwise seen from above = positive NED yaw rate
    assert sim.nu[5] == pytest.approx(r1, rel=0.01)
    assert np.hypot(*sim.velocity_ned[:2]) < 0.02  # a pure turn, no translation


def test_seabed_stops_the_vehicle_and_counts_one_contact():
    heavy = bluerov2_heavy()
    env = replace(CALM, seabed_depth_m=6.0)
    sim = make_sim(replace(heavy, buoyancy_n=heavy.weight_n - 20.0), env, depth_m=5.0)
    sim.advance(NEUTRAL_PWM, 10.0)
    assert sim.eta[2] == pytest.approx(6.0 - heavy.height_m / 2)
    assert sim.velocity_ned[2] == pytest.approx(0.0, abs=1e-9)
    assert sim.seabed_contacts == 1 and sim.on_seabed


def test_buoyancy_vanishes_above_the_water():
    floaty = replace(bluerov2_heavy(), buoyancy_n=200.0)
    in_air, submerged = make_sim(floaty, depth_m=-1.0), make_sim(floaty, depth_m=1.0)
    in_air.advance(NEUTRAL_PWM, 0.2)
    submerged.advance(NEUTRAL_PWM, 0.2)
    assert in_air.velocity_ned[2] > 0.3 and submerged.velocity_ned[2] < -0.3


def test_current_drifts_a_passive_vehicle_with_the_current():
    heavy = bluerov2_heavy()
    env = replace(CALM, current_mean_ned_m_s=(0.2, -0.1, 0.0))
    sim = make_sim(replace(heavy, buoyancy_n=heavy.weight_n), env, depth_m=5.0)
    sim.advance(NEUTRAL_PWM, 30.0)
    # Sway has only quadratic damping, so the last centimetres per second die out slowly.
    assert np.linalg.norm(sim.velocity_ned[:2] - [0.2, -0.1]) < 0.015
    heading = math.degrees(math.atan2(sim.eta[1], sim.eta[0]) - math.atan2(-0.1, 0.2))
    assert abs(heading) < 10 and np.hypot(sim.eta[0], sim.eta[1]) > 4.5


# ---------------------------------------------------------------- thrusters and mixing


@pytest.mark.parametrize("frame", sorted(FACTORS))
def test_mixer_outputs_follow_the_factor_table(frame):
    f = FACTORS[frame]
    for k, axis in enumerate(AXES):
        out = mix_outputs(**{a: (0.5 if a == axis else 0.0) for a in AXES}, frame=frame)
        np.testing.assert_allclose(out, 0.5 * f[:, k])
        pwm = mix(**{axis: 0.5}, frame=frame)
        np.testing.assert_allclose(pwm, 1500 + 200 * f[:, k])


def test_vectored_6dof_normalises_a_saturated_group():
    # forward + yaw puts 2 on motor 4: the horizontal group is scaled by 1/2 (AP_Motors6DOF).
    out = mix_outputs(0, 0, 1.0, 0, 1.0, 0)
    np.testing.assert_allclose(out[:4], [0.0, -1.0, 0.0, 1.0])
    np.testing.assert_allclose(mix(forward=1.0, yaw=1.0)[:4], [1500, 1100, 1500, 1900])
    assert np.all(mix(roll=1, pitch=1, throttle=1, forward=1, lateral=1, yaw=1) <= 1900)


def test_vectored_frame_limits_the_rear_thrusters_with_throttle():
    # MOT_FV_CPLNG_K = 1: going ahead at half throttle caps thrusters 3 and 4 at 1 - 0.5.
    out = mix_outputs(0, 0, 0, 0.5, 1.0, 0, frame="vectored")
    np.testing.assert_allclose(out, [-1.0, -1.0, 0.5, 0.5, -0.5, -0.5])


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_thruster_geometry_is_consistent_with_the_factors(name):
    vehicle = PRESETS[name]()
    b = vehicle.allocation()
    # Expected wrench row per ArduSub axis: roll -> K, pitch -> M, yaw -> N, throttle -> -Z
    # (up), forward -> X, lateral -> Y.
    expected = {"roll": (3, 1), "pitch": (4, 1), "yaw": (5, 1), "throttle": (2, -1), "forward": (0, 1), "lateral": (1, 1)}
    for axis, (row, sign) in expected.items():
        wrench = b @ mix_outputs(**{a: (1.0 if a == axis else 0.0) for a in AXES})
        assert sign * wrench[row] > 0.4, (axis, wrench)
        others = np.delete(wrench, row)
        assert np.abs(others).max() < 1e-12, (axis, wrench)
        # With the real (asymmetric) T200 curve the commanded axis still dominates, right sign.
        thrust_wrench = b @ pwm_to_thrust(mix(**{axis: 1.0}), 16.0, vehicle.propeller_signs)
        assert sign * thrust_wrench[row] > 0
        # Horizontal thrusters give only X, Y, N; vertical ones only Z, K, M.
        # Counter-rotating vertical pairs: roll and pitch give no net heave either.
        untouched = [2, 3, 4] if row in (0, 1, 5) else [0, 1, 5] if row == 2 else [0, 1, 2, 5]
        assert np.abs(thrust_wrench[untouched]).max() < 1e-9


def test_bluerov2_heavy_maximum_heave_and_surge_forces():
    # Two strong and two weak thrusters per axis at 14.8 V: ~168 N heave, ~118 N surge (notes).
    vehicle = bluerov2_heavy()
    b = vehicle.allocation()
    up = b @ pwm_to_thrust(mix(throttle=1.0), 14.8, vehicle.propeller_signs)
    down = b @ pwm_to_thrust(mix(throttle=-1.0), 14.8, vehicle.propeller_signs)
    ahead = b @ pwm_to_thrust(mix(forward=1.0), 14.8, vehicle.propeller_signs)
    assert up[2] == pytest.approx(-168, rel=0.02) and down[2] == pytest.approx(168, rel=0.02)
    assert ahead[0] == pytest.approx(118, rel=0.02)


def test_t200_curve_deadband_asymmetry_and_voltage_scaling():
    assert pwm_to_thrust(1500, 16.0) == 0.0
    assert pwm_to_thrust(1527, 16.0) == 0.0 and pwm_to_thrust(1473, 16.0) == 0.0
    assert pwm_to_thrust(1900, 16.0) == pytest.approx(T200_FWD_MAX_N[3])
    assert pwm_to_thrust(1100, 16.0) == pytest.approx(-T200_REV_MAX_N[3])
    assert pwm_to_thrust(1900, 12.0) == pytest.approx(T200_FWD_MAX_N[1])
    assert pwm_to_thrust(2100, 12.0) == pwm_to_thrust(1900, 12.0)  # clipped
    sweep = pwm_to_thrust(np.arange(1100, 1901, 10), 14.8)
    assert np.all(np.diff(sweep) >= 0)
    # The 16 V quadratic fit at mid stick: x = 1700 - 1528 us.
    x = 1700 - 1528
    assert pwm_to_thrust(1700, 16.0) == pytest.approx(0.0706 * x + 1.96e-4 * x * x, rel=0.05)
    pwm = [1100, 1300, 1480, 1500, 1600, 1900, 1000, 2000]
    np.testing.assert_allclose(pwm_list_to_thrust(pwm, t200_curve(15.1)), pwm_to_thrust(pwm, 15.1))


def test_the_compiled_thrust_targets_are_the_reference_curve_and_allocation():
    from sitl import kernel
    from sitl.thrusters import curve_array, motor_pwm

    vehicle = bluerov2_heavy()  # counter-rotating vertical propellers exercise the mirrored PWM
    signs, alloc = vehicle.propeller_sign_array, vehicle.allocation()
    curve = t200_curve(15.3)
    pwm = np.array([1100.0, 1300.0, 1480.0, 1500.0, 1600.0, 1900.0, 1000.0, 2000.0])
    target, state = np.zeros(8), np.zeros(kernel.S_SIZE)
    kernel.set_targets(pwm, curve_array(curve), signs, np.ascontiguousarray(alloc), target, state)
    expected = signs * np.array(pwm_list_to_thrust(motor_pwm(pwm, signs).tolist(), curve))
    np.testing.assert_array_equal(target, expected)
    np.testing.assert_allclose(state[kernel.S_TAU_TARGET:kernel.S_TAU_TARGET + 6], alloc @ expected, rtol=1e-12, atol=1e-12)


def test_the_thruster_constants_sit_where_the_compiled_loop_reads_them():
    from sitl import kernel
    from sitl.thrusters import curve_array

    sim = make_sim()
    P, m = sim._P, sim.n_thrusters
    b = kernel.thrusters_at(P)
    assert P[b:b + m].tolist() == sim.vehicle.propeller_sign_array.tolist()
    assert P[b + m:b + m + kernel.C_SIZE].tolist() == curve_array(sim._curve).tolist()
    assert P[b + m + kernel.C_SIZE:].reshape(6, m).tolist() == sim.vehicle.allocation().tolist()
    sim.step([1700.0] * m)
    assert sim.thrust_n.tolist() == sim._S[kernel.S_SIZE:kernel.S_SIZE + m].tolist() and any(sim.thrust_n)


def test_t200_curve_is_numpys_interpolation_of_the_workbook():
    from sitl import thrusters as T

    for v in [*np.linspace(9.0, 21.0, 601), *T.T200_VOLTAGES_V, *T._SHAPE_V]:
        c, x = t200_curve(float(v)), min(max(float(v), 10.0), 20.0)
        assert (c.deadband_low_us, c.deadband_high_us, c.fwd_max_n, c.rev_max_n, c.k_fwd, c.k_rev, c.c_fwd, c.c_rev) == (
            *(float(np.interp(x, T.T200_VOLTAGES_V, col)) for col in (
                T.T200_DEADBAND_LOW_US, T.T200_DEADBAND_HIGH_US, T.T200_FWD_MAX_N, T.T200_REV_MAX_N, T.T200_K_FWD,
                T.T200_K_REV)),
            float(np.interp(x, T._SHAPE_V, T._SHAPE_C_FWD)), float(np.interp(x, T._SHAPE_V, T._SHAPE_C_REV)))


def test_battery_interpolation_is_numpys():
    soc = np.concatenate([np.linspace(-0.1, 1.1, 997), battery.CELL_OCV_SOC])
    got = [battery.interp(float(x), battery.CELL_OCV_SOC, battery.CELL_OCV_V) for x in soc]
    np.testing.assert_array_equal(got, np.interp(soc, battery.CELL_OCV_SOC, battery.CELL_OCV_V))


def test_compiled_slow_update_is_the_battery_and_current_models():
    # The kernel's slow sub-rate against sitl.battery.step and CurrentProcess.step: the same numbers,
    # bit for bit, over a discharge with varying load (incl. idle) and a gusty current.
    from sitl import kernel as K

    vehicle = paper_auv()
    env = EnvironmentParams(current_mean_ned_m_s=(0.2, -0.1, 0.0), current_std_m_s=0.05)
    sim = Simulation(vehicle, env, np.random.default_rng(3), slow_update_steps=10)
    P, S, I = sim._P, sim._S.copy(), sim._I.copy()
    state = battery.initial_state(vehicle.battery)
    current = CurrentProcess(env, np.random.default_rng(11))
    noise = np.random.default_rng(11).standard_normal(3 * 400)
    h = sim.dt_s
    for k in range(400):
        power = 0.0 if k % 7 == 0 else 50.0 + 40.0 * math.sin(k / 9.0)
        I[K.I_ACC] = 10
        S[K.S_ENERGY] = power * 10 * h
        mean_power = S[K.S_ENERGY] / (10 * h)  # as the kernel averages it
        K.slow_update(P, S, I, noise)
        state = battery.step(state, mean_power, 10 * h, vehicle.battery)
        assert S[K.S_BAT_V:K.S_BAT_PCT + 1].tolist() == [state.voltage_v, state.current_a, state.consumed_mah,
                                                          state.consumed_wh, state.remaining_pct]
        assert S[K.S_CURRENT:K.S_CURRENT + 3].tolist() == current.step(10 * h).tolist()


@pytest.mark.parametrize("vertical", [False, True])
def test_the_simulated_current_is_the_current_process_across_noise_blocks(vertical):
    # The compiled loop draws the current's normals ahead in blocks of 1024 and stops for more:
    # 700 slow updates (10 steps each) cross a block boundary, the values stay the process's.
    env = EnvironmentParams(current_std_m_s=0.2, current_time_constant_s=5.0, current_vertical=vertical)
    sim = make_sim(env=env, seed=4, depth_m=10.0)
    current_rng, _ = np.random.default_rng(4).spawn(2)
    ref = CurrentProcess(env, current_rng)
    neutral = [1500.0] * sim.n_thrusters
    for _ in range(700):
        sim.advance(neutral, 10 * sim.dt_s)
        assert sim.current_ned_m_s.tolist() == ref.step(10 * sim.dt_s).tolist()


def test_the_compiled_sensor_sample_is_the_reference_sample():
    # sitl.kernel.sense against sitl.sensors.sample_values: the same numbers, bit for bit, on
    # states that exercise the yaw wrap and the depth clamp (above the surface).
    from sitl import kernel as K
    from sitl.sensors import sample_values

    rng = np.random.default_rng(3)
    params = SensorParams(depth_offset_m=0.02, position_noise_m=0.05)
    env = EnvironmentParams()
    Q = np.array([params.depth_offset_m, params.depth_noise_m, params.attitude_noise_rad, params.gyro_noise_rad_s,
                  params.position_noise_m, params.velocity_noise_m_s, params.temperature_noise_c,
                  env.water_density_kg_m3, env.gravity_m_s2, env.water_temperature_c, 101325.0])
    out = np.empty(K.E_SIZE)
    for _ in range(500):
        S = np.zeros(K.S_SIZE)
        S[:K.S_VEL + 3] = rng.uniform(-4.0, 4.0, K.S_VEL + 3)
        N = rng.standard_normal((3, 14)) * 50.0
        K.sense(S, Q, N, 1, out)
        s = S.tolist()
        ref = sample_values(N[1].tolist(), s[K.S_ETA:K.S_ETA + 6], s[K.S_NU:K.S_NU + 6], s[K.S_VEL:K.S_VEL + 3],
                            params, env.water_density_kg_m3, env.gravity_m_s2, env.water_temperature_c)
        assert tuple(out[:15].tolist()) == ref


def test_the_simulation_s_sensor_samples_are_one_standard_normal_14_draw_each():
    from sitl.sensors import sample_values

    sim = make_sim(depth_m=3.0, seed=5)
    _, sensor_rng = np.random.default_rng(5).spawn(2)  # make_sim's rng split as the simulation splits it
    env = sim.env
    for _ in range(300):  # across a block boundary (256 samples a block)
        s = sim._S.tolist()
        ref = sample_values(sensor_rng.standard_normal(14).tolist(), s[0:6], s[6:12], s[18:21], sim.sensor_params,
                            env.water_density_kg_m3, env.gravity_m_s2, env.water_temperature_c)
        assert sim.sense_values() == ref


def test_thrust_to_power_follows_the_workbook_fit():
    # Workbook at 12 V: 20 N forward draws 80.9 W measured.
    assert thrust_to_power(20.0, 12.0) == pytest.approx(80.9, rel=0.02)
    assert thrust_to_power(-20.0, 12.0) > thrust_to_power(20.0, 12.0)  # reverse is less efficient
    assert thrust_to_power(0.0, 16.0) == 0.0
    # Full thrust at 16 V within the fit's error of the 389 W maximum.
    assert thrust_to_power(T200_FWD_MAX_N[3], 16.0) == pytest.approx(389, rel=0.12)


def test_thruster_lag_is_first_order():
    # A stiff pack keeps the voltage (and so the target thrust) fixed during the ramp.
    vehicle = replace(bluerov2_heavy(), battery=battery.BatteryParams(internal_resistance_ohm=1e-6))
    sim = make_sim(vehicle, depth_m=5.0)
    pwm = mix(forward=1.0, throttle=0.5)
    steps = round(vehicle.thruster_time_constant_s / sim.dt_s)
    sim.advance(pwm, steps * sim.dt_s)
    target = pwm_to_thrust(pwm, sim.battery.voltage_v, vehicle.propeller_signs)
    elapsed = steps * sim.dt_s
    np.testing.assert_allclose(sim.thrust_n, target * (1 - math.exp(-elapsed / vehicle.thruster_time_constant_s)),
                               rtol=0.005)


# ---------------------------------------------------------------- energy and battery


def test_energy_integrates_the_power_curve():
    sim = make_sim(depth_m=5.0)
    pwms = [mix(forward=0.8), mix(yaw=-0.6, throttle=0.4), mix(lateral=1.0)]
    integral_j = 0.0
    for pwm in pwms:
        for _ in range(800):
            sim.step(pwm)
            integral_j += sim.power_w * sim.dt_s
        signs = sim.vehicle.propeller_signs
        expected_w = float(thrust_to_power(sim.thrust_n, sim.battery.voltage_v, signs).sum()) + sim.vehicle.hotel_load_w
        assert sim.power_w == pytest.approx(expected_w, rel=0.01)
    assert sim.battery.consumed_wh == pytest.approx(integral_j / 3600.0, rel=0.01)
    assert sim.summary()["energy_wh"] == pytest.approx(sim.battery.consumed_wh, rel=1e-3)


def test_battery_voltage_sags_under_load_and_charge_drains():
    params = battery.BatteryParams()
    state = battery.initial_state(params)
    assert state.voltage_v == pytest.approx(16.8)
    loaded = battery.step(state, 1000.0, 1.0, params)
    assert loaded.voltage_v < 16.8 - 0.5
    assert loaded.current_a * loaded.voltage_v == pytest.approx(1000.0, rel=1e-3)
    for _ in range(600):
        loaded = battery.step(loaded, 1000.0, 1.0, params)
    assert loaded.remaining_pct < 100.0 - 1000 * 601 / 3600 / 16.8 / 18 * 100 * 0.9
    assert loaded.consumed_wh == pytest.approx(1000 * 601 / 3600.0)
    rested = battery.step(loaded, 0.0, 1.0, params)
    assert rested.current_a == 0.0 and rested.voltage_v > loaded.voltage_v
    assert rested.voltage_v < 16.8
    assert battery.open_circuit_voltage(0.0, params) == pytest.approx(12.0)


# ---------------------------------------------------------------- environment and world


def test_gauss_markov_current_repeats_with_a_seed():
    env = EnvironmentParams(current_mean_ned_m_s=(0.1, 0.0, 0.0), current_std_m_s=0.05, current_time_constant_s=60)
    runs = []
    for seed in (7, 7, 8):
        proc = CurrentProcess(env, np.random.default_rng(seed))
        runs.append(np.array([proc.step(0.1) for _ in range(200)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])
    assert np.all(runs[0][:, 2] == 0.0)  # horizontal only by default


def test_gauss_markov_current_has_the_stationary_std():
    env = EnvironmentParams(current_mean_ned_m_s=(0.2, -0.1, 0.0), current_std_m_s=0.04, current_time_constant_s=10)
    proc = CurrentProcess(env, np.random.default_rng(3))
    samples = np.array([proc.step(0.1) for _ in range(40000)])[2000:]
    np.testing.assert_allclose(samples[:, :2].mean(axis=0), [0.2, -0.1], atol=0.01)
    np.testing.assert_allclose(samples[:, :2].std(axis=0), [0.04, 0.04], rtol=0.15)


def test_seeded_simulation_repeats_and_sensing_does_not_change_the_current():
    env = EnvironmentParams(current_mean_ned_m_s=(0.1, 0.05, 0.0), current_std_m_s=0.05, current_time_constant_s=5)
    runs = []
    for sense_every in (0, 0, 7):
        sim = make_sim(env=env, seed=42, depth_m=3.0)
        depths = []
        for k in range(2000):
            sim.step(mix(forward=0.3))
            if sense_every and k % sense_every == 0:
                depths.append(sim.sense().depth_m)
        runs.append((sim.current_ned_m_s, sim.eta))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    np.testing.assert_array_equal(runs[0][0], runs[2][0])
    assert not np.array_equal(runs[0][0], env.current_mean_ned_m_s)


def _one_block_world() -> World:
    occ = np.zeros((10, 10), dtype=bool)
    occ[4, 5] = True  # cell square north 5..6, east 5..6 (row 4 of 10 from the north)
    return World(make_grid(occ, cell_size_m=1.0))


def test_world_clearance_is_the_distance_to_the_obstacle_square(rng):
    world = _one_block_world()
    assert world.clearance_m(5.5, 5.5) == 0.0
    assert world.clearance_m(5.5, 3.0) == pytest.approx(2.0)
    assert world.clearance_m(8.0, 8.0) == pytest.approx(math.hypot(2.0, 2.0))
    assert world.collides(5.5, 4.7, 0.4) and not world.collides(5.5, 4.5, 0.4)
    for n, e in rng.uniform(-2, 12, size=(200, 2)):
        assert world.clearance_lower_bound_m(n, e) <= world.clearance_m(n, e) + 1e-12
    assert World(None).clearance_m(1, 1) == math.inf


def test_world_clearance_is_the_nearest_of_all_obstacle_squares(rng):
    from sitl.geodesy import cell_to_ned

    occ = rng.random((17, 23)) < 0.08
    world = World(make_grid(occ, cell_size_m=0.7))
    north, east = cell_to_ned(*np.nonzero(occ), 17, 0.7)
    points = rng.uniform(-4.0, 20.0, size=(300, 2))
    points[:100] = np.round(points[:100] / 0.35) * 0.35  # on cell edges and centres
    for n, e in points:
        dn = np.maximum(np.abs(north - n) - 0.35, 0.0)
        de = np.maximum(np.abs(east - e) - 0.35, 0.0)
        assert world.clearance_m(n, e) == pytest.approx(float(np.sqrt(dn * dn + de * de).min()), abs=1e-12)


def _cruise_east(north_m: float):
    """12 s at full forward thrust heading east from east 1 m, past the one-block world's block."""
    sim = make_sim(world=_one_block_world(), north_m=north_m, east_m=1.0, depth_m=3.0, yaw_rad=math.pi / 2,
                   danger_clearance_m=0.5)
    sim.advance(mix(forward=1.0), 12.0)
    return sim


RADIUS = bluerov2_heavy().collision_radius_m
BESIDE = 5.0 - RADIUS - 0.2  # heading east along this north passes the block with a 0.2 m hull gap
THROUGH = 5.5  # straight through the block (the model has no contact forces)


def test_simulation_counts_each_dangerous_pass_and_collision_once():
    sim = _cruise_east(BESIDE)
    assert sim.eta[1] > 8.0
    assert sim.dangerous_passes == 1 and sim.collisions == 0
    assert sim.min_clearance_m == pytest.approx(0.2, abs=0.02)
    sim = _cruise_east(THROUGH)
    assert sim.collisions == 1 and sim.dangerous_passes == 1 and sim.min_clearance_m == pytest.approx(-RADIUS)


def test_each_pass_and_collision_is_listed_where_the_hull_came_closest():
    sim = _cruise_east(BESIDE)
    [ev] = sim.summary()["events"]
    assert ev["kind"] == "dangerous_pass" and ev["gap_m"] == pytest.approx(sim.min_clearance_m, abs=0.01)
    # Beside the block (east 5..6; its corner within a centimetre, as the vehicle drifts a little
    # north), not where the danger zone was entered (east ~4.5).
    assert 4.99 <= ev["east_m"] <= 6.0
    events = _cruise_east(THROUGH).summary()["events"]
    assert sorted(ev["kind"] for ev in events) == ["collision", "dangerous_pass"]
    hit = next(ev for ev in events if ev["kind"] == "collision")
    assert 5.0 <= hit["east_m"] <= 6.0 and hit["gap_m"] == pytest.approx(-RADIUS, abs=1e-3)


# ---------------------------------------------------------------- sensors, summary, errors


def test_measurement_without_noise_is_the_truth_and_pressure_is_hydrostatic():
    sim = make_sim(depth_m=4.0, north_m=3.0, yaw_rad=1.0)
    sim.advance(mix(forward=0.5), 1.0)
    quiet = SensorParams(depth_noise_m=0, depth_offset_m=0, attitude_noise_rad=0, gyro_noise_rad_s=0,
                         position_noise_m=0, velocity_noise_m_s=0, temperature_noise_c=0)
    m = measure(sim, np.random.default_rng(0), quiet)
    assert m.depth_m == pytest.approx(sim.eta[2])
    assert m.pressure_pa == pytest.approx(101325.0 + 1025.0 * 9.81 * sim.eta[2])
    assert (m.north_m, m.east_m, m.yaw_rad) == pytest.approx((sim.eta[0], sim.eta[1], sim.eta[5]))
    assert m.gyro_r_rad_s == pytest.approx(sim.nu[5])
    assert m.velocity_north_m_s == pytest.approx(sim.velocity_ned[0])


def test_sensor_noise_has_the_configured_spread():
    sim = make_sim(depth_m=10.0)
    samples = [sim.sense() for _ in range(2000)]
    depth = np.array([s.depth_m for s in samples])
    assert depth.mean() == pytest.approx(10.0 + SensorParams().depth_offset_m, abs=5e-4)
    assert depth.std() == pytest.approx(SensorParams().depth_noise_m, rel=0.1)
    assert np.std([s.gyro_p_rad_s for s in samples]) == pytest.approx(7e-4, rel=0.1)


def test_summary_is_json_and_reports_the_run():
    sim = make_sim(depth_m=2.0)
    sim.advance(mix(forward=0.5), 2.0)
    s = json.loads(json.dumps(sim.summary()))
    assert s["time_s"] == pytest.approx(2.0)
    assert s["distance_m"] == pytest.approx(sim.distance_m, abs=1e-3) and s["distance_m"] > 0.3
    assert s["collisions"] == 0 and s["dangerous_passes"] == 0 and s["min_clearance_m"] is None
    assert set(s["final_pose"]) == {"north_m", "east_m", "depth_m", "roll_deg", "pitch_deg", "yaw_deg"}
    assert s["battery"]["consumed_mah"] > 0


def test_bad_inputs_raise_simulation_errors():
    sim = make_sim()
    with pytest.raises(SimulationError, match="expected 8 motor PWMs"):
        sim.step([1500.0] * 6)
    with pytest.raises(SimulationError, match="finite"):
        sim.step([float("nan")] * 8)
    with pytest.raises(SimulationError, match="unknown vehicle preset"):
        preset("submarine")
    with pytest.raises(SimulationError, match=">= 200 Hz"):
        make_sim(dt_s=0.01)
    with pytest.raises(SimulationError, match="thruster positions"):
        replace(bluerov2_heavy(), frame="vectored")
