"""The mission commands: what each NAV_* / DO_* item does when it starts and when it is complete
(ArduSub's ``commands_logic.cpp``: ``start_command`` / ``verify_command``).

The sequencer (:class:`~sitl.autopilot.mission.MissionSequencer`) decides which item is active;
:class:`MissionCommands` starts it (a leg, a loiter, a delay, surfacing; a speed change, a new
home) and verifies it (reached within the radius, held long enough, surfaced). NAV items fly with
the AUTO mode's primitives (:class:`NavFlight`); DO items act on the vehicle (:class:`MissionVehicle`).

Items are MISSION_ITEM_INT-shaped (degE7, altitude metres up); local NED metres from the EKF
origin, depth positive down; times in seconds since boot.
"""

from __future__ import annotations

from typing import Protocol

from sitl.autopilot import mav_numbers as mav
from sitl.autopilot.context import ModeContext
from sitl.autopilot.mission import NAV_COMMANDS, MissionItem, MissionSequencer
from sitl.autopilot.navigation import NavTarget

RELATIVE_ALT_FRAMES = (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
LOITERS = (mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LOITER_TURNS)
# Item kinds (what verify checks): a leg or loiter to reach within a radius, a delay, surfacing.
WAYPOINT, LOITER_TIME, LOITER_UNLIM, DELAY, SURFACE, NONE = ("waypoint", "loiter_time", "loiter_unlim", "delay",
                                                             "surface", "none")


class NavFlight(Protocol):
    """The AUTO mode's waypoint primitives (:class:`~sitl.autopilot.modes.nav.NavMode`)."""

    last_nav: NavTarget | None

    def start_waypoint(self, north_m: float, east_m: float, depth_m: float, *, yaw_rad: float | None = None,
                       from_previous: bool = False, next_ne: tuple[float, float] | None = None) -> None: ...

    def hold_here(self) -> None: ...

    def loiter_at_end(self) -> None: ...


class MissionVehicle(Protocol):
    """What the DO items and the frames need of the vehicle (the :class:`Autopilot`)."""

    home_ned: tuple[float, float, float]

    @property
    def home_alt_m(self) -> float: ...

    def global_to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]: ...

    def change_speed(self, speed_m_s: float) -> bool: ...

    def set_home_from_item(self, item: MissionItem) -> None: ...


class MissionCommands:
    """Start and verify mission items for the AUTO mode (``flight``)."""

    def __init__(self, ctx: ModeContext, *, mission: MissionSequencer, vehicle: MissionVehicle,
                 flight: NavFlight) -> None:
        self.ctx = ctx
        self.mission = mission
        self.vehicle = vehicle
        self.flight = flight
        self.item_kind = NONE
        self.item_radius_m = 0.0
        self.item_hold_s = 0.0
        self.hold_until_s: float | None = None
        self.delay_until_s: float | None = None

    def reset(self) -> None:
        """AUTO entered: no item under way."""
        self.delay_until_s = None
        self.hold_until_s = None
        self.item_kind = NONE

    # -- frames -------------------------------------------------------------------------------
    def item_to_ned(self, item: MissionItem) -> tuple[float, float, float]:
        """A global mission item -> (north, east, depth). lat/lon 0 = current position, alt 0 =
        current depth; relative frames measure altitude from home."""
        e = self.ctx.est
        if item.x == 0 and item.y == 0:
            n, east = e.north_m, e.east_m
        else:
            n, east, _ = self.vehicle.global_to_ned(item.lat_deg, item.lon_deg, 0.0)
        if item.z == 0:
            depth = e.depth_m
        elif item.frame in RELATIVE_ALT_FRAMES:
            depth = -(item.z + self.vehicle.home_alt_m)
        else:
            depth = -item.z
        return n, east, depth

    def next_waypoint_ne(self, seq: int) -> tuple[float, float] | None:
        """(north, east) of the next NAV_WAYPOINT after ``seq`` if only DO items lie between."""
        for item in self.mission.items[seq + 1:]:
            if item.command == mav.MAV_CMD_NAV_WAYPOINT:
                n, e, _ = self.item_to_ned(item)
                return n, e
            if item.command in NAV_COMMANDS or item.command == mav.MAV_CMD_DO_JUMP:
                return None
        return None

    # -- the sequencer's callbacks -------------------------------------------------------------
    def start(self, item: MissionItem) -> None:
        """Begin ``item`` (start_command)."""
        ctx, flight, p = self.ctx, self.flight, self.ctx.params
        cmd = item.command
        self.hold_until_s = None
        self.delay_until_s = None
        if cmd == mav.MAV_CMD_NAV_WAYPOINT:
            n, e, depth = self.item_to_ned(item)
            self.item_kind = WAYPOINT
            self.item_radius_m = item.param2 if item.param2 > 0 else p["WPNAV_RADIUS"] / 100.0
            self.item_hold_s = item.param1
            nxt = self.next_waypoint_ne(item.seq) if item.param1 <= 0 else None
            flight.start_waypoint(n, e, depth, from_previous=True, next_ne=nxt)
        elif cmd in LOITERS:
            n, e, depth = self.item_to_ned(item)
            self.item_kind = LOITER_UNLIM if cmd == mav.MAV_CMD_NAV_LOITER_UNLIM else LOITER_TIME
            self.item_radius_m = p["WPNAV_RADIUS"] / 100.0
            self.item_hold_s = item.param1 if cmd == mav.MAV_CMD_NAV_LOITER_TIME else 0.0
            flight.start_waypoint(n, e, depth)
        elif cmd == mav.MAV_CMD_NAV_DELAY:
            self.item_kind = DELAY
            flight.hold_here()
            self.delay_until_s = ctx.now_s + max(item.param1, 0.0)
        elif cmd == mav.MAV_CMD_NAV_LAND:
            self.item_kind = SURFACE
            e = ctx.est
            flight.start_waypoint(e.north_m, e.east_m, 0.0)
        elif cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.item_kind = WAYPOINT
            self.item_radius_m = p["WPNAV_RADIUS"] / 100.0
            self.item_hold_s = 0.0
            hn, he, _ = self.vehicle.home_ned
            flight.start_waypoint(hn, he, ctx.est.depth_m)
        elif cmd == mav.MAV_CMD_DO_CHANGE_SPEED:
            self.vehicle.change_speed(item.param2)
        elif cmd == mav.MAV_CMD_DO_SET_HOME:
            self.vehicle.set_home_from_item(item)
        elif cmd in (mav.MAV_CMD_NAV_GUIDED_ENABLE, mav.MAV_CMD_DO_JUMP):
            pass
        else:
            ctx.text(mav.MAV_SEVERITY_INFO, f"Ignoring command {cmd}")

    def verify(self, item: MissionItem) -> bool:
        """Is ``item`` complete (verify_command)?"""
        ctx = self.ctx
        if self.item_kind in (WAYPOINT, LOITER_TIME, LOITER_UNLIM):
            t = self.flight.last_nav
            # Reached within the radius, or (a fast waypoint, as AC_WPNav) passed at the right depth:
            # the corner-speed feed-forward would otherwise hold the vehicle just beyond a small radius.
            passed = t is not None and t.passed_end and abs(t.depth_m - ctx.est.depth_m) <= self.item_radius_m
            if t is None or self.hold_until_s is None and t.distance_m > self.item_radius_m and not passed:
                return False
            if self.item_kind == LOITER_UNLIM:
                return False
            if self.hold_until_s is None:
                self.hold_until_s = ctx.now_s + self.item_hold_s
                if self.item_kind == WAYPOINT:
                    ctx.text(mav.MAV_SEVERITY_INFO, f"Reached command #{item.seq}")
            return ctx.now_s >= self.hold_until_s
        if self.item_kind == DELAY:
            return self.delay_until_s is not None and ctx.now_s >= self.delay_until_s
        if self.item_kind == SURFACE:
            return ctx.est.depth_m <= ctx.surface_depth_m + 0.05
        return True

    def finished(self) -> None:
        """The last item is complete (exit_mission): loiter."""
        self.flight.loiter_at_end()
