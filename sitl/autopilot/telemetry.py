"""Telemetry: one builder per MAVLink message, from the autopilot's state (pure: the time is passed).

:data:`BUILDERS` maps a message id to ``builder(ap, now_s) -> message | None`` (None: it cannot be
sent now, e.g. positions without a position estimate); the stream scheduler and
MAV_CMD_REQUEST_MESSAGE use it. :func:`event_message` turns a core event
(:mod:`sitl.autopilot.events`) into its message. Units as MAVLink defines them per field
(degE7, mm, cm/s, centidegrees); the autopilot's are metres, radians, seconds.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import ardupilotmega as M

from sitl.autopilot.events import Event, HomeChanged, MissionItemReached, OriginSet, StatusText
from sitl.autopilot.modes.base import AUTO

if TYPE_CHECKING:
    from sitl.autopilot.autopilot import Autopilot

Message = M.MAVLink_message
Builder = Callable[["Autopilot", float], "Message | None"]

FIRMWARE_VERSION = (4, 5, 4)
FIRMWARE_NAME = "ArduSub V4.5.4"
FIRMWARE_TYPE_OFFICIAL = 255
FLIGHT_SW_VERSION = (FIRMWARE_VERSION[0] << 24 | FIRMWARE_VERSION[1] << 16 | FIRMWARE_VERSION[2] << 8
                     | FIRMWARE_TYPE_OFFICIAL)
GIT_HASH = b"sitl0000"
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
SYS_STATUS_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                      | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                      | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_SENSOR_BATTERY
                      | M.MAV_SYS_STATUS_AHRS)
STATUSTEXT_MAX = 50  # characters; ArduPilot truncates longer texts


def _boot_ms(now_s: float) -> int:
    return int(now_s * 1000) & 0xFFFFFFFF


def battery_remaining(ap: "Autopilot") -> int:
    """Percent left by BATT_CAPACITY (mAh); -1 when the capacity is unknown."""
    cap = ap.params["BATT_CAPACITY"]
    if cap <= 0:
        return -1
    return int(max(0.0, min(100.0, 100.0 * (1.0 - ap.battery.consumed_mah / cap))))


# -- messages from values (events, replies) ------------------------------------------------------------
def statustext(severity: int, text: str) -> Message:
    return M.MAVLink_statustext_message(severity, text[:STATUSTEXT_MAX].encode("ascii", "replace"))


def home_position(lat_deg: float, lon_deg: float, alt_m: float, ned_m: tuple[float, float, float],
                  time_s: float) -> Message:
    n, e, d = ned_m
    return M.MAVLink_home_position_message(
        int(round(lat_deg * 1e7)), int(round(lon_deg * 1e7)), int(round(alt_m * 1000)),
        n, e, d, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(time_s * 1e6))


def gps_global_origin(lat_deg: float, lon_deg: float, alt_m: float, time_s: float) -> Message:
    return M.MAVLink_gps_global_origin_message(int(round(lat_deg * 1e7)), int(round(lon_deg * 1e7)),
                                               int(round(alt_m * 1000)), int(time_s * 1e6))


def autopilot_version() -> Message:
    uid2 = [0] * 18
    return M.MAVLink_autopilot_version_message(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, list(GIT_HASH),
                                               [0] * 8, [0] * 8, 0, 0, 0, uid2)


def event_message(ev: Event) -> Message:
    """The message that tells the ground station about a core event."""
    if isinstance(ev, StatusText):
        return statustext(ev.severity, ev.text)
    if isinstance(ev, HomeChanged):
        return home_position(ev.lat_deg, ev.lon_deg, ev.alt_m, ev.ned_m, ev.time_s)
    if isinstance(ev, OriginSet):
        return gps_global_origin(ev.lat_deg, ev.lon_deg, ev.alt_m, ev.time_s)
    if isinstance(ev, MissionItemReached):
        return M.MAVLink_mission_item_reached_message(ev.seq)
    raise TypeError(f"no message for the event {ev!r}")


# -- one builder per streamed message ------------------------------------------------------------------
def heartbeat(ap: "Autopilot", now_s: float = 0.0) -> Message:
    base = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
    if ap.mode.guided_flag:
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
    if ap.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if ap.failsafe.active:
        status = M.MAV_STATE_CRITICAL
    elif ap.armed:
        status = M.MAV_STATE_ACTIVE
    else:
        status = M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, ap.mode_number,
                                       status, 3)


def attitude(ap: "Autopilot", now_s: float) -> Message:
    e = ap.est
    return M.MAVLink_attitude_message(_boot_ms(now_s), e.roll_rad, e.pitch_rad, e.yaw_rad, e.p_rad_s, e.q_rad_s,
                                      e.r_rad_s)


def global_position_int(ap: "Autopilot", now_s: float) -> Message | None:
    if not ap.position_ok:
        return None
    e = ap.est
    lat, lon, alt = ap.ned_to_global(e.north_m, e.east_m, e.depth_m)
    home_alt = ap.home.alt_m if ap.home else 0.0
    hdg = int(round(math.degrees(e.yaw_rad) % 360.0 * 100)) % 36000
    return M.MAVLink_global_position_int_message(
        _boot_ms(now_s), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
        int(round((alt - home_alt) * 1000)), int(round(e.vn_m_s * 100)), int(round(e.ve_m_s * 100)),
        int(round(e.vd_m_s * 100)), hdg)


def local_position_ned(ap: "Autopilot", now_s: float) -> Message | None:
    if not ap.position_ok:
        return None
    e = ap.est
    return M.MAVLink_local_position_ned_message(_boot_ms(now_s), e.north_m, e.east_m, e.depth_m, e.vn_m_s, e.ve_m_s,
                                                e.vd_m_s)


def vfr_hud(ap: "Autopilot", now_s: float) -> Message:
    e = ap.est
    speed = math.hypot(e.vn_m_s, e.ve_m_s)
    throttle = int(round((ap.motor_cmd.throttle + 1.0) * 50.0)) if ap.armed else 0
    return M.MAVLink_vfr_hud_message(speed, speed, int(math.degrees(e.yaw_rad) % 360.0), throttle, -e.depth_m,
                                     -e.vd_m_s)


def sys_status(ap: "Autopilot", now_s: float) -> Message:
    b = ap.battery
    sensors = SYS_STATUS_SENSORS
    health = sensors
    if ap.failsafe.battery_low or ap.failsafe.battery_critical:
        health &= ~M.MAV_SYS_STATUS_SENSOR_BATTERY
    # ArduPilot's GCS::update_sensor_status_flags: the pre-arm bit is always present, enabled
    # while ARMING_CHECK != 0, healthy when armed or the checks pass (MAVSDK's is_armable,
    # QGC's "Ready To Fly" read it).
    enabled = sensors
    present = sensors | M.MAV_SYS_STATUS_PREARM_CHECK
    if int(ap.params["ARMING_CHECK"]):
        enabled |= M.MAV_SYS_STATUS_PREARM_CHECK
        if ap.armed or ap.prearm_failure() is None:
            health |= M.MAV_SYS_STATUS_PREARM_CHECK
    # The geofence bit as GCS_Common.cpp sets it: present and enabled only with a fence, but healthy
    # unless AC_Fence::sys_status_failed() (a breach of a present fence). We emulate no fence: not
    # present, not enabled, healthy (a cleared bit made MAVProxy report "fence breach" on connect).
    health |= M.MAV_SYS_STATUS_GEOFENCE
    return M.MAVLink_sys_status_message(present, enabled, health, 200, int(b.voltage_v * 1000),
                                        int(b.current_a * 100), battery_remaining(ap), 0, 0, 0, 0, 0, 0, 0, 0, 0)


def battery_status(ap: "Autopilot", now_s: float) -> Message:
    b = ap.battery
    volts = [min(int(b.voltage_v * 1000), 65534)] + [65535] * 9
    return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LION, 32767, volts,
                                            int(b.current_a * 100), int(b.consumed_mah), int(b.consumed_wh * 36),
                                            battery_remaining(ap), 0, 0, [0, 0, 0, 0], 0, 0)


def scaled_pressure(ap: "Autopilot", now_s: float) -> Message:
    return M.MAVLink_scaled_pressure_message(_boot_ms(now_s), 1013.25, 0.0, 2500, 0)


def scaled_pressure2(ap: "Autopilot", now_s: float) -> Message:
    e = ap.est
    return M.MAVLink_scaled_pressure2_message(_boot_ms(now_s), e.pressure_pa / 100.0, 0.0,
                                              int(round(e.temperature_c * 100)), 0)


def rc_channels(ap: "Autopilot", now_s: float) -> Message:
    return M.MAVLink_rc_channels_message(_boot_ms(now_s), 16, *ap.pilot.channels, 0, 0, 255)


def servo_output_raw(ap: "Autopilot", now_s: float) -> Message:
    pwm = [int(round(v)) for v in ap.pwm[:16]]
    pwm += [0] * (16 - len(pwm))
    return M.MAVLink_servo_output_raw_message(int(now_s * 1e6) & 0xFFFFFFFF, 0, *pwm)


def mission_current(ap: "Autopilot", now_s: float = 0.0) -> Message:
    mission = ap.mission
    total = max(mission.count - 1, 0)
    if total == 0:
        state = M.MISSION_STATE_NO_MISSION
    elif mission.complete:
        state = M.MISSION_STATE_COMPLETE
    elif mission.running:
        state = M.MISSION_STATE_ACTIVE
    else:
        state = M.MISSION_STATE_NOT_STARTED
    return M.MAVLink_mission_current_message(mission.current_seq, total, state, 1 if ap.mode_number == AUTO else 0)


def nav_controller_output(ap: "Autopilot", now_s: float) -> Message:
    e = ap.est
    report = ap.mode.nav_report()
    if report is None:
        return M.MAVLink_nav_controller_output_message(0.0, 0.0, int(math.degrees(e.yaw_rad)),
                                                       int(math.degrees(e.yaw_rad)), 0, 0.0, 0.0, 0.0)
    # As ArduSub: nav_bearing is the attitude controller's heading target, target_bearing
    # the bearing to the destination (undefined, and jumping, right above it).
    t = report.target
    yaw_t = report.yaw_target_rad if report.yaw_target_rad is not None else e.yaw_rad
    nav_brg = int(round(math.degrees(yaw_t)))
    brg = int(round(math.degrees(t.bearing_rad))) % 360
    return M.MAVLink_nav_controller_output_message(0.0, 0.0, nav_brg, brg, int(min(t.distance_m, 65535)),
                                                   -(t.depth_m - e.depth_m), 0.0, 0.0)


def system_time(ap: "Autopilot", now_s: float, *, unix_time_at_boot_s: float = 0.0) -> Message:
    return M.MAVLink_system_time_message(int((unix_time_at_boot_s + now_s) * 1e6), _boot_ms(now_s))


def home_position_now(ap: "Autopilot", now_s: float) -> Message | None:
    """HOME_POSITION as of the autopilot's last step (its time, as ArduPilot stamps it)."""
    h = ap.home
    return home_position(h.lat_deg, h.lon_deg, h.alt_m, ap.home_ned, ap.now_s) if h is not None else None


def gps_global_origin_now(ap: "Autopilot", now_s: float) -> Message | None:
    o = ap.origin
    return gps_global_origin(o.lat_deg, o.lon_deg, o.alt_m, ap.now_s) if o is not None else None


BUILDERS: dict[int, Builder] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    M.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE: scaled_pressure,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE2: scaled_pressure2,
    M.MAVLINK_MSG_ID_RC_CHANNELS: rc_channels,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: nav_controller_output,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position_now,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin_now,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda ap, now_s: autopilot_version(),
}
