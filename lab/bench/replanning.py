"""``companion bench replanning``: fly where the map is wrong, with the sonar, and count.

Missions: the shipped unknown-world missions (``unknown-wall``, ``unknown-diver``,
``unknown-harbour``), the paper-style pool scenes with 30 % of their pillars hidden
(``[world] unknown_share``, seeded), and a generated set: 50 m x 50 m pools on 100 x 100 cells of
0.5 m with mapped pillars, an unmapped wall across the straight route and unmapped blocks beside it
(odd seeds: a diver crossing at 0.3 m/s), one per seed. Each mission in AUTO and GUIDED:

* the flight with the emulated Ping360 (``sitl.sonar``) and replanning (``companion.executors.replan``),
  the companion's first plan made on its own map as ``companion run`` makes it;
* a reference flight on the true map: the first plan knows every static obstacle (the unknown ones
  rasterised onto the cells), no sonar. Its waypoint length is the optimum distance, its time the
  time a flight would take had the map been right (a moving obstacle is not on any map: the
  reference ignores it).

Figures per flight and over the run: completed, collisions and dangerous passes (the emulator's
counts: targets 0), replans, replanning time (median and worst, of the whole replan: grid, plan,
waypoints; target < 100 ms on the 100 x 100 grids), flown distance over the optimum, time lost
against the reference. In lockstep with the in-process emulator (vehicle time; the pings cross
loopback UDP). A picture per mission (``--out``): the true world and the map, the grid as the
vehicle saw it, the first, replanned and flown paths.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from companion.errors import UsageError

SHIPPED = ("unknown-wall", "unknown-diver", "unknown-harbour")
SCENES = ("scene-1", "scene-2", "scene-3", "scene-4")
REPLAN_TARGET_MS = 100.0
SONAR_TABLE = """
[sonar]
range_m = 15.0
sector_deg = 120.0
step_grad = 4
samples = 400
gain = 1
threshold = 70
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replanning", help="fly where the map is wrong (sonar + replanning), AUTO and GUIDED")
    p.add_argument("missions", nargs="*", metavar="MISSION",
                   help="mission files or shipped names (default: the shipped unknown-world missions, the "
                        "scenes with 30 %% hidden and --generated pools)")
    p.add_argument("--generated", type=int, default=3, metavar="N", help="generated 100 x 100 pools (default 3)")
    p.add_argument("--seed", type=int, default=1, help="first seed of the generated set and hidden shares (default 1)")
    p.add_argument("--unknown", type=float, default=0.3, metavar="SHARE",
                   help="share of the pool scenes' obstacles hidden from the companion ([world] unknown_share; "
                        "default 0.3)")
    p.add_argument("--modes", default="auto,guided", help="comma-separated: auto, guided (default both)")
    p.add_argument("--planner", choices=("mission", "astar", "dstar-lite"), default=None,
                   help="replanning planner for every mission (default: each mission's [replan] planner)")
    p.add_argument("--out", type=Path, default=Path("logs/bench-replanning"), metavar="DIR",
                   help="where the pictures go (default logs/bench-replanning)")
    p.add_argument("--no-pictures", action="store_true", help="no pictures")
    p.add_argument("--max-s", type=float, default=300.0, metavar="S", help="vehicle seconds per flight (default 300)")
    p.add_argument("--json", action="store_true", help="one JSON object with the run's figures and every flight")
    p.set_defaults(func=run)


# -- the missions ------------------------------------------------------------------------------------
def generated_mission(seed: int, folder: Path) -> Path:
    """A 50 m x 50 m pool (100 x 100 cells of 0.5 m): mapped pillars, an unmapped wall across the
    straight start-goal line and unmapped blocks; odd seeds add a diver crossing at 0.3 m/s."""
    rng = np.random.default_rng(10_000 + seed)
    rows = cols = 100
    s = 0.5
    occ = np.zeros((rows, cols), dtype=bool)
    start, goal = (25.25, 2.25), (25.25, 47.75)
    for _ in range(int(rng.integers(14, 22))):
        n, e = rng.uniform(3, 47), rng.uniform(6, 44)
        w = rng.uniform(1.0, 2.5)
        if abs(n - start[0]) < 3.5 and (e < 9 or e > 41):
            continue  # keep the start and the goal clear
        r0, r1 = rows - int((n + w / 2) / s), rows - int((n - w / 2) / s)
        c0, c1 = int((e - w / 2) / s), int((e + w / 2) / s)
        occ[max(r0, 0):r1, max(c0, 0):c1] = True
    r = lambda a, b: float(rng.uniform(a, b))  # noqa: E731
    lines = [f"# generated pool {seed}: 50 m x 50 m, 100 x 100 cells of 0.5 m (companion bench replanning)"]
    lines += ["".join("1" if v else "0" for v in row) for row in occ]
    (folder / f"pool-{seed}.txt").write_text("\n".join(lines) + "\n")
    wall_e, wall_len, wall_yaw = r(15, 35), r(8, 16), r(-30, 30)
    unknown = [("box", dict(north_m=start[0] + r(-3, 3), east_m=wall_e, size_north_m=wall_len, size_east_m=0.6,
                            yaw_deg=wall_yaw))]
    for _ in range(int(rng.integers(1, 4))):
        unknown.append(("box", dict(north_m=start[0] + r(-12, 12), east_m=r(10, 40), size_north_m=r(1, 3),
                                    size_east_m=r(1, 3), yaw_deg=r(0, 90))))
    world = ["[world.seabed]", "depth_m = 10.0"]
    for shape, kw in unknown:
        world += ["", "[[world.unknown]]", f'shape = "{shape}"'] + [f"{k} = {v:.2f}" for k, v in kw.items()]
    if seed % 2:
        e = r(18, 32)
        world += ["", "[[world.unknown]]", 'name = "diver"', 'shape = "cylinder"', "radius_m = 0.4",
                  f"path = [[{start[0] + 10:.1f}, {e:.1f}], [{start[0] - 10:.1f}, {e:.1f}]]", "speed_m_s = 0.3"]
    toml = f"""name = "pool-{seed}"
map = "pool-{seed}.txt"
cell_size_m = 0.5
cruise_depth_m = 2.0
cruise_speed_m_s = 0.6
acceptance_radius_m = 0.5

[origin]
lat = 33.810313
lon = -118.393867

[start]
north_m = {start[0]}
east_m = {start[1]}
[goal]
north_m = {goal[0]}
east_m = {goal[1]}

[vehicle]
radius_m = 0.37
safety_margin_m = 0.12
danger_clearance_m = 0.5

[planner]
algorithm = "astar"
{SONAR_TABLE}
[replan]
planner = "astar"

""" + "\n".join(world) + "\n"
    p = folder / f"pool-{seed}.toml"
    p.write_text(toml)
    return p


def hidden_scene(name: str, seed: int, folder: Path, share: float = 0.3) -> Path:
    """A shipped pool scene with ``share`` of its pillars hidden from the companion (``unknown_share``)."""
    from companion.mission.shipped import resolve_mission

    src = resolve_mission(name)
    text = src.read_text().replace('map = "maps/', f'map = "{src.parent}/maps/')
    tag = f"hide{round(share * 100):d}"
    text = text.replace(f'name = "{name}"', f'name = "{name}-{tag}"')
    p = folder / f"{name}-{tag}.toml"
    p.write_text(text + SONAR_TABLE + '\n[replan]\nplanner = "astar"            # not the ant colony: replans inline\n'
                 f"\n[world]\nunknown_share = {share}\nunknown_seed = {seed}\n")
    return p


# -- one flight ------------------------------------------------------------------------------------------
def fly(mission_path: Path, mode: str, *, sonar: bool, planner: str | None = None, seed: int = 1,
        max_s: float = 300.0) -> dict:
    """One flight in lockstep; returns its row (and, under ``_picture``, what the picture needs)."""
    from dataclasses import replace

    from companion.executors.auto import AutoExecutor
    from companion.executors.base import ExecutorSettings, Route
    from companion.executors.guided import GuidedExecutor
    from companion.executors.replan import ReplanningAuto, ReplanningGuided, replan_settings
    from companion.mission.items import items_for_mission
    from companion.mission.spec import load_mission
    from companion.perception.ping360_client import Ping360Client, scan_settings
    from companion.planning.clearance import safe_grid
    from companion.planning.registry import plan
    from companion.planning.waypoints import make_waypoints
    from companion.routes import RoutePlanner
    from lab.campaign.trial import Lockstep
    from sitl.emulator import Emulator, EmulatorConfig
    from sitl.sonar.udp import SonarUdp
    from sitl.world_unknown import rasterise

    spec = load_mission(mission_path)
    emu = Emulator(EmulatorConfig(mission_file=mission_path, seed=seed))
    if sonar:
        result, wp = RoutePlanner(spec).make_plan(spec.start, spec.goal, spec.cruise_depth_m)
    else:  # the reference: a first plan that knows every static obstacle
        emu.unknown.depth_m = spec.cruise_depth_m
        truth = spec.true_grid().occupied | rasterise(_static(emu.unknown), spec.rows, spec.cols, spec.cell_size_m)
        grid = safe_grid(truth, spec.start, spec.goal, cell_size_m=spec.cell_size_m, inflation_m=spec.inflation_m,
                         min_inflation_m=spec.vehicle_radius_m, keep_m=spec.keep_clearance_m, origin=spec.origin).grid
        result = plan(grid, spec.start, spec.goal, "astar")
        wp = spec.with_depths(grid, make_waypoints(grid, result.path, depth_m=spec.cruise_depth_m))
    route = Route(waypoints_ned=tuple((w.north_m, w.east_m, w.depth_m) for w in wp.waypoints),
                  acceptance_radius_m=spec.acceptance_radius_m, cruise_speed_m_s=spec.cruise_speed_m_s,
                  items=tuple(items_for_mission(wp, spec)) if mode == "auto" else ())
    track: list[tuple[float, float]] = []
    ls = Lockstep(emu, on_step=lambda: track.append((emu.sim._eta[0], emu.sim._eta[1]))
                  if emu.sim.steps % 200 == 0 else None)
    ls.origin = spec.origin
    kw = dict(plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
              settings=ExecutorSettings(mission_timeout_s=max_s))
    dev = client = None
    if sonar:
        dev = SonarUdp(emu, ("127.0.0.1", 0), seed=seed)
        emu.devices.append(dev)
        client = Ping360Client(dev.address, scan_settings(spec.sonar))
        rs = replan_settings(spec.replan, spec.sonar, str(mission_path))
        if planner is not None:
            rs = replace(rs, planner=planner)
        ex = (ReplanningAuto if mode == "auto" else ReplanningGuided)(ls.state, mission=spec, sonar=client,
                                                                       replan=rs, **kw)
    else:
        ex = (AutoExecutor if mode == "auto" else GuidedExecutor)(ls.state, **kw)
    t0 = time.monotonic()
    ls.start(ex)
    ls.run(max_s + 30.0)
    wall = time.monotonic() - t0
    if client is not None:
        client.close()
        dev.close()
    s = emu.summary()
    stats = getattr(ex, "stats", None)
    row = {"mission": spec.name, "mode": mode, "sonar": sonar, "grid": f"{spec.rows}x{spec.cols}",
           "completed": bool(ex.outcome is not None and ex.outcome.success),
           "reason": ex.outcome.reason if ex.outcome is not None else "not finished",
           "collisions": s["collisions"], "dangerous_passes": s["dangerous_passes"],
           "replans": stats.replans if stats else 0, "replan_ms": [round(x, 2) for x in stats.replan_ms] if stats else [],
           "replan_failures": stats.failures if stats else 0, "holds": stats.holds if stats else 0,
           "replanner": ex.replanner.algorithm if stats else None,
           "distance_m": s["distance_m"], "planned_m": round(wp.length_m, 3), "time_s": round(emu.time_s, 2),
           "pings": dev.device.pings if dev is not None else 0, "wall_s": round(wall, 2)}
    row["_picture"] = {"spec": spec, "emu": emu, "first": route.waypoints_ned, "track": track,
                       "replanned": list(stats.paths) if stats else [],
                       "grid": ex.view.grid.probability() if stats else None}
    return row


def _static(unknown):
    """The unknown world without its moving obstacles (no map can hold those)."""
    import copy

    w = copy.copy(unknown)
    w.obstacles = tuple(o for o in unknown.obstacles if not o.moving)
    return w


# -- the picture ------------------------------------------------------------------------------------------
def picture(sonar_row: dict, truth_row: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    pic = sonar_row["_picture"]
    spec, emu = pic["spec"], pic["emu"]
    s = spec.cell_size_m
    extent = (0, spec.cols * s, 0, spec.rows * s)
    known = spec.known_occupancy()
    true = spec.true_grid().occupied
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.2))
    ax = axes[0]
    img = np.ones((*known.shape, 3))
    img[true & ~known] = (1.0, 0.55, 0.55)  # on the map file but hidden from the companion
    img[known] = (0.25, 0.25, 0.25)
    ax.imshow(img, extent=extent, origin="upper")
    for o in emu.unknown.obstacles:
        cn, ce = o.path_ne[0]
        if o.shape == "cylinder":
            ax.add_patch(Circle((ce, cn), o.radius_m, color="tab:red", alpha=0.8))
        else:
            c, sn = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
            hu, hv = o.size_north_m / 2, o.size_east_m / 2
            corners = [(cn + u * c - v * sn, ce + u * sn + v * c) for u, v in ((hu, hv), (hu, -hv), (-hu, -hv), (-hu, hv))]
            ax.add_patch(Polygon([(e, n) for n, e in corners], color="tab:red", alpha=0.8))
        if o.moving:
            pts = np.array(o.path_ne)
            ax.plot(pts[:, 1], pts[:, 0], "r--", lw=1)
    first = np.array(pic["first"])
    ax.plot(first[:, 1], first[:, 0], "b--", lw=1.2, label="first plan (companion's map)")
    for i, p in enumerate(pic["replanned"]):
        p = np.array(p)
        ax.plot(p[:, 1], p[:, 0], color="tab:orange", lw=1.0, label="replanned" if i == 0 else None)
    tr = np.array(pic["track"])
    if len(tr):
        ax.plot(tr[:, 1], tr[:, 0], "g-", lw=1.6, label="flown (sonar)")
    tt = np.array(truth_row["_picture"]["track"]) if truth_row else np.zeros((0, 2))
    if len(tt):
        ax.plot(tt[:, 1], tt[:, 0], color="purple", lw=0.8, alpha=0.6, label="flown (true map)")
    ax.set_title(f"{spec.name} ({sonar_row['mode']}): map dark, unknown red; {sonar_row['replans']} replans, "
                 f"{sonar_row['collisions']} collisions")
    ax.set_xlabel("east m")
    ax.set_ylabel("north m")
    ax.legend(loc="lower right", fontsize=7)
    ax = axes[1]
    if pic["grid"] is not None:
        im = ax.imshow(pic["grid"], extent=extent, origin="upper", cmap="RdYlGn_r", vmin=0, vmax=1)
        fig.colorbar(im, ax=ax, fraction=0.04, label="occupancy probability")
    if len(tr):
        ax.plot(tr[:, 1], tr[:, 0], "k-", lw=0.8)
    ax.set_title("the grid as the sonar saw it (0.5 = unknown)")
    ax.set_xlabel("east m")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# -- the run ----------------------------------------------------------------------------------------------
def _median(xs):
    return round(statistics.median(xs), 2) if xs else None


def run(args: argparse.Namespace) -> int:
    from companion.mission.shipped import resolve_mission
    from companion.mission.spec import load_mission

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if not modes or any(m not in ("auto", "guided") for m in modes):
        raise UsageError(f"--modes takes auto and/or guided, got {args.modes!r}")
    if args.generated < 0:
        raise UsageError(f"--generated must be >= 0, got {args.generated}")
    if not 0.0 < args.unknown <= 1.0:
        raise UsageError(f"--unknown must be a share in (0, 1], got {args.unknown}")
    with tempfile.TemporaryDirectory(prefix="bench-replanning-") as tmp:
        folder = Path(tmp)
        if args.missions:
            missions = [resolve_mission(m) for m in args.missions]
        else:
            missions = [resolve_mission(m) for m in SHIPPED]
            missions += [hidden_scene(name, args.seed, folder, args.unknown) for name in SCENES]
            missions += [generated_mission(args.seed + i, folder) for i in range(args.generated)]
        for m in missions:
            load_mission(m)  # bad input: one line, exit 2, before any flight
        load = os.getloadavg()[0]
        if not args.json:
            print(f"load {load:.2f}; {len(missions)} missions x {', '.join(modes)}; lockstep (vehicle time)")
            print(f"{'mission':18s} {'mode':6s} {'grid':7s} {'ok':>3s} {'coll':>4s} {'dang':>4s} {'repl':>4s} "
                  f"{'ms med':>6s} {'ms max':>6s} {'dist/opt':>8s} {'t lost s':>8s}  replanner")
        rows = []
        if not args.no_pictures:
            args.out.mkdir(parents=True, exist_ok=True)
        for m in missions:
            for mode in modes:
                r = fly(m, mode, sonar=True, planner=args.planner, max_s=args.max_s)
                ref = fly(m, mode, sonar=False, max_s=args.max_s)
                r["optimum_m"] = ref["planned_m"]
                r["distance_ratio"] = round(r["distance_m"] / ref["planned_m"], 3) if ref["planned_m"] > 0 else None
                r["reference_time_s"] = ref["time_s"]
                r["reference_completed"] = ref["completed"]
                r["time_lost_s"] = round(r["time_s"] - ref["time_s"], 2)
                if not args.no_pictures:
                    picture(r, ref, args.out / f"{r['mission']}-{mode}.png")
                r.pop("_picture")
                rows.append(r)
                if not args.json:
                    ms = r["replan_ms"]
                    print(f"{r['mission']:18s} {mode:6s} {r['grid']:7s} {'yes' if r['completed'] else 'NO':>3s} "
                          f"{r['collisions']:4d} {r['dangerous_passes']:4d} {r['replans']:4d} "
                          f"{_median(ms) if ms else '-':>6} {max(ms) if ms else '-':>6} "
                          f"{r['distance_ratio'] if r['distance_ratio'] is not None else '-':>8} "
                          f"{r['time_lost_s']:8.1f}  {r['replanner']}"
                          f"{'' if r['completed'] else '  ' + r['reason']}", flush=True)
    all_ms = [x for r in rows for x in r["replan_ms"]]
    big = [x for r in rows if r["grid"] == "100x100" for x in r["replan_ms"]]
    summary = {
        "missions": len(missions), "flights": len(rows), "completed": sum(r["completed"] for r in rows),
        "collisions": sum(r["collisions"] for r in rows), "dangerous_passes": sum(r["dangerous_passes"] for r in rows),
        "replans": sum(r["replans"] for r in rows), "replan_ms_median": _median(all_ms),
        "replan_ms_max": round(max(all_ms), 2) if all_ms else None,
        "replan_ms_100x100_max": round(max(big), 2) if big else None,
        "distance_ratio_median": _median([r["distance_ratio"] for r in rows if r["distance_ratio"] is not None]),
        "time_lost_s_median": _median([r["time_lost_s"] for r in rows]),
        "load": round(load, 2), "cores": os.cpu_count(),
    }
    targets = {
        "collisions": "met" if summary["collisions"] == 0 else f"unmet: {summary['collisions']} collisions",
        "dangerous_passes": "met" if summary["dangerous_passes"] == 0 else
        f"unmet: {summary['dangerous_passes']} dangerous passes",
        "replan_ms_100x100": ("not measured (no 100x100 replan)" if not big else
                              "met" if max(big) < REPLAN_TARGET_MS else
                              f"unmet: worst {max(big):.0f} ms >= {REPLAN_TARGET_MS:g} ms (load {load:.2f})"),
    }
    summary["targets"] = targets
    if args.json:
        print(json.dumps({**summary, "rows": rows}))
    else:
        print(f"{summary['completed']}/{summary['flights']} completed, {summary['collisions']} collisions, "
              f"{summary['dangerous_passes']} dangerous passes, {summary['replans']} replans "
              f"(median {summary['replan_ms_median']} ms, worst {summary['replan_ms_max']} ms; 100x100 worst "
              f"{summary['replan_ms_100x100_max']} ms), distance/optimum median {summary['distance_ratio_median']}, "
              f"time lost median {summary['time_lost_s_median']} s; load {load:.2f}")
        print("targets: " + "; ".join(f"{k} {v}" for k, v in targets.items()))
        if not args.no_pictures:
            print(f"pictures: {args.out}/")
    return 0 if summary["completed"] == summary["flights"] and summary["collisions"] == 0 else 1
