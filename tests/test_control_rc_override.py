"""Axis efforts -> RC_CHANNELS_OVERRIDE, the per-axis plant models, and the deadband inverse."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from lab.bench.control import emulator_plants
from companion.control import BLUEROV2_HEAVY
from companion.control.deadband import deadband_inverse
from companion.control.rc_override import IGNORE, AxisEfforts, effort_to_pwm, neutral_channels, override_channels
from companion.errors import ControlError
from sitl.emulator import Emulator, EmulatorConfig


def test_efforts_map_to_ardusub_channels_1_to_6():
    ch = override_channels(AxisEfforts(pitch=0.1, roll=-0.2, throttle=1.0, yaw=-1.0, forward=0.5, lateral=0.0))
    assert ch[:6] == (1540, 1420, 1900, 1100, 1700, 1500)
    assert len(ch) == 18 and set(ch[6:]) == {IGNORE}


def test_undriven_channels_are_ignored_never_zero():
    ch = override_channels(AxisEfforts(yaw=0.0))
    assert ch[3] == 1500
    assert all(v == IGNORE for i, v in enumerate(ch) if i != 3)
    assert 0 not in neutral_channels()


def test_efforts_are_clipped_and_must_be_finite():
    assert effort_to_pwm(3.0) == 1900 and effort_to_pwm(-3.0) == 1100
    with pytest.raises(ControlError):
        effort_to_pwm(math.nan)


def test_the_emulators_manual_mode_reads_the_overrides_as_sent():
    emu = Emulator(EmulatorConfig())
    emu.ap.arm(force=True)
    efforts = AxisEfforts(pitch=0.25, roll=-0.5, throttle=0.75, yaw=-0.25, forward=1.0, lateral=-1.0)
    enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx = mavlink.MAVLink(None)
    raw = mavlink.MAVLink_rc_channels_override_message(1, 1, *override_channels(efforts)).pack(enc)
    for msg in rx.parse_buffer(raw):
        emu.handle(msg)
    emu.step()
    cmd = emu.ap.motor_cmd
    assert emu.ap.mode.name == "MANUAL"
    for name in ("pitch", "roll", "throttle", "yaw", "forward", "lateral"):
        assert getattr(cmd, name) == pytest.approx(getattr(efforts, name)), name


def test_default_plant_matches_the_emulator_preset():
    # b0: the secant at half effort (yaw: the identified small-signal gain at rest, 2.4 % below it)
    derived = emulator_plants("bluerov2-heavy")
    for axis, plant in BLUEROV2_HEAVY.items():
        assert plant.inertia == pytest.approx(derived[axis].inertia, rel=0.01), axis
        assert plant.b0 == pytest.approx(derived[axis].b0, rel=0.03), axis


def test_depth_plant_pushes_down_for_positive_output():
    assert BLUEROV2_HEAVY["depth"].force_per_effort > 0  # throttle negated: +output = deeper


def test_deadband_inverse_adds_the_deadband_only_where_the_group_needs_it():
    out = deadband_inverse({"yaw": 0.05, "forward": 0.0}, deadband=0.07, ramp=0.01)
    assert out["yaw"] == pytest.approx(0.12)
    assert deadband_inverse({"yaw": 0.05, "forward": 0.5}, 0.07)["yaw"] == pytest.approx(0.05)
    assert deadband_inverse({"yaw": -0.005}, 0.07, ramp=0.01)["yaw"] == pytest.approx(-0.04)
    assert deadband_inverse({"yaw": 0.0}, 0.07)["yaw"] == 0.0
    assert deadband_inverse({"throttle": 0.02}, 0.07)["throttle"] == 0.02  # vertical group left alone


def test_deadband_inverse_is_the_closed_formula_bit_for_bit():
    # out = sign(e) min(1, |e| + d max(0, 1 - sum|others| / d) min(1, |e| / ramp)), others summed with sum()
    rng = np.random.default_rng(5)
    group = ("yaw", "forward", "lateral")
    for _ in range(2000):
        eff = {n: float(rng.normal(scale=rng.choice([0.01, 0.1]))) for n in group if rng.random() < 0.8}
        out = deadband_inverse(eff, 0.07, 0.01)
        for name, e in eff.items():
            other = sum(abs(eff.get(n) or 0.0) for n in group if n != name)
            add = 0.07 * max(0.0, 1.0 - other / 0.07) * min(1.0, abs(e) / 0.01)
            assert out[name] == min(1.0, abs(e) + add) * (1.0 if e > 0 else -1.0)
