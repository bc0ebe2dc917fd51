"""What the companion knows about the vehicle, updated from decoded autopilot telemetry (pure).

:meth:`VehicleState.update` takes one decoded message from the autopilot and the companion's
clock (s) and returns what changed that an executor may care about (``"mode"``, ``"armed"``,
``"attitude"``, ``"position"``). Frames and units:

* attitude (ATTITUDE): roll, pitch, yaw in radians (yaw from north, clockwise: NED), body rates in
  rad/s;
* depth (GLOBAL_POSITION_INT): metres positive down (``-relative_alt``), depth rate m/s positive
  down (``vz``);
* position: ``north_m``/``east_m`` in the mission's map frame (from lat/lon, when a mission origin
  is given), ``local_*`` in the autopilot's LOCAL_POSITION_NED frame (EKF origin); velocities
  NED m/s (LOCAL_POSITION_NED vx, vy, vz);
* ``*_boot_ms``: the autopilot's ``time_boot_ms`` of the newest sample (vehicle time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from companion.mavlink.heartbeat import is_autopilot_heartbeat
from companion.mavlink.link import mavlink
from companion.planning.geo import geodetic_to_ned

#: ArduSub custom_mode numbers (ArduSub/mode.h).
MODES = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "CIRCLE": 7, "SURFACE": 9,
         "POSHOLD": 16, "MANUAL": 19}
MODE_NAMES = {v: k for k, v in MODES.items()}
# What update() returns, built once (it runs for every telemetry message).
NOTHING, ATTITUDE, POSITION, LOCAL = frozenset(), frozenset({"attitude"}), frozenset({"position"}), frozenset({"local"})
TIMED = frozenset({"ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"})


def mode_name(mode: int | None) -> str:
    return "unknown" if mode is None else MODE_NAMES.get(mode, str(mode))


@dataclass
class VehicleState:
    """The vehicle as its telemetry says (None: not heard yet)."""

    sysid: int | None = None
    compid: int = 1
    custom_mode: int | None = None
    armed: bool = False
    time_boot_ms: int = 0
    # Attitude (ATTITUDE).
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    roll_rate_rad_s: float = 0.0
    pitch_rate_rad_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    attitude_boot_ms: int | None = None
    # Depth and global position (GLOBAL_POSITION_INT).
    lat_deg: float | None = None
    lon_deg: float | None = None
    depth_m: float | None = None
    depth_rate_m_s: float = 0.0
    north_m: float | None = None  # mission frame
    east_m: float | None = None
    global_boot_ms: int = 0
    position_seen_s: float | None = None  # companion clock
    # Local position and velocity (LOCAL_POSITION_NED).
    local_north_m: float | None = None
    local_east_m: float | None = None
    local_down_m: float | None = None
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    local_boot_ms: int = 0
    origin: tuple[float, float, float] | None = None  # EKF origin lat, lon (deg), alt (m)
    mission_current: int | None = None
    mission_state: int | None = None
    mission_seen_s: float | None = None  # companion clock of the newest MISSION_CURRENT
    reached: set[int] = field(default_factory=set)
    statustexts: list[tuple[float, str, int]] = field(default_factory=list)
    # Companion clock (s) of the newest autopilot HEARTBEAT, and of the last one that still showed
    # the mode and arming from before their newest change (None: no change seen yet).
    heartbeat_s: float | None = None
    before_change_s: float | None = None

    @property
    def local_ned(self) -> tuple[float, float, float] | None:
        if self.local_north_m is None:
            return None
        return self.local_north_m, self.local_east_m, self.local_down_m

    @property
    def speed_m_s(self) -> float:
        """Horizontal speed over ground, m/s."""
        return math.hypot(self.vn_m_s, self.ve_m_s)

    def update(self, msg, now: float, *, mission_origin=None) -> frozenset[str]:
        """Take one decoded autopilot message (already from our vehicle); returns what changed."""
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            if not is_autopilot_heartbeat(msg):
                return NOTHING
            changed = set()
            mode = int(msg.custom_mode)
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if mode != self.custom_mode:
                changed.add("mode")
            if armed != self.armed:
                changed.add("armed")
            if changed:
                self.before_change_s = self.heartbeat_s
            self.custom_mode, self.armed, self.heartbeat_s = mode, armed, now
            return frozenset(changed)
        if mtype in TIMED:
            boot_ms = getattr(msg, "time_boot_ms", None)
            if boot_ms is not None:
                self.time_boot_ms = max(self.time_boot_ms, int(boot_ms))
        if mtype == "ATTITUDE":
            self.roll_rad, self.pitch_rad, self.yaw_rad = float(msg.roll), float(msg.pitch), float(msg.yaw)
            self.roll_rate_rad_s = float(msg.rollspeed)
            self.pitch_rate_rad_s = float(msg.pitchspeed)
            self.yaw_rate_rad_s = float(msg.yawspeed)
            self.attitude_boot_ms = int(msg.time_boot_ms)
            return ATTITUDE
        if mtype == "GLOBAL_POSITION_INT":
            self.global_boot_ms = int(msg.time_boot_ms)
            self.lat_deg, self.lon_deg = msg.lat / 1e7, msg.lon / 1e7
            self.depth_m = -msg.relative_alt / 1000.0
            self.depth_rate_m_s = msg.vz / 100.0  # cm/s, positive down
            self.position_seen_s = now
            if mission_origin is not None:
                self.north_m, self.east_m, _ = geodetic_to_ned(self.lat_deg, self.lon_deg, 0.0, mission_origin)
            return POSITION
        if mtype == "LOCAL_POSITION_NED":
            self.local_north_m, self.local_east_m, self.local_down_m = float(msg.x), float(msg.y), float(msg.z)
            self.vn_m_s, self.ve_m_s, self.vd_m_s = float(msg.vx), float(msg.vy), float(msg.vz)
            self.local_boot_ms = int(msg.time_boot_ms)
            return LOCAL
        if mtype == "MISSION_CURRENT":
            self.mission_current = int(msg.seq)
            self.mission_state = getattr(msg, "mission_state", None)
            self.mission_seen_s = now
        elif mtype == "MISSION_ITEM_REACHED":
            self.reached.add(int(msg.seq))
        elif mtype == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            self.statustexts = [*self.statustexts[-20:], (now, text.rstrip("\x00"), int(msg.severity))]
        elif mtype == "GPS_GLOBAL_ORIGIN":
            self.origin = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        return NOTHING

    def recent_text(self, since: float, *prefixes: str) -> str:
        """The newest STATUSTEXT received at or after ``since`` (companion clock) with a prefix."""
        texts = [t for ts, t, _ in self.statustexts if ts >= since and (not prefixes or t.startswith(prefixes))]
        return texts[-1] if texts else ""

    def recent_alert(self, since: float) -> str:
        """The newest STATUSTEXT of severity WARNING or worse (a failsafe's, a refusal's) received
        at or after ``since`` (companion clock); "" if none."""
        texts = [t for ts, t, sev in self.statustexts if ts >= since and sev <= mavlink.MAV_SEVERITY_WARNING]
        return texts[-1] if texts else ""
