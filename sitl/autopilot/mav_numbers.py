"""The MAVLink numbers the autopilot core speaks: enum values only (commands, frames, severities,
mission results), never messages.

Mission items are stored as MAVLink defines them (as ArduPilot's AP_Mission stores MAV_CMD ids),
so the core needs these numbers; they are read from pymavlink's dialect here rather than copied.
This is the one core module that imports pymavlink (``tests/test_layers.py`` checks that it
exports nothing but integers); building and decoding messages is the interface layer's job.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as _dialect
from pymavlink.dialects.v20.ardupilotmega import (  # noqa: F401 (re-exported)
    MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_DO_JUMP, MAV_CMD_DO_SET_HOME, MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_GUIDED_ENABLE, MAV_CMD_NAV_LAND, MAV_CMD_NAV_LOITER_TIME, MAV_CMD_NAV_LOITER_TURNS,
    MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, MAV_FRAME_MISSION, MAV_MISSION_ACCEPTED,
    MAV_MISSION_INVALID_PARAM1, MAV_MISSION_INVALID_PARAM2, MAV_MISSION_INVALID_PARAM3, MAV_MISSION_INVALID_PARAM4,
    MAV_MISSION_INVALID_PARAM5_X, MAV_MISSION_INVALID_PARAM6_Y, MAV_MISSION_INVALID_PARAM7, MAV_MISSION_UNSUPPORTED,
    MAV_MISSION_UNSUPPORTED_FRAME, MAV_SEVERITY_CRITICAL, MAV_SEVERITY_INFO, MAV_SEVERITY_WARNING,
)

#: Every MAV_CMD the dialect defines (an item with another command is refused as unsupported).
KNOWN_COMMANDS: frozenset[int] = frozenset(_dialect.enums["MAV_CMD"].keys())

del _dialect
