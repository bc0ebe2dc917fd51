"""Normalised axis efforts -> RC_CHANNELS_OVERRIDE channel values, as ArduSub's MANUAL mode reads them.

ArduSub's RCMAP defaults: ch1 pitch, ch2 roll, ch3 throttle, ch4 yaw, ch5 forward, ch6 lateral.
``ModeManual::run`` passes each channel's ``norm_input()`` to the motors: (pwm - trim) / (max -
trim) above trim, (pwm - trim) / (trim - min) below, with RCn_MIN/TRIM/MAX 1100/1500/1900, so
effort e in -1..1 is sent as ``1500 + 400 e`` (whole microseconds, clipped to 1100..1900).
Throttle +1 ascends, forward +1 ahead, lateral +1 right, yaw +1 clockwise, roll +1 right side down,
pitch +1 nose up (the emulator's ``PilotInput`` reads the same mapping).

Channels not driven are sent as UINT16_MAX, MAVLink's "ignore this field" for channels 1..8 (and
"ignore" for 9..18 as 0 would be too). Never 0 on channels 1..8: that means "release to the RC
radio" and has spun thrusters on real vehicles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from companion.errors import ControlError

PWM_NEUTRAL = 1500
PWM_MIN = 1100
PWM_MAX = 1900
PWM_SPAN = 400
IGNORE = 65535      # UINT16_MAX: leave this channel as it is
N_CHANNELS = 18     # RC_CHANNELS_OVERRIDE (MAVLink 2) carries chan1_raw..chan18_raw

#: ArduSub input name -> RC channel number (1-based), RCMAP defaults.
CHANNEL = {"pitch": 1, "roll": 2, "throttle": 3, "yaw": 4, "forward": 5, "lateral": 6}
_CHANNEL_INDEX = tuple((name, number - 1) for name, number in CHANNEL.items())


@dataclass(frozen=True, kw_only=True)
class AxisEfforts:
    """Normalised efforts (-1..1) per ArduSub input; None = not driven (channel "ignore")."""

    pitch: float | None = None
    roll: float | None = None
    throttle: float | None = None
    yaw: float | None = None
    forward: float | None = None
    lateral: float | None = None


def effort_to_pwm(effort: float) -> int:
    """Effort (-1..1, clipped) -> channel value (us), 1500 neutral."""
    if not math.isfinite(effort):
        raise ControlError(f"RC effort must be a finite number, got {effort!r}")
    e = -1.0 if effort < -1.0 else 1.0 if effort > 1.0 else effort
    return round(PWM_NEUTRAL + PWM_SPAN * e)  # round() of a float: the nearest int, ties to even


def pwm_to_effort(pwm: int) -> float:
    """Channel value (us) -> effort as ArduSub's norm_input with the default 1100/1500/1900 range."""
    p = min(max(int(pwm), PWM_MIN), PWM_MAX)
    return (p - PWM_NEUTRAL) / PWM_SPAN


def override_channels(efforts: AxisEfforts) -> tuple[int, ...]:
    """The 18 ``chanN_raw`` values of an RC_CHANNELS_OVERRIDE for ``efforts``."""
    return effort_channels(vars(efforts))


def effort_channels(efforts: Mapping[str, float | None]) -> tuple[int, ...]:
    """:func:`override_channels` for a mapping ArduSub input name -> effort (missing or None: not
    driven), without building an :class:`AxisEfforts` (the control loop sends one every step)."""
    ch = [IGNORE] * N_CHANNELS
    for name, index in _CHANNEL_INDEX:
        value = efforts.get(name)
        if value is not None:
            ch[index] = effort_to_pwm(value)
    return tuple(ch)


def neutral_channels(driven: tuple[str, ...] = tuple(CHANNEL)) -> tuple[int, ...]:
    """1500 on the ``driven`` inputs, "ignore" elsewhere: what to send while holding still."""
    return override_channels(AxisEfforts(**{name: 0.0 for name in driven}))
