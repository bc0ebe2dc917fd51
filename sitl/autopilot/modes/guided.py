"""GUIDED (ArduSub's mode_guided.cpp): external setpoints (SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET).

The setpoint arrives decoded in the context's :class:`~sitl.autopilot.state.GuidedTarget`; the mode
takes a fresh one on its next update. Velocity targets are zeroed 3 s after the last update and
attitude targets levelled after 1 s, as ArduSub does. Local NED metres, m/s, radians.
"""

from __future__ import annotations

import math

from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.modes.base import GUIDED
from sitl.autopilot.modes.nav import NavMode


class GuidedMode(NavMode):
    """External setpoints (SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET); holds position on entry.

    Velocity targets are zeroed 3 s after the last update and attitude targets levelled after 1 s,
    as in ArduSub's mode_guided.cpp."""

    number, name = GUIDED, "GUIDED"
    VELOCITY_TIMEOUT_S = 3.0
    ATTITUDE_TIMEOUT_S = 1.0

    def enter(self) -> bool:
        super().enter()
        self.ctx.guided.clear()
        self.hold_here()
        return True

    def update(self, dt: float) -> MotorCommand:
        ctx, e, g = self.ctx, self.ctx.est, self.ctx.guided
        if g.fresh:
            g.fresh = False
            if g.kind == "position":
                self.start_waypoint(g.north_m, g.east_m, g.depth_m, yaw_rad=g.yaw_rad)
                self.yaw_rate_target = g.yaw_rate_rad_s or 0.0
            elif g.kind in ("velocity", "posvel"):
                self.nav_active = False
            elif g.kind == "attitude":
                self.nav_active = False
                self.depth_target_m = ctx.clamp_depth(e.depth_m)
        if g.kind == "position" or g.kind is None:
            return self._nav_update(dt)
        if g.kind in ("velocity", "posvel"):
            return self._velocity_update(dt)
        return self._attitude_update(dt)

    def _velocity_update(self, dt: float) -> MotorCommand:
        ctx, e, g, p = self.ctx, self.ctx.est, self.ctx.guided, self.ctx.params
        timed_out = ctx.now_s - g.time_s > self.VELOCITY_TIMEOUT_S
        vn, ve, vd = (0.0, 0.0, 0.0) if timed_out else (g.vn_m_s, g.ve_m_s, g.vd_m_s)
        if g.kind == "posvel" and not timed_out:
            target = (g.north_m + g.vn_m_s * (ctx.now_s - g.time_s), g.east_m + g.ve_m_s * (ctx.now_s - g.time_s))
            depth_t = g.depth_m + g.vd_m_s * (ctx.now_s - g.time_s)
            fwd, lat = self._xy_to(target, dt, vel_ff=(vn, ve), speed_max_cm_s=max(ctx.wp_speed_cm_s,
                                                                                   100 * math.hypot(vn, ve)) * 1.5)
            thr = ctx.zc.update(target_depth_m=ctx.clamp_depth(depth_t), depth_m=e.depth_m, down_speed_m_s=e.vd_m_s,
                                dt=dt, climb_rate_cm_s=-vd * 100.0, speed_up_cm_s=p["WPNAV_SPEED_UP"],
                                speed_dn_cm_s=p["WPNAV_SPEED_DN"])
            self.xy_target, self.depth_target_m = (e.north_m, e.east_m), ctx.clamp_depth(e.depth_m)
        else:
            if vn or ve:
                fwd, lat = ctx.xy.update(target_ne_m=None, ne_m=(e.north_m, e.east_m),
                                         vel_ne_m_s=(e.vn_m_s, e.ve_m_s), yaw_rad=e.yaw_rad, dt=dt,
                                         vel_ff_ne_m_s=(vn, ve), speed_max_cm_s=100 * math.hypot(vn, ve))
                self.xy_target = (e.north_m, e.east_m)
            else:
                fwd, lat = self._xy_to(self.xy_target, dt)
            if vd:
                climb = -vd * 100.0
                thr = ctx.zc.update(target_depth_m=None, depth_m=e.depth_m, down_speed_m_s=e.vd_m_s, dt=dt,
                                    climb_rate_cm_s=climb, speed_up_cm_s=p["WPNAV_SPEED_UP"],
                                    speed_dn_cm_s=p["WPNAV_SPEED_DN"])
                self.depth_target_m = ctx.clamp_depth(e.depth_m)
                if e.depth_m <= ctx.surface_depth_m and climb > 0:
                    thr = min(thr, 0.0)
            else:
                thr = ctx.zc.update(target_depth_m=self.depth_target_m, depth_m=e.depth_m, down_speed_m_s=e.vd_m_s,
                                    dt=dt)
        if g.yaw_rad is not None:
            self.yaw_target = g.yaw_rad
        yaw_rate = 0.0 if timed_out or g.yaw_rate_rad_s is None else g.yaw_rate_rad_s
        if yaw_rate:
            self.yaw_target = None
        elif self.yaw_target is None:
            self.yaw_target = e.yaw_rad
        r, pi, y = self._attitude(0.0, 0.0, self.yaw_target, yaw_rate, dt)
        return MotorCommand(roll=r, pitch=pi, yaw=y, throttle=thr, forward=fwd, lateral=lat)

    def _attitude_update(self, dt: float) -> MotorCommand:
        ctx, e, g, p = self.ctx, self.ctx.est, self.ctx.guided, self.ctx.params
        if ctx.now_s - g.time_s > self.ATTITUDE_TIMEOUT_S:
            roll_t, pitch_t, yaw_t, climb = 0.0, 0.0, g.yaw_rad if g.yaw_rad is not None else e.yaw_rad, 0.0
        else:
            roll_t, pitch_t, yaw_t = g.roll_rad, g.pitch_rad, g.yaw_rad
            # thrust 0.5 holds depth; above climbs up to WPNAV_SPEED_UP, below descends up to _DN.
            thrust = g.thrust
            climb = (thrust - 0.5) * 2.0 * (p["WPNAV_SPEED_UP"] if thrust >= 0.5 else p["WPNAV_SPEED_DN"])
        if abs(climb) > 1e-6:
            thr = ctx.zc.update(target_depth_m=None, depth_m=e.depth_m, down_speed_m_s=e.vd_m_s, dt=dt,
                                climb_rate_cm_s=climb, speed_up_cm_s=p["WPNAV_SPEED_UP"],
                                speed_dn_cm_s=p["WPNAV_SPEED_DN"])
            self.depth_target_m = ctx.clamp_depth(e.depth_m)
        else:
            thr = ctx.zc.update(target_depth_m=self.depth_target_m, depth_m=e.depth_m, down_speed_m_s=e.vd_m_s, dt=dt)
        r, pi, y = self._attitude(roll_t, pitch_t, yaw_t, 0.0, dt)
        return MotorCommand(roll=r, pitch=pi, yaw=y, throttle=thr, forward=0.0, lateral=0.0)
