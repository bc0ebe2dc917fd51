"""Feedback controllers for the companion: pure step objects ``update(reference, measurement, dt)``.

* :class:`PID` (ArduPilot AC_PID structure, the baseline), :class:`LinearADRC` (Gao), and
  :class:`NonlinearADRC` (Han), all following the :class:`Controller` protocol;
* :mod:`companion.control.plant`: the per-axis model y'' = f + b0 u and b0 from a vehicle;
* :mod:`companion.control.rc_override`: efforts -> RC_CHANNELS_OVERRIDE channels (ArduSub MANUAL).

Axes: ``yaw``, ``roll``, ``pitch`` (rad) and ``depth`` (m, positive down); outputs are efforts
-1..1 that accelerate the measurement positively (map them with ``plant.AXIS_EFFORT``).
"""

from typing import Any

from companion.control.controller import ControlSnapshot, Controller
from companion.control.ladrc import LinearADRC, LinearAdrcGains
from companion.control.nladrc import NonlinearADRC, NonlinearAdrcGains
from companion.control.pid import PID, PidGains
from companion.control.plant import AXES, AXIS_EFFORT, AxisPlant, plant_from_vehicle
from companion.control.vehicles import BLUEROV2_HEAVY
from companion.control.rc_override import AxisEfforts, override_channels

CONTROLLERS: dict[str, type[PID] | type[LinearADRC] | type[NonlinearADRC]] = {
    "pid": PID, "ladrc": LinearADRC, "nladrc": NonlinearADRC}


def make_controller(kind: str, axis: str, plant: AxisPlant | None = None, **overrides: Any) -> Controller:
    """``kind`` (pid, ladrc, nladrc) with its defaults for ``axis``."""
    from companion.errors import ControlError

    try:
        cls = CONTROLLERS[kind]
    except KeyError:
        raise ControlError(f"unknown controller {kind!r}; choose one of {', '.join(CONTROLLERS)}") from None
    return cls.for_axis(axis, plant, **overrides)


__all__ = ["AXES", "AXIS_EFFORT", "AxisEfforts", "AxisPlant", "BLUEROV2_HEAVY", "CONTROLLERS", "ControlSnapshot",
           "Controller", "LinearADRC", "LinearAdrcGains", "NonlinearADRC", "NonlinearAdrcGains", "PID", "PidGains",
           "make_controller", "override_channels", "plant_from_vehicle"]
