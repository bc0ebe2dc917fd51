"""Mission upload/download handshake against an in-process vehicle (no sockets, fake clock)."""

from __future__ import annotations

import math

import pytest

from companion.errors import MissionUploadError
from companion.mavlink.link import mavlink, new_parser
from companion.mission.items import MissionItem, mission_items
from companion.mission.protocol import Download, Upload, download_mission, upload_and_verify, upload_mission


class _Wp:
    def __init__(self, lat, lon, depth_m):
        self.lat, self.lon, self.depth_m = lat, lon, depth_m


ITEMS = mission_items([_Wp(33.81 + i * 1e-4, -118.39, 2.0) for i in range(4)], cruise_speed_m_s=0.8,
                      acceptance_radius_m=0.5)


class Vehicle:
    """ArduPilot-like mission store: requests with MISSION_REQUEST, home replaces item 0.

    Messages go through real MAVLink encoding both ways; ``drop`` lists outgoing message indexes
    to lose (to exercise retries); ``corrupt`` changes z of one stored item.
    """

    def __init__(self, drop=(), corrupt=None, silent=False):
        self.mav = mavlink.MAVLink(None, 1, 1)
        self.parser = new_parser()
        self.stored: list[MissionItem] = []
        self.expect = 0
        self.count = 0
        self.out: list = []
        self.sent = 0
        self.drop = set(drop)
        self.corrupt = corrupt
        self.silent = silent

    def _reply(self, msg):
        idx = self.sent
        self.sent += 1
        if idx in self.drop or self.silent:
            return
        (m,) = self.parser.parse_buffer(bytes(msg.pack(self.mav)))
        self.out.append(m)

    def handle(self, msg):
        t = msg.get_type()
        if t == "MISSION_COUNT":
            self.count, self.expect, self.stored = msg.count, 0, []
            self._reply(mavlink.MAVLink_mission_request_message(255, 191, 0, 0))
        elif t == "MISSION_ITEM_INT":
            if msg.seq == self.expect:
                item = MissionItem.from_message(msg)
                if self.corrupt == msg.seq:
                    item = MissionItem(**{**item.__dict__, "z": item.z - 1.0})
                self.stored.append(item)
                self.expect += 1
            if self.expect < self.count:
                self._reply(mavlink.MAVLink_mission_request_message(255, 191, self.expect, 0))
            else:
                self._reply(mavlink.MAVLink_mission_ack_message(255, 191, 0, 0))
        elif t == "MISSION_REQUEST_LIST":
            self._reply(mavlink.MAVLink_mission_count_message(255, 191, len(self.stored), 0))
        elif t == "MISSION_REQUEST_INT":
            it = self.stored[msg.seq]
            if msg.seq == 0:  # ArduPilot reports its own home at seq 0
                it = MissionItem(seq=0, command=16, frame=0, x=it.x + 55, y=it.y, z=12.0)
            self._reply(it.to_message(255, 191))


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _wire(vehicle, clock):
    gcs_mav = mavlink.MAVLink(None, 1, 191)
    parser = new_parser()

    def send(msg):
        (m,) = parser.parse_buffer(bytes(msg.pack(gcs_mav)))
        vehicle.handle(m)

    def recv(timeout):
        if vehicle.out:
            return vehicle.out.pop(0)
        clock.t += timeout
        return None

    return dict(send=send, recv=recv, target_system=1, target_component=1, clock=clock)


def test_upload_then_read_back_matches():
    v = Vehicle()
    got = upload_and_verify(ITEMS, **_wire(v, Clock()))
    assert len(got) == len(ITEMS)
    assert math.isnan(got[2].param4)


def test_lost_request_is_recovered_by_resending():
    v = Vehicle(drop={2})
    up = upload_mission(ITEMS, **_wire(v, Clock()))
    assert up.resends >= 1
    assert len(v.stored) == len(ITEMS)


def test_silent_vehicle_fails_after_ten_retries_of_1500ms():
    clock = Clock()
    with pytest.raises(MissionUploadError, match="10 retries"):
        upload_mission(ITEMS, **_wire(Vehicle(silent=True), clock))
    assert clock.t == pytest.approx(11 * 1.5, abs=0.3)  # each wait ends on the 50 ms recv tick after it


def test_readback_mismatch_is_an_error():
    with pytest.raises(MissionUploadError, match="item 3: z"):
        upload_and_verify(ITEMS, **_wire(Vehicle(corrupt=3), Clock()))


def test_nack_names_the_result():
    up = Upload(ITEMS, target_system=1, target_component=1)
    up.start(0.0)
    mav = mavlink.MAVLink(None, 1, 1)
    (ack,) = new_parser().parse_buffer(bytes(mavlink.MAVLink_mission_ack_message(255, 191, 4, 0).pack(mav)))
    up.on_message(ack, 0.1)
    assert up.done and "MAV_MISSION_NO_SPACE" in up.error


def test_download_of_empty_mission_acks():
    v = Vehicle()
    assert download_mission(**_wire(v, Clock())) == []


def test_messages_from_other_systems_are_ignored():
    down = Download(target_system=1, target_component=1)
    down.start(0.0)
    mav = mavlink.MAVLink(None, 7, 1)
    (cnt,) = new_parser().parse_buffer(bytes(mavlink.MAVLink_mission_count_message(255, 191, 3, 0).pack(mav)))
    assert down.on_message(cnt, 0.1) == [] and down.count is None


def _from_vehicle(msg):
    (got,) = new_parser().parse_buffer(bytes(msg.pack(mavlink.MAVLink(None, 1, 1))))
    return got


def test_download_ignores_a_stray_invalid_sequence_ack_and_re_requests():
    # The late answer to a duplicated item of the upload before (a lossy, reordering link).
    down = Download(target_system=1, target_component=1, timeout_s=1.5)
    down.start(0.0)
    down.on_message(_from_vehicle(mavlink.MAVLink_mission_count_message(255, 191, 2, 0)), 0.1)
    stray = _from_vehicle(mavlink.MAVLink_mission_ack_message(255, 191, mavlink.MAV_MISSION_INVALID_SEQUENCE, 0))
    assert down.on_message(stray, 0.2) == [] and not down.done
    (again,) = down.on_tick(1.7)
    assert again.get_type() == "MISSION_REQUEST_INT" and again.seq == 0


def test_upload_keeps_the_rejecting_result():
    up = Upload(ITEMS, target_system=1, target_component=1)
    up.start(0.0)
    up.on_message(_from_vehicle(mavlink.MAVLink_mission_ack_message(255, 191, mavlink.MAV_MISSION_NO_SPACE, 0)), 0.1)
    assert up.done and up.rejected == mavlink.MAV_MISSION_NO_SPACE
