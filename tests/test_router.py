"""Router: pure routing decisions, then real loopback UDP with pymavlink peers."""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink import mavutil

from companion.errors import LinkError
from companion.mavlink.heartbeat import (HeartbeatMonitor, Periodic, check_own_sysid, companion_heartbeat,
                                         is_autopilot_heartbeat)
from companion.mavlink.link import Link, Peer, mavlink, new_parser, parse_endpoint
from companion.mavlink.ports import free_udp_port
from companion.mavlink.router import RoutingTable, Router, decide
from lab.testing.wait import first_match, wait_until

OWN = (1, 191)
GCS_A = Peer("gcs", ("127.0.0.1", 5001))
GCS_B = Peer("gcs", ("127.0.0.1", 5002))
MASTER = Peer("master")


def _table() -> RoutingTable:
    t = RoutingTable()
    t.learn(1, 1, MASTER)
    t.learn(255, 190, GCS_A)
    t.learn(254, 190, GCS_B)
    return t


# -- pure decisions ----------------------------------------------------------------------------

def test_broadcast_from_autopilot_goes_to_every_gcs():
    d = decide(target=(0, 0), candidates=[GCS_A, GCS_B], table=_table(), own=OWN)
    assert set(d.forward_to) == {GCS_A, GCS_B}
    assert d.local


def test_targeted_frame_goes_only_where_target_was_heard():
    d = decide(target=(254, 190), candidates=[GCS_A, GCS_B], table=_table(), own=OWN)
    assert d.forward_to == (GCS_B,)
    assert not d.local


def test_frame_for_own_component_is_local_only():
    d = decide(target=OWN, candidates=[MASTER], table=_table(), own=OWN)
    assert d.forward_to == ()
    assert d.local


def test_frame_for_autopilot_goes_to_master_and_not_local():
    d = decide(target=(1, 1), candidates=[MASTER], table=_table(), own=OWN)
    assert d.forward_to == (MASTER,)
    assert not d.local


def test_component_broadcast_to_vehicle_is_forwarded_and_local():
    d = decide(target=(1, 0), candidates=[MASTER], table=_table(), own=OWN)
    assert d.forward_to == (MASTER,)
    assert d.local


def test_unheard_component_of_heard_system_follows_the_system():
    d = decide(target=(1, 100), candidates=[MASTER], table=_table(), own=OWN)
    assert d.forward_to == (MASTER,)


def test_unknown_target_system_is_not_forwarded():
    d = decide(target=(42, 1), candidates=[GCS_A, GCS_B], table=_table(), own=OWN)
    assert d.forward_to == ()


def test_gcs_frame_for_an_unheard_vehicle_still_goes_to_master():
    d = decide(target=(1, 1), candidates=[MASTER], table=RoutingTable(), own=OWN, unknown_to_all=True)
    assert d.forward_to == (MASTER,)


# -- connection strings, heartbeat rules ------------------------------------------------------------

@pytest.mark.parametrize("conn", ["", "udpin:", "udpout:localhost", "tcp:host:99999", "bogus", "udpin:1.2.3.4:x"])
def test_bad_connection_strings_raise_link_error(conn):
    with pytest.raises(LinkError, match="connection string"):
        parse_endpoint(conn)


def test_serial_connection_string_parses_device_and_baud():
    ep = parse_endpoint("/dev/ttyACM0:57600")
    assert (ep.kind, ep.address, ep.baud) == ("serial", "/dev/ttyACM0", 57600)


def test_missing_serial_device_is_a_link_error():
    with pytest.raises(LinkError, match="does not exist"):
        Link("master", "/dev/does-not-exist-42:115200")


def test_companion_never_heartbeats_as_gcs_sysid():
    with pytest.raises(LinkError, match="ground station"):
        check_own_sysid(255, {255})
    check_own_sysid(1, {255})


def test_companion_heartbeat_is_not_mistaken_for_a_vehicle():
    hb = companion_heartbeat()
    assert hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID
    assert not is_autopilot_heartbeat(hb)


def test_heartbeat_monitor_reports_loss_once_and_recovery():
    mon = HeartbeatMonitor(timeout_s=2.0)
    assert mon.on_heartbeat(0.0) == "first"
    assert mon.check(1.9) is None
    assert mon.check(2.1) == "lost"
    assert mon.check(3.0) is None
    assert mon.on_heartbeat(3.5) == "recovered"
    assert mon.alive


def test_periodic_fires_at_its_rate_without_bursts():
    p = Periodic(period_s=1.0)
    fired = [t for t in (0.0, 0.5, 1.0, 1.5, 2.0, 10.0, 10.2, 11.0) if p.due(t)]
    assert fired == [0.0, 1.0, 2.0, 10.0, 11.0]


# -- loopback UDP ------------------------------------------------------------------------------

class _Rig:
    """Autopilot peer (udpin) <- router master (udpout); router gcs (udpin) <- two GCS peers."""

    def __init__(self):
        ap_port, gcs_port = free_udp_port(), free_udp_port()
        self.autopilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ap_port}", source_system=1,
                                                    source_component=1)
        self.router = Router(Link("master", f"udpout:127.0.0.1:{ap_port}"),
                             [Link("gcs", f"udpin:127.0.0.1:{gcs_port}")], sysid=1)
        self.gcs = [mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}", source_system=s,
                                               source_component=190) for s in (255, 254)]
        self.local: list = []
        self.router.on_message = lambda peer, msg, fm, d: d.local and self.local.append(msg)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        # The router speaks first so the autopilot peer learns its address (as ArduPilot's udpin).
        self.router.send_own(companion_heartbeat(), to="master")
        for g in self.gcs:
            g.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        wait_for(self.autopilot, "HEARTBEAT")
        self.autopilot.mav.heartbeat_send(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 81, 19, 3)
        assert wait_until(lambda: len(self.router.gcs_peers()) >= 2 and (1, 1) in self.router.table.components, 3), \
            "router did not learn both GCS peers and the autopilot"

    def _run(self):
        while not self._stop.is_set():
            self.router.poll(0.02)

    def close(self):
        self._stop.set()
        self._thread.join(2)
        self.router.close()
        self.autopilot.close()
        for g in self.gcs:
            g.close()


def wait_for(conn, mtype: str, timeout_s: float = 2.0, cond=lambda m: True):
    return first_match(lambda: conn.recv_match(type=mtype, blocking=True, timeout=0.1), timeout_s, cond)


def raw_frames(sock_conn, timeout_s: float = 1.0) -> list[bytes]:
    """Every raw frame arriving on a pymavlink UDP connection within the time."""
    parser = new_parser()
    out = []
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        data = sock_conn.recv()
        if not data:
            time.sleep(0.005)
            continue
        out += [bytes(m.get_msgbuf()) for m in parser.parse_buffer(data) or []]
    return out


@pytest.fixture
def rig():
    r = _Rig()
    yield r
    r.close()


def test_autopilot_frame_reaches_every_gcs_byte_for_byte(rig):
    msg = mavlink.MAVLink_attitude_message(1234, 0.1, -0.2, 3.0, 0.01, 0.02, 0.03)
    sent = bytes(msg.pack(rig.autopilot.mav))
    rig.autopilot.write(sent)
    for g in rig.gcs:
        frames = raw_frames(g, 0.5)
        assert sent in frames


def test_gcs_frame_reaches_autopilot_byte_for_byte(rig):
    msg = mavlink.MAVLink_param_request_read_message(1, 1, b"WPNAV_SPEED", -1)
    sent = bytes(msg.pack(rig.gcs[0].mav))
    rig.gcs[0].write(sent)
    assert sent in raw_frames(rig.autopilot, 0.5)


def test_targeted_ack_goes_only_to_the_gcs_that_asked(rig):
    rig.autopilot.mav.command_ack_send(400, 0, 0, 0, 254, 190)
    got_a = [f for f in raw_frames(rig.gcs[0], 0.4) if f[7 if f[0] == 0xFD else 5] == 77]
    got_b = wait_for(rig.gcs[1], "COMMAND_ACK", 1.0)
    assert got_b is not None and got_b.target_system == 254
    assert got_a == []


def test_frames_for_own_component_are_not_forwarded(rig):
    rig.gcs[0].mav.command_long_send(1, 191, mavlink.MAV_CMD_USER_2, 0, 0, 0, 0, 0, 0, 0, 0)
    assert wait_for(rig.autopilot, "COMMAND_LONG", 0.5) is None
    wait_until(lambda: any(m.get_type() == "COMMAND_LONG" for m in rig.local), 1)
    assert any(m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_USER_2 for m in rig.local)


def test_gcs_heartbeats_are_forwarded_untouched_under_their_own_sysid(rig):
    rig.gcs[0].mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    hb = wait_for(rig.autopilot, "HEARTBEAT", 1.0, lambda m: m.get_srcSystem() == 255)
    assert hb is not None and hb.type == mavlink.MAV_TYPE_GCS


def test_own_heartbeat_uses_vehicle_sysid_and_component_191(rig):
    rig.router.send_own(companion_heartbeat(), to="both")
    hb = wait_for(rig.gcs[0], "HEARTBEAT", 1.0, lambda m: m.get_srcComponent() == 191)
    assert hb is not None
    assert hb.get_srcSystem() == 1 and hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER


def _companion_thread(master_port: int, listen: int):
    """A companion (master udpout to ``master_port``, one ``udpin`` GCS port) running in a thread,
    and its log lines."""
    from companion.runtime import Companion, CompanionConfig

    lines: list[str] = []
    c = Companion(CompanionConfig(master=f"udpout:127.0.0.1:{master_port}", gcs=(), sysid=1,
                                  gcs_listen=(f"udpin:127.0.0.1:{listen}",)), log=lines.append)
    t = threading.Thread(target=c.run, daemon=True)
    t.start()
    return c, t, lines


def test_companion_stops_heartbeating_when_a_gcs_uses_its_system_id():
    listen = free_udp_port()
    c, t, lines = _companion_thread(free_udp_port(), listen)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listen}", source_system=1, source_component=190)
    try:
        gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        wait_until(lambda: 1 in c.router.gcs_sysids, 2.5)
        time.sleep(0.1)
        while gcs.recv_match(blocking=False):  # drop what was sent before the GCS was heard
            pass
        got = wait_for(gcs, "HEARTBEAT", 2.2, lambda m: m.get_srcComponent() == 191)
        assert got is None
        assert any("not sending HEARTBEAT" in line for line in lines)
    finally:
        c.stop()
        t.join(5)
        gcs.close()


def _frame(msg, sysid: int, compid: int) -> bytes:
    return bytes(msg.pack(mavlink.MAVLink(None, sysid, compid)))


def test_a_udpout_link_takes_datagrams_from_its_peer_only():
    """A forged frame from another address (127.0.0.2) to a ``udpout`` socket is never read."""
    import socket

    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    forger.bind(("127.0.0.2", 0))
    link = Link("master", f"udpout:127.0.0.1:{peer.getsockname()[1]}")
    try:
        link.send(_frame(companion_heartbeat(), 1, 191))  # binds the socket (pymavlink leaves it unbound)
        data, ours = peer.recvfrom(1024)
        assert ours[0] == "127.0.0.1"
        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                               81, 19, 3, 3)
        forger.sendto(_frame(hb, 1, 1), ("127.0.0.1", ours[1]))
        peer.sendto(_frame(mavlink.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0), 1, 1), ours)
        got: list = []
        wait_until(lambda: got.extend(link.read()) or any(m.get_type() == "ATTITUDE" for _, m, _, _ in got), 2)
        time.sleep(0.05)
        got.extend(link.read())
        assert [m.get_type() for _, m, _, _ in got] == ["ATTITUDE"]
    finally:
        link.close()
        peer.close()
        forger.close()


def test_a_spoofed_radio_status_neither_silences_the_companion_nor_stops_it_adopting_the_autopilot():
    """RADIO_STATUS passes unsigned; one under the vehicle's system id from the GCS side, sent
    before the autopilot's first heartbeat (a restart), must not make system 1 a ground station."""
    ap_port, listen = free_udp_port(), free_udp_port()
    autopilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ap_port}", source_system=1, source_component=1)
    c, t, lines = _companion_thread(ap_port, listen)
    spoof = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listen}", source_system=1, source_component=68)
    try:
        assert wait_for(autopilot, "HEARTBEAT", 3.0, lambda m: m.get_srcComponent() == 191) is not None
        spoof.mav.radio_status_send(200, 200, 100, 10, 10, 0, 0)
        assert wait_until(lambda: c.router.gcs_peers(), 2.0)
        time.sleep(0.1)
        autopilot.mav.heartbeat_send(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 81, 19, 3)
        assert wait_until(lambda: c.state.sysid == 1, 2.0), lines
        while autopilot.recv_match(blocking=False):  # what was sent before the spoof
            pass
        assert wait_for(autopilot, "HEARTBEAT", 2.5, lambda m: m.get_srcComponent() == 191) is not None, lines
        assert not any("not sending HEARTBEAT" in line for line in lines)
    finally:
        c.stop()
        t.join(5)
        spoof.close()
        autopilot.close()


def test_setup_signing_from_a_gcs_is_not_forwarded_without_a_policy():
    from companion.mavlink.link import memory_pair

    master, autopilot = memory_pair("master", "autopilot")
    gcs, station = memory_pair("gcs", "station")
    router = Router(master, [gcs], sysid=1)
    try:
        station.send(_frame(mavlink.MAVLink_setup_signing_message(1, 1, list(range(1, 33)), 123), 255, 190))
        while router.poll(0.2):
            pass
        assert autopilot.read() == [] and router.dropped == 1
    finally:
        router.close()
        autopilot.close()
        station.close()


def test_with_no_autopilot_the_companion_says_what_it_waits_for():
    c, t, lines = _companion_thread(free_udp_port(), free_udp_port())
    try:
        assert wait_until(lambda: any("waiting for the autopilot" in line for line in lines), 8.0), lines
        line = next(line for line in lines if "waiting for the autopilot" in line)
        assert "--master udpout:127.0.0.1:" in line and "check that" in line
    finally:
        c.stop()
        t.join(5)
