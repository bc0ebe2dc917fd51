"""The emulator's disturbances act on the compiled plant: each causes the force (and so the
acceleration) its model says, through the public interface (sitl.disturbances), from the
simulation, the emulator's config and command line, and a mission file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lab.launch import REPO
from sitl.__main__ import build_parser, emulator_config
from sitl.disturbances import Disturbances, Tether
from sitl.emulator import Emulator, EmulatorConfig
from sitl.environment import EnvironmentParams
from sitl.errors import SimulationError
from sitl.simulation import Simulation
from sitl.vehicle import preset

NEUTRAL = [1500.0] * 8
H = 1.0 / 400.0


def _sim(depth_m: float = 5.0, **env) -> Simulation:
    return Simulation(preset("bluerov2-heavy"), EnvironmentParams(current_std_m_s=0.0, **env),
                      np.random.default_rng(0), depth_m=depth_m, yaw_rad=0.0)


def _nu_dot_after_one_step(sim: Simulation) -> np.ndarray:
    """nu_dot of the first step from rest: semi-implicit Euler makes nu = h nu_dot."""
    sim.step(NEUTRAL)
    return sim.nu / H


def _extra_accel(disturb) -> tuple[np.ndarray, np.ndarray]:
    """(nu_dot with the disturbance - nu_dot without, the disturbance wrench) on the first step."""
    plain, disturbed = _sim(), _sim()
    disturb(plain, on=False)
    disturb(disturbed, on=True)
    return _nu_dot_after_one_step(disturbed) - _nu_dot_after_one_step(plain), disturbed.disturbance_wrench


def _mission_with(tmp_path, extra: str):
    """simple-20 with ``extra`` TOML appended (its map path made absolute)."""
    src = REPO / "missions" / "simple-20.toml"
    text = src.read_text().replace('map = "maps/', f'map = "{src.parent}/maps/')
    path = tmp_path / "disturbed.toml"
    path.write_text(text + extra)
    return path


def _m_inv() -> np.ndarray:
    return np.linalg.inv(preset("bluerov2-heavy").mass_matrix())


def test_a_payload_of_half_a_kilo_pulls_down_with_its_weight():
    def payload(sim, on):
        if on:
            sim.set_payload(0.5)
    extra, wrench = _extra_accel(payload)
    weight = 0.5 * 9.81
    assert wrench == pytest.approx([0.0, 0.0, weight, 0.0, 0.0, 0.0], abs=1e-12)
    assert extra == pytest.approx(_m_inv() @ wrench, abs=1e-9)
    assert extra[2] == pytest.approx(weight / (13.5 + 18.68), rel=1e-9)  # heave inertia with added mass


def test_a_current_step_reaches_the_kernel_and_drags_the_hull_at_once():
    sim = _sim()
    sim.set_current(0.3, 0.0)
    assert sim.current_ned_m_s.tolist() == [0.3, 0.0, 0.0]  # the compiled state, not a Python copy
    sim.step(NEUTRAL)
    # at rest in a 0.3 m/s current from astern: surge drag (X_u + X_u|u| |u_r|) u_r / (m + X_udot)
    expected = (13.7 * 0.3 + 141.0 * 0.3 * 0.3) / (13.5 + 6.36)
    assert sim.acceleration_body[0] == pytest.approx(expected, rel=1e-3)
    sim.advance(NEUTRAL, 60.0)
    assert sim.velocity_ned[0] == pytest.approx(0.3, abs=0.01)  # drifting with the water


def test_the_gauss_markov_current_set_at_run_time_has_its_standard_deviation():
    sim = _sim()
    sim.set_current(0.2, 0.0, std_m_s=0.05, time_constant_s=2.0)
    samples = []
    for _ in range(4000):
        sim.advance(NEUTRAL, 0.25)
        samples.append(sim.current_ned_m_s[:2])
    s = np.array(samples)
    assert s[:, 0].mean() == pytest.approx(0.2, abs=0.01)
    assert s.std(axis=0) == pytest.approx([0.05, 0.05], rel=0.1)
    assert sim.disturbances.current_time_constant_s == pytest.approx(2.0)


def test_a_tether_in_a_current_drags_the_vehicle_and_pitches_it():
    tether = Tether(anchor_ne_m=(-0.2, 0.0), attach_body_m=(-0.2, 0.0, -0.1))

    def tethered(sim, on):
        sim.set_current(0.3, 0.0)
        if on:
            sim.set_tether(tether)
    extra, wrench = _extra_accel(tethered)
    # A vertical line of 4.9 m (to the attachment point) in a 0.3 m/s cross flow, at rest: the
    # vehicle's share of the drag is half of L k c^2.
    k = 0.5 * 1025.0 * 1.2 * 0.0076
    force = 0.5 * 4.9 * k * 0.3 * 0.3
    assert wrench[0] == pytest.approx(force, rel=1e-9)
    assert wrench[1:3] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert wrench[4] == pytest.approx(-0.1 * force, rel=1e-9)  # z_attach * X: the line pulls the top aft
    assert extra == pytest.approx(_m_inv() @ wrench, abs=1e-9)


def test_an_offset_centre_of_pressure_turns_a_beam_current_into_a_yaw_moment():
    def offset(sim, on):
        sim.set_current(0.0, 0.3)  # from the left, the vehicle facing north at rest
        if on:
            sim.set_cop_offset(0.05, 0.0, 0.0)
    extra, wrench = _extra_accel(offset)
    sway_drag = 6.22 * 0.3 + 217.0 * 0.3 * 0.3  # N, to the right (+y)
    assert wrench[5] == pytest.approx(0.05 * sway_drag, rel=1e-3)
    assert wrench[:5] == pytest.approx([0.0] * 5, abs=1e-9)
    assert extra[5] == pytest.approx((_m_inv() @ wrench)[5], rel=1e-6)
    assert extra[5] > 0.0  # clockwise seen from above


def test_without_a_disturbance_the_step_is_the_undisturbed_models():
    plain, cleared = _sim(), _sim()
    cleared.set_payload(0.5)
    cleared.set_cop_offset(0.1, 0.0, 0.0)
    cleared.set_tether(Tether())
    cleared.set_payload(0.0)
    cleared.set_cop_offset(0.0, 0.0, 0.0)
    cleared.set_tether(None)
    for sim in (plain, cleared):
        sim.advance([1600.0] * 8, 2.0)
    assert cleared.nu.tolist() == plain.nu.tolist() and cleared.eta.tolist() == plain.eta.tolist()
    assert cleared.disturbance_wrench.tolist() == [0.0] * 6


def test_the_emulator_applies_the_command_lines_disturbances_at_their_times():
    args = build_parser().parse_args(["--disturb", "cop_offset_m=0,0.02,0", "--disturb-at", "0.5:payload_kg=0.5",
                                      "--disturb-at", "1:current_ne_m_s=0.25,-0.1"])
    emu = Emulator(emulator_config(args))
    assert emu.sim.disturbances.cop_offset_m == (0.0, 0.02, 0.0)
    assert emu.sim.disturbances.payload_kg == 0.0
    while emu.time_s < 0.75:
        emu.step()
    assert emu.sim.disturbances.payload_kg == 0.5
    assert emu.sim.current_ned_m_s[:2].tolist() != [0.25, -0.1]
    while emu.time_s < 1.05:
        emu.step()
    assert emu.sim.disturbances.current_ne_m_s == pytest.approx((0.25, -0.1))


def test_a_mission_files_disturbances_table_sets_them(tmp_path):
    mission = _mission_with(tmp_path, """
[disturbances]
current_ne_m_s = [0.1, 0.0]
tether = { diameter_m = 0.01 }

[[disturbances.step]]
at_s = 0.2
payload_kg = -0.5
""")
    emu = Emulator(EmulatorConfig(mission_file=mission))
    d = emu.sim.disturbances
    assert d.current_ne_m_s == pytest.approx((0.1, 0.0)) and d.tether.diameter_m == 0.01
    assert d.tether.anchor_ne_m == pytest.approx(emu.start_ne)  # above the start by default
    while emu.time_s < 0.3:
        emu.step()
    assert emu.sim.disturbances.payload_kg == -0.5


@pytest.mark.parametrize("flag, words", [
    (["--disturb", "payload=1"], "unknown key 'payload'"),
    (["--disturb", "cop_offset_m=1,2"], "cop_offset_m must be 3"),
    (["--disturb-at", "soon:payload_kg=1"], "T:KEY=VALUE"),
    (["--disturb", "current_time_constant_s=0"], "current_time_constant_s must be > 0"),
])
def test_a_bad_disturbance_flag_is_one_line_naming_it(flag, words):
    with pytest.raises(SimulationError, match=words.replace("(", r"\(")):
        emulator_config(build_parser().parse_args(flag))


def test_a_disturbance_set_is_reported_back():
    sim = _sim()
    sim.apply(Disturbances(payload_kg=0.5, cop_offset_m=(0.0, 0.01, 0.0), tether=True))
    d = sim.disturbances
    assert (d.payload_kg, d.cop_offset_m, d.tether.diameter_m) == (0.5, (0.0, 0.01, 0.0), 0.0076)
    assert math.isfinite(d.current_time_constant_s)


def test_the_emulator_command_line_names_a_bad_disturbance_in_one_line(capsys):
    from sitl.__main__ import main

    assert main(["--disturb", "payload=1", "--duration", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key 'payload'" in err[0] and "--disturb" in err[0]
