"""The emulator's MAV_CMD handling (sitl.autopilot.commands): COMMAND_LONG / COMMAND_INT decoded into
seven parameters, dispatched through one handler table; one COMMAND_ACK per command, a command
without a handler answered MAV_RESULT_UNSUPPORTED (as ArduPilot's GCS_MAVLINK)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from sitl.autopilot import modes
from sitl.autopilot.commands import COMMANDS, decode_command, run_command
from sitl.emulator import Emulator, EmulatorConfig


def as_received(msg, src=(255, 190)):
    """``msg`` as the emulator's link hands it over (encoded, then decoded)."""
    return M.MAVLink(None).parse_buffer(bytes(msg.pack(M.MAVLink(None, *src))))[0]


def command(emu, cmd, *params):
    p = list(params) + [0.0] * (7 - len(params))
    replies = emu.handle(as_received(M.MAVLink_command_long_message(1, 1, cmd, 0, *p)))
    acks = [r for r in replies if r.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].command == cmd
    return acks[0].result, [r for r in replies if r.get_type() != "COMMAND_ACK"]


def test_a_command_without_a_handler_is_unsupported():
    emu = Emulator(EmulatorConfig(seed=1))
    assert 31337 not in COMMANDS and M.MAV_CMD_NAV_TAKEOFF not in COMMANDS
    assert command(emu, 31337, 1, 2)[0] == M.MAV_RESULT_UNSUPPORTED
    assert command(emu, M.MAV_CMD_NAV_TAKEOFF)[0] == M.MAV_RESULT_UNSUPPORTED


def test_dispatch_runs_the_handler_of_the_command_and_passes_its_parameters():
    calls = []

    def handler(link, p, out):
        calls.append((link, p))
        out.append("reply")
        return M.MAV_RESULT_IN_PROGRESS

    out = []
    table = {7: handler}
    assert run_command("link", 7, [1.0] * 7, out, table=table) == M.MAV_RESULT_IN_PROGRESS
    assert calls == [("link", [1.0] * 7)] and out == ["reply"]
    assert run_command("link", 8, [0.0] * 7, out, table=table) == M.MAV_RESULT_UNSUPPORTED and len(calls) == 1


def test_command_int_carries_lat_lon_in_dege7_for_global_frames_only():
    glob = decode_command(M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_SET_HOME, 0, 0,
                                                       0, 0, 0, 0, 338103130, -1183938670, -1.5))
    assert glob.is_int and glob.params[4:] == pytest.approx((33.810313, -118.393867, -1.5))
    local = decode_command(M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_DO_SET_HOME, 0, 0,
                                                         0, 0, 0, 0, 12, 34, 0))
    assert local.params[4:6] == (12.0, 34.0)
    long = decode_command(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_HOME, 0, 1, 2, 3, 4, 5, 6, 7))
    assert not long.is_int and long.params == (1, 2, 3, 4, 5, 6, 7)


def test_arm_then_disarm_is_accepted_and_an_unknown_arm_value_is_unsupported():
    emu = Emulator(EmulatorConfig(seed=1))
    assert command(emu, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)[0] == M.MAV_RESULT_ACCEPTED and emu.ap.armed
    assert command(emu, M.MAV_CMD_COMPONENT_ARM_DISARM, 3)[0] == M.MAV_RESULT_UNSUPPORTED
    assert command(emu, M.MAV_CMD_COMPONENT_ARM_DISARM, 0)[0] == M.MAV_RESULT_ACCEPTED and not emu.ap.armed


def test_condition_yaw_needs_a_mode_with_a_heading_target():
    emu = Emulator(EmulatorConfig(seed=1))
    assert command(emu, M.MAV_CMD_CONDITION_YAW, 90, 10, 1, 0)[0] == M.MAV_RESULT_FAILED  # MANUAL
    assert emu.ap.set_mode(modes.GUIDED)
    assert command(emu, M.MAV_CMD_CONDITION_YAW, 90, 10, 1, 0)[0] == M.MAV_RESULT_ACCEPTED
    assert emu.ap.mode.yaw_target == pytest.approx(math.pi / 2)


def test_request_message_answers_with_the_message_after_the_ack():
    emu = Emulator(EmulatorConfig(seed=1))
    result, replies = command(emu, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert result == M.MAV_RESULT_ACCEPTED and [r.get_type() for r in replies] == ["AUTOPILOT_VERSION"]
    assert command(emu, M.MAV_CMD_REQUEST_MESSAGE, 999)[0] == M.MAV_RESULT_FAILED
