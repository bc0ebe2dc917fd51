"""The control bench's step figures on a known response, and its bad-input handling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lab.bench.control import iae, step_metrics
from companion.cli import main


def test_step_metrics_of_a_critically_damped_response():
    wc = 2.0
    t = np.arange(0.0, 40.0, 0.02)
    tau = np.clip(t - 10.0, 0.0, None)
    y = 2.0 + 1.0 * (1.0 - (1.0 + wc * tau) * np.exp(-wc * tau))
    m = step_metrics(list(t), list(y), 2.0, 3.0, 10.0, 20.0)
    assert m["overshoot_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["settling_s"] == pytest.approx(5.834 / wc, abs=0.03)
    assert m["rise_s"] == pytest.approx(3.358 / wc, abs=0.03)  # 10-90 % of 1 - (1 + x) e^-x
    assert m["iae_step"] == pytest.approx(2.0 / wc, rel=0.02)  # integral of (1 + x) e^-x / wc


def test_iae_wraps_angles():
    t = [0.0, 0.5, 1.0, 1.5]
    y = [math.pi - 0.1] * 4
    assert iae(t, y, -math.pi + 0.1, 0.0, 2.0, angle=True) == pytest.approx(0.2 * 4 * 0.5)


def test_unknown_vehicle_is_a_one_line_error(capsys):
    assert main(["bench", "control", "--vehicle", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0]


def test_a_peak_sensitivity_of_one_or_less_is_refused(capsys):
    assert main(["bench", "control", "--ms", "0.9"]) == 2
    assert "--ms" in capsys.readouterr().err


def test_the_benchs_disturbance_reaches_the_plant():
    from companion.control import AXES, make_controller
    from companion.control.vehicles import vehicle_control
    from lab.bench.control import fly, window_iae

    plants = vehicle_control("bluerov2-heavy").plants()
    f = fly("yaw", "pid", "cop_moment", {a: make_controller("pid", a, plants[a]) for a in AXES}, seed=0,
            vehicle="bluerov2-heavy")
    assert f.trace.t[-1] > f.disturbed_s + 19.0
    assert window_iae(f, "yaw", f.disturbed_s) > 3.0 * window_iae(f, "yaw", f.hold_s)
