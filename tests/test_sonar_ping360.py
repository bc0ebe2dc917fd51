"""The emulated Ping360 (issue 25): brping's own client against ``companion-sitl --sonar`` over
loopback UDP, the frames checked byte by byte, an echo at the range of the mission's unmapped wall."""

from __future__ import annotations

import socket
import struct
import time

import numpy as np
import pytest
from brping import Ping360, definitions as D
from sitl_harness import REPO, SitlProcess, free_udp_port

from sitl.sonar.physics import PingGeometry, SonarParams, ping_duration_s, ping_intensities, sample_period_for
from sitl.sonar.ping360 import Ping360Device
from sitl.world_unknown import UnknownWorld
from companion.mission.spec import load_mission

WALL = REPO / "missions/unknown-wall.toml"
# The vehicle starts at north 15.25 m, east 3.25 m facing east (towards the goal); the wall's west
# face is at east 19.7 m: 16.45 m ahead, at head angle 0 (the bow).
WALL_RANGE_M = 19.7 - 3.25


@pytest.fixture(scope="module")
def sonar():
    port = free_udp_port()
    sitl = SitlProcess("--mission", str(WALL), "--sonar", f"127.0.0.1:{port}", speedup=1.0)
    assert sitl.wait_started() is not None, sitl.stderr
    yield port
    summary = sitl.stop()
    assert summary is not None and summary["sonar"]["pings"] > 0


def _frames(data: bytes) -> list[tuple[int, bytes]]:
    """Split raw bytes into (message id, payload), checking each frame's length and checksum by hand."""
    out = []
    i = 0
    while i < len(data):
        assert data[i:i + 2] == b"BR"
        length, mid = struct.unpack_from("<HH", data, i + 2)
        end = i + 8 + length
        (checksum,) = struct.unpack_from("<H", data, end)
        assert checksum == sum(data[i:end]) & 0xFFFF
        out.append((mid, data[i + 8:end]))
        i = end + 2
    return out


def test_brping_initializes_and_an_echo_stands_at_the_walls_range(sonar):
    p = Ping360()
    p.connect_udp("127.0.0.1", sonar)
    assert p.initialize()
    info = p.get_device_information()
    assert info["device_type"] == 2  # Ping360
    samples = 1200
    period = sample_period_for(25.0, samples)
    p.control_transducer(0, 0, 0, 32, period, 750, samples, 0, 0)  # settings, no transmit
    assert p.wait_message([D.PING360_DEVICE_DATA], 2.0) is not None
    msg = p.transmitAngle(0)
    assert msg is not None and msg.message_id == D.PING360_DEVICE_DATA and msg.verify_checksum()
    assert msg.angle == 0 and msg.number_of_samples == samples and msg.data_length == len(msg.data) == samples
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    bin_m = period * 25e-9 * 1500.0 / 2.0
    peak_m = (int(np.argmax(data)) + 0.5) * bin_m
    assert peak_m == pytest.approx(WALL_RANGE_M, abs=0.4)
    assert data.max() > 100 and np.median(data) < 20  # a clear echo over the speckle
    behind = p.transmitAngle(200)  # astern: open water to the map's edge
    assert np.frombuffer(bytes(behind.data), dtype=np.uint8).max() < 60


def test_frames_on_the_wire_have_the_protocols_ids_lengths_and_checksums(sonar):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(2.0)
        s.connect(("127.0.0.1", sonar))
        for requested, expected_len in ((D.COMMON_PROTOCOL_VERSION, 4), (D.COMMON_DEVICE_INFORMATION, 6)):
            payload = struct.pack("<H", requested)
            head = struct.pack("<BBHHBB", 66, 82, 2, D.COMMON_GENERAL_REQUEST, 0, 0)
            s.send(head + payload + struct.pack("<H", sum(head + payload) & 0xFFFF))
            (mid, body), = _frames(s.recv(65535))
            assert mid == requested and len(body) == expected_len
        # A frame with a wrong checksum is dropped: no answer; the next good one is answered.
        head = struct.pack("<BBHHBB", 66, 82, 2, D.COMMON_GENERAL_REQUEST, 0, 0)
        payload = struct.pack("<H", D.COMMON_PROTOCOL_VERSION)
        s.send(head + payload + struct.pack("<H", (sum(head + payload) + 1) & 0xFFFF))
        s.settimeout(0.5)
        with pytest.raises(socket.timeout):
            s.recv(65535)
        # A request for a message the device does not have gets a nack naming it.
        payload = struct.pack("<H", 1234)
        s.send(head + payload + struct.pack("<H", sum(head + payload) & 0xFFFF))
        s.settimeout(2.0)
        (mid, body), = _frames(s.recv(65535))
        assert mid == D.COMMON_NACK and struct.unpack_from("<H", body)[0] == D.COMMON_GENERAL_REQUEST
        assert b"1234" in body


def test_auto_transmit_sweeps_the_sector_back_and_forth(sonar):
    p = Ping360()
    p.connect_udp("127.0.0.1", sonar)
    assert p.initialize()
    samples, period = 600, sample_period_for(10.0, 600)
    p.control_auto_transmit(0, 0, 32, period, 750, samples, 380, 20, 4, 0)  # -20..+20 grad, 4 grad steps
    angles = []
    deadline = time.monotonic() + 10.0
    while len(angles) < 14 and time.monotonic() < deadline:
        m = p.wait_message([D.PING360_AUTO_DEVICE_DATA], 2.0)
        if m is not None:
            assert m.data_length == samples and m.start_angle == 380 and m.stop_angle == 20 and m.num_steps == 4
            angles.append(m.angle)
    p.control_motor_off()
    assert len(angles) == 14
    steps = [((b - a + 200) % 400) - 200 for a, b in zip(angles, angles[1:])]
    assert set(np.abs(steps)) == {4} and any(s > 0 for s in steps) and any(s < 0 for s in steps)  # back and forth
    assert all((a - 380) % 400 <= 40 for a in angles)


def test_the_device_pings_at_the_real_scan_rate_in_vehicle_time():
    """Sans-I/O on a stepped clock (100 Hz, as the emulator steps it): the pings of a sector scan
    come one ping duration apart (19 ms + 6.1 ms per gradian + the listening time)."""
    from companion.perception.ping360_client import ScanSettings, auto_transmit_message

    dev = Ping360Device(lambda g: np.zeros(g.number_of_samples, dtype=np.uint8))
    scan = ScanSettings(range_m=15.0, sector_deg=120.0, step_grad=4, number_of_samples=400)
    dev.receive(auto_transmit_message(scan), 0.0)
    times = []
    for k in range(1, 1001):  # 10 s
        if dev.poll(k / 100.0):
            times.append(k / 100.0)
    g = PingGeometry(angle_grad=0, number_of_samples=400, sample_period_ticks=scan.sample_period_ticks)
    expected = ping_duration_s(g, 4)
    assert expected == pytest.approx(0.019 + 4 * 0.0061 + 0.02, abs=0.001)
    first = ping_duration_s(g, 67)  # the head turns from 0 to the sector's start (333) first
    assert times[0] == pytest.approx(first, abs=0.011)
    # Steps of 4 gradians, shorter (hence quicker) ones onto the sector's ends: 150..154 pings.
    assert 0 <= len(times) - (1 + int((10.0 - first) / expected)) <= 4
    assert np.mean(np.diff(times)) == pytest.approx(expected, abs=0.002)


def test_a_full_turn_at_50_m_takes_as_long_as_a_real_ping360():
    g = PingGeometry(angle_grad=0, number_of_samples=1200, sample_period_ticks=sample_period_for(50.0, 1200))
    assert 400 * ping_duration_s(g, 1) == pytest.approx(37.6, rel=0.05)   # measured: 37.6 s (1 grad steps)
    assert 40 * ping_duration_s(g, 10) == pytest.approx(5.9, rel=0.05)    # measured: 5.9 s (10 grad steps)


def test_the_seabed_returns_weaker_than_a_wall_and_only_where_the_beam_reaches_it():
    spec = load_mission(WALL)
    world = UnknownWorld(spec.world)
    g = PingGeometry(angle_grad=200, number_of_samples=1200, sample_period_ticks=sample_period_for(40.0, 1200))
    kw = dict(north_m=15.25, east_m=39.0, yaw_rad=np.pi / 2, occupied=None, cell_size_m=0.5, unknown=None,
              seabed_depth_at=world.seabed_depth_m, rng=np.random.default_rng(0))
    shallow = ping_intensities(g, SonarParams(), depth_m=0.5, **kw)
    deep = ping_intensities(g, SonarParams(), depth_m=6.0, **kw)
    r = (np.arange(1200) + 0.5) * g.bin_m
    # 8 m seabed, beam's lower edge 12.5 deg down: from 6 m up it reaches it at 2 m / tan 12.5 = 9 m.
    smooth = lambda x: np.convolve(x.astype(float), np.ones(9) / 9.0, "same")  # noqa: E731 (over the speckle)
    first = r[np.argmax(smooth(deep) > 30)]
    assert first == pytest.approx(2.0 / np.tan(np.radians(12.5)), abs=0.6)
    assert deep.max() < 100                       # below the perception's hard-target threshold
    assert r[np.argmax(smooth(shallow) > 30)] > 30.0      # from 0.5 m down: only from 33.8 m on


def test_the_device_refuses_bad_settings_with_a_nack():
    dev = Ping360Device(lambda g: np.zeros(g.number_of_samples, dtype=np.uint8))
    p = Ping360()  # only to build the message the way a client does
    from brping.pingmessage import PingMessage

    m = PingMessage(D.PING360_TRANSDUCER)
    m.mode, m.gain_setting, m.angle, m.transmit_duration = 1, 0, 0, 32
    m.sample_period, m.transmit_frequency, m.number_of_samples, m.transmit = 1000, 750, 5000, 1
    (out,) = dev.receive(bytes(m.pack_msg_data()), 0.0)
    (mid, body), = _frames(out)
    assert mid == D.COMMON_NACK and b"number_of_samples 5000" in body
    assert dev.poll(10.0) == [] and p is not None


def test_a_sonar_port_that_is_taken_or_wrong_is_one_line_and_exit_2():
    import subprocess
    import sys

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        for arg, words in ((str(taken.getsockname()[1]), "cannot listen there"), ("nope", "is not a number")):
            p = subprocess.run([sys.executable, "-m", "sitl", "--sonar", arg, "--duration", "1"], capture_output=True,
                               text=True, timeout=60, cwd=REPO)
            assert p.returncode == 2, p.stderr
            lines = p.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("companion-sitl: error: --sonar") and words in lines[0]
