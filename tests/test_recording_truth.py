"""The emulator's ground-truth MCAP (sitl/truth_log.py) with the real simulation."""

from __future__ import annotations

import numpy as np
import pytest

from companion.recording.reader import open_log
from sitl.environment import EnvironmentParams
from sitl.simulation import Simulation
from sitl.truth_log import TruthLogger
from sitl.vehicle import bluerov2_heavy


def test_truth_log_samples_pose_state_and_summary(tmp_path):
    sim = Simulation(bluerov2_heavy(), EnvironmentParams(), np.random.default_rng(1), depth_m=1.0)
    t = [1_700_000_000_000_000_000]
    logger = TruthLogger.open(tmp_path, rate_hz=10.0, clock=lambda: t[0])
    pwm = [1500.0] * sim.n_thrusters
    pwm[0] = pwm[1] = 1700.0  # some thrust so the vehicle moves
    samples = 0
    for _ in range(400):  # 1 s of simulation at 400 Hz
        sim.step(pwm)
        t[0] += 2_500_000
        samples += logger.maybe_record(sim)
    logger.close(sim.summary())
    log = open_log(logger.path)
    assert logger.path.name.endswith("-sitl-truth.mcap")
    states = [m.json() for m in log.iter_messages(["/truth/state"])]
    assert len(states) == samples and 9 <= samples <= 11
    last = states[-1]
    assert last["time_s"] == pytest.approx(sim.time_s, abs=0.1)
    assert len(last["thrust_n"]) == sim.n_thrusters and last["power_w"] > 0
    pose = [m.json() for m in log.iter_messages(["/truth/pose"])][-1]
    assert pose["pose"]["position"]["z"] == pytest.approx(last["eta"][2])
    summary = next(log.iter_messages(["/truth/summary"])).json()
    assert summary["collisions"] == 0 and "final_pose" in summary


def test_truth_summary_schema_declares_every_summary_field():
    from sitl.emulator import Emulator, EmulatorConfig
    from sitl.truth_log import _SUMMARY_SCHEMA

    summary = Emulator(EmulatorConfig()).summary()
    summary.update(wall_s=0.0, cpu_s=0.0, messages_sent=0, link={}, rejected={},  # added by companion-sitl's loop
                   truth_log="truth.mcap", sonar={})  # its log's path; the sonar's counters with --sonar
    props = _SUMMARY_SCHEMA["properties"]
    assert set(summary) == set(props)
    for key in ("final_pose", "battery"):
        assert set(summary[key]) == set(props[key]["properties"]), key
