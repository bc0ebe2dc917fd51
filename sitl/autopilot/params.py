"""ArduSub 4.5-style parameters that the emulator actually uses, with types, limits and defaults.

Values are stored as Python floats (the MAVLink parameter protocol carries every value as a float,
PARAM_FLOAT / C-cast encoding). ``--params FILE`` persists them in the ArduPilot/MAVProxy ``.parm``
format: one ``NAME VALUE`` per line (``NAME,VALUE`` also read), ``#`` starts a comment.
Units follow ArduPilot: cm, cm/s, s, V, mAh, Hz; gains are unitless as in AC_PID.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Callable, Container, Iterable, Mapping

from companion.errors import ParamFileError

# MAV_PARAM_TYPE values
INT8, INT16, INT32, REAL32 = 2, 4, 6, 9


@dataclass(frozen=True, kw_only=True)
class ParamSpec:
    """One parameter: name (<= 16 chars), default, MAV_PARAM_TYPE, allowed range."""

    name: str
    default: float
    ptype: int = REAL32
    minimum: float = -math.inf
    maximum: float = math.inf


def _p(name: str, default: float, ptype: int = REAL32, lo: float = -math.inf, hi: float = math.inf) -> ParamSpec:
    return ParamSpec(name=name, default=float(default), ptype=ptype, minimum=lo, maximum=hi)


def _rate_pid(axis: str, p: float, i: float, d: float, imax: float, filt_hz: float) -> list[ParamSpec]:
    """One AC_PID rate controller as AC_AttitudeControl_Sub builds it: target and D filters at
    ``filt_hz`` (FLTT, FLTD), no error filter (FLTE 0), no feed-forward."""
    pre = f"ATC_RAT_{axis}_"
    return [_p(pre + "P", p, REAL32, 0, 2), _p(pre + "I", i, REAL32, 0, 2), _p(pre + "D", d, REAL32, 0, 0.5),
            _p(pre + "FF", 0.0, REAL32, 0, 0.5), _p(pre + "IMAX", imax, REAL32, 0, 1),
            _p(pre + "FLTT", filt_hz, REAL32, 0, 200), _p(pre + "FLTE", 0.0, REAL32, 0, 200),
            _p(pre + "FLTD", filt_hz, REAL32, 0, 200)]


# The ArduSub defaults (ArduSub 4.5 Parameters.cpp, AC_AttitudeControl_Sub, AC_PosControl_Sub,
# AC_WPNav, GCS stream rates); see ../shared/notes/ardusub-interface.md and physics-control.md s.6.
PARAM_SPECS: tuple[ParamSpec, ...] = tuple([
    _p("SYSID_THISMAV", 1, INT16, 1, 255),
    _p("SYSID_MYGCS", 255, INT16, 1, 255),
    _p("FRAME_CONFIG", 1, INT8, 0, 7),
    _p("ARMING_CHECK", 1, INT32, 0, 2**31 - 1),
    _p("FS_GCS_ENABLE", 2, INT8, 0, 4),
    _p("FS_GCS_TIMEOUT", 5.0, REAL32, 0.1, 120),
    _p("FS_PILOT_INPUT", 2, INT8, 0, 2),
    _p("FS_PILOT_TIMEOUT", 3.0, REAL32, 0.1, 3.0),
    _p("BATT_MONITOR", 4, INT8, 0, 30),
    _p("BATT_CAPACITY", 18000, INT32, 0, 10**7),
    _p("BATT_LOW_VOLT", 10.5, REAL32, 0, 100),
    _p("BATT_LOW_MAH", 0, INT32, 0, 10**7),
    _p("BATT_CRT_VOLT", 0, REAL32, 0, 100),
    _p("BATT_FS_LOW_ACT", 0, INT8, 0, 3),
    _p("BATT_FS_CRT_ACT", 0, INT8, 0, 3),
    _p("BATT_ARM_VOLT", 0, REAL32, 0, 100),
    _p("SURFACE_DEPTH", -10, INT16, -100, 0),
    _p("WPNAV_SPEED", 100, REAL32, 10, 2000),
    _p("WPNAV_RADIUS", 200, REAL32, 5, 1000),
    _p("WPNAV_SPEED_UP", 250, REAL32, 10, 1000),
    _p("WPNAV_SPEED_DN", 150, REAL32, 10, 500),
    _p("WPNAV_ACCEL", 250, REAL32, 50, 500),
    _p("WPNAV_ACCEL_Z", 100, REAL32, 50, 500),
    _p("PILOT_SPEED_UP", 100, INT16, 20, 500),
    _p("PILOT_SPEED_DN", 0, INT16, 0, 500),
    _p("PILOT_SPEED", 200, INT16, 20, 500),
    _p("PILOT_ACCEL_Z", 100, INT16, 50, 500),
    _p("JS_GAIN_DEFAULT", 0.5, REAL32, 0.1, 1.0),
    _p("JS_THR_GAIN", 1.0, REAL32, 0.5, 4.0),
    _p("MIS_RESTART", 0, INT8, 0, 1),
    _p("ANGLE_MAX", 3000, INT16, 1000, 8000),
    _p("ATC_ANG_RLL_P", 6.0, REAL32, 0, 12),
    _p("ATC_ANG_PIT_P", 6.0, REAL32, 0, 12),
    _p("ATC_ANG_YAW_P", 6.0, REAL32, 0, 12),
    *_rate_pid("RLL", 0.135, 0.090, 0.0036, 0.444, 30.0),
    *_rate_pid("PIT", 0.135, 0.090, 0.0036, 0.444, 30.0),
    *_rate_pid("YAW", 0.180, 0.018, 0.0, 0.222, 5.0),
    _p("PSC_POSZ_P", 3.0, REAL32, 0, 10),
    _p("PSC_VELZ_P", 8.0, REAL32, 0, 20),
    _p("PSC_ACCZ_P", 0.5, REAL32, 0, 3),
    _p("PSC_ACCZ_I", 0.1, REAL32, 0, 3),
    _p("PSC_ACCZ_IMAX", 100, REAL32, 0, 1000),
    _p("PSC_POSXY_P", 2.0, REAL32, 0, 5),
    _p("PSC_VELXY_P", 4.0, REAL32, 0, 6),
    _p("PSC_VELXY_I", 1.0, REAL32, 0, 10),
    _p("PSC_VELXY_D", 0.0, REAL32, 0, 1),
    _p("PSC_VELXY_IMAX", 1000, REAL32, 0, 4500),
    _p("PSC_VELXY_FF", 3.5, REAL32, 0, 10),
    _p("PSC_VELXY_FLTE", 5.0, REAL32, 0, 100),
    _p("PSC_VELXY_FLTD", 5.0, REAL32, 0, 100),
    _p("MOT_PWM_MIN", 1100, INT16, 800, 2200),
    _p("MOT_PWM_MAX", 1900, INT16, 800, 2200),
    # Stream rates (Hz) of the one telemetry channel; ArduSub 4.5 names them SRn_* (4.7: MAVn_*).
    _p("SR0_RAW_SENS", 2, INT16, 0, 50),
    _p("SR0_EXT_STAT", 2, INT16, 0, 50),
    _p("SR0_RC_CHAN", 2, INT16, 0, 50),
    _p("SR0_RAW_CTRL", 0, INT16, 0, 50),
    _p("SR0_POSITION", 3, INT16, 0, 50),
    _p("SR0_EXTRA1", 10, INT16, 0, 50),
    _p("SR0_EXTRA2", 10, INT16, 0, 50),
    _p("SR0_EXTRA3", 3, INT16, 0, 50),
    _p("SR0_PARAMS", 0, INT16, 0, 50),
])


class Params:
    """The parameter table: ordered (the index of PARAM_VALUE), typed, range-checked.

    ``on_change(name, value)`` callbacks run after a successful :meth:`set`.
    """

    def __init__(self, specs: Iterable[ParamSpec] = PARAM_SPECS, *, overrides: dict[str, float] | None = None) -> None:
        self._specs = {s.name: s for s in specs}
        self._names = list(self._specs)
        self._values = {s.name: s.default for s in self._specs.values()}
        self._listeners: list[Callable[[str, float], None]] = []
        #: Name -> value, live and read-only: the per-step paths index it directly (a C-level
        #: lookup; ``params[name]`` is a Python method call, ~0.1 us, and they make ~20 a step).
        self.values: Mapping[str, float] = MappingProxyType(self._values)
        for name, value in (overrides or {}).items():
            self.set(name, value)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __contains__(self, name: str) -> bool:
        return name in self._values

    def __len__(self) -> int:
        return len(self._names)

    def names(self) -> list[str]:
        return list(self._names)

    def index_of(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def subscribe(self, callback: Callable[[str, float], None]) -> None:
        self._listeners.append(callback)

    def set(self, name: str, value: float) -> bool:
        """Set a value (clamped to the range, rounded for integer types). False if unknown or NaN."""
        spec = self._specs.get(name)
        if spec is None or value is None or not math.isfinite(float(value)):
            return False
        v = min(max(float(value), spec.minimum), spec.maximum)
        if spec.ptype != REAL32:
            v = float(round(v))
        self._values[name] = v
        for cb in self._listeners:
            cb(name, v)
        return True

    def as_dict(self) -> dict[str, float]:
        return dict(self._values)


def read_param_file(path: str | Path, *, known: Container[str] | None = None,
                    warnings: list[str] | None = None) -> dict[str, float]:
    """Read a ``.parm`` file into {NAME: value}; raises :class:`ParamFileError` on a bad line.

    With ``known``, a name not in it is left out and, as ArduPilot ("Ignored unknown param NAME in
    defaults file FILE"), noted in ``warnings`` as ``FILE:LINE: ignored unknown param NAME``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParamFileError(f"cannot read parameter file {p}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ParamFileError(f"cannot read parameter file {p}: not a text file (NAME VALUE lines)") from None
    values: dict[str, float] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) < 2:
            raise ParamFileError(f"{p}:{lineno}: expected 'NAME VALUE', got {raw.strip()!r}")
        try:
            value = float(parts[1])
        except ValueError:
            raise ParamFileError(f"{p}:{lineno}: value of {parts[0]} is not a number: {parts[1]!r}") from None
        if not math.isfinite(value):
            raise ParamFileError(f"{p}:{lineno}: value of {parts[0]} is not finite")
        if known is not None and parts[0] not in known:
            if warnings is not None:
                warnings.append(f"{p}:{lineno}: ignored unknown param {parts[0]}")
            continue
        values[parts[0]] = value
    return values


def write_param_file(path: str | Path, params: Params) -> None:
    """Write every parameter as ``NAME VALUE`` (atomically: temp file + rename)."""
    p = Path(path)
    lines = []
    for name in params.names():
        v = params[name]
        lines.append(f"{name} {int(v) if params.spec(name).ptype != REAL32 else format(v, '.7g')}")
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, p)
