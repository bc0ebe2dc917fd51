"""Battery pack: open-circuit voltage vs state of charge, internal-resistance sag, charge and energy.

Default: Blue Robotics 4S 18 Ah Li-ion pack, 16.8 V full .. 12.0 V empty, 14.8 V nominal (266 Wh).
The open-circuit curve is a typical Li-ion per-cell curve scaled by the cell count. The internal
resistance (pack + wiring) is an assumption (no datasheet value was found); 15 mOhm sags the pack by
~1.3 V at the ~90 A a BlueROV2 Heavy draws at full forward thrust.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass


from sitl.errors import SimulationError

#: Per-cell open-circuit voltage (V) at state of charge 0, 0.05, 0.1, ... 1.0 (Li-ion, 3.0..4.2 V).
CELL_OCV_SOC = (0.0, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.00)
CELL_OCV_V = (3.00, 3.30, 3.45, 3.55, 3.62, 3.68, 3.74, 3.80, 3.88, 3.97, 4.07, 4.20)


@dataclass(frozen=True, kw_only=True)
class BatteryParams:
    """Pack parameters: ``cells`` in series, capacity in Ah, internal resistance in ohm."""

    cells: int = 4
    capacity_ah: float = 18.0
    internal_resistance_ohm: float = 0.015
    initial_soc: float = 1.0

    def __post_init__(self) -> None:
        if self.cells < 1:
            raise SimulationError(f"battery needs at least one cell, got {self.cells}")
        if not self.capacity_ah > 0:
            raise SimulationError(f"battery capacity must be positive, got {self.capacity_ah} Ah")
        if not self.internal_resistance_ohm > 0:
            raise SimulationError(f"battery internal resistance must be positive, got {self.internal_resistance_ohm} ohm")
        if not 0.0 <= self.initial_soc <= 1.0:
            raise SimulationError(f"battery initial state of charge must be within 0..1, got {self.initial_soc}")

    @property
    def full_voltage_v(self) -> float:
        return self.cells * CELL_OCV_V[-1]

    @property
    def empty_voltage_v(self) -> float:
        return self.cells * CELL_OCV_V[0]


@dataclass(frozen=True, kw_only=True)
class BatteryState:
    """Battery at one instant: terminal voltage (V), load current (A), charge used (mAh),
    energy delivered to the load (Wh), remaining charge (percent of capacity)."""

    voltage_v: float
    current_a: float = 0.0
    consumed_mah: float = 0.0
    consumed_wh: float = 0.0
    remaining_pct: float = 100.0

    @property
    def soc(self) -> float:
        """State of charge, 0..1."""
        return self.remaining_pct / 100.0


def interp(x: float, xp: tuple[float, ...], fp: tuple[float, ...]) -> float:
    """``numpy.interp`` for one float on short increasing tables, with numpy's exact arithmetic
    (a tenth of its call overhead on tuples: the battery steps at 40 Hz)."""
    if x < xp[0]:
        return float(fp[0])
    j = bisect.bisect_right(xp, x) - 1
    if j >= len(xp) - 1:
        return float(fp[-1])
    if xp[j] == x:
        return float(fp[j])
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return slope * (x - xp[j]) + fp[j]


def open_circuit_voltage(soc: float, params: BatteryParams) -> float:
    """Open-circuit pack voltage (V) at state of charge ``soc`` (0..1, clipped)."""
    return params.cells * interp(soc, CELL_OCV_SOC, CELL_OCV_V)


def initial_state(params: BatteryParams) -> BatteryState:
    """A rested pack at ``params.initial_soc``."""
    return BatteryState(voltage_v=open_circuit_voltage(params.initial_soc, params),
                        remaining_pct=100.0 * params.initial_soc)


def load_current(voc_v: float, power_w: float, resistance_ohm: float) -> float:
    """Current (A) that delivers ``power_w`` to the load: P = (Voc - I R) I, smaller root.

    Beyond the pack's maximum deliverable power Voc^2 / 4R the current is that of maximum power.
    """
    if power_w <= 0.0:
        return 0.0
    disc = voc_v * voc_v - 4.0 * resistance_ohm * power_w
    if disc < 0.0:
        disc = 0.0
    return (voc_v - math.sqrt(disc)) / (2.0 * resistance_ohm)


def step(state: BatteryState, power_w: float, dt_s: float, params: BatteryParams = BatteryParams()) -> BatteryState:
    """Draw ``power_w`` (W, electrical load: thrusters + hotel) for ``dt_s`` seconds.

    Charge (mAh) integrates the current, energy (Wh) integrates the load power; the terminal voltage
    is V = Voc(soc) - I R with the state of charge after the step. An empty pack stays at 0 %.
    """
    soc = state.remaining_pct / 100.0
    voc = open_circuit_voltage(soc, params)
    current = load_current(voc, power_w, params.internal_resistance_ohm)
    delivered_w = (voc - current * params.internal_resistance_ohm) * current if power_w > 0 else 0.0
    consumed_mah = state.consumed_mah + current * dt_s / 3.6
    consumed_wh = state.consumed_wh + delivered_w * dt_s / 3600.0
    soc_new = params.initial_soc - consumed_mah / (1000.0 * params.capacity_ah)
    soc_new = 0.0 if soc_new < 0.0 else soc_new
    voc_new = open_circuit_voltage(soc_new, params)
    voltage = voc_new - current * params.internal_resistance_ohm
    return BatteryState(voltage_v=voltage, current_a=current, consumed_mah=consumed_mah,
                        consumed_wh=consumed_wh, remaining_pct=100.0 * soc_new)
