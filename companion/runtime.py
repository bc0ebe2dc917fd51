"""The companion process: links + router + vehicle state + one executor, in one loop.

Each turn of :meth:`Companion.run` routes whatever frames arrived (the router's select loop),
updates :class:`~companion.vehicle_state.VehicleState` from the autopilot's telemetry, hands the
message to the running executor and sends what it returns, then ticks: the 1 Hz heartbeat, the
autopilot link watchdog, stream requests, the log's parameter download
(:class:`~companion.mavlink.param_fetch.ParamFetch`) and the executor's timers. Executors
(:mod:`companion.executors`) hold the flight logic without I/O:

    mission file / MAV_CMD_USER_1 goal -> planner -> waypoints -> checks -> executor
        auto:   MISSION_ITEM_INT upload, read-back check, AUTO, arm, (MISSION_START), follow progress
        guided: GUIDED, arm, SET_POSITION_TARGET_LOCAL_NED look-ahead stream until at the goal
        adrc:   MANUAL, arm, ADRC on yaw/depth/roll/pitch + LOS surge/sway as RC_CHANNELS_OVERRIDE

The GCS always wins: a mode the executor did not ask for, as the autopilot's HEARTBEAT reports it,
stops the executor (a ground station's mode request only makes the companion ask for that
HEARTBEAT at once; the request itself may be aimed elsewhere, refused or forged);
MAV_CMD_USER_2 (to component 191) aborts and holds position (POSHOLD, else GUIDED hold).

Frames: the mission's local NED frame (metres from the map's south-west corner at the surface) is
used throughout; the autopilot's LOCAL_POSITION_NED frame (EKF origin) is converted at the edge.
Times: ``clock`` (seconds) is injected; vehicle time comes from ``time_boot_ms``.
"""

from __future__ import annotations

import copy
import math
import queue
import sys
import threading
import time
from concurrent.futures import Future
from collections import deque
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

from companion.config import EXECUTE_CHOICES, CompanionConfig, MissionReport  # noqa: F401 (re-exported)
from companion.errors import CompanionError, LinkError
from companion.executors import EXECUTORS
from companion.executors.base import BASE_STREAMS_HZ, GCS_TOOK_CONTROL, Executor
from companion.executors.hold import HoldExecutor
from companion.gcs_commands import answer, goal_of
from companion.mavlink.heartbeat import (OWN_COMPONENT, HeartbeatMonitor, Periodic,
                                         companion_heartbeat, is_autopilot_heartbeat, is_gcs_heartbeat)
from companion.mavlink.link import BaseLink, Link, Peer, mavlink
from companion.mavlink.param_fetch import ParamFetch, param_name
from companion.mavlink.router import COUNTERS_TOPIC, Decision, Router, target_of
from companion.mavlink.statustext import statustext_chunks  # noqa: F401 (re-exported)
from companion.routes import RoutePlanner, check_path  # noqa: F401 (check_path: re-exported)
from companion.vehicle_state import MODE_NAMES, MODES, VehicleState  # noqa: F401 (MODES: re-exported)

if TYPE_CHECKING:
    from companion.recording.api import LogRecorder

STREAMS_HZ = BASE_STREAMS_HZ
#: Pilot-input messages: sent under the override system id (the autopilot's SYSID_MYGCS), never ours.
PILOT_INPUT_TYPES = frozenset({"RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL"})
#: With no autopilot heard yet, say what we wait for after this long, then this often (companion clock, s).
WAIT_REPORT_S, WAIT_REPEAT_S = 5.0, 30.0
#: At most one HEARTBEAT request per this many seconds (companion clock) after GCS mode requests.
MODE_PROBE_MIN_S = 0.2
STREAM_REFRESH_S = 10.0  # re-send the stream requests this often (a lost request, a rebooted autopilot)
USER2_ABORT = "aborted by operator (USER_2)"
OPERATOR_STOPS = frozenset({GCS_TOOK_CONTROL, USER2_ABORT})
#: Record the link counters this often (companion clock, s): a killed companion's log still has them.
COUNTERS_PERIOD_S = 1.0


def open_links(config: CompanionConfig) -> list[BaseLink]:
    """The links ``config`` names: the autopilot's (``master``) first, then the ground stations'
    (``gcs``, ``gcs_listen``); all closed again if one cannot be opened (LinkError)."""
    links: list[BaseLink] = []
    try:
        links.append(Link("master", config.master, signing=config.signing))
        for i, conn in enumerate(config.gcs):
            links.append(Link("gcs" if i == 0 else f"gcs{i + 1}", conn, signing=config.signing))
        for i, conn in enumerate(config.gcs_listen):
            links.append(Link("gcs-listen" if i == 0 else f"gcs-listen{i + 1}", conn, signing=config.signing))
    except LinkError:
        for link in links:
            link.close()
        raise
    return links


class Companion:
    """The running companion. ``run()`` blocks; ``stop()`` ends it from any thread or signal."""

    def __init__(self, config: CompanionConfig, *, clock: Callable[[], float] = time.monotonic,
                 recorder: LogRecorder | None = None, log: Callable[[str], None] | None = None,
                 autopilot_exit: Callable[[], str | None] | None = None,
                 links: Sequence[BaseLink] | None = None) -> None:
        """``clock`` (s) drives every timeout and rate; frames are stamped by the links with UTC time.

        ``links``: the autopilot's link first, then the ground stations' (e.g. in-memory pairs in a
        test); None opens what ``config`` names (:func:`open_links`).

        ``autopilot_exit`` (when the autopilot is our child process, as in ``companion demo``)
        returns None while it runs, else why it ended: the loop then fails the mission with that
        reason and stops instead of waiting out its timeouts."""
        self._autopilot_exit = autopilot_exit
        self._planning_thread: int | None = None
        self._planner_lines: queue.SimpleQueue = queue.SimpleQueue()
        self._text_id = 0
        self._exit_checked_s = -math.inf
        self.cfg = config
        self.clock = clock
        self.recorder = recorder
        self._log_line = log or (lambda text: print(f"companion: {text}", file=sys.stderr, flush=True))
        self.mission = None
        self.routes: RoutePlanner | None = None
        if config.mission:
            from companion.mission.spec import load_mission

            self.mission = load_mission(config.mission)
            self.routes = RoutePlanner(self.mission, log=self._route_log)
        self._sonar = self._sonar_setup(config)
        self._echo = None
        if config.echosounder is not None:
            from companion.perception.ping2_client import Ping2Client
            from companion.perception.ping360_client import parse_sonar_address

            self._echo = Ping2Client(parse_sonar_address(config.echosounder))
        links = list(links) if links is not None else open_links(config)
        self.router = Router(links[0], links[1:], sysid=config.sysid, gcs_sysid=config.gcs_sysid)
        self.router.on_message = self._on_message
        self.router.on_setup_signing = self._setup_signing_allowed
        self.router.report_refusals(lambda text: self.log(text, level="warning"))
        if recorder is not None:
            self.attach_recorder(recorder)
        self.state = VehicleState()
        # Pilot input goes out under the GCS id the autopilot accepts it from (never a HEARTBEAT).
        self._pilot_mav = mavlink.MAVLink(None, config.pilot_sysid, OWN_COMPONENT)
        self.monitor = HeartbeatMonitor(timeout_s=config.heartbeat_timeout_s)
        self._hb = Periodic(period_s=1.0)
        self._counters_next_s: float | None = None  # the first record after one period (not all zeros)
        self._counters_failed = False
        self._stopping = False
        self.executor: Executor | None = None
        self._reported: Executor | None = None
        self.reports: list[MissionReport] = []
        # Flown track (vehicle time s, north m, east m), bounded for a long-running vehicle.
        self.track: deque[tuple[float, float, float]] = deque(maxlen=200_000)
        self._streams_hz: dict[int, float] = dict(STREAMS_HZ)
        self._streams_sent_s: float | None = None
        self._hb_refused = False
        self._mode_probe_s = -math.inf
        self._waiting_since_s: float | None = None
        self._wait_report_s = math.inf
        self.params: dict[str, float] = {}  # every PARAM_VALUE heard from the autopilot (whoever asked)
        self._param_types: dict[str, int] = {}
        self._param_fetch: ParamFetch | None = None  # the log's download of the parameter set
        self._params_logged = False
        self.setpoints_sent = 0
        self.overrides_sent = 0
        self._startup_flight = False
        self._stops = None
        if self.mission is not None and config.state_file:
            from companion.stopped import StopRecord, mission_fingerprint

            self._stops = StopRecord(config.state_file)
            self._fingerprint = mission_fingerprint(self.mission.path, self.mission.map_path)
        if self.routes is not None:
            # Plan before anything moves (and before a demo starts its emulator, whose vehicle would
            # drift meanwhile): a bad mission is bad input (exit 2), found at once.
            try:
                self.routes.plan_startup()
            except CompanionError:
                self.router.close()
                raise

    def _sonar_setup(self, config: CompanionConfig):
        """(client, replan settings) for ``--sonar``, checked before anything moves; None without it."""
        if config.sonar is None:
            return None
        from companion.errors import UsageError
        from companion.executors.replan import replan_settings
        from companion.perception.ping360_client import Ping360Client, parse_sonar_address, scan_settings

        if self.mission is None or config.execute not in ("guided", "auto"):
            raise UsageError("--sonar needs --mission and --execute guided or auto (it replans the mission's path)")
        where = str(self.mission.path)
        scan = scan_settings(self.mission.sonar, f"{where}: [sonar]")
        replan = replan_settings(self.mission.replan, self.mission.sonar, where)
        return Ping360Client(parse_sonar_address(config.sonar), scan), replan

    # -- logging ---------------------------------------------------------------------------------
    def log(self, text: str, *, level: str = "info", gcs: bool = False) -> None:
        """A log line to stderr and the recorder; ``gcs`` also sends it as STATUSTEXT."""
        self._log_line(text)
        if self.recorder is not None:
            self.recorder.record_event(text, level=level)
        if gcs and self.cfg.statustext:
            sev = {"info": mavlink.MAV_SEVERITY_INFO, "warning": mavlink.MAV_SEVERITY_WARNING,
                   "error": mavlink.MAV_SEVERITY_ERROR}.get(level, mavlink.MAV_SEVERITY_INFO)
            for msg in statustext_chunks(sev, "companion: " + text, self._next_text_id()):
                self.router.send_own(msg, to="gcs")

    def _next_text_id(self) -> int:
        self._text_id = self._text_id % 65535 + 1
        return self._text_id

    def _executor_log(self, text: str, level: str, gcs: bool) -> None:
        self.log(text, level=level, gcs=gcs)

    def _route_log(self, text: str, level: str = "info", gcs: bool = False) -> None:
        if self._planning_thread is not None and threading.get_ident() == self._planning_thread:
            self._planner_lines.put((text, level, gcs))  # sent by the loop: links are not thread-safe
            return
        self.log(text, level=level, gcs=gcs)

    def attach_recorder(self, recorder: LogRecorder) -> None:
        """Log every frame in/out per link, planner output and events to ``recorder``."""
        self.recorder = recorder
        self.router.on_frame = self._record_frame
        if self.routes is not None:
            self.routes.attach_recorder(recorder)

    def _record_frame(self, peer: Peer, msg: mavlink.MAVLink_message, raw: bytes, t: float, direction: str) -> None:
        self.recorder.record_frame(peer.link, direction, raw, msg, int(t * 1e9))

    # -- incoming --------------------------------------------------------------------------------
    def _on_message(self, peer: Peer, msg: mavlink.MAVLink_message, from_master: bool, decision: Decision) -> None:
        mtype = msg.get_type()
        now = self.clock()
        if from_master:
            self._on_vehicle_message(msg, mtype, now, for_us=decision.local)
            return
        # From a ground station.
        if decision.local and mtype in ("COMMAND_LONG", "COMMAND_INT") and target_of(msg)[1] == OWN_COMPONENT:
            self._on_own_command(msg)
            return
        ex = self.executor
        if ex is None or ex.done:
            return
        if is_gcs_heartbeat(msg) and hasattr(ex, "on_gcs_heartbeat"):
            ex.on_gcs_heartbeat(msg.get_srcSystem(), now)
        if mtype == "SET_MODE" or (mtype in ("COMMAND_LONG", "COMMAND_INT")
                                   and msg.command == mavlink.MAV_CMD_DO_SET_MODE):
            self._mode_requested(msg, now)

    def _mode_requested(self, msg: mavlink.MAVLink_message, now: float) -> None:
        """A ground station asked our autopilot for a mode: ask the autopilot for its HEARTBEAT now.

        The request itself stops nothing (it may be aimed at another system, come from anyone, or be
        refused): the mode the autopilot reports decides (the executor stops when its HEARTBEAT shows
        a mode it did not ask for). Asking at once spares waiting up to a second for the 1 Hz one.
        """
        st = self.state
        if st.sysid is None or target_of(msg)[0] != st.sysid or now - self._mode_probe_s < MODE_PROBE_MIN_S:
            return
        self._mode_probe_s = now
        self.send(mavlink.MAVLink_command_long_message(st.sysid, st.compid, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                       mavlink.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0))

    def _setup_signing_allowed(self, peer: Peer, msg: mavlink.MAVLink_message, raw: bytes) -> bool:
        """Forward a ground station's SETUP_SIGNING to the autopilot (and take the key ourselves)?

        ArduPilot (GCS_Signing.cpp) takes SETUP_SIGNING while disarmed from any link whose signing
        check the frame passed, and applies the key to all its links. Through the companion it is
        forwarded only when: the companion signs (it must take the key too, or be locked out), the
        frame was signed with the current key, it comes from the commanding ground station
        (``gcs_sysid``), it is aimed at the vehicle (not broadcast), the vehicle is known disarmed,
        the key is not all zeros (signing off is done on the vehicle's own link) and it can be saved
        in the companion's key file (a passphrase key could not outlive a restart). Then every link of
        ours signs with the new key. Otherwise refused, said to the ground station."""
        from companion.mavlink.signing import SigningKey, signed_frame

        st, signing, src = self.state, self.cfg.signing, msg.get_srcSystem()
        why = None
        if signing is None:
            why = "the companion does not sign (start it with --signing-key FILE, see docs/security.md)"
        elif not signed_frame(raw):
            why = "it is not signed with the current key"
        elif self.cfg.gcs_sysid is not None and src != self.cfg.gcs_sysid:
            why = f"only the ground station system {self.cfg.gcs_sysid} may change the key"
        elif st.sysid is None or msg.target_system != st.sysid:
            why = f"it must be aimed at the vehicle (system {st.sysid if st.sysid is not None else '?'})"
        elif st.armed or st.custom_mode is None:
            why = "the vehicle is armed" if st.armed else "the vehicle's arming state is not known yet"
        elif not any(msg.secret_key):
            why = "an all-zero key turns signing off: do that on the vehicle's own link"
        elif signing.key_file is None:
            why = "the companion's key comes from a passphrase and a new key could not outlive a restart"
        if why is None:
            previous = signing.key
            signing.set_key(SigningKey(bytes(msg.secret_key)))
            if not signing.save_key():
                signing.set_key(previous)
                why = f"cannot save the new key to {signing.key_file}"
        if why is not None:
            self.log(f"SETUP_SIGNING from {src} refused: {why}", level="warning", gcs=True)
            return False
        self.log(f"SETUP_SIGNING from {src}: forwarded to the autopilot; the companion signs with the new key "
                 f"(saved to {signing.key_file})", level="warning", gcs=True)
        return True

    def _on_vehicle_message(self, msg: mavlink.MAVLink_message, mtype: str, now: float, for_us: bool = True) -> None:
        """Telemetry updates the state; the executor sees what is untargeted or addressed to us
        (not the ACKs and mission requests meant for a ground station)."""
        st = self.state
        if mtype == "HEARTBEAT":
            if not is_autopilot_heartbeat(msg):
                return
            if st.sysid is None:
                # Heard on the autopilot link: this is the vehicle, whatever a GCS-side frame said
                # about its system id (the heartbeat check in tick() keeps us from masking a GCS).
                sysid = msg.get_srcSystem()
                st.sysid, st.compid = sysid, msg.get_srcComponent()
                self.router.set_sysid(sysid)
            if msg.get_srcSystem() != st.sysid:
                return
            previous_s = self.monitor.last_s
            event = self.monitor.on_heartbeat(now)
            if event == "first":
                self.log(f"autopilot {st.sysid}/{st.compid} heard on {self.cfg.master}")
            elif event == "recovered":
                self.log(f"autopilot heartbeat back after {now - previous_s:.1f} s without one",
                         level="warning", gcs=True)
            if event is not None:
                self._request_streams(now)
        elif st.sysid is None or msg.get_srcSystem() != st.sysid:
            return
        changed = st.update(msg, now, mission_origin=self.mission.origin if self.mission else None)
        if mtype == "GLOBAL_POSITION_INT" and st.north_m is not None:
            self.track.append((msg.time_boot_ms / 1000.0, st.north_m, st.east_m))
        elif mtype == "PARAM_VALUE":
            self._on_param(msg, now)
        if self.executor is not None and not self.executor.done and (for_us or mtype == "HEARTBEAT"):
            self._send(self.executor.on_message(msg, now, changed))
            self._finish_if_done()

    def _on_param(self, msg: mavlink.MAVLink_message, now: float) -> None:
        """Collect the parameter set (whoever asked for it: a GCS's download fills gaps too) and
        log it once the download has every index."""
        name = param_name(msg.param_id)
        self.params[name] = float(msg.param_value)
        self._param_types[name] = int(msg.param_type)
        fetch = self._param_fetch
        if fetch is not None and not fetch.done:
            self._send(fetch.on_message(msg, now))
            self._log_params_when_fetched()

    def _log_params_when_fetched(self) -> None:
        fetch = self._param_fetch
        if fetch is None or not fetch.done or self._params_logged:
            return
        self._params_logged = True
        if fetch.error is not None:
            self.log(f"vehicle parameters not logged: {fetch.error}", level="warning")
            return
        names = list(fetch.by_index.values())
        self.recorder.record_params({n: self.params[n] for n in names},
                                    types={n: self._param_types[n] for n in names})
        self.log(f"vehicle parameters logged: {len(names)} ({fetch.read_requests} read again by index)")

    def _ack(self, msg: mavlink.MAVLink_message, result: int) -> None:
        ack = mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        self.router.send_own(ack, to="gcs")

    @property
    def flying(self) -> bool:
        return self.executor is not None and not self.executor.done and not isinstance(self.executor, HoldExecutor)

    def _on_own_command(self, msg: mavlink.MAVLink_message) -> None:
        """USER_1 / USER_2 / others to component 191, as :func:`companion.gcs_commands.answer` decides."""
        reply = answer(msg.command, goal_of(msg) if msg.command == mavlink.MAV_CMD_USER_1 else (0.0, 0.0, 0.0),
                       refusal=self.routes.goal_refusal if self.routes is not None else None, flying=self.flying)
        self._ack(msg, reply.result)
        if reply.text:
            self.log(reply.text, level=reply.level, gcs=True)
        if reply.abort:
            self._send(self.executor.stop(USER2_ABORT, neutral=True))
            self._finish_executor()
            self._start(HoldExecutor(self.state, settings=self.cfg.executor_settings(), log=self._executor_log))
        if reply.fly is not None:
            self.start_executor(reply.fly)

    # -- outgoing --------------------------------------------------------------------------------
    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.router.send_own(msg, to="master")

    def _send(self, msgs: Iterable[mavlink.MAVLink_message]) -> None:
        for msg in msgs:
            mtype = msg.get_type()
            if mtype in PILOT_INPUT_TYPES:
                self._send_pilot_input(msg)
                continue
            if mtype == "SET_POSITION_TARGET_LOCAL_NED":
                self.setpoints_sent += 1
            self.send(msg)

    def _send_pilot_input(self, msg: mavlink.MAVLink_message) -> None:
        """Encode under the override system id and write to the autopilot link only."""
        self.router.send_as(msg, self._pilot_mav)
        self.overrides_sent += 1

    def _request_streams(self, now: float) -> None:
        """SET_MESSAGE_INTERVAL for every stream we (and the executor) need; fire and forget, refreshed."""
        if self.state.sysid is None:
            return
        ts, tc = (self.state.sysid, self.state.compid)
        for msg_id, hz in self._streams_hz.items():
            self.send(mavlink.MAVLink_command_long_message(ts, tc, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                                                           1e6 / hz, 0, 0, 0, 0, 0))
        if self._streams_sent_s is None:
            self.send(mavlink.MAVLink_command_long_message(ts, tc, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                           mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 0, 0, 0, 0, 0, 0))
            if self.recorder is not None and self._param_fetch is None:
                # The log keeps the vehicle's parameter set (replay serves it to ground stations),
                # downloaded in full as a GCS does: the list, then the gaps by index (a lossy link).
                self._param_fetch = ParamFetch(target_system=ts, target_component=tc)
                self._send(self._param_fetch.start(now))
        self._streams_sent_s = now

    def _set_streams(self, rates: dict[int, float], now: float) -> None:
        rates = {**STREAMS_HZ, **rates}
        if rates != self._streams_hz:
            self._streams_hz = rates
            self._request_streams(now)

    # -- the executor ------------------------------------------------------------------------------
    def start_executor(self, goal: tuple[float, float, float | None] | None) -> None:
        """Plan ``goal`` (latitude, longitude in degrees, depth in metres or None; None: the mission file's) and fly it with the configured executor."""
        from companion.executors.adrc import AdrcSettings

        self.track.clear()
        self.routes.info = {}
        cls = EXECUTORS[self.cfg.execute]
        kw: dict[str, Any] = {}
        if self.cfg.execute == "auto" and self.recorder is not None:
            kw["on_mission"] = self.recorder.record_mission
        if self.cfg.execute == "auto" and goal is None:
            kw["planned"] = self._planned_items  # a vehicle already flying the mission file's plan: attach
        if self.cfg.execute == "adrc":
            kw["adrc"] = AdrcSettings(rate_hz=self.cfg.control_rate_hz, message=self.cfg.override_message,
                                      controller=self.cfg.controller, vehicle=self.cfg.vehicle,
                                      gcs_sysid=self.cfg.pilot_sysid,
                                      gcs_timeout_s=self.cfg.gcs_timeout_s, gcs_loss_action=self.cfg.gcs_loss_action)
            if self.recorder is not None:
                kw["on_control"] = self._record_control
        if self._sonar is not None:
            from companion.executors.replan import ReplanningAuto, ReplanningGuided

            cls = ReplanningAuto if self.cfg.execute == "auto" else ReplanningGuided
            kw.update(mission=self.mission, sonar=self._sonar[0], replan=self._sonar[1], recorder=self.recorder)
        self._startup_flight = goal is None
        ex = cls(self.state, plan=lambda st: self._plan_in_worker(goal, st, mission_items=self.cfg.execute == "auto"),
                 mission_origin=self.mission.origin,
                 settings=self.cfg.executor_settings(), log=self._executor_log, link_alive=lambda: self.monitor.alive,
                 **kw)
        self._start(ex)

    def _plan_in_worker(self, goal: tuple[float, float, float | None] | None, state: VehicleState, *, mission_items: bool) -> Future:
        """The route to ``goal`` planned in a worker thread, as a Future: the loop keeps routing
        meanwhile (a plan can take seconds, and a GCS's heartbeats stalled for FS_GCS_TIMEOUT, 5 s,
        trigger the autopilot's GCS failsafe). The planner's log lines wait for the loop (:meth:`tick`)."""
        future: Future = Future()
        snapshot = copy.copy(state)  # the loop goes on updating the live state

        def work() -> None:
            self._planning_thread = threading.get_ident()
            try:
                future.set_result(self.routes.route(goal, snapshot, mission_items=mission_items))
            except BaseException as exc:  # noqa: BLE001 - handed to the executor, which reports it
                future.set_exception(exc)
            finally:
                self._planning_thread = None

        threading.Thread(target=work, name="planner", daemon=True).start()
        return future

    def _planned_items(self) -> tuple:
        """The mission file's plan as mission items (what a previous run of ours uploaded)."""
        from companion.mission.items import items_for_mission

        return tuple(items_for_mission(self.routes.startup[1], self.mission))

    def _record_control(self, axis: str, reference: float, measurement: float, eso: Sequence[float], output: float,
                        detail: Mapping[str, Any] | None = None) -> None:
        self.recorder.record_control(axis, reference, measurement, eso, output, detail=detail)

    def _start(self, ex: Executor) -> None:
        self.executor = ex
        now = self.clock()
        self._set_streams(ex.streams_hz, now)
        self._send(ex.start(now))
        self._finish_if_done()

    def _finish_if_done(self) -> None:
        ex = self.executor
        if ex is not None and ex.done:
            self._finish_executor()
            if ex.outcome.hold and not self._stopping and self.executor is ex:
                self._start(HoldExecutor(self.state, settings=self.cfg.executor_settings(), log=self._executor_log))

    def _finish_executor(self) -> None:
        """Report the ended flight executor once (a hold after an abort is not a mission)."""
        ex = self.executor
        if ex is None or ex is self._reported or isinstance(ex, HoldExecutor):
            return
        self._reported = ex
        out = ex.outcome
        self._set_streams({}, self.clock())
        kw: dict[str, Any] = dict(self.routes.info) if self.routes is not None else {}
        if ex.started_boot_ms is not None:
            kw.update(mission_time_s=(self.state.time_boot_ms - ex.started_boot_ms) / 1000.0,
                      track_ne=tuple(self.track))
        report = MissionReport(success=out.success, reason=out.reason, mode=ex.name,
                               result=out.result.result if out.result is not None else None, **kw)
        if self._startup_flight and (out.reason == USER2_ABORT or ex.mode_taken):
            self._record_operator_stop(out.reason)  # before the report: whoever waits for it sees both
        self.reports.append(report)
        if out.success:
            self.log(f"mission complete: goal reached ({ex.name})", gcs=True)
        elif out.hold or out.reason in (*OPERATOR_STOPS, "shutting down"):
            self.log(f"mission stopped: {out.reason}", level="warning", gcs=True)
        else:
            self.log(f"mission failed: {out.reason}", level="error", gcs=True)

    # -- the loop --------------------------------------------------------------------------------
    def _operator_stopped_before(self) -> bool:
        """True (said on stderr, in the log and to the GCS) when an operator stopped this mission
        before a restart; ``fly_again`` clears the record instead."""
        if self._stops is None:
            return False
        if self.cfg.fly_again:
            self._stops.clear()
            return False
        stop = self._stops.stopped(self._fingerprint)
        if stop is None:
            return False
        why = (f"not flying {self.mission.name}: an operator stopped it at {stop.get('at')} ({stop.get('reason')}); "
               "send USER_1 for a goal, or restart with --fly-again")
        self.log(why, level="warning", gcs=True)
        self.reports.append(MissionReport(success=False, reason=why, mode=self.cfg.execute))
        return True

    def _record_operator_stop(self, reason: str) -> None:
        if self._stops is None:
            return
        try:
            self._stops.record(self._fingerprint, str(self.mission.path), reason)
        except OSError as exc:
            self.log(f"cannot keep the operator's stop in {self._stops.path}: {exc.strerror or exc} "
                     "(a restart would fly the mission again)", level="error", gcs=True)

    def run(self) -> int:
        """Route until stopped (or, with ``once``, until the first mission ends); returns the exit code."""
        if self.mission is not None and not self._operator_stopped_before():
            self.start_executor(None)
        try:
            while not self._stopping:
                ex = self.executor
                wait_s = 0.02
                if ex is not None and not ex.done:
                    wait_s = min(wait_s, max(0.0, ex.next_deadline - self.clock()))
                self.router.poll(wait_s)
                self.tick(self.clock())
                if self._autopilot_gone():
                    break
                if self.cfg.once and self.reports and (self.executor is None or self.executor.done):
                    break  # not before a hold that followed the mission is in place (POSHOLD confirmed)
        finally:
            self._stopping = True
            ex = self.executor
            if ex is not None and not ex.done:
                self._send(ex.stop("shutting down", neutral=True))
                self._finish_executor()
            self.router.shutdown(self.log, self.recorder)
            if self._sonar is not None:
                self._sonar[0].stop()
                self._sonar[0].close()
            if self._echo is not None:
                self._echo.close()
        if self.cfg.once:
            return 0 if self.reports and self.reports[-1].success else 1
        return 0

    def _autopilot_gone(self) -> bool:
        """True (mission failed, said on stderr, to the GCS and in the log) once the autopilot
        process exited; checked every 0.1 s of the companion clock."""
        now = self.clock()
        if self._autopilot_exit is None or now - self._exit_checked_s < 0.1:
            return False
        self._exit_checked_s = now
        why = self._autopilot_exit()
        if why is None:
            return False
        ex = self.executor
        if ex is not None and not ex.done:
            self._send(ex.stop(why))
            self._finish_executor()
        else:
            self.log(f"autopilot process gone: {why}", level="error", gcs=True)
        return True

    def _say_what_we_wait_for(self, now: float) -> None:
        """While no autopilot heartbeat was ever heard: after WAIT_REPORT_S, and then every
        WAIT_REPEAT_S, say what the companion waits for and what to check."""
        if self.monitor.last_s is not None:
            return
        if self._waiting_since_s is None:
            self._waiting_since_s = now
            self._wait_report_s = now + WAIT_REPORT_S
        if now < self._wait_report_s:
            return
        self._wait_report_s = now + WAIT_REPEAT_S
        self.log(f"waiting for the autopilot: no HEARTBEAT on --master {self.cfg.master} for "
                 f"{now - self._waiting_since_s:.0f} s; check that the autopilot (or companion-sitl) runs, that "
                 "--master names its port or device, and that nothing else holds that port", level="warning")

    def tick(self, now: float) -> None:
        self._say_what_we_wait_for(now)
        while not self._planner_lines.empty():
            text, level, gcs = self._planner_lines.get_nowait()
            self.log(text, level=level, gcs=gcs)
        if self._hb.due(now):
            if self.router.sysid in self.router.gcs_sysids:
                # Never heartbeat under a GCS's system id: it would mask the GCS failsafe.
                if not self._hb_refused:
                    self._hb_refused = True
                    self.log(f"not sending HEARTBEAT: system id {self.router.sysid} is used by a ground station",
                             level="error")
            else:
                if self._hb_refused:
                    self._hb_refused = False
                    self.log(f"sending HEARTBEAT again: no ground station heartbeats as system {self.router.sysid}",
                             level="warning")
                self.router.send_own(companion_heartbeat(), to="both")
        if self.monitor.check(now) == "lost":
            ex = self.executor
            doing = getattr(ex, "link_loss_note", "") if self.flying else ""
            self.log(f"autopilot heartbeat lost (> {self.cfg.heartbeat_timeout_s:g} s)" + (f": {doing}" if doing else ""),
                     level="warning", gcs=True)
        if self.recorder is not None:
            if self._counters_next_s is None:
                self._counters_next_s = now + COUNTERS_PERIOD_S
            elif now >= self._counters_next_s:
                self._counters_next_s = max(self._counters_next_s + COUNTERS_PERIOD_S, now)
                self.record_counters()
        if self.monitor.alive and (self._streams_sent_s is None or now - self._streams_sent_s >= STREAM_REFRESH_S):
            self._request_streams(now)
        fetch = self._param_fetch
        if fetch is not None and not fetch.done and self.monitor.alive:
            self._send(fetch.on_tick(now))  # re-asks after 1 s of quiet; gives up after its rounds
            self._log_params_when_fetched()
        if self._echo is not None:
            self._forward_altitude(now)
        ex = self.executor
        if ex is not None and not ex.done and not self._stopping:
            self._send(ex.tick(now))
            self._finish_if_done()

    def _forward_altitude(self, now: float) -> None:
        """The Ping2's newest reading to the autopilot as DISTANCE_SENSOR (as BlueOS does)."""
        from companion.perception.ping2_client import distance_sensor

        readings = self._echo.poll(now)
        if readings and self.monitor.alive:
            msg = distance_sensor(readings[-1], self.state.time_boot_ms)
            if msg is not None:
                self.send(msg)

    def record_counters(self) -> None:
        """One ``/companion/link_counters`` record (every :data:`COUNTERS_PERIOD_S` and at shutdown)."""
        try:
            self.recorder.record_json(COUNTERS_TOPIC, self.router.counters(), schema_name="companion.LinkCounters")
        except Exception as exc:  # noqa: BLE001 - a failing log must not stop the routing
            if not self._counters_failed:
                self._counters_failed = True
                self._log_line(f"cannot record link counters: {exc}")

    def stop(self) -> None:
        """End the loop (from any thread or a signal handler); the loop stops the executor."""
        self._stopping = True
