"""Conversions between grid cells, the local NED frame and WGS-84 latitude/longitude.

Frames and conventions (used everywhere in the project):

* **Cells** are ``(row, col)`` integer indices; row 0 is the northern row of the map (the first
  line of a text map file), col 0 the western column.
* **Local NED** is metres north, east and down of the map's geodetic origin, which is the
  **south-west corner** of the map at the water surface. A cell's centre is at
  ``north = (rows - row - 0.5) * cell_size_m`` and ``east = (col + 0.5) * cell_size_m``.
* **Geodetic** is WGS-84 latitude/longitude in degrees, altitude in metres up from the origin's
  surface (so altitude = -depth, as ArduSub reports relative altitude under water).

NED <-> geodetic goes through ECEF on the WGS-84 ellipsoid (exact, not a flat-earth
approximation), so the round trip is far below 1 cm within 5 km of the origin.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.errors import ParameterError

WGS84_A = 6378137.0  # semi-major axis, m
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared


@dataclass(frozen=True, kw_only=True)
class GeoOrigin:
    """Geodetic origin of the local NED frame (degrees, metres up)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat_deg <= 90.0) or not np.isfinite(self.lat_deg):
            raise ParameterError(f"origin latitude {self.lat_deg} is outside -90..90 degrees")
        if not (-180.0 <= self.lon_deg <= 180.0) or not np.isfinite(self.lon_deg):
            raise ParameterError(f"origin longitude {self.lon_deg} is outside -180..180 degrees")


def _geodetic_to_ecef(lat_deg: Any, lon_deg: Any, alt_m: Any) -> tuple[Any, Any, Any]:
    lat = np.radians(lat_deg)
    lon = np.radians(lon_deg)
    sin_lat = np.sin(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    r_cos_lat = (n + alt_m) * np.cos(lat)
    x = r_cos_lat * np.cos(lon)
    y = r_cos_lat * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + alt_m) * sin_lat
    return x, y, z


def _ecef_to_geodetic(x: Any, y: Any, z: Any) -> tuple[Any, Any, Any]:
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    # Fixed-point iteration on latitude; 5 rounds converge to well below a micrometre near the
    # surface, which is all this project needs.
    for _ in range(5):
        sin_lat = np.sin(lat)
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
        alt = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
    sin_lat = np.sin(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    alt = p / np.cos(lat) - n
    return np.degrees(lat), np.degrees(lon), alt


def _rotation_ecef_to_ned(origin: GeoOrigin) -> np.ndarray:
    lat = np.radians(origin.lat_deg)
    lon = np.radians(origin.lon_deg)
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    return np.array(
        [
            [-sl * co, -sl * so, cl],
            [-so, co, 0.0],
            [-cl * co, -cl * so, -sl],
        ]
    )


@functools.lru_cache(maxsize=64)
def _origin_frame(origin: GeoOrigin) -> tuple[tuple[Any, Any, Any], np.ndarray]:
    """The origin's ECEF position and its ECEF -> NED rotation (read-only): the same values on
    every call, so computed once per origin (a companion converts every position fix; a
    :class:`GeoOrigin` is frozen, hence a cache key)."""
    r = _rotation_ecef_to_ned(origin)
    r.setflags(write=False)
    return _geodetic_to_ecef(origin.lat_deg, origin.lon_deg, origin.alt_m), r


def _is_point(a: Any, b: Any, c: Any) -> bool:
    """All three Python (or numpy float64) floats: one point, converted on numpy scalars instead
    of 0-d arrays (the same ufunc loops and IEEE operations, without the array overhead)."""
    return isinstance(a, float) and isinstance(b, float) and isinstance(c, float)


def ned_to_geodetic(north_m: Any, east_m: Any, down_m: Any, origin: GeoOrigin) -> tuple[Any, Any, Any]:
    """Local NED metres -> (lat_deg, lon_deg, alt_m). Accepts scalars or arrays."""
    (x0, y0, z0), r = _origin_frame(origin)
    if _is_point(north_m, east_m, down_m):
        # What tensordot does for one point (r.T, the view, @ ned as a 3x1 product) without its
        # reshaping; a C-ordered copy of r.T could take another BLAS path and round differently.
        d = np.dot(r.T, np.array([north_m, east_m, down_m]).reshape(3, 1)).reshape(3)
        lat, lon, alt = _ecef_to_geodetic(x0 + d[0], y0 + d[1], z0 + d[2])
        return float(lat), float(lon), float(alt)
    ned = np.stack(np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (north_m, east_m, down_m))))
    d = np.tensordot(r.T, ned, axes=1)
    lat, lon, alt = _ecef_to_geodetic(x0 + d[0], y0 + d[1], z0 + d[2])
    if np.ndim(lat) == 0:
        return float(lat), float(lon), float(alt)
    return lat, lon, alt


def geodetic_to_ned(lat_deg: Any, lon_deg: Any, alt_m: Any, origin: GeoOrigin) -> tuple[Any, Any, Any]:
    """(lat_deg, lon_deg, alt_m) -> local NED metres (north, east, down). Scalars or arrays."""
    (x0, y0, z0), r = _origin_frame(origin)
    point = _is_point(lat_deg, lon_deg, alt_m)
    if point:
        x, y, z = _geodetic_to_ecef(lat_deg, lon_deg, alt_m)
    else:
        x, y, z = _geodetic_to_ecef(np.asarray(lat_deg, float), np.asarray(lon_deg, float), np.asarray(alt_m, float))
    if point or (np.ndim(x) == 0 and np.ndim(y) == 0 and np.ndim(z) == 0):
        # One point: what tensordot does for it (R @ d as a 3x1 product), without its reshaping.
        n, e, d = np.dot(r, np.array([x - x0, y - y0, z - z0]).reshape(3, 1)).ravel().tolist()
        return n, e, d
    ned = np.tensordot(r, np.stack(np.broadcast_arrays(x - x0, y - y0, z - z0)), axes=1)
    return ned[0], ned[1], ned[2]


def cell_to_ned(row: Any, col: Any, rows: int, cell_size_m: float) -> tuple[Any, Any]:
    """Cell centre -> (north_m, east_m) in the map's local frame (origin: south-west corner)."""
    north = (rows - np.asarray(row, float) - 0.5) * cell_size_m
    east = (np.asarray(col, float) + 0.5) * cell_size_m
    if np.ndim(north) == 0:
        return float(north), float(east)
    return north, east


def ned_to_cell(north_m: Any, east_m: Any, rows: int, cell_size_m: float) -> tuple[Any, Any]:
    """(north_m, east_m) -> the (row, col) of the cell containing that point (may be off-map)."""
    row = rows - 1 - np.floor(np.asarray(north_m, float) / cell_size_m)
    col = np.floor(np.asarray(east_m, float) / cell_size_m)
    if np.ndim(row) == 0:
        return int(row), int(col)
    return row.astype(int), col.astype(int)
