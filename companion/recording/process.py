"""A recorder whose MCAP writing runs in a child process: what ``companion run`` uses.

Python runs one thread at a time, so decoding, JSON encoding and compressing every frame in the
routing process would cost it about half its throughput. :class:`ProcessRecorder` has the
:class:`~companion.recording.recorder.Recorder` API, but ``record_frame`` only appends the
frame (time stamp, link, direction, bytes) to a buffer (~1 us); a daemon thread ships the buffer
every 20 ms (or at 64 KiB) over a pipe to a writer process (``python -m
companion.recording.process``) that runs a real :class:`Recorder` on another core. The pipe
gives back-pressure: if the writer cannot keep up, ``record_frame`` waits instead of dropping.

Crash safety is better than in-process: if the companion is killed (even SIGKILL) the writer sees
the pipe close, writes what it has and the summary, and exits, so only the last <= 20 ms are lost.
The writer is started with SIGINT/SIGTERM blocked and ignores them (a Ctrl-C or ``systemctl stop``
reaches the whole process group, even while the writer is still importing) and stops when its input
closes.

Log times are stamped in the parent with its injected clock; the child never reads a clock for
log times.
"""

from __future__ import annotations

import atexit
import json
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import companion
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import LogFileError, RecordingError
from companion.recording.recorder import DEFAULT_MAX_LOG_BYTES, Recorder
from companion.recording.naming import reserve_log_path

_FRAME = struct.Struct("<BQHI")  # kind 1, log time ns, link/direction id, length; then the frame
_DEFINE = struct.Struct("<BHI")  # kind 2, link/direction id, length; then "link\0direction"
_CALL = struct.Struct("<BI")  # kind 3, length; then pickle of (method, args, kwargs)
_FLUSH = struct.Struct("<B")  # kind 4
_SHIP_BYTES = 64 * 1024


class ProcessRecorder:
    """The :class:`~companion.recording.api.LogRecorder` API with the writing done by a child
    process (see module doc).

    Args as for :class:`Recorder`; ``ship_interval_s`` bounds how long a frame waits in this
    process before it is handed to the writer.
    """

    def __init__(self, log_dir: str | Path = "logs", *, name: str = "", path: str | Path | None = None,
                 clock: Callable[[], int] = time.time_ns, chunk_size: int = 64 * 1024,
                 flush_interval_s: float = 0.5, compression: str = "zstd", ship_interval_s: float = 0.02,
                 metadata: Mapping[str, str] | None = None, max_bytes: int | None = DEFAULT_MAX_LOG_BYTES) -> None:
        self._clock = clock
        self.start_ns = int(clock())
        self.path = Path(path) if path is not None else reserve_log_path(log_dir, name, self.start_ns)
        config = {"path": str(self.path), "name": name, "start_ns": self.start_ns, "chunk_size": chunk_size,
                  "flush_interval_s": flush_interval_s, "compression": compression, "max_bytes": max_bytes,
                  "metadata": {str(k): str(v) for k, v in (metadata or {}).items()}}
        env = dict(os.environ)
        root = str(Path(companion.__file__).resolve().parents[1])
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        try:
            self._proc = _spawn_writer([sys.executable, "-m", "companion.recording.process", json.dumps(config)], env)
        except BaseException as exc:
            _remove_if_empty(self.path)  # reserved above; no writer will ever fill it
            if isinstance(exc, OSError):
                raise LogFileError(f"cannot start the log writer process: {exc.strerror or exc}") from None
            raise
        self._fd = self._proc.stdin.fileno()
        try:
            import fcntl

            fcntl.fcntl(self._fd, 1031, 1 << 20)  # F_SETPIPE_SZ: 1 MiB of slack for bursts (Linux)
        except (ImportError, OSError):
            pass
        self._buf = bytearray()
        self._lock = threading.Lock()  # guards _buf and the counters
        self._ship_lock = threading.Lock()  # keeps shipped batches in order
        self._links: dict[tuple[str, str], int] = {}
        self._closed = False
        self._failed = ""
        self.frames_recorded = 0
        """Number of :meth:`record_frame` calls (one per MAVLink frame)."""
        self.dropped = 0
        """Records dropped because the writer process failed (0 in normal operation)."""
        self.messages_written: int | None = None
        """MCAP messages in the file, known after :meth:`close` (from the writer process)."""
        self._stop = threading.Event()
        self._ship_interval_s = ship_interval_s
        self._thread = threading.Thread(target=self._ship_loop, name="recorder-ship", daemon=True)
        self._thread.start()
        atexit.register(self._close_at_exit)  # a forgotten close() must not lose the last batch

    def _close_at_exit(self) -> None:
        try:
            self.close()
        except LogFileError as exc:
            print(f"companion: warning: {exc}", file=sys.stderr)

    # --- shipping -------------------------------------------------------------------------------
    def _ship(self) -> None:
        with self._ship_lock:
            with self._lock:
                data, self._buf = self._buf, bytearray()
            if not data or self._failed:
                return
            view = memoryview(data)
            try:
                while view:
                    n = os.write(self._fd, view)
                    view = view[n:]
            except OSError as exc:
                self._failed = f"log writer process stopped ({exc.strerror or exc}); logging disabled"
                print(f"companion: warning: {self._failed}", file=sys.stderr)

    def _ship_loop(self) -> None:
        while not self._stop.wait(self._ship_interval_s):
            self._ship()

    def _append(self, data: bytes) -> None:
        """Append an encoded record; ship when the buffer is large (caller must not hold _lock)."""
        with self._lock:
            if self._failed:
                self.dropped += 1
                return
            self._buf += data
            big = len(self._buf) >= _SHIP_BYTES
        if big:
            self._ship()

    # --- the Recorder API -------------------------------------------------------------------------
    def now(self) -> int:
        return int(self._clock())

    @property
    def closed(self) -> bool:
        return self._closed

    def record_frame(self, link: str, direction: str, raw: bytes | bytearray,
                     msg: mavlink.MAVLink_message | None = None, t_ns: int | None = None) -> None:
        """As :meth:`Recorder.record_frame`; ``msg`` is not needed (the writer decodes ``raw``)."""
        if t_ns is None:
            t_ns = self._clock()
        key = (link, direction)
        big = False
        with self._lock:
            if self._closed:
                return
            if self._failed:
                self.dropped += 1
                return
            lid = self._links.get(key)
            buf = self._buf
            if lid is None:
                if direction not in ("in", "out"):
                    raise RecordingError(f"direction must be 'in' or 'out', not {direction!r}")
                lid = self._links[key] = len(self._links) + 1
                label = f"{link}\0{direction}".encode()
                buf += _DEFINE.pack(2, lid, len(label))
                buf += label
            buf += _FRAME.pack(1, t_ns, lid, len(raw))
            buf += raw
            self.frames_recorded += 1
            big = len(buf) >= _SHIP_BYTES
        if big:
            self._ship()

    def _call(self, method: str, *args: Any, **kwargs: Any) -> None:
        if self._closed:
            return
        if kwargs.get("t_ns") is None:
            kwargs["t_ns"] = self._clock()
        data = pickle.dumps((method, args, kwargs), protocol=pickle.HIGHEST_PROTOCOL)
        self._append(_CALL.pack(3, len(data)) + data)

    def record_json(self, topic: str, payload: Mapping[str, Any], *, schema_name: str,
                    schema: Mapping[str, Any] | None = None, t_ns: int | None = None) -> None:
        self._call("record_json", topic, dict(payload), schema_name=schema_name, schema=schema, t_ns=t_ns)

    def record_pose(self, *, north_m: float, east_m: float, down_m: float, roll_rad: float, pitch_rad: float,
                    yaw_rad: float, t_ns: int | None = None, topic: str = "/vehicle/pose",
                    child_frame: str = "base_link") -> None:
        self._call("record_pose", north_m=north_m, east_m=east_m, down_m=down_m, roll_rad=roll_rad,
                   pitch_rad=pitch_rad, yaw_rad=yaw_rad, t_ns=t_ns, topic=topic, child_frame=child_frame)

    def record_event(self, text: str, level: str = "info", t_ns: int | None = None, name: str = "companion") -> None:
        self._call("record_event", str(text), level, t_ns=t_ns, name=name)

    def record_params(self, params: Mapping[str, float], t_ns: int | None = None,
                      types: Mapping[str, int] | None = None) -> None:
        self._call("record_params", dict(params), t_ns=t_ns, types=dict(types or {}))

    def record_mission(self, items: Sequence[Any], t_ns: int | None = None, mission_type: int = 0) -> None:
        rows = [it.to_dict() if hasattr(it, "to_dict") else dict(it) for it in items]
        self._call("record_mission", rows, t_ns=t_ns, mission_type=mission_type)

    def record_control(self, axis: str, reference: float, measurement: float, eso: Sequence[float],
                       output: float, t_ns: int | None = None, *, detail: Mapping[str, Any] | None = None) -> None:
        self._call("record_control", axis, float(reference), float(measurement), [float(x) for x in eso],
                   float(output), t_ns=t_ns, detail=dict(detail) if detail else None)

    def record_planner(self, *, result: Any = None, algorithm: str = "", grid: Any = None,
                       path_cells: Sequence[Sequence[int]] | None = None,
                       waypoints_ned: Sequence[Sequence[float]] = (), metrics: Mapping[str, Any] | None = None,
                       convergence: Sequence[float] | None = None, depth_m: float = 0.0,
                       t_ns: int | None = None) -> None:
        """As :meth:`Recorder.record_planner`."""
        self._call("record_planner", result=result, algorithm=algorithm, grid=grid, path_cells=path_cells,
                   waypoints_ned=waypoints_ned, metrics=metrics, convergence=convergence, depth_m=depth_m,
                   t_ns=t_ns)

    def flush(self) -> None:
        """Hand everything to the writer and ask it to write its chunk out now."""
        self._append(_FLUSH.pack(4))
        self._ship()

    def close(self) -> None:
        """Ship the rest, let the writer finish the file (summary, footer) and wait for it."""
        if self._closed:
            return
        atexit.unregister(self._close_at_exit)
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._ship()
        self._closed = True
        try:
            out, _ = self._proc.communicate(timeout=60)  # closes our end of the pipe: the writer finishes
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
            raise LogFileError(f"{self.path}: log writer did not finish within 60 s") from None
        if self._proc.returncode != 0:
            raise LogFileError(f"{self.path}: log writer process failed (exit code {self._proc.returncode})")
        try:
            stats = json.loads(out.decode().strip().splitlines()[-1])
            self.messages_written = int(stats["messages"])
        except (ValueError, IndexError, KeyError):
            pass

    def __enter__(self) -> ProcessRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _spawn_writer(argv: list[str], env: dict[str, str]) -> subprocess.Popen:
    """Start the writer with SIGINT and SIGTERM blocked from its first instruction on.

    A Ctrl-C reaches the whole process group; one that arrived while the writer was still
    importing (its first ~0.5 s) killed it with a KeyboardInterrupt traceback and left the log
    empty. Blocked here, the mask passes through fork and exec, and the writer stops only when
    its input closes. The parent blocks them just for the fork (a signal that comes meanwhile
    waits and is delivered after, not lost)."""
    kw: dict[str, Any] = dict(stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, close_fds=True)
    if not hasattr(signal, "pthread_sigmask"):
        return subprocess.Popen(argv, **kw)
    stop = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, stop)
    try:
        return subprocess.Popen(argv, **kw)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _remove_if_empty(path: Path) -> None:
    try:
        if path.stat().st_size == 0:
            path.unlink()
    except OSError:
        pass


# --- the writer process -------------------------------------------------------------------------
def _serve(rec: Recorder, config: dict[str, Any], fd: int, last_t: list[int]) -> None:
    """Decode records from ``fd`` into ``rec`` until the pipe closes."""
    links: dict[int, tuple[str, str]] = {}
    pending = bytearray()
    idle_flush_s = float(config["flush_interval_s"]) / 2
    frame_size, define_size, call_size = _FRAME.size, _DEFINE.size, _CALL.size
    record_frame = rec.record_frame
    while True:
        ready, _, _ = select.select([fd], [], [], idle_flush_s)
        if not ready:
            rec.flush()  # idle: whatever arrived is written out (crash safety)
            continue
        chunk = os.read(fd, 1 << 20)
        if not chunk:
            return
        pending += chunk
        pos, end = 0, len(pending)
        while pos < end:
            kind = pending[pos]
            if kind == 1:
                if end - pos < frame_size:
                    break
                _, t, lid, n = _FRAME.unpack_from(pending, pos)
                if end - pos - frame_size < n:
                    break
                start = pos + frame_size
                link, direction = links[lid]
                record_frame(link, direction, bytes(pending[start:start + n]), None, t)
                last_t[0] = t
                pos = start + n
            elif kind == 2:
                if end - pos < define_size:
                    break
                _, lid, n = _DEFINE.unpack_from(pending, pos)
                if end - pos - define_size < n:
                    break
                start = pos + define_size
                link, direction = bytes(pending[start:start + n]).decode().split("\0")
                links[lid] = (link, direction)
                pos = start + n
            elif kind == 3:
                if end - pos < call_size:
                    break
                _, n = _CALL.unpack_from(pending, pos)
                if end - pos - call_size < n:
                    break
                start = pos + call_size
                method, args, kwargs = pickle.loads(bytes(pending[start:start + n]))
                if kwargs.get("t_ns") is not None:
                    last_t[0] = max(last_t[0], int(kwargs["t_ns"]))
                getattr(rec, method)(*args, **kwargs)
                pos = start + n
            elif kind == 4:
                rec.flush()
                pos += 1
            else:
                raise LogFileError(f"log writer: corrupt record kind {kind} from the companion")
        del pending[:pos]


def main(argv: list[str] | None = None) -> int:
    # The parent decides when logging ends (it closes our input); Ctrl-C / SIGTERM to the group
    # must not cut the file short.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    argv = sys.argv[1:] if argv is None else argv
    config = json.loads(argv[0])
    last_t = [int(config["start_ns"])]
    rec = Recorder(path=config["path"], name=config.get("name", ""), clock=lambda: last_t[0],
                   chunk_size=int(config["chunk_size"]), flush_interval_s=float(config["flush_interval_s"]),
                   compression=config["compression"], background_flush=False, metadata=config.get("metadata"),
                   max_bytes=config.get("max_bytes", DEFAULT_MAX_LOG_BYTES))
    code = 0
    try:
        _serve(rec, config, sys.stdin.fileno(), last_t)
    except Exception as exc:  # noqa: BLE001 - keep what was logged: close the file properly
        print(f"companion: log writer error: {type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    rec.close()
    try:
        print(json.dumps({"frames": rec.frames_recorded, "messages": rec.messages_written}), flush=True)
    except BrokenPipeError:
        # The companion is gone (kill -9): nobody reads the figures; the file is finished all the same.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the exit's flush must not raise again
    return code


if __name__ == "__main__":
    sys.exit(main())
