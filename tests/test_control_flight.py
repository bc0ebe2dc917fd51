"""The flown ADRC has no limit cycle: a lockstep ADRC flight of scene-2 on the full emulator
(thruster lag, deadband, saturation, sensor noise) holds yaw and roll within 1 degree peak to
peak on its steady legs and depth within +-2 cm once in hold.

Steady legs: 2 s windows (every 0.5 s) whose yaw reference moved less than 1.5 degrees over the
window and the 2 s before it, once depth has been held (the first 3 s with |depth error| < 2 cm,
the descent's ring-down done). Yaw and roll are the emulator's true attitude (sensor noise is not
the controller's), each window's linear trend removed (the line-of-sight reference creeps);
depth is the measured depth against its reference (the depth sensor's offset is not the loop's)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exec_harness import Lockstep, route_for

from companion.executors.adrc import AdrcExecutor, AdrcSettings
from companion.executors.base import ExecutorSettings

SCENE = "missions/scene-2.toml"
RATE_HZ = 50
WINDOW = 2 * RATE_HZ
HOP = RATE_HZ // 2
HOLD_S = 3.0
EULER = {"roll": 3, "yaw": 5}


def fly(adrc: AdrcSettings, seed: int) -> tuple[bool, dict[str, list[tuple[float, float, float]]]]:
    """Fly scene-2; per axis (t s, reference, value): true roll and yaw (rad), measured depth (m)."""
    route, spec = route_for(SCENE)
    ls = Lockstep(SCENE, seed=seed)
    ls.origin = spec.origin
    rows: dict[str, list] = {"yaw": [], "roll": [], "depth": []}

    def record(axis, reference, measurement, eso, output, detail=None):
        if axis in EULER:
            true = float(ls.emu.sim.eta[EULER[axis]])
            measurement += (true - measurement + math.pi) % (2.0 * math.pi) - math.pi  # the same branch
        if axis in rows:
            rows[axis].append((ls.now, reference, measurement))

    ex = AdrcExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                      settings=ExecutorSettings(mission_timeout_s=120.0), adrc=adrc, on_control=record)
    ls.start(ex)
    ls.run(120.0)
    return ex.outcome.success, rows


def steady_figures(rows) -> dict:
    """Worst yaw and roll peak-to-peak (deg) over the steady windows, worst |depth error| (m) in
    hold, and the number of windows."""
    t = np.array([r[0] for r in rows["yaw"]])
    yaw_ref = np.array([r[1] for r in rows["yaw"]])
    depth_err = np.array([r[2] - r[1] for r in rows["depth"]])
    held = np.abs(depth_err) < 0.02
    n_hold = int(HOLD_S * RATE_HZ)
    start = next((i for i in range(len(held) - n_hold) if held[i:i + n_hold].all()), None)
    if start is None:  # depth never held: no steady leg to judge
        return {"yaw": math.nan, "roll": math.nan, "depth_m": float(np.max(np.abs(depth_err))), "windows": 0}
    start += n_hold
    worst = {"yaw": 0.0, "roll": 0.0}
    depth_worst = float(np.max(np.abs(depth_err[start:])))
    windows = 0
    x = np.arange(WINDOW)
    for j in range(max(start, WINDOW), len(t) - WINDOW, HOP):
        if math.degrees(np.ptp(yaw_ref[j - WINDOW:j + WINDOW])) > 1.5:
            continue
        windows += 1
        for axis in worst:
            y = np.array([r[2] for r in rows[axis][j:j + WINDOW]])
            y = y - np.polyval(np.polyfit(x, y, 1), x)
            worst[axis] = max(worst[axis], math.degrees(float(np.ptp(y))))
    return {**worst, "depth_m": depth_worst, "windows": windows}


@pytest.mark.parametrize("controller, seed", [("ladrc", 1), ("ladrc", 2), ("nladrc", 1)])
def test_a_lockstep_adrc_flight_of_scene_2_has_no_limit_cycle(controller, seed):
    ok, rows = fly(AdrcSettings(controller=controller), seed)
    f = steady_figures(rows)
    assert ok
    assert f["windows"] >= 6, f  # enough steady flight to judge
    assert f["yaw"] < 1.0 and f["roll"] < 1.0, f
    assert f["depth_m"] <= 0.02, f
