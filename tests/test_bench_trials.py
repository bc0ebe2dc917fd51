"""``companion bench trials``: its fingerprint repeats for the same code and seed and tells flights apart."""

from __future__ import annotations

import json

import pytest

from lab.bench.trials import fingerprint, specs
from lab.campaign.trial import run_trial
from companion.cli import main


def _scene_2_auto(seed: int):
    spec = next(s for s in specs(seed, max_s=4.0) if s.mission == "scene-2" and s.executor == "auto")
    return run_trial(spec)


def test_the_same_trial_twice_gives_the_same_fingerprint():
    assert fingerprint([_scene_2_auto(3)]) == fingerprint([_scene_2_auto(3)])


def test_another_emulator_seed_gives_another_fingerprint():
    assert fingerprint([_scene_2_auto(3)]) != fingerprint([_scene_2_auto(4)])


def test_the_set_flies_every_executor_on_every_scene_once():
    flown = [(s.mission, s.executor) for s in specs()]
    assert len(flown) == len(set(flown)) == 9
    assert {e for _, e in flown} == {"auto", "guided", "adrc"}


def test_json_output_carries_the_fingerprint_and_flights_bounded_by_max_s(capsys):
    assert main(["bench", "trials", "--max-s", "2", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert len(r["fingerprint"]) == 16 and len(r["trials"]) == 9
    assert all(not t["success"] and t["mission_time_s"] == pytest.approx(2.0, abs=0.1) for t in r["trials"])
    assert r["real_time_factor_per_cpu_s"] > 0
