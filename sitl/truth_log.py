"""The emulator's ground-truth log: true pose, velocities, currents, thrust, power, collisions.

Written with mcap's Writer in the companion's log format (Foxglove schemas, frame ``ned``), with the same
clock (wall time, ns since the Unix epoch) as the companion's log, so both files line up on one
timeline in Foxglove (open them together) or in a script. The simulation time stays in the payload.

Channels:
- ``/truth/pose`` (foxglove.PoseInFrame, frame ``ned``) and ``/tf`` ``ned`` -> ``truth_link``;
- ``/truth/state`` (``sitl.TruthState``): sim time, eta, nu, NED velocity, water current, thrust per
  thruster, wrench, electrical power, battery, distance, collisions, dangerous passes, clearance;
- ``/log`` (foxglove.Log): one line per new collision / dangerous pass / seabed contact;
- ``/truth/summary`` (``sitl.TruthSummary``): the emulator's final JSON summary, on close.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

# The log format shared with the companion: Foxglove message shapes, JSON Schemas and file names
# (no recorder); the file itself is written here with mcap's public API.
from companion.recording import foxglove
from companion.recording.naming import reserve_log_path
from companion.recording.schemas import FOXGLOVE_SCHEMAS, LINK_COUNTERS, generic_schema

_STATE_SCHEMA = generic_schema("sitl.TruthState", "emulator ground truth (NED metres, radians, body frame FRD)", {
    "time_s": {"type": "number", "description": "simulation time, s"},
    "eta": {"type": "array", "items": {"type": "number"}, "description": "north, east, down (m); roll, pitch, yaw (rad)"},
    "nu": {"type": "array", "items": {"type": "number"}, "description": "body u, v, w (m/s); p, q, r (rad/s)"},
    "velocity_ned_m_s": {"type": "array", "items": {"type": "number"}},
    "current_ned_m_s": {"type": "array", "items": {"type": "number"}, "description": "water current"},
    "thrust_n": {"type": "array", "items": {"type": "number"}, "description": "per thruster, N"},
    "wrench": {"type": "array", "items": {"type": "number"}, "description": "X, Y, Z (N); K, M, N (N m)"},
    "power_w": {"type": "number"},
    "battery": {"type": "object", "properties": {k: {"type": "number"} for k in (
        "voltage_v", "current_a", "consumed_mah", "consumed_wh", "remaining_pct")}},
    "distance_m": {"type": "number"}, "collisions": {"type": "integer"}, "dangerous_passes": {"type": "integer"},
    "seabed_contacts": {"type": "integer"}, "min_clearance_m": {"type": "number", "description": "null before any obstacle is near (inf)"},
})


_NUMBER = {"type": "number"}
_SUMMARY_SCHEMA = generic_schema("sitl.TruthSummary", "the emulator's final summary (vehicle time)", {
    "time_s": {"type": "number", "description": "simulated time, s"},
    "distance_m": {"type": "number", "description": "distance flown (true), m"},
    "energy_wh": {"type": "number", "description": "electrical energy used, Wh"},
    "collisions": {"type": "integer"}, "dangerous_passes": {"type": "integer"}, "seabed_contacts": {"type": "integer"},
    "min_clearance_m": {"type": "number", "description": "smallest hull-to-obstacle gap, m; null without obstacles"},
    "danger_clearance_m": {"type": "number", "description": "gap below which a pass counts as dangerous, m"},
    "collision_radius_m": {"type": "number", "description": "vehicle radius used for collisions, m"},
    "final_pose": {"type": "object", "description": "true pose at the end (NED m from the map corner, degrees)",
                   "properties": {k: _NUMBER for k in ("north_m", "east_m", "depth_m", "roll_deg", "pitch_deg",
                                                       "yaw_deg")}},
    "battery": {"type": "object", "properties": {k: _NUMBER for k in (
        "voltage_v", "current_a", "consumed_mah", "consumed_wh", "remaining_pct")}},
    "vehicle": {"type": "string", "description": "vehicle preset"},
    "mode": {"type": "string", "description": "flight mode at the end"}, "armed": {"type": "boolean"},
    "wall_s": {"type": "number", "description": "wall-clock seconds of the loop"},
    "cpu_s": {"type": "number", "description": "CPU seconds of the loop"},
    "messages_sent": {"type": "integer", "description": "MAVLink messages sent"},
    "truth_log": {"type": "string", "description": "path of this ground-truth log"},
    "sonar": {"type": "object", "description": "the emulated Ping360's counters (with --sonar)"},
    "events": {"type": "array", "description": "each collision and dangerous pass at its closest point",
               "items": {"type": "object", "properties": {
                   "kind": {"type": "string", "description": "collision or dangerous_pass"},
                   "time_s": {"type": "number", "description": "simulated time of the closest point, s"},
                   "north_m": _NUMBER, "east_m": _NUMBER,
                   "gap_m": {"type": "number", "description": "hull-to-obstacle gap there, m (negative: overlap)"}}}},
    "link": {**LINK_COUNTERS, "description": "the emulator's link counters (frames, bad CRC, loss, signing)"},
    "rejected": {"type": "object", "description": "refused setpoints, commands and mission items, by kind",
                 "properties": {k: {"type": "integer"} for k in ("setpoints", "commands", "mission_items")}}})


def _json_safe(value: Any) -> Any:
    """NaN/inf -> None (JSON has no such numbers; Foxglove reads null), numpy scalars -> numbers."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    item = getattr(value, "item", None)
    return _json_safe(item()) if item is not None else value


class TruthLogger:
    """Samples a :class:`sitl.simulation.Simulation` into an MCAP at ``rate_hz`` of simulation time.

    The chunk in progress is written out whenever it holds data older than ``flush_interval_s``
    of log time, so a killed emulator leaves a readable log (see ``companion log repair``).
    """

    def __init__(self, path: Path, *, rate_hz: float = 20.0, clock: Callable[[], int] = time.time_ns,
                 name: str = "sitl-truth", flush_interval_s: float = 0.5) -> None:
        self.path: Path | None = path
        self._clock = clock
        self.period_s = 1.0 / rate_hz
        self._next_s = 0.0
        self._counts = (0, 0, 0)
        self._flush_ns = int(flush_interval_s * 1e9)
        self._file = open(path, "wb")
        self._writer = Writer(self._file, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="uw-companion sitl truth log (mcap-python)")
        start_ns = int(clock())
        self._writer.add_metadata("companion", {"start_time_ns": str(start_ns), "name": name,
                                                "source": "sitl ground truth"})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._closed = False
        self._last_flush_ns = start_ns
        self._write(foxglove.STATIC_TF_TOPIC, "foxglove.FrameTransform", foxglove.world_to_ned(start_ns), start_ns)
        self._writer.flush()

    @classmethod
    def open(cls, log_dir: str | Path, *, name: str = "sitl-truth", rate_hz: float = 20.0,
             clock: Callable[[], int] = time.time_ns) -> TruthLogger:
        """A logger writing ``{log_dir}/YYYYmmdd-HHMMSS-{name}.mcap``."""
        return cls(reserve_log_path(log_dir, name, int(clock())), rate_hz=rate_hz, clock=clock, name=name)

    def _write(self, topic: str, schema_name: str, payload: Mapping[str, Any], t_ns: int,
               schema: Mapping[str, Any] | None = None) -> None:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(schema_name)
            if sid is None:
                body = schema or FOXGLOVE_SCHEMAS.get(schema_name) or generic_schema(schema_name)
                sid = self._schemas[schema_name] = self._writer.register_schema(
                    schema_name, "jsonschema", json.dumps(body, separators=(",", ":")).encode())
            cid = self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        data = json.dumps(_json_safe(payload), separators=(",", ":"), allow_nan=False).encode()
        self._writer.add_message(cid, t_ns, data, t_ns)
        if t_ns - self._last_flush_ns >= self._flush_ns:
            self._writer.flush()
            self._last_flush_ns = t_ns

    def maybe_record(self, sim: Any, t_ns: int | None = None) -> bool:
        """Record if a sample period of simulation time has passed since the last sample, and
        always when a collision, dangerous pass or seabed contact was counted."""
        counts = (sim.collisions, sim.dangerous_passes, sim.seabed_contacts)
        if sim.time_s + 1e-9 < self._next_s and counts == self._counts:
            return False
        self.record(sim, t_ns)
        return True

    def record(self, sim: Any, t_ns: int | None = None) -> None:
        """One ground-truth sample (plus log lines for new collisions / dangerous passes)."""
        if self._closed:
            return
        if t_ns is None:
            t_ns = int(self._clock())
        eta = sim.eta.tolist()
        if all(map(math.isfinite, eta)):  # a pose with NaN in it shows nothing useful in Foxglove
            q = foxglove.quaternion_from_euler(eta[3], eta[4], eta[5])
            position = {"x": float(eta[0]), "y": float(eta[1]), "z": float(eta[2])}
            self._write("/truth/pose", "foxglove.PoseInFrame", foxglove.pose_in_frame(t_ns, position, q), t_ns)
            self._write("/tf", "foxglove.FrameTransform",
                        foxglove.frame_transform(t_ns, "ned", "truth_link", position, q), t_ns)
        b = sim.battery
        self._write("/truth/state", "sitl.TruthState", {
            "time_s": sim.time_s, "eta": eta, "nu": sim.nu.tolist(), "velocity_ned_m_s": sim.velocity_ned.tolist(),
            "current_ned_m_s": sim.current_ned_m_s.tolist(), "thrust_n": sim.thrust_n.tolist(),
            "wrench": sim.wrench.tolist(), "power_w": sim.power_w,
            "battery": {"voltage_v": b.voltage_v, "current_a": b.current_a, "consumed_mah": b.consumed_mah,
                        "consumed_wh": b.consumed_wh, "remaining_pct": b.remaining_pct},
            "distance_m": sim.distance_m, "collisions": sim.collisions, "dangerous_passes": sim.dangerous_passes,
            "seabed_contacts": sim.seabed_contacts, "min_clearance_m": sim.min_clearance_m,
        }, t_ns, _STATE_SCHEMA)
        counts = (sim.collisions, sim.dangerous_passes, sim.seabed_contacts)
        where = f"at N {eta[0]:.2f} E {eta[1]:.2f} D {eta[2]:.2f} m, t {sim.time_s:.2f} s"
        for (label, level), new, old in zip((("collision", "error"), ("dangerous pass", "warning"),
                                             ("seabed contact", "warning")), counts, self._counts):
            if new > old:
                self._write("/log", "foxglove.Log",
                            foxglove.log_message(t_ns, foxglove.LEVELS[level], f"{label} #{new} {where}", "sitl"), t_ns)
        self._counts = counts
        self._next_s = sim.time_s + self.period_s

    def close(self, summary: dict | None = None) -> None:
        """Store the final summary (if given) and close the file. Idempotent."""
        if self._closed:
            return
        if summary is not None:
            t_ns = int(self._clock())
            self._write("/truth/summary", "sitl.TruthSummary", summary, t_ns, _SUMMARY_SCHEMA)
        self._closed = True
        self._writer.finish()
        self._file.close()
