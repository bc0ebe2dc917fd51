"""One error root for the whole project; the CLI turns these into one-line messages, exit 2."""


class CompanionError(Exception):
    """Root of every error the project raises on purpose (bad input, failed protocol, ...)."""


class MapError(CompanionError):
    """A map file is malformed or a map value is inconsistent."""


class MissionFileError(CompanionError):
    """A mission (TOML) or config file is malformed or names impossible values."""


class PlanningError(CompanionError):
    """A planner could not produce a path."""


class InvalidEndpointError(PlanningError):
    """Start or goal is off the map or inside an (inflated) obstacle."""


class NoPathError(PlanningError):
    """The goal cannot be reached from the start (or the planner found no path)."""


class LinkError(CompanionError):
    """A MAVLink link could not be opened or was lost."""


class MissionUploadError(CompanionError):
    """The mission protocol handshake failed (timeout, NACK, mismatch on read-back)."""


class LogFileError(CompanionError):
    """A log file is missing, empty, truncated beyond repair or not an MCAP file."""


class RecordingError(CompanionError, ValueError):
    """A recorder was asked to log something it cannot (unknown compression, a direction other
    than in/out); also a ValueError, as a bad argument is."""


class ParamFileError(CompanionError):
    """A parameter (.parm) file cannot be read or holds a malformed line."""


class UsageError(CompanionError):
    """Command-line arguments that argparse cannot check alone (bad ROW,COL, conflicting options)."""


class ControlError(CompanionError):
    """Controller gains or inputs are inconsistent (zero b0, negative bandwidth, unknown axis, ...)."""


class ParameterError(CompanionError, ValueError):
    """A value outside its range or malformed where it is given (a non-positive timeout or speed-up,
    a latitude outside -90..90, a cell that is not ROW,COL); also a ValueError, as a bad argument is."""
