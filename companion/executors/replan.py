"""Replanning in flight: the sonar's occupancy grid against the path ahead, a new path when it is
blocked, switched to without stopping (GUIDED: new setpoints; AUTO: a new mission and
MISSION_SET_CURRENT), STATUSTEXT saying why.

Three parts, the first two without I/O:

* :class:`SonarView`: the vehicle's poses from telemetry (:class:`~companion.perception.occupancy.PoseHistory`)
  and the log-odds grid the pings build on the planner's cells (each ping placed with the pose at
  its time); decay for moving obstacles.
* :class:`Replanner`: the check and the plan. The path ahead (``lookahead_m`` of it, sampled every
  half cell) *conflicts* when a cell the sonar found occupied lies within the keep distance
  (vehicle radius + danger gap) of it. Then it plans from the vehicle's cell to the goal on the
  mission's map with the sensed obstacles added (the same inflation and corridor fallback as the
  first plan, :func:`~companion.planning.clearance.safe_grid`), with the mission's planner or the
  one ``[replan] planner`` names (``astar``, ``dstar-lite``: D* Lite, repairing its last search).
* :class:`ReplanningGuided` / :class:`ReplanningAuto`: the executors, fed pings by an injected
  source (:class:`SonarSource`: the run loop's :class:`~companion.perception.ping360_client.Ping360Client`,
  or a test's) so they hold no socket.

Bad sonar data: frames the checksum refuses are counted and said (a warning, at most every
``warn_every_s``); a sonar silent for ``silence_hold_s`` leaves the path ahead unknown: the vehicle
holds where it is (GUIDED: a position target there; AUTO: GUIDED hold at the position) until pings
come again, then flies on.

The first plan is the one the mission planned without the sonar; a map that is right is never replanned.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from companion.errors import CompanionError, PlanningError
from companion.executors.auto import AutoExecutor
from companion.executors.base import Route
from companion.executors.guided import GuidedExecutor
from companion.perception.occupancy import OccupancyGrid, OccupancyParams, Pose, PoseHistory
from companion.perception.ping360_client import Ping

REPLAN_PLANNERS = ("mission", "astar", "dstar-lite")


class SonarSource(Protocol):
    """Where pings come from (the Ping360 client): ``start`` asks for the scan, ``poll`` returns
    what arrived, ``silent_s`` tells how long nothing came; ``decoder.bad_frames`` counts refused frames."""

    def start(self, now_s: float) -> None: ...

    def poll(self, now_s: float) -> list[Ping]: ...

    def silent_s(self, now_s: float) -> float: ...


@dataclass(frozen=True, kw_only=True)
class ReplanSettings:
    """When and how to replan (metres, seconds); ``planner``: one of :data:`REPLAN_PLANNERS`."""

    planner: str = "mission"
    lookahead_m: float = 8.0
    stop_distance_m: float = 3.0    # a conflict nearer than this: stop and wait for it to clear first
    wait_s: float = 6.0             # ... at most this long, then replan round it
    min_interval_s: float = 1.0
    sensed_margin_m: float = 0.5    # a sensed obstacle is planned round this much wider (its far
                                    # side is in its own shadow), unless only a narrower gap is left
    silence_hold_s: float = 3.0
    warn_every_s: float = 5.0
    occupancy: OccupancyParams = OccupancyParams()

    def __post_init__(self) -> None:
        if self.planner not in REPLAN_PLANNERS:
            raise CompanionError(f"replan planner must be one of {', '.join(REPLAN_PLANNERS)}, got {self.planner!r}")
        if not self.lookahead_m > 0:
            raise CompanionError(f"replan look-ahead must be positive, got {self.lookahead_m}")


def replan_settings(replan: dict, sonar: dict | None = None, where: str = "mission") -> ReplanSettings:
    """A mission's ``[replan]`` table (``planner``, ``lookahead_m``, ``stop_distance_m``, ``wait_s``,
    ``silence_hold_s``, ``sensed_margin_m``) and ``[sonar] threshold`` as :class:`ReplanSettings`."""
    from dataclasses import replace

    from companion.errors import MissionFileError

    known = ("planner", "lookahead_m", "stop_distance_m", "wait_s", "silence_hold_s", "sensed_margin_m")
    unknown = sorted(set(replan) - set(known))
    if unknown:
        raise MissionFileError(f"{where}: [replan]: unknown key {unknown[0]!r} (known: {', '.join(known)})")
    kw = {}
    for key in known[1:]:
        if key in replan:
            v = replan[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise MissionFileError(f"{where}: [replan] {key} must be a positive number, got {v!r}")
            kw[key] = float(v)
    occupancy = OccupancyParams()
    if sonar and "threshold" in sonar:
        t = sonar["threshold"]
        if isinstance(t, bool) or not isinstance(t, int) or not 1 <= t <= 255:
            raise MissionFileError(f"{where}: [sonar] threshold must be an integer 1..255, got {t!r}")
        occupancy = replace(occupancy, threshold=t)
    try:
        return ReplanSettings(planner=replan.get("planner", "mission"), occupancy=occupancy, **kw)
    except CompanionError as exc:
        raise MissionFileError(f"{where}: [replan] {exc}") from None


class SonarView:
    """Poses and the occupancy grid of one mission's cells (see the module docstring)."""

    def __init__(self, rows: int, cols: int, cell_size_m: float, params: OccupancyParams = OccupancyParams()) -> None:
        self.grid = OccupancyGrid(rows, cols, cell_size_m, params)
        self.poses = PoseHistory()
        self.points: list[tuple[float, float]] = []  # echo points since the last take_points()
        self.pings = 0
        self._decayed_s: float | None = None

    def observe_pose(self, pose: Pose) -> None:
        self.poses.add(pose)

    def ingest(self, pings: list[Ping]) -> int:
        """Integrate pings (each with the pose at its time); returns how many had an echo."""
        echoes = 0
        for ping in pings:
            pose = self.poses.at(ping.time_s)
            if pose is None:
                continue  # no telemetry yet: the ping cannot be placed
            point = self.grid.integrate(pose, ping.angle_grad, ping.samples, ping.bin_m)
            self.pings += 1
            if point is not None:
                echoes += 1
                self.points.append(point)
        return echoes

    def decay_to(self, now_s: float) -> None:
        if self._decayed_s is not None:
            self.grid.decay(now_s - self._decayed_s)
        self._decayed_s = now_s

    def take_points(self) -> list[tuple[float, float]]:
        out, self.points = self.points, []
        return out


@dataclass(frozen=True, kw_only=True)
class Conflict:
    """Where the path ahead meets what the sonar saw: the point (m), its gap to the nearest sensed
    obstacle cell (centre distance minus half a cell, m), and how far ahead along the path (m)."""

    north_m: float
    east_m: float
    clearance_m: float
    ahead_m: float

    def reason(self) -> str:
        what = "blocked" if self.clearance_m <= 0.0 else f"only {self.clearance_m:.1f} m clear"
        return f"path {what} {self.ahead_m:.0f} m ahead at N{self.north_m:.1f} E{self.east_m:.1f}"


@dataclass
class ReplanStats:
    replans: int = 0
    replan_ms: list[float] = field(default_factory=list)
    failures: int = 0
    holds: int = 0
    reasons: list[str] = field(default_factory=list)
    paths: list[tuple[tuple[float, float], ...]] = field(default_factory=list)


def path_ahead(points_ne: np.ndarray, north_m: float, east_m: float, lookahead_m: float, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (k x 2, metres) every ``step_m`` along the polyline ``points_ne`` from the vehicle's
    projection on it, up to ``lookahead_m`` ahead, and their distances ahead (m)."""
    pts = np.asarray(points_ne, dtype=float)
    if len(pts) == 1:
        return pts.copy(), np.zeros(1)
    a, b = pts[:-1], pts[1:]
    ab = b - a
    seg_len = np.hypot(ab[:, 0], ab[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(((north_m - a[:, 0]) * ab[:, 0] + (east_m - a[:, 1]) * ab[:, 1]) / seg_len ** 2, 0.0, 1.0)
    t = np.where(seg_len > 0, t, 0.0)
    proj = a + t[:, None] * ab
    k = int(np.argmin(np.hypot(proj[:, 0] - north_m, proj[:, 1] - east_m)))
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    s0 = cum[k] + t[k] * seg_len[k]
    s = np.arange(s0, min(s0 + lookahead_m, cum[-1]) + 1e-9, step_m)
    j = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg_len) - 1)
    f = np.where(seg_len[j] > 0, (s - cum[j]) / np.where(seg_len[j] > 0, seg_len[j], 1.0), 0.0)
    out = a[j] + np.clip(f, 0.0, 1.0)[:, None] * ab[j]
    return out, s - s0


class Replanner:
    """The check and the plan on one mission (a :class:`~companion.mission.spec.MissionSpec`)."""

    def __init__(self, mission: Any, settings: ReplanSettings = ReplanSettings()) -> None:
        self.mission = mission
        self.settings = settings
        self.known = np.asarray(mission.known_occupancy(), dtype=bool)
        from scipy import ndimage

        # The sonar places an echo within a cell of where it came from: echoes of mapped obstacles
        # land on or next to them, and are not news.
        self._known_near = ndimage.binary_dilation(self.known | mission.charted_footprint(), np.ones((3, 3), dtype=bool))
        # Sensed cells the current path was planned with (and their neighbours): the plan knew
        # them and keeps what gap the free space allows (a corridor may pass closer than the
        # keep distance); only what the sonar finds after it can conflict with it.
        self.planned_new = np.zeros_like(self.known)
        self.algorithm = mission.algorithm if settings.planner == "mission" else settings.planner
        self._dstar = None

    def sensed_new(self, sensed: np.ndarray) -> np.ndarray:
        """Sensed obstacle cells the map does not have (farther than a cell from its obstacles)."""
        return np.asarray(sensed, dtype=bool) & ~self._known_near

    def conflict(self, points_ne: Any, north_m: float, east_m: float, sensed: np.ndarray) -> Conflict | None:
        """The first point of the path ahead closer than the keep distance (vehicle radius +
        danger gap) to a sensed obstacle the map lacks, or None."""
        new = self.sensed_new(sensed) & ~self.planned_new
        if not new.any():
            return None
        m = self.mission
        s = m.cell_size_m
        ahead, dist = path_ahead(np.asarray(points_ne, dtype=float)[:, :2], north_m, east_m,
                                 self.settings.lookahead_m, s / 2.0)
        rows, cols = new.shape
        rr, cc = np.nonzero(new)
        cn = (rows - 1 - rr + 0.5) * s
        ce = (cc + 0.5) * s
        # Distances from every sample to every sensed cell: small (samples x sensed cells).
        d = np.hypot(ahead[:, 0:1] - cn[None, :], ahead[:, 1:2] - ce[None, :]).min(axis=1) - 0.5 * s
        bad = np.flatnonzero(d < m.keep_clearance_m)
        if bad.size == 0:
            return None
        i = int(bad[0])
        return Conflict(north_m=float(ahead[i, 0]), east_m=float(ahead[i, 1]), clearance_m=float(max(d[i], 0.0)),
                        ahead_m=float(dist[i]))

    def plan(self, north_m: float, east_m: float, sensed: np.ndarray, goal_cell: tuple[int, int],
             depth_m: float) -> tuple[Any, Any, float]:
        """A new path from the vehicle's position to ``goal_cell`` on the map with the sensed
        obstacles: (PlanResult, WaypointPlan, milliseconds). Raises PlanningError."""
        from companion.planning.clearance import safe_grid
        from companion.planning.geo import ned_to_cell
        from companion.planning.registry import plan
        from companion.planning.waypoints import make_waypoints
        from companion.routes import check_path

        m = self.mission
        t0 = time.perf_counter()
        here = ned_to_cell(north_m, east_m, m.rows, m.cell_size_m)
        new = self.sensed_new(sensed)
        grown = new
        margin = self.settings.sensed_margin_m
        if margin > 0 and new.any():
            from scipy import ndimage

            from companion.planning.grid import inflation_structure

            grown = ndimage.binary_dilation(new, structure=inflation_structure(margin, m.cell_size_m))
        occ = self.known | grown
        # The vehicle is where it is: a sensed cell under it is the echo's smear, not an obstacle.
        r0, c0 = here
        occ[max(r0 - 1, 0):r0 + 2, max(c0 - 1, 0):c0 + 2] &= self.known[max(r0 - 1, 0):r0 + 2, max(c0 - 1, 0):c0 + 2]
        goal = (int(goal_cell[0]), int(goal_cell[1]))
        if here == goal:
            raise PlanningError("the vehicle is in the goal's cell: nothing to replan")
        occ[goal] &= self.known[goal]
        try:
            sg = safe_grid(occ, here, goal, cell_size_m=m.cell_size_m, inflation_m=m.inflation_m,
                           min_inflation_m=m.vehicle_radius_m, keep_m=m.keep_clearance_m, origin=m.origin,
                           name=m.map_path.stem)
        except PlanningError:
            if grown is new:
                raise
            # The wider berth closes every way: plan round what was seen, no wider.
            occ = self.known | new
            occ[max(r0 - 1, 0):r0 + 2, max(c0 - 1, 0):c0 + 2] &= self.known[max(r0 - 1, 0):r0 + 2, max(c0 - 1, 0):c0 + 2]
            sg = safe_grid(occ, here, goal, cell_size_m=m.cell_size_m, inflation_m=m.inflation_m,
                           min_inflation_m=m.vehicle_radius_m, keep_m=m.keep_clearance_m, origin=m.origin,
                           name=m.map_path.stem)
        grid = sg.grid
        if self.algorithm == "dstar-lite":
            from companion.planning.dstar_lite import DStarLite

            if self._dstar is None or self._dstar.goal != goal:
                self._dstar = DStarLite(grid, here, goal)
            else:
                self._dstar.update(grid, here)
            result = self._dstar.plan()
        else:
            result = plan(grid, here, goal, self.algorithm, params=dict(m.planner))
        if not result.success:
            raise PlanningError(f"{self.algorithm} found no new path: {result.message or 'planner failed'}")
        wp = m.with_depths(grid, make_waypoints(grid, result.path, depth_m=depth_m))
        check_path(grid, result.path, here, goal, list(wp.cells))
        from scipy import ndimage

        self.planned_new = ndimage.binary_dilation(new, np.ones((3, 3), dtype=bool))
        return result, wp, (time.perf_counter() - t0) * 1000.0


class _Replanning:
    """What both replanning executors share: the sonar, the view, the check, the words."""

    def _setup_replanning(self, mission, sonar: SonarSource, settings: ReplanSettings,
                          recorder=None) -> None:
        self.mission = mission
        self.sonar = sonar
        self.replan_settings = settings
        self.view = SonarView(mission.rows, mission.cols, mission.cell_size_m, settings.occupancy)
        self.replanner = Replanner(mission, settings)
        self.stats = ReplanStats()
        self.recorder = recorder
        self._last_replan_s = -math.inf
        self._last_warn_s = -math.inf
        self._bad_seen = 0
        self._hold_at: tuple[float, float] | None = None
        self._sonar_started = False
        self._last_log_s = -math.inf
        self._waiting_since: float | None = None
        self._wait_at: tuple[float, float] | None = None
        self._no_way_at: tuple[float, float] | None = None  # where the vehicle holds: no new path found

    def _pose_now(self) -> Pose | None:
        st = self.state
        if st.north_m is None or st.yaw_rad is None:
            return None
        return Pose(self.now, st.north_m, st.east_m, st.depth_m or 0.0, st.yaw_rad)

    def _sense(self) -> None:
        """Take the pose, read the sonar, grow the grid; say what is wrong with the data."""
        now = self.now
        if not self._sonar_started:
            self.sonar.start(now)
            self._sonar_started = True
            self.log(f"sonar: scanning; replanning with {self.replanner.algorithm} "
                     f"(look-ahead {self.replan_settings.lookahead_m:g} m)", "info", True)
        pose = self._pose_now()
        if pose is not None:
            self.view.observe_pose(pose)
        pings = self.sonar.poll(now)
        self.view.ingest(pings)
        self.view.decay_to(now)
        bad = getattr(getattr(self.sonar, "decoder", None), "bad_frames", 0)
        if bad > self._bad_seen and now - self._last_warn_s >= self.replan_settings.warn_every_s:
            self.log(f"sonar: {bad - self._bad_seen} bad frame(s) dropped (checksum or cut short)", "warning", True)
            self._bad_seen = bad
            self._last_warn_s = now
        if self.recorder is not None and pings:
            self._record(pings, now)

    def _record(self, pings: list[Ping], now: float) -> None:
        from companion.perception.record import record_sonar

        record_sonar(self.recorder, pings, self.view, now, full=now - self._last_log_s >= 1.0)
        if now - self._last_log_s >= 1.0:
            self._last_log_s = now

    def _silent(self) -> bool:
        return self.sonar.silent_s(self.now) >= self.replan_settings.silence_hold_s

    def _check_hold(self) -> tuple[float, float] | None:
        """Hold while the sonar is silent (the path ahead unknown); say so once each way."""
        st = self.state
        if self._silent():
            if self._hold_at is None:
                self._hold_at = (st.north_m, st.east_m)
                self.stats.holds += 1
                self.log(f"sonar silent for {self.sonar.silent_s(self.now):.0f} s: path ahead unknown, "
                         "holding position", "warning", True)
            return self._hold_at
        if self._hold_at is not None:
            self._hold_at = None
            self.log("sonar back: flying on", "info", True)
        return None

    def _blocked_close(self, waypoints_ned) -> tuple[float, float] | None:
        """Where to wait while something the sonar sees blocks the path within the stop distance
        (a diver crossing: it passes while the vehicle waits), for at most ``wait_s``; None: fly on
        (or replan, :meth:`_maybe_replan`, once the wait is over)."""
        st = self.state
        rs = self.replan_settings
        c = self.replanner.conflict(waypoints_ned, st.north_m, st.east_m, self.view.grid.occupied())
        if self._no_way_at is not None:
            if c is None:  # what blocked the way is gone (a diver, a trace that faded)
                self._no_way_at = None
                self.log("path ahead clear again: flying on", "info", True)
                return None
            if self.now - self._last_replan_s >= rs.min_interval_s:
                return None  # time to try a plan again (the caller replans; still none: hold on)
            return self._no_way_at
        if c is None or c.ahead_m >= rs.stop_distance_m:
            if self._waiting_since is not None:
                self._waiting_since = None
                if c is None:
                    self.log("path ahead clear again: flying on", "info", True)
            return None
        if self._waiting_since is None:
            self._waiting_since = self.now
            self._wait_at = (st.north_m, st.east_m)
            self.stats.holds += 1
            self.log(f"stopping: {c.reason()}; waiting up to {rs.wait_s:g} s for it to clear", "warning", True)
        if self.now - self._waiting_since < rs.wait_s:
            return self._wait_at
        return None  # waited long enough: replan round it

    def _maybe_replan(self, waypoints_ned, goal_cell, depth_m: float):
        """A new WaypointPlan when the path ahead conflicts with the grid (None: keep flying)."""
        st = self.state
        if self.now - self._last_replan_s < self.replan_settings.min_interval_s:
            return None
        sensed = self.view.grid.occupied()
        c = self.replanner.conflict(waypoints_ned, st.north_m, st.east_m, sensed)
        if c is None:
            return None
        self._last_replan_s = self.now
        self._waiting_since = None
        try:
            result, wp, ms = self.replanner.plan(st.north_m, st.east_m, sensed, goal_cell, depth_m)
        except (PlanningError, CompanionError) as exc:
            self.stats.failures += 1
            if self._no_way_at is None:
                self._no_way_at = (st.north_m, st.east_m)
                self.stats.holds += 1
                self.log(f"replan failed ({c.reason()}): {exc}; holding until a way opens", "warning", True)
            return None
        self._no_way_at = None
        self.stats.replans += 1
        self.stats.replan_ms.append(ms)
        self.stats.reasons.append(c.reason())
        self.stats.paths.append(tuple((w.north_m, w.east_m) for w in wp.waypoints))
        self.log(f"replan {self.stats.replans}: {c.reason()}: new path {wp.length_m:.0f} m, "
                 f"{len(wp.waypoints)} waypoints ({self.replanner.algorithm}, {ms:.0f} ms)", "warning", True)
        if self.recorder is not None:
            self.recorder.record_planner(result=result, grid=None, depth_m=depth_m,
                                         waypoints_ned=[(w.north_m, w.east_m, w.depth_m) for w in wp.waypoints],
                                         metrics={"replan": self.stats.replans, "reason": c.reason(), "ms": ms})
        return wp


class ReplanningGuided(_Replanning, GuidedExecutor):
    """GUIDED with the sonar: new setpoints along a new path when the old one is blocked."""

    name = "guided"

    def __init__(self, *args, mission, sonar: SonarSource, replan: ReplanSettings = ReplanSettings(),
                 recorder=None, **kw) -> None:
        super().__init__(*args, **kw)
        self._setup_replanning(mission, sonar, replan, recorder)
        self._waypoints: tuple = ()
        self._depth = mission.cruise_depth_m
        self._goal_cell = mission.goal

    def fly(self, route: Route):
        from companion.planning.geo import ned_to_cell

        self._waypoints = route.waypoints_ned
        self._depth = route.goal_ned[2]
        g = route.goal_ned
        self._goal_cell = ned_to_cell(g[0], g[1], self.mission.rows, self.mission.cell_size_m)
        yield from super().fly(route)

    def steer(self) -> tuple[float, float] | None:
        if self.state.north_m is None:
            return None
        self._sense()
        hold = self._check_hold()
        if hold is not None:
            return hold
        wait = self._blocked_close(self._waypoints)
        if wait is not None:
            return wait
        wp = self._maybe_replan(self._waypoints, self._goal_cell, self._depth)
        if wp is None and self._no_way_at is not None:
            return self._no_way_at  # no way round yet: hold
        if wp is not None:
            pts = [(w.north_m, w.east_m, w.depth_m) for w in wp.waypoints]
            # From where the vehicle is: the new path's first point is its own cell's centre.
            pts[0] = (self.state.north_m, self.state.east_m, pts[0][2])
            self._waypoints = tuple(pts)
            self.guidance = self.guidance_for(pts, self.guidance.params.acceptance_radius_m)
        return None


class ReplanningAuto(_Replanning, AutoExecutor):
    """AUTO with the sonar: a new mission uploaded and MISSION_SET_CURRENT 1 when the path is
    blocked; the autopilot flies on meanwhile (its old mission until the new one is in)."""

    name = "auto"

    def __init__(self, *args, mission, sonar: SonarSource, replan: ReplanSettings = ReplanSettings(),
                 recorder=None, **kw) -> None:
        super().__init__(*args, **kw)
        self._setup_replanning(mission, sonar, replan, recorder)
        self._waypoints: tuple = ()
        self._goal_cell = mission.goal

    def fly(self, route: Route):
        self._waypoints = route.waypoints_ned
        yield from super().fly(route)

    def follow(self, last: int, *, seen_active: bool = False):
        """As AUTO's, with the sonar read every 0.1 s and a new mission when the path is blocked."""
        from companion.mavlink.link import mavlink
        from companion.mission.items import items_for_mission
        from companion.vehicle_state import MODES

        st = self.state
        deadline = self.now + self.settings.mission_timeout_s
        holding = False
        while True:
            self.check_flying(deadline)
            self._sense()
            hold = self._check_hold()
            if hold is None:
                hold = self._blocked_close(self._remaining_waypoints())
            wp = None
            if hold is None:
                wp = self._maybe_replan(self._remaining_waypoints(), self._goal_cell, self.mission.cruise_depth_m)
                if wp is None and self._no_way_at is not None:
                    hold = self._no_way_at  # no way round yet: hold
            if hold is not None:
                if not holding:
                    holding = True
                    yield from self.set_mode("GUIDED")  # GUIDED holds where the vehicle is
                yield from self.sleep(0.1)
                continue
            if wp is not None:
                items = list(items_for_mission(wp, self.mission))
                yield from self._upload_and_verify(items)
                # Item 1 of the new mission (the vehicle's own cell, then the new path): said
                # explicitly, as an autopilot may keep the old mission's index after an upload.
                self.emit(mavlink.MAVLink_mission_set_current_message(*self.target, 1))
                st.reached.clear()
                last = len(items) - 1
                self._waypoints = tuple((w.north_m, w.east_m, w.depth_m) for w in wp.waypoints)
                seen_active = False
            if holding:
                holding = False
                yield from self.set_mode("AUTO")  # resumes the mission (the new one, if any)
            self.expected_mode = MODES["AUTO"]
            seen_active = seen_active or st.mission_state == mavlink.MISSION_STATE_ACTIVE or bool(st.reached)
            if last in st.reached or (seen_active and st.mission_state == mavlink.MISSION_STATE_COMPLETE):
                return
            yield from self.sleep(0.1)

    def _remaining_waypoints(self):
        """The waypoints from the vehicle on (the path is checked from its projection anyway)."""
        return self._waypoints
