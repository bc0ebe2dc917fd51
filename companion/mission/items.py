"""Waypoint plan -> MAVLink mission items (pure; no I/O).

The list follows ArduPilot's conventions:

* seq 0 is the **home placeholder** (ArduPilot keeps its own home there and discards what is
  uploaded at seq 0; MISSION_COUNT includes it): NAV_WAYPOINT at the start, frame GLOBAL, alt 0.
* seq 1 is DO_CHANGE_SPEED in MAV_FRAME_MISSION (ground speed = the mission's cruise speed, m/s;
  throttle -1 = unchanged).
* then one NAV_WAYPOINT per waypoint in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (6), x/y = lat/lon in
  degE7, z = altitude in metres up from home at the surface, i.e. ``-depth_m``; param1 hold 0 s,
  param2 acceptance radius (m), param3 pass-through 0, param4 yaw NaN (keep the vehicle's
  heading logic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Iterable

from companion.errors import MissionFileError
from companion.mavlink.link import mavlink

FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL  # 0
FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT  # 6
FRAME_MISSION = mavlink.MAV_FRAME_MISSION  # 2: no position (DO commands), as QGC writes them
NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT  # 16
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED  # 178
SPEED_TYPE_GROUND = 1

#: NAV commands carry a position in x/y/z; others use x/y/z as plain parameters 5-7.
_NAV_COMMANDS = frozenset(range(16, 96))


@dataclass(frozen=True, kw_only=True)
class MissionItem:
    """The fields of one MISSION_ITEM_INT (x/y in degE7 for global frames, z in metres)."""

    seq: int
    command: int
    frame: int = FRAME_GLOBAL_RELATIVE_ALT_INT
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION

    @property
    def is_nav(self) -> bool:
        return self.command in _NAV_COMMANDS

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7

    def to_message(self, target_system: int, target_component: int) -> Any:
        """MISSION_ITEM_INT addressed to the autopilot."""
        return mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x, self.y,
            self.z, self.mission_type)

    @classmethod
    def from_message(cls, msg: Any) -> "MissionItem":
        """From MISSION_ITEM_INT, or legacy MISSION_ITEM (float degrees -> degE7)."""
        if msg.get_type() == "MISSION_ITEM":
            x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
        else:
            x, y = int(msg.x), int(msg.y)
        return cls(seq=int(msg.seq), command=int(msg.command), frame=int(msg.frame), current=int(msg.current),
                   autocontinue=int(msg.autocontinue), param1=float(msg.param1), param2=float(msg.param2),
                   param3=float(msg.param3), param4=float(msg.param4), x=x, y=y, z=float(msg.z),
                   mission_type=int(getattr(msg, "mission_type", 0) or 0))

    def with_seq(self, seq: int) -> "MissionItem":
        return replace(self, seq=seq)


def _close(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol


def item_mismatch(sent: MissionItem, got: MissionItem, *, tol: float = 1e-3, xy_tol: int = 1) -> str | None:
    """Why a read-back item differs from the one sent (None when equal within tolerance).

    Floats are float32 on the wire, so params and z compare within ``tol``; lat/lon within
    ``xy_tol`` degE7 (1e-7 deg, ~1 cm). Frame and position are compared for NAV items only: for
    DO commands ArduPilot reports its own frame and unused fields.
    """
    if sent.command != got.command:
        return f"item {sent.seq}: command {got.command} read back, {sent.command} sent"
    names = ["param1", "param2"]
    if sent.is_nav:
        if sent.frame != got.frame:
            return f"item {sent.seq}: frame {got.frame} read back, {sent.frame} sent"
        if abs(sent.x - got.x) > xy_tol or abs(sent.y - got.y) > xy_tol:
            return (f"item {sent.seq}: position {got.lat_deg:.7f},{got.lon_deg:.7f} read back, "
                    f"{sent.lat_deg:.7f},{sent.lon_deg:.7f} sent")
        names.append("z")
    for name in names:
        a, b = getattr(sent, name), getattr(got, name)
        if not _close(a, b, tol):
            return f"item {sent.seq}: {name} {b!r} read back, {a!r} sent"
    return None


def mission_items(waypoints: Iterable[Any], *, cruise_speed_m_s: float, acceptance_radius_m: float,
                  home: tuple[float, float] | None = None) -> list[MissionItem]:
    """Waypoints (objects with ``lat``, ``lon``, ``depth_m``) -> mission items from seq 0.

    Args:
        waypoints: e.g. ``WaypointPlan.waypoints``; lat/lon in degrees, depth in metres (down).
        cruise_speed_m_s: horizontal speed for DO_CHANGE_SPEED, m/s.
        acceptance_radius_m: NAV_WAYPOINT param2, metres.
        home: (lat, lon) for the seq-0 placeholder; defaults to the first waypoint.
    """
    wps = list(waypoints)
    if not wps:
        raise MissionFileError("cannot build a mission from zero waypoints")
    if not (cruise_speed_m_s > 0 and math.isfinite(cruise_speed_m_s)):
        raise MissionFileError(f"cruise speed must be a positive number of m/s, got {cruise_speed_m_s}")
    if not (acceptance_radius_m > 0 and math.isfinite(acceptance_radius_m)):
        raise MissionFileError(f"acceptance radius must be a positive number of metres, got {acceptance_radius_m}")
    for i, w in enumerate(wps):
        if w.lat is None or w.lon is None:
            raise MissionFileError(f"waypoint {i} has no latitude/longitude: the map needs an [origin]")
        if not (math.isfinite(w.depth_m) and w.depth_m >= 0):
            raise MissionFileError(f"waypoint {i}: depth must be a non-negative number of metres, got {w.depth_m}")
    hlat, hlon = home if home is not None else (wps[0].lat, wps[0].lon)
    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=FRAME_GLOBAL, x=_deg_e7(hlat), y=_deg_e7(hlon), z=0.0),
             MissionItem(seq=1, command=DO_CHANGE_SPEED, frame=FRAME_MISSION,
                         param1=SPEED_TYPE_GROUND, param2=float(cruise_speed_m_s), param3=-1.0)]
    for w in wps:
        items.append(MissionItem(seq=len(items), command=NAV_WAYPOINT, frame=FRAME_GLOBAL_RELATIVE_ALT_INT,
                                 param1=0.0, param2=float(acceptance_radius_m), param3=0.0, param4=math.nan,
                                 x=_deg_e7(w.lat), y=_deg_e7(w.lon), z=-float(w.depth_m) + 0.0))
    return items


def items_for_mission(plan: Any, mission: Any) -> list[MissionItem]:
    """``WaypointPlan`` + ``MissionSpec`` -> mission items (cruise speed, acceptance radius)."""
    return mission_items(plan.waypoints, cruise_speed_m_s=mission.cruise_speed_m_s,
                         acceptance_radius_m=mission.acceptance_radius_m)


def _deg_e7(deg: float) -> int:
    return int(round(float(deg) * 1e7))
