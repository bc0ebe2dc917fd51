"""ALT_HOLD (ArduSub's mode_althold.cpp): depth hold plus STABILIZE attitude.

A GCS may also send a depth target (SET_POSITION_TARGET_GLOBAL_INT altitude) and, with thrust
ignored, a SET_ATTITUDE_TARGET that overrides the sticks' attitude for 5 s; both arrive through
the GUIDED target (:class:`sitl.autopilot.state.GuidedTarget`).
"""

from __future__ import annotations

from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.modes.base import ALT_HOLD, Mode


class AltHoldMode(Mode):
    """Depth hold (PSC z) plus STABILIZE attitude; forward/lateral pass through."""

    number, name = ALT_HOLD, "ALT_HOLD"

    def update(self, dt: float) -> MotorCommand:
        ctx, p = self.ctx, self.ctx.pilot
        yaw_t, yaw_rate = self._pilot_yaw()
        roll_t, pitch_t = self._pilot_lean()
        guided_att = ctx.guided.attitude_override(ctx.now_s)
        if guided_att is not None:  # SET_ATTITUDE_TARGET with thrust ignored: 5 s override
            roll_t, pitch_t, yaw_t, yaw_rate = guided_att[0], guided_att[1], guided_att[2], 0.0
        depth = ctx.guided.take_althold_depth()
        if depth is not None:
            self.depth_target_m = ctx.clamp_depth(depth)
        r, pi, y = self._attitude(roll_t, pitch_t, yaw_t, yaw_rate, dt)
        return MotorCommand(roll=r, pitch=pi, yaw=y, throttle=self._depth_hold(dt), forward=p.forward,
                            lateral=p.lateral)
