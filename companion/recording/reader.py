"""The one reader every log tool uses: open, check, iterate in log-time order, recover, repair.

A complete file (footer + summary) is read through mcap's seeking reader and its indexes, in
log-time order. A file without a valid footer (the recorder was killed, the disk filled up) is read
linearly with mcap's stream reader up to the first damaged record, streaming (constant memory):
messages come chunk by chunk in file order, sorted by log time within each chunk (the recorder
writes chunks in time order), and :attr:`LogReader.complete` is False. :func:`repair` writes such a
file out again as a valid MCAP.

Missing, empty, non-MCAP and unreadable files raise :class:`companion.errors.LogFileError` with a
one-line message.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from companion.errors import LogFileError
from companion.recording.rawframe import frame_bytes

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Largest chunk (uncompressed bytes) and record the reader takes: the recorder writes 64 KiB
#: chunks and ``log repair`` 1 MiB ones. A crafted 35 kB file whose zstd chunk unpacks to GBs is
#: refused instead of read: zstd's own frame size is checked too (python-zstandard allocates what a
#: frame header declares, whatever the chunk record says).
MAX_CHUNK_BYTES = 64 * 1024 * 1024
RAW_PREFIX = "mavlink_raw/"
MAVLINK_PREFIX = "mavlink/"


class LogMessage(NamedTuple):
    """One logged message: topic, log time (ns since the Unix epoch) and payload bytes."""

    topic: str
    log_time_ns: int
    data: bytes
    schema_name: str
    encoding: str

    def json(self) -> Any:
        """The payload as JSON; a payload that is not (a crafted or damaged log) is a LogFileError."""
        try:
            return json.loads(self.data)
        except (ValueError, UnicodeDecodeError) as exc:
            raise LogFileError(f"a {self.topic} record is not valid JSON ({exc})") from None


@dataclass(frozen=True, kw_only=True)
class ChannelInfo:
    topic: str
    schema_name: str
    encoding: str
    count: int
    metadata: dict[str, str]


class LogReader:
    """An opened log file. ``complete`` tells whether it had a valid footer and summary."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        _check_file(self.path)
        self.complete = False
        self.damage: str = ""
        """Why reading stopped early in an incomplete file ('' if it was only missing its footer)."""
        self.cut_at: int | None = None
        """Where a truncated file's last whole record ends (bytes), None if it ends between records."""
        self._summary = None
        self._range = (0, 0)
        self._channels: dict[int, Channel] = {}
        self._schemas: dict[int, Schema] = {}
        self._metadata: list[Metadata] = []
        self._counts: dict[int, int] = {}
        try:
            with open(self.path, "rb") as f:
                summary = SeekingReader(f).get_summary()
            if summary is not None and summary.statistics is not None:
                self._summary = summary
                self.complete = True
        except (McapError, OSError, ValueError, StopIteration, EOFError, Exception):  # noqa: BLE001
            self._summary = None
        if self.complete:
            self._check_chunks()
            self._channels = dict(self._summary.channels)
            self._schemas = dict(self._summary.schemas)
            self._counts = dict(self._summary.statistics.channel_message_counts)
        else:
            self._scan()

    def _check_chunks(self) -> None:
        """Refuse (LogFileError) a complete file with a chunk the reader would not unpack within
        :data:`MAX_CHUNK_BYTES`: by its index, and for zstd by its frame header as well."""
        with open(self.path, "rb") as f:
            for ci in self._summary.chunk_indexes:
                _check_chunk_size(f"{self.path}: chunk at byte {ci.chunk_start_offset}", ci.compression,
                                  ci.uncompressed_size)
                if ci.compression != "zstd":
                    continue
                # records start after opcode, length, start/end times, sizes, crc and the compression string
                f.seek(ci.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(ci.compression.encode()) + 8)
                _check_zstd_frame(self.path, ci.chunk_start_offset, f.read(18), ci.uncompressed_size)

    def _records(self) -> Iterator[Message | Channel | Schema | Metadata]:
        """Records of a file without a valid footer, read linearly; message records come chunk by
        chunk, sorted by log time within each chunk. Stops at the end of the file, at the footer or
        at the first damaged record (setting :attr:`damage`)."""
        read_to = 0  # end of the last whole record: where a cut-short file stops making sense
        error = ""
        try:
            with open(self.path, "rb") as f:
                for record in StreamReader(f, emit_chunks=True, validate_crcs=True,
                                           record_size_limit=MAX_CHUNK_BYTES).records:
                    read_to = f.tell()
                    if isinstance(record, Chunk):
                        inner = breakup_chunk(_decompressed(record, self.path), validate_crc=True)
                        messages = [r for r in inner if isinstance(r, Message)]
                        yield from (r for r in inner if not isinstance(r, Message))
                        messages.sort(key=lambda m: m.log_time)
                        yield from messages
                    elif isinstance(record, (Message, Channel, Schema, Metadata)):
                        yield record
        except LogFileError:
            raise
        except McapError as exc:
            if "EndOfFile" not in type(exc).__name__:
                error = str(exc) or type(exc).__name__
        except struct.error:
            pass  # a record's header cut short: the same as the end of the file within a record
        except Exception as exc:  # noqa: BLE001 - zstd/lz4 errors on damaged bytes
            error = f"{type(exc).__name__}: {exc}"
        size = self.path.stat().st_size
        if error:
            self.damage = f"damaged at byte {read_to} of {size} ({error})"
        elif 0 < read_to < size:
            self.cut_at = read_to
            self.damage = (f"cut short at byte {read_to} of {size} (the last {size - read_to} bytes are an "
                           "incomplete record)")

    def _scan(self) -> None:
        """First pass over a file without footer: channels, schemas, counts and time range (the
        messages themselves are read again, streaming, by :meth:`iter_messages`)."""
        start = end = None
        for record in self._records():
            if isinstance(record, Message):
                self._counts[record.channel_id] = self._counts.get(record.channel_id, 0) + 1
                t = record.log_time
                start = t if start is None or t < start else start
                end = t if end is None or t > end else end
            elif isinstance(record, Channel):
                self._channels[record.id] = record
            elif isinstance(record, Schema):
                self._schemas[record.id] = record
            elif isinstance(record, Metadata):
                self._metadata.append(record)
        if not self._channels and not self._counts:
            raise LogFileError(f"{self.path}: truncated MCAP file with no readable records")
        self._range = (start or 0, end or 0)

    # --- what is in the file --------------------------------------------------------------------
    def channels(self) -> dict[str, ChannelInfo]:
        """Topic -> channel information with message count (channels with equal topics merged)."""
        out: dict[str, ChannelInfo] = {}
        for cid, ch in self._channels.items():
            schema = self._schemas.get(ch.schema_id)
            prev = out.get(ch.topic)
            out[ch.topic] = ChannelInfo(topic=ch.topic, schema_name=schema.name if schema else "",
                                        encoding=ch.message_encoding,
                                        count=self._counts.get(cid, 0) + (prev.count if prev else 0),
                                        metadata=dict(ch.metadata))
        return out

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    @property
    def start_ns(self) -> int:
        if self.complete:
            return int(self._summary.statistics.message_start_time)
        return self._range[0]

    @property
    def end_ns(self) -> int:
        if self.complete:
            return int(self._summary.statistics.message_end_time)
        return self._range[1]

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    def metadata(self) -> dict[str, dict[str, str]]:
        if self.complete:
            try:
                with open(self.path, "rb") as f:
                    return {m.name: dict(m.metadata) for m in SeekingReader(f).iter_metadata()}
            except Exception as exc:  # noqa: BLE001
                raise LogFileError(f"{self.path}: damaged metadata ({exc})") from None
        return {m.name: dict(m.metadata) for m in self._metadata}

    def iter_messages(self, topics: Iterable[str] | None = None, *, start_ns: int | None = None,
                      end_ns: int | None = None, prefix: str | None = None) -> Iterator[LogMessage]:
        """Messages in log-time order (ties: file order), optionally only ``topics`` / topics
        starting with ``prefix``, with ``start_ns <= log_time < end_ns``."""
        wanted = set(topics) if topics is not None else None
        ids = {cid for cid, ch in self._channels.items()
               if (wanted is None or ch.topic in wanted) and (prefix is None or ch.topic.startswith(prefix))}
        if not ids:
            return
        if self.complete:
            yield from self._iter_indexed(ids, start_ns, end_ns)
            return
        damage = self.damage
        for record in self._records():
            if not isinstance(record, Message):
                continue
            t = record.log_time
            if record.channel_id not in ids or (start_ns is not None and t < start_ns) \
                    or (end_ns is not None and t >= end_ns) or record.channel_id not in self._channels:
                continue
            yield self._wrap(record)
        self.damage = damage or self.damage

    def _wrap(self, record: Message) -> LogMessage:
        ch = self._channels[record.channel_id]
        schema = self._schemas.get(ch.schema_id)
        return LogMessage(ch.topic, record.log_time, record.data, schema.name if schema else "", ch.message_encoding)

    def _iter_indexed(self, ids: set[int], start_ns: int | None, end_ns: int | None) -> Iterator[LogMessage]:
        topics = sorted({self._channels[c].topic for c in ids})
        try:
            with open(self.path, "rb") as f:
                reader = SeekingReader(f)
                for schema, channel, record in reader.iter_messages(
                        topics=topics, starting_at=start_ns, ending_before=end_ns, log_time_order=True):
                    yield LogMessage(channel.topic, record.log_time, record.data, schema.name if schema else "",
                                     channel.message_encoding)
        except (McapError, ValueError, OSError) as exc:
            raise LogFileError(f"{self.path}: damaged MCAP data ({exc}); try 'companion log repair'") from None
        except Exception as exc:  # noqa: BLE001 - zstd errors
            raise LogFileError(f"{self.path}: damaged MCAP chunk ({type(exc).__name__}: {exc}); "
                               "try 'companion log repair'") from None

    def raw_frames(self, *, link: str | None = None, direction: str | None = None,
                   start_ns: int | None = None, end_ns: int | None = None) -> Iterator[tuple[int, str, str, bytes]]:
        """Raw MAVLink frames as (log_time_ns, link, direction, frame bytes) in log-time order, from
        logs of either raw-frame format (:mod:`companion.recording.rawframe`)."""
        topics = []
        for topic in self.channels():
            if not topic.startswith(RAW_PREFIX):
                continue
            lnk, _, dirn = topic[len(RAW_PREFIX):].rpartition("/")
            if (link is None or lnk == link) and (direction is None or dirn == direction):
                topics.append(topic)
        if not topics:
            return
        for m in self.iter_messages(topics, start_ns=start_ns, end_ns=end_ns):
            lnk, _, dirn = m.topic[len(RAW_PREFIX):].rpartition("/")
            yield m.log_time_ns, lnk, dirn, frame_bytes(m.data, m.encoding, where=f"{self.path}: {m.topic}")

    def mavlink_messages(self, names: Iterable[str] | None = None, *, direction: str | None = None
                         ) -> Iterator[tuple[int, str, dict[str, Any]]]:
        """Decoded JSON MAVLink messages as (log_time_ns, MSG name, payload dict)."""
        wanted = set(names) if names is not None else None
        topics = [t for t in self.channels() if t.startswith(MAVLINK_PREFIX)
                  and (wanted is None or t.rsplit("/", 1)[-1] in wanted)]
        if not topics:
            return
        for m in self.iter_messages(topics):
            d = m.json()
            if direction is not None and d.get("_meta", {}).get("direction") != direction:
                continue
            yield m.log_time_ns, m.topic.rsplit("/", 1)[-1], d


def _check_chunk_size(where: str, compression: str, size: int) -> None:
    """``where``: "FILE: chunk at byte N" or "FILE: a chunk"."""
    if compression not in ("", "zstd", "lz4"):
        raise LogFileError(f"{where} uses compression {compression!r} (not zstd, lz4 or none)")
    if not 0 <= size <= MAX_CHUNK_BYTES:
        raise LogFileError(f"{where} holds {size / 1e6:.0f} MB uncompressed, more than the reader's "
                           f"{MAX_CHUNK_BYTES >> 20} MiB limit (a crafted or foreign file?)")


def _check_zstd_frame(path: Path, offset: int, head: bytes, declared: int) -> None:
    import zstandard

    try:
        size = zstandard.frame_content_size(head)
    except zstandard.ZstdError:
        raise LogFileError(f"{path}: chunk at byte {offset}: damaged zstd frame") from None
    if size > declared:  # -1: the frame does not say; decompression is then bounded by ``declared``
        raise LogFileError(f"{path}: chunk at byte {offset}: its zstd frame unpacks to {size / 1e6:.0f} MB, not the "
                           f"{declared} bytes the chunk declares (a crafted file?)")


def _decompressed(chunk: Chunk, path: Path) -> Chunk:
    """``chunk`` with its records unpacked, at most its declared size (and :data:`MAX_CHUNK_BYTES`)."""
    _check_chunk_size(f"{path}: a chunk", chunk.compression, chunk.uncompressed_size)
    limit = chunk.uncompressed_size
    if chunk.compression == "zstd":
        import io

        import zstandard

        with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as r:
            data = r.read(limit + 1)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=limit + 1)
    else:
        return chunk
    if len(data) > limit:
        raise LogFileError(f"{path}: a chunk unpacks to more than the {limit} bytes it declares (a crafted file?)")
    from dataclasses import replace

    return replace(chunk, compression="", data=data)


def _check_file(path: Path) -> None:
    if not path.exists():
        raise LogFileError(f"{path}: no such file")
    if path.is_dir():
        raise LogFileError(f"{path}: is a directory, not an MCAP file")
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise LogFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if size == 0:
        raise LogFileError(f"{path}: empty file")
    if head != MCAP_MAGIC:
        if len(head) < len(MCAP_MAGIC) and MCAP_MAGIC.startswith(head):
            raise LogFileError(f"{path}: truncated MCAP file ({size} bytes)")
        raise LogFileError(f"{path}: not an MCAP file")


def check_output(out: Path, source: Path, what: str) -> None:
    """Refuse to write ``out`` over the log being read (``log repair --out``, ``log export --tlog``):
    that would truncate the input before it is read, losing the log."""
    if out.exists() and source.exists() and os.path.samefile(out, source):
        raise LogFileError(f"{out}: {what} must differ from the input file {source}")


def open_log(path: str | Path) -> LogReader:
    """Open and check a log file (raises LogFileError for missing/empty/non-MCAP/unreadable files)."""
    return LogReader(path)


@dataclass(frozen=True, kw_only=True)
class RepairResult:
    out: Path
    messages: int
    channels: int
    was_complete: bool
    damage: str


def repair(path: str | Path, out: str | Path | None = None) -> RepairResult:
    """Rewrite a damaged or unfinished log into a valid MCAP (with summary and indexes).

    Everything readable up to the first damaged record is kept. ``out`` defaults to
    ``<name>-repaired.mcap`` beside the input; it must not be the input file.
    """
    path = Path(path)
    log = LogReader(path)
    out = Path(out) if out is not None else path.with_name(f"{path.stem}-repaired.mcap")
    check_output(out, path, "repair output")
    tmp = out.with_name(out.name + ".part")
    try:
        with open(tmp, "wb") as f:
            writer = Writer(f, chunk_size=1024 * 1024, compression=CompressionType.ZSTD)
            writer.start(profile="", library="uw-companion log repair (mcap-python)")
            for name, data in log.metadata().items():
                writer.add_metadata(name, data)
            schema_map: dict[int, int] = {0: 0}
            for sid, schema in sorted(log._schemas.items()):
                schema_map[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
            channel_map: dict[int, int] = {}
            for cid, ch in sorted(log._channels.items()):
                channel_map[cid] = writer.register_channel(ch.topic, ch.message_encoding,
                                                           schema_map.get(ch.schema_id, 0), dict(ch.metadata))
            count = 0
            topic_ids = {ch.topic: channel_map[cid] for cid, ch in log._channels.items()}
            for m in log.iter_messages():
                writer.add_message(topic_ids[m.topic], m.log_time_ns, m.data, m.log_time_ns)
                count += 1
            writer.finish()
        os.replace(tmp, out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise LogFileError(f"{out}: cannot write repaired log ({exc.strerror or exc})") from None
    return RepairResult(out=out, messages=count, channels=len(log._channels), was_complete=log.complete,
                        damage=log.damage)


# --- vehicle state stored in a log: parameters and mission -------------------------------------
def vehicle_params(log: LogReader) -> dict[str, tuple[float, int]]:
    """The vehicle's parameters as name -> (value, MAV_PARAM_TYPE).

    From PARAM_VALUE frames received in the log, overlaid by the last explicit ``/vehicle/params``
    record (the recorder's :meth:`record_params`), so it works whether or not the companion stored
    the set explicitly. Parameters without a known type default to MAV_PARAM_TYPE_REAL32 (9).
    """
    params: dict[str, tuple[float, int]] = {}
    for _, _, d in log.mavlink_messages(["PARAM_VALUE"]):
        value = d.get("param_value")
        params[d["param_id"]] = (float("nan") if value is None else float(value), int(d.get("param_type") or 9))
    explicit = None
    for m in log.iter_messages(["/vehicle/params"]):
        explicit = m.json()
    if explicit:
        types = explicit.get("types") or {}
        for name, value in (explicit.get("params") or {}).items():
            ptype = types.get(name) or (params[name][1] if name in params else 9)
            params[name] = (float("nan") if value is None else float(value), int(ptype))
    return params


_MISSION_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
                   "param4", "x", "y", "z", "mission_type")
_MISSION_FLOATS = frozenset({"param1", "param2", "param3", "param4", "z"})


def _mission_item(d: dict[str, Any]) -> dict[str, Any]:
    """Item fields with JSON nulls back to NaN for float fields (NaN means 'unchanged' in MAVLink)."""
    out = {}
    for k in _MISSION_FIELDS:
        v = d.get(k)
        out[k] = (float("nan") if k in _MISSION_FLOATS else 0) if v is None else v
    return out


def vehicle_mission(log: LogReader) -> list[dict[str, Any]]:
    """The vehicle's (mission_type 0) mission items as MISSION_ITEM_INT field dicts, seq 0..n-1:
    the last one :func:`vehicle_missions` finds ([] if none)."""
    timeline = vehicle_missions(log)
    return timeline[-1][1] if timeline else []


def vehicle_missions(log: LogReader) -> list[tuple[int, list[dict[str, Any]]]]:
    """Every mission the vehicle held during the log, as (log time ns it was known from, items).

    The explicit ``/vehicle/mission`` records when there are any; else each complete set of
    MISSION_ITEM_INT frames seen in either direction (an upload or a download) after its
    MISSION_COUNT, timed at its last item (a MISSION_COUNT of 0 is an empty mission).
    """
    explicit = [(m.log_time_ns, [_mission_item(item) for item in m.json().get("items", [])])
                for m in log.iter_messages(["/vehicle/mission"])]
    if explicit:
        return explicit
    timeline: list[tuple[int, list[dict[str, Any]]]] = []
    count: int | None = None
    items: dict[int, dict[str, Any]] = {}
    for t, name, d in log.mavlink_messages(["MISSION_COUNT", "MISSION_ITEM_INT"]):
        if (d.get("mission_type") or 0) != 0:
            continue
        if name == "MISSION_COUNT":
            count, items = int(d["count"]), {}
            if count == 0:
                timeline.append((t, []))
            continue
        items[int(d["seq"])] = _mission_item(d)
        if count is not None and len(items) == count and all(i in items for i in range(count)):
            timeline.append((t, [items[i] for i in range(count)]))
            count = None  # a repeated item (a retry) does not make a second mission
    return timeline
