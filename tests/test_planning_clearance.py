"""The danger gap end to end: planned paths keep it, a narrow route is planned and reported, the
emulator counts with the mission's number."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from cli_harness import run_cli

from companion.errors import MissionFileError, NoPathError
from companion.mavlink.ports import free_udp_port
from companion.mission.spec import load_mission
from companion.planning.clearance import ObstacleDistance, close_passes, safe_grid
from companion.planning.grid import make_grid
from companion.planning.registry import plan
from companion.planning.waypoints import make_waypoints

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"
SHIPPED = sorted(p.stem for p in MISSIONS.glob("*.toml"))

NARROW_MAP = "\n".join(
    # 20 x 40 cells of 0.5 m; a wall across at columns 19-20 with one 1.5 m (3-cell) gap at rows 8-10:
    # the 0.74 m hull fits, but not with 0.5 m to spare on each side.
    "".join("1" if c in (19, 20) and not 8 <= r <= 10 else "0" for c in range(40)) for r in range(20)) + "\n"
NARROW_TOML = """name = "narrow"
map = "narrow.txt"
cell_size_m = 0.5
cruise_depth_m = 1.0
cruise_speed_m_s = 0.5
[origin]
lat = 33.8
lon = -118.4
[start]
cell = [3, 3]
[goal]
cell = [16, 36]
[vehicle]
radius_m = 0.37
safety_margin_m = 0.1
{extra}
[planner]
algorithm = "astar"
"""


@pytest.fixture
def narrow(tmp_path: Path) -> Path:
    (tmp_path / "narrow.txt").write_text(NARROW_MAP)
    path = tmp_path / "narrow.toml"
    path.write_text(NARROW_TOML.format(extra=""))
    return path


def _mission_with(tmp_path: Path, extra: str) -> Path:
    (tmp_path / "narrow.txt").write_text(NARROW_MAP)
    path = tmp_path / "m.toml"
    path.write_text(NARROW_TOML.format(extra=extra))
    return path


def test_danger_gap_defaults_to_half_a_metre_and_adds_to_the_inflation(narrow):
    spec = load_mission(narrow)
    assert spec.danger_clearance_m == 0.5
    assert spec.inflation_m == pytest.approx(0.37 + 0.5 + 0.1)


def test_negative_danger_gap_is_a_mission_error(tmp_path):
    with pytest.raises(MissionFileError, match="danger_clearance_m"):
        load_mission(_mission_with(tmp_path, "danger_clearance_m = -0.1"))


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.parametrize("algorithm", ["astar", "apf-ac",  # the missions' planner
                                       pytest.param("aco", marks=pytest.mark.slow),
                                       pytest.param("iaco", marks=pytest.mark.slow)])
def test_planned_paths_on_shipped_missions_keep_the_danger_gap(name, algorithm):
    spec = load_mission(MISSIONS / f"{name}.toml")
    sg = spec.safe_grid()
    assert not sg.fallback  # every shipped map has a route with the full inflation
    result = plan(sg.grid, spec.start, spec.goal, algorithm, seed=1, params=dict(spec.planner))
    if not result.success and algorithm in ("aco", "iaco"):
        pytest.skip(f"{algorithm} found no path here ({result.message}): reaching the goal is not this test's subject")
    assert result.success, result.message
    wp = make_waypoints(sg.grid, result.path, depth_m=spec.cruise_depth_m)  # with line-of-sight shortcuts
    report = spec.gap_report(sg.grid, wp.cells)
    assert report.keeps_gap and report.min_hull_gap_m >= spec.danger_clearance_m


def test_narrow_route_is_planned_through_a_corridor_and_reported(narrow):
    spec = load_mission(narrow)
    sg = spec.safe_grid()
    full = make_grid(sg.grid.occupied, cell_size_m=0.5, inflation_m=spec.inflation_m)
    assert sg.fallback and sg.bottleneck_m == pytest.approx(0.75)  # the gap's middle cell: 0.75 m each side
    # Only cells around the gap are opened; everywhere else the full inflation stays.
    assert all(abs(c - 19.5) <= 3 and 7 <= r <= 11 for r, c in sg.opened)
    assert np.array_equal(sg.grid.inflated | np.isin(np.arange(sg.grid.inflated.size).reshape(sg.grid.shape),
                                                     [r * 40 + c for r, c in sg.opened]), full.inflated)
    result = plan(sg.grid, spec.start, spec.goal, "astar")
    wp = make_waypoints(sg.grid, result.path, depth_m=1.0)
    report = spec.gap_report(sg.grid, wp.cells)
    assert len(report.close_passes) == 1
    where = report.close_passes[0]
    assert where.hull_gap_m == pytest.approx(0.75 - 0.37, abs=1e-6) and 18 <= where.cell[1] <= 21
    assert "0.38 m" in report.warning() and "danger gap" in report.warning()


def test_no_route_even_for_the_hull_is_an_unreachable_goal():
    occ = np.zeros((10, 10), dtype=bool)
    occ[:, 5] = True
    occ[4, 5] = False  # a 0.5 m slot: narrower than the hull
    with pytest.raises(NoPathError, match="radius"):
        safe_grid(occ, (4, 1), (4, 8), cell_size_m=0.5, inflation_m=0.97, min_inflation_m=0.37)


def test_obstacle_distance_is_to_the_cell_square_not_its_centre():
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 2] = True
    d = ObstacleDistance(occ)(np.array([[2.0, 0.0], [0.0, 0.0], [2.0, 2.0]]))
    assert d == pytest.approx([1.5, np.hypot(1.5, 1.5), 0.0])


def test_close_passes_follow_the_polyline_between_waypoints():
    occ = np.zeros((9, 9), dtype=bool)
    occ[4, 4] = True
    grid = make_grid(occ, cell_size_m=1.0)
    # A leg from (3, 0) to (3, 8) passes 0.5 m from the obstacle square; the hull gap (clearance
    # - 0.3 m) is below 0.5 m where hypot(0.5, |col - 4| - 0.5) < 0.8, i.e. |col - 4| < 1.1245.
    report = close_passes(grid, [(3, 0), (3, 8)], vehicle_radius_m=0.3, danger_clearance_m=0.5)
    assert report.min_hull_gap_m == pytest.approx(0.2)
    (p,) = report.close_passes
    assert p.cell == (3, 4) and p.hull_gap_m == pytest.approx(0.2)
    assert p.from_m == pytest.approx(4 - 1.1245, abs=0.03) and p.to_m == pytest.approx(4 + 1.1245, abs=0.03)


def _plan(*args: str) -> subprocess.CompletedProcess:
    return run_cli("plan", *args, cwd=REPO)


def test_plan_warns_about_the_narrow_route_and_exits_0(narrow):
    proc = _plan(str(narrow), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["danger_clearance_m"] == 0.5 and out["min_hull_gap_m"] == pytest.approx(0.38)
    assert len(out["close_passes"]) == 1 and out["close_passes"][0]["hull_gap_m"] == pytest.approx(0.38)
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("companion: warning: no route keeps the 0.5 m danger gap")


def test_plan_strict_exits_1_on_the_narrow_route(narrow):
    proc = _plan(str(narrow), "--strict")
    assert proc.returncode == 1
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("companion: error: no route keeps the 0.5 m danger gap") and "north" in line


def test_plan_strict_passes_a_mission_that_keeps_the_gap():
    proc = _plan(str(MISSIONS / "scene-2.toml"), "--algorithm", "astar", "--strict", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["close_passes"] == [] and out["min_hull_gap_m"] >= 0.5 and proc.stderr == ""


def test_emulator_counts_dangerous_passes_with_the_missions_gap(tmp_path):
    from sitl.emulator import Emulator, EmulatorConfig

    mission = _mission_with(tmp_path, "danger_clearance_m = 0.8")
    assert Emulator(EmulatorConfig(mission_file=mission)).sim.danger_clearance_m == 0.8
    assert Emulator(EmulatorConfig(mission_file=mission, danger_clearance_m=0.3)).sim.danger_clearance_m == 0.3
    assert Emulator(EmulatorConfig()).sim.danger_clearance_m == 0.5


def test_the_emulator_reports_the_missions_gap_and_the_flag_overrides_it(tmp_path):
    """``companion-sitl``'s command line in process (its entry point as a process: test_sitl_link)."""
    mission = _mission_with(tmp_path, "danger_clearance_m = 0.8")

    def summary(*extra: str) -> dict:
        proc = run_cli("--listen", f"127.0.0.1:{free_udp_port()}", "--mission", str(mission), "--speedup", "max",
                       "--duration", "0.5", *extra, module="sitl", cwd=REPO)
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout.strip().splitlines()[-1])

    assert summary()["danger_clearance_m"] == 0.8
    assert summary("--danger-clearance", "0.2")["danger_clearance_m"] == 0.2


def _flight_ok(row: dict) -> None:
    assert row["success"], row["reason"]
    assert (row["collisions"], row["dangerous_passes"]) == (0, 0), row
    assert row["danger_clearance_m"] == 0.5 and row["planned_close_passes"] == 0


def test_a_shipped_mission_flown_in_auto_with_a_current_has_no_dangerous_pass():
    """The companion's plan and AUTO executor against the emulator in process, in lockstep (vehicle
    time only): what is checked is the plan, the autopilot and the physics, not the processes
    (``companion bench missions`` flies through them: the --slow test below)."""
    from lab.campaign.trial import TrialSpec, run_trial
    from companion.routes import RoutePlanner

    path = MISSIONS / "scene-3.toml"
    mission = load_mission(path)  # planned as `companion run` plans it (the file's hull radius)
    assert mission.danger_clearance_m == 0.5
    planned, _ = RoutePlanner(mission).make_plan(mission.start, mission.goal, mission.cruise_depth_m)
    assert len(planned.close_passes) == 0
    r = run_trial(TrialSpec(mission=str(path), path=tuple(map(tuple, planned.path)), vehicle="bluerov2-heavy",
                            executor="auto", seed=2, current_ne_m_s=(0.1, 0.0), max_s=300.0))
    assert r.success, r.reason
    assert (r.collisions, r.dangerous_passes) == (0, 0), r
    assert r.min_clearance_m >= 0.5, r


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.parametrize("mode", ["auto", "guided"])
def test_every_shipped_mission_flown_with_a_current_has_no_dangerous_pass(name, mode):
    """The slow flight matrix (``pytest --slow`` only): every shipped mission in AUTO and GUIDED,
    three seeds each, through real processes (``companion bench missions``'s flights); the default
    suite flies one of them in process (above)."""
    from lab.bench.missions import fly

    for seed in (1, 2, 3):
        _flight_ok(fly(str(MISSIONS / f"{name}.toml"), mode, seed, (0.1, 0.0)))


def test_companion_logs_the_same_warning_before_flight(narrow):
    from companion.routes import RoutePlanner  # what `companion run` and `demo` plan with

    lines: list[str] = []
    spec = load_mission(narrow)
    planner = RoutePlanner(spec, log=lambda text, **_: lines.append(text))
    result, _ = planner.make_plan(spec.start, spec.goal, spec.cruise_depth_m)
    assert result.min_hull_gap_m == pytest.approx(0.38) and len(result.close_passes) == 1
    warnings = [ln for ln in lines if ln.startswith("warning: no route keeps the 0.5 m danger gap")]
    assert len(warnings) == 1 and "0.38 m" in warnings[0]
