"""SURFACE (ArduSub's mode_surface.cpp): climb to the surface and stay there, attitude level."""

from __future__ import annotations

from sitl.autopilot.controllers import MotorCommand, clamp
from sitl.autopilot.modes.base import SURFACE, Mode


class SurfaceMode(Mode):
    """Climb at min(WPNAV_SPEED_UP, PILOT_SPEED_UP) to the surface and stay there, attitude level.
    Needs only the depth sensor (as ArduSub 4.5; 4.7-dev also asks for a position estimate)."""

    number, name = SURFACE, "SURFACE"

    def update(self, dt: float) -> MotorCommand:
        ctx, e, p = self.ctx, self.ctx.est, self.ctx.params
        yaw_t, yaw_rate = self._pilot_yaw()
        r, pi, y = self._attitude(0.0, 0.0, yaw_t, yaw_rate, dt)
        climb = clamp(abs(p["WPNAV_SPEED_UP"]), 1.0, p["PILOT_SPEED_UP"])
        if e.depth_m > ctx.surface_depth_m:
            thr = ctx.zc.update(target_depth_m=None, depth_m=e.depth_m, down_speed_m_s=e.vd_m_s, dt=dt,
                                climb_rate_cm_s=climb)
        else:
            thr = 0.0
        return MotorCommand(roll=r, pitch=pi, yaw=y, throttle=thr, forward=0.0, lateral=0.0)
