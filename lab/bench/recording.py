"""``companion bench recording``: logged MAVLink messages per second and bytes per message.

Frames are synthetic but real: a telemetry mix like ArduSub's default streams (ATTITUDE,
GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD, SYS_STATUS, SERVO_OUTPUT_RAW, ...), encoded
and parsed back with pymavlink, so the recorder sees what a link hands it (decoded message +
exact bytes). Each frame is logged as the raw frame plus its JSON message (plus derived Foxglove
messages for the ones that have them); "messages/s" counts every MCAP message written.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.argtypes import positive_int


def synthetic_messages(n: int, seed: int = 1, *, sysid: int = 1, compid: int = 1) -> list[Any]:
    """``n`` pymavlink messages of a telemetry mix (not yet packed); values from a seeded RNG."""
    rng = np.random.default_rng(seed)
    out: list[Any] = []
    boot_ms = 1000
    for i in range(n):
        boot_ms += 10
        k = i % 12
        r = rng.normal(size=8)
        if k == 0:
            m = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                  mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | 128, 19, 4, 3)
        elif k in (1, 7):
            m = mavlink.MAVLink_attitude_message(boot_ms, *(0.1 * r[:6]))
        elif k == 2:
            m = mavlink.MAVLink_global_position_int_message(boot_ms, 338103130 + int(r[0] * 100),
                                                            -1183938670 + int(r[1] * 100), -2000, -2000,
                                                            int(r[2] * 10), int(r[3] * 10), 0, 9000)
        elif k in (3, 9):
            m = mavlink.MAVLink_local_position_ned_message(boot_ms, *(r[:6]))
        elif k == 4:
            m = mavlink.MAVLink_vfr_hud_message(0.5, 0.5, 90, 50, -2.0, 0.0)
        elif k == 5:
            m = mavlink.MAVLink_sys_status_message(0, 0, 0, 500, 15800 + int(r[0] * 10), 420, 90, 0, 0, 0, 0, 0, 0)
        elif k == 6:
            m = mavlink.MAVLink_servo_output_raw_message(boot_ms * 1000, 0, *[1500 + int(x * 50) for x in r],
                                                         *[0] * 8)
        elif k == 8:
            m = mavlink.MAVLink_scaled_pressure2_message(boot_ms, 1221.5 + r[0], 0.1, 1500, 0)
        elif k == 10:
            m = mavlink.MAVLink_system_time_message(1_700_000_000_000_000 + boot_ms * 1000, boot_ms)
        else:
            m = mavlink.MAVLink_rc_channels_message(boot_ms, 16, *[1500] * 18, 255)
        out.append(m)
    return out


def synthetic_frames(n: int, seed: int = 1, *, sysid: int = 1, compid: int = 1) -> list[tuple[Any, bytes]]:
    """``n`` (decoded message, raw frame) pairs as a link delivers them (packed, then parsed)."""
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    dec = mavlink.MAVLink(None)
    out = []
    for m in synthetic_messages(n, seed, sysid=sysid, compid=compid):
        raw = bytes(m.pack(enc))
        msg = dec.decode(bytearray(raw))
        out.append((msg, raw))
    return out


def _time_in_process(data, frames: int, tmp: str, *, with_msg: bool, tag: str) -> dict[str, float]:
    from companion.recording.recorder import Recorder

    t_ns = 1_700_000_000_000_000_000
    rec = Recorder(tmp, name=tag, background_flush=False)
    record = rec.record_frame
    n_data = len(data)
    t0 = time.perf_counter()
    for i in range(frames):
        msg, raw = data[i % n_data]
        t_ns += 1_000_000
        record("master", "in", raw, msg if with_msg else None, t_ns)
    rec.close()
    dt = time.perf_counter() - t0
    return {"seconds": dt, "messages": rec.messages_written, "frames": rec.frames_recorded,
            "bytes": Path(rec.path).stat().st_size}


def _time_process(data, frames: int, tmp: str) -> dict[str, float]:
    from companion.recording.process import ProcessRecorder

    rec = ProcessRecorder(tmp, name="process")
    time.sleep(0.3)  # let the writer process import its modules first
    n_data = len(data)
    t_ns = 1_700_000_000_000_000_000
    t0 = time.perf_counter()
    for i in range(frames):
        t_ns += 1_000_000
        rec.record_frame("master", "in", data[i % n_data][1], None, t_ns)
    t_caller = time.perf_counter() - t0
    rec.close()
    dt = time.perf_counter() - t0
    return {"seconds": dt, "caller_seconds": t_caller, "messages": rec.messages_written or 0,
            "frames": rec.frames_recorded, "bytes": Path(rec.path).stat().st_size}


def run(frames: int = 50_000, repeats: int = 3) -> dict[str, Any]:
    """Best-of-``repeats`` figures for the three ways frames get logged."""
    data = synthetic_frames(min(frames, 12_000))
    out: dict[str, Any] = {"frames": frames, "runs": repeats, "target_messages_per_s": 50_000}
    with tempfile.TemporaryDirectory() as tmp:
        cases = {
            "in_process_decoded": lambda r: _time_in_process(data, frames, tmp, with_msg=True, tag=f"a{r}"),
            "in_process_raw": lambda r: _time_in_process(data, frames, tmp, with_msg=False, tag=f"b{r}"),
            "writer_process": lambda r: _time_process(data, frames, tmp),
        }
        for name, case in cases.items():
            best = min((case(r) for r in range(repeats)), key=lambda x: x["seconds"])
            out[name] = {
                "messages_per_s": round(best["messages"] / best["seconds"]),
                "frames_per_s": round(best["frames"] / best["seconds"]),
                "bytes_per_message": round(best["bytes"] / max(1, best["messages"]), 2),
                "bytes_per_frame": round(best["bytes"] / best["frames"], 2),
            }
            if "caller_seconds" in best:
                out[name]["caller_us_per_frame"] = round(best["caller_seconds"] / best["frames"] * 1e6, 2)
    return out


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("recording", help="MCAP recorder throughput (logged messages/s, bytes/message)")
    parser.add_argument("--frames", type=positive_int, default=50_000, help="frames per run (default 50000)")
    parser.add_argument("--runs", type=positive_int, default=3, help="runs, best is reported (default 3)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    r = run(max(1, args.frames), max(1, args.runs))
    if args.json:
        print(json.dumps(r))
        return 0
    labels = {"in_process_decoded": "Recorder, decoded messages given (in-process API)",
              "in_process_raw": "Recorder, raw frames decoded by the recorder",
              "writer_process": "ProcessRecorder (companion run), to the finished file"}
    print(f"MCAP recorder, {r['frames']:,} synthetic telemetry frames, best of {r['runs']} runs "
          f"(each frame = raw + JSON message (+ derived Foxglove messages); zstd, 64 KiB chunks)")
    for key, label in labels.items():
        x = r[key]
        ok = "meets" if x["messages_per_s"] >= r["target_messages_per_s"] else "BELOW"
        line = (f"  {label}: {x['messages_per_s']:,} messages/s ({x['frames_per_s']:,} frames/s), "
                f"{x['bytes_per_message']} B/message, {x['bytes_per_frame']} B/frame; {ok} target "
                f"{r['target_messages_per_s']:,}/s")
        if "caller_us_per_frame" in x:
            line += f"; caller {x['caller_us_per_frame']} us/frame"
        print(line)
    return 0
