"""``companion bench fuzz``: >= 10^6 malformed and edge-valued frames through both programs' MAVLink
edges in process (see :mod:`lab.testing.fuzz`); prints frames, frames/s, what reached the
handlers, what was refused and the crash count (must be 0; exit 1 otherwise)."""

from __future__ import annotations

import argparse
import os

from companion.argtypes import non_negative_int, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fuzz", help="fuzz the frame parser and both programs' handlers (in process)")
    p.add_argument("--frames", type=positive_int, default=1_000_000, help="frames per program (default 10^6)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="corpus and mutation seed (default 0)")
    p.add_argument("--mission", default=None, metavar="FILE",
                   help="mission TOML for the emulator's world and the companion's map (default: the packaged simple-20)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from companion.mission.shipped import resolve_mission
    from lab.testing.fuzz import fuzz

    mission = str(resolve_mission(args.mission or "simple-20"))
    load = os.getloadavg()
    report = fuzz(args.frames, seed=args.seed, mission=mission)
    print(f"fuzz: {report.frames} frames x 3 programs (parser, emulator, companion) in {report.seconds:.1f} s "
          f"= {report.frames_per_s:.0f} frames/s per program; load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
          f"(2-core machine, shared)")
    print("  reached the handlers: " + ", ".join(f"{k} {v}" for k, v in report.delivered.items()))
    print("  bad CRC / length / garbage dropped: " + ", ".join(f"{k} {v}" for k, v in report.bad_crc.items()))
    print("  refused as malformed: " + ", ".join(f"{k} {v}" for k, v in report.rejected.items()))
    print(f"  crashes: {len(report.crashes)}")
    for c in report.crashes[:10]:
        print("   " + c.replace("\n", "\n    "))
    return 1 if report.crashes else 0
