"""``companion bench planning``: the planners against A* and the paper's Tables 2 and 3, like for like.

Every ant planner runs on every map over fixed seeds ``0 .. runs-1`` (numpy Generators), with the
same grid, inflation, ants, iterations and step limit: the missions simple-20 and complex-30, the
classic 20x20 map of the Chinese ACO literature (``../shared/benchmarks/paper-style/grid20_classic.txt``,
start top-left, goal bottom-right) and, when ``../shared/benchmarks/movingai/`` exists, the longest
scenario row of each 32x32 MovingAI map. Rows: A*, APF (improved field), ACO, IACO ([40], our
reading), APF-AC (the paper's, default reading), APF-AC with the other eq. 12 ranking, APF-AC with
the per-iteration batch update, APF-AC geodesic (ours, knows the exact cost-to-go) and the "field
descent" row (that exact field walked downhill, no ants). Reported per row: mean ± std of lost ants,
convergence iteration, path length, gap to A* (%), success rate, share within 1 % of A*, run time.
Beside: the paper's relative claims (APF-AC against ACO and [40]) next to ours, whether the ordering
ACO > IACO > APF-AC holds, and an ablation of APF-AC's ingredients.

Speed (``--skip-extra`` leaves it out): our ACO against python-motion-planning 1.1.1's ACO on
complex-30 with the same ants, iterations, step limit (pmp's own, 544 on a 32x32 walled grid) and
seeds, wall time and ant-steps per second for both, APF-AC beside; APF-AC on Berlin_1_256 (time,
peak memory). Writes ``planning.md``/``planning.json`` and path/convergence pictures into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import resource
import sys
import time
import tracemalloc
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from companion.errors import CompanionError
from companion.planning.aco import AcoParams, plan_aco
from companion.planning.apf import plan_apf
from companion.planning.apf_ac import ApfAcParams, plan_apf_ac
from companion.planning.apf_ac_geodesic import ApfAcGeodesicParams, geodesic_descent, plan_apf_ac_geodesic
from companion.planning.astar import plan_astar
from companion.planning.grid import Cell, GridMap, load_map, validate_path
from companion.planning.iaco import IacoParams, plan_iaco
from companion.planning.result import PlanResult

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared"
MISSIONS = ("simple-20", "complex-30")
"""The shipped missions every run includes (found through the package, as ``companion demo`` finds them)."""
OTHER_RANKING = "printed" if ApfAcParams().ranking == "best" else "best"
Planner = Callable[[GridMap, Cell, Cell, np.random.Generator], PlanResult]
#: seeded planners in table order
PLANNERS: dict[str, Planner] = {
    "aco": lambda g, s, e, rng: plan_aco(g, s, e, AcoParams(), rng),
    "iaco": lambda g, s, e, rng: plan_iaco(g, s, e, IacoParams(), rng),
    "apf-ac": lambda g, s, e, rng: plan_apf_ac(g, s, e, ApfAcParams(), rng),
    f"apf-ac ranking={OTHER_RANKING}": lambda g, s, e, rng: plan_apf_ac(g, s, e, ApfAcParams(ranking=OTHER_RANKING),
                                                                     rng),
    "apf-ac batch update": lambda g, s, e, rng: plan_apf_ac(g, s, e, ApfAcParams(local_update="iteration"), rng),
    "apf-ac-geodesic (ours)": lambda g, s, e, rng: plan_apf_ac_geodesic(g, s, e, ApfAcGeodesicParams(), rng),
}
#: deterministic rows (one run each)
SINGLE: dict[str, Callable[[GridMap, Cell, Cell], PlanResult]] = {
    "astar": plan_astar,
    "apf": plan_apf,
    "field descent (exact field, no ants)": geodesic_descent,
}
PAPER_KEY = {"aco": "aco", "iaco": "ref40", "apf-ac": "apf_ac"}
PAPER_TABLE = {"simple-20": "table2_simple_20x20", "complex-30": "table3_complex_30x30"}
CLAIM_METRICS = (("lost ants", "lost_ants", "lost_ants"), ("iteration", "convergence_iteration", "iteration"),
                 ("path length", "length", "path_length"), ("time", "runtime_s", "time_step_consuming"))
#: why the literal APF-AC falls short where it does (from the ablation and the per-map rows)
SHORTFALL = (
    "Why: on simple-20 every planner ends on the A* length, so the length ordering cannot be strict there."
    " On complex-30 the concave traps sit where the improved field's descents from the start end, so"
    " eq. 12's L_jg is unknown on much of the way until STEP 7's matrix S holds walked distances; the"
    " early ants wander round the traps guided by pheromone and the angle term alone, while IACO's band"
    " of pheromone on the start-goal line and its greedy q0 steps find the corridor sooner. Run time: the"
    " ant-by-ant STEP 6 and the per-iteration store update cost what ACO's static weight table does not;"
    " the paper's times are MATLAB's. Parameters were tuned on the generated tuning set only"
    " (docs/planning.md), never on these maps; the generated test set's table is the like-for-like result."
)

#: APF-AC ingredients switched off one at a time (the ablation table)
ABLATION: dict[str, dict[str, Any]] = {
    "default": {},
    "no STEP 3 initial pheromone (kappa 0)": {"kappa": 0.0},
    "no STEP 4 angle term (a = 1)": {"angle_floor": 1e9},
    "no eq. 9/10 reward/punishment": {"psi": 0.0, "punish": 0.0},
    "STEP 7 off (S never read)": {"learn_distances": "off"},
    "STEP 7 min(S, field)": {"learn_distances": "min"},
    "no decay (eq. 12 as printed)": {"decay": "printed"},
    "STEP 6 batch per iteration": {"local_update": "iteration"},
    f"eq. 12 ranking {OTHER_RANKING}": {"ranking": OTHER_RANKING},
    "L_jg Euclidean (STEP 2 only)": {"goal_distance": "euclidean"},
    "L_jg straight tail through walls": {"trap_tail": "straight"},
}
#: the planners of the generated-set table (ACO and IACO are the paper's baselines)
SET_PLANNERS = ("aco", "iaco", "apf-ac")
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


def _mission_case(name: str, path: Path) -> Case:
    from companion.mission.spec import load_mission

    m = load_mission(path)
    g = m.load_grid()
    return Case(name, g, m.start, m.goal, plan_astar(g, m.start, m.goal).length)


def build_cases(names: list[str] | None) -> list[Case]:
    """The maps to run: ``names`` (None: all there are) are shipped missions, the classic map,
    MovingAI map names, or mission files (``.toml``, named by their stem)."""
    from companion.mission.shipped import resolve_mission

    cases: list[Case] = []
    given: dict[str, str] = {}  # case name -> the --maps entry that asked for it

    def want(name: str) -> bool:
        return names is None or name in names

    for mission in MISSIONS:
        if want(mission):
            cases.append(_mission_case(mission, resolve_mission(mission)))
    for entry in names or ():
        path = resolve_mission(entry)
        if entry not in MISSIONS and path.suffix == ".toml" and path.is_file():
            if any(c.name == path.stem for c in cases):
                raise CompanionError(f"two maps named {path.stem!r} ({given.get(path.stem, path.stem)} and {entry})")
            cases.append(_mission_case(path.stem, path))
            given[path.stem] = entry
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
        known = {c.name for c in cases} | set(given.values())
        missing = [n for n in names if n not in known]
        if missing:
            raise CompanionError(f"unknown or unavailable map(s): {', '.join(missing)}")
    return cases


def _stats(values: list[float]) -> dict[str, float | None]:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"mean": None, "std": None}
    return {"mean": float(a.mean()), "std": float(a.std())}


def summarise(results: list[PlanResult], case: Case) -> dict[str, Any]:
    """The table row of one planner on one map."""
    ok = [r for r in results if r.success]
    # a path as long as A* may differ from it by summation rounding only
    gaps = [max((r.length / case.optimum - 1.0) * 100.0, 0.0) for r in ok]
    ants = any(r.best_length_per_iteration for r in results)
    return {
        "runs": len(results),
        "success_rate": len(ok) / len(results),
        "within_1pct_rate": sum(g <= 1.0 + 1e-9 for g in gaps) / len(results),
        "lost_ants": _stats([r.lost_ants for r in results]) if ants else {"mean": None, "std": None},
        "convergence_iteration": _stats([r.convergence_iteration for r in ok]) if ants else {"mean": None, "std": None},
        "length": _stats([r.length for r in ok]),
        "gap_pct": _stats(gaps),
        "runtime_s": _stats([r.runtime_s for r in results]),
        "ant_steps": _stats([r.ant_steps for r in results]) if ants else {"mean": None, "std": None},
    }


def run_seeds(case: Case, name: str, planner: Planner, runs: int, progress: Progress | None,
              first_seed: int = 0) -> list[PlanResult]:
    """``planner`` over seeds ``first_seed .. first_seed + runs - 1``, every path checked."""
    results = []
    for seed in range(first_seed, first_seed + runs):
        r = planner(case.grid, case.start, case.goal, np.random.default_rng(seed))
        if r.success:
            validate_path(case.grid, r.path, case.start, case.goal)
            if r.length < case.optimum - 1e-6:
                raise CompanionError(f"{name} on {case.name} beat A* ({r.length} < {case.optimum}): bug")
        results.append(r)
        if progress is not None:
            progress.step(f"{case.name} {name} seed {seed}")
    return results


def run_case(case: Case, runs: int, planners: list[str], progress: Progress) -> dict[str, Any]:
    out: dict[str, Any] = {"runs": runs, "optimum": case.optimum, "reference_optimum": case.reference,
                           "start": list(case.start), "goal": list(case.goal), "shape": list(case.grid.shape),
                           "planners": {}}
    first: dict[str, PlanResult] = {}
    curves: dict[str, np.ndarray] = {}
    for name, func in SINGLE.items():
        r = func(case.grid, case.start, case.goal)
        row = summarise([r], case)
        row["deadlock_cell"] = list(r.deadlock_cell) if r.deadlock_cell else None
        out["planners"][name] = row
        if name == "astar":
            first[name] = r
    for name in planners:
        results = run_seeds(case, name, PLANNERS[name], runs, progress)
        first[name] = results[0]
        curves[name] = np.array([r.best_length_per_iteration for r in results], dtype=float)
        row = summarise(results, case)
        row["mean_best_length_per_iteration"] = [
            None if not math.isfinite(v) else float(v)
            for v in np.where(np.isfinite(curves[name]), curves[name], np.nan).mean(axis=0)] \
            if any(r.success for r in results) else []
        out["planners"][name] = row
    out["claims"] = claims(out["planners"])
    out["_first"] = first
    out["_curves"] = curves
    return out


def _rel(ours: float | None, base: float | None) -> float | None:
    if ours is None or base is None or base == 0:
        return None
    return (ours / base - 1.0) * 100.0


def claims(rows: dict[str, Any]) -> dict[str, Any]:
    """APF-AC against ACO and IACO in %, and whether ACO > IACO > APF-AC holds per metric."""
    out: dict[str, Any] = {}
    if not all(k in rows for k in ("aco", "iaco", "apf-ac")):
        return out
    for label, key, _ in CLAIM_METRICS:
        m = {n: rows[n][key]["mean"] for n in ("aco", "iaco", "apf-ac")}
        if m["apf-ac"] is None and rows["apf-ac"]["success_rate"] == 0.0 and key != "lost_ants":
            ordered: bool | None = False  # APF-AC failed outright: the ordering does not hold
        else:
            ordered = None if None in m.values() else bool(m["aco"] > m["iaco"] > m["apf-ac"])
        out[label] = {"vs_aco_pct": _rel(m["apf-ac"], m["aco"]), "vs_iaco_pct": _rel(m["apf-ac"], m["iaco"]),
                      "aco_gt_iaco_gt_apfac": ordered}
    return out


def paper_claims(paper: dict[str, Any] | None, case: str) -> dict[str, Any]:
    if paper is None or case not in PAPER_TABLE:
        return {}
    t = paper.get(PAPER_TABLE[case], {})
    out = {}
    for label, _, key in CLAIM_METRICS:
        a, r, p = t["aco"][key], t["ref40"][key], t["apf_ac"][key]
        out[label] = {"vs_aco_pct": _rel(p, a), "vs_iaco_pct": _rel(p, r), "aco_gt_iaco_gt_apfac": a > r > p}
    return out


def _num(x: float | None) -> str:
    return "none" if x is None or not math.isfinite(x) else f"{x:.2f}"


def _fmt(s: dict[str, float | None], digits: int = 1) -> str:
    if s["mean"] is None:
        return "-"
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x:+.2f} %"


def paper_rows(paper: dict[str, Any] | None, case: str) -> dict[str, dict[str, float]]:
    if paper is None or case not in PAPER_TABLE:
        return {}
    table = paper.get(PAPER_TABLE[case], {})
    return {ours: table[key] for ours, key in PAPER_KEY.items() if key in table}


def _yes(x: bool | None) -> str:
    return "-" if x is None else ("yes" if x else "**no**")


def markdown(report: dict[str, Any], paper: dict[str, Any] | None) -> str:
    lines = [
        "# Planning benchmark",
        "",
        f"Load at start: {report.get('load', '?')} (`uptime`, 2 cores shared). Runs per ant planner and map: "
        f"{report['runs']} (seeds 0..{report['runs'] - 1}; MovingAI maps: the first {report['movingai_runs']});"
        f" 40 ants x 100 iterations, alpha 1, beta 8, xi {ApfAcParams().xi:g} (paper Table 1), step limit 4 x (rows + cols) for every"
        " ant planner. Lengths in cells (diagonal = sqrt 2), no corner cutting. Convergence iteration and length"
        " are over successful runs; lost ants are totals per run.",
        "",
        "`apf-ac` is the paper's algorithm (companion/planning/apf_ac.py: each STEP and the sentence it"
        " implements); it sees what `aco` and `iaco` see. `apf-ac-geodesic (ours)` and the field-descent row"
        " use the exact obstacle-aware cost-to-go, information no other ant planner gets: the field alone"
        " already gives the optimum.",
        "",
        "Paper columns: Table 2 (simple 20x20) and Table 3 (complex 30x30), measured on the paper's own maps"
        " (not ours; absolute values are not comparable cell for cell) with MATLAB 2020a on an i5-3230M.",
        "",
    ]
    for data in report.get("sets", {}).values():
        lines += _set_markdown(data)
    if report.get("set_ablation"):
        lines += _set_ablation_markdown(report["set_ablation"])
    for case, data in report["maps"].items():
        ref = f", scenario optimum {data['reference_optimum']:.4f}" if data.get("reference_optimum") else ""
        lines += [f"## {case} ({data['shape'][0]}x{data['shape'][1]}, {data['runs']} runs, start "
                  f"{tuple(data['start'])}, goal {tuple(data['goal'])}, A* optimum {data['optimum']:.4f}{ref})", ""]
        prow = paper_rows(paper, case)
        head = "| planner | lost ants | convergence it. | path length | gap to A* % | success | within 1 % | time s |"
        sep = "|---|---|---|---|---|---|---|---|"
        if prow:
            head += " paper lost | paper it. | paper length | paper time s |"
            sep += "---|---|---|---|"
        lines += [head, sep]
        for name, p in data["planners"].items():
            extra = ""
            if p.get("deadlock_cell"):
                extra = f" (deadlock at {tuple(p['deadlock_cell'])})"
            row = (f"| {name}{extra} | {_fmt(p['lost_ants'], 0)} | {_fmt(p['convergence_iteration'])} | "
                   f"{_fmt(p['length'], 2)} | {_fmt(p['gap_pct'], 2)} | {p['success_rate'] * 100:.0f} % | "
                   f"{p['within_1pct_rate'] * 100:.0f} % | {_fmt(p['runtime_s'], 3)} |")
            if prow:
                q = prow.get(name)
                row += (f" {q['lost_ants']} | {q['iteration']} | {q['path_length']} | {q['time_step_consuming']} |"
                        if q else " | | | |")
            lines.append(row)
        lines.append("")
        ours, theirs = data.get("claims", {}), paper_claims(paper, case)
        if ours:
            lines += ["APF-AC against ACO and IACO ([40]), relative change of the mean:", "",
                      "| metric | ours vs ACO | ours vs IACO | ours ACO > IACO > APF-AC | paper vs ACO | paper vs [40] |"
                      " paper order |", "|---|---|---|---|---|---|---|"]
            for label, c in ours.items():
                t = theirs.get(label, {})
                lines.append(f"| {label} | {_pct(c['vs_aco_pct'])} | {_pct(c['vs_iaco_pct'])} | "
                             f"{_yes(c['aco_gt_iaco_gt_apfac'])} | {_pct(t.get('vs_aco_pct'))} | "
                             f"{_pct(t.get('vs_iaco_pct'))} | {_yes(t.get('aco_gt_iaco_gt_apfac'))} |")
            lines.append("")
    unmet = [(case, label) for case, data in report["maps"].items() if case in PAPER_TABLE
             for label, c in data.get("claims", {}).items() if c["aco_gt_iaco_gt_apfac"] is False]
    if unmet:
        lines += ["## Where the paper's ordering is not reproduced", "",
                  "Not met here: " + ", ".join(f"{label} on {case}" for case, label in unmet) + ".", "",
                  SHORTFALL, ""]
    abl = report.get("ablation")
    if abl:
        lines += [f"## Ablation: APF-AC with one ingredient changed ({abl['runs']} seeds each)", "",
                  "| variant | " + " | ".join(f"{m} lost | {m} it. | {m} length | {m} time s" for m in abl["maps"]) + " |",
                  "|---|" + "---|---|---|---|" * len(abl["maps"])]
        for variant, per_map in abl["rows"].items():
            cells = []
            for m in abl["maps"]:
                p = per_map[m]
                cells.append(f"{_fmt(p['lost_ants'], 0)} | {_fmt(p['convergence_iteration'])} | "
                             f"{_fmt(p['length'], 2)} | {_fmt(p['runtime_s'], 3)}")
            lines.append(f"| {variant} | " + " | ".join(cells) + " |")
        lines.append("")
    extra = report.get("extra", {})
    if extra:
        lines += ["## Speed and memory", ""]
        cmp = extra.get("pmp")
        if cmp is not None:
            if "skipped" in cmp:
                lines.append(f"- {cmp['skipped']}")
            else:
                lines.append(
                    f"- complex-30, {cmp['ants']} ants x {cmp['iterations']} iterations, step limit {cmp['max_steps']}, "
                    f"seeds {cmp['seeds']}, same run (load {cmp['load']}): python-motion-planning 1.1.1 ACO "
                    f"{cmp['pmp']['wall_s']:.2f} s per run, {cmp['pmp']['steps_per_s']:.3g} ant-steps/s; our ACO "
                    f"{cmp['aco']['wall_s']:.4f} s, {cmp['aco']['steps_per_s']:.3g} ant-steps/s: **{cmp['aco_ratio']:.0f}x"
                    f" faster** (target >= 100x: {'met' if cmp['aco_ratio'] >= 100 else 'unmet'}); APF-AC (same"
                    f" step limit) {cmp['apf_ac']['wall_s']:.4f} s, {cmp['apf_ac']['steps_per_s']:.3g} ant-steps/s"
                    f" ({cmp['apf_ac_ratio']:.0f}x). pmp's ant steps are counted by a getNeighbor wrapper (<2 % of"
                    " its step cost).")
                t = cmp["apf_ac_default"]
                lines.append(f"- APF-AC default (step limit 240), complex-30, 40 ants x 100 iterations: median "
                             f"{t['median_s']:.3f} s over seeds {cmp['seeds']} (target <= 0.15 s: "
                             f"{'met' if t['median_s'] <= 0.15 else 'unmet'}); batch update {t['batch_median_s']:.3f} s;"
                             f" numpy-only walk for ACO {t['aco_numpy_s']:.3f} s vs compiled {t['aco_numba_s']:.3f} s")
        b = extra.get("berlin")
        if b is not None:
            lines.append(f"- Berlin_1_256: {b['skipped']}" if "skipped" in b else
                         f"- Berlin_1_256 (256x256), longest scenario row {tuple(b['start'])} -> {tuple(b['goal'])}, "
                         f"A* {b['astar']:.2f}: APF-AC {b['time_s']:.2f} s (target <= 5 s: "
                         f"{'met' if b['time_s'] <= 5 else 'unmet'}), peak {b['peak_traced_mb']:.1f} MB traced "
                         f"(tracemalloc; target <= 200 MB: {'met' if b['peak_traced_mb'] <= 200 else 'unmet'}), max RSS of"
                         f" the planning process {b['max_rss_mb']:.0f} MB ({b['rss_before_plan_mb']:.0f} MB before"
                         f" planning: Python, numpy, scipy, numba), length {_num(b['length'])} "
                         f"({_num(b['gap_pct'])} % over A*), {b['lost_ants']} lost ants")
        lines.append("")
    return "\n".join(lines)


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


class _CountingPmpAco:
    """python-motion-planning's ACO with its ant steps counted (one getNeighbor call per step)."""

    def __new__(cls, pmp, *args, **kwargs):
        class Counting(pmp.ACO):
            calls = 0

            def getNeighbor(self, node):  # noqa: N802 - pmp's name
                Counting.calls += 1
                return super().getNeighbor(node)

        return Counting(*args, **kwargs)


def compare_pmp(case: Case, ants: int, iterations: int, seeds: list[int]) -> dict[str, Any]:
    """Our ACO against python-motion-planning 1.1.1's ACO on ``case``: same ants, iterations,
    step limit (pmp's), seeds; timed in this run. APF-AC beside."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import python_motion_planning as pmp
    except ImportError as exc:
        return {"skipped": f"python-motion-planning is not importable ({exc}); "
                           "pip install 'python-motion-planning==1.1.1' (extra 'bench') to compare"}
    from companion.planning import colony, kernels

    kernels.warm_up()
    rows, cols = case.grid.shape
    env = pmp.Grid(cols + 2, rows + 2)  # pmp walls the border itself: shift our cells by one
    obstacles = set(env.obstacles)
    for r, c in zip(*np.nonzero(case.grid.inflated)):
        obstacles.add((int(c) + 1, int(r) + 1))
    env.update(obstacles)
    # pmp's own step limit: x_range * y_range / 2 + max(x_range, y_range); ours gets the same
    max_steps = int(env.x_range * env.y_range / 2 + max(env.x_range, env.y_range))
    free_cells = env.x_range * env.y_range - len(env.obstacles)
    load = _load()
    out: dict[str, Any] = {"ants": ants, "iterations": iterations, "max_steps": max_steps, "seeds": seeds, "load": load}
    pmp_t, pmp_steps, pmp_len = [], [], []
    for seed in seeds:
        random.seed(seed)  # pmp samples with the random module
        planner = _CountingPmpAco(pmp, (case.start[1] + 1, case.start[0] + 1), (case.goal[1] + 1, case.goal[0] + 1),
                                  env, n_ants=ants, alpha=1.0, beta=8.0, rho=0.3, Q=1.0, max_iter=iterations)
        calls0 = type(planner).calls
        t0 = time.perf_counter()
        cost, _path, _ = planner.plan()
        pmp_t.append(time.perf_counter() - t0)
        pmp_steps.append(type(planner).calls - calls0 - free_cells)  # minus the pheromone set-up calls
        pmp_len.append(float(cost) if cost else math.nan)

    def ours(fn: Callable[[np.random.Generator], PlanResult]) -> dict[str, Any]:
        ts, st, ln = [], [], []
        for seed in seeds:
            t0 = time.perf_counter()
            r = fn(np.random.default_rng(seed))
            ts.append(time.perf_counter() - t0)
            st.append(r.ant_steps)
            ln.append(r.length)
        return {"wall_s": float(np.mean(ts)), "median_s": float(np.median(ts)),
                "steps_per_s": sum(st) / sum(ts), "length": float(np.mean(ln))}

    g, s, e = case.grid, case.start, case.goal
    aco = ours(lambda rng: plan_aco(g, s, e, AcoParams(ants=ants, iterations=iterations, max_steps=max_steps), rng))
    apf_ac = ours(lambda rng: plan_apf_ac(g, s, e, ApfAcParams(ants=ants, iterations=iterations, max_steps=max_steps),
                                          rng))
    default = ours(lambda rng: plan_apf_ac(g, s, e, ApfAcParams(ants=ants, iterations=iterations), rng))
    batch = ours(lambda rng: plan_apf_ac(g, s, e, ApfAcParams(ants=ants, iterations=iterations,
                                                              local_update="iteration"), rng))
    with colony.use_engine("numpy"):
        aco_np = ours(lambda rng: plan_aco(g, s, e, AcoParams(ants=ants, iterations=iterations), rng))
    aco_nb = ours(lambda rng: plan_aco(g, s, e, AcoParams(ants=ants, iterations=iterations), rng))
    pmp_row = {"wall_s": float(np.mean(pmp_t)), "steps_per_s": sum(pmp_steps) / sum(pmp_t),
               "length": float(np.nanmean(pmp_len)) if not all(math.isnan(x) for x in pmp_len) else None}
    out.update(pmp=pmp_row, aco=aco, apf_ac=apf_ac, aco_ratio=pmp_row["wall_s"] / aco["wall_s"],
               apf_ac_ratio=pmp_row["wall_s"] / apf_ac["wall_s"],
               apf_ac_default={"median_s": default["median_s"], "batch_median_s": batch["median_s"],
                               "aco_numpy_s": aco_np["median_s"], "aco_numba_s": aco_nb["median_s"]},
               load_after=_load())
    return out


def berlin_measure() -> None:
    """Child-process half of :func:`berlin_run`: plan, print one JSON line (own RSS, own tracemalloc)."""
    from companion.planning import kernels

    kernels.warm_up()
    mai = SHARED / "benchmarks" / "movingai"
    s, e, ref = movingai_row(mai / "Berlin_1_256-random-1.scen")
    g = load_map(mai / "Berlin_1_256.map")
    opt = plan_astar(g, s, e).length
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    r = plan_apf_ac(g, s, e, ApfAcParams(), np.random.default_rng(0))
    wall = time.perf_counter() - t0
    rss_after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    tracemalloc.start()
    plan_apf_ac(g, s, e, ApfAcParams(), np.random.default_rng(0))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(json.dumps({"start": list(s), "goal": list(e), "scenario_optimum": ref, "astar": opt,
                      "length": r.length if r.success else None,
                      "gap_pct": (r.length / opt - 1) * 100 if r.success else None, "lost_ants": r.lost_ants,
                      "time_s": wall, "peak_traced_mb": peak / 1e6, "max_rss_mb": rss_after,
                      "rss_before_plan_mb": rss_before, "load": _load()}))


def berlin_run() -> dict[str, Any]:
    """APF-AC on Berlin_1_256's longest scenario row, in a fresh process so its memory is its own."""
    import subprocess

    mai = SHARED / "benchmarks" / "movingai"
    map_file, scen = mai / "Berlin_1_256.map", mai / "Berlin_1_256-random-1.scen"
    if not (map_file.is_file() and scen.is_file()):
        return {"skipped": f"{map_file} is absent"}
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    proc = subprocess.run([sys.executable, "-c", "from lab.bench.planning import berlin_measure; berlin_measure()"],
                          capture_output=True, text=True, env=env, timeout=600)
    if proc.returncode != 0:
        return {"skipped": f"the Berlin_1_256 run failed: {proc.stderr.strip().splitlines()[-1:]}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_ablation(cases: list[Case], runs: int, progress: Progress) -> dict[str, Any]:
    rows: dict[str, Any] = {}
    for variant, kw in ABLATION.items():
        params = replace(ApfAcParams(), **kw)
        rows[variant] = {}
        for case in cases:
            res = run_seeds(case, variant, lambda g, s, e, rng, p=params: plan_apf_ac(g, s, e, p, rng), runs, progress)
            rows[variant][case.name] = summarise(res, case)
    return {"runs": runs, "maps": [c.name for c in cases], "rows": rows}


def set_cases(name: str, count: int | None) -> list[Case]:
    """The first ``count`` generated maps of set ``name`` (:func:`companion.planning.mapgen.map_set`)."""
    from companion.planning.mapgen import map_set

    return [Case(m.name, m.grid, m.start, m.goal, m.optimum) for m in map_set(name, count)]


def run_figures(r: PlanResult, case: Case) -> dict[str, float | None]:
    """One run's figures for the set tables (None where a failed run has none)."""
    ok = r.success
    return {"lost_ants": float(r.lost_ants),
            "convergence_iteration": float(r.convergence_iteration) if ok and r.convergence_iteration else None,
            "gap_pct": max((r.length / case.optimum - 1.0) * 100.0, 0.0) if ok else None,
            "length": float(r.length) if ok else None, "runtime_s": float(r.runtime_s), "success": float(ok)}


def _mean(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def paired_p(a: list[float | None], b: list[float | None]) -> float | None:
    """Two-sided Wilcoxon signed-rank p-value of per-map means ``a`` against ``b`` (maps where both
    have a value); 1.0 when every difference is zero, None with fewer than 2 pairs."""
    from scipy.stats import wilcoxon

    pairs = [(x, y) for x, y in zip(a, b) if x is not None and y is not None]
    if len(pairs) < 2:
        return None
    d = np.array([x - y for x, y in pairs])
    if not np.any(d != 0):
        return 1.0
    return float(wilcoxon(d).pvalue)


def run_set(name: str, cases: list[Case], planners: dict[str, Planner], runs: int,
            progress: Progress | None) -> dict[str, Any]:
    """Every planner on every map of a generated set over seeds ``0 .. runs-1``: means and standard
    deviations over all runs, per-map means, paired tests of APF-AC against each other planner, goals."""
    runs_of: dict[str, list[list[dict[str, float | None]]]] = {p: [] for p in planners}
    for case in cases:
        for pname, func in planners.items():
            runs_of[pname].append([run_figures(r, case) for r in run_seeds(case, pname, func, runs, progress)])
    keys = ("lost_ants", "convergence_iteration", "gap_pct", "length", "runtime_s", "success")
    rows: dict[str, Any] = {}
    per_map: dict[str, dict[str, list[float | None]]] = {}
    for pname, maps in runs_of.items():
        flat = [f for m in maps for f in m]
        rows[pname] = {k: _stats([f[k] for f in flat if f[k] is not None]) for k in keys}
        per_map[pname] = {k: [_mean([f[k] for f in m]) for m in maps] for k in keys}
    out: dict[str, Any] = {"set": name, "maps": [c.name for c in cases], "runs": runs, "planners": rows,
                           "per_map": per_map}
    if "apf-ac" in planners:
        out["paired_p"] = {other: {k: paired_p(per_map["apf-ac"][k], per_map[other][k]) for k in keys}
                           for other in planners if other != "apf-ac"}
        out["goals"] = set_goals(per_map, out["paired_p"])
    return out


def set_goals(per_map: dict[str, dict[str, list[float | None]]], p: dict[str, dict[str, float | None]]) -> list[dict]:
    """Issue 20's goals for the faithful APF-AC on a set: figure, reference, met, paired p-value."""
    goals: list[dict[str, Any]] = []
    a = per_map["apf-ac"]
    if "aco" in per_map:
        for label, key in (("lost ants <= ACO", "lost_ants"), ("convergence iteration <= ACO", "convergence_iteration"),
                           ("gap to A* (path length) <= ACO", "gap_pct")):
            ours, ref = _mean(a[key]), _mean(per_map["aco"][key])
            goals.append({"goal": label, "apf_ac": ours, "reference": ref,
                          "met": ours is not None and ref is not None and ours <= ref, "p": p["aco"][key]})
        ratio = _mean(a["runtime_s"]) / max(_mean(per_map["aco"]["runtime_s"]) or 0.0, 1e-12)
        goals.append({"goal": "time <= 2 x ACO (same ants, iterations)", "apf_ac": ratio, "reference": 2.0,
                      "met": ratio <= 2.0, "p": p["aco"]["runtime_s"]})
    if "iaco" in per_map:
        rel = [(x / y - 1.0) * 100.0 for x, y in zip(a["length"], per_map["iaco"]["length"])
               if x is not None and y is not None]
        ours = float(np.mean(rel)) if rel else None
        goals.append({"goal": "length within 1 % of IACO (mean % over IACO)", "apf_ac": ours, "reference": 1.0,
                      "met": ours is not None and ours <= 1.0, "p": p["iaco"]["length"]})
    gap = _mean(a["gap_pct"])
    goals.append({"goal": "mean gap to A* <= 5 %", "apf_ac": gap, "reference": 5.0,
                  "met": gap is not None and gap <= 5.0, "p": None})
    return goals


def run_set_ablation(cases: list[Case], runs: int, progress: Progress | None) -> dict[str, Any]:
    """APF-AC with one reading changed at a time on ``cases`` (the first maps of the set)."""
    planners = {variant: (lambda g, s, e, rng, p=replace(ApfAcParams(), **kw): plan_apf_ac(g, s, e, p, rng))
                for variant, kw in ABLATION.items()}
    res = run_set("ablation", cases, planners, runs, progress)
    base = res["per_map"]["default"]
    res["paired_p_vs_default"] = {v: {k: paired_p(res["per_map"][v][k], base[k]) for k in ("lost_ants", "gap_pct")}
                                  for v in planners if v != "default"}
    return res


def _set_markdown(data: dict[str, Any]) -> list[str]:
    name = data["set"]
    lines = [f"## Generated {name} set ({len(data['maps'])} maps, seeds 0..{data['runs'] - 1} each)", "",
             "Mean ± std over every (map, seed) run; convergence and gap over successful runs. p: two-sided"
             " Wilcoxon signed-rank test of APF-AC's per-map means against that planner's (paired by map).", "",
             "| planner | lost ants | convergence it. | gap to A* % | success | time s | p lost | p it. | p gap | p time |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for pname, row in data["planners"].items():
        pp = data.get("paired_p", {}).get(pname, {})
        ps = " | ".join(_p(pp.get(k)) for k in ("lost_ants", "convergence_iteration", "gap_pct", "runtime_s"))
        lines.append(f"| {pname} | {_fmt(row['lost_ants'], 0)} | {_fmt(row['convergence_iteration'])} | "
                     f"{_fmt(row['gap_pct'], 2)} | {_fmt_pct(row['success'])} | {_fmt(row['runtime_s'], 3)} | {ps} |")
    lines.append("")
    if data.get("goals"):
        lines += ["| goal (faithful APF-AC) | APF-AC | reference | met | p |", "|---|---|---|---|---|"]
        for g in data["goals"]:
            lines.append(f"| {g['goal']} | {_num(g['apf_ac'])} | {_num(g['reference'])} | "
                         f"{'met' if g['met'] else '**unmet**'} | {_p(g['p'])} |")
        lines.append("")
    return lines


def _p(x: float | None) -> str:
    return "-" if x is None else (f"{x:.2g}" if x >= 1e-4 else "<1e-4")


def _fmt_pct(s: dict[str, float | None]) -> str:
    return "-" if s["mean"] is None else f"{s['mean'] * 100:.0f} %"


def _set_ablation_markdown(abl: dict[str, Any]) -> list[str]:
    lines = [f"## Ablation on the {abl.get('of', 'test')} set: APF-AC with one reading changed "
             f"({len(abl['maps'])} maps x {abl['runs']} seeds)", "",
             "p: Wilcoxon signed-rank against the default, per-map means.", "",
             "| variant | lost ants | convergence it. | gap to A* % | success | time s | p lost | p gap |",
             "|---|---|---|---|---|---|---|---|"]
    for v, row in abl["planners"].items():
        pp = abl["paired_p_vs_default"].get(v, {})
        lines.append(f"| {v} | {_fmt(row['lost_ants'], 0)} | {_fmt(row['convergence_iteration'])} | "
                     f"{_fmt(row['gap_pct'], 2)} | {_fmt_pct(row['success'])} | {_fmt(row['runtime_s'], 3)} | "
                     f"{_p(pp.get('lost_ants'))} | {_p(pp.get('gap_pct'))} |")
    lines.append("")
    return lines


#: The search space of :func:`tune`: APF-AC's parameters the paper does not give (Table 1's alpha 1,
#: beta 8, 40 ants, 100 iterations stay; xi within Table 1's 1.2-1.5; the readings stay the
#: faithful defaults). (low, high, log scale) or a tuple of choices.
TUNE_SPACE: dict[str, Any] = {
    "rho": (0.05, 0.6, False), "psi": (0.5, 10.0, True), "punish": (0.2, 3.0, True), "kappa": (0.0, 1.0, False),
    "angle_floor": (0.2, 3.0, True), "detour_scale": (1.0, 20.0, True), "beta_floor": (0.1, 1.0, False),
    "xi": (1.2, 1.5, False), "elite": ("so-far", "iteration"),
}


def tune_score(row: dict[str, Any], aco: dict[str, Any]) -> float:
    """What the search minimises: mean gap to A* (%), + 100 per failed-run share, + 10 when the
    setting loses more ants or converges later than ACO on the same maps (issue 20's goals)."""
    gap = row["gap_pct"]["mean"]
    score = (gap if gap is not None else 100.0) + 100.0 * (1.0 - (row["success"]["mean"] or 0.0))
    worse = any((row[k]["mean"] or math.inf) > (aco[k]["mean"] or 0.0) for k in ("lost_ants", "convergence_iteration"))
    return score + (10.0 if worse else 0.0)


def _sample_setting(rng: np.random.Generator) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, spec in TUNE_SPACE.items():
        if isinstance(spec[0], str):
            out[name] = spec[int(rng.integers(0, len(spec)))]
        else:
            lo, hi, log = spec
            v = math.exp(rng.uniform(math.log(lo), math.log(hi))) if log else rng.uniform(lo, hi)
            out[name] = round(float(v), 3)
    return out


def tune(settings: int, search_seed: int = 0, screen: tuple[int, int] = (20, 2), final: tuple[int, int] = (50, 3),
         top: int = 5, progress: Progress | None = None) -> dict[str, Any]:
    """Random search of :data:`TUNE_SPACE` on the **tuning set only** (``mapgen.TRAIN_SEEDS``): the
    current defaults and ``settings`` random settings (from ``search_seed``) on the first
    ``screen[0]`` tuning maps x seeds ``0..screen[1]-1``; the ``top`` best and the defaults again on
    ``final[0]`` maps x ``final[1]`` seeds. Returns every setting's figures and the winner."""
    from companion.planning.mapgen import TRAIN_SEEDS

    rng = np.random.default_rng(search_seed)
    base = ApfAcParams()
    defaults = {k: getattr(base, k) for k in TUNE_SPACE}
    candidates = [defaults] + [_sample_setting(rng) for _ in range(settings)]

    def measure(cands: list[dict[str, Any]], maps: int, runs: int) -> list[dict[str, Any]]:
        cases = set_cases("train", maps)
        planners = {"aco": PLANNERS["aco"], "iaco": PLANNERS["iaco"]}
        planners.update({str(i): (lambda g, s, e, r, p=replace(base, **c): plan_apf_ac(g, s, e, p, r))
                         for i, c in enumerate(cands)})
        res = run_set("tune", cases, planners, runs, progress)
        rows = res["planners"]
        refs.append({"maps": maps, "runs": runs, "aco": rows["aco"], "iaco": rows["iaco"]})
        return [{"params": c, "figures": rows[str(i)], "score": tune_score(rows[str(i)], rows["aco"])}
                for i, c in enumerate(cands)]

    refs: list[dict[str, Any]] = []

    screened = measure(candidates, *screen)
    best = sorted(range(1, len(screened)), key=lambda i: screened[i]["score"])[:top]
    finals = measure([candidates[0]] + [candidates[i] for i in best], *final)
    winner = min(finals, key=lambda f: f["score"])
    return {"search_seed": search_seed, "settings": settings, "space": {k: list(v) for k, v in TUNE_SPACE.items()},
            "score": tune_score.__doc__.split(":", 1)[1].strip(), "references": refs, "table1": {"alpha": base.alpha, "beta": base.beta,
                                                                      "ants": base.ants, "iterations": base.iterations},
            "screen": {"train_map_seeds": list(TRAIN_SEEDS[:screen[0]]), "ant_seeds": list(range(screen[1])),
                       "results": screened},
            "final": {"train_map_seeds": list(TRAIN_SEEDS[:final[0]]), "ant_seeds": list(range(final[1])),
                      "results": finals},
            "winner": winner, "load": _load()}


def _public(report: dict[str, Any]) -> dict[str, Any]:
    return {k: ({n: {kk: vv for kk, vv in d.items() if not kk.startswith("_")} for n, d in v.items()}
                if k == "maps" else v) for k, v in report.items()}


def run(args: argparse.Namespace) -> int:
    for name in ("runs", "movingai_runs", "speed_seeds", "set_runs", "set_maps", "ablation_maps"):
        if getattr(args, name) < 1:
            raise CompanionError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    if args.ablation_runs < 0:
        raise CompanionError(f"--ablation-runs must be at least 0, got {args.ablation_runs}")
    out = Path(args.out)
    if args.tune is not None:
        return run_tune(args)
    cases = build_cases(args.maps)
    paper_file = SHARED / "paper" / "tables.json"
    paper = json.loads(paper_file.read_text()) if paper_file.is_file() else None
    if paper is None:
        print(f"paper tables absent ({paper_file}): paper columns left out", file=sys.stderr)
    from companion.planning import kernels

    kernels.warm_up()  # compile (or load) the kernels before anything is timed
    plan_for = {c.name: list(PLANNERS) for c in cases}
    runs_for = {c.name: args.runs if c.reference is None else min(args.runs, args.movingai_runs) for c in cases}
    set_name = args.set if args.set is not None else (None if args.maps else "test")
    set_list = set_cases(set_name, args.set_maps) if set_name not in (None, "none") else []
    abl_set = set_list[:args.ablation_maps] if args.ablation_runs else []
    abl_cases = [c for c in cases if c.name in PAPER_TABLE] if args.ablation_runs and not set_list else []
    progress = Progress(sum(len(plan_for[c.name]) * runs_for[c.name] for c in cases)
                        + len(set_list) * len(SET_PLANNERS) * args.set_runs
                        + len(ABLATION) * (len(abl_cases) + len(abl_set)) * args.ablation_runs)
    report: dict[str, Any] = {"runs": args.runs, "movingai_runs": min(args.runs, args.movingai_runs),
                              "load": _load(), "maps": {}, "sets": {}, "extra": {}}
    from companion.planning.plot import plot_convergence, plot_paths

    if set_list:
        report["sets"][set_name] = run_set(set_name, set_list, {p: PLANNERS[p] for p in SET_PLANNERS},
                                           args.set_runs, progress)
        if abl_set:
            report["set_ablation"] = dict(run_set_ablation(abl_set, args.ablation_runs, progress), of=set_name)
    for case in cases:
        data = run_case(case, runs_for[case.name], plan_for[case.name], progress)
        report["maps"][case.name] = data
        plot_paths(case.grid, data["_first"], out / f"paths-{case.name}.png", start=case.start, goal=case.goal,
                   title=f"{case.name}: seed 0")
        plot_convergence(data["_curves"], out / f"convergence-{case.name}.png",
                         title=f"{case.name}: best length, mean of {runs_for[case.name]} runs")
    if abl_cases:
        report["ablation"] = run_ablation(abl_cases, args.ablation_runs, progress)
    if not args.skip_extra:
        c30 = next((c for c in cases if c.name == "complex-30"), None)
        if c30 is not None:
            cmp = compare_pmp(c30, 40, 100, list(range(args.speed_seeds)))
            report["extra"]["pmp"] = cmp
            if "skipped" in cmp:
                print(cmp["skipped"])
        report["extra"]["berlin"] = berlin_run()
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(report, paper)
    (out / "planning.md").write_text(text + "\n")
    (out / "planning.json").write_text(json.dumps(_public(report), indent=1, default=float) + "\n")
    if args.json:
        print(json.dumps(_public(report), default=float))
    else:
        print(text)
        print(f"wrote {out / 'planning.md'}, {out / 'planning.json'} and pictures")
    return 0


def run_tune(args: argparse.Namespace) -> int:
    """``--tune N``: the random search on the tuning set, written to ``--tune-out`` (JSON)."""
    if args.tune < 0:
        raise CompanionError(f"--tune must be at least 0, got {args.tune}")
    from companion.planning import kernels

    kernels.warm_up()
    progress = Progress((args.tune + 3) * 20 * 2 + 8 * 50 * 3)
    result = tune(args.tune, search_seed=args.tune_seed, progress=progress)
    path = Path(args.tune_out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1, default=float) + "\n")
    w = result["winner"]
    print(f"best of {args.tune} settings + the defaults on the tuning set: {json.dumps(w['params'])} "
          f"(score {w['score']:.3f}); wrote {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("planning", help="planners vs A* and the paper's Tables 2/3, like for like")
    parser.add_argument("--runs", type=int, default=30, help="seeds per ant planner and map (default 30)")
    parser.add_argument("--movingai-runs", type=int, default=10,
                        help="at most this many seeds on each MovingAI map (default 10)")
    parser.add_argument("--ablation-runs", type=int, default=3,
                        help="seeds per APF-AC ablation variant and map: on the set's first --ablation-maps maps, "
                        "else on simple-20/complex-30 (default 3; 0 = none)")
    parser.add_argument("--speed-seeds", type=int, default=3,
                        help="seeds for the python-motion-planning speed comparison (default 3)")
    parser.add_argument("--out", default="out/bench-planning", help="output folder (default out/bench-planning)")
    parser.add_argument("--maps", nargs="+", metavar="NAME",
                        help="only these maps (simple-20, complex-30, grid20-classic, MovingAI map names, "
                        "or mission files)")
    parser.add_argument("--set", choices=("train", "test", "none"),
                        help="generated map set to run (companion.planning.mapgen; default: test, none with --maps)")
    parser.add_argument("--set-maps", type=int, default=50, help="maps of the set (default 50)")
    parser.add_argument("--set-runs", type=int, default=10, help="seeds per planner and set map (default 10)")
    parser.add_argument("--ablation-maps", type=int, default=20,
                        help="first maps of the set for the APF-AC ablation (default 20)")
    parser.add_argument("--tune", type=int, metavar="N",
                        help="instead of the bench: random search of N APF-AC settings on the tuning set only")
    parser.add_argument("--tune-seed", type=int, default=0, help="seed of the --tune search (default 0)")
    parser.add_argument("--tune-out", default="docs/planning-tuning.json", help="where --tune writes its JSON")
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object instead of the tables")
    parser.add_argument("--skip-extra", action="store_true",
                        help="skip the python-motion-planning comparison and the Berlin_1_256 run")
    parser.set_defaults(func=run)
