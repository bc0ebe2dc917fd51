"""Issue 10 over lossy links: a parameter fetch through the companion, GUIDED and ADRC flights, a
second AUTO mission after the first, and the soak's table (real processes on loopback through the
seeded fault proxy; every number asserted comes from the run)."""

from __future__ import annotations

import pytest
from exec_harness import Lockstep, distance_ne, route_for
from mission_helpers import scene2_leg

from lab.bench import reliability as rb
from companion.executors.auto import AutoExecutor
from companion.executors.base import ExecutorSettings
from companion.mavlink.link import mavlink as M
from companion.mavlink.param_fetch import ParamFetch
from companion.vehicle_state import MODES

SCENE = "missions/scene-2.toml"  # 25 m through the door (simple-20: 71 m, the same two missions in 3x the steps)


def _param_value(name: str, index: int, count: int = 3):
    msg = M.MAVLink_param_value_message(name.encode(), 1.0, M.MAV_PARAM_TYPE_REAL32, count, index)
    msg._header = M.MAVLink_header(msg.id, srcSystem=1, srcComponent=1)
    return msg


def test_param_fetch_asks_for_the_missing_indices_once_the_stream_is_quiet():
    f = ParamFetch(target_system=1, target_component=1, idle_s=1.0)
    (first,) = f.start(0.0)
    assert first.get_type() == "PARAM_REQUEST_LIST"
    f.on_message(_param_value("A", 0), 0.1)
    f.on_message(_param_value("C", 2), 0.2)
    assert f.on_tick(0.5) == []                      # still streaming
    (ask,) = f.on_tick(1.3)
    assert ask.get_type() == "PARAM_REQUEST_READ" and ask.param_index == 1
    f.on_message(_param_value("B", 1), 1.4)
    assert f.done and f.error is None and f.values == {"A": 1.0, "B": 1.0, "C": 1.0}


def test_param_fetch_gives_up_after_its_rounds_without_progress():
    f = ParamFetch(target_system=1, target_component=1, idle_s=1.0, retries=2)
    f.start(0.0)
    sent = [m for t in range(1, 10) for m in f.on_tick(float(t))]
    assert [m.get_type() for m in sent] == ["PARAM_REQUEST_LIST"] * 2
    assert f.done and "gave up" in f.error


def test_a_full_parameter_fetch_through_the_companion_completes_at_10_percent_loss():
    row, got = rb.param_fetch_trial(loss=0.1, seed=2)
    assert row.failures == [] and row.completed == 1 and row.crashes == 0
    assert got["count"] > 50 and sorted(got["by_index"]) == list(range(got["count"]))
    assert got["values"]["WPNAV_SPEED"] == pytest.approx(100.0)
    assert row.details["read requests"] > 0       # the gaps were filled by index ...
    by_name = got["by_name"]                      # ... and one was read by name
    assert by_name.param_id == "WPNAV_SPEED" and got["by_index"][by_name.param_index] == "WPNAV_SPEED"
    assert row.dropped > 0                        # the loss was real, both links


@pytest.fixture(scope="module")
def door_leg(tmp_path_factory) -> str:
    """scene-2 from 5 m west of the wall through its door to 4 m east of it (14 m of waypoint line
    instead of 25 m: the same turn through the door in about half the vehicle seconds)."""
    return scene2_leg(tmp_path_factory.mktemp("mission"), (12, 14), (12, 33), "door")


@pytest.mark.parametrize("execute", ["guided", "adrc"])
def test_flights_reach_the_goal_at_10_percent_loss_between_companion_and_autopilot(execute, door_leg):
    row, got = rb.flight_trial(execute, loss=0.1, seed=1, mission=door_leg)
    assert row.completed == 1 and row.crashes == 0, (row.failures, got["lines"][-5:])
    assert got["goal_distance_m"] < 1.5 and got["summary"]["collisions"] == 0
    assert row.dropped > 0 and got["companion"].router.counters()["links"]["master"]["lost"] > 0


def test_a_second_auto_mission_after_one_that_ended_in_auto_is_flown():
    # ArduSub ignores DO_SET_MODE AUTO and MISSION_START while in AUTO: the executor must leave AUTO first.
    route, spec = route_for(SCENE, auto_items=True)
    ls = Lockstep(SCENE)
    ls.origin = spec.origin
    settings = ExecutorSettings(mission_timeout_s=200.0)
    for n in range(2):
        ex = AutoExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                          settings=settings)
        ls.start(ex)
        ls.run(240.0)
        assert ex.outcome is not None and ex.outcome.success, (n, ex.outcome)
        assert ls.state.custom_mode == MODES["AUTO"]
        assert distance_ne((ls.state.north_m, ls.state.east_m), route.goal_ned) < 2.0


def test_memory_growth_compares_the_last_quarter_with_the_first():
    samples = [(float(t), 100) for t in range(8)] + [(float(t), 110) for t in range(8, 16)]
    assert rb.growth(samples) == pytest.approx(0.10)
    assert rb.growth(samples[:5]) is None


def test_a_short_soak_prints_a_row_made_of_the_runs_numbers(tmp_path, door_leg):
    # 3x: the GCS failsafe (5 s) then tolerates a 1.7 s stall of a process on a loaded test machine.
    # Through the door and back (two ~20 s legs) rather than scene-2's 25 m legs: the same turns, the
    # second goal sent by the GCS, in ~2/3 of the wall time.
    r = rb.soak(vehicle_s=40.0, speedup=3.0, loss=0.02, seed=0, log_dir=tmp_path, sample_s=0.2, mission=door_leg)
    assert r.crashes == 0, r.crash_notes
    assert r.missions_attempted >= 2 and r.missions_completed == r.missions_attempted, r.failures
    assert r.vehicle_s >= 40.0
    assert r.log["ok"], r.log["notes"]
    assert r.log["missions_logged"] >= r.missions_attempted and r.log["frames_logged"] > 1000
    assert r.proxy.up.dropped + r.proxy.down.dropped > 0
    assert all(len(s) >= 8 for s in r.rss.values()), {k: len(v) for k, v in r.rss.items()}
    row = rb.soak_row(r, 0.02)
    line = rb.format_row(row)
    assert f"{r.missions_completed}/{r.missions_attempted}" in line and "complete" in line
    assert f"{row.dropped}/{row.delivered}" in line.replace(" ", "")
    for name, g in r.growth().items():
        assert f"{name} {g:+.1%}" in row.memory


def test_the_security_table_runs_its_probes_and_counts_what_did_not_hold(capsys):
    """Three quick probes of ``--table security`` (the others are what the e2e tests check)."""
    from lab.bench.security import SecurityRow, dev_zero_map, huge_datagram, print_security_table, udpout_forgery

    rows = []
    for probe in (udpout_forgery, huge_datagram, dev_zero_map):
        result, held = probe()
        rows.append(SecurityRow(probe.__name__, result, held, 0.0))
    assert all(r.held is not False for r in rows), rows
    assert "64 frames taken" in rows[1].result
    rows.append(SecurityRow("a probe that failed", "x", False, 0.0))
    assert print_security_table(rows) == 1
    assert "NO" in capsys.readouterr().out
