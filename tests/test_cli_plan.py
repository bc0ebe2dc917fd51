"""``companion plan`` as a user runs it: JSON output, exit codes, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from cli_harness import run_cli

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"


def _run(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return run_cli("plan", *args, cwd=cwd)


def _process(*args: str) -> subprocess.CompletedProcess:
    """The real entry point (``python -m companion plan``)."""
    return subprocess.run([sys.executable, "-m", "companion", "plan", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=60)


def _one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("companion: error: ")
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in lines[0]


@pytest.fixture
def small_map(tmp_path: Path) -> Path:
    p = tmp_path / "small.txt"
    # Row 2 col 2 is an obstacle; the cell at 0,4 is sealed off by obstacles at 0,3 / 1,3 / 1,4.
    p.write_text("00010\n00011\n00100\n00000\n")
    return p


def test_json_for_a_mission_has_the_documented_keys():
    proc = _process(str(MISSIONS / "simple-20.toml"), "--algorithm", "astar", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    for key in ("algorithm", "path", "length", "lost_ants", "convergence_iteration", "runtime_s", "waypoints",
                "min_clearance_m", "success", "turns", "best_length_per_iteration"):
        assert key in out
    assert out["algorithm"] == "astar" and out["success"] is True
    assert out["path"][0] == [19, 0] and out["path"][-1] == [0, 19]
    wp = out["waypoints"]
    assert len(wp) >= 2 and set(wp[0]) >= {"north_m", "east_m", "lat", "lon", "depth_m"}
    assert wp[0]["depth_m"] == 2.0 and abs(wp[0]["lat"] - 33.810313) < 1e-3
    assert out["min_clearance_m"] > 0


def test_bare_map_json_has_null_lat_lon(small_map):
    proc = _run("--map", str(small_map), "--start", "3,0", "--goal", "0,0", "--algorithm", "astar", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["length"] == 3.0
    assert all(w["lat"] is None and w["lon"] is None for w in out["waypoints"])


def test_human_summary_and_plot(small_map, tmp_path):
    png = tmp_path / "plan.png"
    proc = _run("--map", str(small_map), "--start", "3,0", "--goal", "0,2", "--algorithm", "astar", "--plot",
                str(png))
    assert proc.returncode == 0, proc.stderr
    assert "cells long" in proc.stdout and "waypoints" in proc.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_apf_deadlock_exits_1_with_reason():
    proc = _run(str(MISSIONS / "complex-30.toml"), "--algorithm", "apf", "--json")
    assert proc.returncode == 1
    out = json.loads(proc.stdout)
    assert out["success"] is False and out["deadlock_cell"] is not None
    assert "deadlock in a local minimum" in proc.stderr and "Traceback" not in proc.stderr


def test_start_in_obstacle(small_map):
    _one_line_error(_run("--map", str(small_map), "--start", "2,2", "--goal", "0,0"), "start 2,2", "obstacle")


def test_goal_off_map(small_map):
    _one_line_error(_run("--map", str(small_map), "--start", "3,0", "--goal", "9,0"), "goal 9,0", "off the map")


def test_unreachable_goal(small_map):
    _one_line_error(_run("--map", str(small_map), "--start", "3,0", "--goal", "0,4", "--algorithm", "apf-ac"),
                    "not reachable")


def test_malformed_map(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("000\n0a0\n")
    _one_line_error(_run("--map", str(bad), "--start", "0,0", "--goal", "0,2"), "line 2")


def test_malformed_mission(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    _one_line_error(_run(str(bad)), "not valid TOML")


def test_bad_row_col(small_map):
    _one_line_error(_run("--map", str(small_map), "--start", "3;0", "--goal", "0,0"), "ROW,COL")


def test_unknown_planner_parameter(tmp_path):
    text = (MISSIONS / "simple-20.toml").read_text().replace('map = "maps/', f'map = "{MISSIONS}/maps/')
    p = tmp_path / "typo.toml"
    p.write_text(text + "alhpa = 2.0\n")
    _one_line_error(_run(str(p), "--algorithm", "astar"), "'alhpa'")


def test_argparse_errors_exit_2():
    proc = _run(str(MISSIONS / "simple-20.toml"), "--algorithm", "dijkstra")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
