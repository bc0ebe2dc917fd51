"""STABILIZE (ArduSub's mode_stabilize.cpp): the sticks give lean angles and a yaw rate."""

from __future__ import annotations

from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.modes.base import STABILIZE, Mode


class StabilizeMode(Mode):
    """Attitude hold: sticks give lean angles and yaw rate; throttle, forward, lateral pass through."""

    number, name = STABILIZE, "STABILIZE"

    def update(self, dt: float) -> MotorCommand:
        p = self.ctx.pilot
        roll_t, pitch_t = self._pilot_lean()
        yaw_t, yaw_rate = self._pilot_yaw()
        r, pi, y = self._attitude(roll_t, pitch_t, yaw_t, yaw_rate, dt)
        return MotorCommand(roll=r, pitch=pi, yaw=y, throttle=p.throttle, forward=p.forward, lateral=p.lateral)
