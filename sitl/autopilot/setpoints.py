"""Decoding of the ground station's steering messages into plain records (pure functions).

SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT -> :class:`PositionTarget`, SET_ATTITUDE_TARGET ->
:class:`AttitudeTarget`, MANUAL_CONTROL and RC_CHANNELS_OVERRIDE -> RC channel updates
(0-based index -> microseconds); the records are the core's (:mod:`sitl.autopilot.state`). A malformed setpoint (NaN/inf, absurd values) decodes to
:data:`REFUSED`; one this autopilot does not act on (frame, type mask) to None. Which mode may use
a setpoint is the interface's decision, not these functions'.

Local NED metres from the EKF origin, depth positive down, m/s, radians (yaw 0 = north).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Final

from pymavlink.dialects.v20 import ardupilotmega as M

from sitl.autopilot.controllers import clamp
from sitl.autopilot.state import AttitudeTarget, Estimate, PositionTarget

Message = M.MAVLink_message

#: Setpoints beyond these are refused as malformed (not clamped): a position 100 km away or a
#: 50 m/s velocity is a corrupt or hostile frame for a small ROV, never a real target.
MAX_SETPOINT_OFFSET_M = 100_000.0
MAX_SETPOINT_SPEED_M_S = 50.0

# type_mask bits (POSITION_TARGET_TYPEMASK)
POS_IGNORE = 0b111
VEL_IGNORE = 0b111000
ACC_IGNORE = 0b111000000
ALT_IGNORE = 0b100          # the z (altitude) bit alone
YAW_IGNORE = 1024
YAW_RATE_IGNORE = 2048
THRUST_IGNORE = 64          # ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD)
BODY_FRAMES = (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD)
GLOBAL_SETPOINT_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                          M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
RELATIVE_ALT_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


@dataclass(frozen=True)
class Refused:
    """A malformed setpoint: refused and counted, never stored."""


REFUSED: Final = Refused()


def setpoint_ok(positions=(), velocities=(), angles=()) -> bool:
    """Every value finite, positions and speeds within the limits above."""
    return (all(math.isfinite(v) and abs(v) <= MAX_SETPOINT_OFFSET_M for v in positions)
            and all(math.isfinite(v) and abs(v) <= MAX_SETPOINT_SPEED_M_S for v in velocities)
            and all(math.isfinite(v) for v in angles))


def mask_kind(mask: int) -> str | None:
    """"position", "velocity" or "posvel" for a type mask this autopilot follows, else None
    (acceleration targets, and position or velocity given only in part, are not followed)."""
    if mask & ACC_IGNORE != ACC_IGNORE:
        return None
    pos = mask & POS_IGNORE == 0
    vel = mask & VEL_IGNORE == 0
    pos_ign = mask & POS_IGNORE == POS_IGNORE
    vel_ign = mask & VEL_IGNORE == VEL_IGNORE
    if pos and vel_ign:
        return "position"
    if vel and pos_ign:
        return "velocity"
    if pos and vel:
        return "posvel"
    return None


def _yaw_fields(msg: Message, relative_to: float | None = None) -> tuple[float | None, float | None]:
    yaw = None if msg.type_mask & YAW_IGNORE else msg.yaw
    if yaw is not None and relative_to is not None:
        yaw += relative_to
    rate = None if msg.type_mask & YAW_RATE_IGNORE else msg.yaw_rate
    return yaw, rate


def _angles(yaw: float | None, rate: float | None) -> tuple[float, ...]:
    return tuple(v for v in (yaw, rate) if v is not None)


def decode_local_ned(msg: Message, est: Estimate) -> PositionTarget | Refused | None:
    """SET_POSITION_TARGET_LOCAL_NED: offset and body frames are taken from the vehicle's estimated
    position and heading ``est`` (BODY_* frames rotate x/y by the heading)."""
    f = msg.coordinate_frame
    if f not in LOCAL_FRAMES:
        return None
    kind = mask_kind(msg.type_mask)
    if kind is None:
        return None
    cy, sy = math.cos(est.yaw_rad), math.sin(est.yaw_rad)

    def rot(x: float, y: float) -> tuple[float, float]:
        return (x * cy - y * sy, x * sy + y * cy) if f in BODY_FRAMES else (x, y)
    n, east, depth = msg.x, msg.y, msg.z
    if f != M.MAV_FRAME_LOCAL_NED:
        dn, de = rot(msg.x, msg.y)
        n, east, depth = est.north_m + dn, est.east_m + de, est.depth_m + msg.z
    vn, ve = rot(msg.vx, msg.vy) if f != M.MAV_FRAME_LOCAL_OFFSET_NED else (msg.vx, msg.vy)
    yaw, rate = _yaw_fields(msg, relative_to=est.yaw_rad if f == M.MAV_FRAME_BODY_OFFSET_NED else None)
    if not setpoint_ok(positions=(msg.x, msg.y, msg.z) if kind != "velocity" else (),
                       velocities=(msg.vx, msg.vy, msg.vz) if kind != "position" else (),
                       angles=_angles(yaw, rate)):
        return REFUSED
    vd = msg.vz
    if kind == "position":  # ignored fields may hold anything: never store them
        vn = ve = vd = 0.0
    elif kind == "velocity":
        n, east, depth = est.north_m, est.east_m, est.depth_m
    return PositionTarget(kind=kind, north_m=n, east_m=east, depth_m=depth, vn_m_s=vn, ve_m_s=ve, vd_m_s=vd,
                          yaw_rad=yaw, yaw_rate_rad_s=rate)


def decode_global_int(msg: Message, *, to_ned: Callable[[float, float, float], tuple[float, float, float]],
                      home_alt_m: float) -> PositionTarget | Refused | None:
    """SET_POSITION_TARGET_GLOBAL_INT for GUIDED: ``to_ned(lat, lon, alt)`` places the position;
    relative-altitude frames measure from ``home_alt_m`` (m up)."""
    if msg.coordinate_frame not in GLOBAL_SETPOINT_FRAMES:
        return None
    kind = mask_kind(msg.type_mask)
    if kind is None:
        return None
    yaw, rate = _yaw_fields(msg)
    if not setpoint_ok(positions=(msg.alt,) if kind != "velocity" else (),
                       velocities=(msg.vx, msg.vy, msg.vz) if kind != "position" else (),
                       angles=_angles(yaw, rate)) or (
            kind != "velocity" and not (-900_000_000 <= msg.lat_int <= 900_000_000
                                        and -1_800_000_000 <= msg.lon_int <= 1_800_000_000)):
        return REFUSED
    n = east = depth = 0.0
    if kind != "velocity":
        alt = msg.alt + home_alt_m if msg.coordinate_frame in RELATIVE_ALT_FRAMES else msg.alt
        n, east, _ = to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, 0.0)
        depth = -alt
    vel = (0.0, 0.0, 0.0) if kind == "position" else (msg.vx, msg.vy, msg.vz)  # ignored fields: never stored
    return PositionTarget(kind=kind, north_m=n, east_m=east, depth_m=depth, vn_m_s=vel[0], ve_m_s=vel[1],
                          vd_m_s=vel[2], yaw_rad=yaw, yaw_rate_rad_s=rate)


def decode_althold_depth(msg: Message) -> float | Refused | None:
    """SET_POSITION_TARGET_GLOBAL_INT in ALT_HOLD: only the altitude counts, as a depth target
    (m, positive down, the altitude taken as metres up whatever the frame); None when ignored."""
    if msg.coordinate_frame not in GLOBAL_SETPOINT_FRAMES or msg.type_mask & ALT_IGNORE:
        return None
    if not setpoint_ok(positions=(msg.alt,)):
        return REFUSED
    return -msg.alt


def euler_from_quaternion(q) -> tuple[float, float, float]:
    """(w, x, y, z) -> (roll, pitch, yaw) radians, ZYX."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def decode_attitude_target(msg: Message) -> AttitudeTarget | Refused:
    """SET_ATTITUDE_TARGET: the quaternion must be finite and not zero; thrust finite unless ignored."""
    thrust_ignored = bool(msg.type_mask & THRUST_IGNORE)
    q = [float(v) for v in msg.q]
    if not (setpoint_ok(angles=(*q, msg.thrust if not thrust_ignored else 0.0)) and sum(v * v for v in q) > 1e-6):
        return REFUSED
    roll, pitch, yaw = euler_from_quaternion(q)
    return AttitudeTarget(roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, thrust=None if thrust_ignored else msg.thrust)


def manual_control_channels(msg: Message, *, gain: float, thr_gain: float) -> dict[int, int]:
    """MANUAL_CONTROL -> RC channels 1..6 (index 0..5), as ArduSub's
    ``transform_manual_control_to_rc_override``: x forward, y lateral, z throttle (0..1000, 500
    neutral), r yaw; pitch and roll from the s/t extensions when enabled, else centred. ``gain`` is
    JS_GAIN_DEFAULT, ``thr_gain`` JS_THR_GAIN."""

    def axis(v: float) -> int:
        return int(clamp(1500 + v * 0.4 * gain, 1100, 1900))

    ext = getattr(msg, "enabled_extensions", 0) or 0
    return {0: axis(msg.s) if ext & 1 else 1500,   # pitch (extension s)
            1: axis(msg.t) if ext & 2 else 1500,   # roll (extension t)
            2: int(clamp(1500 + (msg.z - 500) * 0.8 * gain * thr_gain, 1100, 1900)),
            3: axis(msg.r), 4: axis(msg.x), 5: axis(msg.y)}


def rc_override_channels(msg: Message) -> dict[int, int]:
    """RC_CHANNELS_OVERRIDE -> the channels it sets. Channels 1-8: UINT16_MAX leaves the channel
    alone, 0 releases it (back to trim 1500); 9-16: 0 and UINT16_MAX leave it, UINT16_MAX-1 releases."""
    out: dict[int, int] = {}
    for i in range(16):
        v = getattr(msg, f"chan{i + 1}_raw", 65535)
        if i < 8:
            if v == 65535:
                continue
            out[i] = 1500 if v == 0 else v
        else:
            if v in (0, 65535):
                continue
            out[i] = 1500 if v == 65534 else v
    return out
