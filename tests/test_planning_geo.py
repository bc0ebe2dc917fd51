"""Cells <-> local NED <-> WGS-84 conversions."""

from __future__ import annotations

import numpy as np
import pytest

from companion.planning.geo import GeoOrigin, cell_to_ned, geodetic_to_ned, ned_to_cell, ned_to_geodetic

HOME = GeoOrigin(lat_deg=33.810313, lon_deg=-118.393867)


def test_round_trip_below_one_centimetre_within_5_km(rng):
    n = rng.uniform(-5000, 5000, 500)
    e = rng.uniform(-5000, 5000, 500)
    d = rng.uniform(0, 100, 500)
    lat, lon, alt = ned_to_geodetic(n, e, d, HOME)
    n2, e2, d2 = geodetic_to_ned(lat, lon, alt, HOME)
    err = np.sqrt((n2 - n) ** 2 + (e2 - e) ** 2 + (d2 - d) ** 2)
    assert err.max() < 0.01


def test_directions_and_altitude_sign():
    lat, lon, alt = ned_to_geodetic(1000.0, 0.0, 2.0, HOME)
    assert lat > HOME.lat_deg and lon == pytest.approx(HOME.lon_deg, abs=1e-9)
    assert lat - HOME.lat_deg == pytest.approx(1000.0 / 111_000, rel=0.01)  # ~111 km per degree
    # The NED plane is tangent at the origin: 1 km out it lies d^2 / 2R = 7.8 cm above the ellipsoid.
    assert alt == pytest.approx(-2.0 + 1000.0**2 / (2 * 6_371_000), abs=2e-3)
    assert ned_to_geodetic(0.0, 0.0, 2.0, HOME)[2] == pytest.approx(-2.0, abs=1e-6)  # altitude = -depth
    _, lon_e, _ = ned_to_geodetic(0.0, 1000.0, 0.0, HOME)
    assert lon_e > HOME.lon_deg


def test_origin_is_the_geodetic_origin():
    assert ned_to_geodetic(0.0, 0.0, 0.0, HOME) == pytest.approx((HOME.lat_deg, HOME.lon_deg, 0.0), abs=1e-9)


def test_cell_centres_in_ned():
    # Row 0 is the northern row; the origin is the south-west corner.
    assert cell_to_ned(19, 0, rows=20, cell_size_m=1.0) == (0.5, 0.5)
    assert cell_to_ned(0, 19, rows=20, cell_size_m=1.0) == (19.5, 19.5)
    assert cell_to_ned(12, 2, rows=25, cell_size_m=0.5) == (6.25, 1.25)


def test_cell_ned_round_trip_everywhere():
    rows, cols, size = 25, 50, 0.5
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    n, e = cell_to_ned(r.ravel(), c.ravel(), rows, size)
    r2, c2 = ned_to_cell(n, e, rows, size)
    assert (r2 == r.ravel()).all() and (c2 == c.ravel()).all()
    # Any point inside the cell maps back to it, not only the centre.
    assert ned_to_cell(6.01, 1.49, rows, size) == (12, 2)


def test_bad_origin_rejected():
    with pytest.raises(ValueError, match="latitude"):
        GeoOrigin(lat_deg=91.0, lon_deg=0.0)


def test_one_point_converts_as_a_one_point_array(rng):
    # The companion converts every position fix one at a time (a fast path without tensordot's
    # reshaping): the same numbers, bit for bit, as the general path gives for that one point.
    origin = GeoOrigin(lat_deg=33.81, lon_deg=-118.39, alt_m=0.0)
    for _ in range(300):
        lat, lon = origin.lat_deg + rng.normal(0.0, 1e-3), origin.lon_deg + rng.normal(0.0, 1e-3)
        alt = rng.uniform(-30.0, 0.0)
        n, e, d = geodetic_to_ned(np.array([lat]), np.array([lon]), np.array([alt]), origin)
        assert geodetic_to_ned(lat, lon, alt, origin) == (n[0], e[0], d[0])


def test_one_point_gives_the_floats_of_the_array_path(rng):
    # Python floats take the scalar path; 0-d arrays the general one: bit for bit the same.
    for n, e, d in zip(rng.uniform(-5000, 5000, 300), rng.uniform(-5000, 5000, 300), rng.uniform(-50, 100, 300)):
        n, e, d = float(n), float(e), float(d)
        point = ned_to_geodetic(n, e, d, HOME)
        assert point == ned_to_geodetic(np.asarray(n), np.asarray(e), np.asarray(d), HOME)
        lat, lon, alt = point
        assert geodetic_to_ned(lat, lon, alt, HOME) == geodetic_to_ned(np.asarray(lat), np.asarray(lon),
                                                                        np.asarray(alt), HOME)
