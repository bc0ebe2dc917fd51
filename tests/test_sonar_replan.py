"""Replanning in flight (issue 25): the wall mission flown with the emulated Ping360 reaches the
goal with no collision after at least one replan; without the sonar the same flight hits the wall.
In lockstep with the in-process emulator; the pings cross real loopback UDP."""

from __future__ import annotations


import numpy as np
import pytest
from exec_harness import Lockstep, distance_ne, route_for
from sitl_harness import REPO

from companion.errors import PlanningError
from companion.mission.spec import load_mission
from companion.executors.base import ExecutorSettings
from companion.executors.guided import GuidedExecutor
from companion.executors.replan import Replanner, ReplanningAuto, ReplanningGuided, ReplanSettings, path_ahead
from companion.perception.ping360_client import Ping360Client, ScanSettings
from sitl.sonar.udp import SonarUdp

WALL = "missions/unknown-wall.toml"
SCAN = ScanSettings(range_m=15.0, sector_deg=120.0, step_grad=4, number_of_samples=400, gain_setting=1)


def fly(mission: str, *, sonar: bool, execute: str = "guided", replan: ReplanSettings = ReplanSettings(),
        max_s: float = 240.0, seed: int = 1, relay=None, log=None, recorder=None):
    route, spec = route_for(mission, auto_items=execute == "auto")
    ls = Lockstep(mission, seed=seed)
    ls.origin = spec.origin
    kw = dict(plan=lambda st: route, mission_origin=spec.origin, link_alive=ls.link_alive,
              settings=ExecutorSettings(mission_timeout_s=max_s), log=log)
    client = None
    if sonar:
        dev = SonarUdp(ls.emu, ("127.0.0.1", 0), seed=seed)
        ls.emu.devices.append(dev)
        address = dev.address
        if relay is not None:  # faults between the device and the client
            relay = relay(dev.address)
            ls.emu.devices.append(relay)
            address = relay.address
        client = Ping360Client(address, SCAN)
        cls = ReplanningGuided if execute == "guided" else ReplanningAuto
        ex = cls(ls.state, mission=spec, sonar=client, replan=replan, recorder=recorder, **kw)
    else:
        ex = GuidedExecutor(ls.state, **kw)
    ls.start(ex)
    ls.run(max_s + 20.0)
    if client is not None:
        client.close()
        dev.close()
    return ex, ls, route


def test_the_wall_mission_with_the_sonar_replans_round_the_wall_and_reaches_the_goal():
    ex, ls, route = fly(WALL, sonar=True)
    s = ls.emu.summary()
    assert ex.outcome is not None and ex.outcome.success, ex.outcome
    assert distance_ne((ls.state.north_m, ls.state.east_m), route.goal_ned) < 1.0
    assert s["collisions"] == 0 and s["dangerous_passes"] == 0, s["events"]
    assert ex.stats.replans >= 1 and "ahead" in ex.stats.reasons[0]
    assert ls.emu.devices[0].device.pings > 100


def test_the_same_mission_without_the_sonar_hits_the_wall():
    ex, ls, _ = fly(WALL, sonar=False, max_s=120.0)
    s = ls.emu.summary()
    assert s["collisions"] >= 1
    hit = next(ev for ev in s["events"] if ev["kind"] == "collision")
    assert abs(hit["east_m"] - 20.0) < 1.0


def test_a_right_map_is_never_replanned():
    ex, ls, route = fly("missions/scene-2.toml", sonar=True, max_s=120.0)
    assert ex.outcome.success and ex.stats.replans == 0
    assert ls.emu.summary()["collisions"] == 0


def test_path_ahead_samples_the_polyline_from_the_vehicles_projection():
    pts, ahead = path_ahead(np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0]]), 1.0, 4.0, 8.0, 0.5)
    assert pts[0] == pytest.approx((0.0, 4.0)) and ahead[-1] == pytest.approx(8.0)
    assert pts[-1] == pytest.approx((2.0, 10.0))


class FaultyRelay:
    """A UDP relay between the sonar and the client, stepped by the emulator after the sonar: from
    ``cut_s`` on every 5th ping is cut short and every 7th has a byte flipped; from ``silence_s[0]``
    to ``silence_s[1]`` (vehicle time) nothing gets through."""

    def __init__(self, device_address, *, cut_s: float = 5.0, silence_s: tuple[float, float] = (22.0, 30.0)) -> None:
        import socket

        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.front.setblocking(False)
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect(device_address)
        self.back.setblocking(False)
        self.client = None
        self.cut_s, self.silence_s = cut_s, silence_s
        self.n = self.cut = self.flipped = self.dropped = 0

    @property
    def address(self):
        return self.front.getsockname()

    def step(self, emu) -> None:
        for _ in range(16):
            try:
                data, self.client = self.front.recvfrom(65535)
            except BlockingIOError:
                break
            self.back.send(data)
        for _ in range(16):
            try:
                data = bytearray(self.back.recv(65535))
            except BlockingIOError:
                break
            t = emu.time_s
            if self.silence_s[0] <= t < self.silence_s[1]:
                self.dropped += 1
                continue
            self.n += 1
            if t >= self.cut_s and self.n % 5 == 0:
                data = data[: len(data) // 2]
                self.cut += 1
            elif t >= self.cut_s and self.n % 7 == 0:
                data[len(data) // 2] ^= 0x5A
                self.flipped += 1
            self.front.sendto(bytes(data), self.client)


def test_bad_sonar_data_is_said_a_silence_holds_the_vehicle_and_the_flight_goes_on():
    lines: list[tuple[str, str, bool]] = []
    relays = []

    def relay(address):
        relays.append(FaultyRelay(address))
        return relays[-1]

    ex, ls, route = fly(WALL, sonar=True, relay=relay, log=lambda text, level, gcs: lines.append((text, level, gcs)))
    r = relays[0]
    assert r.cut > 10 and r.flipped > 10 and r.dropped > 50
    assert ex.outcome.success, ex.outcome
    assert ls.emu.summary()["collisions"] == 0
    warnings = [t for t, level, gcs in lines if level == "warning" and gcs]
    assert any("bad frame" in t for t in warnings)
    assert any("sonar silent" in t and "holding position" in t for t in warnings)
    assert any(t == "sonar back: flying on" for t, _, _ in lines)
    assert ex.stats.holds >= 1


def test_companion_run_with_sonar_flies_the_wall_mission_through_real_processes():
    """`companion-sitl --sonar` and the companion's --sonar (as `companion bench missions` flies
    a mission whose map lacks obstacles): processes, loopback UDP, wall clock at 5x."""
    from lab.bench.missions import fly as bench_fly

    row = bench_fly(str(REPO / WALL), "guided", 1, (0.0, 0.0), timeout_s=200.0)
    assert row["success"], row
    assert (row["collisions"], row["dangerous_passes"]) == (0, 0), row


@pytest.mark.parametrize("tables, words", [
    ({"replan": {"planner": "dijkstra"}}, "replan planner must be one of mission, astar, dstar-lite"),
    ({"replan": {"look_ahead": 5}}, "unknown key 'look_ahead'"),
    ({"sonar": {"range_m": 80}}, "sonar range must be 0.75..50 m"),
    ({"sonar": {"threshold": 300}}, "threshold must be an integer 1..255"),
])
def test_bad_sonar_or_replan_tables_are_one_clear_error(tables, words):
    from companion.errors import MissionFileError
    from companion.executors.replan import replan_settings
    from companion.perception.ping360_client import scan_settings

    with pytest.raises(MissionFileError, match=words.replace(".", r"\.")):
        scan_settings(tables.get("sonar", {}))
        replan_settings(tables.get("replan", {}), tables.get("sonar", {}))


def test_a_bad_sonar_address_is_a_usage_error():
    from companion.errors import UsageError
    from companion.perception.ping360_client import parse_sonar_address

    assert parse_sonar_address("12345") == ("127.0.0.1", 12345)
    assert parse_sonar_address("udp:192.168.2.2:9092") == ("192.168.2.2", 9092)
    with pytest.raises(UsageError, match="expected HOST:PORT or PORT"):
        parse_sonar_address("ping360")


def test_what_the_sonar_saw_is_in_the_mcap_log(tmp_path):
    """Raw pings, echo points (foxglove.PointCloud) and the grid (foxglove.Grid) in the log, each
    message valid against its stored schema (strictly), the schemas readable by Foxglove."""
    import base64
    import json

    from mcap.reader import make_reader
    from schema_check import validator

    from companion.recording.reader import open_log
    from companion.recording.recorder import Recorder
    from companion.recording.schemas import check_foxglove_compatible

    with Recorder(tmp_path, background_flush=False) as rec:
        ex, ls, _ = fly(WALL, sonar=True, recorder=rec)
    assert ex.outcome.success
    log = open_log(rec.path)
    channels = log.channels()
    assert channels["/sonar/ping"].schema_name == "companion.SonarPing"
    assert channels["/sonar/points"].schema_name == "foxglove.PointCloud"
    assert channels["/sonar/grid"].schema_name == "foxglove.Grid"
    assert channels["/sonar/ping"].count > 300  # every ping placed (~10 a second of vehicle time)

    with open(rec.path, "rb") as f:
        schemas = {s.name: json.loads(s.data) for s in make_reader(f).get_summary().schemas.values()}
    for name in ("companion.SonarPing", "foxglove.PointCloud", "foxglove.Grid"):
        assert check_foxglove_compatible(schemas[name]) == [], name
    for topic in ("/sonar/ping", "/sonar/points", "/sonar/grid"):
        v = validator(schemas[channels[topic].schema_name])
        for m in list(log.iter_messages([topic]))[:50]:
            v.validate(m.json())
    grids = list(log.iter_messages(["/sonar/grid"]))
    g = grids[-1].json()
    cells = np.frombuffer(base64.b64decode(g["data"]), dtype=np.uint8).reshape(-1, g["column_count"])[::-1]
    assert cells.shape == (60, 80)
    assert (cells[20:40, 39:41] > 50).sum() > 10  # the wall (north 10-20 m, east 19.7-20.3 m) as seen
    points = [m.json() for m in log.iter_messages(["/sonar/points"])]
    xyz = np.concatenate([np.frombuffer(base64.b64decode(p["data"]), dtype=np.float32).reshape(-1, 3) for p in points])
    near_wall = (np.abs(xyz[:, 1] - 19.7) < 0.6) & (xyz[:, 0] > 9.5) & (xyz[:, 0] < 20.5)
    assert near_wall.sum() > 20


def test_a_wall_across_the_whole_pool_is_searched_along_never_hit(tmp_path):
    """The unmapped wall spans the whole pool: unseen water counts as open, so the vehicle follows
    the wall looking for a way round as it sees more of it; never into it. The mission ends at its
    timeout, failed."""
    text = (REPO / WALL).read_text().replace('map = "maps/', f'map = "{REPO}/missions/maps/')
    text = text.replace("size_north_m = 10.0          # from north 10 m to north 20 m", "size_north_m = 40.0")
    p = tmp_path / "closed.toml"
    p.write_text(text)
    ex, ls, _ = fly(str(p), sonar=True, max_s=90.0)
    assert ls.emu.summary()["collisions"] == 0
    assert not ex.outcome.success and "not finished" in ex.outcome.reason
    assert ex.stats.replans >= 3 and ls.state.east_m < 19.7 - 0.37


def test_when_the_sensed_obstacles_close_every_way_the_replanner_says_so():
    spec = load_mission(WALL)
    r = Replanner(spec, ReplanSettings(planner="astar"))
    sensed = np.zeros((spec.rows, spec.cols), dtype=bool)
    sensed[:, 39] = True  # a wall the sonar saw from edge to edge at east 19.5-20 m
    with pytest.raises(PlanningError, match="not reachable"):
        r.plan(15.25, 10.0, sensed, spec.goal, spec.cruise_depth_m)
    sensed[:4, 39] = False  # a gap at the north edge: a way round it
    _, wp, _ = r.plan(15.25, 10.0, sensed, spec.goal, spec.cruise_depth_m)
    assert max(w.north_m for w in wp.waypoints) > 26.0
