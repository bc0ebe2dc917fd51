"""``companion bench replanning`` (issue 25): the --json figures over a run, a generated pool."""

from __future__ import annotations

import json
import subprocess
import sys

from sitl_harness import REPO


def _bench(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "companion", "bench", "replanning", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def test_json_carries_the_run_figures_for_the_wall_mission():
    proc = _bench("unknown-wall", "--modes", "guided", "--json", "--no-pictures")
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("missions", "completed", "collisions", "dangerous_passes", "replans", "replan_ms_median",
                "replan_ms_max"):
        assert key in out
    assert out["missions"] == 1 and out["completed"] == 1 and out["collisions"] == 0 and out["replans"] >= 1
    row = out["rows"][0]
    assert row["reference_completed"] and row["distance_ratio"] >= 1.0  # never shorter than the true map's plan
    assert 0 < out["replan_ms_max"] < 5000


def test_a_generated_pool_is_100_by_100_cells_with_an_unmapped_wall_across_the_route(tmp_path):
    from lab.bench.replanning import generated_mission
    from companion.mission.spec import load_mission
    from companion.planning.astar import plan_astar

    spec = load_mission(generated_mission(4, tmp_path))
    assert (spec.rows, spec.cols) == (100, 100) and spec.world.unknown[0].shape == "box"
    wall = spec.world.unknown[0]
    assert abs(wall.path_ne[0][0] - spec.start_ned()[0]) <= 3.0  # across the straight route
    assert plan_astar(spec.load_grid(), spec.start, spec.goal).success
    assert generated_mission(4, tmp_path).read_text() == (tmp_path / "pool-4.toml").read_text()  # one map per seed


def test_bad_modes_are_one_line_and_exit_2():
    proc = _bench("--modes", "manual")
    assert proc.returncode == 2 and "--modes takes auto and/or guided" in proc.stderr
    assert "Traceback" not in proc.stderr
