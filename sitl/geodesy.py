"""The emulator's own frames and geodesy (scalars, plain ``math``).

The emulator is a stand-in autopilot: it must not share frame code with the companion it checks,
or a frame bug there would shift the emulator's ground truth the same way and no end-to-end goal
check could see it. ``tests/test_layers.py`` cross-checks these functions against
:mod:`companion.planning.geo`.

* Angles are radians, wrapped to [-pi, pi) by :func:`wrap_pi`.
* Map cells ``(row, col)``: row 0 is the map's northern row; a cell's centre is
  ``north = (rows - row - 0.5) * cell``, ``east = (col + 0.5) * cell`` metres from the map's
  south-west corner (the mission file format, README "Mission files").
* Local NED (metres north, east, down) <-> WGS-84 latitude/longitude (degrees) and altitude
  (metres up): exact, through Earth-centred Earth-fixed coordinates; geodetic latitude from ECEF
  with Bowring's closed form plus one Newton-style refinement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.errors import ParameterError

_A = 6378137.0  # WGS-84 semi-major axis, m
_F = 1.0 / 298.257223563
_B = _A * (1.0 - _F)  # semi-minor axis, m
_E2 = _F * (2.0 - _F)  # first eccentricity squared
_EP2 = _E2 / (1.0 - _E2)  # second eccentricity squared


@dataclass(frozen=True, kw_only=True)
class GeoOrigin:
    """A WGS-84 position: latitude, longitude (degrees), altitude (metres up)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        if not -90.0 <= self.lat_deg <= 90.0:  # NaN fails too
            raise ParameterError(f"latitude {self.lat_deg} is outside -90..90 degrees")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ParameterError(f"longitude {self.lon_deg} is outside -180..180 degrees")


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi) (rad)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def cell_to_ned(row, col, rows: int, cell_size_m: float):
    """Cell centre(s) -> (north_m, east_m) from the map's south-west corner (scalars or arrays)."""
    north, east = (rows - np.asarray(row) - 0.5) * cell_size_m, (np.asarray(col) + 0.5) * cell_size_m
    return (float(north), float(east)) if np.ndim(north) == 0 else (north, east)


def _to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = _A / math.sqrt(1.0 - _E2 * math.sin(lat) ** 2)
    r = (n + alt_m) * math.cos(lat)
    return r * math.cos(lon), r * math.sin(lon), (n * (1.0 - _E2) + alt_m) * math.sin(lat)


def _from_ecef(x: float, y: float, z: float) -> tuple[float, float, float]:
    p = math.hypot(x, y)
    theta = math.atan2(z * _A, p * _B)
    lat = math.atan2(z + _EP2 * _B * math.sin(theta) ** 3, p - _E2 * _A * math.cos(theta) ** 3)
    for _ in range(2):  # Bowring's estimate is ~1e-10 rad near the surface; refine to float precision
        n = _A / math.sqrt(1.0 - _E2 * math.sin(lat) ** 2)
        lat = math.atan2(z + _E2 * n * math.sin(lat), p)
    n = _A / math.sqrt(1.0 - _E2 * math.sin(lat) ** 2)
    alt = p / math.cos(lat) - n if abs(lat) < math.radians(80.0) else z / math.sin(lat) - n * (1.0 - _E2)
    return math.degrees(lat), math.degrees(math.atan2(y, x)), alt


def _axes(origin: GeoOrigin) -> tuple[tuple[float, float, float], ...]:
    """Unit vectors north, east, down at ``origin`` in ECEF."""
    lat, lon = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return (-sl * co, -sl * so, cl), (-so, co, 0.0), (-cl * co, -cl * so, -sl)


def ned_to_geodetic(north_m: float, east_m: float, down_m: float, origin: GeoOrigin) -> tuple[float, float, float]:
    """Local NED metres from ``origin`` -> (lat_deg, lon_deg, alt_m)."""
    x0, y0, z0 = _to_ecef(origin.lat_deg, origin.lon_deg, origin.alt_m)
    n, e, d = _axes(origin)
    return _from_ecef(x0 + north_m * n[0] + east_m * e[0] + down_m * d[0],
                      y0 + north_m * n[1] + east_m * e[1] + down_m * d[1],
                      z0 + north_m * n[2] + east_m * e[2] + down_m * d[2])


def geodetic_to_ned(lat_deg: float, lon_deg: float, alt_m: float, origin: GeoOrigin) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m) -> local NED metres (north, east, down) from ``origin``."""
    x, y, z = _to_ecef(lat_deg, lon_deg, alt_m)
    x0, y0, z0 = _to_ecef(origin.lat_deg, origin.lon_deg, origin.alt_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    return tuple(a[0] * dx + a[1] * dy + a[2] * dz for a in _axes(origin))  # type: ignore[return-value]
