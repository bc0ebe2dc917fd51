"""Flight modes, one file each as ArduSub's ``mode_*.cpp``; custom-mode numbers as ArduSub's.

- :mod:`.base`: the :class:`Mode` base class (what every mode may ask or be told) and the numbers;
- :mod:`.manual`, :mod:`.stabilize`, :mod:`.acro`, :mod:`.althold`, :mod:`.poshold`,
  :mod:`.surface`: the pilot's modes;
- :mod:`.nav`: the waypoint/hold primitives GUIDED and AUTO share; :mod:`.guided`, :mod:`.auto`.

A mode sees only its :class:`~sitl.autopilot.context.ModeContext` (AUTO also the mission).
"""

from __future__ import annotations

from sitl.autopilot.modes.acro import AcroMode
from sitl.autopilot.modes.althold import AltHoldMode
from sitl.autopilot.modes.auto import AutoMode
from sitl.autopilot.modes.base import (ACRO, ALT_HOLD, AUTO, CIRCLE, GUIDED, MANUAL, POSHOLD, STABILIZE, SURFACE,
                                       Mode, NavReport)
from sitl.autopilot.modes.guided import GuidedMode
from sitl.autopilot.modes.manual import ManualMode
from sitl.autopilot.modes.nav import NavMode
from sitl.autopilot.modes.poshold import PosHoldMode
from sitl.autopilot.modes.stabilize import StabilizeMode
from sitl.autopilot.modes.surface import SurfaceMode

#: The modes the emulator flies, by custom-mode number (AUTO is built with the mission).
MODE_CLASSES: dict[int, type[Mode]] = {
    cls.number: cls for cls in (ManualMode, StabilizeMode, AcroMode, AltHoldMode, PosHoldMode, GuidedMode,
                                AutoMode, SurfaceMode)
}

__all__ = ["ACRO", "ALT_HOLD", "AUTO", "CIRCLE", "GUIDED", "MANUAL", "POSHOLD", "STABILIZE", "SURFACE", "MODE_CLASSES",
           "AcroMode", "AltHoldMode", "AutoMode", "GuidedMode", "ManualMode", "Mode", "NavMode", "NavReport",
           "PosHoldMode", "StabilizeMode", "SurfaceMode"]
