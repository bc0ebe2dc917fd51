"""Controllers against theory on ideal plants y'' = b0 u + d (exact ZOH discretisation, no delay)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control import (PID, Controller, LinearADRC, LinearAdrcGains, NonlinearADRC, NonlinearAdrcGains, PidGains,
                               make_controller)
from companion.control.ladrc import eso_gains
from companion.errors import ControlError

H = 0.005     # s, controller and plant step
WC = 2.0      # rad/s
WO = 20.0     # rad/s (10 wc, as the notes suggest for this test)


def simulate(ctrl, *, b0: float, t_end: float, reference=lambda t: 1.0, disturbance=lambda t: 0.0, h: float = H,
             y0: float = 0.0, wrap: bool = False):
    """Double integrator with the input held over each step; returns t, y, u, z3 arrays."""
    y, v = y0, 0.0
    ctrl.reset(y0)
    ts, ys, us, ds = [], [], [], []
    for k in range(int(round(t_end / h))):
        t = k * h
        meas = (y + math.pi) % (2 * math.pi) - math.pi if wrap else y
        u = ctrl.update(reference(t), meas, h)
        a = b0 * u + disturbance(t)
        y += v * h + 0.5 * a * h * h
        v += a * h
        ts.append(t + h), ys.append(y), us.append(u), ds.append(ctrl.disturbance)
    return np.array(ts), np.array(ys), np.array(us), np.array(ds)


def settling_time(t, y, final: float, band: float = 0.02) -> float:
    outside = np.nonzero(np.abs(y - final) > band * abs(final))[0]
    return float(t[outside[-1] + 1]) if len(outside) else 0.0


def ladrc(b0: float, **kw) -> LinearADRC:
    return LinearADRC(LinearAdrcGains(b0=b0, wc=WC, wo=WO, output_limit=kw.pop("output_limit", 100.0), **kw))


def test_discrete_eso_error_poles_all_at_exp_minus_wo_h():
    h, wo = 0.02, 15.0
    l1, l2, l3 = eso_gains(wo, h)
    phi = np.array([[1, h, h * h / 2], [0, 1, h], [0, 0, 1]])
    c = np.array([[1.0, 0.0, 0.0]])
    a = (np.eye(3) - np.array([[l1], [l2], [l3]]) @ c) @ phi
    beta = math.exp(-wo * h)
    assert np.allclose(np.poly(a), np.poly([beta, beta, beta]), atol=1e-9)


def test_ladrc_exact_b0_gives_the_designed_closed_loop():
    from scipy import signal  # here, not at collection: scipy.signal takes ~1 s to import in every worker

    t, y, _, _ = simulate(ladrc(3.0), b0=3.0, t_end=8.0)
    _, y_ideal = signal.step(signal.TransferFunction([WC * WC], [1.0, 2 * WC, WC * WC]), T=t)
    # tolerances: 2 % of the step on the trajectory, 5 % on the 2 % settling time, < 1 % overshoot
    assert np.max(np.abs(y - y_ideal)) < 0.02
    ts_ideal = settling_time(t, y_ideal, 1.0)
    assert ts_ideal == pytest.approx(5.834 / WC, rel=0.01)  # the analytic value, as a check of scipy
    assert settling_time(t, y, 1.0) == pytest.approx(ts_ideal, rel=0.05)
    assert (y.max() - 1.0) * 100.0 < 1.0


def test_ladrc_rejects_a_step_disturbance_and_estimates_it():
    d = -2.5
    t, y, u, z3 = simulate(ladrc(3.0), b0=3.0, t_end=10.0, reference=lambda t: 0.0,
                           disturbance=lambda t: d if t >= 4.0 else 0.0)
    late = t > 8.0
    assert np.max(np.abs(y[late])) < 1e-3
    assert np.max(np.abs(z3[late] - d)) < 0.01 * abs(d)
    assert np.allclose(u[late], -d / 3.0, atol=1e-3)
    # the estimate converges at the observer's pace, long before the controller's
    assert abs(z3[np.searchsorted(t, 4.0 + 8.0 / WO)] - d) < 0.1 * abs(d)


@pytest.mark.parametrize("b0_error", [-0.5, 1.0])
def test_ladrc_stays_stable_with_b0_off(b0_error):
    b0_true = 3.0
    c = ladrc(b0_true * (1.0 + b0_error))
    t, y, _, _ = simulate(c, b0=b0_true, t_end=20.0, disturbance=lambda t: 1.0 if t >= 10.0 else 0.0)
    assert np.all(np.isfinite(y))
    assert np.max(np.abs(y[(t > 8.0) & (t < 10.0)] - 1.0)) < 0.01
    assert np.max(np.abs(y[t > 18.0] - 1.0)) < 0.01
    assert y.max() < 1.5


def test_saturated_ladrc_feeds_the_observer_the_applied_input():
    c = ladrc(1.0, output_limit=0.5)
    t, y, u, z3 = simulate(c, b0=1.0, t_end=12.0, reference=lambda t: 10.0)
    assert np.max(np.abs(u)) <= 0.5 + 1e-12
    assert np.max(np.abs(u[: int(1.0 / H)])) == pytest.approx(0.5)
    # no disturbance acts: an observer fed the applied input keeps f ~ 0 while saturated
    assert np.max(np.abs(z3)) < 0.05


def test_shaped_reference_obeys_its_speed_and_acceleration_limits():
    c = ladrc(1.0, rate_limit=0.5, accel_limit=1.0)
    refs = []
    c.reset(0.0)
    for _ in range(2000):
        c.update(2.0, 0.0, 0.01)
        refs.append(c.snapshot().tracked_reference)
    r = np.array([0.0] + refs)
    v = np.diff(r) / 0.01
    assert np.max(np.abs(v)) <= 0.5 + 1e-9
    assert np.max(np.abs(np.diff(v) / 0.01)) <= 1.0 + 1e-6
    assert r.max() <= 2.0 + 1e-12 and r[-1] == pytest.approx(2.0)


@pytest.mark.parametrize("kind", ["pid", "ladrc", "nladrc"])
def test_reset_is_bumpless(kind):
    c = make_controller(kind, "depth")
    c.reset(1.3, output=0.15)
    assert c.update(1.3, 1.3, 0.02) == pytest.approx(0.15, abs=1e-9)


@pytest.mark.parametrize("kind", ["pid", "ladrc", "nladrc"])
def test_yaw_takes_the_short_way_across_pi(kind):
    c = make_controller(kind, "yaw")
    c.reset(math.radians(179.0))
    u = [c.update(math.radians(-179.0), math.radians(179.0), 0.02) for _ in range(5)]
    assert min(u) > 0.0  # +2 degrees (clockwise), not -358
    moved = (c.snapshot().tracked_reference - math.radians(179.0) + math.pi) % (2 * math.pi) - math.pi
    assert 0.0 < moved <= math.radians(2.0) + 1e-12


@pytest.mark.parametrize("kind", ["ladrc", "nladrc"])
def test_yaw_through_the_wrap_matches_the_unwrapped_run(kind):
    def run(wrap):
        c = make_controller(kind, "yaw", output_limit=1.0)
        ref = math.radians(175.0) + math.radians(20.0)
        return simulate(c, b0=36.0, t_end=6.0, reference=lambda t: ref if wrap else ref, y0=math.radians(175.0),
                        wrap=wrap, h=0.02)
    _, y_plain, u_plain, _ = run(False)
    _, y_wrap, u_wrap, _ = run(True)
    assert np.allclose(u_plain, u_wrap, atol=1e-9)
    assert y_wrap[-1] == pytest.approx(math.radians(195.0), abs=1e-3)


def test_nladrc_tracks_a_step_and_rejects_a_disturbance():
    g = NonlinearAdrcGains(b0=3.0, wc=WC, wo=WO, r0=2.0, rate_limit=None, output_limit=100.0, delta_eso=0.05,
                           delta1=0.05, delta2=0.1)
    d = 1.5
    t, y, _, z3 = simulate(NonlinearADRC(g), b0=3.0, t_end=20.0, disturbance=lambda t: d if t >= 10.0 else 0.0)
    assert np.max(np.abs(y[(t > 8.0) & (t < 10.0)] - 1.0)) < 0.01
    assert y.max() < 1.10  # Han's law has no feed-forward of the TD's bang-bang acceleration
    assert np.max(np.abs(y[t > 18.0] - 1.0)) < 0.005
    assert abs(z3[-1] - d) < 0.02 * d


def test_nladrc_with_the_fhan_law_tracks_a_step():
    g = NonlinearAdrcGains(b0=3.0, wc=WC, wo=WO, r0=2.0, nlsef="fhan", fhan_c=0.5, fhan_h1_s=0.2,
                           output_limit=1.0)
    t, y, _, _ = simulate(NonlinearADRC(g), b0=3.0, t_end=10.0)
    assert np.max(np.abs(y[t > 8.0] - 1.0)) < 0.01


def test_pid_has_ac_pid_integrator_limits_and_anti_windup():
    pid = PID(PidGains(kp=0.1, ki=10.0, imax=0.3, filt_d_hz=0.0, output_limit=0.5))
    pid.reset(0.0)
    for _ in range(100):
        out = pid.update(1.0, 0.0, 0.01)
    assert pid.integrator == pytest.approx(0.3) and out == pytest.approx(0.4)
    pid = PID(PidGains(kp=1.0, ki=1.0, imax=10.0, output_limit=0.5))
    pid.reset(0.0)
    for _ in range(300):
        pid.update(2.0, 0.0, 0.01)  # saturated: P alone is 2 > 0.5, so I must not grow
    assert pid.integrator == pytest.approx(1.0 * 2.0 * 0.01)  # only the first step, before the limit was seen


def test_pid_matches_its_formula_on_a_known_sequence():
    pid = PID(PidGains(kp=2.0, ki=0.5, kd=0.1, ff=0.0, imax=5.0, filt_d_hz=0.0, output_limit=100.0))
    pid.reset(0.0)
    first = pid.update(1.0, 0.0, 0.1)   # reset step: D = 0, I = ki e dt
    assert first == pytest.approx(2.0 * 1.0 + 0.5 * 1.0 * 0.1)
    second = pid.update(1.0, 0.5, 0.1)  # e = 0.5, de/dt = -5
    assert second == pytest.approx(2.0 * 0.5 + (0.05 + 0.025) + 0.1 * -5.0)


def test_pid_depth_defaults_track_a_step_on_the_ideal_plant():
    t, y, _, _ = simulate(make_controller("pid", "depth"), b0=3.5, t_end=30.0, h=0.02)
    assert np.max(np.abs(y[t > 25.0] - 1.0)) < 0.02


@pytest.mark.parametrize("bad", [dict(b0=0.0, wc=1.0, wo=5.0), dict(b0=1.0, wc=-1.0, wo=5.0),
                                 dict(b0=1.0, wc=1.0, wo=math.nan)])
def test_bad_ladrc_gains_are_refused(bad):
    with pytest.raises(ControlError):
        LinearAdrcGains(**bad)


@pytest.mark.parametrize("kind", ["pid", "ladrc", "nladrc"])
def test_a_non_finite_input_gives_neutral_and_keeps_the_state(kind):
    c = make_controller(kind, "depth")
    assert isinstance(c, Controller)
    c.reset(2.0, output=0.1)
    before = c.snapshot(), c.disturbance
    assert c.update(2.0, math.nan, 0.02) == 0.0
    assert c.update(math.inf, 2.0, 0.02) == 0.0
    assert (c.snapshot(), c.disturbance) == before
    assert c.update(2.0, 2.0, 0.02) == pytest.approx(0.1, abs=1e-9)


def test_bad_dt_and_axis_are_refused():
    with pytest.raises(ControlError, match="dt"):
        make_controller("ladrc", "yaw").update(0.0, 0.0, 0.0)
    with pytest.raises(ControlError, match="axis"):
        make_controller("pid", "surge")
    with pytest.raises(ControlError, match="controller"):
        make_controller("lqr", "yaw")


@pytest.mark.parametrize("kind", ["ladrc", "nladrc"])
def test_snapshot_describes_the_last_step_however_late_it_is_asked_for(kind):
    c = make_controller(kind, "yaw")
    c.reset(3.0)
    out = c.update(-3.0, 3.1, 0.02)
    z = c.state
    c.update(-3.0, 3.12, 0.02)  # asked for only after a second step: it is that step's
    snap = c.snapshot()
    assert snap.eso == c.state != z and snap.measurement == 3.12 and snap.reference == -3.0
    assert -math.pi <= snap.tracked_reference < math.pi and snap.output != out
    assert c.snapshot() is snap  # built once per step
