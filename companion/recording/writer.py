"""The MCAP file: opening it, and mcap's Writer with a fast path for messages (names: :mod:`.naming`).

The fast path (:class:`FastWriter`) packs each Message record with one ``struct.pack`` straight
into the chunk in progress, keeping the writer's statistics, chunk times and message index
exactly as ``Writer.add_message`` does. It reaches into the Writer's private state (name-mangled
attributes), so the mcap version is pinned in pyproject.toml and
``tests/test_recording_writer.py`` checks, for the installed mcap, that the fast path is active
and writes byte for byte the file ``add_message`` writes. It also keeps the chunk indexes for the
summary as serialized records, not one object per chunk (memory stays flat on a long run).
Anything else (channels, schemas, metadata, flush, finish) is mcap's public API.
"""

from __future__ import annotations

import itertools
import struct
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer

from companion.errors import LogFileError, RecordingError

COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
"""``compression`` names the recorder accepts -> mcap's CompressionType."""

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


class _PackedChunkIndexes:
    """Every ChunkIndex so far, kept as serialized records until ``finish`` writes the summary.

    mcap's Writer holds one ChunkIndex object per chunk, with a dict entry per channel, for the
    whole log (~1 KiB of Python objects per chunk), and the recorder closes a chunk at least every
    0.5 s: a long run grew by MiBs an hour (``companion bench reliability``'s one-hour soak: +9 %
    RSS in the log writer). The records themselves take about 150 bytes per chunk."""

    __slots__ = ("data",)

    def __init__(self) -> None:
        self.data = bytearray()

    def add(self, index: Any) -> None:
        builder = RecordBuilder()
        index.write(builder)
        self.data += builder.end()

    def write(self, stream: Any) -> None:
        stream.write(bytes(self.data))


class FastWriter(Writer):
    """mcap's Writer with a fast path for messages (the hot loop of the recorder).

    ``add_message`` builds a Message dataclass and writes it field by field (~4 us); ``put`` packs
    the same record with one ``struct.pack`` into the chunk in progress and keeps the writer's
    statistics, chunk times and message index exactly as ``add_message`` does. If this mcap
    version does not have the internals it relies on, ``put`` is plain ``add_message`` and
    :attr:`fast` is False.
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
        self.fast = fast
        """True when ``put`` is the fast path (the mcap internals it needs are there)."""
        if not fast:
            self.put = lambda channel_id, t, data: self.add_message(channel_id, t, data, t)  # type: ignore[method-assign]

    def _Writer__finalize_chunk(self) -> None:  # overrides Writer.__finalize_chunk (name-mangled)
        super()._Writer__finalize_chunk()
        indices = getattr(self, "_Writer__chunk_indices", None)
        if indices and not isinstance(indices[-1], _PackedChunkIndexes):
            new = indices.pop()
            if not indices:
                indices.append(_PackedChunkIndexes())
            indices[-1].add(new)

    def put(self, channel_id: int, t: int, data: bytes) -> None:
        """Write one message on ``channel_id`` with log time = publish time = ``t`` (ns)."""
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



def compression_type(name: str) -> CompressionType:
    """mcap's CompressionType for ``"zstd"``, ``"lz4"`` or ``"none"``."""
    comp = COMPRESSION.get(name)
    if comp is None:
        raise RecordingError(f"unknown compression {name!r} (zstd, lz4 or none)")
    return comp


def open_log_file(path: Path) -> IO[bytes]:
    """Open ``path`` for writing a new log: it must not exist, or be empty as
    :func:`reserve_log_path` leaves it (maybe reserved in a parent process)."""
    try:
        if path.exists() and path.stat().st_size == 0:
            return open(path, "wb")
        path.parent.mkdir(parents=True, exist_ok=True)
        return open(path, "xb")
    except FileExistsError:
        raise LogFileError(f"{path}: log file already exists") from None
    except OSError as exc:
        raise LogFileError(f"cannot create log file {path}: {exc.strerror or exc}") from None
