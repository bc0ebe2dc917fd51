"""The MCAP recorder: one file per run, every MAVLink frame raw and decoded, plus companion state.

Layout of a file (every channel is JSON with a JSON Schema; see :mod:`companion.recording.schemas`):

============================== ===================== ==========================================
topic                          schema                content
============================== ===================== ==========================================
``mavlink_raw/{link}/{in|out}`` companion.MavlinkFrame the exact frame bytes (MAVLink 1 or 2, with
                                                     extensions) base64 in ``frame``, header ids,
                                                     name (see :mod:`.rawframe`) for replay/tlog
``mavlink/{sys}/{comp}/{MSG}`` ``mavlink.{MSG}``     decoded message, ``<field>_enum`` names and
                                                     ``_meta`` (link, direction, ids, seq)
``/vehicle/location``          foxglove.LocationFix  from GLOBAL_POSITION_INT (received frames)
``/vehicle/pose``              foxglove.PoseInFrame  from ATTITUDE + LOCAL_POSITION_NED, frame ``ned``
                                                     (moved to the map's corner, see below)
``/tf``                        foxglove.FrameTransform  ``ned``->``base_link``
``/tf_static``                 foxglove.FrameTransform  ``world``->``ned`` (once, alone on its topic)
``/log``                       foxglove.Log          STATUSTEXT (name ``mavlink/{sys}/{comp}``) and events
``/planner/grid``              foxglove.Grid         occupancy of the planning map (frame ``ned``)
``/planner/scene``             foxglove.SceneUpdate  obstacles (cubes), planned path and waypoints
``/planner/result``            companion.PlannerResult  path, waypoints, metrics, convergence curve
``/control/{axis}``            companion.ControlState   reference, measurement, error, ESO, output
``/vehicle/params``            companion.ParameterSet   the vehicle's parameter set
``/vehicle/mission``           companion.Mission        the vehicle's mission items
============================== ===================== ==========================================

Log time is the time the frame was received (the injected clock, ns since the Unix epoch); MAVLink
time fields stay in the payload. Frames ``world`` (x east, y north, z up) and ``ned`` (x north,
y east, z down, origin at the map's south-west corner at the surface) let Foxglove's 3D panel show
the NED data upright. LOCAL_POSITION_NED is measured from the autopilot's EKF origin; once a map
(``record_planner`` with a grid origin) and the EKF origin (GPS_GLOBAL_ORIGIN) are known, poses are
shifted horizontally by where that origin lies on the map, so vehicle, grid and scene share one
origin (with a map but no EKF origin yet, no pose is logged rather than one in the wrong place).

Crash safety: chunks are small (64 KiB by default) and the current chunk is written out and the
file flushed whenever the chunk holds data older than ``flush_interval_s`` (checked on every record
against log time, and by a background thread against the wall clock while nothing arrives), so
after a SIGKILL everything older than about one second reads back (see
:func:`companion.recording.reader.repair`).

Parts: :mod:`~companion.recording.writer` (the MCAP file and its fast-path writer),
:mod:`~companion.recording.naming` (file names),
:mod:`~companion.recording.mavjson` (MAVLink frames -> JSON), :mod:`~companion.recording.foxglove`
(Foxglove messages), :mod:`~companion.recording.schemas` (JSON Schemas) and this module (what goes
on which channel, when the file is flushed). :class:`~companion.recording.api.LogRecorder` is the
API the companion types against.

Speed: per message type the schema, field plan, channel id and enum tables are cached; raw frames
are decoded with the message's own struct unpacker, and messages go into the chunk with one
``struct.pack``.
:class:`companion.recording.process.ProcessRecorder` runs this recorder in a child process so the
routing thread only pays for handing the bytes over.
"""

from __future__ import annotations

import json
import math
import struct
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import RecordingError
from companion.planning import geo
from companion.recording import foxglove, rawframe, schemas
from companion.recording.mavjson import MAVLINK_MAP, MessageCodec, encode_json_bytes, parse_frame, sanitize
from companion.recording.naming import reserve_log_path
from companion.recording.writer import FastWriter, compression_type, open_log_file

Clock = Callable[[], int]

RAW_ENCODING = rawframe.ENCODING
"""Message encoding of the raw channels (JSON, the frame base64 inside; see :mod:`.rawframe`)."""
#: A log stops taking MAVLink frames at this size (bytes): a flood writes ~1.4 MB/s, ~5 GB an hour.
DEFAULT_MAX_LOG_BYTES = 2 * 1024**3

class Recorder:
    """Writes one MCAP log: MAVLink frames (raw + JSON), derived Foxglove views and companion state.

    Thread-safe (one lock around the writer). Use as a context manager or call :meth:`close`.

    Args:
        log_dir: folder for the file (created if missing); the file is
            ``{log_dir}/YYYYmmdd-HHMMSS[-name].mcap`` from the clock's UTC start time
            (``-2``, ``-3``, ... appended if that name exists).
        name: optional suffix of the file name (letters, digits, ``._-`` kept).
        path: explicit file path instead of the log-dir naming (must not exist, or be empty as
            :func:`reserve_log_path` leaves it).
        clock: returns the log time in ns since the Unix epoch (default ``time.time_ns``).
        chunk_size: MCAP chunk size in bytes before compression.
        flush_interval_s: the data written out at least this often (log time and wall time).
        compression: ``"zstd"``, ``"lz4"`` or ``"none"``.
        background_flush: start a daemon thread flushing while no records arrive.
        metadata: key/values stored in an MCAP metadata record ``companion``.
    """

    def __init__(self, log_dir: str | Path = "logs", *, name: str = "", path: str | Path | None = None,
                 clock: Clock = time.time_ns, chunk_size: int = 64 * 1024, flush_interval_s: float = 0.5,
                 compression: str = "zstd", background_flush: bool = True,
                 metadata: Mapping[str, str] | None = None, max_bytes: int | None = DEFAULT_MAX_LOG_BYTES) -> None:
        self._clock = clock
        self.max_bytes = max_bytes
        self.frames_dropped = 0
        """MAVLink frames not logged because the file reached ``max_bytes`` (said in the log)."""
        self._capped = False
        self.start_ns = int(clock())
        comp = compression_type(compression)
        self.path = Path(path) if path is not None else None
        self._file = self._open_file(Path(log_dir), name)
        self._writer = FastWriter(self._file, chunk_size=chunk_size, compression=comp)
        self._writer.start(profile="", library="uw-companion recorder (mcap-python)")
        meta = {"start_time_ns": str(self.start_ns), "name": name}
        meta.update({str(k): str(v) for k, v in (metadata or {}).items()})
        self._writer.add_metadata("companion", meta)
        self._lock = threading.Lock()
        self._closed = False
        self._flush_ns = int(flush_interval_s * 1e9)
        self._flush_wall_s = flush_interval_s
        self._last_flush_ns = self.start_ns
        self._last_flush_wall = time.monotonic()
        self._pending = 0
        self.frames_recorded = 0
        """Number of :meth:`record_frame` calls (one per MAVLink frame)."""
        self.messages_written = 0
        """MCAP messages written on every channel."""
        # (link, direction) -> raw channel id, its frame encoder, the end of its frames' JSON ``_meta``
        self._raw_channels: dict[tuple[str, str], tuple[int, rawframe.ChannelEncoder, bytes]] = {}
        self._json_channels: dict[tuple[int, int, type], tuple[int, MessageCodec, str]] = {}
        self._codecs: dict[type, MessageCodec] = {}
        self._schema_ids: dict[str, int] = {}
        self._topic_channels: dict[str, int] = {}
        self._last_json_raw = b""
        self._attitude: tuple[float, float, float] | None = None
        self._position: tuple[float, float, float] | None = None
        # LOCAL_POSITION_NED is measured from the autopilot's EKF origin, the grid and scene from the
        # map's south-west corner: once both origins are known, poses are shifted onto the map.
        self._map_origin: Any = None
        self._ekf_origin: tuple[float, float] | None = None
        self._ekf_offset_ne: tuple[float, float] | None = None
        self._derived = {
            "GPS_GLOBAL_ORIGIN": self._derive_origin,
            "GLOBAL_POSITION_INT": self._derive_location,
            "ATTITUDE": self._derive_attitude,
            "LOCAL_POSITION_NED": self._derive_position,
            "STATUSTEXT": self._derive_statustext,
        }
        with self._lock:
            # A topic of its own: a player seeking back keeps the newest message per topic, which on
            # /tf would be a ned -> base_link and the tree would lose ``world``.
            self._write_json(foxglove.STATIC_TF_TOPIC, "foxglove.FrameTransform", foxglove.world_to_ned(self.start_ns),
                             self.start_ns)
            self._flush_locked(self.start_ns)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if background_flush:
            self._thread = threading.Thread(target=self._flush_loop, name="recorder-flush", daemon=True)
            self._thread.start()

    # --- file ---------------------------------------------------------------------------------
    def _open_file(self, log_dir: Path, name: str):
        if self.path is None:
            self.path = reserve_log_path(log_dir, name, self.start_ns)
        return open_log_file(self.path)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Write the last chunk, the summary section (schemas, channels, statistics, chunk and
        message indexes) and the footer; close the file. Idempotent."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=2.0)
        with self._lock:
            if self._closed:
                return
            self._closed = True
            if self._capped:
                self._writer.add_metadata("companion_limits", {"max_bytes": str(self.max_bytes),
                                                               "frames_dropped": str(self.frames_dropped)})
            self._writer.finish()
            self._file.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def now(self) -> int:
        """The recorder's clock: log time now, ns since the Unix epoch."""
        return int(self._clock())

    def flush(self) -> None:
        """Write the chunk in progress and flush the file now."""
        with self._lock:
            if not self._closed:
                self._flush_locked(self._clock())

    def _flush_locked(self, t_ns: int) -> None:
        self._writer.flush()
        if self.max_bytes is not None and not self._capped and self._file.tell() >= self.max_bytes:
            # Frames stop here (a flood fills ~5 GB an hour); events, counters and the summary go on.
            self._capped = True
            self._write_json("/log", "foxglove.Log", foxglove.log_message(
                t_ns, foxglove.LEVELS["warning"], f"log size limit of {self.max_bytes / 2**20:.0f} MiB reached: "
                "MAVLink frames are no longer logged (their count is in the metadata 'companion_limits')",
                "companion"), t_ns)
            self._writer.flush()
        self._pending = 0
        self._last_flush_ns = t_ns
        self._last_flush_wall = time.monotonic()

    def _flush_loop(self) -> None:
        while not self._stop.wait(self._flush_wall_s / 2):
            with self._lock:
                if (not self._closed and self._pending
                        and time.monotonic() - self._last_flush_wall >= self._flush_wall_s):
                    self._flush_locked(self._clock())

    # --- channels -----------------------------------------------------------------------------
    def _schema_id(self, name: str, schema: Mapping[str, Any] | bytes | None) -> int:
        sid = self._schema_ids.get(name)
        if sid is None:
            if schema is None:
                schema = (schemas.FOXGLOVE_SCHEMAS.get(name) or schemas.COMPANION_SCHEMAS.get(name)
                          or schemas.generic_schema(name))
            data = schema if isinstance(schema, bytes) else json.dumps(schema, separators=(",", ":")).encode()
            sid = self._schema_ids[name] = self._writer.register_schema(name, "jsonschema", data)
        return sid

    def _json_channel(self, topic: str, schema_name: str, schema: Mapping[str, Any] | bytes | None = None) -> int:
        cid = self._topic_channels.get(topic)
        if cid is None:
            cid = self._writer.register_channel(topic, "json", self._schema_id(schema_name, schema))
            self._topic_channels[topic] = cid
        return cid

    def _raw_channel(self, link: str, direction: str) -> tuple[int, rawframe.ChannelEncoder, bytes]:
        if direction not in ("in", "out"):
            raise RecordingError(f"direction must be 'in' or 'out', not {direction!r}")
        cid = self._writer.register_channel(
            f"mavlink_raw/{link}/{direction}", RAW_ENCODING, self._schema_id(rawframe.SCHEMA_NAME, rawframe.SCHEMA),
            {"link": link, "direction": direction,
             "format": "one MAVLink v1/v2 frame per message, exact bytes as on the wire, base64 in 'frame'"})
        meta_tail = f',"link":{json.dumps(link)},"direction":{json.dumps(direction)}}}}}'.encode()
        entry = self._raw_channels[(link, direction)] = (cid, rawframe.ChannelEncoder(link, direction), meta_tail)
        return entry

    def _mavlink_channel(self, sysid: int, compid: int, msg_cls: type) -> tuple[int, MessageCodec, str]:
        codec = self._codecs.get(msg_cls)
        if codec is None:
            codec = self._codecs[msg_cls] = MessageCodec(msg_cls)
        topic = f"mavlink/{sysid}/{compid}/{msg_cls.msgname}"
        cid = self._json_channel(topic, f"mavlink.{msg_cls.msgname}", codec.schema)
        meta_head = f',"_meta":{{"sysid":{sysid},"compid":{compid},"msgid":{msg_cls.id},'.encode()
        entry = self._json_channels[(sysid, compid, msg_cls)] = (cid, codec, meta_head)
        return entry

    def _write(self, channel_id: int, t_ns: int, data: bytes) -> None:
        self._writer.put(channel_id, t_ns, data)
        self.messages_written += 1
        self._pending += 1
        if t_ns - self._last_flush_ns >= self._flush_ns:
            self._flush_locked(t_ns)

    def _write_json(self, topic: str, schema_name: str, payload: Mapping[str, Any], t_ns: int,
                    schema: Mapping[str, Any] | None = None) -> None:
        cid = self._json_channel(topic, schema_name, schema)
        self._write(cid, t_ns, encode_json_bytes(payload))

    # --- recording API ------------------------------------------------------------------------
    def record_frame(self, link: str, direction: str, raw: bytes | bytearray,
                     msg: mavlink.MAVLink_message | None = None,
                     t_ns: int | None = None) -> None:
        """Log one MAVLink frame seen on ``link`` (``direction`` ``"in"`` = received, ``"out"`` = sent).

        ``raw`` is the exact frame; ``msg`` its decoded pymavlink message if the caller has it (else
        the frame is decoded here). Every call writes the raw channel ``mavlink_raw/{link}/{direction}``.
        The JSON channel ``mavlink/{sys}/{comp}/{MSG}`` holds each frame once: an "out" frame with
        the same bytes as the frame logged just before (a router forwarding what it received, or one
        frame sent to several peers) is logged raw only. Frames that do not decode are logged raw
        only. Received frames also feed the derived Foxglove channels (location, pose, log).
        ``t_ns``: receive/send time, ns since the Unix epoch (default: the recorder's clock).
        """
        if t_ns is None:
            t_ns = self._clock()
        raw = bytes(raw)
        with self._lock:
            if self._closed:
                return
            if self._capped:
                self.frames_dropped += 1
                return
            entry = self._raw_channels.get((link, direction))
            if entry is None:
                entry = self._raw_channel(link, direction)
            self._writer.put(entry[0], t_ns, entry[1](raw))
            self.messages_written += 1
            self.frames_recorded += 1
            self._pending += 1
            # A forwarded copy (or a second destination) of the frame just logged as JSON: the raw
            # channel has it, the JSON channel keeps each frame once.
            if not (direction == "out" and raw == self._last_json_raw):
                self._last_json_raw = raw
                self._record_json_frame(direction, entry[2], raw, msg, t_ns)
            if t_ns - self._last_flush_ns >= self._flush_ns:
                self._flush_locked(t_ns)

    def _record_json_frame(self, direction: str, meta_tail: bytes, raw: bytes, msg: mavlink.MAVLink_message | None,
                           t_ns: int) -> None:
        if msg is not None:
            header = msg._header
            seq, sysid, compid, msg_cls = header.seq, header.srcSystem, header.srcComponent, type(msg)
            if not getattr(msg_cls, "msgname", "") or getattr(msg_cls, "fieldtypes", None) is None \
                    or msg.get_type() == "BAD_DATA" or msg.get_type().startswith("UNKNOWN"):
                return  # BAD_DATA / unknown message: raw only
            entry = self._json_channels.get((sysid, compid, msg_cls))
            if entry is None:
                entry = self._mavlink_channel(sysid, compid, msg_cls)
            d = entry[1].from_message(msg)
        else:
            parsed = parse_frame(raw)
            if parsed is None:
                return
            seq, sysid, compid, msgid, payload = parsed
            msg_cls = MAVLINK_MAP.get(msgid)
            if msg_cls is None:
                return
            entry = self._json_channels.get((sysid, compid, msg_cls))
            if entry is None:
                entry = self._mavlink_channel(sysid, compid, msg_cls)
            try:
                d = entry[1].from_payload(payload)
            except (struct.error, UnicodeError):
                return
        jcid, codec, meta_head = entry
        body = encode_json_bytes(d)
        meta = meta_head + b'"seq":%d' % seq + meta_tail
        self._writer.put(jcid, t_ns, body[:-1] + meta if len(body) > 2 else b"{" + meta[1:])
        self.messages_written += 1
        self._pending += 1
        if direction == "in":
            derive = self._derived.get(msg_cls.msgname)
            if derive is not None:
                derive(d, sysid, compid, t_ns)

    def record_json(self, topic: str, payload: Mapping[str, Any], *, schema_name: str,
                    schema: Mapping[str, Any] | None = None, t_ns: int | None = None) -> None:
        """Log any JSON payload (sanitized: NaN -> null, big ints -> str) on ``topic``.

        ``schema`` is registered once per ``schema_name`` (a Foxglove well-known schema or a
        permissive object schema when omitted).
        """
        if t_ns is None:
            t_ns = self._clock()
        with self._lock:
            if not self._closed:
                self._write_json(topic, schema_name, sanitize(payload), t_ns, schema)

    def record_pose(self, *, north_m: float, east_m: float, down_m: float, roll_rad: float, pitch_rad: float,
                    yaw_rad: float, t_ns: int | None = None, topic: str = "/vehicle/pose",
                    child_frame: str = "base_link") -> None:
        """Log a pose in the ``ned`` frame as foxglove.PoseInFrame on ``topic`` and as a
        foxglove.FrameTransform ``ned`` -> ``child_frame`` on ``/tf``."""
        if t_ns is None:
            t_ns = self._clock()
        with self._lock:
            if not self._closed:
                self._pose_locked(north_m, east_m, down_m, roll_rad, pitch_rad, yaw_rad, t_ns, topic, child_frame)

    def _pose_locked(self, n: float, e: float, d: float, roll: float, pitch: float, yaw: float, t_ns: int,
                     topic: str = "/vehicle/pose", child_frame: str = "base_link") -> None:
        if not all(map(math.isfinite, (n, e, d, roll, pitch, yaw))):
            return  # a pose with NaN in it shows nothing useful in Foxglove
        q = foxglove.quaternion_from_euler(roll, pitch, yaw)
        position = {"x": float(n), "y": float(e), "z": float(d)}
        self._write_json(topic, "foxglove.PoseInFrame", foxglove.pose_in_frame(t_ns, position, q), t_ns)
        self._write_json("/tf", "foxglove.FrameTransform",
                         foxglove.frame_transform(t_ns, "ned", child_frame, position, q), t_ns)

    def record_event(self, text: str, level: str = "info", t_ns: int | None = None, name: str = "companion") -> None:
        """Log a companion event / log line on ``/log`` (foxglove.Log); level debug|info|warning|error|fatal."""
        if t_ns is None:
            t_ns = self._clock()
        with self._lock:
            if not self._closed:
                self._write_json("/log", "foxglove.Log", foxglove.log_message(
                    t_ns, foxglove.LEVELS.get(level.lower(), 0), str(text), name), t_ns)

    def record_params(self, params: Mapping[str, float], t_ns: int | None = None,
                      types: Mapping[str, int] | None = None) -> None:
        """Log the vehicle's parameter set (name -> value; optional name -> MAV_PARAM_TYPE) on
        ``/vehicle/params``; replay serves parameter requests from the last one in the file."""
        payload = {"params": dict(params), "types": dict(types or {})}
        self.record_json("/vehicle/params", payload, schema_name="companion.ParameterSet", t_ns=t_ns,
                         schema=schemas.PARAMS_SCHEMA)

    def record_mission(self, items: Sequence[Any], t_ns: int | None = None, mission_type: int = 0) -> None:
        """Log the vehicle's mission (pymavlink MISSION_ITEM_INT messages or dicts with the same
        fields, item 0 = home as ArduPilot) on ``/vehicle/mission``."""
        rows = []
        for item in items:
            d = item.to_dict() if hasattr(item, "to_dict") else dict(item)
            d.pop("mavpackettype", None)
            rows.append(d)
        self.record_json("/vehicle/mission", {"mission_type": mission_type, "items": rows},
                         schema_name="companion.Mission", t_ns=t_ns,
                         schema=schemas.MISSION_SCHEMA)

    def record_control(self, axis: str, reference: float, measurement: float, eso: Sequence[float],
                       output: float, t_ns: int | None = None, *, detail: Mapping[str, Any] | None = None) -> None:
        """Log one controller step of ``axis`` (e.g. depth, yaw): reference, measurement, error
        (reference - measurement), ESO estimates (z1, z2, z3 ...) and output on ``/control/{axis}``,
        plus ``detail`` (companion.executors.adrc.control_detail: shaped reference, disturbance
        estimate, effort before the limit, saturated flag, b0)."""
        self.record_json(f"/control/{axis}", {
            "axis": axis, "reference": reference, "measurement": measurement,
            "error": reference - measurement, "eso": list(eso), "output": output, **(detail or {}),
        }, schema_name="companion.ControlState", t_ns=t_ns, schema=schemas.CONTROL_SCHEMA)

    def record_planner(self, *, result: Any = None, algorithm: str = "", grid: Any = None,
                       path_cells: Sequence[Sequence[int]] | None = None,
                       waypoints_ned: Sequence[Sequence[float]] = (), metrics: Mapping[str, Any] | None = None,
                       convergence: Sequence[float] | None = None, depth_m: float = 0.0,
                       t_ns: int | None = None) -> None:
        """Log a planner run: ``/planner/result`` (algorithm, path cells and NED points, waypoints
        (north_m, east_m, down_m), metrics, convergence curve), ``/planner/grid`` (the map) and
        ``/planner/scene`` (obstacles as cubes, the path at ``depth_m`` and the waypoints).

        ``result`` may be a :class:`companion.planning.result.PlanResult`; explicit arguments win.
        """
        if t_ns is None:
            t_ns = self._clock()
        metrics = dict(metrics or {})
        if result is not None:
            algorithm = algorithm or result.algorithm
            path_cells = path_cells if path_cells is not None else result.path
            convergence = convergence if convergence is not None else result.best_length_per_iteration
            for key in ("success", "length", "runtime_s", "compile_s", "lost_ants", "convergence_iteration", "message"):
                metrics.setdefault(key, getattr(result, key))
        path_cells = [(int(r), int(c)) for r, c in (path_cells or ())]
        path_ned: list[list[float]] = []
        if grid is not None and path_cells:
            path_ned = foxglove.path_cells_to_ned(path_cells, grid.rows, grid.cell_size_m, depth_m)
        waypoints = [[float(w[0]), float(w[1]), float(w[2]) if len(w) > 2 else float(depth_m)] for w in waypoints_ned]

        def ned(points: list[list[float]]) -> list[dict[str, float]]:
            return [{"north_m": n, "east_m": e, "down_m": d} for n, e, d in points]

        payload = {"algorithm": algorithm, "path": [{"row": r, "col": c} for r, c in path_cells],
                   "path_ned": ned(path_ned), "waypoints_ned": ned(waypoints), "metrics": metrics,
                   "convergence": list(convergence or ())}
        origin = getattr(grid, "origin", None)
        if origin is not None:  # the map's south-west corner: lets tools put lat/lon on the map
            payload["origin"] = {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m}
            with self._lock:
                self._map_origin = origin
                self._update_ekf_offset()
        self.record_json("/planner/result", payload, schema_name="companion.PlannerResult", t_ns=t_ns,
                         schema=schemas.PLANNER_SCHEMA)
        if grid is not None:
            self.record_json("/planner/grid", foxglove.grid_message(grid, t_ns), schema_name="foxglove.Grid", t_ns=t_ns)
        self.record_json("/planner/scene", foxglove.scene_message(grid, path_ned, waypoints, t_ns),
                         schema_name="foxglove.SceneUpdate", t_ns=t_ns)

    # --- derived Foxglove views (called under the lock, received frames only) -------------------
    def _derive_location(self, d: dict[str, Any], sysid: int, compid: int, t_ns: int) -> None:
        self._write_json("/vehicle/location", "foxglove.LocationFix",
                         foxglove.location_fix(t_ns, d["lat"] * 1e-7, d["lon"] * 1e-7, d["alt"] * 1e-3), t_ns)

    def _derive_attitude(self, d: dict[str, Any], sysid: int, compid: int, t_ns: int) -> None:
        att = (d["roll"], d["pitch"], d["yaw"])
        if None in att:
            return
        self._attitude = att
        if self._position is not None:
            self._pose_locked(*self._position, *att, t_ns)

    def _update_ekf_offset(self) -> None:
        """Where the EKF origin lies in the map's frame (north, east metres); None until both are known."""
        if self._map_origin is None or self._ekf_origin is None:
            self._ekf_offset_ne = None
            return
        n, e, _ = geo.geodetic_to_ned(self._ekf_origin[0], self._ekf_origin[1], self._map_origin.alt_m,
                                      self._map_origin)
        self._ekf_offset_ne = (n, e)

    def _derive_origin(self, d: dict[str, Any], sysid: int, compid: int, t_ns: int) -> None:
        if d["latitude"] is None or d["longitude"] is None:
            return
        self._ekf_origin = (d["latitude"] * 1e-7, d["longitude"] * 1e-7)
        self._update_ekf_offset()

    def _derive_position(self, d: dict[str, Any], sysid: int, compid: int, t_ns: int) -> None:
        pos = (d["x"], d["y"], d["z"])
        if None in pos:
            return
        if self._map_origin is not None:
            if self._ekf_offset_ne is None:
                self._position = None  # a map but no EKF origin yet: the pose cannot be placed on it
                return
            # Depth stays as reported: the map's z is down from the surface, as the EKF origin's is.
            pos = (pos[0] + self._ekf_offset_ne[0], pos[1] + self._ekf_offset_ne[1], pos[2])
        self._position = pos
        if self._attitude is not None:
            self._pose_locked(*pos, *self._attitude, t_ns)

    def _derive_statustext(self, d: dict[str, Any], sysid: int, compid: int, t_ns: int) -> None:
        self._write_json("/log", "foxglove.Log", foxglove.log_message(
            t_ns, foxglove.SEVERITY_TO_LEVEL.get(d["severity"], 0), d["text"], f"mavlink/{sysid}/{compid}"), t_ns)
