"""``companion bench reliability``: the companion and the emulator through the seeded fault proxy.

Everything runs over loopback UDP with the emulator as its own process (``python -m sitl`` at a
speed-up) and :class:`~lab.testing.faults.FaultProxy` threads in the links. Scenarios
(``--only NAME``, repeatable; default all):

* ``upload``: the companion's mission client uploads a 10-waypoint mission, downloads it again and
  compares, ``--tries`` times per ``--loss`` rate (loss each way + duplicates, reordering, delay).
* ``params``: a GCS fetches every parameter *through the companion* as MAVProxy/QGroundControl do
  (PARAM_REQUEST_LIST, then PARAM_REQUEST_READ by index for the gaps), with ``--flight-loss`` on
  both links (GCS <-> companion and companion <-> emulator).
* ``guided`` / ``adrc``: the companion flies scene-2 with ``--execute guided|adrc`` at
  ``--flight-loss`` between companion and emulator; completed = the goal was reached.
* ``soak``: the companion as its own process (``companion run`` with an MCAP log) flies scene-2 to
  the goal and back again and again for ``--soak-hours`` of vehicle time at ``--soak-speedup``, with
  ``--soak-loss`` on its autopilot link; a GCS (this process) sends each new goal (MAV_CMD_USER_1)
  and counts the outcomes. Memory: RSS of the companion, its log writer and the emulator, mean of
  the last quarter of the soak against the first. Log: the MCAP reads back, holds every mission
  and every frame the companion's links counted.

``--table security`` is :mod:`lab.bench.security`'s table (the issue-22 probes, one row each).

``--table link-cuts`` is :mod:`lab.bench.link_cuts`'s table (also ``companion bench link_cuts``: the
autopilot link cut for 5 s, a GCS link for 8 s, mid-mission, and a SIGKILLed companion restarted).

One table row per scenario and rate: fault, rate, completed/attempted, datagrams the proxies
dropped vs delivered, crashes (must be 0), memory growth, log completeness, wall seconds. Every
number comes from the run. Other scenarios add a function to :data:`SCENARIOS` that returns
:class:`Row` objects (and, if they need flags, to :func:`register`).
"""

from __future__ import annotations

import argparse
import math
import os
import queue
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from companion.argtypes import non_negative_int, positive_float, positive_int
from lab.processes import stop_process

SCENE = "scene-2"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reliability", help="lossy links, parameter fetch, lossy flights and a soak (fault proxy)")
    p.add_argument("--only", action="append", choices=tuple(SCENARIOS), default=None, metavar="NAME",
                   help=f"run only these scenarios, repeatable ({', '.join(SCENARIOS)}; default all)")
    p.add_argument("--tries", type=positive_int, default=100, help="uploads per loss rate (default 100)")
    p.add_argument("--loss", type=float, action="append", default=None, metavar="P",
                   help="upload: loss rate each way, repeatable (default 0.2 and 0.3)")
    p.add_argument("--duplicate", type=float, default=0.02, help="duplicate rate each way (default 0.02)")
    p.add_argument("--reorder", type=float, default=0.02, help="reorder rate each way (default 0.02)")
    p.add_argument("--delay-ms", type=float, default=5.0, help="one-way delay (default 5 ms, plus 5 ms jitter)")
    p.add_argument("--timeout", type=positive_float, default=None, metavar="S",
                   help="uploader's wait before a retry (default: the protocol's, 1.5 s)")
    p.add_argument("--retries", type=positive_int, default=None,
                   help="uploader retries per step (default: the protocol's)")
    p.add_argument("--flight-loss", type=float, default=0.1, metavar="P",
                   help="params/guided/adrc: loss each way (default 0.1)")
    p.add_argument("--flights", type=positive_int, default=3, help="params/guided/adrc: tries each (default 3)")
    p.add_argument("--soak-hours", type=positive_float, default=1.0, metavar="H",
                   help="soak length in hours of vehicle time (default 1)")
    p.add_argument("--soak-speedup", type=positive_float, default=10.0, help="soak emulator speed-up (default 10)")
    p.add_argument("--soak-loss", type=float, default=0.02, metavar="P",
                   help="soak: loss each way on the autopilot link (default 0.02)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--table", choices=("all", "faults", "uploads", "link-cuts", "security"), default="all",
                   help="faults: the fault table (--only picks its scenarios; uploads = --only upload); "
                        "link-cuts: link cuts and a SIGKILL + restart, its own table; security: the issue-22 "
                        "probes (spoofing, forgery, replay, floods, crafted input; lab.bench.security); default all")
    p.set_defaults(func=run)


@dataclass
class Row:
    """One line of the table (see the module docstring); ``memory``/``log`` are "-" where not measured."""

    fault: str
    rate: float
    completed: int
    attempted: int
    dropped: int
    delivered: int
    crashes: int
    seconds: float
    memory: str = "-"
    log: str = "-"
    failures: list[str] = field(default_factory=list)
    details: dict = field(default_factory=dict)


def _proxy_totals(*proxies) -> tuple[int, int]:
    """(dropped, delivered) datagrams over every direction of ``proxies``."""
    dropped = sum(p.stats.up.dropped + p.stats.down.dropped for p in proxies)
    delivered = sum(p.stats.up.delivered + p.stats.down.delivered for p in proxies)
    return dropped, delivered


def _faults(loss: float, args=None):
    from lab.testing.faults import Faults

    dup = getattr(args, "duplicate", 0.0) if args is not None else 0.0
    reo = getattr(args, "reorder", 0.0) if args is not None else 0.0
    d = (getattr(args, "delay_ms", 0.0) if args is not None else 0.0) / 1000
    return Faults(drop=loss, duplicate=dup, reorder=reo, delay_s=d, jitter_s=d)


class _Client:
    """One MAVLink endpoint on a :class:`Link` (as ``send``/``recv`` for the mission protocol):
    ``recv`` keeps only the message types in ``keep`` (None: all)."""

    def __init__(self, conn: str, *, sysid: int = 1, compid: int = 191, keep: Callable[[str], bool] | None = None,
                 ) -> None:
        from companion.mavlink.link import Link

        self.link = Link("master", conn)
        self.link.set_source(sysid, compid)
        self.keep = keep
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()

    def send(self, msg) -> None:
        self.link.send(self.link.pack(msg))

    def recv(self, timeout_s: float):
        try:
            return self.inbox.get_nowait()
        except queue.Empty:
            pass
        fd = self.link.fileno()
        if fd is not None:
            ready, _, _ = select.select([fd], [], [], timeout_s)
            if ready:
                for _, msg, _, _ in self.link.read():
                    if self.keep is None or self.keep(msg.get_type()):
                        self.inbox.put(msg)
        try:
            return self.inbox.get_nowait()
        except queue.Empty:
            return None

    def close(self) -> None:
        self.link.close()


def mission(n: int = 10):
    from companion.mission.items import mission_items

    class _Wp:
        def __init__(self, i: int) -> None:
            self.lat, self.lon, self.depth_m = 33.8103 + i * 2e-5, -118.3938 + (i % 3) * 2e-5, 1.0 + 0.1 * i

    return mission_items([_Wp(i) for i in range(n)], cruise_speed_m_s=0.8, acceptance_radius_m=0.5)


def _start_emulator(seed: int, speedup: float, *args: str):
    """The emulator as its own process (as in a real deployment) on a free loopback port."""
    from companion.mavlink.ports import free_udp_port
    from lab.launch import EmulatorProcess

    port = free_udp_port()
    return EmulatorProcess("--seed", str(seed), *args, port=port, speedup=speedup), port


def _stop_emulator(proc) -> tuple[dict, bool]:
    """(its JSON summary, crashed): crashed = it died by itself, wrote no summary or left a traceback."""
    crashed = not proc.alive()
    summary = proc.stop()
    return (dict(summary) if summary else {}), crashed or summary is None or "Traceback" in proc.stderr


# -- mission upload + read-back ----------------------------------------------------------------------
@dataclass
class TrialResult:
    completed: int
    attempted: int
    failures: list[str]
    proxy: object
    client_counters: dict
    emulator_counters: dict
    seconds: float
    crashes: int


def upload_trials(tries: int, *, loss: float, duplicate: float = 0.0, reorder: float = 0.0, delay_s: float = 0.0,
                  jitter_s: float = 0.0, seed: int = 0, timeout_s: float | None = None, retries: int | None = None,
                  speedup: float = 5.0) -> TrialResult:
    """``tries`` upload-and-verify rounds through a fault proxy with ``loss`` each way (see module docstring);
    ``timeout_s``/``retries`` None: the mission protocol's defaults."""
    from companion.errors import MissionUploadError
    from companion.mavlink.heartbeat import companion_heartbeat
    from companion.mission import protocol
    from lab.testing.faults import FaultProxy, Faults

    proc, port = _start_emulator(seed, speedup)
    faults = Faults(drop=loss, duplicate=duplicate, reorder=reorder, delay_s=delay_s, jitter_s=jitter_s)
    proxy = FaultProxy(("127.0.0.1", port), up=faults, down=faults, seed=seed).start()
    client = _Client(f"udpout:127.0.0.1:{proxy.address[1]}", keep=lambda t: t.startswith("MISSION"))
    items = mission()
    failures: list[str] = []
    kw = dict(timeout_s=protocol.TIMEOUT_S if timeout_s is None else timeout_s,
              retries=protocol.RETRIES if retries is None else retries)
    t0 = time.monotonic()
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and client.link.counters.frames_in == 0:  # the emulator is up
            client.send(companion_heartbeat())
            client.recv(0.2)
        for _ in range(tries):
            try:
                protocol.upload_and_verify(items, send=client.send, recv=client.recv, target_system=1,
                                           target_component=1, **kw)
            except MissionUploadError as exc:
                failures.append(str(exc))
            while client.recv(0.0) is not None:  # late answers of this try must not confuse the next
                pass
    finally:
        seconds = time.monotonic() - t0
        client.close()
        proxy.stop()
        summary, crashed = _stop_emulator(proc)
    return TrialResult(completed=tries - len(failures), attempted=tries, failures=failures, proxy=proxy.stats,
                       client_counters=client.link.counters.as_dict(), emulator_counters=summary.get("link", {}),
                       seconds=seconds, crashes=int(crashed))


def _upload_rows(args) -> list[Row]:
    rows = []
    for loss in args.loss or [0.2, 0.3]:
        r = upload_trials(args.tries, loss=loss, duplicate=args.duplicate, reorder=args.reorder,
                          delay_s=args.delay_ms / 1000, jitter_s=args.delay_ms / 1000, seed=args.seed,
                          timeout_s=args.timeout, retries=args.retries)
        st = r.proxy
        rows.append(Row("mission upload+verify", loss, r.completed, r.attempted, st.up.dropped + st.down.dropped,
                        st.up.delivered + st.down.delivered, r.crashes, r.seconds, failures=r.failures,
                        details={"client lost": r.client_counters["lost"],
                                 "emulator lost": r.emulator_counters.get("lost", "?")}))
    return rows


# -- the companion in process, between two proxies --------------------------------------------------
class InProcessCompanion:
    """A :class:`~companion.runtime.Companion` run in a thread; an exception in it is a crash."""

    def __init__(self, config) -> None:
        from companion.runtime import Companion

        self.lines: list[str] = []
        self.companion = Companion(config, log=self.lines.append)
        self.code: int | None = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="companion", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.code = self.companion.run()
        except BaseException as exc:  # noqa: BLE001 - counted as a crash
            self.error = exc

    def stop(self) -> None:
        self.companion.stop()
        self.thread.join(10)

    @property
    def crashed(self) -> bool:
        return self.error is not None or self.thread.is_alive()


def _mission_path() -> str:
    from companion.mission.shipped import resolve_mission

    return str(resolve_mission(SCENE))


def param_fetch_trial(*, loss: float, seed: int = 0, speedup: float = 5.0, faults=None, deadline_s: float = 120.0
                      ) -> tuple[Row, dict]:
    """One full parameter fetch by a GCS through the companion with ``loss`` on both links.

    Topology: GCS (255/190) -> proxy -> companion ``gcs-listen`` ... companion ``master`` -> proxy ->
    emulator. The GCS beats at 1/speedup s so the emulator's GCS failsafe sees it. Returns the row
    and {"values": {name: value}, "count": n, "by_name": PARAM_VALUE for one name asked by name}."""
    from companion.mavlink.link import mavlink
    from companion.mavlink.ports import free_udp_port
    from companion.mavlink.param_fetch import ParamFetch, param_name
    from companion.runtime import CompanionConfig
    from lab.testing.faults import FaultProxy

    f = faults or _faults(loss)
    proc, port = _start_emulator(seed, speedup)
    vehicle_side = FaultProxy(("127.0.0.1", port), up=f, down=f, seed=seed).start()
    listen = free_udp_port()
    gcs_side = FaultProxy(("127.0.0.1", listen), up=f, down=f, seed=seed + 1).start()
    comp = InProcessCompanion(CompanionConfig(master=f"udpout:127.0.0.1:{vehicle_side.address[1]}",
                                              gcs=(), gcs_listen=(f"udpin:127.0.0.1:{listen}",)))
    gcs = _Client(f"udpout:127.0.0.1:{gcs_side.address[1]}", sysid=255, compid=190)
    fetch = ParamFetch(target_system=1, target_component=1)
    by_name = None
    asked_by_name_s = -math.inf
    t0 = time.monotonic()
    beat_s = min(1.0, 1.0 / speedup)
    try:
        last_beat = -math.inf
        started = False
        end = t0 + deadline_s
        while time.monotonic() < end and not (fetch.done and (fetch.error is not None or by_name is not None)):
            now = time.monotonic()
            if now - last_beat >= beat_s:
                gcs.send(gcs_heartbeat())
                last_beat = now
            msg = gcs.recv(0.02)
            now = time.monotonic()
            if not started and msg is not None and msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                started = True  # the vehicle is heard through the companion: ask, as a GCS does on connect
                for m in fetch.start(now):
                    gcs.send(m)
            if not started:
                continue
            if msg is not None:
                fetch.on_message(msg, now)
                if (asked_by_name_s > -math.inf and msg.get_type() == "PARAM_VALUE"
                        and param_name(msg.param_id) == "WPNAV_SPEED"):
                    by_name = msg
            for m in fetch.on_tick(now):
                gcs.send(m)
            if fetch.done and fetch.error is None and by_name is None and now - asked_by_name_s >= 0.5:
                # Then one parameter by name (PARAM_REQUEST_READ, index -1), repeated until answered.
                gcs.send(mavlink.MAVLink_param_request_read_message(1, 1, b"WPNAV_SPEED", -1))
                asked_by_name_s = now
    finally:
        seconds = time.monotonic() - t0
        gcs.close()
        comp.stop()
        gcs_side.stop()
        vehicle_side.stop()
        _, emu_crashed = _stop_emulator(proc)
    ok = fetch.done and fetch.error is None and fetch.count is not None and len(fetch.by_index) == fetch.count
    dropped, delivered = _proxy_totals(gcs_side, vehicle_side)
    failures = [] if ok else [fetch.error or f"{len(fetch.by_index)} of {fetch.count} parameters after {seconds:.0f} s"]
    row = Row("parameter fetch via companion", loss, int(ok), 1, dropped, delivered,
              int(comp.crashed) + int(emu_crashed), seconds, failures=failures,
              details={"params": fetch.count, "list requests": fetch.list_requests,
                       "read requests": fetch.read_requests})
    return row, {"values": dict(fetch.values), "count": fetch.count, "by_name": by_name,
                 "by_index": dict(fetch.by_index)}


def _params_rows(args) -> list[Row]:
    rows = [param_fetch_trial(loss=args.flight_loss, seed=args.seed + i, faults=_faults(args.flight_loss, args))[0]
            for i in range(args.flights)]
    return [_merge(rows)]


def _merge(rows: list[Row]) -> Row:
    """Several tries of one scenario as one row (sums; failures kept)."""
    r0 = rows[0]
    return Row(r0.fault, r0.rate, sum(r.completed for r in rows), sum(r.attempted for r in rows),
               sum(r.dropped for r in rows), sum(r.delivered for r in rows), sum(r.crashes for r in rows),
               sum(r.seconds for r in rows), failures=[f for r in rows for f in r.failures],
               details={k: [r.details.get(k) for r in rows] for k in r0.details})


#: Emulator speed-up per executor, as the end-to-end tests fly them (GUIDED's wall-clock setpoint
#: stream at 5x is what a vehicle gets at 10 Hz in real time; adrc's pilot input at 2x).
FLIGHT_SPEEDUP = {"auto": 10.0, "guided": 5.0, "adrc": 2.0}


def flight_trial(execute: str, *, loss: float, seed: int = 0, faults=None, mission_timeout_s: float = 120.0,
                 mission: str | None = None) -> tuple[Row, dict]:
    """One flight of ``mission`` (default scene-2) with ``--execute execute`` and ``loss`` each way
    between the companion and the emulator. Returns the row and {"report": MissionReport | None,
    "summary": emulator JSON, "goal_distance_m": float | None, "companion": the Companion}."""
    from companion.mission.spec import load_mission
    from companion.runtime import CompanionConfig
    from lab.testing.faults import FaultProxy

    path = mission or _mission_path()
    f = faults or _faults(loss)
    proc, port = _start_emulator(seed, FLIGHT_SPEEDUP[execute], "--mission", path)
    proxy = FaultProxy(("127.0.0.1", port), up=f, down=f, seed=seed).start()
    from companion.mavlink.ports import free_udp_port

    comp = InProcessCompanion(CompanionConfig(master=f"udpout:127.0.0.1:{proxy.address[1]}",
                                              gcs=(f"udpout:127.0.0.1:{free_udp_port()}",), mission=path,
                                              execute=execute, once=True, setpoint_rate_hz=50.0,
                                              connect_timeout_s=30.0, mission_timeout_s=mission_timeout_s))
    t0 = time.monotonic()
    try:
        comp.thread.join(mission_timeout_s * 3 + 60)
    finally:
        seconds = time.monotonic() - t0
        comp.stop()
        proxy.stop()
        summary, emu_crashed = _stop_emulator(proc)
    reports = comp.companion.reports
    report = reports[-1] if reports else None
    dist = None
    if summary.get("final_pose"):
        gn, ge = load_mission(path).goal_ned()
        dist = math.hypot(summary["final_pose"]["north_m"] - gn, summary["final_pose"]["east_m"] - ge)
    ok = report is not None and report.success
    dropped, delivered = _proxy_totals(proxy)
    row = Row(f"{execute} flight", loss, int(ok), 1, dropped, delivered, int(comp.crashed) + int(emu_crashed), seconds,
              failures=[] if ok else [report.reason if report else "no report"],
              details={"goal distance m": None if dist is None else round(dist, 2),
                       "collisions": summary.get("collisions")})
    return row, {"report": report, "summary": summary, "goal_distance_m": dist, "companion": comp.companion,
                 "lines": comp.lines}


def _flight_rows(execute: str) -> Callable:
    def rows(args) -> list[Row]:
        return [_merge([flight_trial(execute, loss=args.flight_loss, seed=args.seed + i,
                                     faults=_faults(args.flight_loss, args))[0] for i in range(args.flights)])]
    return rows


# -- the soak ------------------------------------------------------------------------------------------
def rss_kib(pid: int) -> int | None:
    """Resident set size of process ``pid`` in KiB (Linux /proc), None once it is gone."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def child_pids(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(p) for p in fh.read().split()]
    except OSError:
        return []


def growth(samples: list[tuple[float, int]]) -> float | None:
    """Memory growth over a run: mean of the last quarter of ``samples`` (time, KiB) over the mean of
    the first quarter, minus 1 (0.03 = 3 %). None with under 8 samples."""
    if len(samples) < 8:
        return None
    q = len(samples) // 4
    first = sum(v for _, v in samples[:q]) / q
    last = sum(v for _, v in samples[-q:]) / q
    return last / first - 1.0


@dataclass
class SoakResult:
    missions_attempted: int
    missions_completed: int
    failures: list[str]
    vehicle_s: float
    wall_s: float
    rss: dict[str, list[tuple[float, int]]]
    crashes: int
    crash_notes: list[str]
    log: dict
    proxy: object

    def growth(self) -> dict[str, float | None]:
        return {name: growth(s) for name, s in self.rss.items()}


def gcs_heartbeat():
    """A ground station's HEARTBEAT (MAV_TYPE_GCS), as QGroundControl sends it."""
    from companion.mavlink.link import mavlink

    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def _goal_latlon(spec, ned: tuple[float, float]) -> tuple[float, float]:
    from companion.planning.geo import ned_to_geodetic

    lat, lon, _ = ned_to_geodetic(ned[0], ned[1], 0.0, spec.origin)
    return lat, lon


def soak(*, vehicle_s: float, speedup: float = 10.0, loss: float = 0.02, seed: int = 0, faults=None,
         log_dir: str | Path | None = None, sample_s: float = 1.0, mission_timeout_s: float = 120.0,
         progress: Callable[[str], None] | None = None, mission: str | None = None) -> SoakResult:
    """Fly ``mission`` (default scene-2) start -> goal -> start ... for ``vehicle_s`` seconds of
    vehicle time (see module docstring)."""
    from companion.mavlink.link import mavlink
    from companion.mavlink.ports import free_udp_port
    from companion.mission.spec import load_mission
    from lab.testing.faults import FaultProxy

    path = mission or _mission_path()
    spec = load_mission(path)
    ends = [_goal_latlon(spec, spec.start_ned()), _goal_latlon(spec, spec.goal_ned())]
    f = faults or _faults(loss)
    tmp = tempfile.TemporaryDirectory(prefix="soak-") if log_dir is None else None
    log_dir = Path(tmp.name if tmp is not None else log_dir)
    proc, port = _start_emulator(seed, speedup, "--mission", path)
    proxy = FaultProxy(("127.0.0.1", port), up=f, down=f, seed=seed).start()
    listen = free_udp_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "companion", "run", "--master", f"udpout:127.0.0.1:{proxy.address[1]}",
           "--gcs", f"udpout:127.0.0.1:{free_udp_port()}", "--gcs-listen", f"udpin:127.0.0.1:{listen}",
           "--mission", path, "--execute", "auto", "--log-dir", str(log_dir),
           "--mission-timeout", str(mission_timeout_s), "--connect-timeout", "60"]
    stderr_path = log_dir / "companion.stderr"
    err = open(stderr_path, "w")
    comp = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env)
    gcs = _Client(f"udpout:127.0.0.1:{listen}", sysid=255, compid=190)
    rss: dict[str, list[tuple[float, int]]] = {"companion": [], "log writer": [], "emulator": []}
    attempted, completed = 1, 0  # the companion starts the mission file's flight by itself
    failures: list[str] = []
    boot_ms, boot0_ms = 0, None
    t0 = time.monotonic()
    beat_s = min(1.0, 1.0 / speedup)
    last_beat = last_sample = -math.inf
    pending_goal: tuple[float, float] | None = None
    goal_sent_s = -math.inf
    leg = 1  # the first flight goes to the goal (ends[1]); the next one back to the start
    flying = True
    wall_limit = vehicle_s / speedup * 3 + 120  # a stalled vehicle clock must not hang the bench
    notes: list[str] = []
    try:
        while time.monotonic() - t0 < wall_limit:
            now = time.monotonic()
            if comp.poll() is not None or not proc.alive():
                break
            if now - last_beat >= beat_s:
                gcs.send(gcs_heartbeat())
                last_beat = now
            if completed + len(failures) > 0 and now - last_sample >= sample_s:
                # From the end of the first flight: start-up (imports, the first plan) is not growth.
                last_sample = now
                writer = child_pids(comp.pid)
                for name, pid in (("companion", comp.pid), ("log writer", writer[0] if writer else None),
                                  ("emulator", proc.proc.pid)):
                    v = rss_kib(pid) if pid else None
                    if v is not None:
                        rss[name].append((now - t0, v))
            if pending_goal is not None and now - goal_sent_s >= 1.0:
                gcs.send(mavlink.MAVLink_command_long_message(1, 191, mavlink.MAV_CMD_USER_1, 0, 0, 0, 0, 0,
                                                              pending_goal[0], pending_goal[1], math.nan))
                goal_sent_s = now
            msg = gcs.recv(0.02)
            if msg is None:
                continue
            t = msg.get_type()
            if t in ("GLOBAL_POSITION_INT", "ATTITUDE") and msg.get_srcComponent() == 1:
                if boot0_ms is None:
                    boot0_ms = msg.time_boot_ms  # the soak's vehicle time counts from here
                boot_ms = max(boot_ms, msg.time_boot_ms - boot0_ms)
            elif t == "COMMAND_ACK" and msg.command == mavlink.MAV_CMD_USER_1 and pending_goal is not None:
                if msg.result == mavlink.MAV_RESULT_ACCEPTED:
                    pending_goal, flying = None, True
                    attempted += 1
            elif t == "STATUSTEXT" and msg.get_srcComponent() == 191 and flying:
                text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
                if "mission complete" in text or "mission failed" in text:
                    flying = False
                    if "mission complete" in text:
                        completed += 1
                    else:
                        failures.append(text)
                    if progress is not None:
                        progress(f"vehicle {boot_ms / 1000:.0f} s: {completed}/{attempted} missions")
                    if boot_ms / 1000.0 >= vehicle_s:
                        break
                    leg = 1 - leg
                    pending_goal = ends[leg]
                    goal_sent_s = -math.inf
    finally:
        wall_s = time.monotonic() - t0
        gcs.close()
        companion_code = comp.poll()
        if companion_code is None:
            # SIGINT, as Ctrl-C: a clean shutdown writes the counters
            if not stop_process(comp, sig=signal.SIGINT, timeout_s=30):
                notes.append("the companion did not stop within 30 s of SIGINT")
            companion_code = comp.returncode
        err.close()
        proxy.stop()
        summary, emu_crashed = _stop_emulator(proc)
    stderr = stderr_path.read_text(errors="replace")
    crashes = 0
    if companion_code not in (0, -2, 130) or "Traceback" in stderr:
        crashes += 1
        notes.append(f"companion exit {companion_code}: {stderr.strip().splitlines()[-1:] or ''}")
    if emu_crashed:
        crashes += 1
        notes.append(f"emulator: {proc.stderr.strip().splitlines()[-1:]}")
    # The reasons in full (the GCS got them in STATUSTEXT chunks): the companion's own stderr.
    gcs_failed = len(failures)
    failures = [line.split("mission failed: ", 1)[1] for line in stderr.splitlines() if "mission failed: " in line]
    log = check_log(log_dir, completed=completed, failed=gcs_failed)
    if flying:
        attempted -= 1  # a flight still under way when the soak stopped (it ran out of wall time) is not counted
    result = SoakResult(missions_attempted=attempted, missions_completed=completed, failures=failures,
                        vehicle_s=boot_ms / 1000.0, wall_s=wall_s, rss=rss, crashes=crashes, crash_notes=notes,
                        log=log, proxy=proxy.stats)
    if tmp is not None:
        tmp.cleanup()
    return result


def check_log(log_dir: Path, *, completed: int, failed: int) -> dict:
    """The MCAP the companion wrote: does it read back; does it hold a ``/vehicle/mission`` record
    for every mission it says it uploaded and verified, and the outcome of every flight the GCS saw
    (``completed``, ``failed``); every frame its link counters counted (per link and direction);
    no gap in the sequence numbers of its own frames to the autopilot?
    {"ok": bool, "notes": [...], ...figures}."""
    from companion.recording.reader import RAW_PREFIX, open_log
    from companion.recording.summary import LINK_COUNTERS_TOPIC

    files = sorted(Path(log_dir).glob("*.mcap"))
    if not files:
        return {"ok": False, "notes": ["no MCAP file written"]}
    notes: list[str] = []
    try:
        log = open_log(files[-1])
        counts: dict[tuple[str, str], int] = {}
        own_seq: list[int] = []
        for topic, info in log.channels().items():
            if topic.startswith(RAW_PREFIX):
                lnk, _, dirn = topic[len(RAW_PREFIX):].rpartition("/")
                counts[(lnk, dirn)] = info.count
        for _, _, _, raw in log.raw_frames(link="master", direction="out"):
            if raw[0] == 0xFD and raw[5] == 1 and raw[6] == 191:  # MAVLink 2, from us (1/191)
                own_seq.append(raw[4])
        gaps = sum(1 for a, b in zip(own_seq, own_seq[1:]) if (b - a) % 256 != 1)
        counters = None
        for m in log.iter_messages([LINK_COUNTERS_TOPIC]):
            counters = m.json()
        missions_logged = sum(1 for _ in log.iter_messages(["/vehicle/mission"])) \
            if "/vehicle/mission" in log.channels() else 0
        said = {"uploaded and verified": 0, "mission complete:": 0, "mission failed:": 0}
        for m in log.iter_messages(["/log"]):
            text = m.json().get("message", "")
            for key in said:
                said[key] += key in text
    except Exception as exc:  # noqa: BLE001 - any read failure is the finding
        return {"ok": False, "notes": [f"{files[-1].name}: {exc}"]}
    if not log.complete:
        notes.append("the MCAP is not complete (no summary/footer)")
    if missions_logged != said["uploaded and verified"]:
        notes.append(f"{missions_logged} missions logged, {said['uploaded and verified']} uploaded")
    if (said["mission complete:"], said["mission failed:"]) != (completed, failed):
        notes.append(f"log has {said['mission complete:']} completed / {said['mission failed:']} failed, "
                     f"the GCS saw {completed} / {failed}")
    if counters is None:
        notes.append("no link counters record")
    else:
        for name, c in counters.get("links", {}).items():
            for dirn, key in (("in", "frames_in"), ("out", "frames_out")):
                logged = counts.get((name, dirn), 0)
                if logged != c[key]:
                    notes.append(f"link {name} {dirn}: {logged} frames logged, {c[key]} counted")
    if gaps:
        notes.append(f"{gaps} gaps in the sequence numbers of our frames to the autopilot")
    return {"ok": not notes, "notes": notes, "file": str(files[-1]), "missions_logged": missions_logged,
            "missions_uploaded": said["uploaded and verified"],
            "frames_logged": sum(counts.values()), "own_frames": len(own_seq), "seq_gaps": gaps}


def _soak_rows(args) -> list[Row]:
    vehicle_s = args.soak_hours * 3600.0
    r = soak(vehicle_s=vehicle_s, speedup=args.soak_speedup, loss=args.soak_loss, seed=args.seed,
             faults=_faults(args.soak_loss, args), progress=lambda text: print(f"  soak: {text}", flush=True))
    return [soak_row(r, args.soak_loss)]


def soak_row(r: SoakResult, loss: float) -> Row:
    g = r.growth()
    mem = " ".join(f"{name} {'?' if v is None else f'{v:+.1%}'}" for name, v in g.items())
    st = r.proxy
    return Row(f"soak {r.vehicle_s / 3600:.2f} h vehicle", loss, r.missions_completed, r.missions_attempted,
               st.up.dropped + st.down.dropped, st.up.delivered + st.down.delivered, r.crashes, r.wall_s,
               memory=mem, log="complete" if r.log["ok"] else "; ".join(r.log["notes"]),
               failures=r.failures + r.crash_notes,
               details={"rss KiB first/last": {n: (s[0][1], s[-1][1]) if s else None for n, s in r.rss.items()}})


#: Scenario name -> function(args) -> rows, run in this order (add a scenario here).
SCENARIOS: dict[str, Callable[[argparse.Namespace], list[Row]]] = {
    "upload": _upload_rows,
    "params": _params_rows,
    "guided": _flight_rows("guided"),
    "adrc": _flight_rows("adrc"),
    "soak": _soak_rows,
}

HEADER = (f"{'fault':<30} {'rate':>5} {'completed':>11} {'dropped/delivered':>19} {'crashes':>7} "
          f"{'memory growth':<40} {'log':<10} {'s':>7}")


def format_row(r: Row) -> str:
    return (f"{r.fault:<30} {r.rate:>5.0%} {r.completed:>5}/{r.attempted:<5} {r.dropped:>9}/{r.delivered:<9} "
            f"{r.crashes:>7} {r.memory:<40} {r.log:<10} {r.seconds:>7.1f}")


# -- link cuts (lab/bench/link_cuts.py, also `companion bench link_cuts`) -----------------------
def _link_cut_table(args: argparse.Namespace) -> int:
    from lab.bench.link_cuts import link_cut_rows, print_link_cut_table, print_restart_row

    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())}; link cuts (vehicle seconds; the companion's "
          "clock runs at the emulator's speed-up x)")
    crashes = print_link_cut_table(link_cut_rows(seed=max(1, args.seed)))
    crashes += print_restart_row(seed=max(1, args.seed))
    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())} at the end")
    return crashes
# -- end of link cuts ----------------------------------------------------------------------------------------


def run(args: argparse.Namespace) -> int:
    if args.table == "uploads":
        args.only = ["upload"]
    crashes = _fault_table(args) if args.table in ("all", "faults", "uploads") else 0
    if args.table in ("all", "link-cuts"):
        crashes += _link_cut_table(args)
    if args.table in ("all", "security"):
        crashes += _security_table()
    return 1 if crashes else 0


def _security_table() -> int:
    from lab.bench.security import print_security_table, security_rows

    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())}; security probes (loopback; the companion in "
          "process, the emulator as its own process)")
    failed = print_security_table(security_rows())
    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())} at the end; {failed} probe(s) did not hold")
    return failed


def _fault_table(args: argparse.Namespace) -> int:
    from companion.mission import protocol

    names = args.only or list(SCENARIOS)
    timeout = protocol.TIMEOUT_S if args.timeout is None else args.timeout
    retries = protocol.RETRIES if args.retries is None else args.retries
    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())} (2-core machine, shared); scenarios {', '.join(names)}")
    print(f"upload: {args.tries} tries per rate, uploader timeout {timeout:g} s, {retries} retries; "
          f"every proxy: duplicate {args.duplicate:g}, reorder {args.reorder:g}, delay {args.delay_ms:g}+"
          f"{args.delay_ms:g} ms each way; seed {args.seed}")
    print(HEADER, flush=True)
    crashes = 0
    for name in names:
        for r in SCENARIOS[name](args):
            print(format_row(r), flush=True)
            if r.details:
                print("    " + "; ".join(f"{k} {v}" for k, v in r.details.items()))
            for f in r.failures[:3]:
                print(f"    failed: {f}")
            crashes += r.crashes
    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())} at the end")
    return crashes
