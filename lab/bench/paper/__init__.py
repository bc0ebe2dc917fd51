"""``companion bench paper``: the paper end to end with our stack.

Planning Tables 2/3 (the planning bench's planners and statistics), flight Table 5 (each planner's
best path flown on the paper-AUV preset in lockstep with the in-process emulator, AUTO and ADRC),
and scaling (APF-AC and ACO time and memory from 20x20 to 200x200 cells and Berlin_1_256).
Writes ``DIR/report.md``, ``DIR/results.json`` and PNG figures. Jobs are independent and seeded:
``--workers N`` runs them on a local process pool with the same results as one process.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from companion.errors import CompanionError


def _progress(total: int):
    from lab.bench.planning import Progress

    bar = Progress(total)
    return bar.step


def run(args: argparse.Namespace) -> int:
    from lab.bench.paper.jobs import Settings, run_campaign
    from lab.bench.paper.report import write

    for name in ("runs", "workers", "flight_seeds"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise CompanionError(f"--{name.replace('_', '-')} must be at least 1, got {value}")
    if not (args.speedup > 0 and args.speedup != float("inf")):
        raise CompanionError(f"--speedup must be a positive number, got {args.speedup:g}")
    if args.seed < 0:
        raise CompanionError(f"--seed must be a non-negative integer, got {args.seed}")
    s = Settings.quick(seed=args.seed) if args.quick else Settings(seed=args.seed)
    changes = {}
    if args.runs is not None:
        changes["runs"] = args.runs
        changes["best_of"] = min(s.best_of, args.runs)
    if args.flight_seeds is not None:
        changes["flight_seeds"] = args.flight_seeds
    if args.processes:
        changes["processes"] = True
        changes["speedup"] = args.speedup
    if changes:
        from dataclasses import replace

        s = replace(s, **changes)
    res = run_campaign(s, workers=args.workers, dask=args.dask, progress_factory=_progress)
    command = "companion bench paper " + " ".join(shlex.quote(a) for a in sys.argv[3:]) \
        if sys.argv[1:3] == ["bench", "paper"] else "companion bench paper"
    report = write(res, Path(args.out), command)
    ft = res["flight_table"]["overall"]
    for r in ft:
        print(f"{r['row']:<16} {r['speed_m_s']:>4g} m/s  time {r['mission_time_s'] or 0:6.1f} s  energy "
              f"{r['energy_wh'] or 0:6.3f} Wh  dangerous {r['dangerous_passes_total']}  collisions {r['collisions_total']}")
    rtf = res["trial_real_time_factor"]
    if res["settings"]["processes"]:
        way, target = "process trials (emulator + companion CPU)", ""
    else:
        way, target = "in-process trials", f" (target >= 150x: {'met' if rtf >= 150 else 'UNMET'})"
    print(f"{way}: {rtf:.0f}x real time per core{target}; "
          f"load {res['load_start']} -> {res['load_end']}; wall {res['wall_s']:.0f} s")
    print(f"wrote {report}, {Path(args.out) / 'results.json'} and figures")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("paper", help="the paper's Tables 2, 3, 5 and the scaling question, with our stack")
    p.add_argument("--out", default="out/bench-paper", help="output folder (default out/bench-paper)")
    p.add_argument("--runs", type=int, help="planning seeds per planner and map (default 30, --quick 3)")
    p.add_argument("--flight-seeds", type=int, help="emulator seeds per flight (default 3, --quick 1)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (default 1: this process)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="submit the jobs to this Dask distributed scheduler (optional extra 'dask')")
    p.add_argument("--seed", type=int, default=0, help="first seed of every seeded part (default 0)")
    p.add_argument("--quick", action="store_true",
                   help="3 runs, scenes 1-2, 0.8 m/s only, one flight seed, scaling to 100x100 (a few minutes)")
    p.add_argument("--processes", action="store_true",
                   help="fly as real processes: the emulator child over loopback UDP, the companion's run loop here")
    p.add_argument("--speedup", type=float, default=10.0,
                   help="--processes: the emulator's speed-up for AUTO flights (default 10; ADRC at most 2)")
    p.set_defaults(func=run)
