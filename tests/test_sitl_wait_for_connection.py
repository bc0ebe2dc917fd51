"""``companion-sitl --wait-for-connection``: the vehicle's clock stays at boot until the first
datagram arrives (as ArduPilot SITL waits for its first connection), so ``companion demo`` can start
the emulator before it plans without the vehicle drifting meanwhile. The real UdpServer on loopback."""

from __future__ import annotations

import math
import socket
import threading

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.emulator import Emulator, EmulatorConfig
from sitl.server import ServerConfig, UdpServer


@pytest.fixture
def server():
    s = UdpServer(Emulator(EmulatorConfig(seed=1)), ServerConfig(listen=("127.0.0.1", 0), speedup=math.inf,
                                                                 duration_s=0.5))
    yield s
    s.close()


def _heartbeat() -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    return mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)


def test_the_clock_holds_until_the_first_datagram_which_the_loop_then_handles(server):
    woke: list[bool] = []
    waiter = threading.Thread(target=lambda: woke.append(server.wait_for_connection()), daemon=True)
    waiter.start()
    waiter.join(0.3)
    assert waiter.is_alive() and server.emu.time_s == 0.0  # nobody has sent anything: still waiting at boot
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.sendto(_heartbeat(), server.address)
        waiter.join(10.0)
        assert woke == [True]
        assert server.received == 0 and server.emu.time_s == 0.0  # left for the loop, clock not started
        server.run()
    assert server.received == 1
    assert server.emu.time_s == pytest.approx(0.5)


def test_a_stop_request_ends_the_wait(server):
    server.stop_requested = True
    assert server.wait_for_connection() is False
    assert server.emu.time_s == 0.0


def test_an_emulator_stopped_before_any_connection_keeps_no_empty_truth_log(tmp_path):
    # companion demo starts the emulator, then plans: a failed plan stops it while it still waits.
    from companion.mavlink.ports import free_udp_port
    from lab.launch import EmulatorProcess

    emulator = EmulatorProcess("--wait-for-connection", "--log-dir", str(tmp_path), port=free_udp_port(),
                               speedup="max")
    try:
        assert emulator.wait_started(timeout_s=60.0) is not None, emulator.stderr
    finally:
        summary = emulator.stop()
    assert summary is not None and summary["time_s"] == 0.0  # it never ran
    assert list(tmp_path.iterdir()) == []
    assert "stopped before any connection: no ground-truth log kept" in emulator.stderr
