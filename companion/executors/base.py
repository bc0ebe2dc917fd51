"""What every executor shares: a sequential script stepped by messages and time, no I/O.

An executor turns a goal into motion. It holds no socket, thread or clock: the run loop (or a
test, or the paper campaign in lockstep with the in-process emulator) calls

* :meth:`Executor.start` once, then :meth:`Executor.on_message` for every decoded message from
  the autopilot (after :class:`~companion.vehicle_state.VehicleState` took it) and
  :meth:`Executor.tick` often (every loop turn); each returns the messages to send to the
  autopilot, in order;
* :meth:`Executor.stop` when a ground station took control, the operator aborted or the companion
  shuts down: the script ends at once and sends nothing more.

``streams_hz`` names the messages (id -> Hz) the executor needs; ``done`` and ``outcome`` tell
the end. Times are seconds of an injected clock (``now``); nothing here reads the wall clock.

The script is a generator (:meth:`Executor.script`) that yields :class:`Wait` conditions; helpers
(:meth:`command`, :meth:`set_mode`, :meth:`arm`) are generators too, used with ``yield from``.
A failure raises :class:`ExecutorError`; a refused command carries its :class:`CommandResult`.
"""

from __future__ import annotations

import functools
import math
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any, Callable, Generator

from companion.errors import CompanionError
from companion.mavlink.command import CommandClient, CommandResult
from companion.mavlink.link import mavlink
from companion.planning.geo import GeoOrigin, geodetic_to_ned, ned_to_geodetic
from companion.vehicle_state import MODES, VehicleState, mode_name

#: Messages every executor needs and the rate it asks for (Hz), with SET_MESSAGE_INTERVAL.
BASE_STREAMS_HZ = {
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 5.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 2.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
}

GCS_TOOK_CONTROL = "a ground station took control (mode change)"
#: --on-link-loss: what GUIDED/ADRC do when the autopilot link comes back (AUTO always carries on:
#: the autopilot flew its mission by itself meanwhile).
LINK_LOSS_ACTIONS = ("resume", "hold")
#: What a failure reason says when the change happened while the autopilot link was down.
DURING_LINK_LOSS = "while the autopilot link was down (what the autopilot said then was lost with the link)"
#: How far back (s, companion clock) a STATUSTEXT counts as the reason for a mode or arming change:
#: the autopilot says it, then acts; its next HEARTBEAT (1 Hz) shows the change.
REASON_WINDOW_S = 3.0
#: The window reaches back to the last HEARTBEAT that showed the old mode and arming (the words came
#: after it, however late the companion read what followed), but never further than this.
REASON_WINDOW_MAX_S = 10.0


class ExecutorError(CompanionError):
    """The executor cannot go on; ``result`` is the autopilot's answer when a command was refused;
    ``hold``: the run loop should hold position next (as after an operator abort)."""

    def __init__(self, message: str, result: CommandResult | None = None, *, hold: bool = False) -> None:
        super().__init__(message)
        self.result = result
        self.hold = hold


@dataclass
class Wait:
    """Resume the script when ``until()`` holds (sends True) or after ``timeout_s`` (sends False)."""

    until: Callable[[], bool]
    timeout_s: float = math.inf
    deadline: float = math.inf


@dataclass(frozen=True, kw_only=True)
class Outcome:
    """How an executor ended: ``result`` is the refused command's answer, if that ended it."""

    success: bool
    reason: str
    result: CommandResult | None = None
    hold: bool = False  # the run loop holds position next (--on-link-loss hold)


@dataclass(frozen=True, kw_only=True)
class ExecutorSettings:
    """Timeouts and rates shared by the executors (seconds, Hz, metres)."""

    connect_timeout_s: float = math.inf
    position_timeout_s: float = 8.0
    mission_timeout_s: float = 900.0
    set_origin: bool = False
    setpoint_rate_hz: float = 10.0
    lookahead_m: float = 2.0
    on_link_loss: str = "resume"  # one of LINK_LOSS_ACTIONS


@dataclass(frozen=True, kw_only=True)
class Route:
    """The path to fly: waypoints (north, east, depth) in the mission frame, NED metres."""

    waypoints_ned: tuple[tuple[float, float, float], ...]
    acceptance_radius_m: float = 0.5
    cruise_speed_m_s: float = 0.5
    items: tuple = ()  # MissionItems for AUTO (seq 0 = home)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def goal_ned(self) -> tuple[float, float, float]:
        return self.waypoints_ned[-1]


class Executor:
    """Base class; subclasses write :meth:`script` and may add to ``streams_hz``."""

    name = "executor"

    def __init__(self, state: VehicleState, *, settings: ExecutorSettings = ExecutorSettings(),
                 log: Callable[[str, str, bool], None] | None = None) -> None:
        """``log(text, level, to_gcs)`` shows a line (the run loop also sends it as STATUSTEXT)."""
        self.state = state
        self.settings = settings
        self._log = log or (lambda text, level, gcs: None)
        self.commands = CommandClient(target_system=state.sysid or 1, target_component=state.compid)
        self.streams_hz: dict[int, float] = dict(BASE_STREAMS_HZ)
        self.expected_mode: int | None = None
        self._requested_mode: int | None = None
        self.outcome: Outcome | None = None
        #: the flight ended because the autopilot showed a mode this executor did not ask for (a
        #: ground station's change, or a failsafe's); the run loop keeps that across restarts
        self.mode_taken = False
        self.now = 0.0
        self._script: Generator | None = None
        self._wait: Wait | None = None
        self._out: list = []

    # -- driven from outside -----------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.outcome is not None

    def start(self, now: float) -> list:
        self.now = now
        self._script = self.script()
        self._wait = None
        return self._advance(now, first=True)

    def on_message(self, msg, now: float, changed: frozenset[str] = frozenset()) -> list:
        """One decoded message from the autopilot; ``changed`` is what VehicleState.update returned."""
        if self.done:
            return []
        self.now = now
        self.commands.on_message(msg, now)
        self.handle(msg, changed)
        if (not self.done and "mode" in changed and self.expected_mode is not None
                and self.state.custom_mode not in (self.expected_mode, self._requested_mode)):
            self.mode_taken = True
            said = self.autopilot_said()
            if said:
                # A failsafe switched the mode (ArduSub says why first): a failure, in its words.
                why = f"the autopilot switched to {mode_name(self.state.custom_mode)}"
                if "armed" in changed and not self.state.armed:
                    why = f"the vehicle disarmed and {why}"
                self.stop(f"{why} during the mission: {said}")
                return []
            self._log(f"mode changed to {mode_name(self.state.custom_mode)} by someone else: stopping, "
                      "the GCS has control", "warning", False)
            self.stop(GCS_TOOK_CONTROL)
            return []
        return self._advance(now)

    def tick(self, now: float) -> list:
        if self.outcome is not None:  # ``done``, read without the property (every control step)
            return []
        self.now = now
        resent = self.commands.on_tick(now)
        if resent:
            self._out.extend(resent)
        return self._advance(now)

    def stop(self, reason: str, *, neutral: bool = False) -> list:
        """End now; returns the last messages to send (the caller decides about holding).

        ``neutral``: leave the vehicle with neutral pilot input where this executor gave any
        (operator abort, shutdown). A ground station taking over passes False: nothing more.
        """
        if self.done:
            return []
        self.commands.cancel_all()
        self._out.clear()
        if self._script is not None:
            self._script.close()
        self.outcome = Outcome(success=False, reason=reason)
        return []

    # -- for subclasses ----------------------------------------------------------------------------
    def script(self) -> Generator[Wait, bool, None]:
        raise NotImplementedError
        yield  # pragma: no cover

    def handle(self, msg, changed: frozenset[str]) -> None:
        """Hook for subclasses that look at every message (mission transfers, fast loops)."""

    def emit(self, *msgs) -> None:
        self._out.extend(msgs)

    def log(self, text: str, level: str = "info", gcs: bool = False) -> None:
        self._log(text, level, gcs)

    def autopilot_said(self) -> str:
        """``autopilot said '...'`` for the newest warning-or-worse STATUSTEXT (what a failsafe says
        before it acts) of the last :data:`REASON_WINDOW_S`, or since the last HEARTBEAT that showed
        the mode and arming before their newest change if that is earlier (up to
        :data:`REASON_WINDOW_MAX_S`), else ""."""
        since = self.now - REASON_WINDOW_S
        before = self.state.before_change_s
        if before is not None:
            since = min(since, max(before, self.now - REASON_WINDOW_MAX_S))
        text = self.state.recent_alert(since)
        return f"autopilot said {text!r}" if text else ""

    @property
    def target(self) -> tuple[int, int]:
        return (self.state.sysid or 1), self.state.compid

    def wait(self, until: Callable[[], bool], timeout_s: float = math.inf) -> Generator[Wait, bool, bool]:
        ok = yield Wait(until, timeout_s)
        return bool(ok)

    def sleep(self, seconds: float) -> Generator[Wait, bool, None]:
        yield Wait(lambda: False, seconds)

    def command(self, cmd: int, *params: float, retries: int | None = None,
                done: Callable[[], bool] | None = None) -> Generator[Wait, bool, CommandResult]:
        """COMMAND_LONG to the autopilot; the result carries the MAV_RESULT (None: no ACK).
        ``done``: the command's effect is visible (in the HEARTBEAT): accepted even if every ACK is lost."""
        pending, msgs = self.commands.send(cmd, *params, now=self.now, retries=retries)
        self.emit(*msgs)
        if done is None:
            yield Wait(lambda: pending.done)
        else:
            yield Wait(lambda: pending.done or done())
            self.commands.settle(pending)  # no-op when the ACK came first
        return pending.result

    def set_mode(self, name: str) -> Generator[Wait, bool, bool]:
        """DO_SET_MODE and wait (up to 3 s) for the heartbeat to show it; raises if refused.
        Returns whether the heartbeat confirmed it (as ArduSub and QGC do, by HEARTBEAT.custom_mode)."""
        mode = MODES[name]
        t0 = self.now
        self._requested_mode = mode  # its heartbeat may overtake the ACK: not a takeover
        # A HEARTBEAT that changes custom_mode to it confirms it even when every COMMAND_ACK was lost.
        before = self.state.custom_mode
        result = yield from self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode,
                                         done=lambda: before != mode and self.state.custom_mode == mode)
        if not result.accepted:
            yield from self.sleep(0.1)  # the reason (STATUSTEXT) may trail the ACK
            why = self.state.recent_text(t0 - 0.5, "Mode change failed") or result.name
            raise ExecutorError(f"autopilot refused {name}: {why}", result)
        self.expected_mode = mode
        return (yield from self.wait(lambda: self.state.custom_mode == mode, 3.0))

    def arm(self) -> Generator[Wait, bool, None]:
        if self.state.armed:
            return
        t0 = self.now
        result = yield from self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1,
                                         done=lambda: self.state.armed)
        if not result.accepted:
            yield from self.sleep(0.1)
            why = self.state.recent_text(t0 - 0.5, "PreArm", "Arm") or result.name
            raise ExecutorError(f"autopilot refused to arm: {why}", result)
        yield from self.wait(lambda: self.state.armed, 3.0)

    # -- the engine ----------------------------------------------------------------------------------
    def _advance(self, now: float, first: bool = False) -> list:
        send_value = None
        while self.outcome is None:  # not ``done``
            w = self._wait
            if not first:
                if w is None:
                    break
                if w.until():
                    send_value = True
                elif now >= w.deadline:
                    send_value = False
                else:
                    break
            first = False
            try:
                w = self._script.send(send_value)
            except StopIteration:
                self.outcome = Outcome(success=True, reason="goal reached")
                break
            except ExecutorError as exc:
                self.outcome = Outcome(success=False, reason=str(exc), result=exc.result, hold=exc.hold)
                break
            except CompanionError as exc:
                self.outcome = Outcome(success=False, reason=str(exc))
                break
            except Exception as exc:  # the run loop must keep routing whatever the script does
                self.outcome = Outcome(success=False, reason=f"internal error: {exc!r}")
                break
            w.deadline = now + w.timeout_s
            self._wait = w
        out, self._out = self._out, []
        return out

    @property
    def next_deadline(self) -> float:
        """When the script wants to be ticked next at the latest (inf: only on messages)."""
        return self._wait.deadline if self._wait is not None and not self.done else math.inf


def mission_to_local(state: VehicleState, mission_origin, north_m: float, east_m: float) -> tuple[float, float]:
    """Mission-frame NED (metres from ``mission_origin``) -> the autopilot's LOCAL_POSITION_NED frame."""
    if state.origin is not None and mission_origin is not None:
        lat, lon, _ = ned_to_geodetic(north_m, east_m, 0.0, mission_origin)
        n, e, _ = geodetic_to_ned(lat, lon, 0.0, _ekf_origin(state.origin[0], state.origin[1]))
        return n, e
    if state.local_north_m is None or state.north_m is None:
        raise ExecutorError("no LOCAL_POSITION_NED from the autopilot: cannot place setpoints")
    # Without a reported origin the two frames differ by a translation (both are north/east
    # aligned): measure it from the vehicle's own position in both.
    return north_m + (state.local_north_m - state.north_m), east_m + (state.local_east_m - state.east_m)


@functools.lru_cache(maxsize=8)
def _ekf_origin(lat_deg: float, lon_deg: float) -> GeoOrigin:
    """The autopilot's EKF origin (GPS_GLOBAL_ORIGIN, degrees) as a GeoOrigin, built once: every
    setpoint passes through it."""
    return GeoOrigin(lat_deg=lat_deg, lon_deg=lon_deg)


class FlightExecutor(Executor):
    """An executor that flies a planned route: connect, origin, position, plan, then :meth:`fly`.

    ``plan(state)`` (injected: planning is the run loop's) returns the :class:`Route` for the
    vehicle where it is, or a :class:`~concurrent.futures.Future` of it; it raises (or the future
    holds) :class:`~companion.errors.PlanningError` to refuse.
    ``mission_origin`` is the mission map's GeoOrigin (for SET_GPS_GLOBAL_ORIGIN and frames).
    """

    needs_position = True
    #: What this executor does while the autopilot link is down (the run loop tells the GCS).
    link_loss_note = "nothing more is sent to the autopilot until it is back"

    def __init__(self, state: VehicleState, *, plan: Callable[[VehicleState], Route], mission_origin=None,
                 settings: ExecutorSettings = ExecutorSettings(), log: Callable[[str, str, bool], None] | None = None,
                 link_alive: Callable[[], bool] = lambda: True) -> None:
        super().__init__(state, settings=settings, log=log)
        self._plan = plan
        self.mission_origin = mission_origin
        self.link_alive = link_alive
        self.route: Route | None = None
        self.started_boot_ms: int | None = None
        self._link_up = True
        self._link_seen = False  # the first heartbeat is a connection, not a link coming back
        self.link_back_s: float | None = None  # when the link last came back (companion clock)
        self.link_losses = 0

    # -- the autopilot link, as the run loop's watchdog sees it --------------------------------------
    def _watch_link(self, now: float) -> None:
        up = self.link_alive()
        if not self._link_seen:
            self._link_seen = self._link_up = up
            return
        if up != self._link_up:
            self._link_up = up
            if up:
                self.link_back_s = now
            else:
                self.link_losses += 1

    def on_message(self, msg, now: float, changed: frozenset[str] = frozenset()) -> list:
        self._watch_link(now)
        return super().on_message(msg, now, changed)

    def tick(self, now: float) -> list:
        self._watch_link(now)
        return super().tick(now)

    def autopilot_said(self) -> str:
        """As :meth:`Executor.autopilot_said`; with no text but the link just back, says that the
        change happened during the outage (the autopilot's words then were lost)."""
        said = super().autopilot_said()
        if not said and self.link_back_s is not None and self.now - self.link_back_s <= REASON_WINDOW_S:
            return DURING_LINK_LOSS
        return said

    def after_link_loss(self, deadline: float, what: str):
        """The link is back after a loss: fail if the vehicle disarmed meanwhile, else hold
        (``--on-link-loss hold``: ends with ``hold``) or resume ``what`` (logged, told to the GCS)."""
        self.check_flying(deadline)
        if self.settings.on_link_loss == "hold":
            raise ExecutorError("the autopilot link was lost during the mission: holding position "
                                "(--on-link-loss hold)", hold=True)
        self.log(f"{self.name.upper()}: autopilot link back, {what} resumed (--on-link-loss resume)", "info", True)

    def script(self):
        s = self.settings
        ok = yield from self.wait(lambda: self.link_alive() and self.state.sysid is not None, s.connect_timeout_s)
        if not ok:
            raise ExecutorError(f"timed out after {s.connect_timeout_s:g} s waiting for the autopilot's heartbeat")
        self.commands.target_system, self.commands.target_component = self.target
        # The origin first: with a DVL the EKF has no global position until it has an origin.
        yield from self.ensure_origin()
        if self.needs_position:
            yield from self.ensure_position()
        planned = self._plan(self.state)
        if isinstance(planned, Future):
            # The run loop plans in a worker thread so that routing goes on meanwhile (a GCS's
            # heartbeats must keep reaching the autopilot: its GCS failsafe acts after 5 s).
            yield from self.wait(planned.done)
            planned = planned.result()
        self.route = planned
        self.started_boot_ms = self.state.time_boot_ms
        yield from self.fly(self.route)

    def fly(self, route: Route):
        raise NotImplementedError
        yield  # pragma: no cover

    def ensure_position(self):
        t0 = self.now
        fresh = lambda: self.state.position_seen_s is not None and self.state.position_seen_s >= t0 - 2.0  # noqa: E731
        if not (yield from self.wait(fresh, self.settings.position_timeout_s)):
            raise ExecutorError(
                f"refusing {self.name}: the autopilot reports no position estimate (no GLOBAL_POSITION_INT in "
                f"{self.settings.position_timeout_s:g} s); {self.name} needs a DVL, USBL or GPS")

    def ensure_origin(self):
        if self.state.origin is not None:
            return
        have = lambda: self.state.origin is not None  # noqa: E731
        result = yield from self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
                                         retries=0)
        # ACCEPTED means the message is on its way; FAILED is ArduPilot's "no origin yet".
        if result.result in (mavlink.MAV_RESULT_ACCEPTED, None) and (yield from self.wait(have, 1.5)):
            return
        if self.settings.set_origin and self.mission_origin is not None:
            o = self.mission_origin
            self.emit(mavlink.MAVLink_set_gps_global_origin_message(
                self.target[0], int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)), int(round(o.alt_m * 1000)),
                0))
            self.log(f"autopilot has no EKF origin: set it to the map origin {o.lat_deg:.7f},{o.lon_deg:.7f} "
                     "(SET_GPS_GLOBAL_ORIGIN)", "warning", gcs=True)
            yield from self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
                                    retries=0)
            yield from self.wait(have, 1.5)
        else:
            self.log("autopilot did not report an EKF origin (GPS_GLOBAL_ORIGIN); using its positions as they are "
                     "(start with --set-origin to set it from the mission's map origin)", "warning")

    def check_flying(self, deadline: float) -> None:
        """Raise when the vehicle disarmed (while heard) or the mission timed out."""
        if not self.state.armed and self.link_alive():
            said = self.autopilot_said()
            raise ExecutorError("the vehicle disarmed during the mission" + (f": {said}" if said else ""))
        if self.now > deadline:
            raise ExecutorError(f"mission not finished within {self.settings.mission_timeout_s:g} s")
