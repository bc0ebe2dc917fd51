"""Planner dispatch by name and mission [planner] keys -> parameters (A* and APF only)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.errors import PlanningError
from companion.planning.apf import ApfParams
from companion.planning.grid import make_grid
from companion.planning.registry import build_params, plan

REPO = Path(__file__).resolve().parents[1]


def test_dispatch_by_name():
    grid = make_grid(np.zeros((6, 6), dtype=bool))
    assert plan(grid, (5, 0), (0, 5), "astar").algorithm == "astar"
    assert plan(grid, (5, 0), (0, 5), "apf").algorithm == "apf"


def test_shared_keys_are_ignored_by_planners_without_them():
    params = {"seed": 3, "ants": 40, "iterations": 100, "algorithm": "apf"}
    assert build_params("apf", params) == ApfParams()
    assert build_params("astar", params) is None


def test_top_level_field_and_own_table_apply():
    p = build_params("apf", {"d0": 4.0, "apf": {"variant": "classic", "eta": 5.0}})
    assert (p.d0, p.variant, p.eta) == (4.0, "classic", 5.0)


def test_unknown_keys_are_named():
    with pytest.raises(PlanningError, match="'alhpa'"):
        build_params("apf", {"alhpa": 1.0})
    with pytest.raises(PlanningError, match="unknown parameter 'gain' for planner apf"):
        build_params("apf", {"apf": {"gain": 1.0}})


def test_wrong_kind_of_value_is_named():
    with pytest.raises(PlanningError, match="'d0'"):
        build_params("apf", {"d0": "far"})
    with pytest.raises(PlanningError, match="seed"):
        plan(make_grid(np.zeros((3, 3), dtype=bool)), (0, 0), (2, 2), "apf", params={"seed": -1})


def test_unknown_algorithm():
    with pytest.raises(PlanningError, match="unknown algorithm 'dijkstra'"):
        build_params("dijkstra")


def test_a_first_run_on_a_cold_kernel_cache_reports_its_compile_apart_from_the_run_time(tmp_path):
    # A fresh interpreter with an empty numba cache (NUMBA_CACHE_DIR): the first plan compiles the
    # kernels, the second finds them compiled.
    pytest.importorskip("numba")
    script = """
import json
from companion.planning.grid import make_grid
from companion.planning.registry import plan
import numpy as np
g = make_grid(np.zeros((6, 6), dtype=bool))
runs = [plan(g, (0, 0), (5, 5), "aco", seed=1, ants=2, iterations=2) for _ in range(2)]
print(json.dumps([[r.compile_s, r.runtime_s, r.runtime_text()] for r in runs]))
"""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", script], cwd=REPO, env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    (first_compile, first_run, first_text), (second_compile, second_run, second_text) = json.loads(out.stdout)
    assert first_compile > 0.1 and first_run < first_compile  # the compile is not the algorithm's time
    assert "compiling the planner's kernels: first run only" in first_text
    assert second_compile == 0.0 and "compiling" not in second_text
    assert any(tmp_path.rglob("*.nbi"))  # and it compiled into the cache it was given


def test_loading_the_compiled_kernels_is_reported_apart_from_the_run_time():
    # A fresh interpreter on the warm cache: the first ant plan loads the kernels (load_s), the
    # second finds them loaded; runtime_s is the algorithm's alone both times.
    pytest.importorskip("numba")
    script = """
import json
from companion.planning.grid import make_grid
from companion.planning.registry import plan
import numpy as np
g = make_grid(np.zeros((6, 6), dtype=bool))
plan(g, (0, 0), (5, 5), "aco", seed=1, ants=2, iterations=2)  # fills the cache if it was cold
print("warm")
"""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    warm = subprocess.run([sys.executable, "-c", script], cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert warm.returncode == 0, warm.stderr[-2000:]
    script = script.replace('plan(g, (0, 0), (5, 5), "aco", seed=1, ants=2, iterations=2)  # fills the cache if it was cold\nprint("warm")',
                            'runs = [plan(g, (0, 0), (5, 5), "apf-ac", seed=1, ants=2, iterations=2) for _ in range(2)]\n'
                            'print(json.dumps([[r.load_s, r.compile_s, r.to_json()["load_s"], r.runtime_text()] for r in runs]))')
    out = subprocess.run([sys.executable, "-c", script], cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    (load1, compile1, json1, text1), (load2, compile2, json2, text2) = json.loads(out.stdout)
    assert load1 > 0.0 and json1 == load1 and compile1 == 0.0
    assert load2 == 0.0 and compile2 == 0.0 and "loading" not in text2
