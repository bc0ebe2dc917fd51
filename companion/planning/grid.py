"""The occupancy grid every planner works on, map-file readers, and move/path rules.

A :class:`GridMap` is a frozen value: ``occupied`` is a boolean array indexed ``[row, col]`` with
row 0 the northern row. ``inflated`` marks the obstacles grown by the vehicle radius plus safety
margin (the cells planners must avoid); ``occupied`` keeps the raw obstacles for clearance checks.

Moves are 8-connected; a diagonal move is legal only when both orthogonal side cells are free
(no corner cutting). A straight step costs 1 cell, a diagonal step sqrt(2) cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from companion.errors import InvalidEndpointError, MapError, ParameterError
from companion.planning.geo import GeoOrigin

Cell = tuple[int, int]

#: The 8 moves as (d_row, d_col), clockwise from north; index k is used by the ant planners.
MOVES = np.array([(-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1)], dtype=np.int64)
MOVE_COST = np.hypot(MOVES[:, 0], MOVES[:, 1])
SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True, eq=False)
class GridMap:
    """Occupancy grid of the operating area.

    Attributes:
        occupied: raw obstacles, bool ``[rows, cols]``, row 0 = north.
        inflated: cells a planner must avoid (raw obstacles grown by ``inflation_m``).
        cell_size_m: edge length of one square cell, metres.
        origin: geodetic position of the map's south-west corner (None for a bare map).
        inflation_m: the radius the obstacles were grown by, metres.
    """

    occupied: np.ndarray
    inflated: np.ndarray
    cell_size_m: float = 1.0
    origin: GeoOrigin | None = None
    inflation_m: float = 0.0
    name: str = ""
    _free_neighbours: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.occupied.ndim != 2 or self.occupied.shape != self.inflated.shape:
            raise MapError("occupancy grids must be 2-D and of equal shape")
        if self.occupied.size == 0:
            raise MapError("map is empty")
        if not (self.cell_size_m > 0 and math.isfinite(self.cell_size_m)):
            raise MapError(f"cell size must be a positive number of metres, got {self.cell_size_m}")
        for a in (self.occupied, self.inflated):
            a.setflags(write=False)

    @property
    def rows(self) -> int:
        return int(self.occupied.shape[0])

    @property
    def cols(self) -> int:
        return int(self.occupied.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        return self.rows, self.cols

    def in_bounds(self, cell: Cell) -> bool:
        r, c = cell
        return 0 <= r < self.rows and 0 <= c < self.cols

    def is_free(self, cell: Cell) -> bool:
        """True when the cell is on the map and not an (inflated) obstacle."""
        return self.in_bounds(cell) and not bool(self.inflated[cell[0], cell[1]])

    def move_mask(self) -> np.ndarray:
        """bool ``[rows, cols, 8]``: move k from a free cell is legal (target free, no corner cut)."""
        cached = self._free_neighbours
        if cached is not None:
            return cached
        free = ~self.inflated
        padded = np.pad(free, 1, constant_values=False)
        rows, cols = self.shape
        mask = np.zeros((rows, cols, 8), dtype=bool)
        for k, (dr, dc) in enumerate(MOVES):
            target = padded[1 + dr : 1 + dr + rows, 1 + dc : 1 + dc + cols]
            ok = free & target
            if dr != 0 and dc != 0:
                side_a = padded[1 + dr : 1 + dr + rows, 1 : 1 + cols]
                side_b = padded[1 : 1 + rows, 1 + dc : 1 + dc + cols]
                ok &= side_a & side_b
            mask[:, :, k] = ok
        mask.setflags(write=False)
        object.__setattr__(self, "_free_neighbours", mask)
        return mask

    def neighbours(self, cell: Cell) -> list[tuple[Cell, float]]:
        """Legal moves from ``cell`` as ``((row, col), cost_in_cells)``."""
        legal = self.move_mask()[cell[0], cell[1]]
        return [
            ((cell[0] + int(MOVES[k, 0]), cell[1] + int(MOVES[k, 1])), float(MOVE_COST[k]))
            for k in range(8)
            if legal[k]
        ]

    def check_endpoint(self, cell: Cell, what: str) -> None:
        """Raise :class:`InvalidEndpointError` naming ``what`` (start/goal) when unusable."""
        r, c = cell
        if not self.in_bounds(cell):
            raise InvalidEndpointError(f"{what} {r},{c} is off the map ({self.rows} rows x {self.cols} columns)")
        if self.occupied[r, c]:
            raise InvalidEndpointError(f"{what} {r},{c} is inside an obstacle")
        if self.inflated[r, c]:
            raise InvalidEndpointError(
                f"{what} {r},{c} is within the {self.inflation_m:g} m safety inflation of an obstacle"
            )


def inflation_structure(radius_m: float, cell_size_m: float) -> np.ndarray:
    """Disk structuring element: offsets whose cell square comes closer than ``radius_m``.

    A free cell is inflated when any point of an obstacle cell lies strictly within
    ``radius_m`` of its centre, which is what dilation of the obstacle by a disk does.
    """
    if radius_m <= 0:
        return np.ones((1, 1), dtype=bool)
    reach = int(math.ceil(radius_m / cell_size_m + 0.5))
    d = np.arange(-reach, reach + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    gap_r = np.maximum(np.abs(dr) - 0.5, 0.0) * cell_size_m
    gap_c = np.maximum(np.abs(dc) - 0.5, 0.0) * cell_size_m
    return np.hypot(gap_r, gap_c) < radius_m - 1e-9


def make_grid(
    occupied: np.ndarray,
    *,
    cell_size_m: float = 1.0,
    inflation_m: float = 0.0,
    origin: GeoOrigin | None = None,
    name: str = "",
) -> GridMap:
    """Build a :class:`GridMap`, inflating obstacles by ``inflation_m`` metres (scipy.ndimage)."""
    occ = np.asarray(occupied, dtype=bool).copy()
    if occ.ndim != 2:
        raise MapError("occupancy grid must be 2-D")
    if inflation_m < 0 or not math.isfinite(inflation_m):
        raise MapError(f"inflation must be a non-negative number of metres, got {inflation_m}")
    if inflation_m > 0 and occ.any():
        # A disk wider than the map's diagonal blocks the same cells as one just that wide; capping
        # it keeps a huge radius (e.g. --inflate 1000000) from allocating a structure of that size.
        reach_m = min(inflation_m, (math.hypot(*occ.shape) + 1.0) * cell_size_m)
        from scipy import ndimage  # here, not at the top: `companion --help` must not pay for scipy

        inflated = ndimage.binary_dilation(occ, structure=inflation_structure(reach_m, cell_size_m))
    else:
        inflated = occ.copy()
    return GridMap(occ, inflated, cell_size_m, origin, float(inflation_m), name)


def inflate_cells(grid: GridMap, cells: int) -> GridMap:
    """Inflate by a whole number of cells (the CLI's ``--inflate CELLS``)."""
    return make_grid(grid.occupied, cell_size_m=grid.cell_size_m, inflation_m=cells * grid.cell_size_m,
                     origin=grid.origin, name=grid.name)


#: The largest map the project reads (cells; 2048 x 2048): the planners hold several arrays per
#: cell, and a bigger one (e.g. 3000 x 3000) ended in MemoryError. A file is read only up to
#: MAX_MAP_BYTES (so --map /dev/zero is one error, not an endless read).
MAX_MAP_CELLS = 2048 * 2048
MAX_MAP_BYTES = 64 * 1024 * 1024


def _too_big(source: str, rows: int, cols: int, *, at_least: bool = False) -> MapError:
    return MapError(f"{source}: {'at least ' if at_least else ''}{rows} x {cols} cells is more than the {MAX_MAP_CELLS:,} cells a map may have "
                    "(2048 x 2048); use coarser cells")


def parse_text_grid(text: str, source: str = "map") -> np.ndarray:
    """Plain text grid: one row per line, ``0`` free, ``1`` obstacle (spaces/commas allowed)."""
    rows: list[list[bool]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].replace(",", " ").replace(" ", "").replace("\t", "").strip()
        if not line:
            continue
        bad = set(line) - {"0", "1"}
        if bad:
            raise MapError(f"{source}: line {lineno}: unexpected character {sorted(bad)[0]!r} (use 0 free, 1 obstacle)")
        if (len(rows) + 1) * len(line) > MAX_MAP_CELLS:
            raise _too_big(source, len(rows) + 1, len(line), at_least=True)
        rows.append([ch == "1" for ch in line])
    if not rows:
        raise MapError(f"{source}: no grid rows found")
    width = len(rows[0])
    for i, r in enumerate(rows):
        if len(r) != width:
            raise MapError(f"{source}: row {i} has {len(r)} cells, expected {width} like the first row")
    return np.array(rows, dtype=bool)


MOVINGAI_PASSABLE = frozenset(".GS")
MOVINGAI_BLOCKED = frozenset("@OTW")


def parse_movingai(text: str, source: str = "map") -> np.ndarray:
    """MovingAI ``.map``: header ``type/height/width/map``, then H rows of W characters.

    ``.``, ``G`` and ``S`` are passable; ``@``, ``O``, ``T`` and ``W`` are blocked.
    """
    lines = text.splitlines()
    header: dict[str, str] = {}
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        i += 1
        if line == "map":
            break
        parts = line.split()
        if len(parts) != 2:
            raise MapError(f"{source}: bad MovingAI header line {i}: {line!r}")
        header[parts[0]] = parts[1]
    else:
        raise MapError(f"{source}: MovingAI header has no 'map' line")
    try:
        height, width = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise MapError(f"{source}: MovingAI header needs integer 'height' and 'width'") from None
    if height < 1 or width < 1:
        raise MapError(f"{source}: MovingAI height and width must be positive, got {height} x {width}")
    body = [ln.rstrip("\r") for ln in lines[i : i + height]]
    if len(body) != height:
        raise MapError(f"{source}: expected {height} map rows, found {len(body)}")
    for r, line in enumerate(body):  # before allocating: the header's size may be a typo
        if len(line) != width:
            raise MapError(f"{source}: map row {r} has {len(line)} characters, expected {width}")
    if height * width > MAX_MAP_CELLS:
        raise _too_big(source, height, width)
    grid = np.zeros((height, width), dtype=bool)
    for r, line in enumerate(body):
        for c, ch in enumerate(line):
            if ch in MOVINGAI_BLOCKED:
                grid[r, c] = True
            elif ch not in MOVINGAI_PASSABLE:
                raise MapError(f"{source}: map row {r} column {c}: unknown terrain {ch!r}")
    return grid


def load_occupancy(path: str | Path) -> np.ndarray:
    """Read a map file (MovingAI ``.map`` by its header/extension, else the plain text grid)."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            data = f.read(MAX_MAP_BYTES + 1)
    except FileNotFoundError:
        raise MapError(f"map file {p} not found") from None
    except OSError as exc:
        raise MapError(f"cannot read map file {p}: {exc.strerror or exc}") from None
    if len(data) > MAX_MAP_BYTES:
        raise MapError(f"map file {p} is larger than {MAX_MAP_BYTES >> 20} MiB (a map may have at most "
                       f"{MAX_MAP_CELLS:,} cells, 2048 x 2048)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(f"cannot read map file {p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if p.suffix == ".map" or text.lstrip().startswith("type "):
        return parse_movingai(text, str(p))
    return parse_text_grid(text, str(p))


def load_map(path: str | Path, *, cell_size_m: float = 1.0, inflation_m: float = 0.0,
             origin: GeoOrigin | None = None) -> GridMap:
    """Load a map file into a :class:`GridMap` (see :func:`load_occupancy` for formats)."""
    return make_grid(load_occupancy(path), cell_size_m=cell_size_m, inflation_m=inflation_m,
                     origin=origin, name=Path(path).stem)


def path_length(path: Sequence[Cell]) -> float:
    """Sum of step lengths in cells (1 straight, sqrt 2 diagonal)."""
    if len(path) < 2:
        return 0.0
    a = np.asarray(path, dtype=float)
    return float(np.hypot(*np.diff(a, axis=0).T).sum())


def validate_path(grid: GridMap, path: Sequence[Cell], start: Cell, goal: Cell) -> None:
    """Raise :class:`MapError` unless ``path`` is a legal start-to-goal walk on ``grid``."""
    if not path:
        raise MapError("path is empty")
    if tuple(path[0]) != tuple(start) or tuple(path[-1]) != tuple(goal):
        raise MapError(f"path runs {tuple(path[0])} -> {tuple(path[-1])}, not {start} -> {goal}")
    mask = grid.move_mask()
    for a, b in zip(path, path[1:]):
        if not grid.is_free((int(a[0]), int(a[1]))):
            raise MapError(f"path visits blocked cell {tuple(a)}")
        d = (int(b[0]) - int(a[0]), int(b[1]) - int(a[1]))
        matches = np.flatnonzero((MOVES[:, 0] == d[0]) & (MOVES[:, 1] == d[1]))
        if matches.size != 1:
            raise MapError(f"illegal step {tuple(a)} -> {tuple(b)}")
        if not mask[a[0], a[1], matches[0]]:
            raise MapError(f"step {tuple(a)} -> {tuple(b)} enters an obstacle or cuts a corner")
    if not grid.is_free((int(path[-1][0]), int(path[-1][1]))):
        raise MapError(f"path visits blocked cell {tuple(path[-1])}")


def parse_cell(text: str, what: str = "cell") -> Cell:
    """``"ROW,COL"`` -> (row, col); raises ValueError with a readable message."""
    parts = text.replace(" ", "").split(",")
    if len(parts) != 2:
        raise ParameterError(f"{what} must be ROW,COL, got {text!r}")
    try:
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise ParameterError(f"{what} must be two integers ROW,COL, got {text!r}") from None
