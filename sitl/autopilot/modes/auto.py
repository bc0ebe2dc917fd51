"""AUTO (ArduSub's mode_auto.cpp): runs the stored mission through the sequencer.

What each mission command does (NAV_* start/verify, DO_* actions) is
:mod:`sitl.autopilot.mission_commands`; this mode owns that logic's state and offers it the
waypoint primitives of :class:`~sitl.autopilot.modes.nav.NavMode`. Loiters (holds position) at
the end of the mission.
"""

from __future__ import annotations

from sitl.autopilot.context import ModeContext
from sitl.autopilot.controllers import MotorCommand
from sitl.autopilot.mav_numbers import MAV_SEVERITY_INFO, MAV_SEVERITY_WARNING
from sitl.autopilot.mission import MissionSequencer
from sitl.autopilot.mission_commands import MissionCommands, MissionVehicle
from sitl.autopilot.modes.base import AUTO
from sitl.autopilot.modes.nav import NavMode


class AutoMode(NavMode):
    """Runs the stored mission through the sequencer; loiters (holds position) at the end."""

    number, name = AUTO, "AUTO"

    def __init__(self, ctx: ModeContext, *, mission: MissionSequencer, vehicle: MissionVehicle) -> None:
        super().__init__(ctx)
        self.mission = mission
        self.commands = MissionCommands(ctx, mission=mission, vehicle=vehicle, flight=self)

    def enter(self) -> bool:
        ctx = self.ctx
        if not self.mission.has_commands():
            ctx.text(MAV_SEVERITY_WARNING, "Mode change failed: AUTO requires a mission")
            return False
        super().enter()
        self.hold_here()
        self.commands.reset()
        self.mission.start_mission(restart=bool(ctx.params["MIS_RESTART"]))
        return True

    def exit(self) -> None:
        self.mission.stop()

    def update(self, dt: float) -> MotorCommand:
        self.mission.update()
        return self._nav_update(dt)

    def update_disarmed(self) -> None:
        self.mission.update()

    def loiter_at_end(self) -> None:
        """The mission is complete: hold position, depth and the current heading."""
        self.ctx.text(MAV_SEVERITY_INFO, "Mission complete, loitering")
        self.hold_here()
        self.yaw_target = self.ctx.est.yaw_rad
