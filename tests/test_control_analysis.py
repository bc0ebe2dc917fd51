"""The bench's loop analysis (companion.control.analysis) agrees with a closed-loop simulation of
the identified model: the real controller objects stepped at 50 Hz against the model simulated
finely (thruster lag, delay, zero-order hold). At the gain margin the loop turns from decaying to
growing; at the peak-sensitivity frequency a measurement disturbance comes out Ms times larger;
and the equal-robustness design lands every controller on the same Ms and noise gain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control import make_controller
from companion.control.analysis import LoopModel, design_equal, make_designed, margins, noise_gain

H = 0.02
SUB = 20
YAW = LoopModel(k=50.0, a=1.65, tau=0.068, delay=0.012)  # the bench's yaw model in cruise (rounded)
ROLL = LoopModel(k=40.6, a=2.78, c=26.6, tau=0.08)


def closed_loop(controller, model: LoopModel, seconds: float, *, gain: float = 1.0, kick: float = 0.0,
                disturbance=None) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) of the loop: ``controller.update(0, y + d)`` every H s, the model (its gain times
    ``gain``) simulated in SUB exact steps per period; ``kick``: an initial output offset;
    ``disturbance(t)``: added to the measurement (what the sensitivity function acts on)."""
    from scipy import signal

    hf = H / SUB
    den = np.polymul([1.0, model.a, model.c], [model.tau, 1.0])
    a, b, c, d, _ = signal.cont2discrete(signal.tf2ss([model.k * gain], den), hf, method="zoh")
    x = np.zeros(a.shape[0])
    delay = int(round(model.delay / hf))
    queue = [0.0] * delay
    controller.reset(0.0)
    y = kick
    ts, ys = [], []
    n = int(seconds / H)
    for k in range(n):
        t = k * H
        dist = disturbance(t) if disturbance else 0.0
        u = controller.update(0.0, y + kick + dist, H)
        for _ in range(SUB):
            queue.append(u)
            x = a @ x + b[:, 0] * queue.pop(0)
        y = float(c[0] @ x)
        ts.append(t)
        ys.append(y + kick + dist)
    return np.array(ts), np.array(ys)


def _envelope_growth(y: np.ndarray) -> float:
    """The last third's peak over the middle third's (the first third holds the kick's transient)."""
    third = len(y) // 3
    return float(np.max(np.abs(y[2 * third:])) / np.max(np.abs(y[third:2 * third])))


@pytest.mark.parametrize("kind, model, axis", [("ladrc", YAW, "yaw"), ("pid", YAW, "yaw"), ("ladrc", ROLL, "roll")])
def test_the_gain_margin_is_where_the_loop_starts_to_grow(kind, model, axis):
    def controller():
        return make_designed(kind, axis, model.k, 2.0, 5.0 if kind != "pid" else 10.0)

    m = margins(controller(), model, H)
    assert 2.0 < m.gain_margin_db < 20.0
    g = 10.0 ** (m.gain_margin_db / 20.0)
    kick = 1e-7  # small: a loop that grows into its output limit stops growing
    _, below = closed_loop(controller(), model, 45.0, gain=0.85 * g, kick=kick)
    _, above = closed_loop(controller(), model, 45.0, gain=1.15 * g, kick=kick)
    assert _envelope_growth(below) < 0.8 and np.max(np.abs(below)) < 10.0 * kick
    assert np.max(np.abs(above)) > 1e3 * kick


@pytest.mark.parametrize("kind", ["ladrc", "nladrc", "pid"])
def test_a_disturbance_at_the_peak_frequency_comes_out_ms_times_larger(kind):
    c = make_designed(kind, "yaw", YAW.k, 1.5, 5.0 if kind != "pid" else 5.0)
    m = margins(c, YAW, H)
    amp = 1e-3  # inside the nonlinear ADRC's fal linear zones
    w = m.ms_rad_s
    t, y = closed_loop(c, YAW, 40.0, disturbance=lambda t: amp * math.sin(w * t))
    late = t > 20.0
    # the measured output's fundamental at w (a least-squares sine fit over the steady part)
    basis = np.column_stack([np.sin(w * t[late]), np.cos(w * t[late])])
    coef, *_ = np.linalg.lstsq(basis, y[late], rcond=None)
    assert math.hypot(*coef) / amp == pytest.approx(m.ms, rel=0.05)


def test_the_equal_robustness_design_gives_every_controller_the_same_ms_and_noise_gain():
    ref = design_equal("ladrc", "yaw", YAW, H, 1.6, None)
    for kind in ("pid", "nladrc"):
        d = design_equal(kind, "yaw", YAW, H, 1.6, ref.noise_gain)
        assert d.margins.ms == pytest.approx(1.6, abs=0.01)
        assert d.noise_gain == pytest.approx(ref.noise_gain, rel=0.02)
        c = make_designed(kind, "yaw", YAW.k, d.bandwidth, d.shape)
        assert noise_gain(c, H) == pytest.approx(d.noise_gain, rel=0.02)  # a finer grid


def test_a_scheduled_b0_is_what_the_analysis_sees():
    c = make_controller("ladrc", "yaw", None, b0=YAW.k)
    before = margins(c, YAW, H).ms
    c.schedule_b0(2.0 * YAW.k)
    assert margins(c, YAW, H).ms < before  # half the loop gain
