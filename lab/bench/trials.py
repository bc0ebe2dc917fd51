"""``companion bench trials``: a fixed set of in-process trials, their figures, their speed and one
hash of every result, so a change meant to leave flights alone (a faster kernel, a leaner loop) can
show that it did: same hash before and after, and the real-time factor beside it.

The set: AUTO, GUIDED and the ADRC executor on scenes 1-3 (9 flights, paper-AUV preset, a steady
current, emulator seed 3). The hash covers each result's success and reason, mission time, energy,
dangerous passes, collisions, tracking error, distance and every flown point (``repr`` of the
floats: bit for bit). Mission times are vehicle seconds; the factor is vehicle seconds per CPU second
of the trials (planning excluded, as :attr:`TrialResult.real_time_factor`).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os

from companion.argtypes import positive_float
from lab.campaign.trial import TrialResult, TrialSpec, run_trial

SCENES = ("scene-1", "scene-2", "scene-3")
#: (executor, cruise speed m/s, mean current north, east m/s)
FLIGHTS = (("auto", 0.8, (0.1, 0.05)), ("guided", 1.5, (0.0, 0.1)), ("adrc", 0.8, (0.05, 0.0)))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trials", help="fixed in-process trials: figures, real-time factor, one hash of all results")
    p.add_argument("--seed", type=int, default=3, help="emulator seed of every trial (default 3)")
    p.add_argument("--max-s", type=positive_float, default=300.0, help="vehicle seconds at most per flight (default 300)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON line")
    p.set_defaults(func=run)


def specs(seed: int = 3, max_s: float = 300.0) -> list[TrialSpec]:
    """The benchmark's trials, in the order they fly and are hashed."""
    return [TrialSpec(mission=scene, executor=executor, speed_m_s=speed, current_ne_m_s=current, seed=seed,
                      max_s=max_s)
            for scene in SCENES for executor, speed, current in FLIGHTS]


def fingerprint(results: list[TrialResult]) -> str:
    """First 16 hex digits of a SHA-256 over the results' figures and flown points, in order."""
    h = hashlib.sha256()
    for r in results:
        record = (r.success, r.reason, r.mission_time_s, r.energy_wh, r.dangerous_passes, r.collisions,
                  r.tracking_rms_m, r.distance_m, r.flown_ne)
        h.update(repr(record).encode())
    return h.hexdigest()[:16]


def measure(seed: int = 3, max_s: float = 300.0) -> dict:
    """Fly the set; the figures per trial, the totals and the fingerprint."""
    results = [run_trial(spec) for spec in specs(seed, max_s)]
    sim = sum(r.sim_s for r in results)
    cpu = sum(r.cpu_s for r in results)
    return {
        "fingerprint": fingerprint(results), "seed": seed, "sim_s": round(sim, 2), "cpu_s": round(cpu, 3),
        "real_time_factor_per_cpu_s": round(sim / cpu, 1) if cpu > 0 else None,
        "trials": [{"mission": r.spec.mission, "executor": r.spec.executor, "speed_m_s": r.spec.speed_m_s,
                    "success": r.success, "mission_time_s": r.mission_time_s, "energy_wh": round(r.energy_wh, 5),
                    "dangerous_passes": r.dangerous_passes, "collisions": r.collisions} for r in results],
    }


def run(args: argparse.Namespace) -> int:
    r = measure(args.seed, args.max_s)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"in-process trials (paper-auv, emulator seed {args.seed}; 1-min load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    for t in r["trials"]:
        print(f"  {t['mission']:<8} {t['executor']:<6} {t['speed_m_s']:.1f} m/s  "
              f"{'ok  ' if t['success'] else 'FAIL'} {t['mission_time_s']:7.2f} s {t['energy_wh']:8.4f} Wh  "
              f"dangerous passes {t['dangerous_passes']}, collisions {t['collisions']}")
    print(f"  {r['sim_s']:.0f} s of vehicle time in {r['cpu_s']:.2f} CPU s: "
          f"{r['real_time_factor_per_cpu_s']}x real time per CPU second")
    print(f"fingerprint {r['fingerprint']} (same code and seed -> same value; any change to a flight changes it)")
    return 0
