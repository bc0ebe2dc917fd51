"""The flight-mode base class (ArduSub's ``mode.h``/``mode.cpp``) and the custom-mode numbers.

A mode sees only its :class:`~sitl.autopilot.context.ModeContext`. ``enter()`` may refuse,
``update(dt)`` returns the six mixer inputs. Angles in radians, depth in metres (positive down),
local NED metres from the EKF origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from sitl.autopilot.context import ModeContext
from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.navigation import NavTarget

# Custom-mode numbers as ArduSub's (ArduSub/mode.h).
STABILIZE, ACRO, ALT_HOLD, AUTO, GUIDED, CIRCLE, SURFACE, POSHOLD, MANUAL = 0, 1, 2, 3, 4, 7, 9, 16, 19

PILOT_YAW_RATE_MAX = math.radians(90.0)    # rad/s at full stick
ACRO_RATE_MAX = math.radians(90.0)
STICK_DEADZONE = 0.05                      # normalised; ArduSub uses 5 % around neutral throttle


@dataclass(frozen=True, kw_only=True)
class NavReport:
    """What a navigating mode reports for NAV_CONTROLLER_OUTPUT: the navigator's target of this
    step and the attitude controller's heading target (None: follows the pilot/rate)."""

    target: NavTarget
    yaw_target_rad: float | None


class Mode:
    """Base class: hold-here on entry and arming, and the helpers shared by the stabilised modes."""

    number: ClassVar[int] = -1
    name: ClassVar[str] = "?"
    requires_position: ClassVar[bool] = False
    guided_flag: ClassVar[bool] = False    # adds MAV_MODE_FLAG_GUIDED_ENABLED to base_mode

    def __init__(self, ctx: ModeContext) -> None:
        self.ctx = ctx
        self.yaw_hold_rad: float | None = None
        self.depth_target_m: float | None = None
        self.xy_target: tuple[float, float] | None = None

    # -- lifecycle ----------------------------------------------------------------------------
    def enter(self) -> bool:
        """Initialise targets from the current state; False refuses the mode change."""
        self._hold_here()
        return True

    def exit(self) -> None:
        pass

    def on_arm(self) -> None:
        """Arming: hold the attitude, depth and position of the moment; fresh integrators."""
        self._hold_here()

    def update(self, dt: float) -> MotorCommand:
        raise NotImplementedError

    def update_disarmed(self) -> None:
        """Called instead of :meth:`update` while disarmed (AUTO keeps its mission sequencer going)."""

    # -- what the interface may ask or tell (ArduPilot's Mode virtuals) -------------------------
    def set_heading(self, heading_rad: float) -> bool:
        """MAV_CMD_CONDITION_YAW: face ``heading_rad``; False where the mode has no heading target."""
        return False

    def speed_changed(self, speed_m_s: float) -> None:
        """The waypoint speed changed (DO_CHANGE_SPEED); a leg being flown takes it at once."""

    def nav_report(self) -> NavReport | None:
        """The waypoint being flown, for NAV_CONTROLLER_OUTPUT; None when not navigating."""
        return None

    # -- helpers ------------------------------------------------------------------------------
    def _hold_here(self) -> None:
        ctx = self.ctx
        est = ctx.est
        self.yaw_hold_rad = est.yaw_rad
        self.depth_target_m = ctx.clamp_depth(est.depth_m)
        self.xy_target = (est.north_m, est.east_m)
        ctx.att.reset()
        ctx.zc.reset()
        ctx.xy.reset()

    def _attitude(self, roll_t: float, pitch_t: float, yaw_t: float | None, yaw_rate: float,
                  dt: float) -> tuple[float, float, float]:
        e = self.ctx.est
        return self.ctx.att.update(roll_target_rad=roll_t, pitch_target_rad=pitch_t, yaw_target_rad=yaw_t,
                                   yaw_rate_target_rad_s=yaw_rate, roll_rad=e.roll_rad, pitch_rad=e.pitch_rad,
                                   yaw_rad=e.yaw_rad, p_rad_s=e.p_rad_s, q_rad_s=e.q_rad_s, r_rad_s=e.r_rad_s,
                                   dt=dt)

    def _pilot_yaw(self) -> tuple[float | None, float]:
        """Yaw stick -> rate; centred stick holds the heading it was released at."""
        pilot = self.ctx.pilot
        if abs(pilot.yaw) > STICK_DEADZONE:
            self.yaw_hold_rad = None
            return None, pilot.yaw * 2.0 * PILOT_YAW_RATE_MAX
        if self.yaw_hold_rad is None:
            self.yaw_hold_rad = self.ctx.est.yaw_rad
        return self.yaw_hold_rad, 0.0

    def _pilot_lean(self) -> tuple[float, float]:
        pilot = self.ctx.pilot
        angle_max = math.radians(self.ctx.params["ANGLE_MAX"] / 100.0)  # full stick = ANGLE_MAX lean
        return pilot.roll * angle_max, pilot.pitch * angle_max

    def _depth_hold(self, dt: float) -> float:
        """ALT_HOLD throttle: pilot throttle outside the dead zone passes through and moves the
        target; centred stick holds the depth (PSC z)."""
        ctx = self.ctx
        e = ctx.est
        thr = ctx.pilot.throttle
        if abs(thr) > STICK_DEADZONE:
            self.depth_target_m = ctx.clamp_depth(e.depth_m)
            ctx.zc.reset()
            return thr
        if self.depth_target_m is None:
            self.depth_target_m = ctx.clamp_depth(e.depth_m)
        return ctx.zc.update(target_depth_m=self.depth_target_m, depth_m=e.depth_m, down_speed_m_s=e.vd_m_s, dt=dt)

    def _xy_to(self, target: tuple[float, float], dt: float, *, vel_ff: tuple[float, float] = (0.0, 0.0),
               speed_max_cm_s: float | None = None) -> tuple[float, float]:
        e = self.ctx.est
        return self.ctx.xy.update(target_ne_m=target, ne_m=(e.north_m, e.east_m), vel_ne_m_s=(e.vn_m_s, e.ve_m_s),
                                  yaw_rad=e.yaw_rad, dt=dt, vel_ff_ne_m_s=vel_ff, speed_max_cm_s=speed_max_cm_s)
