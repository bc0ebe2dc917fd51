"""The emulator's MAVLink face: heartbeat, modes, arming, commands and their ACKs (one real process
for the module; the tests of an emulator started with other flags or state run it in process,
``sitl_local``, with every frame encoded and decoded as on the wire)."""

from __future__ import annotations

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink


def test_heartbeat_is_ardusub_disarmed_manual(sitl_shared):
    _, gcs = sitl_shared
    hb = gcs.recv("HEARTBEAT", 5)
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_SUBMARINE, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.base_mode == 81 and hb.system_status == M.MAV_STATE_STANDBY
    assert mavutil.mode_mapping_sub[hb.custom_mode] == "MANUAL"
    assert mavutil.mode_string_v10(hb) == "MANUAL"
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 framing


def test_heartbeat_rate_is_one_hertz_of_sim_time(sitl_shared):
    _, gcs = sitl_shared
    stamps = []
    for _ in range(4):
        gcs.recv("HEARTBEAT", 5)
        att = gcs.recv("ATTITUDE", 2)
        stamps.append(att.time_boot_ms)
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert all(900 <= g <= 1100 for g in gaps), gaps


@pytest.mark.parametrize("name", ["STABILIZE", "ALT_HOLD", "POSHOLD", "GUIDED", "MANUAL"])
def test_do_set_mode_is_acked_and_heartbeat_shows_the_mode(sitl_shared, name):
    _, gcs = sitl_shared
    ack = gcs.set_mode(name)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    hb = gcs.wait_mode(name, 5)
    assert hb is not None and mavutil.mode_mapping_sub[hb.custom_mode] == name
    assert bool(hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED) == (name in ("POSHOLD", "GUIDED"))


def test_set_mode_message_changes_mode_without_ack(sitl_shared):
    _, gcs = sitl_shared
    gcs.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0)  # STABILIZE
    assert gcs.wait_mode("STABILIZE", 5) is not None
    assert gcs.recv("COMMAND_ACK", 1.0) is None
    assert gcs.set_mode("MANUAL").result == M.MAV_RESULT_ACCEPTED


def test_auto_without_mission_fails(sitl_shared):
    _, gcs = sitl_shared
    assert gcs.set_mode("AUTO").result == M.MAV_RESULT_FAILED


def test_unknown_command_is_unsupported(sitl_shared):
    _, gcs = sitl_shared
    ack = gcs.command(M.MAV_CMD_DO_FENCE_ENABLE, 1)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED
    assert (ack.target_system, ack.target_component) == (255, 190)


def test_request_message_autopilot_version_names_ardusub_4_5(sitl_shared):
    _, gcs = sitl_shared
    ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    ver = gcs.recv("AUTOPILOT_VERSION", 3)
    v = ver.flight_sw_version
    assert (v >> 24, (v >> 16) & 0xFF, v & 0xFF) == (4, 5, 255)
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED


def test_request_message_unknown_id_fails(sitl_shared):
    _, gcs = sitl_shared
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 9999).result == M.MAV_RESULT_FAILED


def test_set_message_interval_changes_attitude_rate(sitl_shared):
    _, gcs = sitl_shared
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 500_000)  # 2 Hz
    assert ack.result == M.MAV_RESULT_ACCEPTED
    gcs.recv("ATTITUDE", 2)
    a = gcs.recv("ATTITUDE", 3)
    b = gcs.recv("ATTITUDE", 3)
    assert 450 <= b.time_boot_ms - a.time_boot_ms <= 550
    assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0).result == M.MAV_RESULT_ACCEPTED
    a = gcs.recv("ATTITUDE", 3)
    b = gcs.recv("ATTITUDE", 3)
    assert 90 <= b.time_boot_ms - a.time_boot_ms <= 110


def test_request_data_stream_zero_stops_a_stream(sitl_shared):
    _, gcs = sitl_shared
    gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA2, 0, 0)
    for _ in range(2):  # two heartbeats later everything queued before the request is read
        gcs.recv("HEARTBEAT", 3)
    assert gcs.recv("VFR_HUD", 1.5) is None
    gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA2, 10, 1)
    assert gcs.recv("VFR_HUD", 3) is not None


def test_arm_then_disarm_acked_and_reported(sitl_shared):
    _, gcs = sitl_shared
    assert gcs.arm().result == M.MAV_RESULT_ACCEPTED
    hb = gcs.recv("HEARTBEAT", 5, cond=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.base_mode == 209 and hb.system_status == M.MAV_STATE_ACTIVE
    assert gcs.arm().result == M.MAV_RESULT_ACCEPTED  # already armed
    assert gcs.disarm().result == M.MAV_RESULT_ACCEPTED
    assert gcs.recv("HEARTBEAT", 5, cond=lambda m: m.base_mode == 81) is not None


def test_arm_with_bad_param1_is_unsupported(sitl_shared):
    _, gcs = sitl_shared
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 2).result == M.MAV_RESULT_UNSUPPORTED


def test_failing_arming_check_fails_with_prearm_text_and_force_arm_succeeds(sitl_shared):
    _, gcs = sitl_shared
    assert gcs.set_param("BATT_ARM_VOLT", 30.0).param_value == 30.0
    try:
        ack = gcs.arm()
        assert ack.result == M.MAV_RESULT_FAILED
        text = gcs.recv("STATUSTEXT", 3, cond=lambda m: m.text.startswith("PreArm:"))
        assert text is not None and "arming voltage" in text.text
        assert gcs.arm(force=True).result == M.MAV_RESULT_ACCEPTED
        assert gcs.disarm().result == M.MAV_RESULT_ACCEPTED
    finally:
        gcs.set_param("BATT_ARM_VOLT", 0.0)


def test_mission_start_needs_armed(sitl_shared):
    _, gcs = sitl_shared
    assert gcs.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_FAILED


def test_timesync_is_answered(sitl_shared):
    _, gcs = sitl_shared
    gcs.mav.timesync_send(0, 123456789)
    reply = gcs.recv("TIMESYNC", 3, cond=lambda m: m.ts1 == 123456789)
    assert reply is not None and reply.tc1 > 0


def test_pilot_input_from_another_sysid_is_ignored(sitl_shared):
    proc, gcs = sitl_shared
    from sitl_harness import Gcs

    other = Gcs(proc.port, sysid=200, speedup=10)
    try:
        other.heartbeat()
        for _ in range(5):
            other.mav.rc_channels_override_send(1, 1, 1500, 1500, 1800, 1500, 1800, 1500, 1500, 1500)
        rc = gcs.recv("RC_CHANNELS", 3)
        rc = gcs.recv("RC_CHANNELS", 3)
        assert rc.chan3_raw == 1500 and rc.chan5_raw == 1500
        for _ in range(3):
            gcs.mav.rc_channels_override_send(1, 1, 1500, 1500, 1800, 1500, 1800, 1500, 1500, 1500)
        rc = gcs.recv("RC_CHANNELS", 3, cond=lambda m: m.chan3_raw == 1800)
        assert rc is not None and rc.chan5_raw == 1800
    finally:
        other.close()


@pytest.mark.sitl_args("--no-position")
def test_no_position_refuses_position_modes_with_ardusub_text(sitl_local):
    _, gcs = sitl_local
    for name in ("GUIDED", "AUTO", "POSHOLD"):
        assert gcs.set_mode(name).result == M.MAV_RESULT_FAILED
        text = gcs.recv("STATUSTEXT", 3, cond=lambda m: m.text.startswith("Mode change failed"))
        assert text.text == f"Mode change failed: {name} requires position"
    assert gcs.set_mode("ALT_HOLD").result == M.MAV_RESULT_ACCEPTED
    assert gcs.recv("GLOBAL_POSITION_INT", 1.5) is None and gcs.recv("LOCAL_POSITION_NED", 0.5) is None


@pytest.mark.sitl_args("--no-position")
def test_set_gps_global_origin_accepted_once(sitl_local):
    _, gcs = sitl_local
    gcs.mav.set_gps_global_origin_send(1, 338103130, -1183938670, 0)
    first = gcs.recv("GPS_GLOBAL_ORIGIN", 3)
    assert first is not None and first.latitude == 338103130
    gcs.mav.set_gps_global_origin_send(1, 100000000, 100000000, 0)
    assert gcs.recv("GPS_GLOBAL_ORIGIN", 1.5) is None


def test_mavlink1_frames_are_accepted(sitl_shared):
    _, gcs = sitl_shared
    msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HOME_POSITION,
                                         0, 0, 0, 0, 0, 0)
    buf = msg.pack(gcs.mav, force_mavlink1=True)
    assert buf[0] == 0xFE  # MAVLink 1 start byte
    gcs.conn.write(buf)
    ack = gcs.recv("COMMAND_ACK", 3, cond=lambda m: m.command == M.MAV_CMD_REQUEST_MESSAGE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    home = gcs.recv("HOME_POSITION", 3)
    assert home.latitude == 338103130 and home.altitude == 0


def test_do_set_home_by_command_int_moves_home(sitl_local):
    _, gcs = sitl_local
    lat, lon = 338104000, -1183938000
    gcs.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 0, lat, lon, 0.0)
    ack = gcs.recv("COMMAND_ACK", 3, cond=lambda m: m.command == M.MAV_CMD_DO_SET_HOME)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    home = gcs.recv("HOME_POSITION", 3)
    assert (home.latitude, home.longitude) == (lat, lon)
    assert home.x > 9.0  # about 9.9 m north of the EKF origin


def test_duration_run_prints_startup_line_and_json_summary_last():
    import json
    import subprocess
    import sys

    from sitl_harness import REPO, free_udp_port

    res = subprocess.run([sys.executable, "-m", "sitl", "--listen", f"127.0.0.1:{free_udp_port()}", "--speedup", "max",
                          "--duration", "2"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert res.returncode == 0, res.stderr
    assert res.stderr.startswith("companion-sitl: bluerov2-heavy listening on udp 127.0.0.1:")
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["time_s"] == 2.0 and summary["collisions"] == 0
    assert {"distance_m", "energy_wh", "dangerous_passes", "final_pose"} <= set(summary)


def test_bad_listen_address_is_a_one_line_error():
    from cli_harness import run_cli

    res = run_cli("--listen", "127.0.0.1:99999", "--duration", "0", module="sitl")
    assert res.returncode == 2 and res.stderr.strip() == \
        "companion-sitl: error: --listen '127.0.0.1:99999': port 99999 is outside 1..65535"
