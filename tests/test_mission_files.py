"""QGC WPL 110 and QGroundControl .plan export, read back."""

from __future__ import annotations

import json
import math

import pytest

from companion.errors import MissionFileError
from companion.mission.files import (from_plan, from_wpl, read_plan, read_wpl, to_plan, to_wpl, write_plan,
                                     write_wpl)
from companion.mission.items import NAV_WAYPOINT, item_mismatch, mission_items


class _Wp:
    def __init__(self, lat, lon, depth_m):
        self.lat, self.lon, self.depth_m = lat, lon, depth_m


ITEMS = mission_items([_Wp(33.8103131, -118.3938671, 2.0), _Wp(33.8104567, -118.3937001, 2.5),
                       _Wp(33.8105001, -118.3936123, 2.5)], cruise_speed_m_s=0.8, acceptance_radius_m=0.5)


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert item_mismatch(x, y) is None
        assert (x.x, x.y, x.frame, x.command) == (y.x, y.y, y.frame, y.command)
        for name in ("param1", "param2", "param3", "param4", "z"):
            u, v = getattr(x, name), getattr(y, name)
            assert (math.isnan(u) and math.isnan(v)) or u == pytest.approx(v, abs=1e-9)


def test_wpl_round_trip(tmp_path):
    write_wpl(tmp_path / "m.waypoints", ITEMS)
    _same(ITEMS, read_wpl(tmp_path / "m.waypoints"))


def test_wpl_layout_is_tab_separated_with_header():
    lines = to_wpl(ITEMS).splitlines()
    assert lines[0] == "QGC WPL 110"
    fields = lines[3].split("\t")
    assert len(fields) == 12
    assert fields[:4] == ["2", "0", "6", str(NAV_WAYPOINT)]
    assert float(fields[8]) == pytest.approx(33.8103131)
    assert float(fields[10]) == -2.0


def test_plan_round_trip(tmp_path):
    write_plan(tmp_path / "m.plan", ITEMS, cruise_speed_m_s=0.8)
    _same(ITEMS, read_plan(tmp_path / "m.plan"))


def test_plan_is_strict_json_with_null_for_nan(tmp_path):
    write_plan(tmp_path / "m.plan", ITEMS)
    data = json.loads((tmp_path / "m.plan").read_text())
    assert data["fileType"] == "Plan" and data["mission"]["version"] == 2
    assert data["mission"]["plannedHomePosition"][:2] == pytest.approx([33.8103131, -118.3938671])
    wp = data["mission"]["items"][1]
    assert wp["type"] == "SimpleItem" and wp["params"][3] is None and wp["params"][6] == -2.0
    assert len(data["mission"]["items"]) == len(ITEMS) - 1


def test_wpl_reader_names_the_bad_line():
    text = to_wpl(ITEMS).replace("\t6\t16\t", "\tsix\t16\t", 1)
    with pytest.raises(MissionFileError, match="line 4"):
        from_wpl(text)


def test_wpl_reader_refuses_other_formats():
    with pytest.raises(MissionFileError, match="QGC WPL"):
        from_wpl("hello\n")


def test_plan_reader_refuses_non_plans():
    with pytest.raises(MissionFileError, match="fileType"):
        from_plan({"fileType": "Mission"})
    data = to_plan(ITEMS)
    data["mission"]["items"][0]["type"] = "ComplexItem"
    with pytest.raises(MissionFileError, match="SimpleItem"):
        from_plan(data)


def test_companion_plan_exports_both_files(tmp_path):
    from cli_harness import run_cli
    from conftest import MISSIONS, REPO

    wpl, plan = tmp_path / "m.waypoints", tmp_path / "m.plan"
    r = run_cli("plan", str(MISSIONS / "simple-20.toml"), "--algorithm", "astar", "--export-waypoints", str(wpl),
                "--export-plan", str(plan), cwd=REPO)
    assert r.returncode == 0, r.stderr
    a, b = read_wpl(wpl), read_plan(plan)
    _same(a, b)
    assert a[1].command == 178 and a[1].param2 == pytest.approx(0.8)  # the mission's cruise speed
    assert all(it.z == -2.0 for it in a[2:])  # cruise depth 2 m -> altitude -2 m


def test_export_needs_a_mission_with_an_origin(tmp_path):
    from cli_harness import run_cli
    from conftest import MISSIONS, REPO

    r = run_cli("plan", "--map", str(MISSIONS / "maps" / "simple-20.txt"), "--start", "19,0", "--goal", "0,19",
                "--algorithm", "astar", "--export-plan", str(tmp_path / "x.plan"), cwd=REPO)
    assert r.returncode == 2 and "MISSION" in r.stderr and len(r.stderr.strip().splitlines()) == 1
