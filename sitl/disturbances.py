"""Disturbances the emulator can put on the vehicle, as a public interface: what a mission file's
``[disturbances]`` table, ``companion-sitl``'s flags and the control bench set.

* **current**: the horizontal water current's mean (north, east m/s), and optionally its
  Gauss-Markov standard deviation (m/s) and time constant (s) (:mod:`sitl.environment`); a step
  sets the mean and the present value at once.
* **tether**: a straight, neutrally buoyant line from a surface anchor to an attachment point on
  the hull, dragged by the water moving relative to it (:class:`Tether`; the model is
  :func:`sitl.kernel.disturbance_wrench`): a force at the attachment point and its moment.
* **payload**: a net buoyancy change: ``payload_kg`` of extra weight in water (a 0.5 kg payload
  picked up; negative: dropped) at the centre of gravity. Its inertia is left out (0.5 kg against
  the Heavy's 32 kg heave inertia with added mass).
* **centre of pressure**: the hull's drag acting at ``cop_offset_m`` (body x fwd, y right, z down,
  m) instead of the body origin: the moment of an asymmetric hull (a sensor on one side) in a
  relative flow, e.g. yaw N = -y_cop X_drag in cruise.

All act on the compiled plant (the kernel's state array), not on a Python copy; ``steps`` change
them at given vehicle times (:class:`DisturbanceStep`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

from sitl.errors import SimulationError

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class Tether:
    """A tether from the surface to the vehicle (SI units).

    anchor_ne_m: its surface end in the simulation's local frame (north, east m); None = straight
    above the vehicle's start. diameter_m: 7.6 mm, Blue Robotics' Fathom tether. drag_coefficient:
    1.2, a cylinder in cross flow (subcritical Reynolds number). length_m: wetted length (m); while
    shorter than the straight line to the vehicle the straight line is used (a taut tether).
    attach_body_m: the attachment point (body, m): the Heavy's penetrators at the rear top.
    """

    anchor_ne_m: Vec2 | None = None
    diameter_m: float = 0.0076
    drag_coefficient: float = 1.2
    length_m: float = 0.0
    attach_body_m: Vec3 = (-0.2, 0.0, -0.1)

    def __post_init__(self) -> None:
        if self.anchor_ne_m is not None:
            _finite("tether anchor_ne_m", self.anchor_ne_m, 2)
        for name in ("diameter_m", "drag_coefficient", "length_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise SimulationError(f"tether {name} must be a finite number >= 0, got {v!r}")
        _finite("tether attach_body_m", self.attach_body_m, 3)


@dataclass(frozen=True, kw_only=True)
class Disturbances:
    """The disturbances in force (None fields: leave as they are when applied as a change)."""

    current_ne_m_s: Vec2 | None = None
    current_std_m_s: float | None = None
    current_time_constant_s: float | None = None
    payload_kg: float | None = None
    cop_offset_m: Vec3 | None = None
    tether: Tether | bool | None = None  # False: detach

    def __post_init__(self) -> None:
        if self.current_ne_m_s is not None:
            _finite("current_ne_m_s", self.current_ne_m_s, 2)
        if self.current_std_m_s is not None and not (math.isfinite(self.current_std_m_s)
                                                     and self.current_std_m_s >= 0.0):
            raise SimulationError(f"current_std_m_s must be >= 0, got {self.current_std_m_s!r}")
        if self.current_time_constant_s is not None and not (math.isfinite(self.current_time_constant_s)
                                                             and self.current_time_constant_s > 0.0):
            raise SimulationError(f"current_time_constant_s must be > 0, got {self.current_time_constant_s!r}")
        if self.payload_kg is not None and not math.isfinite(self.payload_kg):
            raise SimulationError(f"payload_kg must be finite, got {self.payload_kg!r}")
        if self.cop_offset_m is not None:
            _finite("cop_offset_m", self.cop_offset_m, 3)
        if self.tether is True:
            object.__setattr__(self, "tether", Tether())


@dataclass(frozen=True, kw_only=True)
class DisturbanceStep:
    """``change`` applied once the vehicle's clock reaches ``at_s`` (s since boot)."""

    at_s: float
    change: Disturbances

    def __post_init__(self) -> None:
        if not (math.isfinite(self.at_s) and self.at_s >= 0.0):
            raise SimulationError(f"a disturbance step's at_s must be >= 0 s, got {self.at_s!r}")


def _finite(name: str, value: Any, n: int) -> None:
    try:
        ok = len(value) == n and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                                     for x in value)
    except TypeError:
        ok = False
    if not ok:
        raise SimulationError(f"{name} must be {n} finite numbers, got {value!r}")


_VECTORS = {"current_ne_m_s": 2, "cop_offset_m": 3}
_TETHER_VECTORS = {"anchor_ne_m": 2, "attach_body_m": 3}


def from_mapping(table: Mapping[str, Any], where: str = "disturbances") -> tuple[Disturbances, tuple[DisturbanceStep, ...]]:
    """A mission file's ``[disturbances]`` table (or the same keys from the command line):
    the disturbances from the start and the ``step`` list (``[[disturbances.step]]`` with ``at_s``
    and any of the same keys). Unknown keys and wrong types are one-line :class:`SimulationError`."""
    if not isinstance(table, Mapping):
        raise SimulationError(f"{where} must be a table")
    table = dict(table)
    steps_raw = table.pop("step", [])
    start = _disturbances(table, where)
    if not isinstance(steps_raw, list):
        raise SimulationError(f"{where}.step must be a list of tables ([[disturbances.step]])")
    steps = []
    for i, raw in enumerate(steps_raw):
        if not isinstance(raw, Mapping) or "at_s" not in raw:
            raise SimulationError(f"{where}.step[{i}] must be a table with 'at_s'")
        raw = dict(raw)
        at = raw.pop("at_s")
        if isinstance(at, bool) or not isinstance(at, (int, float)):
            raise SimulationError(f"{where}.step[{i}].at_s must be a number, got {at!r}")
        steps.append(DisturbanceStep(at_s=float(at), change=_disturbances(raw, f"{where}.step[{i}]")))
    return start, tuple(sorted(steps, key=lambda s: s.at_s))


def _disturbances(table: dict, where: str) -> Disturbances:
    known = {f.name for f in fields(Disturbances)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise SimulationError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    kw: dict[str, Any] = {}
    for key, value in table.items():
        if key == "tether":
            kw[key] = _tether(value, f"{where}.tether")
        elif key in _VECTORS:
            kw[key] = _vector(value, _VECTORS[key], f"{where}.{key}")
        else:
            kw[key] = _scalar(value, f"{where}.{key}")
    try:
        return Disturbances(**kw)
    except SimulationError as exc:
        raise SimulationError(f"{where}: {exc}") from None


def _tether(value: Any, where: str) -> Tether | bool:
    if isinstance(value, bool):
        return Tether() if value else False
    if not isinstance(value, Mapping):
        raise SimulationError(f"{where} must be true, false or a table")
    known = {f.name for f in fields(Tether)}
    unknown = sorted(set(value) - known)
    if unknown:
        raise SimulationError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    kw = {k: (_vector(v, _TETHER_VECTORS[k], f"{where}.{k}") if k in _TETHER_VECTORS else _scalar(v, f"{where}.{k}"))
          for k, v in value.items()}
    try:
        return Tether(**kw)
    except SimulationError as exc:
        raise SimulationError(f"{where}: {exc}") from None


def _scalar(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SimulationError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _vector(value: Any, n: int, where: str) -> tuple[float, ...]:
    if isinstance(value, str):
        value = value.split(",")
        try:
            value = [float(x) for x in value]
        except ValueError:
            raise SimulationError(f"{where} must be {n} comma-separated numbers") from None
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise SimulationError(f"{where} must be {n} numbers, got {value!r}")
    return tuple(_scalar(x, where) for x in value)


def parse_assignment(text: str, where: str = "--disturb") -> dict[str, Any]:
    """``KEY=VALUE`` from the command line (``payload_kg=0.5``, ``current_ne_m_s=0.3,0``,
    ``cop_offset_m=0,0.02,0``, ``tether=true``): one entry of a disturbances table."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key:
        raise SimulationError(f"{where} expects KEY=VALUE, got {text!r}")
    if key == "tether":
        if raw.lower() in ("true", "on", "1"):
            return {key: True}
        if raw.lower() in ("false", "off", "0"):
            return {key: False}
        raise SimulationError(f"{where}: tether=true or tether=false, got {raw!r}")
    if key in _VECTORS:
        return {key: raw}
    try:
        return {key: float(raw)}
    except ValueError:
        raise SimulationError(f"{where}: {key} must be a number, got {raw!r}") from None


def merge(base: Disturbances, change: Disturbances) -> Disturbances:
    """``base`` with ``change``'s set fields."""
    return replace(base, **{f.name: getattr(change, f.name) for f in fields(Disturbances)
                            if getattr(change, f.name) is not None})
