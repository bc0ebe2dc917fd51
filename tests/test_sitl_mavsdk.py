"""MAVSDK against the real emulator process (issue 3: ground stations and libraries work unchanged).

Uses the native ``mavsdk`` package (>= 4: the ctypes binding of MAVSDK C++ v4, no mavsdk_server or
gRPC; the old gRPC wrapper is ``mavsdk-grpc`` now). MAVSDK connects as an ordinary GCS
(system 245, component 190) with ``udpout://`` to the emulator's listen port, as it would to a
vehicle's UDP input. One emulator and one MAVSDK instance serve the whole module; every test leaves
the vehicle disarmed in MANUAL with default parameters.

What MAVSDK cannot do with ArduSub (real ArduSub behaves the same, it is MAVSDK's side):
- flight modes: MAVSDK decodes an ArduPilot submarine's custom_mode with its Copter table (so
  MANUAL 19 reads UNKNOWN) and refuses to *set* any mode for MAV_TYPE_SUBMARINE ("Cannot translate
  flight mode to ArduPilot mode, for MAV_TYPE: 12"), hence also ``action.hold()`` and
  ``mission_raw.start_mission()`` fail client-side. DO_SET_MODE through ``mavlink_direct`` works.
- landed state / in-air: ArduSub sends no EXTENDED_SYS_STATE.
- ``health.is_global_position_ok``: false without a GPS (ArduSub with a DVL/USBL, no GPS).
"""

from __future__ import annotations

import asyncio
import json
import math
import time

import pytest

mavsdk = pytest.importorskip("mavsdk", minversion="4")

from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk, Vehicle  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError, ActionResult  # noqa: E402
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync, MavlinkMessage  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402

from sitl_harness import SitlProcess  # noqa: E402

pytestmark = pytest.mark.timeout(60)

SPEEDUP = 5.0  # the emulator's mission timeouts are simulated time (8 s cancel = 1.6 s wall here)
HOME = (33.810313, -118.393867)  # ArduSub's autotest home, the emulator's default
SUB_MODES = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "SURFACE": 9, "POSHOLD": 16, "MANUAL": 19}


class MavsdkVehicle:
    """The emulator plus a connected MAVSDK system, driven from one event loop."""

    def __init__(self) -> None:
        self.logs: list[str] = []
        mavsdk.log_subscribe(self._log)
        self.loop = asyncio.new_event_loop()
        self.proc = SitlProcess(speedup=SPEEDUP)
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self.system = None
        self.plugins: list = []

    def _log(self, level, message, _file, _line) -> bool:
        self.logs.append(f"{level.name} {message}")
        return True  # keep MAVSDK's console log out of the test output

    def why(self) -> str:
        return "MAVSDK log tail:\n" + "\n".join(self.logs[-15:])

    def run(self, coro, timeout_s: float = 10.0):
        return self.loop.run_until_complete(asyncio.wait_for(coro, timeout_s))

    def connect(self) -> None:
        async def go():
            await self.mavsdk.add_any_connection(f"udpout://127.0.0.1:{self.proc.port}")
            return await self.mavsdk.first_autopilot(timeout_s=20.0)

        self.system = self.run(go(), 25.0)
        if self.system is None:
            raise AssertionError(f"MAVSDK found no autopilot; {self.why()}\nemulator: {self.proc.stderr[-1000:]}")
        self.telemetry = self._plugin(TelemetryAsync)
        self.param = self._plugin(ParamAsync)
        self.action = self._plugin(ActionAsync)
        self.mission_raw = self._plugin(MissionRawAsync)
        self.direct = self._plugin(MavlinkDirectAsync)
        self.texts: list[str] = []  # every STATUSTEXT since connecting
        self._texts_task = self.loop.create_task(self._collect_texts())

    async def _collect_texts(self) -> None:
        async for text in self.telemetry.subscribe_status_text():
            self.texts.append(text.text)

    def _plugin(self, cls):
        plugin = cls(self.system)
        self.plugins.append(plugin)
        return plugin

    def first(self, subscription, pred=lambda v: True, timeout_s: float = 5.0):
        """The first value of a MAVSDK subscription (async generator) that satisfies ``pred``."""

        async def scan():
            try:
                async for value in subscription:
                    if pred(value):
                        return value
            finally:
                await subscription.aclose()

        try:
            return self.run(scan(), timeout_s)
        except (asyncio.TimeoutError, TimeoutError):
            raise AssertionError(f"no matching update within {timeout_s} s; {self.why()}") from None

    def poll(self, getter, pred, timeout_s: float = 5.0):
        """Call an async getter until its value satisfies ``pred`` (for values sent only on request)."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = self.run(getter())
            if pred(value):
                return value
            if time.monotonic() > deadline:
                raise AssertionError(f"{getter.__name__}: still {value} after {timeout_s} s; {self.why()}")
            self.run(asyncio.sleep(0.05))

    def command_long(self, command: int, *params: float) -> int:
        """COMMAND_LONG through mavlink_direct; the MAV_RESULT of its COMMAND_ACK."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        fields = {"target_system": 1, "target_component": 1, "command": command, "confirmation": 0,
                  **{f"param{i + 1}": v for i, v in enumerate(p)}}
        msg = MavlinkMessage(message_name="COMMAND_LONG", target_system_id=1, target_component_id=1,
                             fields_json=json.dumps(fields))
        ack = self.run(self.direct.send_command(msg))
        return json.loads(ack.fields_json)["result"]

    def set_mode(self, name_or_number) -> int:
        mode = SUB_MODES.get(name_or_number, name_or_number)
        return self.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def wait_custom_mode(self, mode: int) -> None:
        """The vehicle's own HEARTBEAT (not MAVSDK's decoding) shows ArduSub ``custom_mode``."""
        self.first(self.direct.subscribe_message("HEARTBEAT"),
                   lambda m: m.system_id == 1 and json.loads(m.fields_json)["custom_mode"] == mode)

    def close(self) -> dict | None:
        try:
            if self.system is not None:
                self._texts_task.cancel()
                self.loop.run_until_complete(asyncio.gather(self._texts_task, return_exceptions=True))
            for plugin in reversed(self.plugins):
                plugin.destroy()
            self.mavsdk.destroy()
            self.loop.run_until_complete(self.loop.shutdown_default_executor())
            self.loop.close()
        finally:
            mavsdk.log_unsubscribe()
            summary = self.proc.stop()
        return summary


@pytest.fixture(scope="module")
def vehicle():
    v = MavsdkVehicle()
    try:
        v.connect()
        yield v
    finally:
        summary = v.close()
        assert summary is not None and summary["armed"] is False, v.proc.stdout[-500:]


def test_connects_and_sees_an_ardupilot_submarine(vehicle):
    s = vehicle.system
    assert vehicle.run(s.is_connected())
    assert vehicle.run(s.get_system_id()) == 1
    assert vehicle.run(s.autopilot_type()) == Autopilot.ARDUPILOT
    assert vehicle.run(s.vehicle_type()) == Vehicle.SUBMARINE
    assert 1 in vehicle.run(s.component_ids())


def test_telemetry_values_arrive_and_are_sane(vehicle):
    tel = vehicle.telemetry
    att = vehicle.first(tel.subscribe_attitude_euler(), lambda a: not math.isnan(a.yaw_deg))
    assert abs(att.roll_deg) < 5 and abs(att.pitch_deg) < 5
    assert abs((att.yaw_deg - 185.0 + 180.0) % 360.0 - 180.0) < 5  # default heading 185

    pos = vehicle.first(tel.subscribe_position(), lambda p: not math.isnan(p.latitude_deg))
    assert abs(pos.latitude_deg - HOME[0]) < 1e-4 and abs(pos.longitude_deg - HOME[1]) < 1e-4
    assert -5.0 < pos.relative_altitude_m <= 0.5  # at the surface; depth is negative altitude
    hdg = vehicle.first(tel.subscribe_heading(), lambda h: not math.isnan(h.heading_deg))
    assert abs((hdg.heading_deg - 185.0 + 180.0) % 360.0 - 180.0) < 5

    home = vehicle.poll(tel.home, lambda h: not math.isnan(h.latitude_deg))  # HOME_POSITION on request
    assert (round(home.latitude_deg, 6), round(home.longitude_deg, 6)) == HOME

    bat = vehicle.first(tel.subscribe_battery(), lambda b: not math.isnan(b.voltage_v))
    assert 13.0 < bat.voltage_v < 17.0  # 4S Li-ion
    assert 50.0 < bat.remaining_percent <= 100.0

    assert vehicle.first(tel.subscribe_armed()) is False
    health = vehicle.first(tel.subscribe_health())
    assert health.is_gyrometer_calibration_ok and health.is_accelerometer_calibration_ok
    assert health.is_magnetometer_calibration_ok and health.is_home_position_ok
    assert health.is_local_position_ok
    # SYS_STATUS's MAV_SYS_STATUS_PREARM_CHECK, as ArduPilot sets it: checks pass while disarmed.
    assert health.is_armable, vehicle.why()


def test_sys_status_prearm_bit_follows_arming_check(vehicle):
    """ArduPilot: present always, enabled while ARMING_CHECK != 0, healthy if armed or checks pass."""
    bit = M.MAV_SYS_STATUS_PREARM_CHECK

    def sys_status(pred):
        msg = vehicle.first(vehicle.direct.subscribe_message("SYS_STATUS"),
                            lambda m: m.system_id == 1 and pred(json.loads(m.fields_json)))
        return json.loads(msg.fields_json)

    s = sys_status(lambda f: True)
    assert s["onboard_control_sensors_present"] & bit and s["onboard_control_sensors_enabled"] & bit
    assert s["onboard_control_sensors_health"] & bit
    vehicle.run(vehicle.param.set_param_int("ARMING_CHECK", 0))
    try:
        s = sys_status(lambda f: not f["onboard_control_sensors_enabled"] & bit)
        assert s["onboard_control_sensors_present"] & bit and not s["onboard_control_sensors_health"] & bit
    finally:
        vehicle.run(vehicle.param.set_param_int("ARMING_CHECK", 1))
    sys_status(lambda f: f["onboard_control_sensors_health"] & bit)


def test_params_read_write_and_list(vehicle):
    prm = vehicle.param
    assert vehicle.run(prm.get_param_float("WPNAV_SPEED")) == 100.0  # ArduSub default, cm/s
    assert vehicle.run(prm.get_param_int("SYSID_MYGCS")) == 255  # an integer parameter, as AP_Int16
    with pytest.raises(ParamError):
        vehicle.run(prm.get_param_int("WPNAV_SPEED"))  # MAVSDK checks the type the vehicle reports
    vehicle.run(prm.set_param_float("WPNAV_SPEED", 150.0))
    try:
        assert vehicle.run(prm.get_param_float("WPNAV_SPEED")) == 150.0
    finally:
        vehicle.run(prm.set_param_float("WPNAV_SPEED", 100.0))
    allp = vehicle.run(prm.get_all_params(), 20.0)
    floats = {p.name: p.value for p in allp.float_params}
    ints = {p.name: p.value for p in allp.int_params}
    assert floats["WPNAV_SPEED"] == 100.0 and floats["WPNAV_RADIUS"] == 200.0
    assert ints["SYSID_MYGCS"] == 255 and ints["FRAME_CONFIG"] == 2
    assert len(floats) + len(ints) > 40


def test_arm_disarm_and_a_failing_arming_check(vehicle):
    tel, act = vehicle.telemetry, vehicle.action
    vehicle.run(act.arm())
    try:
        assert vehicle.first(tel.subscribe_armed(), bool) is True
        assert "Arming motors" in vehicle.texts
        assert vehicle.first(tel.subscribe_health(), lambda h: h.is_armable).is_armable  # healthy when armed
    finally:
        vehicle.run(act.disarm())
    assert vehicle.first(tel.subscribe_armed(), lambda a: not a) is False

    vehicle.run(vehicle.param.set_param_float("BATT_ARM_VOLT", 30.0))
    try:
        vehicle.first(tel.subscribe_health(), lambda h: not h.is_armable)
        with pytest.raises(ActionError) as err:
            vehicle.run(act.arm())
        assert err.value.result == ActionResult.FAILED  # ArduSub: MAV_RESULT_FAILED + "PreArm: ..." text
        vehicle.run(asyncio.sleep(0.1))
        assert "PreArm: Battery 1 below minimum arming voltage" in vehicle.texts
    finally:
        vehicle.run(vehicle.param.set_param_float("BATT_ARM_VOLT", 0.0))
    vehicle.first(tel.subscribe_health(), lambda h: h.is_armable)
    assert vehicle.run(tel.armed()) is False


def test_flight_modes_set_by_do_set_mode_and_decoded(vehicle):
    tel = vehicle.telemetry
    # MANUAL (19) is no Copter mode: MAVSDK decodes it as UNKNOWN (MANUAL should it learn Sub modes).
    assert vehicle.first(tel.subscribe_flight_mode()) in (FlightMode.UNKNOWN, FlightMode.MANUAL)
    try:
        for name, decoded in (("STABILIZE", FlightMode.STABILIZED), ("ALT_HOLD", FlightMode.ALTCTL),
                              ("POSHOLD", FlightMode.POSCTL)):
            assert vehicle.set_mode(name) == M.MAV_RESULT_ACCEPTED
            assert vehicle.first(tel.subscribe_flight_mode(), lambda m, d=decoded: m == d) == decoded
            vehicle.wait_custom_mode(SUB_MODES[name])
        assert vehicle.set_mode(5) == M.MAV_RESULT_FAILED  # no mode 5 in ArduSub (Copter's LOITER)
        assert vehicle.set_mode("AUTO") == M.MAV_RESULT_FAILED  # no mission loaded
    finally:
        assert vehicle.set_mode("MANUAL") == M.MAV_RESULT_ACCEPTED
    vehicle.wait_custom_mode(SUB_MODES["MANUAL"])


def _item(seq, frame, command, *, p=(0.0, 0.0, 0.0, 0.0), x=0, y=0, z=0.0, current=0):
    return MissionItem(seq=seq, frame=frame, command=command, current=current, autocontinue=1, param1=p[0],
                       param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z, mission_type=0)


def _fields(item):
    """Everything but ``current`` (the vehicle reports its own current item on download)."""
    vals = (item.seq, item.frame, item.command, item.autocontinue, item.param1, item.param2, item.param3,
            item.param4, item.x, item.y, item.z, item.mission_type)
    return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in vals)


def test_mission_raw_upload_download_round_trip(vehicle):
    lat, lon = (round(v * 1e7) for v in HOME)
    rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    items = [
        # seq 0 is home in ArduPilot: uploaded as a placeholder (MAVSDK wants exactly one current item)
        _item(0, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, x=lat, y=lon, current=1),
        _item(1, rel, M.MAV_CMD_NAV_WAYPOINT, p=(0.0, 1.0, 0.0, math.nan), x=lat + 100, y=lon + 50, z=-1.0),
        _item(2, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, p=(1.0, 0.5, -1.0, 0.0)),
        _item(3, rel, M.MAV_CMD_NAV_WAYPOINT, p=(2.0, 1.5, 0.0, 90.0), x=lat + 300, y=lon - 200, z=-2.5),
        _item(4, rel, M.MAV_CMD_NAV_LOITER_TIME, p=(5.0, 0.0, 0.0, math.nan), x=lat + 300, y=lon - 200, z=-2.5),
        _item(5, M.MAV_FRAME_MISSION, M.MAV_CMD_NAV_DELAY, p=(3.0, -1.0, -1.0, -1.0)),
    ]
    mr = vehicle.mission_raw
    vehicle.run(mr.upload_mission(items), 15.0)
    try:
        vehicle.first(mr.subscribe_mission_progress(), lambda p: p.total == len(items))  # MISSION_CURRENT
        got = vehicle.run(mr.download_mission(), 15.0)
        assert [_fields(i) for i in got[1:]] == [_fields(i) for i in items[1:]]
        home = got[0]  # home, as ArduPilot reads item 0 back
        assert (home.seq, home.command, home.frame, home.x, home.y) == (0, M.MAV_CMD_NAV_WAYPOINT,
                                                                        M.MAV_FRAME_GLOBAL, lat, lon)
    finally:
        vehicle.run(mr.clear_mission(), 10.0)
    got = vehicle.run(mr.download_mission(), 15.0)
    assert [(i.seq, i.command) for i in got] == [(0, M.MAV_CMD_NAV_WAYPOINT)]  # only home is left
