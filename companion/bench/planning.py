"""``companion bench planning``: the three ant planners against A* and the paper's Tables 2 and 3.

Every planner runs on every map over fixed seeds ``0 .. runs-1`` (numpy Generators): the missions
simple-20 and complex-30, the classic 20x20 map of the Chinese ACO literature
(``../shared/benchmarks/paper-style/grid20_classic.txt``, start top-left, goal bottom-right) and,
when ``../shared/benchmarks/movingai/`` exists, the longest scenario row of each 32x32/64x64
MovingAI map. Reported per planner and map: mean and std of lost ants, convergence iteration, path
length, gap to the A* optimum (%), success rate, share of runs within 1 % of A*, run time.
Writes ``planning.md`` and ``planning.json`` plus path (paper Fig. 2/4) and mean convergence
(Fig. 3/5) pictures into ``--out``. Also times python-motion-planning 1.1.1's ACO against APF-AC on
complex-30 (same ants and iterations, same run) and APF-AC on Berlin_1_256 (time, peak memory).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time
import tracemalloc
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from companion.errors import CompanionError
from companion.planning.aco import AcoParams, plan_aco
from companion.planning.apf import plan_apf
from companion.planning.apf_ac import ApfAcParams, plan_apf_ac
from companion.planning.astar import plan_astar
from companion.planning.grid import Cell, GridMap, load_map, validate_path
from companion.planning.iaco import IacoParams, plan_iaco
from companion.planning.result import PlanResult

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared"
MISSIONS = REPO / "missions"
PAPER_MAPS = ("simple-20", "complex-30", "grid20-classic")
#: planners in table order; the literal-L_jg APF-AC runs on the paper-style maps only
PLANNERS: dict[str, Callable[[GridMap, Cell, Cell, np.random.Generator], PlanResult]] = {
    "aco": lambda g, s, e, rng: plan_aco(g, s, e, AcoParams(), rng),
    "iaco": lambda g, s, e, rng: plan_iaco(g, s, e, IacoParams(), rng),
    "apf-ac": lambda g, s, e, rng: plan_apf_ac(g, s, e, ApfAcParams(), rng),
    "apf-ac-potential": lambda g, s, e, rng: plan_apf_ac(g, s, e, ApfAcParams(goal_distance="potential"), rng),
}
PAPER_KEY = {"aco": "aco", "iaco": "ref40", "apf-ac": "apf_ac"}
PAPER_TABLE = {"simple-20": "table2_simple_20x20", "complex-30": "table3_complex_30x30"}


@dataclass(frozen=True)
class Case:
    name: str
    grid: GridMap
    start: Cell
    goal: Cell
    optimum: float
    reference: float | None = None  # the scenario file's optimal length (MovingAI)


class Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total: int, width: int = 30) -> None:
        self.total, self.done, self.width = max(total, 1), 0, width
        self.t0 = time.perf_counter()

    def step(self, label: str) -> None:
        self.done += 1
        frac = self.done / self.total
        bar = "#" * int(frac * self.width)
        elapsed = time.perf_counter() - self.t0
        sys.stderr.write(f"\r[{bar:<{self.width}}] {self.done}/{self.total} {elapsed:5.1f}s {label[:40]:<40}")
        if self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def movingai_row(scen: Path) -> tuple[Cell, Cell, float]:
    """The scenario row with the longest optimal length: (start, goal) as (row, col), optimum."""
    best: tuple[Cell, Cell, float] | None = None
    for line in scen.read_text().splitlines()[1:]:
        parts = line.split("\t")
        if len(parts) < 9:
            continue
        sx, sy, gx, gy = (int(v) for v in parts[4:8])
        opt = float(parts[8])
        if best is None or opt > best[2]:
            best = ((sy, sx), (gy, gx), opt)
    if best is None:
        raise CompanionError(f"{scen}: no scenario rows")
    return best


def build_cases(names: list[str] | None) -> list[Case]:
    from companion.mission.spec import load_mission

    cases: list[Case] = []

    def want(name: str) -> bool:
        return names is None or name in names

    for mission in ("simple-20", "complex-30"):
        if want(mission):
            m = load_mission(MISSIONS / f"{mission}.toml")
            g = m.load_grid()
            cases.append(Case(mission, g, m.start, m.goal, plan_astar(g, m.start, m.goal).length))
    classic = SHARED / "benchmarks" / "paper-style" / "grid20_classic.txt"
    if want("grid20-classic"):
        if classic.is_file():
            g = load_map(classic)
            s, e = (0, 0), (g.rows - 1, g.cols - 1)
            cases.append(Case("grid20-classic", g, s, e, plan_astar(g, s, e).length))
        else:
            print(f"skipping grid20-classic: {classic} is absent", file=sys.stderr)
    mai = SHARED / "benchmarks" / "movingai"
    if mai.is_dir():
        for map_file in sorted(mai.glob("*.map")):
            name = map_file.stem
            if name.startswith("Berlin") or not want(name):
                continue  # Berlin_1_256 gets its own time/memory run
            scen = mai / f"{name}-random-1.scen"
            if not scen.is_file():
                continue
            s, e, ref = movingai_row(scen)
            g = load_map(map_file)
            cases.append(Case(name, g, s, e, plan_astar(g, s, e).length, ref))
    elif names is None:
        print(f"skipping MovingAI maps: {mai} is absent", file=sys.stderr)
    if names:
        known = {c.name for c in cases}
        missing = [n for n in names if n not in known]
        if missing:
            raise CompanionError(f"unknown or unavailable map(s): {', '.join(missing)}")
    return cases


def _stats(values: list[float]) -> dict[str, float | None]:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"mean": None, "std": None}
    return {"mean": float(a.mean()), "std": float(a.std())}


def run_case(case: Case, runs: int, planners: list[str], progress: Progress) -> dict[str, Any]:
    out: dict[str, Any] = {"runs": runs, "optimum": case.optimum, "reference_optimum": case.reference,
                           "start": list(case.start), "goal": list(case.goal), "shape": list(case.grid.shape),
                           "planners": {}}
    apf = plan_apf(case.grid, case.start, case.goal)
    out["apf"] = {"success": apf.success, "length": apf.length if apf.success else None,
                  "deadlock_cell": list(apf.deadlock_cell) if apf.deadlock_cell else None}
    first: dict[str, PlanResult] = {"astar": plan_astar(case.grid, case.start, case.goal)}
    curves: dict[str, np.ndarray] = {}
    for name in planners:
        results: list[PlanResult] = []
        for seed in range(runs):
            r = PLANNERS[name](case.grid, case.start, case.goal, np.random.default_rng(seed))
            if r.success:
                validate_path(case.grid, r.path, case.start, case.goal)
                if r.length < case.optimum - 1e-6:
                    raise CompanionError(f"{name} on {case.name} beat A* ({r.length} < {case.optimum}): bug")
            results.append(r)
            progress.step(f"{case.name} {name} seed {seed}")
        first[name] = results[0]
        curves[name] = np.array([r.best_length_per_iteration for r in results], dtype=float)
        ok = [r for r in results if r.success]
        # a path as long as A* may differ from it by summation rounding only
        gaps = [max((r.length / case.optimum - 1.0) * 100.0, 0.0) for r in ok]
        out["planners"][name] = {
            "runs": runs,
            "success_rate": len(ok) / runs,
            "within_1pct_rate": sum(g <= 1.0 + 1e-9 for g in gaps) / runs,
            "lost_ants": _stats([r.lost_ants for r in results]),
            "convergence_iteration": _stats([r.convergence_iteration for r in ok]),
            "length": _stats([r.length for r in ok]),
            "gap_pct": _stats(gaps),
            "runtime_s": _stats([r.runtime_s for r in results]),
            "mean_best_length_per_iteration": [None if not math.isfinite(v) else float(v)
                                               for v in np.where(np.isfinite(curves[name]), curves[name], np.nan)
                                               .mean(axis=0)] if ok else [],
        }
    out["_first"] = first
    out["_curves"] = curves
    return out


def _num(x: float | None) -> str:
    return "none" if x is None or not math.isfinite(x) else f"{x:.2f}"


def _fmt(s: dict[str, float | None], digits: int = 1) -> str:
    if s["mean"] is None:
        return "-"
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"


def paper_rows(paper: dict[str, Any] | None, case: str) -> dict[str, dict[str, float]]:
    if paper is None or case not in PAPER_TABLE:
        return {}
    table = paper.get(PAPER_TABLE[case], {})
    return {ours: table[key] for ours, key in PAPER_KEY.items() if key in table}


def markdown(report: dict[str, Any], paper: dict[str, Any] | None) -> str:
    lines = [
        "# Planning benchmark",
        "",
        f"Runs per planner and map: {report['runs']} (seeds 0..{report['runs'] - 1}; MovingAI maps: the first"
        f" {report['movingai_runs']}); 40 ants x 100 iterations,"
        " alpha 1, beta 8, xi 1.3 (paper Table 1). Lengths in cells (diagonal = sqrt 2), no corner cutting.",
        "Convergence iteration and length are over successful runs; lost ants are totals per run.",
        "`apf-ac` uses the exact (geodesic) L_jg; `apf-ac-potential` the literal potential-field descent"
        " length (see companion/planning/apf_ac.py).",
        "",
        "Paper columns: Table 2 (simple 20x20) and Table 3 (complex 30x30) of the paper, measured on the"
        " paper's own maps (not ours; their path lengths are not comparable cell for cell) with MATLAB"
        " 2020a on an i5-3230M; its 'time step consuming' is in seconds.",
        "",
    ]
    for case, data in report["maps"].items():
        ref = f", scenario optimum {data['reference_optimum']:.4f}" if data.get("reference_optimum") else ""
        apf = data["apf"]
        apf_txt = (f"plain APF (improved field) length {apf['length']:.2f}" if apf["success"]
                   else f"plain APF deadlocks at {apf['deadlock_cell']}")
        lines += [f"## {case} ({data['shape'][0]}x{data['shape'][1]}, {data['runs']} runs, start {tuple(data['start'])}, "
                  f"goal {tuple(data['goal'])}, A* optimum {data['optimum']:.4f}{ref}; {apf_txt})", ""]
        prow = paper_rows(paper, case)
        head = "| planner | lost ants | convergence it. | path length | gap to A* % | success | within 1 % | time s |"
        sep = "|---|---|---|---|---|---|---|---|"
        if prow:
            head += " paper lost | paper it. | paper length | paper time s |"
            sep += "---|---|---|---|"
        lines += [head, sep]
        for name, p in data["planners"].items():
            row = (f"| {name} | {_fmt(p['lost_ants'], 0)} | {_fmt(p['convergence_iteration'])} | "
                   f"{_fmt(p['length'], 2)} | {_fmt(p['gap_pct'], 2)} | {p['success_rate'] * 100:.0f} % | "
                   f"{p['within_1pct_rate'] * 100:.0f} % | {_fmt(p['runtime_s'], 3)} |")
            if prow:
                q = prow.get(name)
                row += (f" {q['lost_ants']} | {q['iteration']} | {q['path_length']} | {q['time_step_consuming']} |"
                        if q else " | | | |")
            lines.append(row)
        lines.append("")
    extra = report.get("extra", {})
    if extra:
        lines += ["## Speed and memory", ""]
        cmp = extra.get("pmp")
        if cmp is not None:
            lines.append(f"- complex-30, 40 ants x 100 iterations, same run: {cmp['skipped']}" if "skipped" in cmp else
                         f"- complex-30, 40 ants x 100 iterations, same run: python-motion-planning 1.1.1 ACO "
                         f"{cmp['pmp_aco_s']:.2f} s (length {_num(cmp['pmp_length'])}), APF-AC {cmp['apf_ac_s']:.3f} s "
                         f"(median of 3 seeds; length {cmp['apf_ac_length']:.2f}): **{cmp['speed_ratio']:.1f}x faster**")
        b = extra.get("berlin")
        if b is not None:
            lines.append(f"- Berlin_1_256: {b['skipped']}" if "skipped" in b else
                         f"- Berlin_1_256 (256x256), longest scenario row {tuple(b['start'])} -> {tuple(b['goal'])}, "
                         f"A* {b['astar']:.2f}: APF-AC {b['time_s']:.2f} s, peak {b['peak_traced_mb']:.1f} MB "
                         f"(tracemalloc), length {b['length']:.2f} ({b['gap_pct']:.2f} % over A*), "
                         f"{b['lost_ants']} lost ants")
        lines.append("")
    return "\n".join(lines)


def compare_pmp(case: Case, ants: int, iterations: int) -> dict[str, Any]:
    """python-motion-planning 1.1.1's ACO vs our APF-AC on ``case``, timed in this run."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import python_motion_planning as pmp
    except ImportError as exc:
        return {"skipped": f"python-motion-planning is not importable ({exc}); "
                           "pip install 'python-motion-planning==1.1.1' (extra 'bench') to compare"}
    rows, cols = case.grid.shape
    env = pmp.Grid(cols + 2, rows + 2)  # pmp walls the border itself: shift our cells by one
    obstacles = set(env.obstacles)
    for r, c in zip(*np.nonzero(case.grid.inflated)):
        obstacles.add((int(c) + 1, int(r) + 1))
    env.update(obstacles)
    random.seed(0)  # pmp samples with the random module
    planner = pmp.ACO((case.start[1] + 1, case.start[0] + 1), (case.goal[1] + 1, case.goal[0] + 1), env,
                      n_ants=ants, alpha=1.0, beta=8.0, rho=0.3, Q=1.0, max_iter=iterations)
    t0 = time.perf_counter()
    cost, _path, _ = planner.plan()
    t_pmp = time.perf_counter() - t0
    params = ApfAcParams(ants=ants, iterations=iterations)
    times = []
    for seed in range(3):
        t0 = time.perf_counter()
        ours = plan_apf_ac(case.grid, case.start, case.goal, params, np.random.default_rng(seed))
        times.append(time.perf_counter() - t0)
    t_ours = float(np.median(times))
    return {"pmp_aco_s": t_pmp, "pmp_length": float(cost) if cost else None, "apf_ac_s": t_ours,
            "apf_ac_length": ours.length, "speed_ratio": t_pmp / t_ours}


def berlin_run() -> dict[str, Any]:
    mai = SHARED / "benchmarks" / "movingai"
    map_file, scen = mai / "Berlin_1_256.map", mai / "Berlin_1_256-random-1.scen"
    if not (map_file.is_file() and scen.is_file()):
        return {"skipped": f"{map_file} is absent"}
    s, e, ref = movingai_row(scen)
    g = load_map(map_file)
    opt = plan_astar(g, s, e).length
    t0 = time.perf_counter()
    r = plan_apf_ac(g, s, e, ApfAcParams(), np.random.default_rng(0))
    wall = time.perf_counter() - t0
    tracemalloc.start()
    plan_apf_ac(g, s, e, ApfAcParams(), np.random.default_rng(0))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"start": list(s), "goal": list(e), "scenario_optimum": ref, "astar": opt, "length": r.length,
            "gap_pct": (r.length / opt - 1) * 100, "lost_ants": r.lost_ants, "time_s": wall,
            "peak_traced_mb": peak / 1e6}


def _public(report: dict[str, Any]) -> dict[str, Any]:
    return {k: ({n: {kk: vv for kk, vv in d.items() if not kk.startswith("_")} for n, d in v.items()}
                if k == "maps" else v) for k, v in report.items()}


def run(args: argparse.Namespace) -> int:
    if args.runs < 1:
        raise CompanionError(f"--runs must be at least 1, got {args.runs}")
    out = Path(args.out)
    cases = build_cases(args.maps)
    paper_file = SHARED / "paper" / "tables.json"
    paper = json.loads(paper_file.read_text()) if paper_file.is_file() else None
    if paper is None:
        print(f"paper tables absent ({paper_file}): paper columns left out", file=sys.stderr)
    plan_for = {c.name: [p for p in PLANNERS if p != "apf-ac-potential" or c.name in PAPER_MAPS] for c in cases}
    if args.movingai_runs < 1:
        raise CompanionError(f"--movingai-runs must be at least 1, got {args.movingai_runs}")
    runs_for = {c.name: args.runs if c.reference is None else min(args.runs, args.movingai_runs) for c in cases}
    progress = Progress(sum(len(plan_for[c.name]) * runs_for[c.name] for c in cases))
    report: dict[str, Any] = {"runs": args.runs, "movingai_runs": min(args.runs, args.movingai_runs),
                              "maps": {}, "extra": {}}
    from companion.planning.plot import plot_convergence, plot_paths

    for case in cases:
        data = run_case(case, runs_for[case.name], plan_for[case.name], progress)
        report["maps"][case.name] = data
        plot_paths(case.grid, data["_first"], out / f"paths-{case.name}.png", start=case.start, goal=case.goal,
                   title=f"{case.name}: seed 0")
        plot_convergence(data["_curves"], out / f"convergence-{case.name}.png",
                         title=f"{case.name}: best length, mean of {runs_for[case.name]} runs")
    if not args.skip_extra:
        c30 = next((c for c in cases if c.name == "complex-30"), None)
        if c30 is not None:
            cmp = compare_pmp(c30, 40, 100)
            report["extra"]["pmp"] = cmp
            if "skipped" in cmp:
                print(cmp["skipped"])
            else:
                print(f"complex-30, 40 ants x 100 iterations: python-motion-planning ACO {cmp['pmp_aco_s']:.2f} s, "
                      f"APF-AC {cmp['apf_ac_s']:.3f} s -> {cmp['speed_ratio']:.1f}x faster")
        b = berlin_run()
        report["extra"]["berlin"] = b
        if "skipped" in b:
            print(f"Berlin_1_256: skipped ({b['skipped']})")
        else:
            print(f"Berlin_1_256 {tuple(b['start'])}->{tuple(b['goal'])}: APF-AC {b['time_s']:.2f} s, peak "
                  f"{b['peak_traced_mb']:.1f} MB (tracemalloc), length {b['length']:.2f} vs A* {b['astar']:.2f}")
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(report, paper)
    (out / "planning.md").write_text(text + "\n")
    (out / "planning.json").write_text(json.dumps(_public(report), indent=1, default=float) + "\n")
    print(text)
    print(f"wrote {out / 'planning.md'}, {out / 'planning.json'} and pictures")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("planning", help="ant planners vs A* and the paper's Tables 2/3")
    parser.add_argument("--runs", type=int, default=30, help="seeds per planner and map (default 30)")
    parser.add_argument("--movingai-runs", type=int, default=10,
                        help="at most this many seeds on each MovingAI map (default 10; keeps --runs 30 near 5 min)")
    parser.add_argument("--out", default="out/bench-planning", help="output folder (default out/bench-planning)")
    parser.add_argument("--maps", nargs="+", metavar="NAME",
                        help="only these maps (simple-20, complex-30, grid20-classic, MovingAI map names)")
    parser.add_argument("--skip-extra", action="store_true",
                        help="skip the python-motion-planning comparison and the Berlin_1_256 run")
    parser.set_defaults(func=run)
