"""The same trial as real processes: the emulator as a child (``python -m sitl`` on a loopback UDP
port, :class:`lab.launch.EmulatorProcess`) and the companion (:class:`companion.runtime.Companion`:
its links, router, vehicle state and executor) in this process, talking MAVLink over the socket.

What differs from the lockstep trial (:mod:`lab.campaign.trial`), and why results agree only
within a tolerance: frames take wall time to cross (at a speed-up of 10, 1 ms of latency is 10 ms
of vehicle time, one control period), the companion acts when the scheduler lets it rather than on
a control-period boundary, and the vehicle sits disarmed for a different time before the companion
has connected, so the sensor noise and current are at another point of their seeded sequences when
the flight starts.

Time: the companion's clock is the vehicle's (``time_boot_ms`` of its telemetry, plus a constant
offset so it never steps back), advanced at the speed-up between frames but never more than
``max_ahead_s`` past the newest one. Its 1 Hz heartbeat, 50 Hz ADRC and every timeout therefore run
on vehicle time, as the emulator's failsafes do, and a loaded machine that slows the emulator below
the speed-up cannot fire them early. Measurements come from the emulator's ground-truth log
(:mod:`sitl.truth_log`, 20 Hz): energy between arming and the end, the true track, collisions and
dangerous passes counted up to the end.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from companion.errors import ParameterError
from companion.executors import EXECUTORS
from companion.executors.base import Route
from companion.mavlink.link import mavlink
from lab.campaign.trial import TrialResult, TrialSpec, mission_for, plan_route, trial_result
from lab.errors import HarnessError

DEFAULT_SPEEDUP = 10.0


class VehicleClock:
    """Seconds on the vehicle's clock as ``state`` (a VehicleState) last heard it, extrapolated at
    ``speedup`` between frames by at most ``max_ahead_s``; before the first frame, scaled wall
    time. Monotonic: the switch to the vehicle's time keeps the value (a constant offset)."""

    def __init__(self, speedup: float, *, max_ahead_s: float = 1.0,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.speedup = speedup
        self.max_ahead_s = max_ahead_s
        self.wall = wall
        self.state: Any = None
        self._wall0 = wall()
        self._ms: int | None = None
        self._wall_at = self._wall0
        self._offset = 0.0
        self._last = 0.0

    def __call__(self) -> float:
        w = self.wall()
        ms = self.state.time_boot_ms if self.state is not None else 0
        if not ms:
            t = (w - self._wall0) * self.speedup
        else:
            if ms != self._ms:
                if self._ms is None:
                    self._offset = self._last - ms / 1000.0
                self._ms, self._wall_at = ms, w
            t = ms / 1000.0 + self._offset + min((w - self._wall_at) * self.speedup, self.max_ahead_s)
        self._last = max(self._last, t)
        return self._last


class GivenRoute:
    """The companion's route source for a trial: always the route planned beforehand (the
    RoutePlanner interface the Companion uses: ``route``, ``info``, ``attach_recorder``)."""

    def __init__(self, route: Route) -> None:
        self._route = route
        self.info: dict[str, Any] = {}

    def route(self, goal, state, *, mission_items: bool = False) -> Route:
        return self._route

    def attach_recorder(self, recorder) -> None:
        pass


def truth_samples(log_dir: Path) -> dict[str, np.ndarray]:
    """The ground-truth log's ``/truth/state`` as arrays: time (s), north, east (m), consumed Wh,
    distance (m), collisions, dangerous passes, minimum hull gap (m, inf before any obstacle)."""
    from companion.recording.reader import open_log

    files = sorted(Path(log_dir).glob("*.mcap"))
    if not files:
        raise HarnessError(f"the emulator wrote no ground-truth log in {log_dir}")
    rows = [m.json() for m in open_log(files[-1]).iter_messages(["/truth/state"])]
    gap = [r["min_clearance_m"] for r in rows]
    return {"t": np.array([r["time_s"] for r in rows]), "n": np.array([r["eta"][0] for r in rows]),
            "e": np.array([r["eta"][1] for r in rows]), "wh": np.array([r["battery"]["consumed_wh"] for r in rows]),
            "distance": np.array([r["distance_m"] for r in rows]),
            "collisions": np.array([r["collisions"] for r in rows]),
            "dangerous": np.array([r["dangerous_passes"] for r in rows]),
            "gap": np.array([math.inf if g is None else g for g in gap])}


def run_trial_processes(spec: TrialSpec, *, speedup: float = DEFAULT_SPEEDUP,
                        wall_limit_s: float | None = None) -> TrialResult:
    """Fly ``spec`` with the emulator as a child process at ``speedup`` and the companion here over
    loopback UDP; the same record as :func:`lab.campaign.trial.run_trial`. ``wall_limit_s``
    (default: generous for the speed-up) bounds the whole run in wall-clock time."""
    from companion.mavlink.ports import free_udp_port
    from companion.runtime import Companion, CompanionConfig
    from lab.launch import EmulatorProcess

    if spec.executor not in EXECUTORS:
        raise ParameterError(f"unknown executor {spec.executor!r}; choose one of {', '.join(EXECUTORS)}")
    if not (speedup > 0 and math.isfinite(speedup)):
        raise ParameterError(f"a process trial needs a finite positive speed-up, got {speedup!r}")
    mission = mission_for(spec.mission, spec.vehicle, spec.speed_m_s)
    route, _, planned_len = plan_route(spec, mission)
    limit = wall_limit_s if wall_limit_s is not None else 60.0 + 4.0 * (spec.max_s + 60.0) / speedup
    port = free_udp_port()
    clock = VehicleClock(speedup)
    lines: list[str] = []
    emulator: list[EmulatorProcess] = []
    companion = Companion(CompanionConfig(master=f"udpout:127.0.0.1:{port}", gcs=(), execute=spec.executor,
                                          mission_timeout_s=spec.max_s, statustext=False, vehicle=spec.vehicle),
                          clock=clock, log=lines.append,
                          autopilot_exit=lambda: emulator[0].exit_reason() if emulator else None)
    clock.state = companion.state
    companion.mission = mission
    companion.routes = GivenRoute(route)  # type: ignore[assignment]
    # Arming is timed at the frame that reports it (the newest vehicle time before it), not after the
    # batch of frames a poll returns: a stalled companion reads a backlog at once.
    seen = {"ms": 0, "armed_ms": None}

    def on_frame(peer, msg, raw, t, direction) -> None:
        if direction != "in" or msg.get_srcComponent() != 1:
            return
        ms = getattr(msg, "time_boot_ms", None)
        if ms is not None:
            seen["ms"] = max(seen["ms"], int(ms))
        elif (seen["armed_ms"] is None and msg.get_type() == "HEARTBEAT"
              and msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED):
            seen["armed_ms"] = seen["ms"]

    companion.router.on_frame = on_frame
    with tempfile.TemporaryDirectory(prefix="trial-truth-") as log_dir:
        cpu0 = time.process_time()
        try:
            # The companion is ready first: the vehicle drifts disarmed from the moment the emulator runs.
            emulator.append(EmulatorProcess(
                "--mission", str(Path(spec.mission).resolve()), "--vehicle", spec.vehicle, "--seed", str(spec.seed),
                f"--current={spec.current_ne_m_s[0]:g},{spec.current_ne_m_s[1]:g}",
                "--physics-hz", f"{spec.physics_hz:g}", "--log-dir", log_dir, port=port, speedup=speedup))
            companion.start_executor(None)
            deadline = time.monotonic() + limit
            gone = None
            while not companion.reports and time.monotonic() < deadline:
                ex = companion.executor
                wait_s = 0.005  # wall: frames wake the poll; the executor's next deadline is on vehicle time
                if ex is not None and not ex.done:
                    wait_s = min(wait_s, max(0.0, (ex.next_deadline - clock()) / speedup))
                companion.router.poll(wait_s)
                companion.tick(clock())
                gone = emulator[0].exit_reason()
                if gone is not None:
                    break
            report = companion.reports[-1] if companion.reports else None
            started = companion.executor.started_boot_ms if companion.executor is not None else None
            if report is not None and report.mission_time_s is not None and started is not None:
                t_end = started / 1000.0 + report.mission_time_s  # the frame that ended it
            else:
                t_end = companion.state.time_boot_ms / 1000.0
        finally:
            companion.router.close()
            summary = emulator[0].stop() if emulator else None
        cpu = time.process_time() - cpu0 + (summary["cpu_s"] if summary is not None else 0.0)
        if summary is None:
            raise HarnessError(f"the emulator gave no summary: {emulator[0].exit_reason() if emulator else ''}")
        truth = truth_samples(Path(log_dir))
    if report is not None:
        success, reason = report.success, report.reason
    else:
        success, reason = False, gone or f"wall-clock limit of {limit:.0f} s reached"
    t_arm = t_end if seen["armed_ms"] is None else min(seen["armed_ms"] / 1000.0, t_end)
    t = truth["t"]
    upto = max(int(np.searchsorted(t, t_end + 1e-6)) - 1, 0)
    window = np.flatnonzero((t >= t_arm) & (t <= t_end + 1e-6))
    step = max(1, round(1.0 / spec.track_hz / np.median(np.diff(t)))) if len(t) > 1 else 1
    track = [(float(truth["n"][i]), float(truth["e"][i])) for i in window[::step]]
    gap = float(truth["gap"][upto])
    counts = {"dangerous_passes": int(truth["dangerous"][upto]), "collisions": int(truth["collisions"][upto]),
              "distance_m": round(float(truth["distance"][upto]), 4),
              "min_clearance_m": round(gap, 4) if math.isfinite(gap) else None}
    energy = float(np.interp(t_end, t, truth["wh"]) - np.interp(t_arm, t, truth["wh"]))
    return trial_result(spec, route, planned_len, success=success, reason=reason, mission_time_s=t_end - t_arm,
                        energy_wh=energy, track=track, counts=counts, sim_s=t_end, cpu_s=cpu)
