"""The autopilot's MAVLink interface: decoded messages in, pymavlink message objects out.

Commands (exactly one COMMAND_ACK per COMMAND_LONG / COMMAND_INT addressed to us), SET_MODE (no
ACK), parameters, missions, pilot input, GUIDED setpoints, SET_GPS_GLOBAL_ORIGIN, TIMESYNC and the
telemetry streams. Sans-I/O: the server feeds messages and sends what comes back; time is passed in.
Imitates ArduSub 4.5 (see :data:`FIRMWARE_VERSION`).

This layer is the only one that speaks MAVLink: :mod:`.commands` (the MAV_CMD -> handler table),
:mod:`.setpoints` (setpoint and pilot-input decoding), :mod:`.telemetry` (one builder per
message), :mod:`.streams` (rates) and :mod:`.mission_protocol` (upload/download). The autopilot
core is told things through its methods and answers with plain events.
"""

from __future__ import annotations

from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.autopilot import modes as m
from sitl.autopilot import setpoints as sp
from sitl.autopilot import telemetry
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.commands import FORCE_ARM, decode_command, run_command
from sitl.autopilot.mission_protocol import MissionProtocol
from sitl.autopilot.streams import StreamScheduler
from sitl.autopilot.telemetry import FIRMWARE_NAME, FIRMWARE_VERSION, GIT_HASH

__all__ = ["FIRMWARE_VERSION", "FORCE_ARM", "MavlinkInterface"]

# MAVFTP (mavlink.io "File Transfer Protocol"): the opcodes and error codes the refusal uses.
FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS = 1, 2
FTP_PATH_READS = (3, 4, 14)  # ListDirectory, OpenFileRO, CalcFileCRC32: "no such file" here
FTP_ACK, FTP_NAK = 128, 129
FTP_ERR_FAIL, FTP_ERR_FILE_NOT_FOUND = 1, 10

Message = mavlink.MAVLink_message

M = mavlink
PARAMS_PER_TICK = 10
FRAME_NAMES = {"vectored": "VECTORED", "vectored_6dof": "VECTORED_6DOF"}


class MavlinkInterface:
    """MAVLink front end of one :class:`Autopilot` (system ``ap.sysid``, component 1)."""

    def __init__(self, ap: Autopilot, *, frame: str = "vectored_6dof", unix_time_at_boot_s: float = 0.0,
                 on_param_set: Callable[[str, float], None] | None = None) -> None:
        self.ap = ap
        self.compid = 1
        self.frame = frame
        self.unix_time_at_boot_s = unix_time_at_boot_s
        self.on_param_set = on_param_set
        self.streams = StreamScheduler(ap.params)
        self.missions = MissionProtocol(ap.mission, sysid=ap.sysid, compid=self.compid)
        self._param_queue: list[int] = []
        #: Malformed input refused (NaN/inf/out-of-range setpoints; commands with NaN where an integer is needed).
        self.rejected = {"setpoints": 0, "commands": 0}
        self._builders: dict[int, telemetry.Builder] = dict(telemetry.BUILDERS)
        self._builders[M.MAVLINK_MSG_ID_SYSTEM_TIME] = self._system_time
        self._handlers = {
            "HEARTBEAT": self._heartbeat, "COMMAND_LONG": self._command, "COMMAND_INT": self._command,
            "SET_MODE": self._set_mode_msg, "PARAM_REQUEST_LIST": self._param_list,
            "PARAM_REQUEST_READ": self._param_read, "PARAM_SET": self._param_set,
            "MISSION_COUNT": self._mission, "MISSION_ITEM": self._mission, "MISSION_ITEM_INT": self._mission,
            "MISSION_REQUEST_LIST": self._mission, "MISSION_REQUEST": self._mission,
            "MISSION_REQUEST_INT": self._mission, "MISSION_CLEAR_ALL": self._mission,
            "MISSION_SET_CURRENT": self._mission, "MISSION_ACK": self._ignore,
            "MANUAL_CONTROL": self._manual_control, "RC_CHANNELS_OVERRIDE": self._rc_override,
            "SET_POSITION_TARGET_LOCAL_NED": self._sp_local, "SET_POSITION_TARGET_GLOBAL_INT": self._sp_global,
            "SET_ATTITUDE_TARGET": self._sp_attitude, "REQUEST_DATA_STREAM": self._request_data_stream,
            "SET_GPS_GLOBAL_ORIGIN": self._set_origin, "TIMESYNC": self._timesync,
            "AUTOPILOT_VERSION_REQUEST": self._version_request, "FILE_TRANSFER_PROTOCOL": self._ftp,
        }

    # -- entry points -------------------------------------------------------------------------------
    def handle(self, msg: Message, now_s: float) -> list[Message]:
        """Process one decoded message from the link; returns messages to send."""
        ap = self.ap
        ap.now_s = now_s
        sysid = msg.get_srcSystem()
        if sysid == ap.sysid and msg.get_srcComponent() == self.compid:
            return []  # our own traffic echoed back
        handler = self._handlers.get(msg.get_type())
        if handler is None:
            return []
        out = handler(msg, now_s) or []
        return out + self.drain()

    def tick(self, now_s: float) -> list[Message]:
        """Per control step: mission timeouts, parameter streaming, due telemetry, queued texts."""
        ap = self.ap
        missions = self.missions
        out = missions.tick(now_s) if missions.receiving else []  # no upload: nothing to time out
        queue = self._param_queue
        if queue:
            for _ in range(min(PARAMS_PER_TICK, len(queue))):
                out.append(self._param_value(ap.params.name_at(queue.pop(0))))
        streams = self.streams
        if now_s >= streams.next_due_s:  # most steps have no telemetry due
            for mid in streams.due(now_s):
                msg = self.build(mid, now_s)
                if msg is not None:
                    out.append(msg)
        if ap.events.pending:  # most steps queue no event: no empty drain
            out.extend(self.drain())
        return out

    def drain(self) -> list[Message]:
        """The autopilot's queued events as messages (STATUSTEXT, HOME_POSITION, ...)."""
        return [telemetry.event_message(ev) for ev in self.ap.drain()]

    def _targets_us(self, msg: Message, *, sys_field: str = "target_system", comp_field: str | None = "target_component") -> bool:
        ts = getattr(msg, sys_field, 0)
        if ts not in (0, self.ap.sysid):
            return False
        if comp_field is None:
            return True
        return getattr(msg, comp_field, 0) in (0, self.compid)

    @staticmethod
    def _src(msg: Message) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _ignore(self, msg: Message, now_s: float):
        return []

    # -- heartbeat, pilot input ------------------------------------------------------------------------
    def _heartbeat(self, msg: Message, now_s: float):
        self.ap.note_gcs(msg.get_srcSystem())
        return []

    def _manual_control(self, msg: Message, now_s: float):
        ap = self.ap
        if msg.target == ap.sysid:
            ap.pilot_input(msg.get_srcSystem(), sp.manual_control_channels(
                msg, gain=ap.params["JS_GAIN_DEFAULT"], thr_gain=ap.params["JS_THR_GAIN"]))
        return []

    def _rc_override(self, msg: Message, now_s: float):
        if msg.target_system in (0, self.ap.sysid):
            self.ap.pilot_input(msg.get_srcSystem(), sp.rc_override_channels(msg))
        return []

    # -- commands --------------------------------------------------------------------------------------
    def _command(self, msg: Message, now_s: float):
        if not self._targets_us(msg):
            return []
        args = decode_command(msg)
        out: list[Message] = []
        try:
            result = run_command(self, args.command, list(args.params), out)
        except (ValueError, OverflowError):  # NaN/inf where an integer is expected (mode, id, seq)
            self.rejected["commands"] += 1
            result, out = M.MAV_RESULT_DENIED, []
        ack = M.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        return [ack] + out

    def set_mode(self, base_mode: int, custom_mode: int) -> int:
        """DO_SET_MODE / SET_MODE: the MAV_RESULT (custom modes only, as ArduPilot)."""
        if not base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return M.MAV_RESULT_DENIED
        return M.MAV_RESULT_ACCEPTED if self.ap.set_mode(custom_mode) else M.MAV_RESULT_FAILED

    def _set_mode_msg(self, msg: Message, now_s: float):
        if msg.target_system == self.ap.sysid:
            self.set_mode(msg.base_mode, msg.custom_mode)  # no ACK (ArduPilot since 2024-02)
        return []

    def _version_request(self, msg: Message, now_s: float):
        return [telemetry.autopilot_version()] if self._targets_us(msg) else []

    # -- MAVFTP -------------------------------------------------------------------------------------------
    def _ftp(self, msg: Message, now_s: float):
        """Every MAVFTP request refused at once: the emulator has no file system to serve (ArduSub's
        ``@PARAM/param.pck`` included). A GCS that tries FTP first (MAVProxy's parameter download)
        falls back to PARAM_REQUEST_LIST on the NAK instead of timing out twice."""
        if not self._targets_us(msg) or len(msg.payload) < 12:
            return []
        seq, session, opcode = int.from_bytes(bytes(msg.payload[0:2]), "little"), msg.payload[2], msg.payload[3]
        if opcode in (FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS):
            reply, data = FTP_ACK, b""  # nothing is open: ending sessions always succeeds
        else:
            reply = FTP_NAK
            data = bytes([FTP_ERR_FILE_NOT_FOUND if opcode in FTP_PATH_READS else FTP_ERR_FAIL])
        header = ((seq + 1) % 65536).to_bytes(2, "little") + bytes([session, reply, len(data), opcode, 0, 0]) + bytes(4)
        payload = list(header + data) + [0] * (251 - len(header) - len(data))
        return [M.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(), payload)]

    # -- parameters ---------------------------------------------------------------------------------------
    def _param_value(self, name: str, index: int | None = None):
        params = self.ap.params
        idx = params.index_of(name) if index is None else index
        return M.MAVLink_param_value_message(name.encode("ascii"), params[name], params.spec(name).ptype,
                                             len(params), idx)

    def _param_list(self, msg: Message, now_s: float):
        if not self._targets_us(msg):
            return []
        self._param_queue = list(range(len(self.ap.params)))
        return self._banner()

    def _banner(self) -> list:
        return [telemetry.statustext(M.MAV_SEVERITY_INFO, f"{FIRMWARE_NAME} ({GIT_HASH.decode()})"),
                telemetry.statustext(M.MAV_SEVERITY_INFO, f"Frame: {FRAME_NAMES.get(self.frame, self.frame.upper())}")]

    @staticmethod
    def _param_name(raw) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", "replace")
        return raw.split("\x00", 1)[0]

    def _param_read(self, msg: Message, now_s: float):
        if not self._targets_us(msg):
            return []
        params = self.ap.params
        if msg.param_index >= 0:
            name = params.name_at(msg.param_index)
        else:
            name = self._param_name(msg.param_id)
        if name is None or name not in params:
            return []
        return [self._param_value(name)]

    def _param_set(self, msg: Message, now_s: float):
        if not self._targets_us(msg):
            return []
        name = self._param_name(msg.param_id)
        if not self.ap.params.set(name, msg.param_value):
            return []  # unknown name or NaN: no reply, as ArduPilot
        if self.on_param_set:
            self.on_param_set(name, self.ap.params[name])
        return [self._param_value(name, index=65535)]  # index -1 (uint16), as ArduPilot echoes

    # -- missions ------------------------------------------------------------------------------------------
    def _mission(self, msg: Message, now_s: float):
        if not self._targets_us(msg):
            return []
        t, src, mp = msg.get_type(), self._src(msg), self.missions
        if t == "MISSION_COUNT":
            return mp.handle_count(msg, src, now_s)
        if t in ("MISSION_ITEM", "MISSION_ITEM_INT"):
            return mp.handle_item(msg, src, now_s)
        if t == "MISSION_REQUEST_LIST":
            return mp.handle_request_list(msg, src)
        if t in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            return mp.handle_request(msg, src)
        if t == "MISSION_CLEAR_ALL":
            return mp.handle_clear_all(msg, src)
        if t == "MISSION_SET_CURRENT":
            if mp.set_current(msg.seq):
                return [telemetry.mission_current(self.ap)]
            return []
        return []

    # -- setpoints: decoded by pure functions, handed to the autopilot's methods -------------------------------
    def _take(self, decoded):
        """The decoded setpoint, or None (counting it when it was refused as malformed)."""
        if isinstance(decoded, sp.Refused):
            self.rejected["setpoints"] += 1
            return None
        return decoded

    def _sp_local(self, msg: Message, now_s: float):
        ap = self.ap
        if not self._targets_us(msg) or not ap.guided_allowed():
            return []
        target = self._take(sp.decode_local_ned(msg, ap.est))
        if target is not None:
            ap.set_guided_target(target)
        return []

    def _sp_global(self, msg: Message, now_s: float):
        ap = self.ap
        if not self._targets_us(msg) or msg.coordinate_frame not in sp.GLOBAL_SETPOINT_FRAMES:
            return []
        if ap.mode_number == m.ALT_HOLD:
            depth = self._take(sp.decode_althold_depth(msg))
            if depth is not None:
                ap.set_althold_depth(depth)
            return []
        if not ap.guided_allowed():
            return []
        target = self._take(sp.decode_global_int(msg, to_ned=ap.global_to_ned, home_alt_m=ap.home_alt_m))
        if target is not None:
            ap.set_guided_target(target)
        return []

    def _sp_attitude(self, msg: Message, now_s: float):
        ap = self.ap
        if not self._targets_us(msg) or ap.mode_number not in (m.GUIDED, m.ALT_HOLD):
            return []
        target = self._take(sp.decode_attitude_target(msg))
        if target is not None:
            ap.set_attitude_target(target)
        return []

    # -- streams, origin, time --------------------------------------------------------------------------------
    def _request_data_stream(self, msg: Message, now_s: float):
        if self._targets_us(msg):
            self.streams.request_data_stream(msg.req_stream_id, msg.req_message_rate, bool(msg.start_stop))
        return []

    def _set_origin(self, msg: Message, now_s: float):
        if msg.target_system not in (0, self.ap.sysid):
            return []
        self.ap.set_origin(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        return []

    def _timesync(self, msg: Message, now_s: float):
        if msg.tc1 != 0:
            return []
        return [M.MAVLink_timesync_message(int(now_s * 1e9), msg.ts1)]

    # -- telemetry -------------------------------------------------------------------------------------------
    def _system_time(self, ap: Autopilot, now_s: float) -> Message:
        return telemetry.system_time(ap, now_s, unix_time_at_boot_s=self.unix_time_at_boot_s)

    def build(self, msg_id: int, now_s: float, *, requested: bool = False) -> Message | None:
        """The message with id ``msg_id`` for the current state, or None if it cannot be sent."""
        builder = self._builders.get(msg_id)
        return builder(self.ap, now_s) if builder is not None else None
