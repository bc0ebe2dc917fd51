"""A campaign trial: planner + companion executor + in-process emulator in lockstep, one record."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from sitl_harness import REPO

from lab.campaign.trial import TrialSpec, polyline_distance, run_trial

SCENE = str(REPO / "missions/scene-2.toml")


@pytest.fixture(scope="module")
def flown():
    spec = TrialSpec(mission=SCENE, planner="astar", speed_m_s=0.8, current_ne_m_s=(0.1, 0.0), seed=1)
    return spec, run_trial(spec)


def test_an_auto_trial_on_the_paper_auv_reaches_the_goal_without_collision(flown):
    _, r = flown
    assert r.success, r.reason
    assert r.collisions == 0
    assert r.spec.vehicle == "paper-auv"
    assert r.mission_time_s > r.planned_length_m / 0.8 * 0.9  # cannot beat the cruise speed
    assert r.distance_m > r.planned_length_m * 0.95


def test_energy_and_power_come_from_the_battery_model(flown):
    _, r = flown
    assert r.energy_wh > 0
    assert r.avg_power_w == pytest.approx(r.energy_wh * 3600 / r.mission_time_s, rel=1e-3)


def test_a_trial_result_is_plain_picklable_data(flown):
    _, r = flown
    back = pickle.loads(pickle.dumps(r))
    assert back == r


def test_the_same_spec_gives_the_same_result(flown):
    spec, r = flown
    again = run_trial(spec)
    assert (again.mission_time_s, again.energy_wh, again.tracking_rms_m, again.flown_ne) == \
           (r.mission_time_s, r.energy_wh, r.tracking_rms_m, r.flown_ne)


def test_another_emulator_seed_gives_another_flight(flown):
    spec, r = flown
    other = run_trial(TrialSpec(**{**spec.__dict__, "seed": 2}))
    assert other.success
    assert (other.energy_wh, other.flown_ne) != (r.energy_wh, r.flown_ne)


def test_a_given_path_is_flown_instead_of_planning(flown):
    spec, r = flown
    from lab.campaign.trial import mission_for
    from companion.planning.registry import plan

    m = mission_for(SCENE, spec.vehicle)
    path = plan(m.safe_grid().grid, m.start, m.goal, "astar").path
    given = run_trial(TrialSpec(**{**spec.__dict__, "path": tuple(map(tuple, path)), "planner": "given"}))
    assert given.planned_ne == r.planned_ne
    assert given.success


def test_the_planner_keeps_the_gap_from_the_flown_vehicles_hull():
    from lab.campaign.trial import mission_for
    from companion.mission.spec import load_mission

    assert mission_for(SCENE, "paper-auv").vehicle_radius_m == pytest.approx(0.5 * np.hypot(0.65, 0.65))
    assert load_mission(SCENE).vehicle_radius_m == 0.37  # the file's BlueROV2 figure


def test_tracking_error_is_the_distance_to_the_planned_polyline():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    pts = np.array([[5.0, 1.0], [11.0, 5.0], [0.0, -2.0], [12.0, 12.0]])
    assert polyline_distance(pts, line) == pytest.approx([1.0, 1.0, 2.0, np.hypot(2, 2)])


def test_the_adrc_executor_flies_a_trial_too():
    r = run_trial(TrialSpec(mission=SCENE, planner="astar", executor="adrc", speed_m_s=0.8, seed=1))
    assert r.success, r.reason
    assert r.collisions == 0 and r.mission_time_s > 0


def test_at_1_5_m_s_a_waypoint_passed_at_corner_speed_counts_as_reached():
    # Before AC_WPNav's fast-waypoint rule the corner feed-forward held the vehicle 0.58 m beyond
    # the 0.5 m radius of the first item and the mission never went on.
    r = run_trial(TrialSpec(mission=str(REPO / "missions/scene-1.toml"), planner="astar", speed_m_s=1.5,
                            current_ne_m_s=(0.1, 0.05), seed=1, max_s=120))
    assert r.success, r.reason
    assert r.collisions == 0 and r.mission_time_s < r.planned_length_m / 0.8
