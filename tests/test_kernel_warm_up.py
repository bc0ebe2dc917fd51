"""The kernels' warm-ups compile what a real run compiles (``make demo`` runs ``python -m lab.warm_up``
after installing, the benchmarks the planner's before they time anything): numba
compiles one specialisation per set of argument types, so a warm-up with other types (a writable
array where the planner passes a read-only one) compiles for nothing and the first run compiles again.

Each check runs in a fresh interpreter (the suite's workers have compiled kernels already):
warm up, note every kernel's specialisations, run the real thing, and list what it added.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
pytest.importorskip("numba")

_NEW_SPECIALISATIONS = """
import json
from numba.core.registry import CPUDispatcher

def kernels(*modules):
    return {f"{m.__name__}.{n}": d for m in modules for n, d in vars(m).items() if isinstance(d, CPUDispatcher)}

def added(found, before):
    return {n: [str(s) for s in d.signatures if s not in before[n]] for n, d in found.items()
            if set(d.signatures) - set(before[n])}
"""


def _run(script: str) -> dict:
    r = subprocess.run([sys.executable, "-c", _NEW_SPECIALISATIONS + script], cwd=REPO, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_the_planner_and_emulator_warm_ups_leave_nothing_for_planners_and_an_emulator_to_compile():
    """One fresh interpreter for both: the planner's kernels first, then the emulator's. The two
    sets are disjoint and the planners never call the emulator's kernels, so the emulator's
    snapshot (after its own warm-up) is what it would be in an interpreter of its own."""
    added = _run("""
from companion.mission.spec import load_mission
from companion.planning import kernels as K
from companion.planning.registry import plan
K.warm_up()
found = kernels(K)
before = {n: list(d.signatures) for n, d in found.items()}
m = load_mission("scene-2")
for algorithm in ("apf-ac", "aco", "iaco"):
    plan(m.load_grid(), m.start, m.goal, algorithm, params=dict(m.planner) if algorithm == m.algorithm else {})
planner = added(found, before)

from sitl import environment, kernel, warm_up
from sitl.autopilot import motors
from sitl.emulator import Emulator, EmulatorConfig
warm_up.warm_up()
found = kernels(kernel, environment, motors)
before = {n: list(d.signatures) for n, d in found.items()}
emu = Emulator(EmulatorConfig(mission_file="missions/scene-2.toml", seed=1))
for _ in range(300):  # 3 s of vehicle time
    emu.step()
print(json.dumps({"planner": planner, "emulator": added(found, before)}))
""")
    assert added == {"planner": {}, "emulator": {}}


def test_the_demo_warm_up_leaves_nothing_for_the_demo_s_first_plan_and_emulator_to_compile():
    added = _run("""
from lab.commands.demo import DEFAULT_MISSION
from lab.warm_up import warm_up
from companion.mission.spec import load_mission
from companion.planning import kernels as P
from companion.routes import RoutePlanner
from sitl import environment, kernel
from sitl.autopilot import motors
from sitl.emulator import Emulator, EmulatorConfig
warm_up()
found = kernels(P, kernel, environment, motors)
before = {n: list(d.signatures) for n, d in found.items()}
mission = load_mission(DEFAULT_MISSION)
RoutePlanner(mission).plan_startup()  # what the companion does when made
emu = Emulator(EmulatorConfig(mission_file=str(mission.path), seed=1))
for _ in range(300):
    emu.step()
print(json.dumps(added(found, before)))
""")
    assert added == {}


def test_an_unknown_warm_up_part_is_refused_with_the_parts_that_exist():
    from companion.errors import UsageError
    from lab.warm_up import warm_up

    with pytest.raises(UsageError, match=r"unknown warm-up part\(s\) physcis; choose from controllers, planner, physics"):
        warm_up("physcis")


def test_the_warm_up_command_refuses_an_unknown_part_in_one_line_before_compiling_anything():
    r = subprocess.run([sys.executable, "-m", "lab.warm_up", "planner", "physcis"], cwd=REPO, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == ("python -m lab.warm_up: error: unknown warm-up part(s) physcis; "
                                                 "choose from controllers, planner, physics")
    assert "Traceback" not in r.stderr
