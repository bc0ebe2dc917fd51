"""Per-vehicle control constants (companion.control.vehicles) agree with the emulator's presets,
and the ADRC executor's PI speed loop flies the commanded speed on each vehicle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exec_harness import REPO, route_for

from companion.control.vehicles import VEHICLES, vehicle_control
from companion.errors import ControlError
from companion.executors.adrc import AdrcExecutor, AdrcSettings
from companion.executors.base import ExecutorSettings
from lab.bench.control import emulator_plants
from lab.bench.control_id import identify
from lab.campaign import trial
from sitl.emulator import Emulator, EmulatorConfig


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
def test_vertical_b0s_are_the_presets_secants(vehicle):
    v, p = vehicle_control(vehicle), emulator_plants(vehicle)
    for axis in ("depth", "roll", "pitch"):
        assert v.b0[axis] == pytest.approx(p[axis].b0, rel=0.01), axis
        assert v.inertia[axis] == pytest.approx(p[axis].inertia, rel=0.01), axis


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
def test_the_surge_feed_forward_is_the_presets_steady_speed(vehicle):
    from sitl.thrusters import mix, pwm_to_thrust
    from sitl.vehicle import preset

    vp = preset(vehicle)
    xl, xq = vp.linear_damping[0], vp.quadratic_damping[0]
    for effort, speed in vehicle_control(vehicle).surge_speed:
        thrust = float((vp.allocation() @ pwm_to_thrust(mix(forward=effort, frame=vp.frame), 15.6,
                                                         vp.propeller_sign_array))[0])
        assert speed == pytest.approx((-xl + math.sqrt(xl * xl + 4.0 * xq * thrust)) / (2.0 * xq), abs=0.002)


@pytest.mark.parametrize("forward", [0.0, 0.8])
def test_the_yaw_b0_schedule_is_what_the_emulator_shows(forward):
    ident = identify("yaw", forward=forward, vehicle="bluerov2-heavy")
    assert ident.fit > 0.9
    assert vehicle_control("bluerov2-heavy").yaw_b0(forward) == pytest.approx(ident.model.k, rel=0.1)


def test_an_unknown_vehicle_is_named():
    with pytest.raises(ControlError, match="'nope'"):
        vehicle_control("nope")


def _fly(vehicle: str, mission: str = "missions/simple-20.toml"):
    route, spec = route_for(mission)
    ls = trial.Lockstep(Emulator(EmulatorConfig(mission_file=REPO / mission, seed=1, vehicle=vehicle)))
    ls.origin = spec.origin
    rows = []

    def record(axis, *_, **detail):
        if axis == "yaw":
            vn, ve, _ = ls.emu.sim.velocity_ned
            rows.append((ex.speed_ref_m_s, math.hypot(vn, ve)))

    ex = AdrcExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                      settings=ExecutorSettings(mission_timeout_s=300.0), adrc=AdrcSettings(vehicle=vehicle),
                      on_control=record)
    ls.start(ex)
    ls.run(300.0)
    return ex, spec.cruise_speed_m_s, np.array(rows)


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
def test_the_speed_loop_holds_the_commanded_cruise_speed_within_5_percent(vehicle):
    ex, cruise, rows = _fly(vehicle)
    assert ex.outcome.success
    ref, speed = rows[:, 0], rows[:, 1]
    ratios = [speed[j:j + 100].mean() / ref[j:j + 100].mean() for j in range(150, len(ref) - 100, 50)
              if np.all(np.abs(ref[j - 150:j + 100] - cruise) < 0.02 * cruise)]  # 3 s on the cruise reference
    assert len(ratios) >= 20
    assert min(ratios) > 0.95 and max(ratios) < 1.05, (min(ratios), max(ratios))
