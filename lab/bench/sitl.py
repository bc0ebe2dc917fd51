"""``companion bench sitl``: the emulator's real-time factor at ``--speedup max`` and its peak memory.

1. The process: ``python -m sitl --speedup max --duration S`` as a child with default telemetry
   streaming to a UDP socket this benchmark drains (messages really built, encoded and sent); the
   vehicle stays disarmed (no GCS arms it). Real-time factor = simulated s / wall s of the
   emulator's loop (its own summary's ``wall_s``: the interpreter's exit, ~0.5 s with numba's LLVM
   loaded, is not simulation; the startup-line-to-exit time is printed beside it); peak memory =
   the child's maximum resident set size.
2. In process, armed in ALT_HOLD (every controller running), telemetry built and encoded but not
   sent: the cost of a flying vehicle.
3. An in-process lockstep trial (:func:`lab.campaign.trial.run_trial`: scene-2, the paper's
   AUV in AUTO at 0.8 m/s, the companion's executor, every frame through MAVLink encode/decode):
   vehicle seconds per CPU second, best of ``--trials`` runs (the least disturbed by other load).
Targets (issue 12, on the slower 2-core machine): the socket emulator >= 100x real time, a trial
>= 150x real time per core, < 200 MB. Wall-clock factors need a free core: each figure is printed
with the 1-minute load average, and a target met only per CPU second says so.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import socket
import threading
import time

from companion.argtypes import positive_float
from companion.errors import CompanionError
from lab.launch import EmulatorProcess

TARGET_RTF = 100.0
TARGET_TRIAL_RTF = 150.0
TARGET_MB = 200.0
TRIAL_MISSION = "scene-2"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sitl", help="emulator real-time factor at --speedup max and peak memory")
    p.add_argument("--duration", type=positive_float, default=300.0, help="simulated seconds (default 300)")
    p.add_argument("--vehicle", default="bluerov2-heavy")
    p.add_argument("--physics-hz", type=positive_float, default=400.0, help="emulator physics rate (default 400)")
    p.add_argument("--trials", type=int, default=3, help="in-process trial runs, best of (default 3; 0 = skip)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON line")
    p.set_defaults(func=run)


def measure(duration_s: float = 300.0, vehicle: str = "bluerov2-heavy", physics_hz: float = 400.0) -> dict:
    """Run the emulator once; returns wall time, real-time factor, messages received, peak RSS."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(0.2)
    port = sink.getsockname()[1]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        listen_port = probe.getsockname()[1]
    received = [0]
    stop = threading.Event()

    def drain() -> None:
        while not stop.is_set():
            try:
                sink.recv(65535)
                received[0] += 1
            except socket.timeout:
                continue
            except OSError:
                return

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    emulator = EmulatorProcess("--out", f"127.0.0.1:{port}", "--duration", str(duration_s), "--vehicle", vehicle,
                               "--physics-hz", str(physics_hz), port=listen_port, speedup="max",
                               launch="exec")  # a fresh interpreter: the peak memory is the emulator's own
    emulator.wait_started()  # the startup line: the loop starts now
    emulator.proc.wait()
    wall = time.perf_counter() - (emulator.started_at or time.perf_counter())
    summary = emulator.wait()
    stop.set()
    reader.join(timeout=1.0)
    sink.close()
    if emulator.returncode != 0 or summary is None:
        # e.g. a bad --vehicle or --physics-hz: the emulator's own one-line error (last stderr line)
        reason = emulator.errors
        raise CompanionError(f"emulator exited with {emulator.returncode}: {reason[-1] if reason else 'no message'}")
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0  # Linux: KiB
    cpu = summary.get("cpu_s") or wall
    loop = summary.get("wall_s") or wall
    return {"sim_s": summary["time_s"], "wall_s": round(loop, 3), "process_wall_s": round(wall, 3),
            "real_time_factor": round(summary["time_s"] / loop, 1),
            "cpu_s": cpu, "real_time_factor_per_cpu_s": round(summary["time_s"] / cpu, 1),
            "messages_received": received[0], "messages_per_sim_s": round(received[0] / summary["time_s"], 1),
            "peak_rss_mb": round(peak_mb, 1), "vehicle": vehicle, "physics_hz": physics_hz}


def measure_armed_in_process(duration_s: float = 120.0, vehicle: str = "bluerov2-heavy") -> dict:
    """Armed ALT_HOLD in this process: physics + autopilot + telemetry encoding, no socket."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from sitl.autopilot.modes import ALT_HOLD
    from sitl.emulator import Emulator, EmulatorConfig

    emu = Emulator(EmulatorConfig(vehicle=vehicle))
    emu.ap.arm(force=True)
    emu.ap.set_mode(ALT_HOLD)
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    steps = int(duration_s * emu.config.control_hz)
    encoded = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        for msg in emu.step():
            msg.pack(enc)
            encoded += 1
    wall = time.perf_counter() - t0
    return {"sim_s": round(emu.time_s, 3), "wall_s": round(wall, 3), "real_time_factor": round(emu.time_s / wall, 1),
            "messages_encoded": encoded}


def measure_trial(runs: int = 3) -> dict:
    """Best of ``runs`` in-process lockstep trials (see the module docstring)."""
    from lab.campaign.trial import TrialSpec, run_trial
    from companion.mission.shipped import resolve_mission

    spec = TrialSpec(mission=str(resolve_mission(TRIAL_MISSION)), planner="astar", speed_m_s=0.8, current_ne_m_s=(0.1, 0.0), seed=1)
    results = [run_trial(spec) for _ in range(runs)]
    best = max(results, key=lambda r: r.real_time_factor)
    return {"mission": TRIAL_MISSION, "runs": runs, "sim_s": best.sim_s, "cpu_s": best.cpu_s,
            "real_time_factor_per_cpu_s": round(best.real_time_factor, 1), "success": best.success,
            "worst_real_time_factor_per_cpu_s": round(min(r.real_time_factor for r in results), 1),
            "load": round(os.getloadavg()[0], 1)}


def _verdict(value: float, target: float, per_cpu: float | None = None) -> str:
    if value >= target:
        return "MET"
    if per_cpu is not None and per_cpu >= target:
        return "BELOW TARGET on the wall clock (met per CPU second: needs a free core)"
    return "BELOW TARGET"


def _crc() -> str:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    return "fastcrc" if mavlink.mcrf4xx is not None else "pure Python (install fastcrc)"


def run(args: argparse.Namespace) -> int:
    if args.trials < 0:
        raise CompanionError(f"--trials must be >= 0, got {args.trials}")
    r = measure(args.duration, args.vehicle, args.physics_hz)
    load = os.getloadavg()[0]
    armed = measure_armed_in_process(min(args.duration, 120.0), args.vehicle)
    trial = measure_trial(args.trials) if args.trials else None
    if args.json:
        print(json.dumps({**r, "load": round(load, 1), "armed_in_process": armed, "trial": trial}))
        return 0
    ok_rtf = _verdict(r["real_time_factor"], TARGET_RTF, r["real_time_factor_per_cpu_s"])
    ok_mem = "ok" if r["peak_rss_mb"] < TARGET_MB else "ABOVE TARGET"
    print(f"sitl ({r['vehicle']}, physics {r['physics_hz']:g} Hz, control 100 Hz): {r['sim_s']:.0f} s simulated in {r['wall_s']:.2f} s wall "
          f"({r['process_wall_s']:.2f} s from the startup line to the exit) "
          f"(1-min load average {load:.1f} on {os.cpu_count()} CPUs; MAVLink CRC: {_crc()})")
    print(f"  real-time factor at --speedup max: {r['real_time_factor']:.1f}x wall clock (target >= {TARGET_RTF:.0f}x: "
          f"{ok_rtf}); {r['real_time_factor_per_cpu_s']:.1f}x per CPU second of the loop (one free core)")
    print(f"  telemetry: {r['messages_received']} messages ({r['messages_per_sim_s']:.1f} per simulated second)")
    print(f"  peak memory (child RSS): {r['peak_rss_mb']:.1f} MB (target < {TARGET_MB:.0f} MB: {ok_mem})")
    print(f"  armed ALT_HOLD in process (controllers + encoding, no socket): {armed['real_time_factor']:.1f}x "
          f"({armed['sim_s']:.0f} s in {armed['wall_s']:.2f} s)")
    if trial is not None:
        print(f"  in-process lockstep trial ({trial['mission']}, paper-auv AUTO 0.8 m/s, best of {trial['runs']}): "
              f"{trial['real_time_factor_per_cpu_s']:.1f}x real time per CPU second (target >= {TARGET_TRIAL_RTF:.0f}x "
              f"per core: {_verdict(trial['real_time_factor_per_cpu_s'], TARGET_TRIAL_RTF)}; worst run "
              f"{trial['worst_real_time_factor_per_cpu_s']:.1f}x; load {trial['load']:.1f})")
    return 0
