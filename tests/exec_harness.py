"""Drive an executor without sockets or wall clock: against the in-process emulator in lockstep
(:class:`Lockstep`), or against messages a test writes itself (:class:`Scripted`).

Every message crosses a real MAVLink encode/decode (``wire``) so source ids, field types and
truncation are what a link would deliver. Time is the emulator's (or the test's) clock.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from sitl_harness import REPO

from lab.campaign import trial
from lab.campaign.trial import VEHICLE, Wire
from companion.executors.base import Route
from companion.mavlink.link import mavlink
from companion.vehicle_state import VehicleState


def route_for(mission_path: str, *, auto_items: bool = False) -> tuple[Route, object]:
    """An A* route for a shipped mission (start -> goal at the cruise depth) and the mission spec."""
    from companion.mission.items import items_for_mission
    from companion.mission.spec import load_mission
    from companion.planning.registry import plan
    from companion.planning.waypoints import make_waypoints

    spec = load_mission(str(REPO / mission_path))
    grid = spec.load_grid()
    result = plan(grid, spec.start, spec.goal, "astar")
    wp = make_waypoints(grid, result.path, depth_m=spec.cruise_depth_m)
    items = tuple(items_for_mission(wp, spec)) if auto_items else ()
    return Route(waypoints_ned=tuple((w.north_m, w.east_m, w.depth_m) for w in wp.waypoints),
                 acceptance_radius_m=spec.acceptance_radius_m, cruise_speed_m_s=spec.cruise_speed_m_s,
                 items=items), spec


class Lockstep(trial.Lockstep):
    """:class:`lab.campaign.trial.Lockstep` on a shipped mission's emulator (one control
    period per step); ``drop(direction, msg) -> bool`` loses frames ("up" = to the vehicle)."""

    def __init__(self, mission_path: str, *, drop: Callable[[str, object], bool] = lambda d, m: False,
                 seed: int = 1, params: dict[str, float] | None = None) -> None:
        from sitl.emulator import Emulator, EmulatorConfig

        super().__init__(Emulator(EmulatorConfig(mission_file=REPO / mission_path, seed=seed,
                                                 param_overrides=dict(params or {}))), drop=drop)


class Scripted:
    """A vehicle the test speaks for: ``vehicle(msg)`` delivers a message as system 1/1."""

    def __init__(self) -> None:
        self.state = VehicleState(sysid=1, compid=1)
        self.wire = Wire()
        self.now = 0.0
        self.alive = True
        self.executor = None
        self.sent: list = []

    def link_alive(self) -> bool:
        return self.alive

    def start(self, executor) -> list:
        self.executor = executor
        out = executor.start(self.now)
        self.sent += out
        return out

    def vehicle(self, msg) -> list:
        d = self.wire(msg, VEHICLE)
        changed = self.state.update(d, self.now)
        if self.executor is None:
            return []
        out = self.executor.on_message(d, self.now, changed)
        self.sent += out
        return out

    def advance(self, seconds: float, step_s: float = 0.05) -> list:
        out: list = []
        for _ in range(max(1, int(round(seconds / step_s)))):
            self.now += step_s
            out += self.executor.tick(self.now)
        self.sent += out
        return out

    def heartbeat(self, mode: int, armed: bool = False) -> list:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return self.vehicle(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE,
                                                              mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode,
                                                              mavlink.MAV_STATE_STANDBY, 3))

    def ack(self, command: int, result: int) -> list:
        return self.vehicle(mavlink.MAVLink_command_ack_message(command, result, 0, 0, 1, 191))

    def text(self, text: str) -> list:
        return self.vehicle(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, text.encode()))

    def position(self, north_m: float = 0.0, east_m: float = 0.0, depth_m: float = 0.0, boot_ms: int = 1000) -> list:
        out = self.vehicle(mavlink.MAVLink_global_position_int_message(
            boot_ms, 338103130, -1183938670, 0, int(-depth_m * 1000), 0, 0, 0, 0))
        return out + self.vehicle(mavlink.MAVLink_local_position_ned_message(boot_ms, north_m, east_m, depth_m,
                                                                             0, 0, 0))

    def attitude(self, yaw_rad: float = 0.0, boot_ms: int = 1000) -> list:
        return self.vehicle(mavlink.MAVLink_attitude_message(boot_ms, 0.0, 0.0, yaw_rad, 0.0, 0.0, 0.0))


def commands_in(msgs, command: int) -> list:
    return [m for m in msgs if m.get_type() == "COMMAND_LONG" and m.command == command]


def seeded_drop(rate: float, seed: int, types: tuple[str, ...]) -> Callable[[str, object], bool]:
    """Lose ``rate`` of the frames of ``types`` each way, reproducibly."""
    rng = np.random.default_rng(seed)

    def drop(direction: str, msg) -> bool:
        return msg.get_type() in types and bool(rng.random() < rate)

    return drop


def distance_ne(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def fly_guided_until_collision(mission_path: str, max_s: float = 120.0) -> Lockstep:
    """Fly the mission's one-depth A* route in GUIDED (no sonar) until the emulator counts a
    collision or ``max_s`` vehicle seconds: for worlds whose map lacks an obstacle."""
    from companion.executors.base import ExecutorSettings
    from companion.executors.guided import GuidedExecutor

    route, spec = route_for(mission_path)
    ls = Lockstep(mission_path)
    ls.origin = spec.origin
    ex = GuidedExecutor(ls.state, plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
                        settings=ExecutorSettings(mission_timeout_s=max_s))
    ls.start(ex)
    ls.run(max_s, until=lambda: ls.emu.sim.collisions > 0)
    return ls
