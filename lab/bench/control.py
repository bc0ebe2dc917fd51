"""``companion bench control``: PID vs linear ADRC vs nonlinear ADRC on depth and yaw, in the emulator.

Each run: the in-process :class:`sitl.emulator.Emulator` (BlueROV2 Heavy, same seed for every
controller) in MANUAL, armed; the controllers under test close yaw, depth, roll and pitch at
50 Hz from the emulator's own ATTITUDE and VFR_HUD telemetry (requested at 50 Hz) and send
RC_CHANNELS_OVERRIDE as ArduSub's MANUAL mode reads it, under system id 255 (SYSID_MYGCS); both
directions go through MAVLink bytes. The same controller kind runs on all four axes.

Scenario per axis (``depth``, ``yaw``): settle at 2 m depth on the start heading; at
``STEP_AT_S`` a step (1 m deeper, or 30 degrees to starboard) measured for ``WINDOW_S``; then a
hold window (for yaw: ``WINDOW_S`` into a cruise at ``CRUISE_EFFORT`` forward, then the window);
then a 0.3 m/s water current switched on (down for depth, from the beam for yaw), measured for
``WINDOW_S``.
Efforts pass a deadband inverse on the horizontal thrusters (``DEADBAND_EFFORT``) for all alike.
Figures: 10-90 % rise time, overshoot (% of the step), 2 % settling time, IAE (integral of |reference - measurement|, the
commanded step as reference) over each window and over the window before the current (the loop's
own noise and hunting), and the controllers' cost (us per 4-axis step, median; includes the deadband
inverse and building the override). ``pid`` is designed on the ADRCs' model and bandwidth
(:meth:`PID.for_axis`); ``pid_ardusub`` (ArduSub's default gains in the same loop) is shown beside.
Targets: ADRC's IAE under the current step >= 30 % below PID's on depth and on yaw, < 100 us/step.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import dataclass, field

from companion.argtypes import non_negative_float
from companion.control import AXES, PID, AxisPlant, make_controller, plant_from_vehicle
from companion.control.controller import Controller, wrap_pi
from companion.control.deadband import deadband_inverse
from companion.control.plant import AXIS_EFFORT
from companion.control.rc_override import AxisEfforts, override_channels
from companion.errors import UsageError
from lab.errors import HarnessError
from sitl.disturbances import Disturbances

CONTROL_HZ = 50.0
SETTLE_DEPTH_M = 2.0
STEP_AT_S = 20.0
WINDOW_S = 20.0
DEPTH_STEP_M = 1.0
YAW_STEP_RAD = math.radians(30.0)
CURRENT_M_S = 0.3
CRUISE_EFFORT = 0.4
GCS_SYSID, GCS_COMPID = 255, 190
# Deadband inverse on the horizontal thrusters (yaw, forward, lateral) for every controller alike:
# the T200 deadband at the full 16.8 V pack is +-28 us = 0.07 effort. Without it every loop with
# integral action hunts in yaw at rest (N_r = 0 in the preset); the vertical group is left alone
# (its loops hold without it and the ramp's high local gain made roll chatter).
DEADBAND_EFFORT = 0.07
DEADBAND_RAMP = 0.01
TARGET_IAE_REDUCTION = 0.30
TARGET_LOOP_US = 100.0
KINDS = ("pid", "ladrc", "nladrc")
#: shown beside them: ArduSub's own default gains in the same loop (PID.ardusub)
EXTRA_KINDS = ("pid_ardusub",)
BENCH_AXES = ("depth", "yaw")


def emulator_plants(vehicle: str = "bluerov2-heavy", voltage_v: float = 14.8) -> dict[str, AxisPlant]:
    """The four axis models of an emulator preset: its mass matrix, mixer and T200 curves at
    ``voltage_v`` (the pack's nominal 4S voltage by default)."""
    from sitl.thrusters import mix, pwm_to_thrust
    from sitl.vehicle import preset

    vp = preset(vehicle)
    alloc = vp.allocation()
    signs = vp.propeller_sign_array

    def wrench(efforts):
        return alloc @ pwm_to_thrust(mix(*efforts, frame=vp.frame), voltage_v, signs)

    return plant_from_vehicle(vp, wrench)


@dataclass
class Trace:
    """Samples at the control rate: time (s), commanded reference and measurement per axis."""

    t: list[float] = field(default_factory=list)
    reference: dict[str, list[float]] = field(default_factory=lambda: {a: [] for a in AXES})
    measurement: dict[str, list[float]] = field(default_factory=lambda: {a: [] for a in AXES})
    output: dict[str, list[float]] = field(default_factory=lambda: {a: [] for a in AXES})
    disturbance: dict[str, list[float]] = field(default_factory=lambda: {a: [] for a in AXES})
    loop_s: list[float] = field(default_factory=list)


class EmulatorLoop:
    """The emulator in MANUAL with controllers closing yaw, depth, roll and pitch over MAVLink bytes."""

    def __init__(self, controllers: dict[str, Controller], *, seed: int = 0, vehicle: str = "bluerov2-heavy",
                 control_hz: float = CONTROL_HZ, deadband: float = DEADBAND_EFFORT,
                 deadband_ramp: float = DEADBAND_RAMP) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        from sitl.emulator import Emulator, EmulatorConfig

        self.mavlink = mavlink
        self.emu = Emulator(EmulatorConfig(vehicle=vehicle, seed=seed))
        self.controllers = controllers
        self.every = max(1, round(self.emu.config.control_hz / control_hz))
        self.dt = self.every / self.emu.config.control_hz
        self._to_vehicle = mavlink.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self._vehicle_rx = mavlink.MAVLink(None)
        self._from_vehicle = mavlink.MAVLink(None, srcSystem=self.emu.ap.sysid, srcComponent=1)
        self._gcs_rx = mavlink.MAVLink(None)
        self._steps = 0
        self.attitude = None
        self.depth_m: float | None = None
        self.forward = 0.0
        self.deadband = deadband
        self.ramp = deadband_ramp
        self.trace = Trace()
        interval_us = 1e6 / control_hz
        for mid in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_VFR_HUD):
            self.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid,
                                                           interval_us, 0, 0, 0, 0, 0))
        self.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0,
                                                       0, 0, 0))
        if not self.emu.ap.armed:
            raise HarnessError("emulator refused to arm")
        while self.attitude is None or self.depth_m is None:
            self._step_vehicle()

    @property
    def time_s(self) -> float:
        return self.emu.time_s

    def send(self, msg) -> None:
        """Companion -> vehicle through bytes; replies are read like telemetry."""
        for m in self._vehicle_rx.parse_buffer(msg.pack(self._to_vehicle)) or []:
            self._receive(self.emu.handle(m))

    def _receive(self, msgs) -> None:
        for msg in msgs:
            for m in self._gcs_rx.parse_buffer(msg.pack(self._from_vehicle)) or []:
                kind = m.get_type()
                if kind == "ATTITUDE":
                    self.attitude = m
                elif kind == "VFR_HUD":
                    self.depth_m = -m.alt

    def _step_vehicle(self) -> None:
        self._receive(self.emu.step())

    def measurements(self) -> dict[str, float]:
        a = self.attitude
        return {"yaw": a.yaw, "roll": a.roll, "pitch": a.pitch, "depth": self.depth_m}

    def reset_controllers(self) -> None:
        for axis, c in self.controllers.items():
            c.reset(self.measurements()[axis])

    def disturb(self, change) -> None:
        """Change the emulator's disturbances now (:class:`sitl.disturbances.Disturbances`)."""
        self.emu.disturb(change)

    def run_until(self, t_end_s: float, references: dict[str, float]) -> None:
        """Run the closed loop until ``t_end_s`` (vehicle time) holding ``references``."""
        while self.emu.time_s < t_end_s - 1e-9:
            if self._steps % self.every == 0:
                meas = self.measurements()
                t0 = time.perf_counter()
                efforts = {"forward": self.forward}
                outs = {}
                for axis, c in self.controllers.items():
                    outs[axis] = u = c.update(references[axis], meas[axis], self.dt)
                    name, sign = AXIS_EFFORT[axis]
                    efforts[name] = sign * u
                if self.deadband:
                    efforts = deadband_inverse(efforts, self.deadband, self.ramp)
                channels = override_channels(AxisEfforts(**efforts))
                tr = self.trace
                tr.loop_s.append(time.perf_counter() - t0)
                self.send(self.mavlink.MAVLink_rc_channels_override_message(self.emu.ap.sysid, 1, *channels))
                tr.t.append(self.emu.time_s)
                for axis in AXES:
                    tr.reference[axis].append(references[axis])
                    tr.measurement[axis].append(meas[axis])
                    c = self.controllers.get(axis)
                    tr.output[axis].append(outs.get(axis, 0.0))
                    tr.disturbance[axis].append(c.disturbance if c is not None else 0.0)
            self._step_vehicle()
            self._steps += 1


def step_metrics(t, y, start_value: float, target: float, t0: float, window_s: float, *, angle: bool = False) -> dict:
    """Rise (10-90 %), overshoot (% of the step), 2 % settling time and IAE of a step at ``t0``."""
    step = target - start_value
    sel = [(ti - t0, yi) for ti, yi in zip(t, y) if t0 <= ti < t0 + window_s]
    dt = sel[1][0] - sel[0][0]
    frac = [((wrap_pi(yi - start_value) if angle else yi - start_value) / step) for _, yi in sel]
    err = [abs(wrap_pi(target - yi) if angle else target - yi) for _, yi in sel]
    t10 = next((ti for (ti, _), f in zip(sel, frac) if f >= 0.1), math.nan)
    t90 = next((ti for (ti, _), f in zip(sel, frac) if f >= 0.9), math.nan)
    settle = 0.0
    for (ti, _), f in zip(sel, frac):
        if abs(f - 1.0) > 0.02:
            settle = ti + dt
    if settle >= window_s:
        settle = math.nan
    return {"rise_s": t90 - t10, "overshoot_pct": max(0.0, (max(frac) - 1.0) * 100.0), "settling_s": settle,
            "iae_step": sum(err) * dt}


def iae(t, y, target: float, t0: float, window_s: float, *, angle: bool = False) -> float:
    sel = [(ti, yi) for ti, yi in zip(t, y) if t0 <= ti < t0 + window_s]
    dt = sel[1][0] - sel[0][0]
    return sum(abs(wrap_pi(target - yi) if angle else target - yi) for _, yi in sel) * dt


def controller(kind: str, axis: str, plant: AxisPlant, **overrides) -> Controller:
    if kind == "pid_ardusub":
        return PID.ardusub(axis, plant, **overrides)
    return make_controller(kind, axis, plant, **overrides)


def run_axis(axis: str, kind: str, *, seed: int = 0, vehicle: str = "bluerov2-heavy",
             plants: dict[str, AxisPlant] | None = None, deadband: float = DEADBAND_EFFORT,
             current_m_s: float = CURRENT_M_S, **overrides) -> tuple[dict, Trace]:
    """One scenario (see the module docstring) for ``axis`` with controller ``kind`` on all axes;
    ``overrides`` maps an axis to gain fields replacing the defaults (for tuning)."""
    plants = plants or emulator_plants(vehicle)
    loop = EmulatorLoop({a: controller(kind, a, plants[a], **overrides.get(a, {})) for a in AXES}, seed=seed,
                        vehicle=vehicle, deadband=deadband)
    loop.reset_controllers()
    heading = loop.measurements()["yaw"]
    refs = {"depth": SETTLE_DEPTH_M, "yaw": heading, "roll": 0.0, "pitch": 0.0}
    loop.run_until(STEP_AT_S, refs)
    if axis == "depth":
        start, target = SETTLE_DEPTH_M, SETTLE_DEPTH_M + DEPTH_STEP_M
        refs["depth"] = target
    else:
        start, target = heading, wrap_pi(heading + YAW_STEP_RAD)
        refs["yaw"] = target
    loop.run_until(STEP_AT_S + WINDOW_S, refs)
    if axis == "depth":
        loop.run_until(STEP_AT_S + 2 * WINDOW_S, refs)  # the hold window before the current
        loop.emu.sim.set_current(0.0, 0.0, current_m_s)
    else:
        loop.forward = CRUISE_EFFORT
        loop.run_until(STEP_AT_S + 3 * WINDOW_S, refs)  # into the cruise, then its window before the current
        beam = target + math.pi / 2.0
        loop.disturb(Disturbances(current_ne_m_s=(current_m_s * math.cos(beam), current_m_s * math.sin(beam))))
    t_current = loop.time_s
    loop.run_until(t_current + WINDOW_S, refs)
    tr = loop.trace
    angle = axis == "yaw"
    m = step_metrics(tr.t, tr.measurement[axis], start, target, STEP_AT_S, WINDOW_S, angle=angle)
    m["iae_current_step"] = iae(tr.t, tr.measurement[axis], target, t_current, WINDOW_S, angle=angle)
    # the same-length window just before the current: what the loop's noise and hunting alone cost
    m["iae_before_current"] = iae(tr.t, tr.measurement[axis], target, t_current - WINDOW_S, WINDOW_S, angle=angle)
    loops = sorted(tr.loop_s)
    m["loop_us"] = loops[len(loops) // 2] * 1e6
    return m, tr


def measure(seed: int = 0, vehicle: str = "bluerov2-heavy", *, deadband: float = DEADBAND_EFFORT,
            current_m_s: float = CURRENT_M_S) -> dict:
    plants = emulator_plants(vehicle)
    out: dict = {}
    for axis in BENCH_AXES:
        out[axis] = {}
        for kind in KINDS + EXTRA_KINDS:
            m, _ = run_axis(axis, kind, seed=seed, vehicle=vehicle, plants=plants, deadband=deadband,
                            current_m_s=current_m_s)
            out[axis][kind] = {k: (round(v, 4) if math.isfinite(v) else None) for k, v in m.items()}
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("control", help="PID vs linear/nonlinear ADRC on depth and yaw in the emulator")
    p.add_argument("--seed", type=int, default=0, help="emulator seed, the same for every controller (default 0)")
    p.add_argument("--vehicle", default="bluerov2-heavy")
    p.add_argument("--current", type=non_negative_float, default=CURRENT_M_S,
                   help=f"current step (m/s, default {CURRENT_M_S:g})")
    p.add_argument("--deadband", type=non_negative_float, default=DEADBAND_EFFORT,
                   help=f"horizontal thruster deadband inverse (effort, default {DEADBAND_EFFORT:g}; 0 = off)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sitl.vehicle import preset

    preset(args.vehicle)  # an unknown preset: one-line error before anything runs
    if args.deadband >= 1.0:
        raise UsageError(f"--deadband is an effort below 1, got {args.deadband:g}")
    r = measure(args.seed, args.vehicle, deadband=args.deadband, current_m_s=args.current)
    if args.json:
        print(json.dumps(r))
        return 0
    load = os.getloadavg()[0]
    print(f"control bench ({args.vehicle}, seed {args.seed}, {CONTROL_HZ:g} Hz over MAVLink, MANUAL + "
          f"RC_CHANNELS_OVERRIDE, deadband inverse {args.deadband:g}; 1-min load average {load:.1f} on "
          f"{os.cpu_count()} CPUs)")
    fmt = "  {:<12}{:>8}{:>11}{:>11}{:>10}{:>20}{:>13}{:>9}"
    for axis in BENCH_AXES:
        unit = "m s" if axis == "depth" else "rad s"
        step = f"{DEPTH_STEP_M:g} m" if axis == "depth" else f"{math.degrees(YAW_STEP_RAD):g} deg"
        print(f"{axis}: step {step}, then a {args.current:g} m/s current step; IAE in {unit}")
        print(fmt.format("", "rise_s", "overshoot%", "settling_s", "iae_step", "iae_before_current",
                         "iae_current", "loop_us"))
        for kind in KINDS + EXTRA_KINDS:
            m = r[axis][kind]
            cells = ["-" if m[k] is None else f"{m[k]:.3f}" for k in
                     ("rise_s", "overshoot_pct", "settling_s", "iae_step", "iae_before_current", "iae_current_step")]
            print(fmt.format(kind, *cells, f"{m['loop_us']:.1f}"))
        pid = r[axis]["pid"]["iae_current_step"]
        for kind in ("ladrc", "nladrc"):
            red = 1.0 - r[axis][kind]["iae_current_step"] / pid if pid else math.nan
            ok = "ok" if red >= TARGET_IAE_REDUCTION else "BELOW TARGET"
            word = "lower" if red >= 0 else "HIGHER"
            print(f"  {kind} vs pid under the current: IAE {abs(red) * 100:.0f} % {word} (target >= "
                  f"{TARGET_IAE_REDUCTION * 100:.0f} %: {ok})")
    worst = max(r[a][k]["loop_us"] for a in BENCH_AXES for k in KINDS)
    print(f"  controller cost: worst median {worst:.1f} us per 4-axis step (target < {TARGET_LOOP_US:.0f} us: "
          f"{'ok' if worst < TARGET_LOOP_US else 'ABOVE TARGET'})")
    return 0
