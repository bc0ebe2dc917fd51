"""The emulated Ping360's side of the Ping protocol, sans-I/O: bytes and a time in, bytes out.

Blue Robotics' Ping protocol (docs.bluerobotics.com/ping-protocol): frames ``BR``, payload length
(u16), message id (u16), source and destination device ids (u8), the payload, and a u16 checksum
that is the sum of every byte before it. Message definitions and the parser are brping's
(``bluerobotics-ping``), the same a client uses, so a real client talks to this device unchanged.

What the device does, as the Ping360 (firmware 3.x) does:

* ``general_request`` for ``protocol_version`` (1.1.0), ``device_information`` (type 2, Ping360)
  or ``device_data`` (the current settings and the last ping's samples): answered at once.
* ``transducer``: stops an automatic scan, takes the settings; with ``transmit = 1`` the head
  moves to ``angle`` and pings, and ``device_data`` comes when the ping is over
  (:func:`~sitl.sonar.physics.ping_duration_s`: the move, then listening for the whole range);
  with ``transmit = 0`` ``device_data`` (no samples) comes at once.
* ``auto_transmit``: the device sweeps by itself from ``start_angle`` to ``stop_angle`` in steps of
  ``num_steps`` gradians (a whole turn when they span the circle, else back and forth over the
  sector), one ``auto_device_data`` per ping, until ``motor_off`` or a ``transducer`` message.
* out-of-range settings (samples outside 200..1200, sample period outside 80..40000, ...) and
  unknown messages get a ``nack`` naming the problem; frames with a wrong checksum are dropped
  (counted), as the parser finds them.

``sense(geometry) -> u8 samples`` is the world's answer to one ping (the emulator's
:mod:`sitl.sonar.physics` on the vehicle's pose at that moment).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from brping import definitions as D
from brping.pingmessage import PingMessage, PingParser

from sitl.sonar.physics import PingGeometry, ping_duration_s

PROTOCOL_VERSION = (1, 1, 0)
FIRMWARE_VERSION = (3, 3, 7)
DEVICE_TYPE_PING360 = 2
SAMPLES_RANGE = (200, 1200)
SAMPLE_PERIOD_RANGE = (80, 40000)
TRANSMIT_DURATION_RANGE_US = (1, 1000)
FREQUENCY_RANGE_KHZ = (500, 1000)
GRADIANS = 400


def frame(message_id: int, payload: bytes, *, src: int = 0, dst: int = 0) -> bytes:
    """One Ping protocol frame (header, payload, checksum) for raw payload bytes."""
    head = struct.pack("<BBHHBB", ord("B"), ord("R"), len(payload), message_id, src, dst)
    body = head + payload
    return body + struct.pack("<H", sum(body) & 0xFFFF)


def nack(nacked_id: int, text: str, *, src: int = 0, dst: int = 0) -> bytes:
    """A ``nack`` (brping cannot pack its text field itself)."""
    return frame(D.COMMON_NACK, struct.pack("<H", nacked_id) + text.encode("ascii", "replace") + b"\0", src=src,
                 dst=dst)


@dataclass(frozen=True, kw_only=True)
class Settings:
    """The transducer settings (Ping protocol units: gradians, microseconds, 25 ns ticks, kHz)."""

    mode: int = 1
    gain_setting: int = 0
    angle: int = 0
    transmit_duration: int = 32
    sample_period: int = 1111
    transmit_frequency: int = 750
    number_of_samples: int = 1200

    def geometry(self) -> PingGeometry:
        return PingGeometry(angle_grad=self.angle, number_of_samples=self.number_of_samples,
                            sample_period_ticks=self.sample_period, transmit_duration_us=self.transmit_duration,
                            gain_setting=self.gain_setting)


@dataclass(frozen=True, kw_only=True)
class AutoScan:
    start_angle: int
    stop_angle: int
    num_steps: int
    delay_ms: int


def _check_settings(msg) -> str | None:
    """Why these settings are refused (None: fine)."""
    checks = (("number_of_samples", SAMPLES_RANGE), ("sample_period", SAMPLE_PERIOD_RANGE),
              ("transmit_duration", TRANSMIT_DURATION_RANGE_US), ("transmit_frequency", FREQUENCY_RANGE_KHZ))
    for name, (lo, hi) in checks:
        v = getattr(msg, name)
        if not lo <= v <= hi:
            return f"{name} {v} outside {lo}..{hi}"
    if msg.gain_setting > 2:
        return f"gain_setting {msg.gain_setting} outside 0..2"
    return None


class Ping360Device:
    """The device: :meth:`receive` takes bytes from the client, :meth:`poll` emits due pings.
    Times are seconds (the vehicle's clock)."""

    def __init__(self, sense: Callable[[PingGeometry], np.ndarray], *, device_id: int = 2) -> None:
        self.sense = sense
        self.device_id = device_id
        self.parser = PingParser()
        self.settings = Settings()
        self.auto: AutoScan | None = None
        self._direction = 1
        self._pending: tuple[float, Settings, int] | None = None  # (due time, settings, message id)
        self._busy_until = 0.0
        self.last_data = b""
        self.pings = 0
        self.nacks = 0
        self.requests = 0
        self._client_id = 0

    @property
    def bad_frames(self) -> int:
        """Frames dropped for a wrong checksum (the parser's count)."""
        return self.parser.errors

    # -- bytes in ---------------------------------------------------------------------------------------
    def receive(self, data: bytes, now_s: float) -> list[bytes]:
        """Feed bytes from the client; returns the frames to send at once."""
        out: list[bytes] = []
        parser = self.parser
        for b in data:
            if parser.parse_byte(b) == PingParser.NEW_MESSAGE:
                msg = parser.rx_msg
                self._client_id = msg.src_device_id
                self.requests += 1
                out.extend(self._handle(msg, now_s))
        return out

    def _out(self, msg: PingMessage) -> bytes:
        msg.src_device_id = self.device_id
        msg.dst_device_id = self._client_id
        return bytes(msg.pack_msg_data())

    def _nack(self, nacked_id: int, text: str) -> list[bytes]:
        self.nacks += 1
        return [nack(nacked_id, text, src=self.device_id, dst=self._client_id)]

    def _handle(self, msg, now_s: float) -> list[bytes]:
        mid = msg.message_id
        if mid == D.COMMON_GENERAL_REQUEST:
            return self._answer_request(msg.requested_id)
        if mid == D.PING360_TRANSDUCER:
            why = _check_settings(msg)
            if why:
                return self._nack(mid, why)
            if not 0 <= msg.angle < GRADIANS:
                return self._nack(mid, f"angle {msg.angle} outside 0..399")
            self.auto = None
            old = self.settings.angle
            self.settings = Settings(mode=1, gain_setting=msg.gain_setting, angle=msg.angle,
                                     transmit_duration=msg.transmit_duration, sample_period=msg.sample_period,
                                     transmit_frequency=msg.transmit_frequency,
                                     number_of_samples=msg.number_of_samples)
            if not msg.transmit:
                return [self._device_data(self.settings, b"", D.PING360_DEVICE_DATA)]
            start = max(now_s, self._busy_until)
            due = start + ping_duration_s(self.settings.geometry(), _steps(old, msg.angle))
            self._pending = (due, self.settings, D.PING360_DEVICE_DATA)
            self._busy_until = due
            return []
        if mid == D.PING360_AUTO_TRANSMIT:
            why = _check_settings(msg)
            if why:
                return self._nack(mid, why)
            if not (0 <= msg.start_angle < GRADIANS and 0 <= msg.stop_angle < GRADIANS):
                return self._nack(mid, f"start/stop angle {msg.start_angle}/{msg.stop_angle} outside 0..399")
            if not 1 <= msg.num_steps <= 10:
                return self._nack(mid, f"num_steps {msg.num_steps} outside 1..10")
            self.settings = replace(self.settings, gain_setting=msg.gain_setting,
                                    transmit_duration=msg.transmit_duration, sample_period=msg.sample_period,
                                    transmit_frequency=msg.transmit_frequency,
                                    number_of_samples=msg.number_of_samples)
            self.auto = AutoScan(start_angle=msg.start_angle, stop_angle=msg.stop_angle, num_steps=msg.num_steps,
                                 delay_ms=msg.delay)
            self._direction = 1
            self._pending = None
            steps = _steps(self.settings.angle, msg.start_angle)
            self.settings = replace(self.settings, angle=msg.start_angle)
            self._busy_until = max(self._busy_until, now_s) + ping_duration_s(self.settings.geometry(), steps)
            return []
        if mid == D.PING360_MOTOR_OFF:
            self.auto = None
            self._pending = None
            return [self._ack(mid)]
        if mid == D.PING360_RESET:
            self.auto = None
            self._pending = None
            self.settings = Settings()
            return [self._ack(mid)]
        if mid == D.PING360_SET_DEVICE_ID:
            if not 1 <= msg.id <= 254:
                return self._nack(mid, f"device id {msg.id} outside 1..254")
            self.device_id = msg.id
            return [self._ack(mid)]
        return self._nack(mid, f"message {mid} not handled by a Ping360")

    def _ack(self, mid: int) -> bytes:
        m = PingMessage(D.COMMON_ACK)
        m.acked_id = mid
        return self._out(m)

    def _answer_request(self, requested: int) -> list[bytes]:
        if requested == D.COMMON_PROTOCOL_VERSION:
            m = PingMessage(D.COMMON_PROTOCOL_VERSION)
            m.version_major, m.version_minor, m.version_patch = PROTOCOL_VERSION
            return [self._out(m)]
        if requested == D.COMMON_DEVICE_INFORMATION:
            m = PingMessage(D.COMMON_DEVICE_INFORMATION)
            m.device_type = DEVICE_TYPE_PING360
            m.device_revision = 1
            m.firmware_version_major, m.firmware_version_minor, m.firmware_version_patch = FIRMWARE_VERSION
            return [self._out(m)]
        if requested == D.PING360_DEVICE_DATA:
            return [self._device_data(self.settings, self.last_data, D.PING360_DEVICE_DATA)]
        return self._nack(D.COMMON_GENERAL_REQUEST, f"cannot send message {requested}")

    def _device_data(self, s: Settings, data: bytes, message_id: int) -> bytes:
        """``device_data`` / ``auto_device_data``, packed by brping's definition (its own packer
        cannot pack one without samples)."""
        values = {"mode": s.mode, "gain_setting": s.gain_setting, "angle": s.angle,
                  "transmit_duration": s.transmit_duration, "sample_period": s.sample_period,
                  "transmit_frequency": s.transmit_frequency, "number_of_samples": s.number_of_samples,
                  "data_length": len(data)}
        if message_id == D.PING360_AUTO_DEVICE_DATA:
            a = self.auto
            values.update(start_angle=a.start_angle, stop_angle=a.stop_angle, num_steps=a.num_steps,
                          delay=a.delay_ms)
        spec = D.payload_dict_all[message_id]
        fixed = struct.pack("<" + spec["format"], *(values[name] for name in spec["field_names"][:-1]))
        return frame(message_id, fixed + bytes(data), src=self.device_id, dst=self._client_id)

    # -- time ---------------------------------------------------------------------------------------------
    def poll(self, now_s: float) -> list[bytes]:
        """Frames due by ``now_s``: a requested ping that is over, automatic scan pings."""
        out: list[bytes] = []
        if self._pending is not None and now_s >= self._pending[0]:
            _, settings, mid = self._pending
            self._pending = None
            out.append(self._ping(settings, mid))
        # Bounded: a long stall emits at most 32 pings at once, not a burst of thousands.
        for _ in range(32):
            if self.auto is None or now_s < self._busy_until:
                break
            # The ping at the head's current angle is over: out it goes; the head moves on.
            out.append(self._ping(self.settings, D.PING360_AUTO_DEVICE_DATA))
            angle = self._advance(self.settings.angle)
            steps = _steps(self.settings.angle, angle)
            self.settings = replace(self.settings, angle=angle)
            self._busy_until += ping_duration_s(self.settings.geometry(), steps) + self.auto.delay_ms / 1000.0
        return out

    def _ping(self, settings: Settings, message_id: int) -> bytes:
        data = bytes(np.asarray(self.sense(settings.geometry()), dtype=np.uint8))
        self.last_data = data
        self.pings += 1
        return self._device_data(settings, data, message_id)

    def _advance(self, angle: int) -> int:
        a = self.auto
        lo, hi = a.start_angle, a.stop_angle
        span = (hi - lo) % GRADIANS
        if span == 0 or span + a.num_steps >= GRADIANS:  # the whole circle: round and round
            return (angle + a.num_steps) % GRADIANS
        here = (angle - lo) % GRADIANS
        offset = here + self._direction * a.num_steps
        # At a sector's end the head stops on the end angle itself, then turns back.
        if offset > span:
            offset = span if here < span else span - a.num_steps
            self._direction = -1
        elif offset < 0:
            offset = 0 if here > 0 else a.num_steps
            self._direction = 1
        return (lo + max(0, min(offset, span))) % GRADIANS


def _steps(a: int, b: int) -> int:
    """Gradians the head turns from ``a`` to ``b`` the short way."""
    d = (b - a) % GRADIANS
    return min(d, GRADIANS - d)
