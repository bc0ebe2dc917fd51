"""The emulator's mission commands (sitl.autopilot.mission_commands, as ArduSub's commands_logic.cpp):
what a NAV item does when it starts and when it counts as complete, and what DO items do. The
core Autopilot is flown on estimates set by the test (no physics, no MAVLink)."""

from __future__ import annotations

import pytest

from sitl.autopilot import mav_numbers as mav
from sitl.autopilot import modes
from sitl.autopilot.autopilot import Autopilot, BatteryReading, Estimate
from sitl.autopilot.events import MissionItemReached, StatusText
from sitl.autopilot.mission import MissionItem
from sitl.autopilot.motors import make_mixer
from sitl.autopilot.params import Params
from sitl.geodesy import GeoOrigin, ned_to_geodetic

HOME = GeoOrigin(lat_deg=33.810313, lon_deg=-118.393867)


def item(command, *, north=0.0, east=0.0, alt=-2.0, frame=mav.MAV_FRAME_GLOBAL_INT, **params) -> MissionItem:
    lat, lon, _ = ned_to_geodetic(north, east, 0.0, HOME)
    x, y = (int(round(lat * 1e7)), int(round(lon * 1e7))) if (north or east) else (0, 0)
    return MissionItem(seq=0, frame=frame, command=command, x=x, y=y, z=alt, **params)


class Flight:
    """An armed Autopilot in AUTO on ``items``, stepped at 100 Hz at positions the test chooses."""

    def __init__(self, *items: MissionItem) -> None:
        self.ap = Autopilot(Params(), mix=make_mixer("vectored_6dof"), home=HOME)
        self.t = 0.0
        self.step()
        self.ap.mission.replace_items([self.ap.home_item(), *items])
        assert self.ap.arm(force=True) and self.ap.set_mode(modes.AUTO)

    def step(self, seconds: float = 0.01, **est) -> list:
        for _ in range(max(1, round(seconds / 0.01))):
            self.t += 0.01
            self.ap.update(self.t, 0.01, Estimate(time_s=self.t, **est), BatteryReading())
        return self.ap.drain()


def texts(events) -> list[str]:
    return [e.text for e in events if isinstance(e, StatusText)]


def test_a_waypoint_is_complete_within_its_radius_and_says_so():
    f = Flight(item(mav.MAV_CMD_NAV_WAYPOINT, north=10.0, alt=-2.0, param2=0.5))
    assert f.ap.commands.item_to_ned(f.ap.mission.items[1]) == pytest.approx((10.0, 0.0, 2.0), abs=0.02)
    assert f.ap.mode.nav_active and f.ap.commands.item_radius_m == 0.5
    events = f.step(north_m=9.0, depth_m=2.0)           # 1 m away: not yet
    assert f.ap.mission.current_seq == 1 and not any(isinstance(e, MissionItemReached) for e in events)
    events = f.step(0.02, north_m=9.8, depth_m=2.0)     # within 0.5 m (verified on the step after)
    assert MissionItemReached(1) in events and "Reached command #1" in texts(events)
    assert "Mission complete, loitering" in texts(events) and f.ap.mission.complete


def test_a_waypoint_without_a_radius_uses_wpnav_radius():
    f = Flight(item(mav.MAV_CMD_NAV_WAYPOINT, north=10.0))
    assert f.ap.commands.item_radius_m == Params()["WPNAV_RADIUS"] / 100.0


def test_a_waypoint_hold_time_delays_completion():
    f = Flight(item(mav.MAV_CMD_NAV_WAYPOINT, north=1.0, param1=2.0), item(mav.MAV_CMD_NAV_WAYPOINT, north=30.0))
    f.step(north_m=1.0, depth_m=2.0)
    f.step(1.5, north_m=1.0, depth_m=2.0)
    assert f.ap.mission.current_seq == 1                # held 1.5 s of 2 s
    f.step(0.6, north_m=1.0, depth_m=2.0)
    assert f.ap.mission.current_seq == 2


def test_a_delay_holds_position_for_its_seconds():
    f = Flight(item(mav.MAV_CMD_NAV_DELAY, param1=1.0), item(mav.MAV_CMD_NAV_WAYPOINT, north=30.0))
    assert f.ap.commands.item_kind == "delay" and not f.ap.mode.nav_active
    f.step(0.9)
    assert f.ap.mission.current_seq == 1
    f.step(0.2)
    assert f.ap.mission.current_seq == 2


def test_surfacing_is_complete_at_the_surface_depth():
    f = Flight(item(mav.MAV_CMD_NAV_LAND))
    f.step(depth_m=1.0)
    assert not f.ap.mission.complete
    f.step(depth_m=Params()["SURFACE_DEPTH"] / -100.0)
    assert f.ap.mission.complete


def test_do_change_speed_sets_the_waypoint_speed_at_once():
    f = Flight(item(mav.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=0.7), item(mav.MAV_CMD_NAV_WAYPOINT, north=30.0))
    assert f.ap.wp_speed_cm_s == pytest.approx(70.0) and f.ap.mission.current_seq == 2
    assert f.ap.ctx.nav.speed_m_s == pytest.approx(0.7)


def test_do_set_home_here_moves_home_to_the_vehicle():
    f = Flight(item(mav.MAV_CMD_NAV_DELAY, param1=0.05), item(mav.MAV_CMD_DO_SET_HOME, param1=1),
               item(mav.MAV_CMD_NAV_DELAY, param1=5))
    f.step(0.2, north_m=4.0, east_m=3.0)
    assert f.ap.home_ned == pytest.approx((4.0, 3.0, 0.0), abs=1e-6)


def test_a_command_the_emulator_does_not_fly_is_skipped_with_a_text():
    f = Flight(item(mav.MAV_CMD_NAV_DELAY, param1=0.05), item(112, param1=1.0))  # CONDITION_DELAY
    events = f.step(0.2)
    assert "Ignoring command 112" in texts(events) and f.ap.mission.complete


def test_zero_position_and_altitude_mean_here_and_relative_altitude_counts_from_home():
    f = Flight(item(mav.MAV_CMD_NAV_DELAY, param1=5))
    f.step(north_m=2.0, east_m=-1.0, depth_m=4.0)
    to_ned = f.ap.commands.item_to_ned
    assert to_ned(item(mav.MAV_CMD_NAV_WAYPOINT, alt=0.0)) == (2.0, -1.0, 4.0)
    f.ap.set_home(HOME.lat_deg, HOME.lon_deg, -1.0)
    rel = item(mav.MAV_CMD_NAV_WAYPOINT, north=5.0, alt=-2.0, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    assert to_ned(rel)[2] == pytest.approx(3.0)
