"""The same trial as real processes (emulator child on loopback UDP, the companion's run loop here)
gives the same outcome as the lockstep trial.

Tolerances, from what differs between the two ways (see lab/campaign/processes.py): the
frames' wall-clock latency, which a speed-up multiplies into vehicle time, and the disarmed wait
before the companion connects, which shifts the seeded sensor noise and current. AUTO closes its
loops inside the emulator, so only the mission start moves: mission time within 3 % and energy
within 5 % (measured: 0.3-0.7 %). ADRC closes its loops over the link, at a speed-up of 2 here:
mission time within 5 % and tracking error within 5 cm, but not energy. Its energy follows the
scheduler: on this 2-core machine at load 8-10 the same ADRC flight measured 1.72 Wh in lockstep
and 1.72-1.89 Wh at real time, 1.75-2.60 Wh at 2x and 2.83 Wh at 10x over UDP: each wall-clock
stall of the companion is a late control step, and ADRC converts jitter into thrust.
Collisions and dangerous passes must be equal both ways. (Through the door in the wall, at load
8-10, an ADRC flight over UDP once made a dangerous pass the lockstep flight did not: its jitter
also moves the hull; the ADRC trial here flies in open water.)
"""

from __future__ import annotations

import pickle

import pytest
from mission_helpers import scene2_leg

from lab.campaign.processes import VehicleClock, run_trial_processes
from lab.campaign.trial import TrialSpec, run_trial

pytestmark = pytest.mark.timeout(300)  # emulator children at a bounded speed-up, on a loaded machine


def _mission(tmp_path_factory, goal: tuple[int, int]) -> str:
    """scene-2's pool with another goal cell (a short flight from the same start)."""
    return scene2_leg(tmp_path_factory.mktemp("mission"), goal=goal, name="short")


def _both(mission, speedup, **kw):
    spec = TrialSpec(mission=mission, planner="astar", current_ne_m_s=(0.1, 0.05), seed=1, **kw)
    return run_trial(spec), run_trial_processes(spec, speedup=speedup)


@pytest.fixture(scope="module")
def auto_fast(tmp_path_factory):
    """Through the door in the wall (one turn, ~14 m, hull gaps near the danger gap) at 1.5 m/s."""
    return _both(_mission(tmp_path_factory, (5, 30)), 10.0, speed_m_s=1.5)


@pytest.fixture(scope="module")
def adrc_slow(tmp_path_factory):
    """In open water (~9 m): near an obstacle, ADRC's jitter over UDP can also add a dangerous pass."""
    return _both(_mission(tmp_path_factory, (6, 18)), 2.0, speed_m_s=0.8, executor="adrc")


def _same_outcome(a, b, time_rel):
    assert a.success and b.success, (a.reason, b.reason)
    assert (b.collisions, b.dangerous_passes) == (a.collisions, a.dangerous_passes)
    assert b.mission_time_s == pytest.approx(a.mission_time_s, rel=time_rel)
    assert b.planned_ne == a.planned_ne


def test_auto_over_udp_gives_the_lockstep_outcome(auto_fast):
    a, b = auto_fast
    _same_outcome(a, b, time_rel=0.03)
    assert b.energy_wh == pytest.approx(a.energy_wh, rel=0.05)


def test_adrc_over_udp_gives_the_lockstep_outcome_but_for_energy(adrc_slow):
    a, b = adrc_slow
    _same_outcome(a, b, time_rel=0.05)
    assert b.tracking_rms_m == pytest.approx(a.tracking_rms_m, abs=0.05)


def test_a_process_trial_measures_the_flight_from_the_ground_truth(auto_fast):
    a, b = auto_fast
    assert b.tracking_rms_m == pytest.approx(a.tracking_rms_m, abs=0.05)
    assert b.distance_m >= b.planned_length_m * 0.95
    assert len(b.flown_ne) == pytest.approx(len(a.flown_ne), rel=0.1)  # 5 Hz of true positions, arming to end
    assert pickle.loads(pickle.dumps(b)) == b


def test_the_companion_clock_follows_the_vehicle_and_never_steps_back():
    class State:
        time_boot_ms = 0

    wall = [100.0]
    clock = VehicleClock(10.0, max_ahead_s=1.0, wall=lambda: wall[0])
    clock.state = State()
    wall[0] += 0.5
    assert clock() == pytest.approx(5.0)  # before any frame: scaled wall time
    State.time_boot_ms = 2000  # first frame: the vehicle's time plus the offset that keeps 5.0
    assert clock() == pytest.approx(5.0)
    wall[0] += 0.05
    assert clock() == pytest.approx(5.5)  # between frames: at the speed-up
    wall[0] += 10.0
    assert clock() == pytest.approx(6.0)  # a stalled vehicle: at most 1 s ahead of its last frame
    State.time_boot_ms = 2500
    assert clock() == pytest.approx(6.0)  # the vehicle catches up: no step back
    State.time_boot_ms = 4000
    assert clock() == pytest.approx(7.0)
