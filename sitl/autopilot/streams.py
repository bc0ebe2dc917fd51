"""Telemetry scheduling: ArduPilot's stream groups (SRn_* rates in Hz) plus per-message intervals
set by MAV_CMD_SET_MESSAGE_INTERVAL. Pure: :meth:`StreamScheduler.due` takes the time (s)."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.autopilot.params import Params

M = mavlink
# Stream group -> message ids, in ArduPilot's order (only the messages this emulator can send).
STREAMS: dict[str, tuple[int, ...]] = {
    "RAW_SENS": (M.MAVLINK_MSG_ID_SCALED_PRESSURE, M.MAVLINK_MSG_ID_SCALED_PRESSURE2),
    "EXT_STAT": (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_MISSION_CURRENT,
                 M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT),
    "RC_CHAN": (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_RC_CHANNELS),
    "RAW_CTRL": (),
    "POSITION": (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    "EXTRA1": (M.MAVLINK_MSG_ID_ATTITUDE,),
    "EXTRA2": (M.MAVLINK_MSG_ID_VFR_HUD,),
    "EXTRA3": (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS),
    "PARAMS": (),
}
# MAV_DATA_STREAM id -> stream group (REQUEST_DATA_STREAM).
DATA_STREAM_IDS = {
    M.MAV_DATA_STREAM_RAW_SENSORS: "RAW_SENS", M.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT",
    M.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN", M.MAV_DATA_STREAM_RAW_CONTROLLER: "RAW_CTRL",
    M.MAV_DATA_STREAM_POSITION: "POSITION", M.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
    M.MAV_DATA_STREAM_EXTRA2: "EXTRA2", M.MAV_DATA_STREAM_EXTRA3: "EXTRA3",
}
# Messages that may be given an interval although no stream carries them by default.
EXTRA_STREAMABLE = (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_HOME_POSITION,
                    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
STREAMABLE = frozenset(i for ids in STREAMS.values() for i in ids) | frozenset(EXTRA_STREAMABLE)
HEARTBEAT_INTERVAL_S = 1.0


class StreamScheduler:
    """Decides which telemetry messages are due. Rates come from SR0_* (Hz), overridden by
    REQUEST_DATA_STREAM (per group, not saved) and SET_MESSAGE_INTERVAL (per message)."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self.group_hz: dict[str, float] = {g: params[f"SR0_{g}"] for g in STREAMS}
        self.msg_interval_s: dict[int, float] = {}   # explicit overrides; inf = stopped
        self._next: dict[int, float] = {}
        self._intervals: dict[int, float] | None = None
        self.next_due_s = -math.inf
        """Nothing is due before this time (s); -inf until the schedule is made (again) after a
        change, so a caller may skip :meth:`due` while ``now_s < next_due_s``."""
        params.subscribe(self._param_changed)

    def _param_changed(self, name: str, value: float) -> None:
        if name.startswith("SR0_") and name[4:] in self.group_hz:
            self.group_hz[name[4:]] = value
            self._intervals = None
            self.next_due_s = -math.inf

    def _group_of(self, msg_id: int) -> str | None:
        for g, ids in STREAMS.items():
            if msg_id in ids:
                return g
        return None

    def default_interval_s(self, msg_id: int) -> float:
        """Interval implied by the stream groups (inf when off)."""
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return HEARTBEAT_INTERVAL_S
        g = self._group_of(msg_id)
        hz = self.group_hz.get(g, 0.0) if g else 0.0
        return 1.0 / hz if hz > 0 else math.inf

    def interval_s(self, msg_id: int) -> float:
        return self.msg_interval_s.get(msg_id, self.default_interval_s(msg_id))

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool) -> None:
        """REQUEST_DATA_STREAM: start_stop 0 sets the rate to 0; MAV_DATA_STREAM_ALL sets every group
        but PARAMS. Explicit message intervals of the affected messages are dropped."""
        groups = ([g for g in STREAMS if g != "PARAMS"] if stream_id == M.MAV_DATA_STREAM_ALL
                  else [DATA_STREAM_IDS[stream_id]] if stream_id in DATA_STREAM_IDS else [])
        for g in groups:
            self.group_hz[g] = float(rate_hz) if start else 0.0
            for mid in STREAMS[g]:
                self.msg_interval_s.pop(mid, None)
                self._next.pop(mid, None)
        self._intervals = None
        self.next_due_s = -math.inf

    def set_message_interval(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops, 0 restores the default, else clamp 1 ms..60 s."""
        if msg_id not in STREAMABLE:
            return False
        if interval_us == -1:
            self.msg_interval_s[msg_id] = math.inf
        elif interval_us == 0:
            self.msg_interval_s.pop(msg_id, None)
        elif interval_us > 0:
            self.msg_interval_s[msg_id] = min(max(interval_us, 1000.0), 60e6) / 1e6
        else:
            return False
        self._next.pop(msg_id, None)
        self._intervals = None
        self.next_due_s = -math.inf
        return True

    def _schedule(self) -> dict[int, float]:
        """Message id -> interval (s) of everything currently streamed (cached until a change)."""
        if self._intervals is None:
            ids = set(self.msg_interval_s) | {M.MAVLINK_MSG_ID_HEARTBEAT}
            for g, group_ids in STREAMS.items():
                if self.group_hz.get(g, 0.0) > 0:
                    ids.update(group_ids)
            self._intervals = {mid: self.interval_s(mid) for mid in sorted(ids)
                               if math.isfinite(self.interval_s(mid))}
            self.next_due_s = -math.inf
        return self._intervals

    def due(self, now_s: float) -> list[int]:
        """Message ids to send now (each at most once per call), in a stable order."""
        intervals = self._intervals  # the cached schedule read directly: most steps have nothing due
        if intervals is None:
            intervals = self._schedule()
        if now_s < self.next_due_s:
            return []
        out = []
        nxt_all = self._next
        for mid, interval in intervals.items():
            nxt = nxt_all.get(mid)
            if nxt is None or now_s >= nxt - 1e-9:
                out.append(mid)
                # Keep the phase (no drift) but never fall behind by more than one interval.
                base = now_s if nxt is None or now_s - nxt > interval else nxt
                nxt_all[mid] = base + interval
        self.next_due_s = min(nxt_all[mid] for mid in intervals) - 1e-9 if intervals else math.inf
        return out
