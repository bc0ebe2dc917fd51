"""``companion demo``: emulator + companion in AUTO on the default mission, summary and plot."""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from companion.argtypes import non_negative_int, positive_float, speedup, speedup_text
from companion.errors import CompanionError, UsageError
from companion.planning.result import compile_note

if TYPE_CHECKING:
    from lab.launch import EmulatorSummary

DEFAULT_MISSION = "scene-2"  # a shipped mission, found by name wherever the package is installed

DESCRIPTION = """\
Start the ArduSub-style emulator as a child process with the mission's world, run the companion
against it (plan with the mission's planner, upload, verify, AUTO), and print a summary: planner
figures, mission time (vehicle time), distance, energy, collisions, dangerous passes and minimum
clearance. A plot of the planned vs flown path goes to --out (default out/).

While it runs, ground stations can watch: QGroundControl listens on UDP 14550 (the companion's
default --gcs), and MAVProxy can connect with  mavproxy.py --master=udpout:127.0.0.1:14560
(the demo's --gcs-listen port).
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help=f"fly a mission (default {DEFAULT_MISSION}) against the emulator and summarise it",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission_arg", nargs="?", metavar="MISSION",
                   help=f"mission TOML file or shipped mission name (default {DEFAULT_MISSION})")
    p.add_argument("--mission", metavar="FILE", help="the same as MISSION")
    p.add_argument("--execute", choices=("auto", "guided", "adrc"), default="auto", help="how to fly (default auto)")
    p.add_argument("--speedup", type=speedup, default=2.0, metavar="N", help="emulator speed-up factor or 'max' (default 2)")
    p.add_argument("--gcs", default="udpout:127.0.0.1:14550", metavar="CONN", help="ground station link")
    p.add_argument("--gcs-listen", default="udpin:127.0.0.1:14560", metavar="CONN",
                   help="ground stations that connect to us (default udpin:127.0.0.1:14560; 'none' to skip)")
    p.add_argument("--out", default="out", metavar="DIR", help="folder for the plot (default out)")
    p.add_argument("--log-dir", default="logs", metavar="DIR", help="MCAP log folder (default logs)")
    p.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    p.add_argument("--timeout", type=positive_float, default=600.0, metavar="S", help="give up after S s (default 600)")
    p.add_argument("--seed", type=non_negative_int, default=1, help="emulator noise/current seed (default 1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from companion.mavlink.ports import free_udp_port
    from companion.mission.shipped import looks_like_map
    from companion.mission.spec import load_mission
    from lab.launch import EmulatorProcess

    if args.mission_arg and args.mission and args.mission_arg != args.mission:
        raise UsageError(f"two missions given: {args.mission_arg} and --mission {args.mission}")
    given = args.mission_arg or args.mission or DEFAULT_MISSION
    if looks_like_map(given):
        raise UsageError(f"{given} is a map, not a mission: the demo flies a mission file (a TOML naming the map, "
                         f"start and goal: docs/configuration.md); to plan on the bare map: "
                         f"companion plan --map {given} --start ROW,COL --goal ROW,COL")
    mission = load_mission(given)  # bad mission: exit 2 first
    mission_file = str(mission.path.resolve())  # what the companion and the emulator child both load
    port = free_udp_port()
    # The emulator starts first, before our own heavy imports: its start-up (imports, and on a first
    # run its kernel compile) takes seconds of CPU and runs on the other core while we plan. It holds
    # its vehicle's clock at boot until we connect, so nothing drifts while we plan, even at a speed-up.
    # Its ground-truth MCAP goes beside the companion's log (same folder, same clock).
    truth = () if args.no_log else ("--log-dir", str(Path(args.log_dir).resolve()))
    # A world the map lacks obstacles of ([world], docs/sonar.md): the emulator serves its Ping360
    # and the companion flies with it, replanning (ADRC does not replan: it flies the map's plan).
    sonar = None
    if mission.world.differs_from_map and args.execute in ("auto", "guided"):
        sonar = free_udp_port()
    emulator = EmulatorProcess("--mission", mission_file, "--seed", str(args.seed), *truth, "--wait-for-connection",
                               *(("--sonar", str(sonar)) if sonar else ()), port=port, speedup=speedup_text(args.speedup))
    try:
        companion, recorder, listen = _make_companion(args, mission, port, emulator, sonar)
    except BaseException:
        emulator.stop()
        raise
    print(f"demo: mission {mission.name}, {args.execute.upper()}, emulator at speed-up {speedup_text(args.speedup)}"
          f"{f'; the map lacks obstacles: flying with the emulated Ping360 on udp {sonar}, replanning' if sonar else ''}",
          flush=True)
    print(ports_line(port, args.gcs, listen), flush=True)
    # The companion's 20 s heartbeat wait starts when it runs: let a first start's kernel compile
    # (seconds on a busy machine) end before it; a dead emulator ends this wait at once.
    emulator.wait_started(timeout_s=120.0)
    previous = signal.signal(signal.SIGTERM, lambda *_: companion.stop())
    t0 = time.monotonic()
    summary = None
    try:
        code = companion.run()
    except KeyboardInterrupt:
        companion.stop()
        code = 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        summary = emulator.stop()
        if recorder is not None:
            recorder.close()
    wall = time.monotonic() - t0
    report = companion.reports[-1] if companion.reports else None
    if code == 130:
        print("demo: interrupted; emulator stopped", file=sys.stderr)
        return 130
    if report is None:
        tail = "; ".join(emulator.errors[-3:])
        raise CompanionError(f"demo: the companion ended without a mission report{': ' + tail if tail else ''}")
    print(format_summary(report, summary, wall, recorder))
    # Named as the log (start time, -2 ...), so a second demo keeps the first one's picture.
    stem = Path(recorder.path).stem if recorder is not None and getattr(recorder, "path", None) else \
        f"{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}-demo-{mission.name}"
    plot_path = Path(args.out) / f"{stem}.png"
    try:
        plot_demo(mission, report, plot_path, events=(summary or {}).get("events") or ())
        print(f"plot: {plot_path}")
    except OSError as exc:
        print(f"demo: cannot write the plot {plot_path}: {exc}", file=sys.stderr)
    print(next_steps(recorder, summary))
    return 0 if report.success else 1


def ports_line(emulator_port: int, gcs: str, listen: tuple[str, ...]) -> str:
    """Which UDP ports the demo uses, and how a ground station reaches it."""
    text = (f"demo: ports: emulator on udp 127.0.0.1:{emulator_port} (a free port, ours only); "
            f"the companion sends to {gcs}" + (" (QGroundControl listens there)" if gcs.endswith(":14550") else ""))
    if listen:
        host_port = listen[0].split(":", 1)[1]
        host, _, port_no = host_port.rpartition(":")
        text += f" and listens on {listen[0]} (mavproxy.py --master=udpout:{host or '127.0.0.1'}:{port_no})"
    return text


def _shown(path: str | Path) -> str:
    """``path`` relative to the current folder when it lies below it (as the user named the folder)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def next_steps(recorder, emu: EmulatorSummary | None) -> str:
    """What to open next: the logs in Foxglove, their plots."""
    log = getattr(recorder, "path", None) if recorder is not None else None
    truth = (emu or {}).get("truth_log")
    truth = _shown(truth) if truth else None
    if log is None:
        return "next: run without --no-log to get an MCAP log to open in Foxglove or plot"
    lines = ["next: open the logs in Foxglove (File > Open local file) or plot them:",
             f"  companion log plot {log} --out out/plots" + (f" --truth {truth}" if truth else ""),
             f"  companion log info {log}"]
    return "\n".join(lines)


def _make_companion(args: argparse.Namespace, mission, port: int, emulator, sonar: int | None = None):
    """The companion for the emulator on ``port`` (it plans when made: a bad mission raises here),
    its recorder (None with --no-log) and the listening ground-station links."""
    from companion.commands.run import open_recorder
    from companion.runtime import Companion, CompanionConfig

    listen = () if args.gcs_listen in ("", "none") else (args.gcs_listen,)
    config = CompanionConfig(master=f"udpout:127.0.0.1:{port}", gcs=(args.gcs,), gcs_listen=listen,
                             mission=str(mission.path.resolve()), execute=args.execute, once=True,
                             mission_timeout_s=args.timeout, sonar=f"127.0.0.1:{sonar}" if sonar else None)
    recorder = None if args.no_log else open_recorder(args.log_dir, name=f"demo-{mission.name}")
    try:
        # It watches the emulator child: a dead autopilot fails the mission at once, with its words.
        companion = Companion(config, recorder=recorder, autopilot_exit=emulator.exit_reason)
    except BaseException:
        if recorder is not None:
            recorder.close()
        raise
    return companion, recorder, listen


def _fmt(v, unit: str = "", digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.{digits}f}{unit}" if isinstance(v, float) else f"{v}{unit}"


def format_summary(report, emu: EmulatorSummary | None, wall_s: float, recorder=None) -> str:
    p = report.planner
    emu = emu or {}
    lines = [
        f"mission {'SUCCEEDED' if report.success else 'FAILED'}: {report.reason}",
        f"planner {report.algorithm}: path {_fmt(p.get('length_m'), ' m')}, {p.get('waypoints', 'n/a')} waypoints, "
        f"{p.get('turns', 'n/a')} turns, runtime {_fmt(p.get('runtime_s'), ' s', 3)}{compile_note(p.get('compile_s'))}, lost ants {p.get('lost_ants', 'n/a')}, "
        f"converged at iteration {p.get('convergence_iteration', 'n/a')}",
        f"mission time {_fmt(report.mission_time_s, ' s', 1)} (vehicle time; {wall_s:.1f} s wall)",
        f"distance {_fmt(emu.get('distance_m'), ' m')}, energy {_fmt(emu.get('energy_wh'), ' Wh', 3)}, "
        f"collisions {emu.get('collisions', 'n/a')}, dangerous passes {emu.get('dangerous_passes', 'n/a')}",
        f"min clearance: planned {_fmt(report.min_clearance_m, ' m')} (path centre line to obstacles; hull gap "
        f"{_fmt(p.get('min_hull_gap_m'), ' m')}, {p.get('close_passes', 'n/a')} place(s) below the danger gap)"
        + (f", flown {_fmt(emu.get('min_clearance_m'), ' m')} (hull gap, vehicle radius "
           f"{_fmt(emu.get('collision_radius_m'), ' m')})" if 'min_clearance_m' in emu else ""),
    ]
    if recorder is not None and getattr(recorder, "path", None):
        lines.append(f"log: {recorder.path} (the companion's: MAVLink, planner, control)")
    if emu.get("truth_log"):
        lines.append(f"ground truth: {_shown(emu['truth_log'])} (the emulator's: true pose, current, thrust, power)")
    if not emu:
        lines.append("(the emulator printed no JSON summary)")
    return "\n".join(lines)


def plot_demo(mission, report, out: Path, events=()) -> None:
    """PNG of the map (obstacles, inflation), planned waypoints, the flown track (NED metres) and
    the emulator's ``events`` (collisions and dangerous passes, at the hull's closest point)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    grid = mission.load_grid()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.5 + 2.6, 6.5 * grid.rows / max(grid.cols, 1) + 0.8))
    extent = (0.0, grid.cols * grid.cell_size_m, 0.0, grid.rows * grid.cell_size_m)  # east, north
    img = np.where(grid.occupied, 1.0, np.where(grid.inflated, 0.25, 0.0))
    ax.imshow(img, cmap="Greys", vmin=0, vmax=1, extent=extent, origin="upper", interpolation="nearest")
    ax.plot([], [], "s", color="black", label="obstacle")
    if np.any(grid.inflated & ~grid.occupied):
        ax.plot([], [], "s", color=plt.get_cmap("Greys")(0.25), label="inflation margin")
    if report.waypoints_ne:
        wp = np.array(report.waypoints_ne)
        ax.plot(wp[:, 1], wp[:, 0], "o--", color="tab:blue", label="planned (waypoints)", lw=1.5)
    if report.track_ne:
        tr = np.array(report.track_ne)
        ax.plot(tr[:, 2], tr[:, 1], "-", color="tab:red", label="flown", lw=1.2)
    sn, se = mission.start_ned()
    gn, ge = mission.goal_ned()
    ax.plot([se], [sn], "g^", ms=9, label="start")
    ax.plot([ge], [gn], "r*", ms=12, label="goal")
    for kind, style, label in (("dangerous_pass", dict(marker="o", mfc="none", mec="darkorange", mew=2, ms=13),
                                "dangerous pass"),
                               ("collision", dict(marker="X", color="crimson", mec="black", ms=12), "collision")):
        pts = [(ev["east_m"], ev["north_m"], ev.get("gap_m")) for ev in events if ev.get("kind") == kind]
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], ls="none", **style,
                    label=f"{label} ({len(pts)}, closest gap {min(p[2] for p in pts):.2f} m)")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(f"{mission.name}: planned vs flown ({report.mode}, {'ok' if report.success else 'failed'})")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)  # never over the map
    ax.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
