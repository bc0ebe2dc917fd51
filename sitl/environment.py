"""The water around the vehicle: ocean current process, constants, seabed, and the obstacle world.

Current (Fossen 2011 ch. 8; uuv_simulator's GaussMarkovProcess with the noise scaled by sqrt(h)):
per axis V <- V - mu (V - mean) h + sigma sqrt(h) N(0, 1), mu = 1 / time constant and
sigma = std sqrt(2 mu), so ``current_std_m_s`` is the stationary standard deviation around the
mean. Horizontal axes only unless ``current_vertical``.

World: the mission map's raw obstacles (2-D, full water column) in the map's local NED frame
(origin = the map's south-west corner at the surface, see companion/planning/geo.py). Outside the
map there are no obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.planning.grid import GridMap
from sitl.errors import SimulationError
from sitl.kernel import njit

SURFACE_PRESSURE_PA = 101325.0


@dataclass(frozen=True, kw_only=True)
class EnvironmentParams:
    """Water and current parameters (SI units; current in NED m/s)."""

    current_mean_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    current_std_m_s: float = 0.02
    current_time_constant_s: float = 120.0
    current_vertical: bool = False
    seabed_depth_m: float = 50.0
    water_density_kg_m3: float = 1025.0
    gravity_m_s2: float = 9.81
    water_temperature_c: float = 15.0

    def __post_init__(self) -> None:
        if len(self.current_mean_ned_m_s) != 3 or not all(math.isfinite(x) for x in self.current_mean_ned_m_s):
            raise SimulationError(f"current mean must be 3 finite NED components, got {self.current_mean_ned_m_s!r}")
        if not (self.current_std_m_s >= 0 and math.isfinite(self.current_std_m_s)):
            raise SimulationError(f"current std must be >= 0 m/s, got {self.current_std_m_s}")
        if not self.current_time_constant_s > 0:
            raise SimulationError(f"current time constant must be > 0 s, got {self.current_time_constant_s}")
        if not self.seabed_depth_m > 0:
            raise SimulationError(f"seabed depth must be > 0 m, got {self.seabed_depth_m}")
        if not (self.water_density_kg_m3 > 0 and self.gravity_m_s2 > 0):
            raise SimulationError("water density and gravity must be positive")


class CurrentProcess:
    """First-order Gauss-Markov ocean current (NED, m/s); randomness from an injected generator."""

    def __init__(self, env: EnvironmentParams, rng: np.random.Generator) -> None:
        self.mean = np.asarray(env.current_mean_ned_m_s, dtype=float)
        self._mean_list = self.mean.tolist()
        self.mu = 1.0 / env.current_time_constant_s
        self.sigma = env.current_std_m_s * math.sqrt(2.0 * self.mu)
        self.axes = 3 if env.current_vertical else 2
        self.rng = rng
        self.value = self.mean.copy()

    def step(self, h_s: float) -> np.ndarray:
        """Advance by ``h_s`` seconds (Euler-Maruyama); returns the new current (a fresh array)."""
        # Python floats, the same operations as the numpy expression
        # v[:k] += -mu (v[:k] - mean[:k]) h + (sigma sqrt(h)) noise, a few times faster for 3 axes.
        v = self.value.tolist()
        mean = self._mean_list
        k = self.axes
        mu = self.mu
        if self.sigma > 0.0:
            s = self.sigma * math.sqrt(h_s)
            noise = self.rng.standard_normal(k).tolist()
            for i in range(k):
                v[i] += -mu * (v[i] - mean[i]) * h_s + s * noise[i]
        else:
            for i in range(k):
                v[i] += -mu * (v[i] - mean[i]) * h_s
        self.value = np.array(v)
        return self.value


class World:
    """Obstacles of a :class:`GridMap` for clearance and collision queries (local NED metres).

    ``clearance_m`` is the exact distance from a point to the nearest raw obstacle cell *square*
    (0 inside one): a compiled search in rings of cells around the point (:func:`grid_clearance`,
    ~1 us; a KD-tree query cost ~30 us); a per-cell lower bound (from a Euclidean distance
    transform) lets callers skip the exact query far from obstacles (:meth:`clearance_lower_bound_m`).
    """

    def __init__(self, grid: GridMap | None, cell_size_m: float | None = None, *, unknown=None) -> None:
        """``unknown``: a :class:`sitl.world_unknown.UnknownWorld` whose obstacles count as the
        map's do (the ones the companion's map lacks)."""
        self.grid = grid
        self.unknown = unknown if unknown is not None and unknown.has_obstacles else None
        self.cell_size_m = float(cell_size_m if cell_size_m is not None else (grid.cell_size_m if grid else 1.0))
        if not self.cell_size_m > 0:
            raise SimulationError(f"world cell size must be positive, got {self.cell_size_m}")
        self._occ = None
        self._lower_bound = None
        if grid is None or not grid.occupied.any():
            return
        occ = grid.occupied
        self.rows, self.cols = occ.shape
        s = self.cell_size_m
        self._occ = np.ascontiguousarray(occ, dtype=np.uint8)
        # scipy is imported only for a world with obstacles: it is most of the emulator's start-up time.
        from scipy import ndimage
        # Distance (m) between cell centres to the nearest obstacle centre; any point of a cell is
        # then at least (that - sqrt 2 * s) from the nearest obstacle square (half a diagonal for
        # the point, half for the square).
        edt = ndimage.distance_transform_edt(~occ) * s
        self._lower_bound = np.maximum(edt - math.sqrt(2.0) * s, 0.0)
        self._lower_bound[occ] = 0.0

    @property
    def has_obstacles(self) -> bool:
        return self._occ is not None or self.unknown is not None

    def clearance_lower_bound_m(self, north_m: float, east_m: float) -> float:
        """A cheap lower bound on :meth:`clearance_m` (inf without obstacles; off-map: exact)."""
        if self.unknown is not None:
            return self.clearance_m(north_m, east_m)
        if self._lower_bound is None:
            return math.inf
        s = self.cell_size_m
        row = self.rows - 1 - int(math.floor(north_m / s))
        col = int(math.floor(east_m / s))
        if 0 <= row < self.rows and 0 <= col < self.cols:
            return float(self._lower_bound[row, col])
        return self.clearance_m(north_m, east_m)

    def clearance_m(self, north_m: float, east_m: float) -> float:
        """Metres from (north, east) to the nearest raw obstacle cell square or unknown obstacle
        (inf without obstacles)."""
        mapped = math.inf if self._occ is None else grid_clearance(self._occ, self.cell_size_m, float(north_m),
                                                                    float(east_m))
        if self.unknown is None:
            return mapped
        return min(mapped, self.unknown.clearance_m(float(north_m), float(east_m)))

    def collides(self, north_m: float, east_m: float, radius_m: float) -> bool:
        """True when a disc of ``radius_m`` at (north, east) overlaps an obstacle cell."""
        return self.clearance_m(north_m, east_m) < radius_m


@njit(cache=True)
def grid_clearance(occ, s, north, east):  # pragma: no cover - compiled
    """Exact distance (m) from (north, east) to the nearest occupied cell square of ``occ``
    (rows x cols, row 0 = north edge, cell size ``s``; frames as :func:`sitl.geodesy.cell_to_ned`),
    0 inside one, inf without any. Cells are visited in square rings around the point's cell; a
    cell k rings out is at least (k - 1) s away, so the search stops once that exceeds the best
    found (one ring of margin against rounding at cell edges)."""
    rows, cols = occ.shape
    half = 0.5 * s
    pr = rows - 1 - int(math.floor(north / s))
    pc = int(math.floor(east / s))
    k_max = max(abs(pr) + rows, abs(pc) + cols) + 2
    best = math.inf
    for k in range(k_max):
        if (k - 2) * s > best:
            break
        r0, r1 = pr - k, pr + k
        for r in range(max(r0, 0), min(r1, rows - 1) + 1):
            edge_row = r == r0 or r == r1
            step = 1 if edge_row else 2 * k
            c = pc - k
            while c <= pc + k:
                if 0 <= c < cols and occ[r, c]:
                    dn = abs((rows - r - 0.5) * s - north) - half
                    de = abs((c + 0.5) * s - east) - half
                    dn = dn if dn > 0.0 else 0.0
                    de = de if de > 0.0 else 0.0
                    d = math.sqrt(dn * dn + de * de)
                    if d < best:
                        best = d
                if k == 0:
                    break
                c += step
    return best
