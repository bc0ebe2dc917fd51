"""``companion bench missions``: fly every shipped mission against the emulator and count dangerous passes.

For each mission x mode (AUTO, GUIDED) x seed: the emulator (``python -m sitl``) as a child with
the mission's world and a mean current, the companion in process (plan with the mission's planner,
upload or stream setpoints, fly to the goal), then one table row: success, collisions, dangerous
passes (the emulator counts them with the mission's ``danger_clearance_m``), the flown and the
planned minimum hull gap, mission time. Target: 0 collisions and 0 dangerous
passes everywhere. Exit 1 when any flight misses it or fails, so the command doubles as a check.

GUIDED streams setpoints on the wall clock, so it flies at a bounded speed-up with the setpoint
rate scaled to give the vehicle 10 Hz of its own time; AUTO runs at ``--speedup`` (default 5).
Both are bounded because the disarmed vehicle drifts with the current while the companion starts,
connects and uploads (wall time): at ``max`` that can carry it metres off its start, even off the map.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from companion.argtypes import current_ne, speedup, speedup_text
from companion.errors import CompanionError
from companion.mission.shipped import resolve_mission, shipped_dir

GUIDED_SPEEDUP = 5.0
AUTO_SPEEDUP = 5.0  # the emulator re-requests a mission item after 1 s of its time: 0.2 s of wall here
VEHICLE_SETPOINT_HZ = 10.0


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds must be integers like 1,2,3, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"--seeds must be non-negative integers, got {text!r}")
    return seeds


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("missions", help="fly the shipped missions (AUTO, GUIDED) and count dangerous passes")
    p.add_argument("missions", nargs="*", metavar="MISSION", help="mission TOML files or shipped names (default: every shipped mission)")
    p.add_argument("--modes", default="auto,guided", help="comma-separated: auto, guided (default both)")
    p.add_argument("--seeds", type=_seeds, default=[1, 2, 3], help="emulator seeds (default 1,2,3)")
    p.add_argument("--current", type=current_ne, default=(0.1, 0.0), metavar="N,E",
                   help="mean current, m/s north,east (default 0.1,0: 0.1 m/s towards north)")
    p.add_argument("--speedup", type=speedup, default=AUTO_SPEEDUP, help="AUTO speed-up (default 5)")
    p.add_argument("--timeout", type=float, default=300.0, metavar="S", help="per-flight mission timeout (default 300)")
    p.add_argument("--json", action="store_true", help="print one JSON object per flight")
    p.set_defaults(func=run)


def fly(mission: str, mode: str, seed: int, current_ne: tuple[float, float], *, auto_speedup: float = AUTO_SPEEDUP,
        timeout_s: float = 300.0) -> dict:
    """One flight; returns the row (planner figures from the companion, counts from the emulator)."""
    from lab.launch import EmulatorProcess
    from companion.mavlink.ports import free_udp_port
    from companion.runtime import Companion, CompanionConfig

    port = free_udp_port()
    rate = speedup_text(GUIDED_SPEEDUP if mode == "guided" else auto_speedup)
    lines: list[str] = []
    extra = {"setpoint_rate_hz": VEHICLE_SETPOINT_HZ * GUIDED_SPEEDUP} if mode == "guided" else {}
    sonar: tuple[str, ...] = ()
    from companion.mission.spec import load_mission

    if load_mission(mission).world.differs_from_map:
        # The map lacks obstacles ([world], docs/sonar.md): flown with the emulated Ping360 and
        # replanning, as `companion bench replanning` does.
        sonar_port = free_udp_port()
        sonar = ("--sonar", str(sonar_port))
        extra["sonar"] = f"127.0.0.1:{sonar_port}"
    config = CompanionConfig(master=f"udpout:127.0.0.1:{port}", gcs=(), mission=mission, execute=mode, once=True,
                             mission_timeout_s=timeout_s, statustext=False, **extra)
    companion = Companion(config, log=lines.append)  # ready before the vehicle starts drifting
    t0 = time.monotonic()
    emulator = EmulatorProcess("--mission", str(mission), "--seed", str(seed),
                               f"--current={current_ne[0]:g},{current_ne[1]:g}",  # '=': N may be negative
                               *sonar, port=port, speedup=rate)
    try:
        code = companion.run()
    finally:
        summary = emulator.stop() or {}
    report = companion.reports[-1] if companion.reports else None
    planner = report.planner if report else {}
    return {
        "mission": Path(mission).stem, "mode": mode, "seed": seed, "current_ne_m_s": list(current_ne),
        "success": bool(code == 0 and report is not None and report.success),
        "reason": report.reason if report else "; ".join(lines[-1:] + emulator.errors[-1:]),
        "collisions": summary.get("collisions"), "dangerous_passes": summary.get("dangerous_passes"),
        "flown_min_hull_gap_m": summary.get("min_clearance_m"),
        "danger_clearance_m": summary.get("danger_clearance_m"),
        "planned_min_hull_gap_m": planner.get("min_hull_gap_m"),
        "planned_close_passes": planner.get("close_passes"),
        "mission_time_s": report.mission_time_s if report else None,
        "wall_s": round(time.monotonic() - t0, 2),
        "warnings": [ln for ln in lines if ln.startswith("warning:")],
    }


def ok(row: dict) -> bool:
    return bool(row["success"] and row["collisions"] == 0 and row["dangerous_passes"] == 0)


def _f(v, digits: int = 2) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


def chosen_missions(given: list[str]) -> list[str]:
    """The mission files to fly: ``given`` (paths or shipped names), else every shipped mission."""
    missions = [str(resolve_mission(m)) for m in given] or [str(p) for p in sorted(shipped_dir().glob("*.toml"))]
    if not missions:
        raise CompanionError(f"no missions to fly: none given and none shipped in {shipped_dir()}")
    return missions


def run(args: argparse.Namespace) -> int:
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in ("auto", "guided")]
    if bad or not modes:
        raise CompanionError(f"--modes takes auto and/or guided, got {args.modes!r}")
    missions = chosen_missions(args.missions)
    from companion.mission.spec import load_mission

    for m in missions:
        load_mission(m)  # bad input: one line, exit 2, before any flight
    if not args.json:
        print(f"load {os.getloadavg()[0]:.2f}; current {args.current[0]:g},{args.current[1]:g} m/s (N,E); "
              f"AUTO at speed-up {speedup_text(args.speedup)}, GUIDED at {GUIDED_SPEEDUP:g}")
        print(f"{'mission':12s} {'mode':6s} {'seed':>4s} {'ok':>3s} {'coll':>4s} {'dang':>4s} "
              f"{'flown gap':>9s} {'plan gap':>8s} {'time s':>7s}  note")
    rows = []
    for mission in missions:
        for mode in modes:
            for seed in args.seeds:
                row = fly(mission, mode, seed, args.current, auto_speedup=args.speedup, timeout_s=args.timeout)
                rows.append(row)
                if args.json:
                    print(json.dumps(row), flush=True)
                else:
                    note = "" if row["success"] else row["reason"]
                    if row["warnings"]:
                        note = (note + " " + row["warnings"][0]).strip()
                    print(f"{row['mission']:12s} {mode:6s} {seed:4d} {'yes' if ok(row) else 'NO':>3s} "
                          f"{row['collisions'] if row['collisions'] is not None else 'n/a':>4} "
                          f"{row['dangerous_passes'] if row['dangerous_passes'] is not None else 'n/a':>4} "
                          f"{_f(row['flown_min_hull_gap_m']):>9s} {_f(row['planned_min_hull_gap_m']):>8s} "
                          f"{_f(row['mission_time_s'], 1):>7s}  {note}", flush=True)
    good = sum(ok(r) for r in rows)
    if not args.json:
        print(f"{good}/{len(rows)} flights with 0 collisions and 0 dangerous passes; load {os.getloadavg()[0]:.2f}")
    return 0 if rows and good == len(rows) else 1  # no flight proves nothing
