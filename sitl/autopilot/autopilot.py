"""The Autopilot core: arming, modes, pilot input, GUIDED setpoints, home and EKF origin, failsafes.

Pure and time-injected: the caller passes the time (s since boot) and the sensor estimate, the
autopilot returns the motor PWM. What the ground station should hear (texts, a new home or
origin, reached items) is queued as plain events (:mod:`sitl.autopilot.events`) that the MAVLink
interface drains and turns into messages; the core builds no MAVLink. Depth is metres positive
down; MAVLink altitudes are ``-depth`` (up positive), as ArduSub reports them. Local NED is metres
from the EKF origin.

The flight modes see only a :class:`~sitl.autopilot.context.ModeContext`; the mission commands
(NAV/DO start and verify) are :mod:`sitl.autopilot.mission_commands`.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

from sitl.autopilot import mav_numbers as mav
from sitl.autopilot import modes as m
from sitl.autopilot.context import ModeContext
from sitl.autopilot.controllers import NEUTRAL, MotorCommand
from sitl.autopilot.events import Event, EventSink, HomeChanged, MissionItemReached, OriginSet
from sitl.autopilot.failsafe import ALT_HOLD, DISARM, NEUTRAL_STICKS, SURFACE, Failsafes
from sitl.autopilot.mission import MissionItem, MissionSequencer
from sitl.autopilot.params import Params
from sitl.autopilot.state import AttitudeTarget, BatteryReading, Estimate, GuidedTarget, PilotInput, PositionTarget
from sitl.geodesy import GeoOrigin, geodetic_to_ned, ned_to_geodetic

__all__ = ["Autopilot", "BatteryReading", "Estimate", "GuidedTarget", "PilotInput", "RC_OVERRIDE_TIMEOUT_S"]

RC_OVERRIDE_TIMEOUT_S = 3.0  # RC_OVERRIDE_TIME default
#: AC_WPNav ignores a waypoint speed below this (WPNAV_WP_SPEED_MIN, cm/s).
WPNAV_WP_SPEED_MIN_CM_S = 20.0


class Autopilot:
    """ArduSub-like vehicle logic. ``mix(roll, pitch, yaw, throttle, forward, lateral) -> pwm`` is the
    motor mixer; ``home`` the boot position (lat, lon degrees, altitude metres up, 0 = surface)."""

    def __init__(self, params: Params, *, mix: Callable[..., Sequence[float]], home: GeoOrigin,
                 position_available: bool = True, origin_at_boot: bool = True, sysid: int = 1) -> None:
        self.params = params
        self.mix = mix
        self.sysid = sysid
        self.position_available = position_available
        self.events = EventSink()
        self.pilot = PilotInput()
        self.guided = GuidedTarget()
        self.ctx = ModeContext(params, est=Estimate(position_ok=position_available), pilot=self.pilot,
                               guided=self.guided, events=self.events)
        self.battery = BatteryReading()
        self.failsafe = Failsafes(params)
        self.armed = False
        self.arm_time_s: float | None = None
        self.gcs_last_s: float | None = None
        self.pilot_seen_since_arm = False
        self.motor_cmd: MotorCommand = NEUTRAL
        self._neutral_pwm: list[float] = [float(v) for v in mix(0, 0, 0, 0, 0, 0)]
        self.pwm: list[float] = self._neutral_pwm
        # EKF origin: with a position system it is set to home at boot; without one it stays unset
        # until a SET_GPS_GLOBAL_ORIGIN (accepted once per boot).
        self.origin: GeoOrigin | None = home if (position_available and origin_at_boot) else None
        self._boot_home = home
        self.home: GeoOrigin | None = home if position_available else None
        self.home_ned = (0.0, 0.0, 0.0)
        # The sequencer calls back into the vehicle, as AP_Mission calls Sub::start_command etc.
        self.mission = MissionSequencer(start=self._start_command, verify=self._verify_command,
                                        reached=self._item_reached, finished=self._exit_mission)
        self.mission.set_home(self.home_item())
        self._modes: dict[int, m.Mode] = {
            num: cls(self.ctx) for num, cls in m.MODE_CLASSES.items() if cls is not m.AutoMode}
        auto = m.AutoMode(self.ctx, mission=self.mission, vehicle=self)
        self._modes[m.AUTO] = auto
        self.commands = auto.commands
        self.mode: m.Mode = self._modes[m.MANUAL]
        params.subscribe(self._param_changed)

    # -- what the modes share (kept in the context) --------------------------------------------
    @property
    def now_s(self) -> float:
        """The time of the current step or message (s since boot)."""
        return self.ctx.now_s

    @now_s.setter
    def now_s(self, value: float) -> None:
        self.ctx.now_s = value

    @property
    def est(self) -> Estimate:
        return self.ctx.est

    @est.setter
    def est(self, value: Estimate) -> None:
        self.ctx.est = value

    @property
    def wp_speed_cm_s(self) -> float:
        return self.ctx.wp_speed_cm_s

    @wp_speed_cm_s.setter
    def wp_speed_cm_s(self, value: float) -> None:
        self.ctx.wp_speed_cm_s = value

    # -- helpers --------------------------------------------------------------------------------
    @property
    def mode_number(self) -> int:
        return self.mode.number

    @property
    def surface_depth_m(self) -> float:
        """SURFACE_DEPTH (cm, negative) as a positive depth in metres."""
        return self.ctx.surface_depth_m

    @property
    def position_ok(self) -> bool:
        return self.position_available and self.origin is not None and self.est.position_ok

    def clamp_depth(self, depth_m: float) -> float:
        """Depth targets are kept below the surface depth (ArduSub will not aim above it)."""
        return self.ctx.clamp_depth(depth_m)

    def text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (ArduPilot truncates it to 50 characters on the link)."""
        self.events.text(severity, text)

    def drain(self) -> list[Event]:
        """The events queued since the last call (the interface turns them into messages)."""
        return self.events.drain()

    def _param_changed(self, name: str, value: float) -> None:
        ctx = self.ctx
        if name.startswith("ATC_"):
            ctx.att.rebuild()
        elif name.startswith("PSC_VELXY"):
            ctx.xy.rebuild()
        elif name == "WPNAV_SPEED":
            ctx.wp_speed_cm_s = value

    # -- frames ---------------------------------------------------------------------------------
    def ned_to_global(self, north_m: float, east_m: float, depth_m: float) -> tuple[float, float, float]:
        """Local NED (from the EKF origin) -> (lat_deg, lon_deg, alt_m up)."""
        origin = self.origin or self._boot_home
        lat, lon, alt = ned_to_geodetic(north_m, east_m, depth_m, origin)
        return lat, lon, alt

    def global_to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(lat, lon, alt up) -> (north, east, depth) from the EKF origin."""
        origin = self.origin or self._boot_home
        n, e, d = geodetic_to_ned(lat_deg, lon_deg, alt_m, origin)
        return n, e, d

    @property
    def home_alt_m(self) -> float:
        """Home's altitude (m up; 0 without a home): relative-altitude frames measure from it."""
        return self.home.alt_m if self.home else 0.0

    def home_item(self) -> MissionItem:
        h = self.home or self._boot_home
        return MissionItem(seq=0, frame=mav.MAV_FRAME_GLOBAL, command=mav.MAV_CMD_NAV_WAYPOINT,
                           x=int(round(h.lat_deg * 1e7)), y=int(round(h.lon_deg * 1e7)), z=h.alt_m)

    def set_home(self, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        if not (-90 <= lat_deg <= 90 and -180 <= lon_deg <= 180) or not math.isfinite(alt_m):
            return False
        self.home = GeoOrigin(lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m)
        self.home_ned = self.global_to_ned(lat_deg, lon_deg, alt_m) if self.origin else (0.0, 0.0, 0.0)
        self.mission.set_home(self.home_item())
        h = self.home
        self.events.emit(HomeChanged(lat_deg=h.lat_deg, lon_deg=h.lon_deg, alt_m=h.alt_m, ned_m=self.home_ned,
                                     time_s=self.now_s))
        return True

    def set_home_here(self) -> bool:
        if not self.position_ok:
            return False
        lat, lon, alt = self.ned_to_global(self.est.north_m, self.est.east_m, self.est.depth_m)
        return self.set_home(lat, lon, alt)

    def set_home_from_item(self, item: MissionItem) -> None:
        if item.param1 == 1 or (item.x == 0 and item.y == 0):
            self.set_home_here()
        else:
            self.set_home(item.lat_deg, item.lon_deg, item.z)

    def set_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        """SET_GPS_GLOBAL_ORIGIN: accepted once per boot, then reported as GPS_GLOBAL_ORIGIN."""
        if self.origin is not None:
            return False
        try:
            self.origin = GeoOrigin(lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m)
        except ValueError:
            return False
        o = self.origin
        self.events.emit(OriginSet(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m, time_s=self.now_s))
        return True

    # -- arming and modes -----------------------------------------------------------------------
    def prearm_failure(self) -> str | None:
        """The first failing arming check (ArduSub wording), or None."""
        p = self.params
        if not int(p["ARMING_CHECK"]):
            return None
        if p["BATT_ARM_VOLT"] > 0 and self.battery.voltage_v < p["BATT_ARM_VOLT"]:
            return "PreArm: Battery 1 below minimum arming voltage"
        if self.failsafe.battery_low or self.failsafe.battery_critical:
            return "PreArm: Battery failsafe"
        if p["MOT_PWM_MIN"] >= p["MOT_PWM_MAX"]:
            return "PreArm: Check MOT_PWM_MIN and MOT_PWM_MAX"
        if self.mode.requires_position and not self.position_ok:
            return f"PreArm: {self.mode.name} requires position"
        return None

    def arm(self, *, force: bool = False) -> bool:
        if self.armed:
            return True
        if not force:
            reason = self.prearm_failure()
            if reason is not None:
                self.text(mav.MAV_SEVERITY_CRITICAL, reason)
                return False
        self.armed = True
        self.arm_time_s = self.now_s
        self.pilot_seen_since_arm = False
        self.mode.on_arm()
        self.text(mav.MAV_SEVERITY_INFO, "Arming motors")
        return True

    def disarm(self) -> bool:
        if not self.armed:
            return True
        self.armed = False
        self.text(mav.MAV_SEVERITY_INFO, "Disarming motors")
        return True

    def set_mode(self, number: int) -> bool:
        """Switch mode; False (with a STATUSTEXT where ArduSub sends one) when refused."""
        new = self._modes.get(int(number))
        if new is None:
            return False
        if new is self.mode:
            return True
        if new.requires_position and not self.position_ok:
            self.text(mav.MAV_SEVERITY_WARNING, f"Mode change failed: {new.name} requires position")
            return False
        if not new.enter():
            return False
        self.mode.exit()
        self.mode = new
        return True

    def change_speed(self, speed_m_s: float) -> bool:
        """DO_CHANGE_SPEED: horizontal waypoint speed (m/s); -1/-2/0 leave/reset as MAVLink says.

        As ArduSub: any positive speed is taken (AC_WPNav::set_speed_NE_cms has no upper bound; the
        thrusters bound what the vehicle does), one under WPNAV_WP_SPEED_MIN (20 cm/s) is ignored."""
        if speed_m_s == -2:
            self.wp_speed_cm_s = self.params["WPNAV_SPEED"]
        elif speed_m_s > 0 and math.isfinite(speed_m_s):
            if speed_m_s * 100.0 < WPNAV_WP_SPEED_MIN_CM_S:
                return True
            self.wp_speed_cm_s = speed_m_s * 100.0
        else:
            return speed_m_s == -1
        self.mode.speed_changed(self.wp_speed_cm_s / 100.0)
        return True

    def set_heading(self, heading_rad: float) -> bool:
        """CONDITION_YAW: the current mode faces ``heading_rad``; False where it has no heading target."""
        return self.mode.set_heading(heading_rad)

    # -- pilot input and GCS ------------------------------------------------------------------------
    def note_gcs(self, sysid: int) -> None:
        """Any traffic from SYSID_MYGCS counts as a GCS heartbeat for the failsafe."""
        if sysid == int(self.params["SYSID_MYGCS"]):
            self.gcs_last_s = self.now_s

    def pilot_input(self, sysid: int, channels: dict[int, int]) -> bool:
        """RC channels (0-based index -> us) from MANUAL_CONTROL or RC_CHANNELS_OVERRIDE; only the
        ground station (SYSID_MYGCS) flies the vehicle."""
        if sysid != int(self.params["SYSID_MYGCS"]):
            return False
        self.pilot.apply(channels)
        self.pilot.last_s = self.now_s
        if self.armed:
            self.pilot_seen_since_arm = True
        self.note_gcs(sysid)
        return True

    # -- GUIDED setpoints ---------------------------------------------------------------------------
    def guided_allowed(self) -> bool:
        return self.mode.number == m.GUIDED

    def set_guided_target(self, target: PositionTarget) -> None:
        """A position/velocity setpoint for GUIDED (taken on its next update)."""
        self.guided.set_target(target, now_s=self.now_s)

    def set_attitude_target(self, target: AttitudeTarget) -> None:
        """GUIDED with thrust: an attitude setpoint; ALT_HOLD without: a 5 s attitude override."""
        g = self.guided
        g.set_lean(target.roll_rad, target.pitch_rad)
        if self.mode.number == m.GUIDED and target.thrust is not None:
            g.set_attitude(now_s=self.now_s, yaw_rad=target.yaw_rad, thrust=target.thrust)
        elif target.thrust is None and self.mode.number == m.ALT_HOLD:
            g.override_attitude(now_s=self.now_s, yaw_rad=target.yaw_rad)

    def set_althold_depth(self, depth_m: float) -> None:
        """ALT_HOLD: a new depth target (taken on the mode's next update)."""
        self.guided.set_althold_depth(depth_m)

    # -- mission callbacks (AP_Mission -> Sub::start_command / verify_command / exit_mission) ---------
    def _start_command(self, item: MissionItem) -> None:
        self.commands.start(item)

    def _verify_command(self, item: MissionItem) -> bool:
        return self.commands.verify(item)

    def _item_reached(self, seq: int) -> None:
        self.events.emit(MissionItemReached(seq))

    def _exit_mission(self) -> None:
        self.commands.finished()

    # -- the loop -------------------------------------------------------------------------------------
    def update(self, now_s: float, dt: float, est: Estimate, battery: BatteryReading) -> list[float]:
        """One control step at time ``now_s`` (s since boot): returns the motor PWM (us)."""
        ctx = self.ctx  # the modes' view of the time and the estimate (``now_s``/``est`` are its properties)
        ctx.now_s = now_s
        ctx.est = est
        self.battery = battery
        if self.pilot.last_s is not None and now_s - self.pilot.last_s > RC_OVERRIDE_TIMEOUT_S:
            self.pilot.neutral()
        pilot_last = self.pilot.last_s if self.pilot_seen_since_arm else None
        for ev in self.failsafe.update(now_s, armed=self.armed, gcs_last_s=self.gcs_last_s, pilot_last_s=pilot_last,
                                       voltage_v=battery.voltage_v, consumed_mah=battery.consumed_mah):
            self.text(ev.severity, ev.text)
            if ev.action == DISARM:
                self.disarm()
            elif ev.action == NEUTRAL_STICKS:
                self.pilot.neutral()
            elif ev.action == ALT_HOLD:
                if not self.set_mode(m.ALT_HOLD):
                    self.disarm()
            elif ev.action == SURFACE:
                if not self.set_mode(m.SURFACE) and not self.set_mode(m.ALT_HOLD):
                    self.disarm()
            if ev.text == "Lost manual control":
                self.pilot.neutral()
        if not self.armed:
            self.motor_cmd = NEUTRAL
            self.mode.update_disarmed()
            self.pwm = self._neutral_pwm
            return self.pwm
        cmd = self.mode.update(dt)
        self.motor_cmd = cmd
        p = self.params.values
        lo, hi = p["MOT_PWM_MIN"], p["MOT_PWM_MAX"]
        pwm = self.mix(cmd.roll, cmd.pitch, cmd.yaw, cmd.throttle, cmd.forward, cmd.lateral)
        if type(pwm) is not list:  # the frame mixers return fresh lists of floats (sitl.autopilot.motors)
            pwm = pwm.tolist() if hasattr(pwm, "tolist") else [float(v) for v in pwm]
        if lo > 1100 or hi < 1900:  # the mixer already limits to 1100..1900
            pwm = [min(max(v, lo), hi) for v in pwm]
        self.pwm = pwm
        return self.pwm
