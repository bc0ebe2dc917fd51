"""The emulated Ping2 echosounder (issue 25, optional part): brping's own Ping1D client against
``companion-sitl --echosounder``; the companion's client and its DISTANCE_SENSOR."""

from __future__ import annotations

import time

import pytest
from brping import Ping1D, definitions
from sitl_harness import REPO, SitlProcess, free_udp_port

from companion.mavlink.link import mavlink
from companion.perception.ping2_client import Altitude, Ping2Client, distance_sensor

WALL = REPO / "missions/unknown-wall.toml"
# At the start the vehicle floats at the surface over the 8 m seabed; the transducer is 0.13 m below its centre.
ALTITUDE_M = 8.0 - 0.13


@pytest.fixture(scope="module")
def echosounder():
    port = free_udp_port()
    sitl = SitlProcess("--mission", str(WALL), "--echosounder", str(port), speedup=1.0)
    assert sitl.wait_started() is not None, sitl.stderr
    yield port
    summary = sitl.stop()
    assert summary is not None and summary["echosounder"]["pings"] > 0


def test_brping_reads_the_altitude_above_the_seabed(echosounder):
    # brping 0.2.5's default definitions decode 1211 as the S500's altitude: give Ping1D its own.
    p = Ping1D(payload_dict=definitions.payload_dict_ping1d)
    p.connect_udp("127.0.0.1", echosounder)
    assert p.initialize()
    d = p.get_distance_simple()
    assert d is not None and d["confidence"] == 100
    assert d["distance"] / 1000.0 == pytest.approx(ALTITUDE_M, abs=0.35)  # 1 % noise, the vehicle bobbing


def test_the_companion_streams_it_and_makes_distance_sensor_of_it(echosounder):
    client = Ping2Client(("127.0.0.1", echosounder))
    readings: list[Altitude] = []
    deadline = time.monotonic() + 5.0
    while len(readings) < 5 and time.monotonic() < deadline:
        readings += client.poll(time.monotonic())
        time.sleep(0.02)
    client.close()
    assert len(readings) >= 5  # continuous_start: 10 a second
    msg = distance_sensor(readings[-1], 1234)
    assert msg.orientation == mavlink.MAV_SENSOR_ROTATION_PITCH_270 and msg.type == mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND
    assert msg.current_distance == pytest.approx(ALTITUDE_M * 100, abs=35) and (msg.min_distance, msg.max_distance) == (30, 5000)
    assert distance_sensor(Altitude(0.0, 0.0, 0), 0) is None  # no confidence: nothing sent
