"""Waypoint plan -> MISSION_ITEM_INT items (pure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.errors import MissionFileError
from companion.mavlink.link import mavlink, new_parser
from companion.mission.items import (DO_CHANGE_SPEED, FRAME_GLOBAL_RELATIVE_ALT_INT, NAV_WAYPOINT, MissionItem,
                                     item_mismatch, mission_items)
from companion.planning.geo import GeoOrigin
from companion.planning.grid import make_grid
from companion.planning.waypoints import make_waypoints

ORIGIN = GeoOrigin(lat_deg=33.810313, lon_deg=-118.393867)


@pytest.fixture
def plan():
    occ = np.zeros((6, 6), dtype=bool)
    occ[2:4, 2:4] = True
    grid = make_grid(occ, cell_size_m=2.0, origin=ORIGIN)
    path = [(5, 0), (4, 0), (3, 0), (2, 0), (1, 0), (0, 1), (0, 2), (0, 3), (0, 4), (0, 5)]
    return make_waypoints(grid, path, depth_m=3.0)


def test_seq0_is_home_placeholder_then_speed_then_waypoints(plan):
    items = mission_items(plan.waypoints, cruise_speed_m_s=0.7, acceptance_radius_m=0.8)
    assert [it.seq for it in items] == list(range(len(items)))
    assert items[0].command == NAV_WAYPOINT and items[0].z == 0.0
    assert items[1].command == DO_CHANGE_SPEED and items[1].param2 == pytest.approx(0.7)
    assert len(items) == 2 + len(plan.waypoints)


def test_waypoints_are_global_relative_alt_with_negative_depth(plan):
    items = mission_items(plan.waypoints, cruise_speed_m_s=0.7, acceptance_radius_m=0.8)
    for it, wp in zip(items[2:], plan.waypoints):
        assert it.command == NAV_WAYPOINT
        assert it.frame == FRAME_GLOBAL_RELATIVE_ALT_INT == 6
        assert it.z == -3.0
        assert it.x == round(wp.lat * 1e7) and it.y == round(wp.lon * 1e7)
        assert it.param2 == 0.8
        assert math.isnan(it.param4)


def test_home_placeholder_sits_at_the_start(plan):
    items = mission_items(plan.waypoints, cruise_speed_m_s=0.7, acceptance_radius_m=0.8)
    assert (items[0].x, items[0].y) == (items[2].x, items[2].y)


def test_item_survives_mavlink_encoding(plan):
    item = mission_items(plan.waypoints, cruise_speed_m_s=0.7, acceptance_radius_m=0.8)[3]
    mav = mavlink.MAVLink(None, 1, 191)
    raw = bytes(item.to_message(1, 1).pack(mav))
    (msg,) = new_parser().parse_buffer(raw)
    back = MissionItem.from_message(msg)
    assert item_mismatch(item, back) is None
    assert math.isnan(back.param4)


def test_mismatch_names_the_field():
    a = MissionItem(seq=2, command=NAV_WAYPOINT, x=100, y=200, z=-3.0, param2=0.5)
    assert item_mismatch(a, MissionItem(seq=2, command=NAV_WAYPOINT, x=100, y=200, z=-2.0, param2=0.5)).count("z")
    assert "position" in item_mismatch(a, MissionItem(seq=2, command=NAV_WAYPOINT, x=150, y=200, z=-3.0, param2=0.5))
    assert item_mismatch(a, MissionItem(seq=2, command=NAV_WAYPOINT, x=101, y=200, z=-3.0 + 1e-5, param2=0.5)) is None


def test_waypoints_without_geodetic_position_are_refused():
    grid = make_grid(np.zeros((3, 3), dtype=bool))
    wps = make_waypoints(grid, [(2, 0), (1, 1), (0, 2)], depth_m=1.0)
    with pytest.raises(MissionFileError, match="origin"):
        mission_items(wps.waypoints, cruise_speed_m_s=1.0, acceptance_radius_m=0.5)


def test_bad_speed_is_refused(plan):
    with pytest.raises(MissionFileError, match="cruise speed"):
        mission_items(plan.waypoints, cruise_speed_m_s=0.0, acceptance_radius_m=0.5)
