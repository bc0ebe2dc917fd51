"""ACRO (ArduSub's mode_acro.cpp): body rates from the sticks."""

from __future__ import annotations

from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.modes.base import ACRO, ACRO_RATE_MAX, Mode


class AcroMode(Mode):
    """Body-rate control from the sticks."""

    number, name = ACRO, "ACRO"

    def update(self, dt: float) -> MotorCommand:
        p, e = self.ctx.pilot, self.ctx.est
        r, pi, y = self.ctx.att.update_rates(p.roll * 2 * ACRO_RATE_MAX, p.pitch * 2 * ACRO_RATE_MAX,
                                             p.yaw * 2 * ACRO_RATE_MAX, e.p_rad_s, e.q_rad_s, e.r_rad_s, dt)
        return MotorCommand(roll=r, pitch=pi, yaw=y, throttle=p.throttle, forward=p.forward, lateral=p.lateral)
