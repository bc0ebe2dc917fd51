"""The MCAP recorder: one file per run, every MAVLink frame raw and decoded, plus companion state.

Layout of a file (all JSON channels carry a JSON Schema; see :mod:`companion.recording.schemas`):

============================== ===================== ==========================================
topic                          schema                content
============================== ===================== ==========================================
``mavlink_raw/{link}/{in|out}`` none (encoding        the exact frame bytes (MAVLink 1 or 2, with
                               ``mavlink``)           extensions and signature) for replay/tlog
``mavlink/{sys}/{comp}/{MSG}`` ``mavlink.{MSG}``     decoded message, ``<field>_enum`` names and
                                                     ``_meta`` (link, direction, ids, seq)
``/vehicle/location``          foxglove.LocationFix  from GLOBAL_POSITION_INT (received frames)
``/vehicle/pose``              foxglove.PoseInFrame  from ATTITUDE + LOCAL_POSITION_NED, frame ``ned``
``/tf``                        foxglove.FrameTransform  ``world``->``ned`` (once), ``ned``->``base_link``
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
the NED data upright.

Crash safety: chunks are small (64 KiB by default) and the current chunk is written out and the
file flushed whenever the chunk holds data older than ``flush_interval_s`` (checked on every record
against log time, and by a background thread against the wall clock while nothing arrives), so
after a SIGKILL everything older than about one second reads back (see
:func:`companion.recording.reader.repair`).

Speed: per message type the schema, field plan, channel id and enum tables are cached; raw frames
are decoded here with the message's own struct unpacker (as pymavlink does, without re-checking
the CRC the link's parser checked), and messages go into the chunk with one ``struct.pack``.
:class:`companion.recording.process.ProcessRecorder` runs this recorder in a child process so the
routing thread only pays for handing the bytes over.
"""

from __future__ import annotations

import base64
import itertools
import json
import math
import operator
import re
import struct
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import LogFileError
from companion.recording import schemas

Clock = Callable[[], int]

RAW_ENCODING = "mavlink"
"""Message encoding of the raw channels: each message is exactly one MAVLink frame (v1 or v2)."""

MAX_SAFE_INT = 2**53 - 1
"""Largest integer a JavaScript number holds exactly; bigger 64-bit values are logged as strings."""

_SQRT_HALF = math.sqrt(0.5)
# Rotation of the NED frame inside Foxglove's z-up "world" frame (and of a grid's x=east, y=north
# plane inside NED): a half turn about the (1, 1, 0) axis swaps x and y and flips z.
NED_IN_WORLD = {"x": _SQRT_HALF, "y": _SQRT_HALF, "z": 0.0, "w": 0.0}

_LEVELS = {"debug": 1, "info": 2, "notice": 2, "warning": 3, "warn": 3, "error": 4, "critical": 5, "fatal": 5}
# MAV_SEVERITY (0 emergency .. 7 debug) -> foxglove.Log level
_SEVERITY_TO_LEVEL = {0: 5, 1: 5, 2: 5, 3: 4, 4: 3, 5: 2, 6: 2, 7: 1}

_MAVLINK_MAP = mavlink.mavlink_map

try:
    # orjson encodes about 4x faster than the standard library and writes NaN as null, which is
    # what Foxglove's JSON reader needs; the standard encoder stays as the fallback.
    import orjson

    def _json_default(obj: Any) -> Any:
        item = getattr(obj, "item", None)  # numpy scalars
        if item is not None:
            return item()
        if isinstance(obj, (tuple, set, frozenset)):
            return list(obj)
        raise TypeError(f"{type(obj).__name__} is not JSON serialisable")

    def _encode_json_bytes(obj: Any) -> bytes:
        return orjson.dumps(obj, default=_json_default, option=orjson.OPT_SERIALIZE_NUMPY)
except ImportError:  # pragma: no cover - orjson is a core dependency
    _std_encode = json.JSONEncoder(separators=(",", ":"), allow_nan=True).encode

    def _encode_json_bytes(obj: Any) -> bytes:
        return _std_encode(obj).encode()

# MCAP Message record header: opcode, record length, channel id, sequence, log time, publish time.
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")
_MESSAGE_OPCODE = 0x05


class _MessageIndex(MessageIndex):
    """mcap's MessageIndex, written with one ``struct.pack`` instead of two calls per entry."""

    def write(self, stream: Any) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        n = len(self.records)
        stream.write(struct.pack(f"<HI{2 * n}Q", self.channel_id, n * 16, *itertools.chain.from_iterable(self.records)))
        stream.finish_record()


class _Writer(Writer):
    """mcap's Writer with a fast path for messages (the hot loop of the recorder).

    ``add_message`` builds a Message dataclass and writes it field by field (~4 us); ``put`` packs
    the same record with one ``struct.pack`` into the chunk in progress and keeps the writer's
    statistics, chunk times and message index exactly as ``add_message`` does. If this mcap
    version does not have the internals it relies on, ``put`` is plain ``add_message``.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._chunk_limit = kwargs.get("chunk_size", 1024 * 1024)
        cb = getattr(self, "_Writer__chunk_builder", None)
        stats = getattr(self, "_Writer__statistics", None)
        fast = (cb is not None and stats is not None and hasattr(cb, "record_writer")
                and hasattr(cb.record_writer, "_buffer") and hasattr(cb, "message_indices")
                and hasattr(self, "_Writer__finalize_chunk"))
        self._cb, self._stats = cb, stats
        if not fast:
            self.put = lambda channel_id, t, data: self.add_message(channel_id, t, data, t)  # type: ignore[method-assign]

    def put(self, channel_id: int, t: int, data: bytes) -> None:
        stats, cb = self._stats, self._cb
        if stats.message_count == 0 or t < stats.message_start_time:
            stats.message_start_time = t
        if t > stats.message_end_time:
            stats.message_end_time = t
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        if cb.num_messages == 0 or t < cb.message_start_time:
            cb.message_start_time = t
        if t > cb.message_end_time:
            cb.message_end_time = t
        index = cb.message_indices.get(channel_id)
        if index is None:
            index = cb.message_indices[channel_id] = _MessageIndex(channel_id=channel_id, records=[])
        buf = cb.record_writer._buffer
        offset = buf.tell()
        index.records.append((t, offset))
        cb.num_messages += 1
        buf.write(_MESSAGE_HEADER.pack(_MESSAGE_OPCODE, 22 + len(data), channel_id, 0, t, t))
        buf.write(data)
        if buf.tell() > self._chunk_limit:
            self._Writer__finalize_chunk()


def sanitize(value: Any) -> Any:
    """Make a value JSON-safe for JavaScript readers: non-finite floats -> None, ints beyond 2**53 -> str,
    tuples/numpy arrays -> lists, numpy scalars -> Python numbers."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, int):
        return value if -MAX_SAFE_INT <= value <= MAX_SAFE_INT else str(value)
    if isinstance(value, Mapping):
        return {str(k): sanitize(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [sanitize(v) for v in value]
    tolist = getattr(value, "tolist", None)  # numpy arrays and scalars
    if tolist is not None:
        return sanitize(tolist())
    if isinstance(value, (bytes, bytearray)):
        return base64.b64encode(bytes(value)).decode()
    return str(value)


def foxglove_time(t_ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> dict[str, float]:
    """ZYX (yaw, pitch, roll) Euler angles of the body frame in NED -> quaternion {x, y, z, w}."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return {
        "x": sr * cp * cy - cr * sp * sy,
        "y": cr * sp * cy + sr * cp * sy,
        "z": cr * cp * sy - sr * sp * cy,
        "w": cr * cp * cy + sr * sp * sy,
    }


class _MessageCodec:
    """Per message class, precomputed once: how to turn a frame payload or a pymavlink message
    into the JSON dict (field order, arrays, strings, NaN, 64-bit ints, enum names)."""

    __slots__ = ("msg_cls", "fieldnames", "float_scalars", "float_arrays", "int64s", "enums", "bitmasks", "schema",
                 "unpack", "size", "getter", "plan", "simple")

    def __init__(self, msg_cls: type) -> None:
        self.msg_cls = msg_cls
        lengths = dict(zip(msg_cls.ordered_fieldnames, msg_cls.array_lengths))
        self.fieldnames = tuple(msg_cls.fieldnames)
        types = dict(zip(msg_cls.fieldnames, msg_cls.fieldtypes))
        self.float_scalars = tuple(n for n, t in types.items() if t in schemas.FLOAT_TYPES and not lengths.get(n))
        self.float_arrays = tuple(n for n, t in types.items() if t in schemas.FLOAT_TYPES and lengths.get(n))
        self.int64s = tuple(n for n, t in types.items() if t in schemas.INT64_TYPES)
        dialect = msg_cls.__module__
        self.enums: tuple[tuple[str, str, dict[int, str]], ...] = tuple(
            (n, f"{n}_enum", schemas.enum_names(e, dialect)) for n, e in msg_cls.fieldenums_by_name.items()
            if msg_cls.fielddisplays_by_name.get(n) != "bitmask")
        self.bitmasks: tuple[tuple[str, str, tuple[tuple[int, str], ...]], ...] = tuple(
            (n, f"{n}_enum", tuple(sorted(schemas.enum_names(e, dialect).items())))
            for n, e in msg_cls.fieldenums_by_name.items() if msg_cls.fielddisplays_by_name.get(n) == "bitmask")
        self.schema = schemas.message_schema_bytes(msg_cls)
        # Payload decoding as pymavlink's MAVLink.decode does it (same unpacker, field order,
        # arrays as lists, char arrays cut at the first NUL and decoded as ASCII).
        self.unpack = msg_cls.unpacker.unpack
        self.size = msg_cls.unpacker.size
        lens, orders = msg_cls.lengths, msg_cls.orders
        plan = []
        for i, name in enumerate(msg_cls.fieldnames):
            order = orders[i]
            length = lens[order]
            tip = sum(lens[:order])
            kind = "c" if msg_cls.fieldtypes[i] == "char" else ("a" if length > 1 else "s")
            plan.append((name, tip, length, kind))
        self.plan = tuple(plan)
        self.simple = all(k == "s" for _, _, _, k in plan)
        tips = [tip for _, tip, _, _ in plan]
        if len(tips) > 1:
            self.getter = operator.itemgetter(*tips)
        else:  # itemgetter of one index returns the item, not a tuple
            self.getter = (lambda t, _i=tips[0]: (t[_i],)) if tips else (lambda t: ())

    def from_message(self, msg: Any) -> dict[str, Any]:
        return self._fix({n: getattr(msg, n) for n in self.fieldnames})

    def from_payload(self, payload: bytes) -> dict[str, Any]:
        """JSON dict from a payload (MAVLink 2 zero-truncated payloads are padded back)."""
        n = len(payload)
        if n != self.size:
            payload = payload[: self.size] if n > self.size else payload + bytes(self.size - n)
        values = self.unpack(payload)
        if self.simple:
            return self._fix(dict(zip(self.fieldnames, self.getter(values))))
        d = {}
        for name, tip, length, kind in self.plan:
            if kind == "s":
                d[name] = values[tip]
            elif kind == "c":
                d[name] = values[tip].split(b"\x00", 1)[0].decode("ascii", errors="replace")
            else:
                d[name] = list(values[tip:tip + length])
        return self._fix(d)

    def _fix(self, d: dict[str, Any]) -> dict[str, Any]:
        for n in self.float_scalars:
            v = d[n]
            if v - v:  # NaN and +-inf give NaN (truthy); finite values give 0.0
                d[n] = None
        for n in self.float_arrays:
            d[n] = [None if x - x else x for x in d[n]]
        for n in self.int64s:
            v = d[n]
            if isinstance(v, list):
                d[n] = [x if -MAX_SAFE_INT <= x <= MAX_SAFE_INT else str(x) for x in v]
            elif not -MAX_SAFE_INT <= v <= MAX_SAFE_INT:
                d[n] = str(v)
        for n, key, table in self.enums:
            v = d[n]  # arrays and unnamed values get no _enum (Foxglove: no null strings)
            name = table.get(v) if isinstance(v, int) else None
            if name is not None:
                d[key] = name
        for n, key, bits in self.bitmasks:
            v = d[n]
            if isinstance(v, int):
                d[key] = "|".join(name for bit, name in bits if v & bit == bit)
        return d


def parse_frame(raw: bytes) -> tuple[int, int, int, int, bytes] | None:
    """(seq, sysid, compid, msgid, payload) of a MAVLink 1/2 frame whose length matches its header;
    None otherwise. The CRC is not checked: frames come from a link whose parser checked it."""
    n = len(raw)
    if n >= 12 and raw[0] == 0xFD:
        plen = raw[1]
        if n != 12 + plen + (13 if raw[2] & 0x01 else 0):
            return None
        return raw[4], raw[5], raw[6], raw[7] | raw[8] << 8 | raw[9] << 16, raw[10:10 + plen]
    if n >= 8 and raw[0] == 0xFE:
        plen = raw[1]
        if n != 8 + plen:
            return None
        return raw[2], raw[3], raw[4], raw[5], raw[6:6 + plen]
    return None


def reserve_log_path(log_dir: str | Path, name: str, start_ns: int) -> Path:
    """Create (empty, exclusively) and return ``{log_dir}/YYYYmmdd-HHMMSS[-name][-N].mcap`` for the
    UTC time ``start_ns``; the folder is created if missing."""
    log_dir = Path(log_dir)
    stamp = datetime.fromtimestamp(start_ns / 1e9, tz=timezone.utc).strftime("%Y%m%d-%H%M%S")
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")
    base = f"{stamp}-{safe}" if safe else stamp
    try:
        log_dir.mkdir(parents=True, exist_ok=True)
        for n in range(1, 1000):
            candidate = log_dir / (f"{base}.mcap" if n == 1 else f"{base}-{n}.mcap")
            try:
                with open(candidate, "xb"):
                    return candidate
            except FileExistsError:
                continue
    except OSError as exc:
        raise LogFileError(f"cannot create log file in {log_dir}: {exc.strerror or exc}") from None
    raise LogFileError(f"{log_dir}: too many logs named {base}*.mcap")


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
                 metadata: Mapping[str, str] | None = None) -> None:
        self._clock = clock
        self.start_ns = int(clock())
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}.get(compression)
        if comp is None:
            raise ValueError(f"unknown compression {compression!r} (zstd, lz4 or none)")
        self.path = Path(path) if path is not None else None
        self._file = self._open_file(Path(log_dir), name)
        self._writer = _Writer(self._file, chunk_size=chunk_size, compression=comp)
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
        self._raw_channels: dict[tuple[str, str], int] = {}
        self._json_channels: dict[tuple[int, int, type], tuple[int, _MessageCodec, str]] = {}
        self._codecs: dict[type, _MessageCodec] = {}
        self._schema_ids: dict[str, int] = {}
        self._topic_channels: dict[str, int] = {}
        self._last_json_raw = b""
        self._attitude: tuple[float, float, float] | None = None
        self._position: tuple[float, float, float] | None = None
        self._derived = {
            "GLOBAL_POSITION_INT": self._derive_location,
            "ATTITUDE": self._derive_attitude,
            "LOCAL_POSITION_NED": self._derive_position,
            "STATUSTEXT": self._derive_statustext,
        }
        with self._lock:
            self._write_json("/tf", "foxglove.FrameTransform", {
                "timestamp": foxglove_time(self.start_ns), "parent_frame_id": "world", "child_frame_id": "ned",
                "translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": NED_IN_WORLD}, self.start_ns)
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
        try:
            if self.path.exists() and self.path.stat().st_size == 0:
                return open(self.path, "wb")  # reserved by reserve_log_path (maybe in a parent process)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            return open(self.path, "xb")
        except FileExistsError:
            raise LogFileError(f"{self.path}: log file already exists") from None
        except OSError as exc:
            raise LogFileError(f"cannot create log file {self.path}: {exc.strerror or exc}") from None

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
                schema = schemas.FOXGLOVE_SCHEMAS.get(name) or schemas.generic_schema(name)
            data = schema if isinstance(schema, bytes) else json.dumps(schema, separators=(",", ":")).encode()
            sid = self._schema_ids[name] = self._writer.register_schema(name, "jsonschema", data)
        return sid

    def _json_channel(self, topic: str, schema_name: str, schema: Mapping[str, Any] | bytes | None = None) -> int:
        cid = self._topic_channels.get(topic)
        if cid is None:
            cid = self._writer.register_channel(topic, "json", self._schema_id(schema_name, schema))
            self._topic_channels[topic] = cid
        return cid

    def _raw_channel(self, link: str, direction: str) -> int:
        if direction not in ("in", "out"):
            raise ValueError(f"direction must be 'in' or 'out', not {direction!r}")
        cid = self._writer.register_channel(
            f"mavlink_raw/{link}/{direction}", RAW_ENCODING, 0,
            {"link": link, "direction": direction,
             "format": "one MAVLink v1/v2 frame per message, exact bytes as on the wire"})
        self._raw_channels[(link, direction)] = cid
        return cid

    def _mavlink_channel(self, sysid: int, compid: int, msg_cls: type) -> tuple[int, _MessageCodec, str]:
        codec = self._codecs.get(msg_cls)
        if codec is None:
            codec = self._codecs[msg_cls] = _MessageCodec(msg_cls)
        topic = f"mavlink/{sysid}/{compid}/{msg_cls.msgname}"
        cid = self._json_channel(topic, f"mavlink.{msg_cls.msgname}", codec.schema)
        meta_head = f',"_meta":{{"sysid":{sysid},"compid":{compid},"msgid":{msg_cls.id},'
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
        self._write(cid, t_ns, _encode_json_bytes(payload))

    # --- recording API ------------------------------------------------------------------------
    def record_frame(self, link: str, direction: str, raw: bytes | bytearray, msg: Any = None,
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
            cid = self._raw_channels.get((link, direction))
            if cid is None:
                cid = self._raw_channel(link, direction)
            put = self._writer.put
            put(cid, t_ns, raw)
            self.messages_written += 1
            self.frames_recorded += 1
            self._pending += 1
            # A forwarded copy (or a second destination) of the frame just logged as JSON: the raw
            # channel has it, the JSON channel keeps each frame once.
            if not (direction == "out" and raw == self._last_json_raw):
                self._last_json_raw = raw
                self._record_json_frame(link, direction, raw, msg, t_ns)
            if t_ns - self._last_flush_ns >= self._flush_ns:
                self._flush_locked(t_ns)

    def _record_json_frame(self, link: str, direction: str, raw: bytes, msg: Any, t_ns: int) -> None:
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
            msg_cls = _MAVLINK_MAP.get(msgid)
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
        body = _encode_json_bytes(d)
        meta = f'{meta_head}"seq":{seq},"link":{json.dumps(link)},"direction":"{direction}"}}}}'.encode()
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
        q = quaternion_from_euler(roll, pitch, yaw)
        stamp = foxglove_time(t_ns)
        position = {"x": float(n), "y": float(e), "z": float(d)}
        self._write_json(topic, "foxglove.PoseInFrame",
                         {"timestamp": stamp, "frame_id": "ned", "pose": {"position": position, "orientation": q}}, t_ns)
        self._write_json("/tf", "foxglove.FrameTransform",
                         {"timestamp": stamp, "parent_frame_id": "ned", "child_frame_id": child_frame,
                          "translation": position, "rotation": q}, t_ns)

    def record_event(self, text: str, level: str = "info", t_ns: int | None = None, name: str = "companion") -> None:
        """Log a companion event / log line on ``/log`` (foxglove.Log); level debug|info|warning|error|fatal."""
        if t_ns is None:
            t_ns = self._clock()
        with self._lock:
            if not self._closed:
                self._write_json("/log", "foxglove.Log", {
                    "timestamp": foxglove_time(t_ns), "level": _LEVELS.get(level.lower(), 0),
                    "message": str(text), "name": name, "file": "", "line": 0}, t_ns)

    def record_params(self, params: Mapping[str, float], t_ns: int | None = None,
                      types: Mapping[str, int] | None = None) -> None:
        """Log the vehicle's parameter set (name -> value; optional name -> MAV_PARAM_TYPE) on
        ``/vehicle/params``; replay serves parameter requests from the last one in the file."""
        payload = {"params": dict(params), "types": dict(types or {})}
        self.record_json("/vehicle/params", payload, schema_name="companion.ParameterSet", t_ns=t_ns,
                         schema=schemas.generic_schema("companion.ParameterSet", "vehicle parameters", {
                             "params": schemas.free_object("name -> value (null for NaN)"),
                             "types": schemas.free_object("name -> MAV_PARAM_TYPE")}))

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
                         schema=_MISSION_SCHEMA)

    def record_control(self, axis: str, reference: float, measurement: float, eso: Sequence[float],
                       output: float, t_ns: int | None = None) -> None:
        """Log one controller step of ``axis`` (e.g. depth, yaw): reference, measurement, error
        (reference - measurement), ESO estimates (z1, z2, z3 ...) and output on ``/control/{axis}``."""
        self.record_json(f"/control/{axis}", {
            "axis": axis, "reference": reference, "measurement": measurement,
            "error": reference - measurement, "eso": list(eso), "output": output,
        }, schema_name="companion.ControlState", t_ns=t_ns, schema=_CONTROL_SCHEMA)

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
            for key in ("success", "length", "runtime_s", "lost_ants", "convergence_iteration", "message"):
                metrics.setdefault(key, getattr(result, key))
        path_cells = [(int(r), int(c)) for r, c in (path_cells or ())]
        path_ned: list[list[float]] = []
        if grid is not None and path_cells:
            rows, size = grid.rows, grid.cell_size_m
            path_ned = [[(rows - r - 0.5) * size, (c + 0.5) * size, float(depth_m)] for r, c in path_cells]
        waypoints = [[float(w[0]), float(w[1]), float(w[2]) if len(w) > 2 else float(depth_m)] for w in waypoints_ned]

        def ned(points: list[list[float]]) -> list[dict[str, float]]:
            return [{"north_m": n, "east_m": e, "down_m": d} for n, e, d in points]

        payload = {"algorithm": algorithm, "path": [{"row": r, "col": c} for r, c in path_cells],
                   "path_ned": ned(path_ned), "waypoints_ned": ned(waypoints), "metrics": metrics,
                   "convergence": list(convergence or ())}
        origin = getattr(grid, "origin", None)
        if origin is not None:  # the map's south-west corner: lets tools put lat/lon on the map
            payload["origin"] = {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m}
        self.record_json("/planner/result", payload, schema_name="companion.PlannerResult", t_ns=t_ns,
                         schema=_PLANNER_SCHEMA)
        if grid is not None:
            self.record_json("/planner/grid", _grid_message(grid, t_ns), schema_name="foxglove.Grid", t_ns=t_ns)
        self.record_json("/planner/scene", _scene_message(grid, path_ned, waypoints, t_ns),
                         schema_name="foxglove.SceneUpdate", t_ns=t_ns)

    # --- derived Foxglove views (called under the lock, received frames only) -------------------
    def _derive_location(self, d: dict[str, Any], sysid: int, compid: int, t_ns: int) -> None:
        self._write_json("/vehicle/location", "foxglove.LocationFix", {
            "timestamp": foxglove_time(t_ns), "frame_id": "base_link",
            "latitude": d["lat"] * 1e-7, "longitude": d["lon"] * 1e-7, "altitude": d["alt"] * 1e-3,
            "position_covariance": [0.0] * 9, "position_covariance_type": 0}, t_ns)

    def _derive_attitude(self, d: dict[str, Any], sysid: int, compid: int, t_ns: int) -> None:
        att = (d["roll"], d["pitch"], d["yaw"])
        if None in att:
            return
        self._attitude = att
        if self._position is not None:
            self._pose_locked(*self._position, *att, t_ns)

    def _derive_position(self, d: dict[str, Any], sysid: int, compid: int, t_ns: int) -> None:
        pos = (d["x"], d["y"], d["z"])
        if None in pos:
            return
        self._position = pos
        if self._attitude is not None:
            self._pose_locked(*pos, *self._attitude, t_ns)

    def _derive_statustext(self, d: dict[str, Any], sysid: int, compid: int, t_ns: int) -> None:
        self._write_json("/log", "foxglove.Log", {
            "timestamp": foxglove_time(t_ns), "level": _SEVERITY_TO_LEVEL.get(d["severity"], 0),
            "message": d["text"], "name": f"mavlink/{sysid}/{compid}", "file": "", "line": 0}, t_ns)


_NUM = {"type": "number", "description": "null when undefined (NaN)"}
_CONTROL_SCHEMA = schemas.generic_schema("companion.ControlState", "one controller step of one axis", {
    "axis": {"type": "string"}, "reference": _NUM, "measurement": _NUM,
    "error": {"type": "number", "description": "reference - measurement"},
    "eso": {"type": "array", "items": {"type": "number"}, "description": "ESO estimates z1, z2, z3, ..."},
    "output": _NUM})
_NED_POINT = {"type": "object", "properties": {"north_m": {"type": "number"}, "east_m": {"type": "number"},
                                               "down_m": {"type": "number"}}}
_PLANNER_SCHEMA = schemas.generic_schema("companion.PlannerResult", "a planner run", {
    "algorithm": {"type": "string"},
    "path": {"type": "array", "description": "cells, row 0 = the map's northern row",
             "items": {"type": "object", "properties": {"row": {"type": "integer"}, "col": {"type": "integer"}}}},
    "path_ned": {"type": "array", "items": _NED_POINT, "description": "path cell centres, local NED"},
    "waypoints_ned": {"type": "array", "items": _NED_POINT, "description": "waypoints, local NED"},
    "metrics": schemas.free_object("planner figures (length, runtime_s, lost_ants, ...)"),
    "origin": {"type": "object", "description": "WGS-84 position of the map's south-west corner (NED origin)",
               "properties": {"lat_deg": {"type": "number"}, "lon_deg": {"type": "number"},
                              "alt_m": {"type": "number"}}},
    "convergence": {"type": "array", "items": {"type": "number"},
                    "description": "best path length (cells) after each iteration; null before one is found"}})
_MISSION_ITEM = {"type": "object", "properties": {
    **{k: {"type": "integer"} for k in ("seq", "frame", "command", "current", "autocontinue", "x", "y",
                                        "mission_type", "target_system", "target_component")},
    **{k: {"type": "number", "description": "null for NaN"} for k in ("param1", "param2", "param3", "param4", "z")}}}
_MISSION_SCHEMA = schemas.generic_schema("companion.Mission", "mission items (MISSION_ITEM_INT fields)", {
    "mission_type": {"type": "integer"}, "items": {"type": "array", "items": _MISSION_ITEM}})


def _grid_message(grid: Any, t_ns: int) -> dict[str, Any]:
    """foxglove.Grid of the inflated occupancy (0 free, 100 obstacle, 50 inflation margin): columns
    run east, rows north from the south-west corner (data row 0 = the map's southern row)."""
    import numpy as np

    occ = np.asarray(grid.occupied, bool)[::-1]
    infl = np.asarray(grid.inflated, bool)[::-1]
    values = np.where(occ, 100, np.where(infl, 50, 0)).astype(np.uint8)
    return {
        "timestamp": foxglove_time(t_ns), "frame_id": "ned",
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": NED_IN_WORLD},
        "column_count": int(values.shape[1]),
        "cell_size": {"x": float(grid.cell_size_m), "y": float(grid.cell_size_m)},
        "row_stride": int(values.shape[1]), "cell_stride": 1,
        "fields": [{"name": "occupancy", "offset": 0, "type": 1}],  # NumericType UINT8
        "data": base64.b64encode(values.tobytes()).decode(),
    }


_MAX_SCENE_CUBES = 20_000


def _scene_message(grid: Any, path_ned: list[list[float]], waypoints: list[list[float]], t_ns: int) -> dict[str, Any]:
    stamp = foxglove_time(t_ns)
    identity = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}

    def entity(eid: str, **prims: Any) -> dict[str, Any]:
        return {"timestamp": stamp, "frame_id": "ned", "id": eid, "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": False, "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
                "lines": [], "triangles": [], "texts": [], "models": [], **prims}

    entities = []
    if grid is not None:
        import numpy as np

        rows_idx, cols_idx = np.nonzero(np.asarray(grid.occupied, bool))
        if len(rows_idx) <= _MAX_SCENE_CUBES:
            size = float(grid.cell_size_m)
            cubes = [{"pose": {"position": {"x": (grid.rows - r - 0.5) * size, "y": (c + 0.5) * size, "z": 0.0},
                               "orientation": identity},
                      "size": {"x": size, "y": size, "z": 0.2 * size}, "color": {"r": 0.5, "g": 0.5, "b": 0.5, "a": 0.8}}
                     for r, c in zip(rows_idx.tolist(), cols_idx.tolist())]
            entities.append(entity("obstacles", cubes=cubes))
    origin_pose = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": identity}
    if path_ned:
        entities.append(entity("planned_path", lines=[{
            "type": 0, "pose": origin_pose, "thickness": 0.1, "scale_invariant": False,
            "points": [{"x": n, "y": e, "z": d} for n, e, d in path_ned],
            "color": {"r": 0.1, "g": 0.6, "b": 1.0, "a": 1.0}, "colors": [], "indices": []}]))
    if waypoints:
        entities.append(entity("waypoints", spheres=[{
            "pose": {"position": {"x": w[0], "y": w[1], "z": w[2] if len(w) > 2 else 0.0}, "orientation": identity},
            "size": {"x": 0.4, "y": 0.4, "z": 0.4}, "color": {"r": 1.0, "g": 0.5, "b": 0.0, "a": 1.0}}
            for w in waypoints]))
    return {"deletions": [], "entities": entities}
