"""The companion's Ping360 client: asks for a sector scan, reads its pings over UDP.

Blue Robotics' Ping protocol with brping's (``bluerobotics-ping``) message definitions and parser,
so the same client reads a real Ping360 (BlueOS serves it on UDP 9092; Ping Viewer's bridge and
``companion-sitl --sonar`` on 12345 by default). Two layers:

* :class:`PingDecoder` (sans-I/O): bytes in, :class:`Ping` records out; frames with a wrong
  checksum, or cut short and run into the next, are dropped and counted (``bad_frames``).
* :class:`Ping360Client` (the edge): a non-blocking UDP socket; :meth:`~Ping360Client.start`
  sends ``auto_transmit`` (the device sweeps by itself), :meth:`~Ping360Client.poll` reads what
  waits and returns the pings, stamped with the caller's clock; after ``silence_s`` without a ping
  it sends ``auto_transmit`` again every ``silence_s`` (a device that rebooted forgets its scan).
"""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass

import numpy as np
from brping import definitions as D
from brping.pingmessage import PingMessage, PingParser

from companion.errors import ParameterError

SPEED_OF_SOUND_M_S = 1500.0
SAMPLE_TICK_S = 25e-9
PING_MESSAGES = (D.PING360_DEVICE_DATA, D.PING360_AUTO_DEVICE_DATA)
DEFAULT_PORT = 12345


@dataclass(frozen=True)
class Ping:
    """One ping: the head angle (gradians, 0 = the bow, clockwise), u8 ``samples`` nearest first,
    each ``bin_m`` metres of range, received at ``time_s`` (the caller's clock)."""

    time_s: float
    angle_grad: int
    samples: np.ndarray
    bin_m: float
    gain_setting: int = 0

    @property
    def range_m(self) -> float:
        return self.bin_m * len(self.samples)


@dataclass(frozen=True, kw_only=True)
class ScanSettings:
    """The sweep to ask for: ``range_m``, a sector of ``sector_deg`` centred on the bow (360: whole
    turns), head steps of ``step_grad`` gradians (1..10), samples per ping, gain (0 low, 1 normal,
    2 high), transmit duration (us) and frequency (kHz)."""

    range_m: float = 15.0
    sector_deg: float = 120.0
    step_grad: int = 4
    number_of_samples: int = 400
    gain_setting: int = 0
    transmit_duration_us: int = 32
    transmit_frequency_khz: int = 750

    def __post_init__(self) -> None:
        if not 0.75 <= self.range_m <= 50.0:
            raise ParameterError(f"sonar range must be 0.75..50 m, got {self.range_m}")
        if not 1 <= self.step_grad <= 10:
            raise ParameterError(f"sonar step must be 1..10 gradians, got {self.step_grad}")
        if not 200 <= self.number_of_samples <= 1200:
            raise ParameterError(f"sonar samples must be 200..1200, got {self.number_of_samples}")
        if not 0 < self.sector_deg <= 360:
            raise ParameterError(f"sonar sector must be within 0..360 degrees, got {self.sector_deg}")

    @property
    def sample_period_ticks(self) -> int:
        ticks = 2.0 * self.range_m / (SPEED_OF_SOUND_M_S * SAMPLE_TICK_S * self.number_of_samples)
        return max(80, min(40000, int(round(ticks))))

    @property
    def sector_grad(self) -> tuple[int, int]:
        """(start, stop) head angles in gradians."""
        if self.sector_deg >= 360.0:
            return 0, 399
        half = int(round(self.sector_deg / 360.0 * 400.0 / 2.0))
        return (400 - half) % 400, half


#: ``[sonar]`` keys of a mission file -> ScanSettings fields
SONAR_KEYS = {"range_m": "range_m", "sector_deg": "sector_deg", "step_grad": "step_grad",
              "samples": "number_of_samples", "gain": "gain_setting"}


def scan_settings(table: dict, where: str = "[sonar]") -> ScanSettings:
    """A mission's ``[sonar]`` table as :class:`ScanSettings` (CompanionError naming a bad key or value)."""
    from companion.errors import MissionFileError

    unknown = sorted(set(table) - set(SONAR_KEYS) - {"threshold"})
    if unknown:
        raise MissionFileError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted([*SONAR_KEYS, 'threshold']))})")
    kw = {}
    for key, name in SONAR_KEYS.items():
        if key in table:
            v = table[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise MissionFileError(f"{where}: {key} must be a number, got {v!r}")
            kw[name] = int(v) if name in ("step_grad", "number_of_samples", "gain_setting") else float(v)
    try:
        return ScanSettings(**kw)
    except ValueError as exc:
        raise MissionFileError(f"{where}: {exc}") from None


def auto_transmit_message(scan: ScanSettings) -> bytes:
    """The ``auto_transmit`` request for ``scan`` (brping's packer)."""
    m = PingMessage(D.PING360_AUTO_TRANSMIT)
    m.mode, m.gain_setting = 1, scan.gain_setting
    m.transmit_duration, m.sample_period = scan.transmit_duration_us, scan.sample_period_ticks
    m.transmit_frequency, m.number_of_samples = scan.transmit_frequency_khz, scan.number_of_samples
    m.start_angle, m.stop_angle = scan.sector_grad
    m.num_steps, m.delay = scan.step_grad, 0
    return bytes(m.pack_msg_data())


def motor_off_message() -> bytes:
    return bytes(PingMessage(D.PING360_MOTOR_OFF).pack_msg_data())


class PingDecoder:
    """Bytes -> :class:`Ping` records (sans-I/O); ``bad_frames`` counts what the checksum refused."""

    def __init__(self) -> None:
        self.parser = PingParser()
        self.pings = 0
        self.other = 0

    @property
    def bad_frames(self) -> int:
        return self.parser.errors

    def feed(self, data: bytes, time_s: float) -> list[Ping]:
        out: list[Ping] = []
        parser = self.parser
        for b in data:
            if parser.parse_byte(b) != PingParser.NEW_MESSAGE:
                continue
            msg = parser.rx_msg
            if msg.message_id not in PING_MESSAGES:
                self.other += 1
                continue
            ping = ping_from_message(msg, time_s)
            if ping is None:
                self.parser.errors += 1  # well framed, but not a ping one can use
                continue
            self.pings += 1
            out.append(ping)
        return out


def ping_from_message(msg, time_s: float) -> Ping | None:
    """A :class:`Ping` from a decoded ``device_data`` / ``auto_device_data`` (None when its data
    length disagrees with its samples or the settings cannot be right)."""
    data = bytes(getattr(msg, "data", b"") or b"")
    n = int(getattr(msg, "number_of_samples", 0))
    if not data or len(data) != int(getattr(msg, "data_length", -1)) or n != len(data):
        return None
    period = int(msg.sample_period)
    if period <= 0 or not 0 <= int(msg.angle) < 400:
        return None
    bin_m = period * SAMPLE_TICK_S * SPEED_OF_SOUND_M_S / 2.0
    return Ping(time_s=time_s, angle_grad=int(msg.angle), samples=np.frombuffer(data, dtype=np.uint8).copy(),
                bin_m=bin_m, gain_setting=int(msg.gain_setting))


def parse_sonar_address(text: str) -> tuple[str, int]:
    """``HOST:PORT``, ``udp:HOST:PORT`` or ``PORT`` (on 127.0.0.1) -> (host, port); CompanionError naming the problem."""
    from companion.errors import UsageError

    t = text.strip()
    if t.startswith("udp:"):
        t = t[4:]
    host, sep, port = t.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", t
    try:
        p = int(port)
    except ValueError:
        raise UsageError(f"--sonar {text!r}: expected HOST:PORT or PORT (the Ping360's UDP port)") from None
    if not 0 < p < 65536 or not host:
        raise UsageError(f"--sonar {text!r}: port must be 1..65535 and the host named")
    return host, p


class Ping360Client:
    """The UDP edge (see the module docstring). Times are the caller's clock (seconds)."""

    def __init__(self, address: tuple[str, int], scan: ScanSettings = ScanSettings(), *, silence_s: float = 2.0) -> None:
        self.address = address
        self.scan = scan
        self.silence_s = silence_s
        self.decoder = PingDecoder()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(address)
        self.sock.setblocking(False)
        self.last_ping_s: float | None = None
        self._started_s: float | None = None
        self._last_request_s = -math.inf
        self.requests = 0
        self.send_errors = 0

    def _send(self, data: bytes) -> None:
        try:
            self.sock.send(data)
        except OSError:  # nobody listens (yet): the next request tries again
            self.send_errors += 1

    def start(self, now_s: float) -> None:
        """Ask for the sweep (``auto_transmit``)."""
        self._started_s = now_s
        self._last_request_s = now_s
        self.requests += 1
        self._send(auto_transmit_message(self.scan))

    def silent_s(self, now_s: float) -> float:
        """Seconds since the last ping (since :meth:`start` when none came yet)."""
        since = self.last_ping_s if self.last_ping_s is not None else self._started_s
        return 0.0 if since is None else max(0.0, now_s - since)

    def poll(self, now_s: float) -> list[Ping]:
        """Every ping waiting (bounded), stamped ``now_s``; asks again after a silence."""
        pings: list[Ping] = []
        for _ in range(64):
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable: the device is not there (yet)
                continue
            pings.extend(self.decoder.feed(data, now_s))
        if pings:
            self.last_ping_s = now_s
        elif self._started_s is not None and self.silent_s(now_s) >= self.silence_s \
                and now_s - self._last_request_s >= self.silence_s:
            self._last_request_s = now_s
            self.requests += 1
            self._send(auto_transmit_message(self.scan))
        return pings

    def stop(self) -> None:
        self._send(motor_off_message())

    def close(self) -> None:
        self.sock.close()
