"""``companion bench control``: PID, linear ADRC and nonlinear ADRC designed at equal robustness
on depth and yaw, flown in the emulator under real disturbances, beside ArduSub's own controllers.

1. **Identify** each axis's loop from the emulator (:mod:`lab.bench.control_id`: a chirp in MANUAL
   at 50 Hz over MAVLink at the scenario's operating point, forward effort ``CRUISE_EFFORT``), the
   model k e^(-s T) / ((s^2 + a s + c)(tau s + 1)).
2. **Design** PID, LADRC and NLADRC on that model to the same peak sensitivity Ms (``--ms``,
   default 1.6) and the same noise-to-effort gain (the linear ADRC's at wo = 5 wc), b0 = k for all
   (:func:`companion.control.analysis.design_equal`): each one's bandwidth for the Ms, its shape
   (PID: error and derivative filter cut-off; ADRCs: wo / wc) for the noise gain. Gain margin,
   phase margin and Ms are printed for each.
3. **Fly** each (all four axes, the designed one on the axis under test, the flown defaults on the
   others) in the in-process emulator (BlueROV2 Heavy, seed ``--seed`` for all), MANUAL + RC
   overrides at 50 Hz, in cruise at ``CRUISE_EFFORT`` forward: settle, then a hold window of
   ``WINDOW_S`` (``iae_before_disturbance``), then one disturbance switched on
   (:mod:`sitl.disturbances`) and the next window (``iae[disturbance]``), one flight per
   disturbance: depth: ``current`` (0.3 m/s head current step), ``tether`` (a 50 m tether from a
   boat above the start, in a 0.2 m/s beam current flowing from the start), ``buoyancy`` (a 0.5
   kg payload); yaw: ``current`` (0.3 m/s beam current step), ``tether`` (as for depth),
   ``cop_moment`` (the hull's drag centre 3 cm to starboard: a yaw moment of the surge drag).
   ``ardusub``: the emulator's own ALT_HOLD (depth and heading hold) from the same point on,
   sticks neutral but the same forward; its reference is the depth and heading it took over at;
   its margins and effort are not the companion's to compute (null).
4. Figures per axis and controller: ``ms``, ``gain_margin_db``, ``phase_margin_deg``,
   ``iae_before_disturbance`` and ``iae`` (m s or rad s over ``WINDOW_S``), ``effort_std`` (the
   axis effort's std in the hold window: what noise costs), ``saturated_pct`` (steps at the
   output limit, all windows), ``loop_us`` (controller cost per 4-axis step, median).

Targets: the better ADRC's IAE >= 30 % below the equal-robustness PID's under every disturbance,
each disturbance at least doubling the PID's IAE; loop cost <= 100 us per 4-axis step. What is
not reached is printed "unmet" with its figures. ``--bode DIR`` writes a Bode plot per axis
(model and chirp-measured).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import dataclass, field

from pathlib import Path

from companion.argtypes import positive_float
from companion.control import AXES, AxisPlant, make_controller, plant_from_vehicle
from companion.control.vehicles import vehicle_control
from companion.control.controller import Controller, wrap_pi
from companion.control.deadband import deadband_inverse
from companion.control.plant import AXIS_EFFORT
from companion.control.rc_override import AxisEfforts, override_channels
from companion.errors import ParameterError, UsageError
from lab.errors import HarnessError
from sitl.disturbances import Disturbances

CONTROL_HZ = 50.0
DEPTH_M = 3.0
SETTLE_S = 30.0
WINDOW_S = 20.0
CURRENT_M_S = 0.3
TETHER_CURRENT_M_S = 0.2
TETHER_LENGTH_M = 50.0
COP_OFFSET_M = (0.0, 0.03, 0.0)
PAYLOAD_KG = 0.5
CRUISE_EFFORT = 0.4
MS_TARGET = 1.6
GCS_SYSID, GCS_COMPID = 255, 190
# Deadband inverse on the horizontal thrusters (yaw, forward, lateral) for every controller alike:
# the T200 deadband at the full 16.8 V pack is +-28 us = 0.07 effort (docs/control.md: why only these).
DEADBAND_EFFORT = 0.07
DEADBAND_RAMP = 0.01
TARGET_IAE_REDUCTION = 0.30
TARGET_DISTURBANCE_FACTOR = 2.0
TARGET_LOOP_US = 100.0
KINDS = ("pid", "ladrc", "nladrc")
BASELINE = "ardusub"
BENCH_AXES = ("depth", "yaw")
DISTURBANCES = {"depth": ("current", "tether", "buoyancy"), "yaw": ("current", "tether", "cop_moment")}
ALT_HOLD = 2  # ArduSub's custom mode number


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
    saturated: dict[str, list[bool]] = field(default_factory=lambda: {a: [] for a in AXES})
    #: the noise-free measurement: the true attitude, the true depth plus the depth sensor's offset
    truth: dict[str, list[float]] = field(default_factory=lambda: {a: [] for a in AXES})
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

    def set_mode(self, custom_mode: int) -> None:
        """Switch the autopilot's mode (SET_MODE over MAVLink); the controllers stop driving (neutral
        sticks but ``forward``), the autopilot's own loops take over."""
        self.send(self.mavlink.MAVLink_set_mode_message(self.emu.ap.sysid, 1, custom_mode))
        if self.emu.ap.mode.number != custom_mode:
            raise HarnessError(f"emulator refused mode {custom_mode}")
        self.controllers = {}

    def disturb(self, change) -> None:
        """Change the emulator's disturbances now (:class:`sitl.disturbances.Disturbances`)."""
        self.emu.disturb(change)

    def run_until(self, t_end_s: float, references: dict[str, float]) -> None:
        """Run the closed loop until ``t_end_s`` (vehicle time) holding ``references``."""
        while self.emu.time_s < t_end_s - 1e-9:
            if self._steps % self.every == 0:
                meas = self.measurements()
                t0 = time.perf_counter()
                efforts = {"forward": self.forward, "lateral": 0.0, "yaw": 0.0, "throttle": 0.0, "roll": 0.0,
                           "pitch": 0.0}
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
                eta = self.emu.sim.eta
                offset = self.emu.sim.sensor_params.depth_offset_m
                true = {"depth": float(eta[2]) + offset, "roll": float(eta[3]), "pitch": float(eta[4]),
                        "yaw": float(eta[5])}
                for axis in AXES:
                    tr.truth[axis].append(true[axis])
                    tr.reference[axis].append(references[axis])
                    tr.measurement[axis].append(meas[axis])
                    c = self.controllers.get(axis)
                    tr.output[axis].append(outs.get(axis, 0.0))
                    tr.disturbance[axis].append(c.disturbance if c is not None else 0.0)
                    snap = c.snapshot() if c is not None and hasattr(c, "snapshot") else None
                    tr.saturated[axis].append(bool(snap is not None and snap.saturated))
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




@dataclass(frozen=True)
class Flight:
    """One bench flight's trace and its windows: the hold window starts at ``hold_s``, the
    disturbance at ``disturbed_s`` (vehicle s); ``references`` per axis."""

    trace: Trace
    hold_s: float
    disturbed_s: float
    references: dict[str, float]


def disturbance_for(axis: str, name: str, heading_rad: float) -> tuple[Disturbances | None, Disturbances]:
    """(what flows from the start, the change at the disturbance) for disturbance ``name`` of the
    ``axis`` scenario (module docstring); ``heading_rad`` the vehicle's heading."""
    from sitl.disturbances import Tether

    if name == "current":  # a head current for depth, a beam current (to starboard) for yaw
        d = heading_rad + (math.pi if axis == "depth" else math.pi / 2.0)
        return None, Disturbances(current_ne_m_s=(CURRENT_M_S * math.cos(d), CURRENT_M_S * math.sin(d)))
    if name == "tether":
        beam = heading_rad + math.pi / 2.0
        base = Disturbances(current_ne_m_s=(TETHER_CURRENT_M_S * math.cos(beam), TETHER_CURRENT_M_S * math.sin(beam)))
        return base, Disturbances(tether=Tether(length_m=TETHER_LENGTH_M))
    if name == "buoyancy":
        return None, Disturbances(payload_kg=PAYLOAD_KG)
    if name == "cop_moment":
        return None, Disturbances(cop_offset_m=COP_OFFSET_M)
    raise ParameterError(f"unknown disturbance {name!r}")


def fly(axis: str, kind: str, name: str, controllers: dict[str, Controller] | None, *, seed: int,
        vehicle: str) -> Flight:
    """One flight: settle in cruise, hold window, disturbance ``name`` and its window. ``kind``
    ardusub: the flown defaults (PID) until 5 s before the hold window, then ALT_HOLD."""
    plants = vehicle_control(vehicle).plants()
    ctl = controllers if controllers is not None else {a: make_controller("pid", a, plants[a]) for a in plants}
    loop = EmulatorLoop(ctl, seed=seed, vehicle=vehicle)
    loop.reset_controllers()
    heading = loop.measurements()["yaw"]
    base, change = disturbance_for(axis, name, heading)
    if base is not None:
        loop.disturb(base)
    refs = {"depth": DEPTH_M, "yaw": heading, "roll": 0.0, "pitch": 0.0}
    loop.forward = CRUISE_EFFORT
    if kind == BASELINE:
        loop.run_until(SETTLE_S - 5.0, refs)
        m = loop.measurements()
        refs = dict(refs, depth=m["depth"], yaw=m["yaw"])  # what ALT_HOLD takes over and holds
        loop.set_mode(ALT_HOLD)
    loop.run_until(SETTLE_S + WINDOW_S, refs)
    loop.disturb(change)
    t_d = loop.time_s
    loop.run_until(t_d + WINDOW_S, refs)
    return Flight(trace=loop.trace, hold_s=SETTLE_S, disturbed_s=t_d, references=refs)


def window_iae(f: Flight, axis: str, start_s: float) -> float:
    """IAE of the noise-free measurement (``Trace.truth``) over the window from ``start_s``: the
    sensor noise is not tracking error (3 mm of depth noise alone made 0.05 m s of 'IAE')."""
    tr = f.trace
    return iae(tr.t, tr.truth[axis], f.references[axis], start_s, WINDOW_S, angle=axis != "depth")


def designs(vehicle: str, seed: int, ms: float) -> dict:
    """Per bench axis: the identified model, the chirp record and the equal-robustness designs."""
    from companion.control.analysis import design_equal
    from lab.bench.control_id import identify

    out = {}
    for axis in BENCH_AXES:
        ident = identify(axis, vehicle=vehicle, seed=seed, forward=CRUISE_EFFORT)
        h = 1.0 / CONTROL_HZ
        ref = design_equal("ladrc", axis, ident.model, h, ms, None)
        d = {"ladrc": ref}
        for kind in ("pid", "nladrc"):
            d[kind] = design_equal(kind, axis, ident.model, h, ms, ref.noise_gain)
        out[axis] = {"ident": ident, "designs": d}
    return out


def measure(seed: int = 0, vehicle: str = "bluerov2-heavy", *, ms: float = MS_TARGET) -> tuple[dict, dict]:
    """(figures per axis and controller as in the module docstring, the designs)."""
    from companion.control.analysis import make_designed

    plan = designs(vehicle, seed, ms)
    plants = vehicle_control(vehicle).plants()
    out: dict = {}
    for axis in BENCH_AXES:
        out[axis] = {}
        model = plan[axis]["ident"].model
        for kind in KINDS + (BASELINE,):
            flights = {}
            for name in DISTURBANCES[axis]:
                if kind == BASELINE:
                    ctl = None
                else:
                    d = plan[axis]["designs"][kind]
                    ctl = {a: make_controller(kind, a, plants[a]) for a in plants}
                    ctl[axis] = make_designed(kind, axis, model.k, d.bandwidth, d.shape)
                flights[name] = fly(axis, kind, name, ctl, seed=seed, vehicle=vehicle)
            out[axis][kind] = figures(axis, kind, flights, plan[axis]["designs"].get(kind))
    return out, plan


def figures(axis: str, kind: str, flights: dict[str, Flight], design) -> dict:
    first = flights[DISTURBANCES[axis][0]]
    tr = first.trace
    hold = [i for i, t in enumerate(tr.t) if first.hold_s <= t < first.hold_s + WINDOW_S]
    outs = [tr.output[axis][i] for i in hold]
    mean = sum(outs) / len(outs)
    sat, steps, loops = 0, 0, []
    for f in flights.values():
        for i, t in enumerate(f.trace.t):
            if t >= f.hold_s:
                steps += 1
                sat += f.trace.saturated[axis][i]
        loops += f.trace.loop_s
    loops.sort()
    ours = kind != BASELINE
    m = design.margins if design is not None else None
    return {
        "ms": _r(m.ms) if m else None,
        "gain_margin_db": _r(m.gain_margin_db) if m else None,
        "phase_margin_deg": _r(m.phase_margin_deg) if m else None,
        "iae_before_disturbance": _r(window_iae(first, axis, first.hold_s)),
        "iae": {name: _r(window_iae(f, axis, f.disturbed_s)) for name, f in flights.items()},
        "iae_before_each": {name: _r(window_iae(f, axis, f.hold_s)) for name, f in flights.items()},
        "effort_std": _r(math.sqrt(sum((u - mean) ** 2 for u in outs) / len(outs))) if ours else None,
        "saturated_pct": _r(100.0 * sat / steps) if ours else None,
        "loop_us": _r(loops[len(loops) // 2] * 1e6) if ours and loops else None,
        "design": {"bandwidth_rad_s": _r(design.bandwidth), "shape": _r(design.shape),
                   "noise_gain": _r(design.noise_gain)} if design is not None else None,
    }


def _r(v: float) -> float | None:
    return round(float(v), 4) if math.isfinite(v) else None


def verdicts(r: dict) -> list[str]:
    """The targets, one line each: "ok" or "unmet" with the figures."""
    lines = []
    for axis in BENCH_AXES:
        pid = r[axis]["pid"]
        for name in DISTURBANCES[axis]:
            before, after = pid["iae_before_each"][name], pid["iae"][name]
            factor = after / before if before else math.inf
            ok = factor >= TARGET_DISTURBANCE_FACTOR
            lines.append(f"{axis} {name}: PID's IAE x{factor:.2f} under the disturbance (target >= "
                         f"{TARGET_DISTURBANCE_FACTOR:g}: {'ok' if ok else 'unmet'})")
            best = min(("ladrc", "nladrc"), key=lambda k: r[axis][k]["iae"][name])
            red = 1.0 - r[axis][best]["iae"][name] / after if after else math.nan
            ok = red >= TARGET_IAE_REDUCTION
            lines.append(f"{axis} {name}: {best} IAE {abs(red) * 100:.0f} % {'below' if red >= 0 else 'ABOVE'} "
                         f"the equal-robustness PID's ({r[axis][best]['iae'][name]:.4f} vs {after:.4f}; target >= "
                         f"{TARGET_IAE_REDUCTION * 100:.0f} % below: {'ok' if ok else 'unmet'})")
    worst = max(r[a][k]["loop_us"] for a in BENCH_AXES for k in KINDS)
    lines.append(f"controller cost: worst median {worst:.1f} us per 4-axis step (target <= {TARGET_LOOP_US:.0f} us: "
                 f"{'ok' if worst <= TARGET_LOOP_US else 'unmet'})")
    return lines


def write_bode(plan: dict, directory, h: float = 1.0 / CONTROL_HZ) -> list:
    """One PNG per axis: the identified model's and the chirp-measured frequency response."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from companion.control.analysis import frequency_grid
    from lab.bench.control_id import CHIRP_HI, CHIRP_LO, measured_response

    paths = []
    for axis, p in plan.items():
        ident = p["ident"]
        w = frequency_grid(h, lo=CHIRP_LO * 0.5)
        w = w[w <= CHIRP_HI * 1.5]
        model = ident.model.response(w, h)
        wm, meas = measured_response(ident)
        fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
        a1.semilogx(w, 20 * np.log10(np.abs(model)), label="identified model")
        a1.semilogx(wm, 20 * np.log10(np.abs(meas)), "o", ms=3, label="chirp-measured")
        a1.set_ylabel("gain (dB, per unit effort)")
        a1.legend()
        a2.semilogx(w, np.degrees(np.unwrap(np.angle(model))), label="identified model")
        a2.semilogx(wm, np.degrees(np.unwrap(np.angle(meas))), "o", ms=3, label="chirp-measured")
        a2.set_ylabel("phase (deg)")
        a2.set_xlabel("rad/s")
        m = ident.model
        fig.suptitle(f"{axis}: k={m.k:.3g} a={m.a:.3g} c={m.c:.3g} tau={m.tau:.3g} s delay={m.delay:.3g} s "
                     f"(fit {ident.fit:.3f})", fontsize=9)
        path = Path(directory) / f"control-bode-{axis}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("control", help="PID vs linear/nonlinear ADRC at equal robustness under disturbances, "
                                       "beside ArduSub's own ALT_HOLD")
    p.add_argument("--seed", type=int, default=0, help="emulator seed, the same for every flight (default 0)")
    p.add_argument("--vehicle", default="bluerov2-heavy")
    p.add_argument("--ms", type=positive_float, default=MS_TARGET,
                   help=f"the peak sensitivity every controller is designed to (default {MS_TARGET:g})")
    p.add_argument("--bode", type=Path, default=None, metavar="DIR", help="write a Bode plot per axis into DIR")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sitl.vehicle import preset

    preset(args.vehicle)  # an unknown preset: one-line error before anything runs
    vehicle_control(args.vehicle)
    if args.ms <= 1.0:
        raise UsageError(f"--ms is a peak sensitivity above 1, got {args.ms:g}")
    if args.bode is not None and not args.bode.is_dir():
        raise UsageError(f"--bode {args.bode}: not a directory")
    r, plan = measure(args.seed, args.vehicle, ms=args.ms)
    lines = verdicts(r)
    if args.bode is not None:
        for path in write_bode(plan, args.bode):
            lines.append(f"bode plot: {path}")
    if args.json:
        r["verdicts"] = lines
        r["models"] = {a: vars(plan[a]["ident"].model) | {"fit": round(plan[a]["ident"].fit, 4)} for a in plan}
        print(json.dumps(r))
        return 0
    load = os.getloadavg()[0]
    print(f"control bench ({args.vehicle}, seed {args.seed}, {CONTROL_HZ:g} Hz over MAVLink, MANUAL + RC overrides, "
          f"cruise at forward effort {CRUISE_EFFORT:g}; every controller at Ms {args.ms:g} and the same noise gain; "
          f"1-min load average {load:.1f} on {os.cpu_count()} CPUs)")
    for axis in BENCH_AXES:
        m = plan[axis]["ident"].model
        unit = "m s" if axis == "depth" else "rad s"
        print(f"{axis}: identified k={m.k:.3g} a={m.a:.3g} tau={m.tau:.3g} s delay={m.delay:.3g} s "
              f"(fit {plan[axis]['ident'].fit:.3f}); IAE in {unit} over {WINDOW_S:g} s")
        names = DISTURBANCES[axis]
        fmt = "  {:<8}{:>6}{:>8}{:>8}{:>10}" + "{:>11}" * len(names) + "{:>11}{:>8}{:>9}"
        print(fmt.format("", "Ms", "GM dB", "PM deg", "iae_hold", *names, "effort_sd", "sat %", "loop_us"))
        for kind in KINDS + (BASELINE,):
            f = r[axis][kind]
            cell = lambda v, p=3: "-" if v is None else f"{v:.{p}f}"  # noqa: E731
            print(fmt.format(kind, cell(f["ms"], 2), cell(f["gain_margin_db"], 1), cell(f["phase_margin_deg"], 1),
                             cell(f["iae_before_disturbance"], 4), *(cell(f["iae"][n], 4) for n in names),
                             cell(f["effort_std"], 4), cell(f["saturated_pct"], 1), cell(f["loop_us"], 1)))
    for line in lines:
        print("  " + line)
    return 0
