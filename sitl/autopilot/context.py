"""The narrow door of a flight mode: :class:`ModeContext`, what ArduSub's ``Mode`` base class reaches
through its few references (inertial nav, pilot channels, attitude/position controllers, wp_nav,
parameters, G_Dt, the GCS text sink).

A mode sees the estimate, the pilot input, the GUIDED target, the controllers, the waypoint
navigator, the parameters, the time and the event sink; nothing else of the autopilot. The
autopilot refreshes ``est`` and ``now_s`` before every step and every incoming message.
Depth is metres positive down, time seconds since boot, speeds cm/s as ArduPilot's WPNAV_*.
"""

from __future__ import annotations

import numpy as np

from sitl.autopilot import control_kernel as K
from sitl.autopilot.controllers import AttitudeController, DepthController, HorizontalController
from sitl.autopilot.events import EventSink
from sitl.autopilot.navigation import WaypointNav
from sitl.autopilot.params import Params
from sitl.autopilot.state import Estimate, GuidedTarget, PilotInput


class ModeContext:
    """Everything a mode may use. ``wp_speed_cm_s`` is the current waypoint speed (WPNAV_SPEED or
    the last DO_CHANGE_SPEED). ``block`` holds the navigator's and the controllers' arrays side by
    side (layout ``control_kernel.B_*``), so AUTO/GUIDED's waypoint step passes one array, and
    ``block_out`` is the view of that step's results (O_*)."""

    def __init__(self, params: Params, *, est: Estimate, pilot: PilotInput, guided: GuidedTarget,
                 events: EventSink) -> None:
        self.params = params
        self.est = est
        self.pilot = pilot
        self.guided = guided
        self.events = events
        self.now_s = 0.0
        b = self.block = np.zeros(K.B_SIZE)
        self.att = AttitudeController(params, slots=b[K.B_ATT:K.B_ATT + K.A_SIZE])
        self.zc = DepthController(params, slots=b[K.B_ZC:K.B_ZC + K.Z_SIZE])
        self.xy = HorizontalController(params, slots=b[K.B_XY:K.B_XY + K.X_SIZE])
        self.nav = WaypointNav(slots=b[K.B_NAV:K.B_NAV + K.N_SIZE])
        self.block_out = b[K.B_OUT:K.B_OUT + K.O_SIZE]
        self.wp_speed_cm_s: float = params["WPNAV_SPEED"]

    @property
    def surface_depth_m(self) -> float:
        """SURFACE_DEPTH (cm, negative) as a positive depth in metres."""
        return -self.params.values["SURFACE_DEPTH"] / 100.0

    def clamp_depth(self, depth_m: float) -> float:
        """Depth targets are kept below the surface depth (ArduSub will not aim above it)."""
        return max(depth_m, self.surface_depth_m)

    def text(self, severity: int, text: str) -> None:
        self.events.text(severity, text)
