"""The emulator's pacing (sitl.pacing): vehicle time against the wall clock, and what a stall does.
Pure: the times are plain numbers. The real-process case (a SIGSTOPped emulator, the companion's
overrides resuming) is tests/test_companion_e2e.py."""

from __future__ import annotations

import math

import pytest

from sitl.pacing import MAX_LAG_S, Pacer

DT = 0.01  # one control period of vehicle time (s)


def _burst(p: Pacer, wall: float, sim: float) -> float:
    """Vehicle time after stepping as the server loop does (step, then ask) while the wall clock
    stands at ``wall`` (steps cost nothing): where the loop first sleeps."""
    for _ in range(10_000):
        sim += DT
        if p.wait_s(wall, sim) > 0:
            return sim
    raise AssertionError("the loop never sleeps")


def test_on_time_the_loop_sleeps_one_period_of_wall_clock():
    p = Pacer(5.0)
    p.start(100.0, 0.0)
    assert p.wait_s(100.0, DT) == pytest.approx(DT / 5.0)


def test_a_short_delay_is_caught_up_in_full():
    p = Pacer(5.0)
    p.start(0.0, 0.0)
    sim = _burst(p, 0.05, 0.0)  # 50 ms late: 0.25 s of vehicle time owed
    assert sim == pytest.approx(0.25, abs=1.5 * DT) and p.dropped_s == 0.0


def test_a_long_stall_is_not_replayed_as_a_burst_of_vehicle_time():
    p = Pacer(5.0)
    p.start(0.0, 0.0)
    sim = _burst(p, 0.0, 0.0)
    # Stopped for 2 s of wall clock (10 s of vehicle time): only MAX_LAG_S of wall clock is caught up.
    after = _burst(p, 2.0, sim)
    assert after - sim == pytest.approx(MAX_LAG_S * 5.0 + DT, abs=1.5 * DT)  # + the step that found the stall
    assert p.dropped_s == pytest.approx(2.0 - MAX_LAG_S, abs=DT)
    # ... and then the vehicle runs paced again: the next period waits its share of wall clock.
    assert p.wait_s(2.0, after + DT) > 0


def test_unpaced_never_waits():
    p = Pacer(math.inf)
    p.start(0.0, 0.0)
    assert not p.paced and p.wait_s(0.0, 1e6) == 0.0
