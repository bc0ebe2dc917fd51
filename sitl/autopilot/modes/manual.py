"""MANUAL (ArduSub's mode_manual.cpp): pilot input straight to the thrusters; the boot mode."""

from __future__ import annotations

from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.modes.base import MANUAL, Mode


class ManualMode(Mode):
    """Pilot input straight to the thrusters (boot mode)."""

    number, name = MANUAL, "MANUAL"

    def update(self, dt: float) -> MotorCommand:
        p = self.ctx.pilot
        return MotorCommand(roll=p.roll, pitch=p.pitch, yaw=p.yaw, throttle=p.throttle, forward=p.forward,
                            lateral=p.lateral)
