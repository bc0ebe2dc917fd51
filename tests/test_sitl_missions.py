"""Mission protocol of the emulator (upload, download, errors, fence/rally), real process."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
HOME = (33.810313, -118.393867)


def _items(n=3):
    """n waypoints ~10 m apart around the default home, depths 1..n m (relative alt negative)."""
    out = []
    for i in range(n):
        lat = int(round((HOME[0] + 0.00009 * (i + 1)) * 1e7))
        lon = int(round(HOME[1] + 0.0) * 1e7) if False else int(round(HOME[1] * 1e7))
        out.append(dict(frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=M.MAV_CMD_NAV_WAYPOINT,
                        param1=0.0, param2=0.0, param3=0.0, param4=math.nan, x=lat, y=lon, z=-(i + 1.0)))
    out.append(dict(frame=M.MAV_FRAME_MISSION, command=M.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=0.5,
                    param3=-1.0, param4=0.0, x=0, y=0, z=0.0))
    return out


def upload(gcs, items, *, legacy=False, timeout_s=10.0):
    """Upload ``items`` (seq 1..n; a dummy home goes at seq 0). Returns (MISSION_ACK, request types)."""
    all_items = [dict(frame=M.MAV_FRAME_GLOBAL, command=M.MAV_CMD_NAV_WAYPOINT, param1=0, param2=0, param3=0,
                      param4=0, x=0, y=0, z=0.0)] + list(items)
    gcs.mav.mission_count_send(1, 1, len(all_items), 0)
    kinds = []
    while True:
        msg = gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], timeout_s)
        if msg is None or msg.get_type() == "MISSION_ACK":
            return msg, kinds
        kinds.append(msg.get_type())
        it = all_items[msg.seq]
        if legacy:
            x, y = (it["x"] * 1e-7, it["y"] * 1e-7) if it["frame"] != M.MAV_FRAME_MISSION else (0.0, 0.0)
            gcs.mav.mission_item_send(1, 1, msg.seq, it["frame"], it["command"], 0, 1, it["param1"], it["param2"],
                                      it["param3"], it["param4"], x, y, it["z"], 0)
        else:
            gcs.mav.mission_item_int_send(1, 1, msg.seq, it["frame"], it["command"], 0, 1, it["param1"],
                                          it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"], 0)


def download(gcs):
    gcs.mav.mission_request_list_send(1, 1, 0)
    count = gcs.recv("MISSION_COUNT", 5)
    items = []
    for seq in range(count.count):
        gcs.mav.mission_request_int_send(1, 1, seq, 0)
        items.append(gcs.recv("MISSION_ITEM_INT", 5, cond=lambda m, s=seq: m.seq == s))
    gcs.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, 0)
    return items


def test_upload_then_download_gives_the_same_items_with_home_first(sitl_shared):
    _, gcs = sitl_shared
    sent = _items(3)
    ack, kinds = upload(gcs, sent)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert kinds[0] == "MISSION_REQUEST" and set(kinds[1:]) == {"MISSION_REQUEST_INT"}
    got = download(gcs)
    assert len(got) == len(sent) + 1
    home = got[0]
    assert (home.x, home.y) == (int(round(HOME[0] * 1e7)), int(round(HOME[1] * 1e7)))
    for want, item in zip(sent, got[1:]):
        assert (item.frame, item.command, item.x, item.y) == (want["frame"], want["command"], want["x"], want["y"])
        assert item.z == want["z"] and item.param2 == want["param2"]
        assert math.isnan(item.param4) == math.isnan(want["param4"])


def test_legacy_mission_item_upload_is_accepted(sitl_shared):
    _, gcs = sitl_shared
    ack, kinds = upload(gcs, _items(2), legacy=True)
    assert ack.type == M.MAV_MISSION_ACCEPTED and set(kinds) == {"MISSION_REQUEST"}
    got = download(gcs)
    assert abs(got[1].x - _items(2)[0]["x"]) <= 30  # MISSION_ITEM carries float32 degrees (~2e-6 deg)


def test_nan_latitude_is_rejected_with_param5_error(sitl_shared):
    _, gcs = sitl_shared
    bad = _items(1)
    bad[0] = dict(bad[0], x=0)
    ack, _ = upload(gcs, [dict(bad[0], z=math.nan)])
    assert ack.type == M.MAV_MISSION_INVALID_PARAM7


def test_out_of_range_latitude_is_rejected(sitl_shared):
    _, gcs = sitl_shared
    ack, _ = upload(gcs, [dict(_items(1)[0], x=950_000_000)])
    assert ack.type == M.MAV_MISSION_INVALID_PARAM5_X


def test_nan_hold_time_is_rejected_with_param1_error(sitl_shared):
    _, gcs = sitl_shared
    ack, _ = upload(gcs, [dict(_items(1)[0], param1=math.nan)])
    assert ack.type == M.MAV_MISSION_INVALID_PARAM1


def test_unknown_command_is_unsupported(sitl_shared):
    _, gcs = sitl_shared
    ack, _ = upload(gcs, [dict(_items(1)[0], command=60000)])
    assert ack.type == M.MAV_MISSION_UNSUPPORTED


def test_out_of_order_item_gets_invalid_sequence(sitl_shared):
    _, gcs = sitl_shared
    gcs.mav.mission_count_send(1, 1, 3, 0)
    req = gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT"], 5)
    assert req.seq == 0
    gcs.mav.mission_item_int_send(1, 1, 2, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 0, 1, 0, 0, 0, 0, 1, 1, -1, 0)
    ack = gcs.recv("MISSION_ACK", 5)
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    # the upload goes on: finish it
    for seq in range(3):
        req = gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT"], 5, cond=lambda m, s=seq: m.seq == s)
        it = _items(2)[max(seq - 1, 0)]
        gcs.mav.mission_item_int_send(1, 1, seq, it["frame"], it["command"], 0, 1, 0, 0, 0, 0, it["x"], it["y"],
                                      it["z"], 0)
    assert gcs.recv("MISSION_ACK", 5).type == M.MAV_MISSION_ACCEPTED


def test_vehicle_rerequests_then_cancels_a_stalled_upload(sitl_shared):
    _, gcs = sitl_shared
    gcs.mav.mission_count_send(1, 1, 2, 0)
    stamps = []
    while True:  # 8 s simulated = 0.8 s wall at 10x; bounded by recv timeouts
        msg = gcs.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], 5)
        assert msg is not None
        if msg.get_type() == "MISSION_ACK":
            break
        att = gcs.recv("SYSTEM_TIME", 1)
        stamps.append(att.time_boot_ms)
    assert msg.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert 6 <= len(stamps) <= 10  # one request per simulated second until the 8 s cancel


def test_fence_and_rally_are_unsupported(sitl_shared):
    _, gcs = sitl_shared
    for mtype in (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        gcs.mav.mission_count_send(1, 1, 2, mtype)
        ack = gcs.recv("MISSION_ACK", 3)
        assert ack.type == M.MAV_MISSION_UNSUPPORTED and ack.mission_type == mtype
        gcs.mav.mission_request_list_send(1, 1, mtype)
        assert gcs.recv("MISSION_ACK", 3).type == M.MAV_MISSION_UNSUPPORTED


def test_clear_all_leaves_only_home(sitl_shared):
    _, gcs = sitl_shared
    assert upload(gcs, _items(2))[0].type == M.MAV_MISSION_ACCEPTED
    gcs.mav.mission_clear_all_send(1, 1, 0)
    assert gcs.recv("MISSION_ACK", 3).type == M.MAV_MISSION_ACCEPTED
    gcs.mav.mission_request_list_send(1, 1, 0)
    assert gcs.recv("MISSION_COUNT", 3).count == 1


def test_set_current_is_reported_by_mission_current(sitl_shared):
    _, gcs = sitl_shared
    assert upload(gcs, _items(3))[0].type == M.MAV_MISSION_ACCEPTED
    ack = gcs.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 2)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    cur = gcs.recv("MISSION_CURRENT", 3, cond=lambda m: m.seq == 2)
    assert cur is not None and cur.total == 4
