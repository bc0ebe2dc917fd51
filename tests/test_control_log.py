"""``/control/{axis}`` explains a flight: the shaped reference, the measurement, the ESO states,
the disturbance estimate and its effort, the effort before and after the limit and the saturated
flag are logged every step, and ``companion log plot`` draws them (control.png)."""

from __future__ import annotations

import math

import pytest
from exec_harness import Lockstep, route_for

from companion.executors.adrc import AdrcExecutor, AdrcSettings

SIMPLE = "missions/simple-20.toml"


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    from companion.recording.reader import open_log
    from companion.recording.recorder import Recorder

    route, spec = route_for(SIMPLE)
    ls = Lockstep(SIMPLE)
    ls.origin = spec.origin
    recorder = Recorder(tmp_path_factory.mktemp("log"), name="adrc")
    ex = AdrcExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                      adrc=AdrcSettings(), on_control=recorder.record_control)
    ls.start(ex)
    ls.run(12.0)
    recorder.close()
    return ex, recorder.path, open_log(recorder.path)


def test_every_step_logs_what_explains_it(logged):
    ex, _, log = logged
    rows = [m.json() for m in log.iter_messages(["/control/yaw"])]
    assert len(rows) == ex.steps
    last = rows[-1]
    for key in ("reference", "tracked_reference", "measurement", "eso", "disturbance", "disturbance_effort",
                "raw_output", "output", "saturated", "b0"):
        assert key in last, key
    z3, b0 = last["eso"][2], last["b0"]
    assert last["disturbance"] == z3 and last["disturbance_effort"] == pytest.approx(-z3 / b0)
    # b0 is scheduled with the forward effort: more in cruise than at rest
    assert max(r["b0"] for r in rows) > 1.5 * min(r["b0"] for r in rows)


def test_the_descent_saturates_the_depth_loop_and_the_log_says_so(logged):
    _, _, log = logged
    rows = [m.json() for m in log.iter_messages(["/control/depth"])]
    sat = [r for r in rows if r["saturated"]]
    assert all(abs(r["output"]) == pytest.approx(1.0) and abs(r["raw_output"]) > 1.0 for r in sat)
    assert all(r["output"] == r["raw_output"] for r in rows if not r["saturated"])
    assert all(math.isfinite(r["tracked_reference"]) for r in rows)


def test_log_plot_draws_the_efforts(logged, tmp_path):
    from companion.recording.plots import collect_series, plot_all

    _, path, log = logged
    written = plot_all(collect_series(log), tmp_path)
    assert tmp_path / "control.png" in written and (tmp_path / "control.png").stat().st_size > 10_000
