"""One trial in one process: a mission planned, its route flown by the companion's own executor
against the sans-I/O emulator, both stepped in lockstep; no sockets, no sleeps, no wall clock.

Every frame crosses a real MAVLink encode/decode (:class:`Wire`), so source ids, field types and
truncation are what a UDP link would deliver. Time is the emulator's (``Emulator.time_s``).
:func:`run_trial` takes a :class:`TrialSpec` and returns a plain, picklable :class:`TrialResult`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from companion.errors import ParameterError
from companion.executors import EXECUTORS
from companion.executors.base import ExecutorSettings, Route
from companion.mavlink.link import mavlink
from companion.vehicle_state import VehicleState
from lab.errors import HarnessError

COMPANION = (1, 191)
VEHICLE = (1, 1)
PILOT = (255, 191)  # SYSID_MYGCS: overrides come from the GCS id (as the run loop sends them)
PILOT_TYPES = ("RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL")


class Wire:
    """Encode a message as (sysid, compid) and decode it again, as a link does."""

    def __init__(self) -> None:
        self._enc: dict[tuple[int, int], object] = {}
        self._dec = mavlink.MAVLink(None)
        self._dec.robust_parsing = True

    def __call__(self, msg, src: tuple[int, int]):
        mav = self._enc.get(src)
        if mav is None:
            mav = self._enc[src] = mavlink.MAVLink(None, *src)
        raw = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        # One frame in, one message out: the byte parser once (parse_buffer would call it a second
        # time only to find the buffer empty).
        dec = self._dec
        out = dec.parse_char(raw)
        if out is None or dec.buf_len() != 0:
            raise HarnessError(f"{msg.get_type()} did not survive the wire")
        return out


class Lockstep:
    """An executor and an :class:`~sitl.emulator.Emulator` stepped together (one control period
    per step). ``drop(direction, msg) -> bool`` loses frames ("up" = to the vehicle, "down" = from
    it); ``alive`` is what the executor's link watchdog is told; ``origin`` is the mission origin
    VehicleState uses for mission-frame positions. ``on_step()`` is called after every step."""

    def __init__(self, emulator, *, drop: Callable[[str, object], bool] = lambda d, m: False,
                 on_step: Callable[[], None] | None = None) -> None:
        self.emu = emulator
        self.state = VehicleState()
        self.wire = Wire()
        self.drop = drop
        self.alive = True
        self.executor = None
        self.sent: list = []
        self.origin = None
        self.on_step = on_step

    @property
    def now(self) -> float:
        return self.emu.time_s

    def link_alive(self) -> bool:
        return self.alive

    def _to_vehicle(self, msgs) -> None:
        for m in msgs:
            src = PILOT if m.get_type() in PILOT_TYPES else COMPANION
            self.sent.append(m)
            if self.drop("up", m):
                continue
            self._from_vehicle(self.emu.handle(self.wire(m, src)))

    def _from_vehicle(self, msgs) -> None:
        state, wire, drop = self.state, self.wire, self.drop
        now = self.emu.time_s  # handling messages does not advance the vehicle's clock
        for m in msgs:
            if drop("down", m):
                continue
            d = wire(m, VEHICLE)
            if state.sysid is None and d.get_type() == "HEARTBEAT":
                state.sysid, state.compid = d.get_srcSystem(), d.get_srcComponent()
            changed = state.update(d, now, mission_origin=self.origin)
            ex = self.executor
            if ex is not None and ex.outcome is None:
                out = ex.on_message(d, now, changed)
                if out:
                    self._to_vehicle(out)

    def start(self, executor) -> None:
        """Ask for the executor's streams (SET_MESSAGE_INTERVAL, as the run loop) and start it."""
        self.executor = executor
        for mid, hz in executor.streams_hz.items():
            self._to_vehicle([mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                                   mid, 1e6 / hz, 0, 0, 0, 0, 0)])
        self._to_vehicle(executor.start(self.now))

    def run(self, max_s: float, until: Callable[[], bool] = lambda: False) -> None:
        """Step until ``max_s`` vehicle seconds passed, ``until()`` holds or the executor is done."""
        emu = self.emu
        t_end = emu.time_s + max_s
        # ``outcome is None`` is the executor's ``not done``, read without the property call (every
        # step); the executor and the hook are read afresh each step (a test may drop either).
        # Most steps bring no frame one way or the other: the routing calls are skipped then.
        while emu.time_s < t_end and not until() and (self.executor is None or self.executor.outcome is None):
            msgs = emu.step()
            if msgs:
                self._from_vehicle(msgs)
            ex = self.executor
            if ex is not None and ex.outcome is None:
                out = ex.tick(emu.time_s)
                if out:
                    self._to_vehicle(out)
            if self.on_step is not None:
                self.on_step()


@dataclass(frozen=True, kw_only=True)
class TrialSpec:
    """What to fly. ``path`` (cells) flies a given plan (e.g. a planner's best of several seeds);
    without it ``planner`` plans once with ``planner_seed``. ``speed_m_s`` None = the mission's
    cruise speed; current (north, east) m/s mean with the emulator's default turbulence; ``seed``
    seeds the emulator (sensor noise, current). ``max_s`` bounds the flight in vehicle seconds."""

    mission: str
    planner: str = "apf-ac"
    planner_seed: int = 0
    path: tuple[tuple[int, int], ...] | None = None
    vehicle: str = "paper-auv"
    speed_m_s: float | None = None
    current_ne_m_s: tuple[float, float] = (0.0, 0.0)
    seed: int = 1
    executor: str = "auto"
    max_s: float = 900.0
    track_hz: float = 5.0
    physics_hz: float = 400.0  # the emulator's default; 200 Hz is its floor (for timing studies)


@dataclass(frozen=True, kw_only=True)
class TrialResult:
    """A trial's outcome (vehicle seconds, metres in the mission frame, Wh, W). Mission time and
    energy run from arming to the executor's end; tracking error = ground-truth distance to the
    planned waypoint polyline, sampled at ``track_hz``."""

    spec: TrialSpec
    success: bool
    reason: str
    mission_time_s: float
    energy_wh: float
    avg_power_w: float
    dangerous_passes: int
    collisions: int
    tracking_rms_m: float
    tracking_max_m: float
    distance_m: float
    planned_length_m: float
    min_clearance_m: float | None
    sim_s: float
    cpu_s: float
    planned_ne: tuple[tuple[float, float], ...] = ()
    flown_ne: tuple[tuple[float, float], ...] = field(default=(), repr=False)

    @property
    def real_time_factor(self) -> float:
        """Vehicle seconds per CPU second of this trial (planning excluded)."""
        return self.sim_s / self.cpu_s if self.cpu_s > 0 else math.inf


def polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance (m) of each point (k, 2) to the polyline ``line`` (n, 2): min over its segments."""
    if len(line) == 1:
        return np.hypot(*(points - line[0]).T)
    a, b = line[:-1], line[1:]
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(axis=1), 1e-12)
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip((rel * ab[None]).sum(axis=2) / L2[None], 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.sqrt(((points[:, None, :] - closest) ** 2).sum(axis=2)).min(axis=1)


def plan_route(spec: TrialSpec, mission) -> tuple[Route, tuple, float]:
    """The route the companion would fly for ``spec`` (the run loop's RoutePlanner checks and
    waypoints), its cells and the planned waypoint length (m)."""
    from companion.mission.items import items_for_mission
    from companion.planning.waypoints import make_waypoints
    from companion.routes import RoutePlanner, check_path

    if spec.path is None:
        mission = replace(mission, algorithm=spec.planner, planner={**mission.planner, "seed": spec.planner_seed})
        result, wp = RoutePlanner(mission).make_plan(mission.start, mission.goal, mission.cruise_depth_m)
        path = result.path
    else:
        grid = mission.safe_grid(mission.start, mission.goal).grid
        path = spec.path
        wp = make_waypoints(grid, list(path), depth_m=mission.cruise_depth_m)
        check_path(grid, list(path), mission.start, mission.goal, list(wp.cells))
    items = tuple(items_for_mission(wp, mission)) if spec.executor == "auto" else ()
    route = Route(waypoints_ned=tuple((w.north_m, w.east_m, w.depth_m) for w in wp.waypoints),
                  acceptance_radius_m=mission.acceptance_radius_m, cruise_speed_m_s=mission.cruise_speed_m_s,
                  items=items)
    return route, tuple(map(tuple, path)), wp.length_m


def mission_for(path: str | Path, vehicle: str, speed_m_s: float | None = None):
    """The mission as the companion of ``vehicle`` flies it: the planner keeps the danger gap from
    that vehicle's hull (its bounding radius, as the emulator counts collisions), not the radius
    written in the file; ``speed_m_s`` replaces the cruise speed."""
    from companion.mission.spec import load_mission
    from sitl.vehicle import preset

    mission = replace(load_mission(path), vehicle_radius_m=preset(vehicle).collision_radius_m)
    return mission if speed_m_s is None else replace(mission, cruise_speed_m_s=float(speed_m_s))


def run_trial(spec: TrialSpec) -> TrialResult:
    """Plan (or take ``spec.path``), fly it in lockstep, and measure. Deterministic for a spec."""
    from sitl.emulator import Emulator, EmulatorConfig

    if spec.executor not in EXECUTORS:
        raise ParameterError(f"unknown executor {spec.executor!r}; choose one of {', '.join(EXECUTORS)}")
    mission = mission_for(spec.mission, spec.vehicle, spec.speed_m_s)
    route, _, planned_len = plan_route(spec, mission)
    emu = Emulator(EmulatorConfig(mission_file=Path(spec.mission), vehicle=spec.vehicle, seed=spec.seed,
                                  current_ne_m_s=tuple(spec.current_ne_m_s), physics_hz=spec.physics_hz))
    sim = emu.sim
    every = max(1, round(emu.config.control_hz / spec.track_hz))
    track: list[tuple[float, float]] = []
    marks: dict[str, float] = {}
    steps = [0]
    ls: Lockstep

    def on_step() -> None:
        steps[0] += 1
        if not marks and ls.state.armed:
            marks["armed_t"], marks["armed_wh"] = emu.time_s, sim.battery.consumed_wh
        if marks and steps[0] % every == 0:
            n, e = sim._eta[:2]  # one read of the pose (Python floats)
            track.append((n, e))

    ls = Lockstep(emu, on_step=on_step)
    ls.origin = mission.origin
    cls = EXECUTORS[spec.executor]
    kw = {}
    if spec.executor == "adrc":
        from companion.executors.adrc import AdrcSettings

        kw["adrc"] = AdrcSettings(vehicle=spec.vehicle)  # the vehicle's b0, limits and speed feed-forward
    ex = cls(ls.state, plan=lambda st: route, mission_origin=mission.origin, link_alive=ls.link_alive,
             settings=ExecutorSettings(mission_timeout_s=spec.max_s), **kw)
    cpu0 = time.process_time()
    ls.start(ex)
    ls.run(spec.max_s + 60.0)
    cpu = time.process_time() - cpu0
    t_arm = marks.get("armed_t", emu.time_s)
    outcome = ex.outcome
    return trial_result(spec, route, planned_len, success=bool(outcome and outcome.success),
                        reason=outcome.reason if outcome else "vehicle-time limit reached",
                        mission_time_s=emu.time_s - t_arm,
                        energy_wh=sim.battery.consumed_wh - marks.get("armed_wh", sim.battery.consumed_wh),
                        track=track, counts=emu.summary(), sim_s=emu.time_s, cpu_s=cpu)


def trial_result(spec: TrialSpec, route: Route, planned_len: float, *, success: bool, reason: str,
                 mission_time_s: float, energy_wh: float, track: list[tuple[float, float]], counts: dict,
                 sim_s: float, cpu_s: float) -> TrialResult:
    """The record of a flown trial (either way of running it): ``track`` = true (north, east) at
    ``spec.track_hz`` from arming to the end; ``counts`` = the emulator's dangerous passes,
    collisions, distance and minimum hull gap at the end."""
    line = np.array([(n, e) for n, e, _ in route.waypoints_ned], dtype=float)
    if track:
        err = polyline_distance(np.array(track), line)
        rms, mx = float(np.sqrt((err ** 2).mean())), float(err.max())
    else:
        rms = mx = math.nan
    return TrialResult(
        spec=spec, success=success, reason=reason,
        mission_time_s=round(mission_time_s, 3), energy_wh=round(energy_wh, 5),
        avg_power_w=round(energy_wh * 3600.0 / mission_time_s, 3) if mission_time_s > 0 else math.nan,
        dangerous_passes=int(counts["dangerous_passes"]), collisions=int(counts["collisions"]),
        tracking_rms_m=round(rms, 4), tracking_max_m=round(mx, 4), distance_m=float(counts["distance_m"]),
        planned_length_m=round(planned_len, 3), min_clearance_m=counts["min_clearance_m"],
        sim_s=round(sim_s, 3), cpu_s=round(cpu_s, 3),
        planned_ne=tuple(map(tuple, line.tolist())), flown_ne=tuple(track[::max(1, len(track) // 400)]))
