"""What GUIDED and AUTO share (ArduSub's auto/guided waypoint sub-modes over AC_WPNav): fly a
straight leg to a destination, hold a position and depth, and face the destination or a heading.

Local NED metres from the EKF origin, depth positive down, angles radians, speeds m/s.
"""

from __future__ import annotations

import math

from sitl.autopilot.context import ModeContext
from sitl.autopilot.control_kernel import (F_DEPTH_TARGET, F_FIXED_YAW, F_NAV_ACTIVE, F_XY_TARGET, F_YAW_TARGET,
                                           T_BEARING, nav_step)
from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.modes.base import Mode, NavReport
from sitl.autopilot.navigation import NavTarget, target_from

YAW_TO_TARGET_MIN_M = 2.0                  # face the destination while further away than this


class NavMode(Mode):
    """Shared by GUIDED and AUTO: waypoint, position-hold and velocity sub-modes."""

    requires_position, guided_flag = True, True

    def __init__(self, ctx: ModeContext) -> None:
        super().__init__(ctx)
        self.yaw_target: float | None = None
        self.yaw_rate_target = 0.0
        self.nav_active = False
        self.last_nav: NavTarget | None = None
        self.fixed_yaw: float | None = None   # heading held along the leg (None: face the destination)

    def enter(self) -> bool:
        super().enter()
        self.yaw_target = self.ctx.est.yaw_rad
        self.yaw_rate_target = 0.0
        self.nav_active = False
        self.last_nav = None
        return True

    def on_arm(self) -> None:
        nav_active = self.nav_active
        super().on_arm()
        if self.yaw_target is not None and not nav_active:
            self.yaw_target = self.ctx.est.yaw_rad
        if not nav_active:
            self.hold_here()

    # -- the interface's requests ---------------------------------------------------------------
    def set_heading(self, heading_rad: float) -> bool:
        self.yaw_target = heading_rad
        if self.nav_active:
            self.fixed_yaw = heading_rad
        return True

    def speed_changed(self, speed_m_s: float) -> None:
        if self.nav_active:
            self.ctx.nav.speed_m_s = speed_m_s

    def nav_report(self) -> NavReport | None:
        if not self.nav_active or self.last_nav is None:
            return None
        return NavReport(target=self.last_nav, yaw_target_rad=self.yaw_target)

    # -- primitives (AUTO's mission commands use them too) ----------------------------------------
    def start_waypoint(self, north_m: float, east_m: float, depth_m: float, *, yaw_rad: float | None = None,
                       from_previous: bool = False, next_ne: tuple[float, float] | None = None) -> None:
        """Fly a straight segment to the destination; it starts at the previous destination when
        ``from_previous`` and one was being flown (as AC_WPNav), else at the current position."""
        ctx, e = self.ctx, self.ctx.est
        p = ctx.params
        origin = (e.north_m, e.east_m)
        if from_previous and self.nav_active:
            origin = (ctx.nav.dest[0], ctx.nav.dest[1])
        speed = ctx.wp_speed_cm_s / 100.0
        end_speed = 0.0
        if next_ne is not None:
            # Corner speed (as AC_WPNav's S-curves slow for a turn): full speed straight on, zero
            # for a right angle or sharper.
            a = (north_m - origin[0], east_m - origin[1])
            b = (next_ne[0] - north_m, next_ne[1] - east_m)
            la, lb = math.hypot(*a), math.hypot(*b)
            if la > 1e-6 and lb > 1e-6:
                end_speed = speed * max(0.0, (a[0] * b[0] + a[1] * b[1]) / (la * lb)) ** 2
        ctx.nav.set_destination(origin_ne=origin, north_m=north_m, east_m=east_m,
                                depth_m=ctx.clamp_depth(depth_m), speed_m_s=speed,
                                accel_m_s2=p["WPNAV_ACCEL"] / 100.0, pos_p=p["PSC_POSXY_P"], end_speed_m_s=end_speed)
        self.nav_active = True
        self.last_nav = None  # the previous target's distance must not verify the new one
        self.fixed_yaw = yaw_rad

    def hold_here(self) -> None:
        e = self.ctx.est
        self.nav_active = False
        self.xy_target = (e.north_m, e.east_m)
        self.depth_target_m = self.ctx.clamp_depth(e.depth_m)

    def _nav_update(self, dt: float) -> MotorCommand:
        # Every control step of AUTO and GUIDED: navigator, xy, depth and attitude controllers in one
        # compiled call on the context's block (control_kernel.nav_step), the estimate's fields read once.
        ctx, e, p = self.ctx, self.ctx.est, self.ctx.params.values
        nav_active, fixed_yaw, yaw_t = self.nav_active, self.fixed_yaw, self.yaw_target
        xy_t, depth_t = self.xy_target, self.depth_target_m
        flags = 0
        if nav_active:
            flags = F_NAV_ACTIVE
            vmax = ctx.wp_speed_cm_s * 1.5
        else:
            vmax = p["WPNAV_SPEED"]
        if fixed_yaw is not None:
            flags |= F_FIXED_YAW
        if yaw_t is not None:
            flags |= F_YAW_TARGET
        if xy_t is not None:
            flags |= F_XY_TARGET
            tn, te = xy_t
        else:
            tn = te = 0.0
        if depth_t is not None:
            flags |= F_DEPTH_TARGET
        nav_step(ctx.block, flags, e.north_m, e.east_m, e.depth_m, e.yaw_rad, e.vn_m_s, e.ve_m_s, e.vd_m_s,
                 e.roll_rad, e.pitch_rad, e.p_rad_s, e.q_rad_s, e.r_rad_s, dt, tn, te,
                 0.0 if depth_t is None else depth_t, 0.0 if yaw_t is None else yaw_t,
                 0.0 if fixed_yaw is None else fixed_yaw, vmax, p["WPNAV_SPEED_UP"], p["WPNAV_SPEED_DN"],
                 YAW_TO_TARGET_MIN_M)
        roll, pitch, yaw, thr, fwd, lat, yaw_set, *nav = ctx.block_out.tolist()  # control_kernel.O_* order
        if nav_active:
            self.last_nav = target_from(nav)
            if fixed_yaw is not None:
                self.yaw_target = fixed_yaw
            elif yaw_set:
                self.yaw_target = nav[T_BEARING]
        return MotorCommand(roll=roll, pitch=pitch, yaw=yaw, throttle=thr, forward=fwd, lateral=lat)
