"""MAV_CMD handling: COMMAND_LONG / COMMAND_INT decoded into :class:`CommandArgs`, then one handler
per command from :data:`COMMANDS` (a command not in the table is MAV_RESULT_UNSUPPORTED).

A handler is ``handler(link, p, out) -> MAV_RESULT``: ``link`` the
:class:`~sitl.autopilot.interface.MavlinkInterface` (the autopilot is ``link.ap``), ``p`` the seven
parameters (COMMAND_INT's x/y as degrees in global frames), ``out`` a list for the replies that
follow the COMMAND_ACK (e.g. the message MAV_CMD_REQUEST_MESSAGE asked for). A handler may raise
ValueError/OverflowError on a NaN or inf where an integer is needed; the interface then answers
MAV_RESULT_DENIED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import ardupilotmega as M

from sitl.autopilot import modes as m
from sitl.autopilot import telemetry
from sitl.autopilot.setpoints import GLOBAL_SETPOINT_FRAMES, setpoint_ok
from sitl.autopilot.streams import STREAMABLE

if TYPE_CHECKING:
    from sitl.autopilot.interface import MavlinkInterface

Message = M.MAVLink_message
Handler = Callable[["MavlinkInterface", list[float], list[Message]], int]

FORCE_ARM = (2989, 21196)     # param2 magic numbers that skip the arming checks


@dataclass(frozen=True, kw_only=True)
class CommandArgs:
    """A decoded COMMAND_LONG / COMMAND_INT: the command id and its seven parameters (param5/6 of
    COMMAND_INT in degrees for global frames, else the plain integers; param7 = z)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    is_int: bool


def decode_command(msg: Message) -> CommandArgs:
    if msg.get_type() == "COMMAND_INT":
        if msg.frame in GLOBAL_SETPOINT_FRAMES or msg.frame == M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT:
            x, y = msg.x * 1e-7, msg.y * 1e-7
        else:
            x, y = float(msg.x), float(msg.y)
        return CommandArgs(command=msg.command, params=(msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z),
                           is_int=True)
    return CommandArgs(command=msg.command, params=(msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                                    msg.param6, msg.param7), is_int=False)


def _ok(done: bool) -> int:
    return M.MAV_RESULT_ACCEPTED if done else M.MAV_RESULT_FAILED


# -- the handlers, one per command ---------------------------------------------------------------------
def arm_disarm(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    """param1 1 arms (param2 2989 or 21196 forces), 0 disarms."""
    if p[0] == 1:
        return _ok(link.ap.arm(force=int(p[1]) in FORCE_ARM))
    if p[0] == 0:
        return _ok(link.ap.disarm())
    return M.MAV_RESULT_UNSUPPORTED


def do_set_mode(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    return link.set_mode(int(p[0]), int(p[1]))


def mission_start(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    """Armed only; the first/last item parameters must be 0 (the whole mission)."""
    if p[0] != 0 or p[1] != 0:
        return M.MAV_RESULT_DENIED
    ap = link.ap
    return M.MAV_RESULT_ACCEPTED if ap.armed and ap.set_mode(m.AUTO) else M.MAV_RESULT_FAILED


def set_message_interval(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    if p[2] != 0:
        return M.MAV_RESULT_DENIED
    if not link.streams.set_message_interval(int(p[0]), p[1]):
        return M.MAV_RESULT_DENIED
    return M.MAV_RESULT_ACCEPTED


def get_message_interval(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    mid = int(p[0])
    if mid not in STREAMABLE:
        return M.MAV_RESULT_DENIED
    iv = link.streams.interval_s(mid)
    out.append(M.MAVLink_message_interval_message(mid, -1 if not math.isfinite(iv) else int(iv * 1e6)))
    return M.MAV_RESULT_ACCEPTED


def request_message(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    msg = link.build(int(p[0]), link.ap.now_s, requested=True)
    if msg is None:
        return M.MAV_RESULT_FAILED
    out.append(msg)
    return M.MAV_RESULT_ACCEPTED


def request_autopilot_capabilities(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    if int(p[0]) != 1:
        return M.MAV_RESULT_FAILED
    out.append(telemetry.autopilot_version())
    return M.MAV_RESULT_ACCEPTED


def do_set_home(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    """param1 1: here; else lat/lon/alt from param5..7 (0, 0 refused)."""
    ap = link.ap
    if p[0] == 1:
        return _ok(ap.set_home_here())
    if p[4] == 0 and p[5] == 0:
        return M.MAV_RESULT_FAILED
    return _ok(ap.set_home(p[4], p[5], p[6]))


def do_change_speed(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    if int(p[0]) not in (0, 1):  # only horizontal speed types
        return M.MAV_RESULT_FAILED
    return _ok(link.ap.change_speed(p[1]))


def nav_land(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    return _ok(link.ap.set_mode(m.SURFACE))


def nav_loiter_unlim(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    return _ok(link.ap.set_mode(m.POSHOLD))


def do_set_mission_current(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    return M.MAV_RESULT_ACCEPTED if link.missions.set_current(int(p[0])) else M.MAV_RESULT_DENIED


def condition_yaw(link: "MavlinkInterface", p: list[float], out: list[Message]) -> int:
    """param1 angle (deg), param3 direction (-1 ccw) and param4 1 = relative to the heading."""
    if not setpoint_ok(angles=p[:4]):
        link.rejected["commands"] += 1
        return M.MAV_RESULT_DENIED
    ap = link.ap
    angle = math.radians(p[0])
    if p[3]:
        direction = -1.0 if p[2] < 0 else 1.0
        angle = ap.est.yaw_rad + direction * angle
    return _ok(ap.set_heading(angle))


COMMANDS: dict[int, Handler] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: arm_disarm,
    M.MAV_CMD_DO_SET_MODE: do_set_mode,
    M.MAV_CMD_MISSION_START: mission_start,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: get_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: request_autopilot_capabilities,
    M.MAV_CMD_DO_SET_HOME: do_set_home,
    M.MAV_CMD_DO_CHANGE_SPEED: do_change_speed,
    M.MAV_CMD_NAV_LAND: nav_land,
    M.MAV_CMD_NAV_LOITER_UNLIM: nav_loiter_unlim,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: do_set_mission_current,
    M.MAV_CMD_CONDITION_YAW: condition_yaw,
}


def run_command(link: "MavlinkInterface", command: int, p: list[float], out: list[Message],
                table: dict[int, Handler] = COMMANDS) -> int:
    """The MAV_RESULT of ``command`` (MAV_RESULT_UNSUPPORTED when the table has no handler)."""
    handler = table.get(command)
    if handler is None:
        return M.MAV_RESULT_UNSUPPORTED
    return handler(link, p, out)
