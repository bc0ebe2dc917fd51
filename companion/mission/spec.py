"""Mission files: one TOML file names the map, where it lies on Earth, start, goal and vehicle.

The same file drives the planner (``companion plan``), the companion (``companion run``) and the
emulator's world (``companion-sitl --mission``). See README.md for a commented example.
Paths inside the file (``map``) are relative to the mission file's folder.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from companion.errors import CompanionError, MissionFileError
from companion.planning.geo import GeoOrigin, cell_to_ned, ned_to_cell
from companion.planning.grid import Cell, GridMap, load_occupancy, make_grid
from companion.planning.registry import ALGORITHMS
from companion.mission.world import WorldSpec, hidden_cells, parse_world

if TYPE_CHECKING:
    from companion.planning.clearance import GapReport, SafeGrid
    from companion.planning.waypoints import WaypointPlan

#: Hull-to-obstacle gap (m) below which a pass is dangerous: the gap the planner keeps and the
#: emulator counts (``companion-sitl --danger-clearance`` overrides the mission's value).
DEFAULT_DANGER_CLEARANCE_M = 0.5
DEFAULT_MAX_DEPTH_M = 100.0  # a BlueROV2's depth rating


@dataclass(frozen=True, kw_only=True)
class MissionSpec:
    """A parsed mission file. Depths are metres below the surface (positive down)."""

    name: str
    path: Path
    map_path: Path
    cell_size_m: float
    origin: GeoOrigin
    start: Cell
    goal: Cell
    cruise_depth_m: float
    cruise_speed_m_s: float
    vehicle_radius_m: float
    safety_margin_m: float
    danger_clearance_m: float = DEFAULT_DANGER_CLEARANCE_M
    #: deepest the vehicle may be sent (m; ``[vehicle] max_depth_m``, default a BlueROV2's 100 m rating)
    max_depth_m: float = DEFAULT_MAX_DEPTH_M
    acceptance_radius_m: float = 0.5
    min_altitude_m: float = 0.0
    """``[vehicle] min_altitude_m``: the least height (m) above the charted seabed the plan keeps."""
    pass_over: bool = False
    """``[vehicle] pass_over``: the vehicle may pass over a charted low obstacle ([[world.known]])
    instead of around it, climbing to keep the danger gap above it."""
    algorithm: str = "apf-ac"
    planner: dict[str, Any] = field(default_factory=dict)
    #: the ``[disturbances]`` table as written (current, tether, payload, centre of pressure and
    #: ``[[disturbances.step]]``): for the emulator, which checks its keys (sitl.disturbances)
    disturbances: dict[str, Any] = field(default_factory=dict)
    rows: int = 0
    cols: int = 0
    world: WorldSpec = field(default_factory=WorldSpec)
    #: the ``[sonar]`` and ``[replan]`` tables as written: the companion's scan and replanning
    #: settings, checked where they are used (companion.perception.ping360_client.scan_settings,
    #: companion.executors.replan.replan_settings)
    sonar: dict[str, Any] = field(default_factory=dict)
    replan: dict[str, Any] = field(default_factory=dict)
    """What the emulator knows beyond the map (``[world]``); the companion plans without it."""

    @property
    def keep_clearance_m(self) -> float:
        """Centre-to-obstacle distance (m) a path keeps so the hull stays the danger gap away."""
        return self.vehicle_radius_m + self.danger_clearance_m

    @property
    def inflation_m(self) -> float:
        """Planner inflation (m): vehicle radius + danger gap + safety margin (tracking allowance)."""
        return self.keep_clearance_m + self.safety_margin_m

    def known_occupancy(self) -> np.ndarray:
        """The obstacles the companion knows: the map file's, less the ``[world] unknown_share``
        hidden ones (bool ``[rows, cols]``, row 0 = north)."""
        occ = load_occupancy(self.map_path)
        if self.world.unknown_share > 0.0:
            occ = occ & ~hidden_cells(occ, self.world.unknown_share, self.world.unknown_seed)
        if self.world.known and not self.pass_over:
            from companion.mission.world import rasterise

            # Charted obstacles the vehicle must go round (it may not pass over): walls on the map.
            half = 0.13
            tall = [o for o in self.world.known if o.top_depth_m < self.cruise_depth_m + half + self.danger_clearance_m]
            occ = occ | rasterise(tall, self.rows, self.cols, self.cell_size_m)
        if self.depth_limited:
            from companion.mission.depth import allowed_depth, shoal_cells

            occ = occ | shoal_cells(allowed_depth(self))
        return occ

    @property
    def depth_limited(self) -> bool:
        """Whether depth limits may shape the plan (a minimum altitude, charted low obstacles)."""
        return self.min_altitude_m > 0.0 or bool(self.world.known)

    def charted_footprint(self) -> np.ndarray:
        """bool ``[rows, cols]``: the cells of the charted ``[[world.known]]`` obstacles, whatever
        their height (the sonar's echoes of them are not news)."""
        import numpy as np

        from companion.mission.world import rasterise

        if not self.world.known:
            return np.zeros((self.rows, self.cols), dtype=bool)
        return rasterise(self.world.known, self.rows, self.cols, self.cell_size_m)

    def with_depths(self, grid: GridMap, plan: WaypointPlan) -> WaypointPlan:
        """``plan`` (a WaypointPlan at the cruise depth) with the depths the seabed and the charted
        low obstacles allow (:mod:`companion.mission.depth`); unchanged without depth limits."""
        if not self.depth_limited:
            return plan
        from companion.mission.depth import allowed_depth, profile

        return profile(grid, plan, allowed_depth(self), max(w.depth_m for w in plan.waypoints))

    def load_grid(self) -> GridMap:
        """The companion's map (:meth:`known_occupancy`) with obstacles inflated by
        :attr:`inflation_m` (may disconnect start and goal: :func:`companion.planning.clearance.safe_grid`
        falls back to a narrower inflation)."""
        return make_grid(self.known_occupancy(), cell_size_m=self.cell_size_m, inflation_m=self.inflation_m,
                         origin=self.origin, name=self.map_path.stem)

    def true_grid(self) -> GridMap:
        """The map file's obstacles, hidden ones included (the emulator's world; the ``[world]``
        unknown obstacles come on top, :mod:`sitl.world_unknown`)."""
        return make_grid(load_occupancy(self.map_path), cell_size_m=self.cell_size_m,
                         inflation_m=self.inflation_m, origin=self.origin, name=self.map_path.stem)

    def safe_grid(self, start: Cell | None = None, goal: Cell | None = None) -> SafeGrid:
        """The planner grid for start -> goal (default: the mission's) keeping :attr:`inflation_m`
        where the free space allows, else the narrowest corridor, never below the vehicle radius
        (:func:`companion.planning.clearance.safe_grid`)."""
        from companion.planning.clearance import safe_grid

        return safe_grid(self.known_occupancy(), self.start if start is None else start,
                         self.goal if goal is None else goal, cell_size_m=self.cell_size_m,
                         inflation_m=self.inflation_m, min_inflation_m=self.vehicle_radius_m,
                         keep_m=self.keep_clearance_m,
                         origin=self.origin, name=self.map_path.stem)

    def gap_report(self, grid: GridMap, waypoint_cells: Sequence[Cell]) -> GapReport:
        """Hull gap of the waypoint polyline against this mission's danger gap."""
        from companion.planning.clearance import close_passes

        return close_passes(grid, waypoint_cells, vehicle_radius_m=self.vehicle_radius_m,
                            danger_clearance_m=self.danger_clearance_m)

    def start_ned(self) -> tuple[float, float]:
        north, east = cell_to_ned(self.start[0], self.start[1], self.rows, self.cell_size_m)
        return float(north), float(east)

    def goal_ned(self) -> tuple[float, float]:
        north, east = cell_to_ned(self.goal[0], self.goal[1], self.rows, self.cell_size_m)
        return float(north), float(east)


#: The keys each table may hold (see README "Mission files"); a typo such as ``safety_margin = 0.5``
#: must be an error, not a silently smaller safety margin. ``[planner]`` keys are checked by the
#: planner registry.
KNOWN_KEYS: dict[str, frozenset[str]] = {
    "": frozenset({"name", "map", "cell_size_m", "cruise_depth_m", "cruise_speed_m_s", "acceptance_radius_m",
                   "origin", "start", "goal", "vehicle", "planner", "disturbances", "world",
                   "sonar", "replan"}),
    "origin": frozenset({"lat", "lon"}),
    "start": frozenset({"cell", "north_m", "east_m"}),
    "goal": frozenset({"cell", "north_m", "east_m"}),
    "vehicle": frozenset({"radius_m", "safety_margin_m", "danger_clearance_m", "max_depth_m", "min_altitude_m",
                          "pass_over"}),
}


def _check_keys(table: Any, name: str, where: str) -> None:
    if not isinstance(table, dict):
        return  # the table's own check reports the wrong type
    unknown = sorted(set(table) - KNOWN_KEYS[name])
    if unknown:
        place = f"[{name}]" if name else "the top level"
        raise MissionFileError(f"{where}: unknown key {unknown[0]!r} in {place} "
                               f"(known: {', '.join(sorted(KNOWN_KEYS[name]))})")


def _number(table: dict[str, Any], key: str, where: str, *, default: float | None = None, positive: bool = False,
            minimum: float | None = None) -> float:
    if key not in table:
        if default is None:
            raise MissionFileError(f"{where}: missing '{key}'")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MissionFileError(f"{where}: '{key}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise MissionFileError(f"{where}: '{key}' must be positive, got {value}")
    if minimum is not None and value < minimum:
        raise MissionFileError(f"{where}: '{key}' must be at least {minimum}, got {value}")
    return float(value)


def _endpoint(table: Any, what: str, where: str, rows: int, cols: int, cell_size_m: float) -> Cell:
    if not isinstance(table, dict):
        raise MissionFileError(f"{where}: [{what}] must be a table with 'cell' or 'north_m'/'east_m'")
    cell: Cell | None = None
    if "cell" in table:
        raw = table["cell"]
        if (not isinstance(raw, list) or len(raw) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in raw)):
            raise MissionFileError(f"{where}: {what}.cell must be [row, col] integers, got {raw!r}")
        cell = (raw[0], raw[1])
    if "north_m" in table or "east_m" in table:
        north = _number(table, "north_m", f"{where}: [{what}]")
        east = _number(table, "east_m", f"{where}: [{what}]")
        if not (0 <= north < rows * cell_size_m and 0 <= east < cols * cell_size_m):
            raise MissionFileError(f"{where}: {what} north_m {north:g}, east_m {east:g} is off the map "
                                   f"(0..{rows * cell_size_m:g} m north, 0..{cols * cell_size_m:g} m east)")
        from_ned = ned_to_cell(north, east, rows, cell_size_m)
        if cell is not None and from_ned != cell:
            raise MissionFileError(
                f"{where}: {what}.cell {list(cell)} and {what}.north_m/east_m ({north}, {east}) disagree "
                f"(those metres lie in cell {list(from_ned)})")
        cell = from_ned
    if cell is None:
        raise MissionFileError(f"{where}: [{what}] needs 'cell = [row, col]' or 'north_m' and 'east_m'")
    if not (0 <= cell[0] < rows and 0 <= cell[1] < cols):
        raise MissionFileError(f"{where}: {what} {cell[0]},{cell[1]} is off the map ({rows} rows x {cols} columns)")
    return cell


def _bool(table: dict[str, Any], key: str, where: str) -> bool:
    value = table.get(key, False)
    if not isinstance(value, bool):
        raise MissionFileError(f"{where}: '{key}' must be true or false, got {value!r}")
    return value


def _table(data: dict[str, Any], name: str, where: str) -> dict[str, Any]:
    value = data.get(name, {})
    if not isinstance(value, dict):
        raise MissionFileError(f"{where}: [{name}] must be a table")
    return dict(value)


def load_mission(path: str | Path) -> MissionSpec:
    """Parse and check a mission TOML file, given by path or as a shipped mission's name.

    Raises :class:`MissionFileError` naming the problem.
    """
    from companion.mission.shipped import mission_names, resolve_mission

    p = resolve_mission(path)  # a path as given, else a shipped mission's name (``scene-2``)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise MissionFileError(f"mission file {p} not found (shipped missions: "
                               f"{', '.join(mission_names()) or 'none'})") from None
    except OSError as exc:
        raise MissionFileError(f"cannot read mission file {p}: {exc.strerror}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"{p}: not valid TOML: {exc}") from None
    where = str(p)
    for name in KNOWN_KEYS:
        _check_keys(data.get(name) if name else data, name, where)
    if "map" not in data or not isinstance(data["map"], str):
        raise MissionFileError(f"{where}: missing 'map' (path of the map file, relative to the mission file)")
    map_path = (p.parent / data["map"]).resolve()
    cell_size = _number(data, "cell_size_m", where, positive=True)
    origin_t = data.get("origin")
    if not isinstance(origin_t, dict):
        raise MissionFileError(f"{where}: missing [origin] table with 'lat' and 'lon' of the map's south-west corner")
    try:
        origin = GeoOrigin(lat_deg=_number(origin_t, "lat", f"{where}: [origin]"),
                           lon_deg=_number(origin_t, "lon", f"{where}: [origin]"))
    except ValueError as exc:
        raise MissionFileError(f"{where}: {exc}") from None
    try:
        occ = load_occupancy(map_path)
    except CompanionError as exc:
        raise MissionFileError(f"{where}: {exc}") from None
    rows, cols = occ.shape
    start = _endpoint(data.get("start"), "start", where, rows, cols, cell_size)
    goal = _endpoint(data.get("goal"), "goal", where, rows, cols, cell_size)
    vehicle = data.get("vehicle", {})
    if not isinstance(vehicle, dict):
        raise MissionFileError(f"{where}: [vehicle] must be a table")
    planner = data.get("planner", {})
    if not isinstance(planner, dict):
        raise MissionFileError(f"{where}: [planner] must be a table")
    disturbances = data.get("disturbances", {})
    if not isinstance(disturbances, dict):
        raise MissionFileError(f"{where}: [disturbances] must be a table")
    algorithm = planner.get("algorithm", "apf-ac")
    if algorithm not in ALGORITHMS:
        raise MissionFileError(f"{where}: planner.algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    max_depth = _number(vehicle, "max_depth_m", f"{where}: [vehicle]", default=DEFAULT_MAX_DEPTH_M, positive=True)
    cruise_depth = _number(data, "cruise_depth_m", where, minimum=0.0)
    if cruise_depth > max_depth:
        raise MissionFileError(f"{where}: cruise_depth_m {cruise_depth:g} is below the vehicle's depth limit "
                               f"([vehicle] max_depth_m = {max_depth:g})")
    return MissionSpec(
        name=str(data.get("name", p.stem)),
        path=p,
        map_path=map_path,
        cell_size_m=cell_size,
        origin=origin,
        start=start,
        goal=goal,
        cruise_depth_m=cruise_depth,
        max_depth_m=max_depth,
        cruise_speed_m_s=_number(data, "cruise_speed_m_s", where, positive=True),
        vehicle_radius_m=_number(vehicle, "radius_m", f"{where}: [vehicle]", minimum=0.0),
        safety_margin_m=_number(vehicle, "safety_margin_m", f"{where}: [vehicle]", default=0.0, minimum=0.0),
        danger_clearance_m=_number(vehicle, "danger_clearance_m", f"{where}: [vehicle]",
                                   default=DEFAULT_DANGER_CLEARANCE_M, minimum=0.0),
        acceptance_radius_m=_number(data, "acceptance_radius_m", where, default=0.5, positive=True),
        min_altitude_m=_number(vehicle, "min_altitude_m", f"{where}: [vehicle]", default=0.0, minimum=0.0),
        pass_over=_bool(vehicle, "pass_over", f"{where}: [vehicle]"),
        algorithm=algorithm,
        planner={k: v for k, v in planner.items() if k != "algorithm"},
        disturbances=disturbances,
        rows=rows,
        cols=cols,
        sonar=_table(data, "sonar", where),
        replan=_table(data, "replan", where),
        world=parse_world(data.get("world"), where, base=p.parent, extent_ne_m=(rows * cell_size, cols * cell_size)),
    )
