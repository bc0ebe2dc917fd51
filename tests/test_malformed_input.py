"""Malformed input: random bytes, truncated frames, bad CRC, NaN/inf and out-of-range setpoints,
commands and mission items. Neither program crashes or acts on a bad frame; bad setpoints and
mission items are refused (MAV_RESULT / MAV_MISSION_* codes) and counted."""

from __future__ import annotations

import math
import os
import socket
import time
from functools import lru_cache

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.mavlink.link import memory_pair, new_parser
from lab.testing.fuzz import fuzz
from sitl.emulator import Emulator, EmulatorConfig

from pymavlink.dialects.v20 import ardupilotmega as M

from sitl_harness import REPO

MISSION = str(REPO / "missions" / "simple-20.toml")
floats = st.floats(allow_nan=True, allow_infinity=True, width=32)
FAST = settings(max_examples=150, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])  # repeatable, writes no .hypothesis folder


def as_received(msg, src=(255, 190)):
    """``msg`` as the emulator's link would hand it over (encoded, then decoded)."""
    raw = bytes(msg.pack(M.MAVLink(None, *src)))
    (out,) = new_parser().parse_buffer(raw)
    return out


@lru_cache(maxsize=1)
def guided_emulator() -> Emulator:
    return fresh_guided_emulator()


def fresh_guided_emulator() -> Emulator:
    """An emulator armed in GUIDED (its own, for a test that flies it)."""
    emu = Emulator(EmulatorConfig(seed=3))
    emu.handle(as_received(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 2989,
                                                          0, 0, 0, 0, 0)))
    emu.handle(as_received(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)))
    assert emu.ap.armed and emu.ap.guided_allowed()
    return emu


# -- the frame parser ------------------------------------------------------------------------------------
@FAST
@given(st.binary(max_size=600))
def test_random_bytes_never_break_a_link_and_only_valid_frames_come_out(data):
    a, b = memory_pair()
    try:
        for _, msg, raw, _ in b.ingest(data):
            again = new_parser().parse_buffer(raw)  # a delivered frame is a whole, CRC-valid frame
            assert again and again[0].get_type() == msg.get_type() != "BAD_DATA"
    finally:
        a.close()
        b.close()


@FAST
@given(st.integers(0, 40), st.integers(0, 7), st.data())
def test_a_damaged_frame_is_never_delivered(cut, bit, data):
    good = bytes(M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(M.MAVLink(None, 255, 190)))
    i = data.draw(st.integers(0, len(good) - 1))
    bad = bytearray(good)
    bad[i] ^= 1 << bit
    a, b = memory_pair()
    try:
        assert b.ingest(good[: max(0, len(good) - 1 - cut)]) == []  # truncated
        got = b.ingest(bytes(bad))
        # A flipped bit is caught by the CRC, except in the message id when it names no known message:
        # then the frame is an opaque UNKNOWN_n (forwarded by a router, acted on by no handler).
        assert got == [] or (len(got) == 1 and got[0][1].get_msgId() not in M.mavlink_map)
        assert b.counters.bad_crc >= 1
    finally:
        a.close()
        b.close()


# -- emulator: setpoints, commands, mission items ------------------------------------------------------
@FAST
@given(floats, floats, floats, floats, floats, floats, floats, floats,
       st.sampled_from([0b110111111000, 0b110111000111, 0b110111000000, 0b100111111000]),
       st.sampled_from([1, 7, 8, 9, 12]))
def test_local_setpoints_with_nan_inf_or_absurd_values_are_refused_and_counted(x, y, z, vx, vy, vz, yaw, rate,
                                                                               mask, frame):
    emu = guided_emulator()
    g = emu.ap.guided
    before = emu.link.rejected["setpoints"]
    g.kind = None
    emu.handle(as_received(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z, vx, vy, vz,
                                                                           0, 0, 0, yaw, rate)))
    stored = [g.north_m, g.east_m, g.depth_m, g.vn_m_s, g.ve_m_s, g.vd_m_s,
              *(v for v in (g.yaw_rad, g.yaw_rate_rad_s) if v is not None)]
    accepted = g.kind is not None
    assert accepted != (emu.link.rejected["setpoints"] == before + 1)
    if accepted:
        assert all(math.isfinite(v) for v in stored)


@FAST
@given(floats, floats, floats, floats, floats, st.integers(-2**31, 2**31 - 1), st.integers(-2**31, 2**31 - 1))
def test_global_setpoints_never_store_nan_or_inf(alt, vx, vy, vz, yaw, lat, lon):
    emu = guided_emulator()
    g = emu.ap.guided
    emu.handle(as_received(M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b100111000000, lat, lon, alt, vx, vy, vz, 0, 0, 0, yaw, 0)))
    assert all(math.isfinite(v) for v in (g.north_m, g.east_m, g.depth_m, g.vn_m_s, g.ve_m_s, g.vd_m_s))


@FAST
@given(st.lists(floats, min_size=4, max_size=4), floats)
def test_attitude_targets_with_bad_quaternions_are_refused(q, thrust):
    emu = guided_emulator()
    g = emu.ap.guided
    before = emu.link.rejected["setpoints"]
    emu.handle(as_received(M.MAVLink_set_attitude_target_message(0, 1, 1, 0, q, 0, 0, 0, thrust)))
    ok = all(math.isfinite(v) for v in (*q, thrust)) and sum(v * v for v in q) > 1e-6
    assert (emu.link.rejected["setpoints"] == before) == ok
    assert all(math.isfinite(v) for v in (g.roll_rad, g.pitch_rad, g.thrust))


@pytest.mark.parametrize("command, params", [
    (M.MAV_CMD_DO_SET_MODE, (math.nan, 4)), (M.MAV_CMD_SET_MESSAGE_INTERVAL, (math.inf, 1e5)),
    (M.MAV_CMD_REQUEST_MESSAGE, (math.nan,)), (M.MAV_CMD_CONDITION_YAW, (math.nan, 10, 1, 0)),
    (M.MAV_CMD_DO_SET_MISSION_CURRENT, (-math.inf,)),
])
def test_commands_with_nan_or_inf_get_a_denied_ack(command, params):
    emu = guided_emulator()
    p = list(params) + [0.0] * (7 - len(params))
    replies = emu.handle(as_received(M.MAVLink_command_long_message(1, 1, command, 0, *p)))
    acks = [r for r in replies if r.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [(command, M.MAV_RESULT_DENIED)]


@FAST
@given(floats, floats, floats, floats, st.integers(-2**31, 2**31 - 1), st.integers(-2**31, 2**31 - 1), floats,
       st.sampled_from([M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_DO_CHANGE_SPEED, 31337]))
def test_mission_items_with_bad_fields_get_a_mission_error_and_are_counted(p1, p2, p3, p4, x, y, z, command):
    emu = Emulator(EmulatorConfig(seed=4))
    mp = emu.link.missions
    out = emu.handle(as_received(M.MAVLink_mission_count_message(1, 1, 2, 0)))
    out = emu.handle(as_received(M.MAVLink_mission_item_int_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0)))
    out = emu.handle(as_received(M.MAVLink_mission_item_int_message(
        1, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 1, p1, p2, p3, p4, x, y, z, 0)))
    (ack,) = [m for m in out if m.get_type() == "MISSION_ACK"]
    if ack.type == M.MAV_MISSION_ACCEPTED:
        it = emu.ap.mission.items[1]
        assert all(math.isfinite(v) for v in (it.param1, it.param2, it.param3, it.z)) and mp.rejected_items == 0
        assert -900_000_000 <= it.x <= 900_000_000 and -1_800_000_000 <= it.y <= 1_800_000_000
    else:
        assert mp.rejected_items == 1 and len(emu.ap.mission.items) == 1


# -- both programs, fuzzed ----------------------------------------------------------------------------------
def test_a_small_fuzz_run_crashes_neither_program():
    report = fuzz(4000, seed=11, mission=MISSION, step_every=50)
    assert report.crashes == []
    assert report.frames == 4000
    assert 0 < report.delivered["emulator"] < report.frames and report.bad_crc["emulator"] > 0
    assert report.delivered["companion"] == report.delivered["emulator"] == report.delivered["parser"]


def test_the_emulator_process_survives_garbage_and_a_flood_and_still_answers():
    from sitl_harness import Gcs, SitlProcess
    import numpy as np

    proc = SitlProcess(speedup=20.0)
    gcs = Gcs(proc.port, speedup=20.0)
    rng = np.random.default_rng(5)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert gcs.wait_heartbeat(20) is not None
        good = bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(M.MAVLink(None, 255, 190)))
        for i in range(3000):  # random bytes, truncated and corrupted frames, at far above any real rate
            junk = bytes(rng.integers(0, 256, int(rng.integers(1, 280))).astype(np.uint8))
            frame = (junk, good[: int(rng.integers(1, len(good)))], good[:-1] + b"\x00")[i % 3]
            sock.sendto(frame, ("127.0.0.1", proc.port))
            if i % 500 == 0:
                time.sleep(0.01)
        gcs.flush()
        for _ in range(3):  # as a GCS retries a command (the backlog may still be draining on a loaded machine)
            ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            if ack is not None:
                break
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert proc.proc.poll() is None
    finally:
        sock.close()
        gcs.close()
        summary = proc.stop()
    assert summary is not None and summary["link"]["bad_crc"] > 0
    assert "Traceback" not in proc.stderr


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (Linux /proc)."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="needs Linux /proc")
def test_a_flood_from_3000_addresses_leaves_the_emulator_neither_busy_nor_deaf():
    """Garbage and valid heartbeats from 3000 loopback addresses: afterwards the emulator (real
    time) sends its telemetry to a bounded number of peers, so it is not busy, and still answers."""
    from sitl_harness import Gcs, SitlProcess

    proc = SitlProcess(speedup=1.0)
    gcs = Gcs(proc.port, speedup=1.0)
    good = bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(M.MAVLink(None, 255, 190)))
    try:
        assert gcs.wait_heartbeat(20) is not None
        for i in range(3000):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.sendto(b"\x00" if i % 2 else good, ("127.0.0.1", proc.port))
            if i % 50 == 49:
                time.sleep(0.005)  # let it read: a full socket buffer would drop the rest
        time.sleep(0.5)
        cpu0, t0 = _cpu_s(proc.proc.pid), time.monotonic()
        time.sleep(2.0)
        busy = (_cpu_s(proc.proc.pid) - cpu0) / (time.monotonic() - t0)
        assert busy < 0.2, f"the emulator used {busy:.0%} of a core after the flood"
        gcs.flush()
        ack = None
        for _ in range(3):
            ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            if ack is not None:
                break
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    finally:
        gcs.close()
        summary = proc.stop()
    assert summary is not None and summary["link"]["peers_refused"] > 0


if os.environ.get("UWC_FUZZ_FRAMES"):  # opt-in long run: UWC_FUZZ_FRAMES=1000000 pytest -k long_fuzz
    def test_long_fuzz():
        assert fuzz(int(os.environ["UWC_FUZZ_FRAMES"]), seed=0, mission=MISSION).crashes == []


# -- absurd but well-formed mission values: what ArduSub does with them --------------------------------------
def _upload(emu, items) -> int:
    """Upload ``items`` ((frame, command, p1, p2, x, y, z) after home) to the emulator; the MISSION_ACK type."""
    emu.handle(as_received(M.MAVLink_mission_count_message(1, 1, len(items) + 1, 0)))
    out = emu.handle(as_received(M.MAVLink_mission_item_int_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0)))
    for seq, (frame, command, p1, p2, x, y, z) in enumerate(items, start=1):
        out = emu.handle(as_received(M.MAVLink_mission_item_int_message(
            1, 1, seq, frame, command, 0, 1, p1, p2, 0, 0, x, y, z, 0)))
    acks = [m for m in out if m.get_type() == "MISSION_ACK"]
    return acks[-1].type if acks else -1


@pytest.mark.parametrize("z, result", [(1e6, M.MAV_MISSION_INVALID_PARAM7), (-83000.0, M.MAV_MISSION_INVALID_PARAM7),
                                       (-5000.0, M.MAV_MISSION_ACCEPTED), (82999.0, M.MAV_MISSION_ACCEPTED)])
def test_waypoint_altitudes_beyond_what_a_location_holds_are_refused_as_ardupilot_does(z, result):
    """AP_Mission refuses |alt| >= 83 km (LOCATION_ALT_MAX_M) with INVALID_PARAM7 and stores the rest."""
    emu = Emulator(EmulatorConfig(seed=4))
    lat, lon = int(emu.ap.home.lat_deg * 1e7), int(emu.ap.home.lon_deg * 1e7)
    assert _upload(emu, [(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 0, lat, lon, z)]) == result


def test_an_absurd_speed_and_depth_in_auto_end_at_the_thrusters_limit_and_the_seabed():
    """DO_CHANGE_SPEED 1e9 m/s is taken (ArduSub's WPNav has no upper bound) and a waypoint at
    5000 m depth is stored: the emulated vehicle goes no faster than its thrusters allow and
    stops on the seabed, with every state value finite."""
    emu = fresh_guided_emulator()
    north = emu.ap.home.lat_deg + 20.0 / 111_320.0
    lat, lon = int(north * 1e7), int(emu.ap.home.lon_deg * 1e7)
    assert _upload(emu, [(M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 1, 1e9, 0, 0, 0),
                         (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 0, lat, lon, -5000.0)]) \
        == M.MAV_MISSION_ACCEPTED
    emu.handle(as_received(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0, 0)))
    fastest, deepest = 0.0, 0.0
    while emu.time_s < 150.0:
        for m in emu.step():
            if m.get_type() == "LOCAL_POSITION_NED":
                assert all(math.isfinite(v) for v in (m.x, m.y, m.z, m.vx, m.vy, m.vz))
                fastest, deepest = max(fastest, math.hypot(m.vx, m.vy)), max(deepest, m.z)
    assert emu.ap.wp_speed_cm_s == pytest.approx(1e11)
    assert 0.3 < fastest < 3.0  # a BlueROV2 Heavy tops out near 1.5 m/s
    assert 40.0 < deepest <= 50.0  # the emulator's seabed is at 50 m


def test_a_speed_under_wpnav_minimum_is_accepted_and_ignored_as_ardupilot_does():
    emu = fresh_guided_emulator()
    before = emu.ap.wp_speed_cm_s
    out = emu.handle(as_received(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 0.1, -1,
                                                                0, 0, 0, 0)))
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [M.MAV_RESULT_ACCEPTED]
    assert emu.ap.wp_speed_cm_s == before


def test_rc_channels_report_the_override_the_vehicle_applies_not_the_raw_value():
    emu = fresh_guided_emulator()
    emu.handle(as_received(M.MAVLink_rc_channels_override_message(1, 1, 50000, 1, 1500, 1700, 65535, 65535, 65535,
                                                                   65535)))
    rc = emu.link.build(M.MAVLINK_MSG_ID_RC_CHANNELS, emu.time_s)
    assert (rc.chan1_raw, rc.chan2_raw, rc.chan3_raw, rc.chan4_raw) == (1900, 1100, 1500, 1700)
