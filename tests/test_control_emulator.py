"""ADRC flying the in-process emulator in MANUAL over MAVLink bytes: depth and yaw steps tracked."""

from __future__ import annotations

import math

import pytest

from lab.bench.control import EmulatorLoop, emulator_plants
from companion.control import AXES, make_controller
from companion.control.controller import wrap_pi


@pytest.fixture(scope="module")
def plants():
    return emulator_plants("bluerov2-heavy")


def fly(kind, plants, refs_after, *, settle_s=8.0, step_s=10.0):
    loop = EmulatorLoop({a: make_controller(kind, a, plants[a]) for a in AXES}, seed=3)
    loop.reset_controllers()
    heading = loop.measurements()["yaw"]
    refs = {"depth": 1.0, "yaw": heading, "roll": 0.0, "pitch": 0.0}
    loop.run_until(settle_s, refs)
    refs.update(refs_after(heading))
    loop.run_until(settle_s + step_s, refs)
    return loop, refs


@pytest.mark.parametrize("kind", ["pid", "ladrc", "nladrc"])
def test_depth_step_is_tracked(kind, plants):
    loop, refs = fly(kind, plants, lambda h: {"depth": 2.0})
    tr = loop.trace
    late = [d for t, d in zip(tr.t, tr.measurement["depth"]) if t > loop.time_s - 2.0]
    assert max(abs(d - 2.0) for d in late) < 0.05
    assert max(tr.measurement["depth"]) < 2.2


@pytest.mark.parametrize("kind", ["pid", "ladrc", "nladrc"])
def test_yaw_step_is_tracked_and_depth_held(kind, plants):
    loop, refs = fly(kind, plants, lambda h: {"yaw": wrap_pi(h + math.radians(45.0))})
    tr = loop.trace
    late = [i for i, t in enumerate(tr.t) if t > loop.time_s - 2.0]
    assert max(abs(wrap_pi(tr.measurement["yaw"][i] - refs["yaw"])) for i in late) < math.radians(3.0)
    assert max(abs(tr.measurement["depth"][i] - 1.0) for i in late) < 0.05
    assert max(abs(tr.measurement["roll"][i]) for i in late) < math.radians(3.0)
