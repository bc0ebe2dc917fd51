"""Export a log: MAVProxy/QGroundControl telemetry log (tlog) and one CSV per MAVLink message type.

tlog format (as pymavlink's ``mavlogfile`` and ``mavlogdump.py`` read it): for every frame an
8-byte big-endian timestamp in microseconds since the Unix epoch, then the raw frame bytes. The
frames are the exact bytes logged (MAVLink 2 extension fields and signatures kept), each once:
every received frame, plus frames the companion itself sent; copies it forwarded (an "out" frame
with the same bytes as a frame received shortly before) are left out.
"""

from __future__ import annotations

import csv
import json
import struct
from collections.abc import Iterator
from pathlib import Path

from companion.errors import LogFileError
from companion.recording.reader import MAVLINK_PREFIX, LogReader, check_output

_FORWARD_WINDOW_NS = 1_000_000_000


def unique_frames(log: LogReader, *, link: str | None = None) -> Iterator[tuple[int, str, str, bytes]]:
    """Raw frames (log_time_ns, link, direction, bytes) in time order, forwarded copies dropped."""
    recent: dict[bytes, int] = {}
    last_prune = 0
    for t, lnk, direction, raw in log.raw_frames(link=link):
        if direction == "out":
            seen = recent.get(raw)
            if seen is not None and t - seen <= _FORWARD_WINDOW_NS:
                continue
        recent[raw] = t
        if t - last_prune > _FORWARD_WINDOW_NS:
            recent = {k: v for k, v in recent.items() if t - v <= _FORWARD_WINDOW_NS}
            last_prune = t
        yield t, lnk, direction, raw


def export_tlog(log: LogReader, out: str | Path, *, link: str | None = None) -> int:
    """Write a tlog of the log's frames (optionally only those on ``link``); returns frames written."""
    out = Path(out)
    check_output(out, log.path, "tlog output")
    pack = struct.Struct(">Q").pack
    n = 0
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "wb") as f:
            for t, _, _, raw in unique_frames(log, link=link):
                f.write(pack(t // 1000))
                f.write(raw)
                n += 1
    except OSError as exc:
        raise LogFileError(f"{out}: cannot write tlog ({exc.strerror or exc})") from None
    if n == 0:
        raise LogFileError(f"{log.path}: no raw MAVLink frames to export")
    return n


def _cell(value: object) -> object:
    if value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return value


def export_csv(log: LogReader, out_dir: str | Path) -> dict[str, int]:
    """One ``MSG.csv`` per MAVLink message type (all sources; sysid/compid/link/direction columns),
    from the decoded JSON channels; time column ``time_s`` (log time, s since the Unix epoch).
    Returns message type -> rows written."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogFileError(f"{out_dir}: cannot create folder ({exc.strerror or exc})") from None
    topics = [t for t in log.channels() if t.startswith(MAVLINK_PREFIX)]
    if not topics:
        raise LogFileError(f"{log.path}: no decoded MAVLink channels to export")
    writers: dict[str, tuple[csv.DictWriter, object]] = {}
    counts: dict[str, int] = {}
    try:
        for m in log.iter_messages(topics):
            name = m.topic.rsplit("/", 1)[-1]
            d = m.json()
            meta = d.pop("_meta", {})
            entry = writers.get(name)
            if entry is None:
                f = open(out_dir / f"{name}.csv", "w", newline="")
                fields = ["time_s", "sysid", "compid", "link", "direction", *d.keys()]
                w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
                w.writeheader()
                entry = writers[name] = (w, f)
            row = {k: _cell(v) for k, v in d.items()}
            row.update(time_s=f"{m.log_time_ns / 1e9:.6f}", sysid=meta.get("sysid", ""),
                       compid=meta.get("compid", ""), link=meta.get("link", ""), direction=meta.get("direction", ""))
            entry[0].writerow(row)
            counts[name] = counts.get(name, 0) + 1
    except OSError as exc:
        raise LogFileError(f"{out_dir}: cannot write CSV ({exc.strerror or exc})") from None
    finally:
        for _, f in writers.values():
            f.close()
    return counts
