"""``companion plan``: plan a path for a mission file or a bare map and print or plot it."""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from companion.argtypes import non_negative_int, positive_int
from companion.errors import CompanionError, MissionFileError, NoPathError, UsageError
from companion.planning.registry import ALGORITHMS, DESCRIPTIONS

if TYPE_CHECKING:  # numpy and the planners load when a plan runs, not for --help
    from companion.planning.grid import Cell, GridMap
    from companion.planning.result import PlanResult

EXIT_OK = 0
EXIT_PLANNER_FAILED = 1  # the planner ran but found no path (APF deadlock): not bad input
EXIT_TOO_CLOSE = 1  # with --strict: no route keeps the mission's danger gap

DESCRIPTION = """\
Plan a path from start to goal and print it (human summary, or one JSON object with --json).

Either give a MISSION file (map, cell size, origin, start, goal, depth, vehicle radius; obstacles
are inflated by radius + danger gap + safety margin; where that closes every route, the narrowest
corridor is opened and the plan warns where and how close it passes), or a bare map with --map FILE --start ROW,COL --goal ROW,COL
(rows counted from the file's first line, columns from the left, cell size 1 m, no geodetic origin
so lat/lon are null, depth 0 m, no inflation unless --inflate CELLS).

Exit codes: 0 path found; 1 the planner ran but failed (the potential field deadlocked in a local
minimum, or no ant reached the goal): the input was fine, the algorithm was not, so this is not
reported as an error; also 1 with --strict when the path passes closer than the mission's danger
gap (without --strict that is exit 0 and a "companion: warning: ..." line); 2 bad input (malformed file, start/goal off the map or in an obstacle,
unreachable goal, bad ROW,COL or options), as one line "companion: error: ...".
"""


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("plan", help="plan a path for a mission or a bare map",
                            description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mission", nargs="?", metavar="MISSION", help="mission TOML file")
    bare = parser.add_argument_group("bare map (instead of MISSION)")
    bare.add_argument("--map", dest="map_file", metavar="FILE", help="plain text grid or MovingAI .map file")
    bare.add_argument("--start", metavar="ROW,COL", help="start cell")
    bare.add_argument("--goal", metavar="ROW,COL", help="goal cell")
    bare.add_argument("--inflate", type=non_negative_int, default=0, metavar="CELLS",
                      help="grow obstacles by this many cells (default 0)")
    parser.add_argument("--algorithm", choices=ALGORITHMS, default=None,
                        help="planner (default: the mission's planner.algorithm, else apf-ac): "
                             + "; ".join(f"{k} = {v}" for k, v in DESCRIPTIONS.items()))
    parser.add_argument("--seed", type=non_negative_int, default=None,
                        help="random seed of the ant planners (default: the mission's, else a fresh one, reported)")
    parser.add_argument("--iterations", type=positive_int, default=None, help="ant planner iterations")
    parser.add_argument("--ants", type=positive_int, default=None, help="ants per iteration")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    parser.add_argument("--strict", action="store_true",
                        help="exit 1 when no route keeps the mission's danger gap (default: exit 0 with a warning)")
    parser.add_argument("--plot", metavar="FILE.png", help="write a picture of the map, path and waypoints")
    parser.add_argument("--export-waypoints", metavar="FILE", help="write the mission as a QGC WPL 110 file")
    parser.add_argument("--export-plan", metavar="FILE", help="write the mission as a QGroundControl .plan file")
    parser.set_defaults(func=run)


@dataclass(frozen=True, kw_only=True)
class PlanJob:
    """Everything the command needs, whether it came from a mission file or from --map flags."""

    grid: GridMap
    start: Cell
    goal: Cell
    depth_m: float
    algorithm: str
    params: dict
    source: str
    mission: object | None = None  # the MissionSpec (vehicle radius, danger gap) when planning a mission


def _cell_arg(text: str | None, what: str) -> Cell:
    from companion.planning.grid import parse_cell

    if text is None:
        raise UsageError(f"--map needs --{what} ROW,COL")
    try:
        return parse_cell(text, f"--{what}")
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _job(args: argparse.Namespace) -> PlanJob:
    if args.mission and args.map_file:
        raise UsageError("give either MISSION or --map FILE, not both")
    if args.mission:
        from companion.mission.shipped import looks_like_map

        if looks_like_map(args.mission):
            raise UsageError(f"{args.mission} is a map, not a mission: use --map {args.mission} "
                             "--start ROW,COL --goal ROW,COL")
        if args.start or args.goal or args.inflate:
            raise UsageError("--start, --goal and --inflate apply to --map only (a mission names its own)")
        from companion.mission.spec import load_mission

        spec = load_mission(args.mission)
        return PlanJob(grid=spec.safe_grid().grid, start=spec.start, goal=spec.goal, depth_m=spec.cruise_depth_m,
                       algorithm=args.algorithm or spec.algorithm, params=dict(spec.planner),
                       source=str(spec.path), mission=spec)  # the file a shipped name resolved to
    if not args.map_file:
        raise UsageError("give a MISSION file, or --map FILE --start ROW,COL --goal ROW,COL")
    from companion.mission.shipped import map_names, resolve_map
    from companion.planning.grid import inflate_cells, load_map

    start = _cell_arg(args.start, "start")
    goal = _cell_arg(args.goal, "goal")
    map_path = resolve_map(args.map_file)  # a path, or a shipped map's name
    if not map_path.exists():
        raise UsageError(f"map file {map_path} not found (shipped maps: {', '.join(map_names()) or 'none'})")
    grid = load_map(map_path)
    if args.inflate:
        grid = inflate_cells(grid, args.inflate)
    return PlanJob(grid=grid, start=start, goal=goal, depth_m=0.0, algorithm=args.algorithm or "apf-ac",
                   params={}, source=str(args.map_file))


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def run(args: argparse.Namespace) -> int:
    from companion.planning.astar import distance_to_goal
    from companion.planning.registry import plan
    from companion.planning.waypoints import make_waypoints

    job = _job(args)
    grid = job.grid
    grid.check_endpoint(job.start, "start")
    grid.check_endpoint(job.goal, "goal")
    # One exact reachability check for every planner: an unreachable goal is bad input (exit 2),
    # not a planner failure, whatever the algorithm.
    if not math.isfinite(distance_to_goal(grid, job.goal)[job.start]):
        raise NoPathError(f"goal {job.goal[0]},{job.goal[1]} is not reachable from start "
                          f"{job.start[0]},{job.start[1]} on {job.source}")
    seed = args.seed
    if seed is None:
        seed = job.params.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise MissionFileError(f"{job.source}: planner.seed must be a non-negative integer, got {seed!r}")
    if seed is None:
        import secrets

        seed = secrets.randbits(32)  # reported, so the run can be repeated
    result = plan(grid, job.start, job.goal, job.algorithm, seed=seed, iterations=args.iterations,
                  ants=args.ants, params=job.params)
    wp = make_waypoints(grid, result.path, depth_m=job.depth_m) if result.success else None
    gap = None
    if wp is not None and job.mission is not None:
        from companion.planning.clearance import with_gap_report

        gap = job.mission.gap_report(grid, wp.cells)
        result = with_gap_report(result, gap)
    # --- export hook (--export-waypoints / --export-plan write `wp` here when added) ---
    written: list[str] = []  # "what: path" of every file written, printed after the result
    if wp is not None and (args.export_waypoints or args.export_plan):
        from companion.mission.files import export_mission

        items = export_mission(wp, mission=args.mission, waypoints_file=args.export_waypoints,
                               plan_file=args.export_plan)
        if args.export_waypoints:
            written.append(f"waypoints: {args.export_waypoints} (QGC WPL 110, {len(items)} items, home first)")
        if args.export_plan:
            written.append(f"plan: {args.export_plan} (QGroundControl .plan, {len(items) - 1} items "
                           "plus plannedHomePosition)")  # item 0, home, is not repeated among its items
    if args.plot:
        _plot(grid, result, wp, job, args.plot)
        written.append(f"plot: {args.plot}")
    if args.json:
        print(json.dumps(_json(job, result, wp, seed)))
    else:
        print(_summary(job, result, wp, seed))
    for line in written:  # with --json, stdout stays one JSON object
        print(line, file=sys.stderr if args.json else sys.stdout)
    if not result.success:
        print(f"companion: {job.algorithm} failed: {result.message or 'no path found'}", file=sys.stderr)
        return EXIT_PLANNER_FAILED
    if gap is not None and not gap.keeps_gap:
        print(f"companion: {'error' if args.strict else 'warning'}: {gap.warning()}", file=sys.stderr)
        if args.strict:
            return EXIT_TOO_CLOSE
    return EXIT_OK


def _plot(grid: GridMap, result: PlanResult, wp, job: PlanJob, out: str) -> None:
    from companion.planning.plot import plot_plan

    if not out.lower().endswith(".png"):
        raise UsageError(f"--plot needs a .png file name, got {out!r}")
    try:
        plot_plan(grid, result, wp, out, start=job.start, goal=job.goal)
    except OSError as exc:
        raise CompanionError(f"cannot write plot {out}: {exc.strerror or exc}") from None


def _json(job: PlanJob, result: PlanResult, wp, seed: int) -> dict:
    out = result.to_json()
    out.update({
        "source": job.source,
        "seed": seed,
        "start": list(job.start),
        "goal": list(job.goal),
        "rows": job.grid.rows,
        "cols": job.grid.cols,
        "cell_size_m": job.grid.cell_size_m,
        "inflation_m": job.grid.inflation_m,
        "danger_clearance_m": None if job.mission is None else job.mission.danger_clearance_m,
        "vehicle_radius_m": None if job.mission is None else job.mission.vehicle_radius_m,
        "length_m": _finite(result.length * job.grid.cell_size_m),
        "waypoints": [] if wp is None else [w.to_json() for w in wp.waypoints],
        "turns": None if wp is None else wp.turns,
        "min_clearance_m": None if wp is None else _finite(wp.min_clearance_m),
        "waypoint_length_m": None if wp is None else wp.length_m,
    })
    return out


def _summary(job: PlanJob, result: PlanResult, wp, seed: int) -> str:
    g = job.grid
    lines = [f"{result.algorithm} on {Path(job.source).name} ({g.rows}x{g.cols}, cell {g.cell_size_m:g} m, "
             f"inflation {g.inflation_m:g} m): start {job.start[0]},{job.start[1]} -> goal {job.goal[0]},{job.goal[1]}"]
    if not result.success:
        lines.append(f"no path: {result.message or 'planner failed'}")
    else:
        clear = "none (no obstacles)" if not math.isfinite(wp.min_clearance_m) else f"{wp.min_clearance_m:.2f} m"
        lines.append(f"cell path: {len(result.path)} cells, {result.length:.2f} cells long "
                     f"({result.length * g.cell_size_m:.2f} m)")
        lines.append(f"waypoint line (flown): {len(wp.waypoints)} waypoints, {wp.turns} turns, "
                     f"{wp.length_m:.2f} m, min clearance {clear}")
        if result.min_hull_gap_m is not None:
            danger = job.mission.danger_clearance_m
            kept = "kept" if not result.close_passes else f"NOT kept at {len(result.close_passes)} place(s)"
            lines.append(f"hull gap: min {result.min_hull_gap_m:.2f} m (vehicle radius "
                         f"{job.mission.vehicle_radius_m:g} m); danger gap {danger:g} m {kept}")
    if result.best_length_per_iteration:
        lines.append(f"lost ants {result.lost_ants}, converged at iteration {result.convergence_iteration}, seed {seed}")
    lines.append(f"runtime {result.runtime_text()}")
    return "\n".join(lines)
