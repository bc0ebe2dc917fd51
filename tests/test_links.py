"""The link layer: sequence numbers, counters, the in-memory pair, the router over it, the command guard."""

from __future__ import annotations

import pytest

from companion.mavlink.link import LinkCounters, memory_pair, new_parser, parse_endpoint
from companion.mavlink.router import Router, command_allowed, format_counters
from companion.mavlink.heartbeat import companion_heartbeat

from pymavlink.dialects.v20 import ardupilotmega as M


def _frames(link):
    return [(m, raw) for _, m, raw, _ in link.read()]


def _heartbeat_from(mav, seq=None):
    if seq is not None:
        mav.seq = seq
    raw = bytes(M.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3).pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return raw


@pytest.fixture
def routed():
    """Router between an in-memory 'autopilot' end and an in-memory 'GCS' end."""
    master, autopilot = memory_pair("master", "autopilot")
    gcs, station = memory_pair("gcs", "station")
    router = Router(master, [gcs], sysid=1)
    yield router, autopilot, station
    router.close()
    autopilot.close()
    station.close()


def test_every_frame_the_companion_originates_advances_the_sequence_number(routed):
    router, autopilot, station = routed
    for _ in range(3):
        router.send_own(companion_heartbeat(), to="both")
    seqs_ap = [m.get_seq() for m, _ in _frames(autopilot)]
    seqs_gcs = [m.get_seq() for m, _ in _frames(station)]
    assert seqs_ap == [0, 1, 2]
    assert seqs_gcs == [0, 1, 2]  # per link: each link numbers its own frames


def test_router_encode_advances_the_master_sequence_number(routed):
    router, _, _ = routed
    a = router.encode(companion_heartbeat())
    b = router.encode(companion_heartbeat())
    assert (a[4], b[4]) == (0, 1)  # MAVLink 2 header byte 4 is seq


def test_frames_are_routed_and_counted_over_the_memory_pair(routed):
    router, autopilot, station = routed
    mav = M.MAVLink(None, 1, 1)
    autopilot.send(_heartbeat_from(mav))
    while router.poll(0.2):
        pass
    got = _frames(station)
    assert [m.get_type() for m, _ in got] == ["HEARTBEAT"]
    assert router.master.counters.frames_in == 1 and router.gcs_links[0].counters.frames_out == 1


def test_sequence_gaps_count_as_loss_per_source():
    c = LinkCounters()
    for seq in (0, 1, 4, 5):        # 2 and 3 missing
        c.note_seq(1, 1, seq)
    for seq in (10, 11, 11, 10):    # a duplicate and a late frame are not loss
        c.note_seq(255, 190, seq)
    assert c.lost == 2
    assert c.lost_by_source == {"1/1": 2}


def test_a_reordered_frame_is_not_counted_lost():
    c = LinkCounters()
    for seq in (0, 2, 1, 3, 3):  # 1 arrives late, 3 twice
        c.note_seq(1, 1, seq)
    assert c.lost == 0 and c.lost_by_source == {"1/1": 0}


def test_sequence_wraps_around_without_loss():
    c = LinkCounters()
    for seq in (254, 255, 0, 1):
        c.note_seq(1, 1, seq)
    assert c.lost == 0


def test_bad_crc_and_garbage_are_counted_not_delivered():
    a, b = memory_pair()
    try:
        good = _heartbeat_from(M.MAVLink(None, 1, 1))
        bad = bytearray(good)
        bad[-1] ^= 0xFF
        a.send(bytes(bad))
        a.send(b"\x00\x01garbage\xfd")
        a.send(good)
        frames = _frames(b)
        assert [m.get_type() for m, _ in frames] == ["HEARTBEAT"]
        assert b.counters.bad_crc >= 2
        assert b.counters.frames_in == 1
    finally:
        a.close()
        b.close()


def test_loss_is_seen_on_the_receiving_link():
    a, b = memory_pair()
    try:
        mav = M.MAVLink(None, 1, 1)
        for seq in (0, 1, 5):
            a.send(_heartbeat_from(mav, seq))
        _frames(b)
        assert b.counters.lost == 3 and b.counters.lost_by_source == {"1/1": 3}
    finally:
        a.close()
        b.close()


def test_send_errors_are_counted():
    a, b = memory_pair()
    b.close()
    a.send(_heartbeat_from(M.MAVLink(None, 1, 1)))
    assert a.counters.send_errors == 1
    a.close()


def test_the_parser_is_injectable():
    made = []

    def factory():
        made.append(1)
        return new_parser()

    a, b = memory_pair(parser_factory=factory)
    try:
        a.send(_heartbeat_from(M.MAVLink(None, 1, 1)))
        assert len(_frames(b)) == 1 and made
    finally:
        a.close()
        b.close()


def test_counters_read_as_one_line_per_link(routed):
    router, _, _ = routed
    router.send_own(companion_heartbeat(), to="master")
    lines = format_counters(router.counters())
    assert lines[0].startswith("link master: 0 in, 1 out, 0 lost")
    assert lines[-1].startswith("router: ")


def test_a_listening_port_without_host_binds_to_loopback():
    assert parse_endpoint("udpin:14560").address == "127.0.0.1:14560"
    assert parse_endpoint("udpin:0.0.0.0:14560").address == "0.0.0.0:14560"  # told otherwise


def test_command_predicate_accepts_only_the_configured_gcs():
    assert command_allowed(255, 255)
    assert not command_allowed(1, 255)
    assert command_allowed(7, None)


def _command(sysid, command, target=(1, 191)):
    mav = M.MAVLink(None, sysid, 190)
    return bytes(M.MAVLink_command_long_message(*target, command, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav))


def test_user_commands_from_another_system_are_refused_before_the_companion_sees_them(routed):
    router, _, station = routed
    seen = []
    router.on_message = lambda peer, msg, from_master, decision: seen.append(msg.get_type())
    station.send(_command(7, M.MAV_CMD_USER_1))
    while router.poll(0.2):
        pass
    acks = [m for m, _ in _frames(station) if m.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result, a.target_system) for a in acks] == [(M.MAV_CMD_USER_1, M.MAV_RESULT_DENIED, 7)]
    assert seen == [] and router.refused_commands == 1


def test_user_commands_from_the_gcs_reach_the_companion(routed):
    router, _, station = routed
    seen = []
    router.on_message = lambda peer, msg, from_master, decision: seen.append(msg.get_type())
    station.send(_command(255, M.MAV_CMD_USER_2))
    while router.poll(0.2):
        pass
    assert seen == ["COMMAND_LONG"] and router.refused_commands == 0


def test_commands_for_the_autopilot_from_other_systems_are_still_forwarded(routed):
    router, autopilot, station = routed
    station.send(_command(7, M.MAV_CMD_COMPONENT_ARM_DISARM, target=(1, 1)))
    while router.poll(0.2):
        pass
    assert [m.get_type() for m, _ in _frames(autopilot)] == ["COMMAND_LONG"]
    assert router.refused_commands == 0


# -- peers: only valid frames make one, bounded, expiring; datagrams bounded ----------------------------
def _udp_link(**kw):
    from companion.mavlink.link import DatagramLink

    return DatagramLink.udp("gcs-listen", ("127.0.0.1", 0), **kw)


def _from_many_addresses(link, payload: bytes, n: int) -> None:
    """``payload`` once from each of ``n`` fresh sockets (ephemeral ports), read as it comes."""
    import socket

    for i in range(n):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(payload, link.address)
        if i % 100 == 99:  # read before the socket buffer overflows (the kernel would drop the rest)
            link.read()
    link.read()


def test_garbage_from_3000_addresses_makes_no_peer():
    link = _udp_link()
    try:
        _from_many_addresses(link, b"\x00", 3000)
        assert link.peers == [] and link.counters.bad_crc > 2500
    finally:
        link.close()


def test_valid_frames_from_3000_addresses_make_at_most_max_peers():
    from companion.mavlink.link import MAX_PEERS

    link = _udp_link()
    try:
        _from_many_addresses(link, _heartbeat_from(M.MAVLink(None, 255, 190)), 3000)
        assert len(link.peers) == MAX_PEERS
        assert link.counters.peers_refused > 2500
    finally:
        link.close()


def test_one_huge_datagram_yields_a_bounded_number_of_frames():
    import socket

    from companion.mavlink.link import MAX_FRAMES_PER_DATAGRAM

    link = _udp_link()
    mav = M.MAVLink(None, 255, 190)
    datagram = b"".join(_heartbeat_from(mav, seq=i % 256) for i in range(3000))[:65000]
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 17)
            s.sendto(datagram, link.address)
        got = []
        for _ in range(50):
            got += link.read()
            if got:
                break
            __import__("time").sleep(0.01)
        assert len(got) == MAX_FRAMES_PER_DATAGRAM and link.counters.datagrams_cut == 1
    finally:
        link.close()


def test_silent_peers_expire_and_leave_the_routing_table():
    import socket

    from companion.mavlink.link import PEER_TIMEOUT_S

    now = [1000.0]
    master, autopilot = memory_pair("master", "autopilot")
    gcs = _udp_link(clock=lambda: now[0])
    router = Router(master, [gcs], clock=lambda: now[0])
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(_heartbeat_from(M.MAVLink(None, 255, 190)), gcs.address)
            for _ in range(50):
                if router.poll(0.02):
                    break
        assert len(router.gcs_peers()) == 1 and router.table.systems[255]
        now[0] += PEER_TIMEOUT_S + 1
        assert len(router.expire_peers()) == 1
        assert router.gcs_peers() == [] and not router.table.systems[255]
        assert gcs.counters.peers_expired == 1
    finally:
        router.close()
        autopilot.close()
