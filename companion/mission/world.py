"""The world beyond the map: obstacles the companion's map does not have, and the seabed.

A mission's ``[world]`` table describes what the emulator knows and the companion does not
(docs/sonar.md). Frames: the mission's local NED frame (metres north and east of the map's
south-west corner, depth positive down).

``[[world.unknown]]`` (array of tables), one obstacle each:

* ``shape``: ``"box"`` (``size_north_m``, ``size_east_m``, ``yaw_deg`` about its centre) or
  ``"cylinder"`` (``radius_m``); vertical, from the seabed up to ``top_depth_m`` (0: the surface).
* fixed at ``north_m``, ``east_m``; or moving along ``path = [[north_m, east_m], ...]`` at
  ``speed_m_s`` (back and forth along the polyline, or round it with ``loop = true``), starting at
  the path's first point at time 0 (plus ``start_s``).

``[world.seabed]``: ``depth_m`` at the map's south-west corner (default 50 m, the emulator's
default seabed) with ``slope_north`` / ``slope_east`` (metres of depth per metre), or ``grid``: a
text file of depths (m, one row per line, first line = north) stretched over the map.

``unknown_share`` (0..1) with ``unknown_seed``: hide that share of the map file's obstacles (whole
connected groups of cells, picked with the seed) from the companion, for the paper-style maps.

Parsing is pure: :func:`parse_world` takes the TOML table and raises :class:`MissionFileError`
naming what is wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.errors import MissionFileError

SHAPES = ("box", "cylinder")
DEFAULT_SEABED_DEPTH_M = 50.0  # sitl.environment.EnvironmentParams' seabed

WORLD_KEYS = frozenset({"unknown", "known", "seabed", "unknown_share", "unknown_seed"})
OBSTACLE_KEYS = frozenset({"name", "shape", "north_m", "east_m", "size_north_m", "size_east_m", "yaw_deg",
                           "radius_m", "top_depth_m", "path", "speed_m_s", "loop", "start_s"})
SEABED_KEYS = frozenset({"depth_m", "slope_north", "slope_east", "grid"})


@dataclass(frozen=True, kw_only=True)
class UnknownObstacle:
    """One obstacle the map does not have (metres, mission frame; yaw from north, clockwise).

    ``path_ne`` holds one point for a fixed obstacle, else the polyline it moves along at
    ``speed_m_s`` (back and forth, or round with ``loop``)."""

    name: str
    shape: str
    path_ne: tuple[tuple[float, float], ...]
    size_north_m: float = 0.0
    size_east_m: float = 0.0
    yaw_rad: float = 0.0
    radius_m: float = 0.0
    top_depth_m: float = 0.0
    speed_m_s: float = 0.0
    loop: bool = False
    start_s: float = 0.0

    @property
    def moving(self) -> bool:
        return len(self.path_ne) > 1 and self.speed_m_s > 0.0

    @property
    def reach_m(self) -> float:
        """Radius (m) of the circle round the centre that holds the whole shape."""
        if self.shape == "cylinder":
            return self.radius_m
        return 0.5 * math.hypot(self.size_north_m, self.size_east_m)

    def centre_at(self, time_s: float) -> tuple[float, float]:
        """Centre (north_m, east_m) at ``time_s`` seconds of vehicle time."""
        pts = self.path_ne
        if not self.moving:
            return pts[0]
        legs = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts, pts[1:])]
        if self.loop:
            legs.append(math.hypot(pts[0][0] - pts[-1][0], pts[0][1] - pts[-1][1]))
            ring = list(pts) + [pts[0]]
        else:
            ring = list(pts)
        total = sum(legs)
        if total <= 0.0:
            return pts[0]
        s = max(0.0, time_s - self.start_s) * self.speed_m_s
        if self.loop:
            s %= total
        else:
            s %= 2.0 * total
            if s > total:  # on the way back
                s = 2.0 * total - s
        for k, leg in enumerate(legs):
            if s <= leg or k == len(legs) - 1:
                a, b = ring[k], ring[k + 1]
                f = 0.0 if leg <= 0 else min(s / leg, 1.0)
                return a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])
            s -= leg
        return ring[-1]


@dataclass(frozen=True, kw_only=True)
class Seabed:
    """Seabed depth (m, positive down): a plane through ``depth_m`` at the map's south-west
    corner with ``slope_north`` / ``slope_east`` (m of depth per m), or ``grid_m`` (rows x cols,
    row 0 = north) stretched over ``extent_ne_m``."""

    depth_m: float = DEFAULT_SEABED_DEPTH_M
    slope_north: float = 0.0
    slope_east: float = 0.0
    grid_m: np.ndarray | None = None
    extent_ne_m: tuple[float, float] = (1.0, 1.0)

    def depth_at(self, north_m: Any, east_m: Any) -> Any:
        """Seabed depth (m) below each (north_m, east_m): floats or numpy arrays alike."""
        if self.grid_m is None:
            return self.depth_m + self.slope_north * np.asarray(north_m) + self.slope_east * np.asarray(east_m)
        rows, cols = self.grid_m.shape
        n = np.asarray(north_m, dtype=float)
        e = np.asarray(east_m, dtype=float)
        r = np.clip(rows - 1 - np.floor(n / self.extent_ne_m[0] * rows), 0, rows - 1).astype(int)
        c = np.clip(np.floor(e / self.extent_ne_m[1] * cols), 0, cols - 1).astype(int)
        return self.grid_m[r, c]


@dataclass(frozen=True, kw_only=True)
class WorldSpec:
    """What the emulator knows beyond the map file (see the module docstring)."""

    unknown: tuple[UnknownObstacle, ...] = ()
    known: tuple[UnknownObstacle, ...] = ()
    """Charted obstacles the map file does not draw, with their heights (``[[world.known]]``, fixed
    only): both the companion and the emulator know them (a wreck the vehicle may pass over)."""
    seabed: Seabed = Seabed()
    unknown_share: float = 0.0
    unknown_seed: int = 0

    @property
    def differs_from_map(self) -> bool:
        return bool(self.unknown) or self.unknown_share > 0.0


def hidden_cells(occupied: np.ndarray, share: float, seed: int) -> np.ndarray:
    """bool ``[rows, cols]``: the map's obstacle cells hidden from the companion: whole connected
    groups (8-connected) picked at random with ``seed`` until ``share`` of the obstacle cells is
    reached (rounded to whole groups, at least one group when ``share`` > 0)."""
    occ = np.asarray(occupied, dtype=bool)
    out = np.zeros_like(occ)
    if share <= 0.0 or not occ.any():
        return out
    from scipy import ndimage

    labels, count = ndimage.label(occ, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel())[1:]
    order = np.random.default_rng(seed).permutation(count)
    target = share * occ.sum()
    hidden = 0
    for k in order:
        if hidden >= target and hidden > 0:
            break
        out |= labels == k + 1
        hidden += int(sizes[k])
    return out


def _float(table: dict[str, Any], key: str, where: str, default: float | None = None, *, minimum: float | None = None,
           positive: bool = False) -> float:
    """The mission file's number check (:func:`companion.mission.spec._number`), imported here
    late: spec imports this module."""
    from companion.mission.spec import _number

    return _number(table, key, where, default=default, positive=positive, minimum=minimum)


def _check(table: Any, known: frozenset[str], where: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise MissionFileError(f"{where} must be a table")
    unknown = sorted(set(table) - known)
    if unknown:
        raise MissionFileError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    return table


def _obstacle(t: Any, i: int, where: str, table: str = "unknown") -> UnknownObstacle:
    w = f"{where}: [[world.{table}]] #{i + 1}"
    t = _check(t, OBSTACLE_KEYS, w)
    shape = t.get("shape")
    if shape not in SHAPES:
        raise MissionFileError(f"{w}: 'shape' must be one of {', '.join(SHAPES)}, got {shape!r}")
    if "path" in t:
        raw = t["path"]
        if ("north_m" in t or "east_m" in t):
            raise MissionFileError(f"{w}: give 'path' or 'north_m'/'east_m', not both")
        ok = isinstance(raw, list) and len(raw) >= 2 and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                        and math.isfinite(v) for v in p) for p in raw)
        if not ok:
            raise MissionFileError(f"{w}: 'path' must be two or more [north_m, east_m] points, got {raw!r}")
        path = tuple((float(p[0]), float(p[1])) for p in raw)
        speed = _float(t, "speed_m_s", w, positive=True)
    else:
        path = ((_float(t, "north_m", w), _float(t, "east_m", w)),)
        speed = 0.0
        if "speed_m_s" in t:
            raise MissionFileError(f"{w}: 'speed_m_s' needs a 'path' to move along")
    loop = t.get("loop", False)
    if not isinstance(loop, bool):
        raise MissionFileError(f"{w}: 'loop' must be true or false, got {loop!r}")
    kw: dict[str, Any] = {}
    if shape == "box":
        for k in ("radius_m",):
            if k in t:
                raise MissionFileError(f"{w}: a box has no '{k}' (size_north_m, size_east_m, yaw_deg)")
        kw = dict(size_north_m=_float(t, "size_north_m", w, positive=True),
                  size_east_m=_float(t, "size_east_m", w, positive=True),
                  yaw_rad=math.radians(_float(t, "yaw_deg", w, 0.0)))
    else:
        for k in ("size_north_m", "size_east_m", "yaw_deg"):
            if k in t:
                raise MissionFileError(f"{w}: a cylinder has no '{k}' (radius_m)")
        kw = dict(radius_m=_float(t, "radius_m", w, positive=True))
    name = t.get("name", f"{shape}-{i + 1}")
    if not isinstance(name, str):
        raise MissionFileError(f"{w}: 'name' must be a string")
    return UnknownObstacle(name=name, shape=shape, path_ne=path, speed_m_s=speed, loop=loop,
                           top_depth_m=_float(t, "top_depth_m", w, 0.0, minimum=0.0),
                           start_s=_float(t, "start_s", w, 0.0, minimum=0.0), **kw)


def _seabed(t: Any, where: str, base: Path, extent_ne_m: tuple[float, float]) -> Seabed:
    w = f"{where}: [world.seabed]"
    t = _check(t, SEABED_KEYS, w)
    if "grid" in t:
        if any(k in t for k in ("depth_m", "slope_north", "slope_east")):
            raise MissionFileError(f"{w}: give 'grid' or 'depth_m' with slopes, not both")
        if not isinstance(t["grid"], str):
            raise MissionFileError(f"{w}: 'grid' must be the path of a depth file")
        p = (base / t["grid"]).resolve()
        try:
            grid = np.loadtxt(p, dtype=float, comments="#", ndmin=2)
        except FileNotFoundError:
            raise MissionFileError(f"{w}: seabed grid {p} not found") from None
        except (OSError, ValueError) as exc:
            raise MissionFileError(f"{w}: seabed grid {p}: {exc}") from None
        if grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
            raise MissionFileError(f"{w}: seabed grid {p} must hold positive finite depths (m)")
        grid.setflags(write=False)
        return Seabed(grid_m=grid, extent_ne_m=extent_ne_m)
    return Seabed(depth_m=_float(t, "depth_m", w, DEFAULT_SEABED_DEPTH_M, positive=True),
                  slope_north=_float(t, "slope_north", w, 0.0), slope_east=_float(t, "slope_east", w, 0.0))


def parse_world(table: Any, where: str, *, base: Path, extent_ne_m: tuple[float, float]) -> WorldSpec:
    """The mission's ``[world]`` table (None: none) as a :class:`WorldSpec`.

    ``base``: the mission file's folder (for a seabed ``grid``); ``extent_ne_m``: the map's size
    (north, east) in metres."""
    if table is None:
        return WorldSpec()
    t = _check(table, WORLD_KEYS, f"{where}: [world]")
    raw = t.get("unknown", [])
    if not isinstance(raw, list):
        raise MissionFileError(f"{where}: world.unknown must be an array of tables ([[world.unknown]])")
    obstacles = tuple(_obstacle(o, i, where) for i, o in enumerate(raw))
    raw_known = t.get("known", [])
    if not isinstance(raw_known, list):
        raise MissionFileError(f"{where}: world.known must be an array of tables ([[world.known]])")
    known = tuple(_obstacle(o, i, where, "known") for i, o in enumerate(raw_known))
    for i, o in enumerate(known):
        if o.moving:
            raise MissionFileError(f"{where}: [[world.known]] #{i + 1}: a charted obstacle cannot move (no 'path')")
    share = _float(t, "unknown_share", f"{where}: [world]", 0.0, minimum=0.0)
    if share > 1.0:
        raise MissionFileError(f"{where}: [world] 'unknown_share' must be 0..1, got {share}")
    seed = t.get("unknown_seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise MissionFileError(f"{where}: [world] 'unknown_seed' must be a non-negative integer, got {seed!r}")
    seabed = _seabed(t["seabed"], where, base, extent_ne_m) if "seabed" in t else Seabed()
    return WorldSpec(unknown=obstacles, known=known, seabed=seabed, unknown_share=share, unknown_seed=seed)


def rasterise(obstacles: Any, rows: int, cols: int, cell_size_m: float, *, time_s: float = 0.0,
              grow_m: float = 0.0, samples: int = 4) -> np.ndarray:
    """bool ``[rows, cols]`` (row 0 = north): cells that one of ``samples`` x ``samples`` points of
    theirs finds inside an obstacle grown by ``grow_m`` (m) at ``time_s`` (s)."""
    f = (np.arange(samples) + 0.5) / samples
    r, c = np.mgrid[0:rows, 0:cols]
    north0 = (rows - 1 - r) * cell_size_m
    east0 = c * cell_size_m
    out = np.zeros((rows, cols), dtype=bool)
    for o in obstacles:
        cn, ce = o.centre_at(time_s)
        for a in f:
            for b in f:
                dn = north0 + a * cell_size_m - cn
                de = east0 + b * cell_size_m - ce
                if o.shape == "cylinder":
                    inside = np.hypot(dn, de) <= o.radius_m + grow_m
                else:
                    cy, sy = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
                    du = np.maximum(np.abs(dn * cy + de * sy) - 0.5 * o.size_north_m, 0.0)
                    dv = np.maximum(np.abs(-dn * sy + de * cy) - 0.5 * o.size_east_m, 0.0)
                    inside = np.hypot(du, dv) <= grow_m
                out |= inside
    return out
