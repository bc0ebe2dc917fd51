"""Start the real emulator process (``python -m sitl``) on a free loopback port and talk to it with
pymavlink as a GCS (system 255). Every wait is bounded in wall-clock time; while waiting the client
sends its GCS heartbeat often enough for the emulator's GCS failsafe at the chosen speed-up."""

from __future__ import annotations

import math
import os
import time

os.environ.setdefault("MAVLINK20", "1")  # the GCS speaks MAVLink 2 (mission_type etc. are extensions)
from pymavlink import mavutil  # noqa: E402

from companion.mavlink.ports import free_udp_port  # noqa: E402,F401 (tests import it from here)
from lab.launch import REPO, EmulatorProcess  # noqa: E402,F401


class SitlProcess(EmulatorProcess):
    """The emulator as a child process on a free port. ``args`` are extra command-line flags;
    ``stop()`` returns its summary (:class:`lab.launch.EmulatorSummary`, read like the JSON dict)."""

    def __init__(self, *args: str, speedup: float = 10.0, port: int | None = None) -> None:
        super().__init__(*args, port=port or free_udp_port(), speedup=str(speedup))
        self.speedup = speedup


class Gcs:
    """A pymavlink GCS connected to the emulator (udpout), with bounded waits."""

    def __init__(self, port: int, *, sysid: int = 255, compid: int = 190, speedup: float = 10.0) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                               source_component=compid, dialect="ardupilotmega")
        self.mav = self.conn.mav
        assert type(self.mav).__module__.startswith("pymavlink.dialects.v20"), "the test GCS must speak MAVLink 2"
        # GCS heartbeat often enough for FS_GCS_TIMEOUT (5 s simulated) at this speed-up.
        self.hb_interval_s = min(0.5, 1.0 / max(speedup, 1.0))
        self._last_hb = 0.0
        self.manual = None  # (x, y, z, r) repeated with every heartbeat when set

    def flush(self) -> None:
        """Drop every datagram already queued on the socket (stale telemetry from earlier tests)."""
        sock = self.conn.port
        sock.setblocking(False)
        try:
            while True:
                sock.recv(65535)
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            pass
        self.heartbeat()

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        if self.manual is not None:
            x, y, z, r = self.manual
            self.mav.manual_control_send(1, x, y, z, r, 0)
        self._last_hb = self._now()

    _clock_scale = 1.0  # seconds of _now() per second of hb_interval_s

    def _now(self) -> float:
        return time.monotonic()

    def _keepalive(self) -> None:
        if self._now() - self._last_hb >= self.hb_interval_s * self._clock_scale:
            self.heartbeat()

    def recv(self, types, timeout_s: float = 10.0, cond=None):
        """The next message of ``types`` (str or list) satisfying ``cond``, or None after the timeout."""
        deadline = time.monotonic() + timeout_s
        types = [types] if isinstance(types, str) else list(types)
        while time.monotonic() < deadline:
            self._keepalive()
            msg = self.conn.recv_match(type=types, blocking=True, timeout=0.05)
            if msg is None:
                continue
            if msg.get_srcSystem() != 1:
                continue
            if cond is None or cond(msg):
                return msg
        return None

    def wait_heartbeat(self, timeout_s: float = 20.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.heartbeat()
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcSystem() == 1:
                self.conn.target_system, self.conn.target_component = 1, 1
                return msg
        return None

    def command(self, command: int, *params: float, timeout_s: float = 10.0):
        """COMMAND_LONG -> its COMMAND_ACK (None on timeout)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, command, 0, *p)
        return self.recv("COMMAND_ACK", timeout_s, cond=lambda m: m.command == command)

    def arm(self, force: bool = False):
        return self.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989 if force else 0)

    def disarm(self):
        return self.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)

    def set_mode(self, name: str):
        mode = {v: k for k, v in mavutil.mode_mapping_sub.items()}[name]
        return self.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                            mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def wait_mode(self, name: str, timeout_s: float = 10.0):
        mode = {v: k for k, v in mavutil.mode_mapping_sub.items()}[name]
        return self.recv("HEARTBEAT", timeout_s, cond=lambda m: m.custom_mode == mode)

    def set_param(self, name: str, value: float, timeout_s: float = 10.0):
        self.mav.param_set_send(1, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        return self.recv("PARAM_VALUE", timeout_s, cond=lambda m: m.param_id == name)

    def close(self) -> None:
        self.conn.close()


def angle_diff(a: float, b: float) -> float:
    return (a - b + math.pi) % (2 * math.pi) - math.pi


class LocalVehicle:
    """The emulator in this process (:class:`sitl.emulator.Emulator`, sans-I/O), built from the same
    command-line flags as ``python -m sitl``; it advances only while a :class:`LocalGcs` waits.
    ``stop()`` returns its summary like :meth:`SitlProcess.stop`."""

    def __init__(self, *args: str) -> None:
        from sitl.__main__ import build_parser, emulator_config
        from sitl.emulator import Emulator

        self.emu = Emulator(emulator_config(build_parser().parse_args(["--listen", "127.0.0.1:0", *args])))

    def stop(self):
        from lab.launch import EmulatorSummary

        self.emu.save_params()  # as the program does at exit
        return EmulatorSummary.from_json(self.emu.summary())


class _Uplink:
    """What the test GCS "sends": decoded and handed to the emulator, its replies queued back."""

    def __init__(self, gcs: "LocalGcs") -> None:
        self.gcs = gcs
        self.parser = mavutil.mavlink.MAVLink(None)
        self.parser.robust_parsing = True

    def write(self, buf: bytes) -> None:
        for msg in self.parser.parse_buffer(bytes(buf)) or []:
            self.gcs._deliver(self.gcs.vehicle.emu.handle(msg))


class LocalGcs(Gcs):
    """:class:`Gcs` against a :class:`LocalVehicle`: same calls, but waiting steps the emulator
    instead of reading a socket, so time is the vehicle's alone and a loaded machine cannot stall
    the GCS heartbeat into a failsafe. A wait of ``timeout_s`` is ``timeout_s * speedup`` vehicle
    seconds (what the same wait lets a real emulator at that speed-up fly); the heartbeat (with
    ``manual`` input) goes every ``hb_interval_s * speedup`` vehicle seconds, 1 s as a real GCS.
    Every frame crosses a real MAVLink encode/decode, as on the wire."""

    def __init__(self, vehicle: LocalVehicle, *, sysid: int = 255, compid: int = 190, speedup: float = 10.0) -> None:
        import collections
        from types import SimpleNamespace

        self.vehicle = vehicle
        self.speedup = self._clock_scale = speedup
        self._inbox: collections.deque = collections.deque()
        self._down = mavutil.mavlink.MAVLink(None, vehicle.emu.ap.sysid, 1)  # the emulator's link packs as 1/1
        self._down_parser = mavutil.mavlink.MAVLink(None)
        self._down_parser.robust_parsing = True
        uplink = _Uplink(self)
        self.mav = mavutil.mavlink.MAVLink(uplink, srcSystem=sysid, srcComponent=compid)
        self.conn = SimpleNamespace(mav=self.mav, write=uplink.write, target_system=1, target_component=1)
        self.hb_interval_s = min(0.5, 1.0 / max(speedup, 1.0))
        self._last_hb = -math.inf
        self.manual = None

    def _deliver(self, msgs) -> None:
        for m in msgs:
            raw = bytes(m.pack(self._down))
            self._down.seq = (self._down.seq + 1) % 256
            self._inbox.extend(self._down_parser.parse_buffer(raw) or [])

    def flush(self) -> None:
        self._inbox.clear()
        self.heartbeat()

    def _now(self) -> float:
        return self.vehicle.emu.time_s  # vehicle seconds

    def recv(self, types, timeout_s: float = 10.0, cond=None):
        """The next message of ``types`` satisfying ``cond``, or None after ``timeout_s * speedup`` vehicle s."""
        emu = self.vehicle.emu
        deadline = emu.time_s + timeout_s * self.speedup
        types = [types] if isinstance(types, str) else list(types)
        while True:
            while self._inbox:
                msg = self._inbox.popleft()
                if msg.get_type() in types and msg.get_srcSystem() == 1 and (cond is None or cond(msg)):
                    return msg
            if emu.time_s >= deadline:
                return None
            self._keepalive()
            self._deliver(emu.step())

    def wait_heartbeat(self, timeout_s: float = 20.0):
        self.heartbeat()
        return self.recv("HEARTBEAT", timeout_s)

    def close(self) -> None:
        self._inbox.clear()
