"""POSHOLD (ArduSub's mode_poshold.cpp): position and depth hold; the pilot's horizontal sticks
reposition the vehicle and the target follows."""

from __future__ import annotations

from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.modes.base import POSHOLD, STICK_DEADZONE, Mode


class PosHoldMode(Mode):
    """Position and depth hold; pilot forward/lateral thrust repositions (the target follows)."""

    number, name, requires_position, guided_flag = POSHOLD, "POSHOLD", True, True

    def update(self, dt: float) -> MotorCommand:
        ctx, p, e = self.ctx, self.ctx.pilot, self.ctx.est
        yaw_t, yaw_rate = self._pilot_yaw()
        r, pi, y = self._attitude(0.0, 0.0, yaw_t, yaw_rate, dt)
        if abs(p.forward) > STICK_DEADZONE or abs(p.lateral) > STICK_DEADZONE:
            self.xy_target = (e.north_m, e.east_m)
            ctx.xy.reset()
            fwd, lat = p.forward, p.lateral
        else:
            fwd, lat = self._xy_to(self.xy_target, dt)
        return MotorCommand(roll=r, pitch=pi, yaw=y, throttle=self._depth_hold(dt), forward=fwd, lateral=lat)
