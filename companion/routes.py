"""From a goal to a checked route on the mission's map: plan, make waypoints, refuse unsafe legs.

:class:`RoutePlanner` is what the run loop hands to an executor as its ``plan`` callback: it plans
from where the vehicle is (mission-frame NED metres -> cell) to the mission's goal or a GCS goal
(lat/lon, depth positive down), and returns the :class:`~companion.executors.base.Route` the
executors fly. Planner figures for the mission report are kept in ``info``.
"""

from __future__ import annotations

import math
from typing import Any, Callable

from companion.errors import CompanionError, PlanningError
from companion.executors.base import Route
from companion.vehicle_state import VehicleState


def check_path(grid, path, start, goal, waypoint_cells) -> None:
    """Refuse a plan whose cells or straight legs leave the map or cross an (inflated) obstacle."""
    from companion.errors import MapError
    from companion.planning.grid import validate_path
    from companion.planning.waypoints import line_of_sight

    try:
        validate_path(grid, path, start, goal)
    except MapError as exc:
        raise PlanningError(f"refusing the mission: planned path is unsafe ({exc})") from None
    for a, b in zip(waypoint_cells, waypoint_cells[1:]):
        if not line_of_sight(grid, a, b):
            raise PlanningError(f"refusing the mission: leg {a[0]},{a[1]} -> {b[0]},{b[1]} crosses an obstacle "
                                "or leaves the map")


class RoutePlanner:
    """Plans on one mission's map; ``log(text, level, gcs)`` and ``recorder`` are optional sinks."""

    def __init__(self, mission, *, log: Callable[..., None] = lambda *a, **k: None, recorder: Any = None) -> None:
        self.mission = mission
        self.grid = mission.load_grid()
        self.log = log
        self.recorder = recorder
        self._unrecorded: list[dict[str, Any]] = []
        self.startup: tuple | None = None  # the mission file's plan, made before anything moves
        self.info: dict[str, Any] = {}

    def attach_recorder(self, recorder) -> None:
        """Log plans to ``recorder`` from now on, and the ones made before it was there."""
        self.recorder = recorder
        for kw in self._unrecorded:
            recorder.record_planner(**kw)
        self._unrecorded.clear()

    def _record(self, **kw) -> None:
        if self.recorder is None:
            self._unrecorded.append(kw)  # planned before the log was opened: logged on attach
        else:
            self.recorder.record_planner(**kw)

    def plan_startup(self) -> None:
        """Plan the mission file's start -> goal now: a bad mission is bad input (exit 2) at once."""
        m = self.mission
        self.startup = self.make_plan(m.start, m.goal, m.cruise_depth_m)

    def goal_refusal(self, lat: float, lon: float, depth: float) -> str | None:
        """Why a GCS goal (deg, deg, m positive down or NaN = the cruise depth) cannot be flown;
        None when it can. Refused: lat/lon not finite or off the map or in an obstacle; a depth that
        is +/-inf, above the surface, below the vehicle's limit (``[vehicle] max_depth_m``) or at or
        below the seabed there less the vehicle's radius (the mission's ``[world]`` seabed: the
        chart the operator gave, 50 m when none)."""
        from companion.planning.geo import geodetic_to_ned, ned_to_cell

        m = self.mission
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
            return f"bad lat/lon {lat},{lon}"
        n, e, _ = geodetic_to_ned(lat, lon, 0.0, m.origin)
        cell = ned_to_cell(n, e, m.rows, m.cell_size_m)
        if not self.grid.is_free(cell):
            where = "off the map" if not self.grid.in_bounds(cell) else "in an (inflated) obstacle"
            return f"{lat:.7f},{lon:.7f} is {where}"
        if math.isinf(depth):
            return f"depth {depth:g} is not a number of metres (NaN means the cruise depth)"
        d = m.cruise_depth_m if math.isnan(depth) else depth
        if d < 0:
            return f"depth {d:g} m is above the surface (depth is positive down)"
        if d > m.max_depth_m:
            return f"depth {d:g} m is below the vehicle's depth limit of {m.max_depth_m:g} m"
        seabed = float(m.world.seabed.depth_at(n, e))
        if d > seabed - m.vehicle_radius_m:
            return f"depth {d:g} m is at or below the seabed there ({seabed:.1f} m)"
        return None

    def route(self, goal, state: VehicleState, *, mission_items: bool = False) -> Route:
        """The Route to ``goal`` ((lat, lon, depth or None), None: the mission's) from the vehicle."""
        from companion.mission.items import items_for_mission

        result, wp = self._plan_for(goal, state)
        self.info = dict(
            algorithm=result.algorithm, min_clearance_m=wp.min_clearance_m,
            waypoints_ne=tuple((w.north_m, w.east_m) for w in wp.waypoints),
            planner={"length_m": result.length * self.grid.cell_size_m, "runtime_s": result.runtime_s,
                     "compile_s": result.compile_s, "lost_ants": result.lost_ants, "convergence_iteration": result.convergence_iteration,
                     "waypoints": len(wp.waypoints), "turns": wp.turns, "waypoint_length_m": wp.length_m,
                     "min_hull_gap_m": result.min_hull_gap_m, "close_passes": len(result.close_passes)})
        m = self.mission
        items = tuple(items_for_mission(wp, m)) if mission_items else ()
        return Route(waypoints_ned=tuple((w.north_m, w.east_m, w.depth_m) for w in wp.waypoints),
                     acceptance_radius_m=m.acceptance_radius_m, cruise_speed_m_s=m.cruise_speed_m_s, items=items)

    def _plan_for(self, goal, st: VehicleState):
        from companion.planning.geo import geodetic_to_ned, ned_to_cell

        m = self.mission
        here = None
        if st.north_m is not None:
            here = ned_to_cell(st.north_m, st.east_m, m.rows, m.cell_size_m)
        if goal is None:
            if self.startup is None:
                raise CompanionError("no startup plan (plan_startup was not called)")
            result, wp = self.startup
            start_n, start_e = wp.waypoints[0].north_m, wp.waypoints[0].east_m
            if here is not None and math.hypot(st.north_m - start_n, st.east_m - start_e) > 2.0 * m.cell_size_m + 1.0:
                self.log(f"vehicle is {math.hypot(st.north_m - start_n, st.east_m - start_e):.1f} m from the mission "
                         "start: re-planning from its position")
                return self.make_plan(here, m.goal, m.cruise_depth_m)
            return result, wp
        lat, lon, depth = goal
        n, e, _ = geodetic_to_ned(lat, lon, 0.0, m.origin)
        goal_cell = ned_to_cell(n, e, m.rows, m.cell_size_m)
        start = here if here is not None else m.start
        return self.make_plan(start, goal_cell, m.cruise_depth_m if depth is None else depth)

    def make_plan(self, start, goal, depth_m: float):
        """Plan start -> goal (cells) with the mission's planner; checked waypoints or an error."""
        from companion.planning.astar import distance_to_goal
        from companion.planning.registry import plan
        from companion.planning.clearance import with_gap_report
        from companion.planning.waypoints import make_waypoints

        m = self.mission
        # The grid keeps the mission's danger gap where the free space allows (else a corridor).
        grid = m.safe_grid(start, goal).grid
        grid.check_endpoint(start, "start")
        grid.check_endpoint(goal, "goal")
        if not math.isfinite(distance_to_goal(grid, goal)[start]):
            from companion.errors import NoPathError

            raise NoPathError(f"goal {goal[0]},{goal[1]} is not reachable from {start[0]},{start[1]} on {m.name}")
        if tuple(start) == tuple(goal):
            # Already there: nothing to search (and ant planners divide by the path length).
            from companion.planning.result import PlanResult

            result = PlanResult(algorithm=m.algorithm, path=(tuple(start),), length=0.0, runtime_s=0.0, success=True)
        else:
            result = plan(grid, start, goal, m.algorithm, params=dict(m.planner))
        if not result.success:
            raise PlanningError(f"{m.algorithm} found no path: {result.message or 'planner failed'}")
        wp = m.with_depths(grid, make_waypoints(grid, result.path, depth_m=depth_m))  # seabed, low obstacles
        check_path(grid, result.path, start, goal, list(wp.cells))
        gap = m.gap_report(grid, wp.cells)
        result = with_gap_report(result, gap)
        if not gap.keeps_gap:
            self.log(f"warning: {gap.warning()}", level="warning", gcs=True)
        self._record(result=result, grid=grid, depth_m=depth_m,
                     waypoints_ned=[(w.north_m, w.east_m, w.depth_m) for w in wp.waypoints],
                     metrics={"min_clearance_m": wp.min_clearance_m, "turns": wp.turns,
                              "min_hull_gap_m": gap.min_hull_gap_m, "close_passes": len(gap.close_passes),
                              "waypoint_length_m": wp.length_m})
        self.log(f"planned with {m.algorithm}: {len(result.path)} cells, {result.length * grid.cell_size_m:.1f} m, "
                 f"{len(wp.waypoints)} waypoints, min clearance {wp.min_clearance_m:.2f} m "
                 f"(hull gap {gap.min_hull_gap_m:.2f} m, danger gap {m.danger_clearance_m:g} m), "
                 f"{result.runtime_text()}")
        return result, wp
