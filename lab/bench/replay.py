"""``companion bench replay``: how close to the recorded timing ``companion replay`` sends frames.

A synthetic log (HEARTBEAT/ATTITUDE at irregular times, seeded) is replayed over loopback UDP
to a pymavlink listener at each ``--speed``; the figure is the arrival error of each frame against
its scaled recorded offset (aligned on the median, so one late first frame does not shift the
rest). Printed with the machine load, since two shared cores delay single wake-ups.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.argtypes import positive_float, positive_int

T0_NS = 1_700_000_000_000_000_000


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="replay timing error over loopback (ms, per frame)")
    p.add_argument("--frames", type=positive_int, default=200, help="frames in the synthetic log (default 200)")
    p.add_argument("--span", type=positive_float, default=4.0, metavar="S", help="log length in s (default 4)")
    p.add_argument("--speed", type=positive_float, action="append", help="replay speed, repeatable (default 1 and 4)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON line")
    p.set_defaults(func=run)


def _log(folder: Path, n: int, span_s: float, seed: int = 4) -> Path:
    from companion.recording.recorder import Recorder

    rng = np.random.default_rng(seed)
    times = np.concatenate([[0.0], np.sort(rng.uniform(0, span_s, n - 1))])
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with Recorder(folder, clock=lambda: T0_NS, background_flush=False) as rec:
        for i, t in enumerate(times):
            m = (mavlink.MAVLink_heartbeat_message(12, 3, 209, 19, 4, 3) if i % 10 == 0
                 else mavlink.MAVLink_attitude_message(i, 0.01 * i, 0, 0, 0, 0, 0))
            rec.record_frame("master", "in", bytes(m.pack(enc)), t_ns=T0_NS + int(t * 1e9))
    return rec.path


def measure(path: Path, speed: float) -> dict:
    """Replay ``path`` at ``speed`` to a loopback listener; arrival error percentiles in ms."""
    from companion.mavlink.ports import free_udp_port
    from companion.recording.reader import open_log
    from companion.recording.replay import ReplayOptions, plan_replay, run_replay

    port = free_udp_port()
    rx = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    arrivals: list[float] = []
    done = threading.Event()

    def listen() -> None:
        parser = mavlink.MAVLink(None)
        while not done.is_set():
            if select.select([rx.fd], [], [], 0.05)[0]:
                data = rx.recv()
                t = time.monotonic()
                arrivals.extend(t for _ in parser.parse_buffer(bytearray(data)) or [])

    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    plan = plan_replay(open_log(path), ReplayOptions(speed=speed))
    tx = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}")
    try:
        sent = run_replay(plan, tx)
        deadline = time.monotonic() + 2.0
        while len(arrivals) < sent and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        done.set()
        thread.join(2)
        tx.close()
        rx.close()
    offsets = np.array([o for o, _ in plan.frames])
    got = np.array(arrivals[:len(offsets)])
    lateness = got - offsets[:len(got)]
    err_ms = np.abs(lateness - np.median(lateness)) * 1e3
    return {"speed": speed, "frames": int(sent), "received": len(got),
            "median_ms": round(float(np.median(err_ms)), 3), "p90_ms": round(float(np.percentile(err_ms, 90)), 3),
            "max_ms": round(float(err_ms.max()), 3), "within_10ms": round(float(np.mean(err_ms < 10.0)), 4)}


def run(args: argparse.Namespace) -> int:
    speeds = args.speed or [1.0, 4.0]
    with tempfile.TemporaryDirectory() as tmp:
        path = _log(Path(tmp), args.frames, args.span)
        results = [measure(path, s) for s in speeds]
    load = os.getloadavg()
    if args.json:
        print(json.dumps({"load_avg": [round(x, 2) for x in load], "results": results}))
        return 0
    print(f"replay timing over loopback UDP, {args.frames} frames over {args.span:g} s "
          f"(load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})")
    for r in results:
        print(f"  x{r['speed']:g}: {r['received']}/{r['frames']} frames, error median {r['median_ms']:.2f} ms, "
              f"p90 {r['p90_ms']:.2f} ms, max {r['max_ms']:.2f} ms, {100 * r['within_10ms']:.1f} % within 10 ms")
    return 0
