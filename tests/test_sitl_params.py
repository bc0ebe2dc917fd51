"""Parameter protocol and .parm persistence of the emulator: the protocol on the in-process emulator
(``sitl_local``: every frame encoded and decoded, as on the wire), ``--params`` and its warnings on a
real process, plus the pure table. Parameters over a real link: test_sitl_mavsdk, test_sitl_mavproxy,
test_reliability (a full fetch through the companion)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.autopilot.params import Params, read_param_file, write_param_file
from companion.errors import ParamFileError

M = mavlink


def _read_all(gcs, timeout_s=15.0):
    gcs.mav.param_request_list_send(1, 1)
    values = {}
    count = None
    while True:
        msg = gcs.recv("PARAM_VALUE", 2.0)
        if msg is None:
            break
        values[msg.param_index] = (msg.param_id, msg.param_value, msg.param_type)
        count = msg.param_count
        if len(values) == count:
            break
    return count, values


def test_param_list_streams_every_index_once_with_ardusub_defaults(sitl_local):
    _, gcs = sitl_local
    count, values = _read_all(gcs)
    assert count == len(Params()) and sorted(values) == list(range(count))
    by_name = {name: (v, t) for name, v, t in values.values()}
    assert by_name["SYSID_MYGCS"] == (255.0, M.MAV_PARAM_TYPE_INT16)
    assert by_name["WPNAV_SPEED"][0] == 100.0 and by_name["WPNAV_RADIUS"][0] == 200.0
    assert by_name["FS_GCS_ENABLE"][0] == 2 and by_name["FS_PILOT_TIMEOUT"][0] == pytest.approx(3.0)
    assert by_name["ATC_RAT_RLL_P"][0] == pytest.approx(0.135) and by_name["PSC_POSZ_P"][0] == 3.0
    assert by_name["SR0_EXTRA1"][0] == 10 and by_name["FRAME_CONFIG"][0] == 2  # BlueROV2 Heavy: 6DOF


def test_param_list_sends_the_version_banner(sitl_local):
    _, gcs = sitl_local
    gcs.mav.param_request_list_send(1, 1)
    banner = gcs.recv("STATUSTEXT", 3, cond=lambda m: m.text.startswith("ArduSub"))
    frame = gcs.recv("STATUSTEXT", 3, cond=lambda m: m.text.startswith("Frame:"))
    assert banner.text.startswith("ArduSub V4.5") and frame.text == "Frame: VECTORED_6DOF"


def test_param_read_by_name_and_by_index(sitl_local):
    _, gcs = sitl_local
    gcs.mav.param_request_read_send(1, 1, b"WPNAV_RADIUS", -1)
    by_name = gcs.recv("PARAM_VALUE", 3, cond=lambda m: m.param_id == "WPNAV_RADIUS")
    gcs.mav.param_request_read_send(1, 1, b"", by_name.param_index)
    by_index = gcs.recv("PARAM_VALUE", 3, cond=lambda m: m.param_index == by_name.param_index)
    assert by_index.param_id == "WPNAV_RADIUS" and by_index.param_value == 200.0


def test_param_set_echoes_and_sticks(sitl_local):
    _, gcs = sitl_local
    echo = gcs.set_param("PILOT_SPEED_UP", 150)
    assert echo.param_value == 150 and echo.param_index == 65535
    gcs.mav.param_request_read_send(1, 1, b"PILOT_SPEED_UP", -1)
    assert gcs.recv("PARAM_VALUE", 3, cond=lambda m: m.param_id == "PILOT_SPEED_UP").param_value == 150
    gcs.set_param("PILOT_SPEED_UP", 100)


@pytest.mark.parametrize("name,value", [("NO_SUCH_PARAM", 1.0), ("WPNAV_SPEED", math.nan)])
def test_param_set_unknown_or_nan_gets_no_reply(sitl_local, name, value):
    _, gcs = sitl_local
    gcs.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    assert gcs.recv("PARAM_VALUE", 1.5, cond=lambda m: m.param_id == name) is None


def test_params_file_round_trip(tmp_path):
    params = Params()
    params.set("WPNAV_SPEED", 55.5)
    params.set("FS_GCS_ENABLE", 3)
    path = tmp_path / "sub.parm"
    write_param_file(path, params)
    loaded = read_param_file(path)
    assert loaded["WPNAV_SPEED"] == 55.5 and loaded["FS_GCS_ENABLE"] == 3 and len(loaded) == len(params)


def test_params_file_bad_line_names_the_line(tmp_path):
    path = tmp_path / "bad.parm"
    path.write_text("# comment\nWPNAV_SPEED 100\nWPNAV_RADIUS abc\n")
    with pytest.raises(ParamFileError, match="bad.parm:3"):
        read_param_file(path)


def _emulator_with_params(path):
    """An emulator process on ``--params path``: check it serves WPNAV_SPEED 120, stop; returns the
    process (its stderr lines in ``.errors``)."""
    from sitl_harness import Gcs, SitlProcess

    proc = SitlProcess("--params", str(path), speedup=10)
    gcs = Gcs(proc.port)
    try:
        assert gcs.wait_heartbeat() is not None
        gcs.mav.param_request_read_send(1, 1, b"WPNAV_SPEED", -1)
        assert gcs.recv("PARAM_VALUE", 3, cond=lambda m: m.param_id == "WPNAV_SPEED").param_value == 120
    finally:
        gcs.close()
        proc.stop()
    return proc


def test_param_set_is_persisted_to_params_file(tmp_path):
    from sitl_harness import LocalGcs, LocalVehicle

    path = tmp_path / "sub.parm"
    path.write_text("WPNAV_SPEED 120\n")
    vehicle = LocalVehicle("--params", str(path))
    gcs = LocalGcs(vehicle, speedup=10)
    assert gcs.wait_heartbeat() is not None
    gcs.mav.param_request_read_send(1, 1, b"WPNAV_SPEED", -1)
    assert gcs.recv("PARAM_VALUE", 3, cond=lambda m: m.param_id == "WPNAV_SPEED").param_value == 120
    assert gcs.set_param("WPNAV_RADIUS", 80).param_value == 80
    gcs.close()
    vehicle.stop()  # saved at exit at the latest (PARAM_SAVE_DELAY_S after the change while running)
    saved = read_param_file(path)
    assert saved["WPNAV_RADIUS"] == 80 and saved["WPNAV_SPEED"] == 120


def test_bad_params_file_is_a_one_line_error(tmp_path):
    from cli_harness import run_cli

    path = tmp_path / "bad.parm"
    path.write_text("JUNK\n")
    res = run_cli("--params", str(path), "--duration", "0", module="sitl")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "bad.parm:1" in res.stderr


def test_unknown_names_in_a_params_file_are_left_out_with_a_warning_naming_file_and_line(tmp_path):
    path = tmp_path / "sub.parm"
    path.write_text("WPNAV_SPEED 120\nNOT_A_PARAM 3\n# comment\nFS_GCS_ENABLE 3\n")
    warnings: list[str] = []
    loaded = read_param_file(path, known=Params(), warnings=warnings)
    assert loaded == {"WPNAV_SPEED": 120.0, "FS_GCS_ENABLE": 3.0}
    assert warnings == [f"{path}:2: ignored unknown param NOT_A_PARAM"]


def test_the_emulator_warns_of_unknown_params_and_loads_the_known_ones(tmp_path):
    path = tmp_path / "sub.parm"
    path.write_text("WPNAV_SPEED 120\nFS_GCS_ENABEL 3\n")
    proc = _emulator_with_params(path)
    assert f"companion-sitl: warning: {path}:2: ignored unknown param FS_GCS_ENABEL" in proc.errors
    assert proc.errors[0].startswith("companion-sitl: bluerov2-heavy listening on udp")  # startup line first


def test_a_burst_of_param_sets_writes_the_params_file_once_after_the_delay(tmp_path):
    """--params is not rewritten on every PARAM_SET: PARAM_SAVE_DELAY_S of vehicle time after
    the first change, with the last values (and at exit, Emulator.save_params)."""
    from companion.mavlink.link import new_parser
    from sitl.emulator import PARAM_SAVE_DELAY_S, Emulator, EmulatorConfig

    path = tmp_path / "sub.parm"
    emu = Emulator(EmulatorConfig(seed=1, params_file=path))
    gcs = M.MAVLink(None, 255, 190)
    for i in range(200):
        raw = bytes(M.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 50.0 + i, M.MAV_PARAM_TYPE_REAL32).pack(gcs))
        (msg,) = new_parser().parse_buffer(raw)
        emu.handle(msg)
    assert not path.exists()  # 200 PARAM_SETs, no write yet
    while emu.time_s < PARAM_SAVE_DELAY_S - 0.1:
        emu.step()
    assert not path.exists()
    while emu.time_s < PARAM_SAVE_DELAY_S + 0.1:
        emu.step()
    assert read_param_file(path)["WPNAV_SPEED"] == 249.0
    mtime = path.stat().st_mtime_ns
    for _ in range(100):
        emu.step()
    assert path.stat().st_mtime_ns == mtime  # nothing changed since: not written again
