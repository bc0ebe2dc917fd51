"""The paper campaign as independent jobs: planning (Tables 2/3), flight (Table 5) and scaling.

Every job is a plain picklable tuple handled by :func:`run_job` (a top-level function, so a
local process pool or any other executor of picklable calls can run it); every job seeds its
own generators, so results depend only on the jobs, never on how many workers ran them or in
which order. :func:`run_campaign` builds the jobs, runs them (``workers`` = 1: in this process)
and returns one JSON-able dict; :mod:`lab.bench.paper.report` writes it up.

Units: lengths in cells (planning) or metres (flight), time in seconds (vehicle time for
flights, wall time for planning), energy in Wh, power in W, memory in MB.
"""

from __future__ import annotations

import math
import os
import time
import tracemalloc
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from companion.errors import ParameterError
from companion.mission.shipped import shipped_dir
from lab.campaign.trial import TrialResult, TrialSpec, run_trial
from lab.errors import HarnessError

REPO = Path(__file__).resolve().parents[3]
MISSIONS = shipped_dir()  # the packaged copy once installed
SHARED = REPO.parent / "shared"  # the paper's tables and the MovingAI maps; only beside a checkout
TABLE_PLANNERS = ("aco", "iaco", "apf-ac", "apf-ac-geodesic (ours)")
FLIGHT_PLANNERS = ("aco", "iaco", "apf-ac")  # the paper's Table 5 rows
SCENES = ("scene-1", "scene-2", "scene-3", "scene-4")
SPEEDS = (0.8, 1.5)  # paper Table 5 low / high, m/s
CURRENT_NE = (0.1, 0.05)  # mean current north/east, m/s (+ the emulator's turbulence)
SCALING_SIDES = (20, 50, 100, 200)
SCALING_PLANNERS = ("aco", "apf-ac", "apf-ac sparse")  # the last: the same APF-AC, sparse pheromone store
SCALING_DENSITY = 0.2  # share of cells blocked on a generated scaling map
TIMED_RUNS = 3  # scaling: run time = the fastest of this many identical runs
FLIGHT_VEHICLE = "paper-auv"  # the paper's Table 4 AUV
#: ADRC closes its loops over the link: in a process trial its latency in vehicle time scales with the speed-up.
ADRC_SPEEDUP = 2.0


@dataclass(frozen=True)
class Settings:
    """What one campaign runs. Seeds: planning ``seed .. seed + runs - 1``; the best path of a
    scene from ``best_of`` planner seeds from ``seed``; flights with emulator seeds ``seed + 1 ..
    seed + flight_seeds``; scaling maps and planners with ``seed``."""

    runs: int = 30
    best_of: int = 10
    flight_seeds: int = 3
    scenes: tuple[str, ...] = SCENES
    speeds: tuple[float, ...] = SPEEDS
    sides: tuple[int, ...] = SCALING_SIDES
    movingai: bool = True
    seed: int = 0
    current_ne_m_s: tuple[float, float] = CURRENT_NE
    processes: bool = False  # flights as real processes over loopback UDP (lab.campaign.processes)
    speedup: float = 10.0  # their speed-up (AUTO; ADRC at most ADRC_SPEEDUP)

    @classmethod
    def quick(cls, seed: int = 0) -> "Settings":
        return cls(runs=3, best_of=2, flight_seeds=1, scenes=("scene-1", "scene-2"), speeds=(0.8,),
                   sides=(20, 50, 100), movingai=False, seed=seed)


# -- jobs ----------------------------------------------------------------------------------------
def planning_job(case_name: str, planner: str, runs: int, first_seed: int) -> dict[str, Any]:
    """One planner on one paper map over ``runs`` seeds: the table row, the mean convergence
    curve, the first seed's result (for the path figure)."""
    from lab.bench.planning import PLANNERS, build_cases, run_seeds, summarise

    case = build_cases([case_name])[0]
    results = run_seeds(case, planner, PLANNERS[planner], runs, None, first_seed=first_seed)
    curves = np.array([r.best_length_per_iteration for r in results], dtype=float)
    row = summarise(results, case)
    row["mean_curve"] = [None if not math.isfinite(v) else float(v)
                         for v in np.where(np.isfinite(curves), curves, np.nan).mean(axis=0)] if curves.size else []
    row["first"] = results[0]
    return row


def best_path_job(scene: str, planner: str, best_of: int, first_seed: int) -> dict[str, Any]:
    """A planner's shortest path of ``best_of`` seeds on a scene's safe grid (the one the companion
    plans on), with the mission's planner parameters."""
    from companion.planning.registry import plan
    from lab.campaign.trial import mission_for

    m = mission_for(MISSIONS / f"{scene}.toml", FLIGHT_VEHICLE)
    grid = m.safe_grid(m.start, m.goal).grid
    best = None
    tried = []
    for seed in range(first_seed, first_seed + best_of):
        r = plan(grid, m.start, m.goal, planner, seed=None if planner == "astar" else seed, params=dict(m.planner))
        tried.append(r.length if r.success else None)
        if r.success and (best is None or r.length < best[1].length - 1e-9):
            best = (seed, r)
        if planner == "astar":
            break
    if best is None:
        return {"scene": scene, "planner": planner, "path": None, "lengths": tried}
    seed, r = best
    return {"scene": scene, "planner": planner, "seed": seed, "path": tuple(map(tuple, r.path)),
            "length_cells": r.length, "length_m": r.length * grid.cell_size_m, "lengths": tried,
            "lost_ants": r.lost_ants}


def scaling_grid(side: int, seed: int):
    """A ``side`` x ``side`` map with ~20 % of cells blocked in 2x2 blocks, start south-west and goal
    north-east kept free and connected (the seed is advanced until they are)."""
    from companion.planning.astar import plan_astar
    from companion.planning.grid import GridMap

    for attempt in range(100):
        rng = np.random.default_rng([seed, side, attempt])
        occ = np.zeros((side, side), dtype=bool)
        blocks = rng.random((side // 2 + 1, side // 2 + 1)) < SCALING_DENSITY
        occ[:] = np.kron(blocks, np.ones((2, 2), dtype=bool))[:side, :side]
        occ[-3:, :3] = False
        occ[:3, -3:] = False
        grid = GridMap(occupied=occ, inflated=occ.copy(), name=f"random-{side}")
        start, goal = (side - 1, 0), (0, side - 1)
        try:
            a = plan_astar(grid, start, goal)
        except Exception:  # noqa: BLE001 - unreachable: try the next layout
            continue
        if a.success:
            return grid, start, goal, a.length
    raise HarnessError(f"no connected {side}x{side} scaling map for seed {seed}")


def _scaling_planner(planner: str, stats: dict) -> Callable:
    from companion.planning.apf_ac import ApfAcParams, plan_apf_ac
    from lab.bench.planning import PLANNERS

    if planner.startswith("apf-ac"):
        params = ApfAcParams(pheromone="sparse" if planner.endswith("sparse") else "dense")
        return lambda g, s, e, rng: plan_apf_ac(g, s, e, params, rng, store_stats=stats)
    return PLANNERS[planner]


def _apf_ac_setup_peak_mb(grid, start, goal) -> float:
    """Peak traced MB of APF-AC's set-up alone (move graph, field distances, angle term): what any
    run needs before the first ant walks, whatever the pheromone store."""
    from companion.planning.apf_ac import ApfAcParams, angle_term, goal_distance_field
    from companion.planning.colony import build_graph

    params = ApfAcParams()
    tracemalloc.start()
    graph = build_graph(grid, start, goal)
    field_ = goal_distance_field(grid, goal, params)
    angle = angle_term(grid, goal, params, graph)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del graph, field_, angle
    return peak / 1e6


def scaling_job(planner: str, side: int | str, seed: int) -> dict[str, Any]:
    """Run time (wall s, fastest of :data:`TIMED_RUNS` runs) and peak traced memory (MB, another
    identical run under tracemalloc) of one planner on a generated map of ``side`` cells or the Berlin_1_256 map; for
    APF-AC also what its pheromone store held at most (MB allocated, cells with stored edges)."""
    from companion.planning.astar import plan_astar
    from companion.planning.grid import load_map
    from lab.bench.planning import movingai_row

    if side == "Berlin_1_256":
        mai = SHARED / "benchmarks" / "movingai"
        start, goal, _ = movingai_row(mai / "Berlin_1_256-random-1.scen")
        grid = load_map(mai / "Berlin_1_256.map")
        optimum = plan_astar(grid, start, goal).length
    else:
        grid, start, goal, optimum = scaling_grid(int(side), seed)
    stats: dict[str, Any] = {}
    func = _scaling_planner(planner, stats)
    func(grid, start, goal, np.random.default_rng(seed))  # warm: kernels compiled, caches built
    walls = []
    for _ in range(TIMED_RUNS):  # the fastest of a few: the others lost time to other work on the machine
        t0 = time.perf_counter()
        r = func(grid, start, goal, np.random.default_rng(seed))
        walls.append(time.perf_counter() - t0)
    wall = min(walls)
    tracemalloc.start()
    func(grid, start, goal, np.random.default_rng(seed))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    setup_mb = _apf_ac_setup_peak_mb(grid, start, goal) if planner.startswith("apf-ac") else None
    free = int((~grid.inflated).sum())
    cells = grid.rows * grid.cols
    # ACO: one dense table tau[cells + 1, 8] (its weights and deposit tables are as large again)
    store_mb = stats["peak_bytes"] / 1e6 if stats else (cells + 1) * 8 * 8 / 1e6
    return {"planner": planner, "map": f"random-{side}" if side != "Berlin_1_256" else side,
            "cells": cells, "free_cells": free, "side": grid.rows, "time_s": wall,
            "peak_mb": peak / 1e6, "setup_peak_mb": setup_mb, "pheromone_mb": store_mb, "pheromone_rows": stats.get("peak_rows", cells + 1),
            "success": r.success, "length": r.length if r.success else None, "optimum": optimum,
            "lost_ants": r.lost_ants, "ant_steps": r.ant_steps}


def run_job(job: tuple) -> Any:
    """Dispatch one job tuple ``(kind, *args)``; results are plain data (picklable)."""
    kind, *args = job
    if kind == "planning":
        return planning_job(*args)
    if kind == "best":
        return best_path_job(*args)
    if kind == "trial":
        return run_trial(args[0])
    if kind == "trial-processes":
        from lab.campaign.processes import run_trial_processes

        spec, speedup = args
        return run_trial_processes(spec, speedup=speedup)
    if kind == "scaling":
        return scaling_job(*args)
    raise ParameterError(f"unknown job kind {kind!r}")


def _warm(_: int = 0) -> None:
    from companion.planning import kernels

    kernels.warm_up()


def run_jobs(jobs: list[tuple], workers: int, progress: Callable[[str], None] = lambda label: None,
             pool: Any = None) -> list[Any]:
    """Run ``jobs`` in order (no pool) or on ``pool`` (anything with ``submit(fn, arg)`` returning
    a future with ``result()``: a process pool or :class:`DaskPool`); results in job order."""
    if pool is None:
        out = []
        for job in jobs:
            out.append(run_job(job))
            progress(_label(job))
        return out
    futures = [pool.submit(run_job, job) for job in jobs]
    out = []
    for job, fut in zip(jobs, futures):
        out.append(fut.result())
        progress(_label(job))
    return out


def _label(job: tuple) -> str:
    if job[0] in ("trial", "trial-processes"):
        s: TrialSpec = job[1]
        return f"fly {Path(s.mission).stem} {s.planner} {s.executor} {s.speed_m_s} seed {s.seed}"
    return " ".join(str(a) for a in job[:3])


def flight_jobs(s: Settings, best: list[dict[str, Any]]) -> list[tuple]:
    """The Table 5 flights on the best paths ``best`` (:func:`best_path_job` results): every planner
    in AUTO and APF-AC also with ADRC, per scene, speed and emulator seed. With ``s.processes``
    each is a process trial at ``s.speedup``, ADRC at most :data:`ADRC_SPEEDUP`."""
    paths = {(b["scene"], b["planner"]): b for b in best}
    jobs: list[tuple] = []
    for scene in s.scenes:
        for speed in s.speeds:
            for k in range(1, s.flight_seeds + 1):
                common = dict(mission=str(MISSIONS / f"{scene}.toml"), vehicle=FLIGHT_VEHICLE, speed_m_s=speed,
                              current_ne_m_s=tuple(s.current_ne_m_s), seed=s.seed + k)
                for p in ("astar", *FLIGHT_PLANNERS):
                    b = paths[(scene, p)]
                    if b["path"] is not None:
                        jobs.append(("trial", TrialSpec(planner=p, path=b["path"], executor="auto", **common)))
                b = paths[(scene, "apf-ac")]
                if b["path"] is not None:
                    jobs.append(("trial", TrialSpec(planner="apf-ac", path=b["path"], executor="adrc", **common)))
    if s.processes:
        jobs = [("trial-processes", spec, min(s.speedup, ADRC_SPEEDUP) if spec.executor == "adrc" else s.speedup)
                for _, spec in jobs]
    return jobs


# -- the campaign ------------------------------------------------------------------------------
def _trial_record(r: TrialResult) -> dict[str, Any]:
    d = asdict(r)
    d["spec"] = {k: v for k, v in d["spec"].items() if k != "path"}
    d["spec"]["mission"] = Path(r.spec.mission).stem
    d["real_time_factor"] = r.real_time_factor
    return d


def fit_exponent(x: Iterable[float], y: Iterable[float]) -> float | None:
    """Least-squares slope of log y against log x (None with fewer than two points)."""
    xs, ys = np.log(np.asarray(list(x), float)), np.log(np.asarray(list(y), float))
    if len(xs) < 2:
        return None
    return float(np.polyfit(xs, ys, 1)[0])


def flight_table(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean (over scenes and seeds) per (executor-labelled planner, speed) and per scene."""
    metrics = ("mission_time_s", "energy_wh", "avg_power_w", "dangerous_passes", "collisions", "tracking_rms_m",
               "tracking_max_m", "distance_m")
    groups: dict[tuple, list] = {}
    for t in trials:
        s = t["spec"]
        row = s["planner"] if s["executor"] == "auto" else f"{s['planner']} + {s['executor']}"
        groups.setdefault((row, s["speed_m_s"]), []).append(t)
        groups.setdefault((row, s["speed_m_s"], s["mission"]), []).append(t)

    def mean(ts, k):
        v = [t[k] for t in ts if t[k] is not None and math.isfinite(t[k])]
        return float(np.mean(v)) if v else None

    out: dict[str, Any] = {"overall": [], "per_scene": []}
    for key, ts in sorted(groups.items(), key=lambda kv: tuple(str(k) for k in kv[0])):
        rec = {"row": key[0], "speed_m_s": key[1], "trials": len(ts),
               "success_rate": sum(t["success"] for t in ts) / len(ts),
               **{k: mean(ts, k) for k in metrics},
               "dangerous_passes_total": int(sum(t["dangerous_passes"] for t in ts)),
               "collisions_total": int(sum(t["collisions"] for t in ts))}
        if len(key) == 2:
            out["overall"].append(rec)
        else:
            rec["scene"] = key[2]
            out["per_scene"].append(rec)
    return out


class DaskPool:
    """A Dask distributed client seen as an executor (``submit`` -> future with ``result()``);
    ``address`` is a scheduler address or an existing ``distributed.Client``."""

    def __init__(self, address: Any) -> None:
        from companion.errors import CompanionError

        try:
            from distributed import Client
        except ImportError:
            raise CompanionError("--dask needs the optional extra: pip install 'uw-companion[dask]'") from None
        try:
            self.client = address if isinstance(address, Client) else Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise CompanionError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        self._own = not isinstance(address, Client)
        self.client.run(_warm)

    def submit(self, fn: Callable, *args: Any):
        return self.client.submit(fn, *args, pure=False)

    def shutdown(self) -> None:
        if self._own:
            self.client.close()


def run_campaign(settings: Settings, *, workers: int = 1, dask: Any = None,
                 progress_factory: Callable[[int], Callable[[str], None]] | None = None) -> dict[str, Any]:
    """Run planning, best paths, flights and scaling; returns the results dict (JSON-able but for
    the ``first`` PlanResults kept for the figures). ``dask``: a scheduler address or Client to
    run the jobs on instead of local workers."""
    s = settings
    planning_jobs = [("planning", case, p, s.runs, s.seed) for case in ("simple-20", "complex-30")
                     for p in TABLE_PLANNERS]
    best_jobs = [("best", scene, p, s.best_of, s.seed) for scene in s.scenes for p in ("astar", *FLIGHT_PLANNERS)]
    sides: list[int | str] = list(s.sides)
    berlin = SHARED / "benchmarks" / "movingai" / "Berlin_1_256.map"
    if s.movingai and berlin.is_file():
        sides.append("Berlin_1_256")
    scaling_jobs = [("scaling", p, side, s.seed) for side in sides for p in SCALING_PLANNERS]
    n_trials = len(s.scenes) * (len(FLIGHT_PLANNERS) + 2) * len(s.speeds) * s.flight_seeds
    total = len(planning_jobs) + len(best_jobs) + n_trials + len(scaling_jobs)
    progress = progress_factory(total) if progress_factory else (lambda label: None)
    load_start = _load()
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    pool: Any = None
    if dask is not None:
        pool = DaskPool(dask)
    elif workers > 1:
        pool = ProcessPoolExecutor(max_workers=workers)
        list(pool.map(_warm, range(workers)))
    else:
        _warm()
    try:
        planning = run_jobs(planning_jobs, workers, progress, pool)
        best = run_jobs(best_jobs, workers, progress, pool)
        trials = run_jobs(flight_jobs(s, best), workers, progress, pool)
        scaling = run_jobs(scaling_jobs, workers, progress, pool)
    finally:
        if pool is not None:
            pool.shutdown()
    records = [_trial_record(t) for t in trials]
    tables: dict[str, Any] = {}
    for (case, p), row in zip([(j[1], j[2]) for j in planning_jobs], planning):
        tables.setdefault(case, {})[p] = row
    fits = {}
    for p in SCALING_PLANNERS:
        rows = [r for r in scaling if r["planner"] == p and r["map"].startswith("random-") and r["success"]]
        fits[p] = {"time_vs_cells": fit_exponent([r["cells"] for r in rows], [r["time_s"] for r in rows]),
                   "memory_vs_cells": fit_exponent([r["cells"] for r in rows], [r["peak_mb"] for r in rows]),
                   "maps": len(rows)}
    sim_s = sum(t.sim_s for t in trials)
    cpu_s = sum(t.cpu_s for t in trials)
    return {
        "settings": asdict(s), "workers": workers if dask is None else "dask", "load_start": load_start,
        "wall_s": time.perf_counter() - t0, "parent_cpu_s": time.process_time() - cpu0,
        "planning": tables, "best_paths": best, "flights": records, "flight_table": flight_table(records),
        "scaling": {"rows": scaling, "fits": fits},
        "trial_real_time_factor": sim_s / cpu_s if cpu_s > 0 else None, "trial_sim_s": sim_s, "trial_cpu_s": cpu_s,
        "load_end": _load(),
    }


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())
