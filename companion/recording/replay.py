"""Replay a log to a ground station: the recorded autopilot frames with their original timing.

Pure parts (no sockets, no clock): :func:`frame_ids` reads ids from a frame header,
:func:`select_frames` picks the frames to send, :func:`schedule` turns log times into send offsets
scaled by the speed factor, and :class:`RequestResponder` answers a GCS's parameter and mission
download requests from the parameter set and mission stored in the log. :func:`run_replay` is the
sender: it takes a connection with ``write(bytes)`` and ``recv(n) -> bytes`` (pymavlink's
``mavutil.mavlink_connection`` objects) and an injected clock.

The recorded mission-protocol frames (the vehicle's answers to the original requests) are not
replayed: the responder answers the replay audience's own requests instead.
"""

from __future__ import annotations

import bisect
import math
import select
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import LogFileError, ParameterError
from companion.recording.reader import LogReader, vehicle_mission, vehicle_missions, vehicle_params

_MISSION_PROTOCOL_IDS = frozenset({
    mavlink.MAVLINK_MSG_ID_MISSION_COUNT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM, mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
    mavlink.MAVLINK_MSG_ID_MISSION_ACK, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
})
_GLOBAL_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                            mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                            mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})


def frame_ids(raw: bytes) -> tuple[int, int, int] | None:
    """(sysid, compid, msgid) from a MAVLink 1 or 2 frame header; None if it is not a frame."""
    if len(raw) >= 10 and raw[0] == 0xFD:
        return raw[5], raw[6], raw[7] | raw[8] << 8 | raw[9] << 16
    if len(raw) >= 6 and raw[0] == 0xFE:
        return raw[3], raw[4], raw[5]
    return None


@dataclass(frozen=True, kw_only=True)
class ReplayOptions:
    """speed: time scale (2 = twice as fast); start_s/end_s: window in seconds from the log's
    first message; loop: start again at the end until stopped."""

    speed: float = 1.0
    start_s: float = 0.0
    end_s: float | None = None
    loop: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise ParameterError(f"speed must be a positive number, not {self.speed}")
        if self.start_s < 0 or (self.end_s is not None and self.end_s <= self.start_s):
            raise ParameterError(f"bad replay window: start {self.start_s} s, end {self.end_s} s")


def select_frames(frames: Iterable[tuple[int, bytes]], *, log_start_ns: int, start_s: float = 0.0,
                  end_s: float | None = None) -> list[tuple[int, bytes]]:
    """Frames (log_time_ns, raw) within [start_s, end_s) of the log start, mission-protocol
    frames left out."""
    lo = log_start_ns + int(start_s * 1e9)
    hi = None if end_s is None else log_start_ns + int(end_s * 1e9)
    out = []
    for t, raw in frames:
        if t < lo or (hi is not None and t >= hi):
            continue
        ids = frame_ids(raw)
        if ids is None or ids[2] in _MISSION_PROTOCOL_IDS:
            continue
        out.append((t, raw))
    return out


def schedule(frames: Sequence[tuple[int, bytes]], speed: float = 1.0) -> list[tuple[float, bytes]]:
    """(send offset in seconds from the first frame, scaled by 1/speed, raw frame)."""
    if not frames:
        return []
    t0 = frames[0][0]
    return [((t - t0) / 1e9 / speed, raw) for t, raw in frames]


def vehicle_ids(frames: Iterable[tuple[int, bytes]]) -> tuple[int, int]:
    """(sysid, compid) of the autopilot: the first HEARTBEAT source that is not a companion/GCS
    (autopilot field not MAV_AUTOPILOT_INVALID); (1, 1) if none is found."""
    for _, raw in frames:
        ids = frame_ids(raw)
        if ids is None or ids[2] != mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            continue
        payload_start = 10 if raw[0] == 0xFD else 6
        payload = raw[payload_start:payload_start + 9] + bytes(9)
        autopilot = payload[5]  # custom_mode (4 bytes), type, autopilot ...
        if autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            return ids[0], ids[1]
    return 1, 1


class RequestResponder:
    """Answers parameter and mission download requests as the replayed vehicle would (pure:
    messages in, frames out)."""

    def __init__(self, params: Mapping[str, tuple[float, int]], mission: Sequence[Mapping[str, Any]], *,
                 sysid: int, compid: int,
                 missions: Sequence[tuple[int, Sequence[Mapping[str, Any]]]] = ()) -> None:
        self.params = dict(params)
        self.names = list(self.params)
        self._static = list(mission)
        self._times = [t for t, _ in missions]
        self._missions = [list(items) for _, items in missions]
        self.now_ns: int | None = None
        """Log time the replay has reached (ns): with ``missions``, the mission served is the one
        the vehicle held then (before the first known one: that first one)."""
        self.sysid, self.compid = sysid, compid
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.answered = 0

    @property
    def mission(self) -> list[Mapping[str, Any]]:
        if not self._missions:
            return self._static
        if self.now_ns is None:
            return self._missions[-1]
        return self._missions[max(0, bisect.bisect_right(self._times, self.now_ns) - 1)]

    def _pack(self, msg: Any) -> bytes:
        """Encode ``msg``, advancing the sequence number (pymavlink's ``pack`` alone does not)."""
        raw = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        return raw

    def _for_us(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def _param_value(self, name: str) -> bytes:
        value, ptype = self.params[name]
        return self._pack(self._mav.param_value_encode(name.encode()[:16], value, ptype, len(self.names),
                                                       self.names.index(name)))

    def handle(self, msg: Any) -> list[bytes]:
        """Frames to send in answer to ``msg`` (empty when it needs no answer)."""
        kind = msg.get_type()
        if not self._for_us(msg):
            return []
        out: list[bytes] = []
        if kind == "PARAM_REQUEST_LIST":
            out = [self._param_value(n) for n in self.names]
        elif kind == "PARAM_REQUEST_READ":
            name = msg.param_id if msg.param_index < 0 else (
                self.names[msg.param_index] if 0 <= msg.param_index < len(self.names) else None)
            if name in self.params:
                out = [self._param_value(name)]
        elif kind == "PARAM_SET":
            if msg.param_id in self.params:
                self.params[msg.param_id] = (float(msg.param_value), self.params[msg.param_id][1])
                out = [self._param_value(msg.param_id)]
        elif kind == "MISSION_REQUEST_LIST":
            mtype = getattr(msg, "mission_type", 0)
            count = len(self.mission) if mtype == 0 else 0
            out = [self._pack(self._mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), count,
                                                             mtype))]
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if getattr(msg, "mission_type", 0) == 0 and 0 <= msg.seq < len(self.mission):
                out = [self._mission_item(msg, integer=kind == "MISSION_REQUEST_INT")]
        if out:
            self.answered += 1
        return out

    def _mission_item(self, req: Any, *, integer: bool) -> bytes:
        it = self.mission[req.seq]
        ts, tc = req.get_srcSystem(), req.get_srcComponent()
        common = (int(it["frame"]), int(it["command"]), int(it["current"]), int(it["autocontinue"]),
                  float(it["param1"]), float(it["param2"]), float(it["param3"]), float(it["param4"]))
        if integer:
            msg = self._mav.mission_item_int_encode(ts, tc, req.seq, *common, int(it["x"]), int(it["y"]),
                                                    float(it["z"]), 0)
        else:
            scale = 1e-7 if int(it["frame"]) in _GLOBAL_FRAMES else 1e-4
            msg = self._mav.mission_item_encode(ts, tc, req.seq, *common, int(it["x"]) * scale,
                                                int(it["y"]) * scale, float(it["z"]), 0)
        return self._pack(msg)


@dataclass(frozen=True, kw_only=True)
class ReplayPlan:
    """What a replay sends: the schedule (offset s, frame), the log window and the responder."""

    frames: list[tuple[float, bytes]]
    duration_s: float
    responder: RequestResponder
    link: str
    first_ns: int | None = None
    """Log time of the first frame (ns): offset 0."""
    speed: float = 1.0

    def log_time_ns(self, offset_s: float) -> int | None:
        """The log time a send offset stands for."""
        return None if self.first_ns is None else self.first_ns + int(offset_s * self.speed * 1e9)


def plan_replay(log: LogReader, options: ReplayOptions, *, link: str | None = None) -> ReplayPlan:
    """Pick the autopilot frames ("in" on ``link``; default the ``master`` link, else the link that
    received the most frames) and the stored parameters and mission."""
    raw_links = {}
    for topic, info in log.channels().items():
        if topic.startswith("mavlink_raw/") and topic.endswith("/in"):
            raw_links[topic[len("mavlink_raw/"):-len("/in")]] = info.count
    if not raw_links:
        raise LogFileError(f"{log.path}: no received MAVLink frames to replay")
    if link is None:
        link = "master" if "master" in raw_links else max(raw_links, key=raw_links.get)
    elif link not in raw_links:
        raise LogFileError(f"{log.path}: no frames received on link {link!r} (links: {', '.join(sorted(raw_links))})")
    frames = [(t, raw) for t, _, _, raw in log.raw_frames(link=link, direction="in")]
    picked = select_frames(frames, log_start_ns=log.start_ns, start_s=options.start_s, end_s=options.end_s)
    if not picked:
        end = "the end" if options.end_s is None else f"{options.end_s:g} s"
        raise LogFileError(f"{log.path}: no frames between {options.start_s:g} s and {end} "
                           f"(the log lasts {(log.end_ns - log.start_ns) / 1e9:.1f} s)")
    sysid, compid = vehicle_ids(frames)
    responder = RequestResponder(vehicle_params(log), vehicle_mission(log), sysid=sysid, compid=compid,
                                 missions=vehicle_missions(log))
    sched = schedule(picked, options.speed)
    return ReplayPlan(frames=sched, duration_s=sched[-1][0], responder=responder, link=link,
                      first_ns=picked[0][0], speed=options.speed)


Progress = Callable[[int, int, float, int], None]
"""on_progress(frames sent in this pass, frames per pass, offset s, pass number (0-based))."""


def run_replay(plan: ReplayPlan, conn: Any, *, loop: bool = False, clock: Callable[[], float] = time.monotonic,
               stop: threading.Event | None = None, on_progress: Progress | None = None,
               progress_interval_s: float = 0.5, sleep: Callable[[float], None] = time.sleep) -> int:
    """Send the plan's frames on ``conn`` at their offsets, answering requests read from ``conn``
    meanwhile; returns the number of frames sent. ``stop`` ends it early (also with ``loop``).

    Each frame aims at its absolute time (start + offset, seconds of ``clock``), so a late wake-up
    delays only the frames due meanwhile and never shifts the rest. ``clock`` and ``sleep`` are
    injected (a ``conn`` without ``fd`` waits with ``sleep`` only), so the schedule can be checked
    on a simulated clock."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    stop = stop or threading.Event()
    fd = getattr(conn, "fd", None)
    sent = 0
    n = len(plan.frames)
    last_progress = -math.inf
    pass_no = 0
    # A pass lasts as long as the last offset plus one mean frame interval, so loops keep the rate.
    period = plan.duration_s + (plan.duration_s / (n - 1) if n > 1 else 0.1)

    def serve(timeout: float) -> None:
        if fd is not None and timeout > 0:
            try:
                select.select([fd], [], [], timeout)
            except (OSError, ValueError):
                sleep(timeout)
        elif timeout > 0:
            sleep(timeout)
        for _ in range(64):
            try:
                data = conn.recv(65535)
            except OSError:
                return
            if not data:
                return
            try:
                msgs = parser.parse_buffer(bytearray(data)) or []
            except Exception:  # noqa: BLE001 - pymavlink raises bare errors on garbage
                continue
            for msg in msgs:
                for frame in plan.responder.handle(msg):
                    conn.write(frame)

    t_start = clock()
    while not stop.is_set():
        base = t_start + pass_no * period
        for i, (offset, raw) in enumerate(plan.frames):
            if stop.is_set():
                break
            while True:
                remaining = base + offset - clock()
                if remaining <= 0:
                    break
                if remaining > 0.002:
                    serve(min(remaining - 0.001, 0.02))  # answer requests while waiting
                else:
                    sleep(remaining)  # Linux sleeps are precise to ~0.1 ms; no busy wait
                    break
            plan.responder.now_ns = plan.log_time_ns(offset)  # requests are answered as of this moment
            conn.write(raw)
            sent += 1
            now = clock()
            if on_progress is not None and now - last_progress >= progress_interval_s:
                on_progress(i + 1, n, offset, pass_no)
                last_progress = now
        serve(0)
        if on_progress is not None:
            on_progress(n, n, plan.duration_s, pass_no)
        if not loop:
            break
        pass_no += 1
    return sent
