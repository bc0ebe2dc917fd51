"""What GUIDED and AUTO share (ArduSub's auto/guided waypoint sub-modes over AC_WPNav): fly a
straight leg to a destination, hold a position and depth, and face the destination or a heading.

Local NED metres from the EKF origin, depth positive down, angles radians, speeds m/s.
"""

from __future__ import annotations

import math

from sitl.autopilot.context import ModeContext
from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.modes.base import Mode, NavReport
from sitl.autopilot.navigation import NavTarget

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
        # Every control step of AUTO and GUIDED: the controllers are called directly (what _xy_to and
        # _attitude do, without their extra call per step), the estimate's fields read once.
        ctx, e, p = self.ctx, self.ctx.est, self.ctx.params.values
        north, east, depth, yaw = e.north_m, e.east_m, e.depth_m, e.yaw_rad
        ne, vel = (north, east), (e.vn_m_s, e.ve_m_s)
        if self.nav_active:
            t = ctx.nav.update(north, east, depth)
            self.last_nav = t
            if self.fixed_yaw is not None:
                self.yaw_target = self.fixed_yaw
            elif t.horizontal_distance_m > YAW_TO_TARGET_MIN_M:
                self.yaw_target = t.bearing_rad
            fwd, lat = ctx.xy.update(target_ne_m=(t.north_m, t.east_m), ne_m=ne, vel_ne_m_s=vel, yaw_rad=yaw, dt=dt,
                                     vel_ff_ne_m_s=(t.vn_ff_m_s, t.ve_ff_m_s), speed_max_cm_s=ctx.wp_speed_cm_s * 1.5)
            depth_target = t.depth_m
        else:
            fwd, lat = ctx.xy.update(target_ne_m=self.xy_target, ne_m=ne, vel_ne_m_s=vel, yaw_rad=yaw, dt=dt)
            depth_target = self.depth_target_m
        thr = ctx.zc.update(target_depth_m=depth_target, depth_m=depth, down_speed_m_s=e.vd_m_s, dt=dt,
                            speed_up_cm_s=p["WPNAV_SPEED_UP"], speed_dn_cm_s=p["WPNAV_SPEED_DN"])
        r, pi, y = ctx.att.update(roll_target_rad=0.0, pitch_target_rad=0.0, yaw_target_rad=self.yaw_target,
                                  roll_rad=e.roll_rad, pitch_rad=e.pitch_rad, yaw_rad=yaw, p_rad_s=e.p_rad_s,
                                  q_rad_s=e.q_rad_s, r_rad_s=e.r_rad_s, dt=dt)
        return MotorCommand(roll=r, pitch=pi, yaw=y, throttle=thr, forward=fwd, lateral=lat)
