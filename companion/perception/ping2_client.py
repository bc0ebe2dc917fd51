"""The companion's Ping2 echosounder client: altitude above the seabed, to the autopilot as
DISTANCE_SENSOR, as BlueOS's ping service does.

:class:`Ping2Client` (the edge: a non-blocking UDP socket) asks the device to stream
``distance_simple`` (``continuous_start``), reads the readings (brping's parser) and asks again
after a silence. :func:`distance_sensor` (pure) turns one reading into the MAVLink message: a
down-looking (PITCH_270) ultrasound rangefinder, centimetres, with the confidence as signal quality;
a reading of confidence 0 is not sent (the autopilot keeps its last).
"""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass

from brping import definitions as D
from brping.pingmessage import PingMessage, PingParser

from companion.mavlink.link import mavlink

MIN_DISTANCE_CM = 30      # the Ping2's range: 0.3 m ..
MAX_DISTANCE_CM = 5000    # .. 50 m (its datasheet's figure at its default settings)
DEFAULT_PORT = 12346      # companion-sitl --echosounder; BlueOS serves a Ping2 on 9090


@dataclass(frozen=True)
class Altitude:
    """One reading: ``distance_m`` to the seabed, ``confidence`` 0..100 %, at ``time_s`` (caller's clock)."""

    time_s: float
    distance_m: float
    confidence: int


def distance_sensor(reading: Altitude, time_boot_ms: int) -> mavlink.MAVLink_distance_sensor_message | None:
    """DISTANCE_SENSOR for ``reading`` (None for one without confidence)."""
    if reading.confidence <= 0 or not math.isfinite(reading.distance_m):
        return None
    cm = max(MIN_DISTANCE_CM, min(MAX_DISTANCE_CM, int(round(reading.distance_m * 100.0))))
    return mavlink.MAVLink_distance_sensor_message(
        int(time_boot_ms) & 0xFFFFFFFF, MIN_DISTANCE_CM, MAX_DISTANCE_CM, cm, mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND,
        1, mavlink.MAV_SENSOR_ROTATION_PITCH_270, 255, signal_quality=max(1, min(100, int(reading.confidence))))


class Ping2Client:
    """The UDP edge; times are the caller's clock (s)."""

    def __init__(self, address: tuple[str, int], *, silence_s: float = 2.0) -> None:
        self.address = address
        self.silence_s = silence_s
        # Ping1D's own definitions: brping 0.2.5's payload_dict_all lets the S500's messages overwrite
        # the Ping1D ones that share their ids (1211 distance_simple is S500 altitude there).
        self.parser = PingParser(payload_dict={**D.payload_dict_common, **D.payload_dict_ping1d})
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(address)
        self.sock.setblocking(False)
        self.last_s: float | None = None
        self._asked_s = -math.inf
        self.readings = 0

    def _ask(self, now_s: float) -> None:
        m = PingMessage(D.PING1D_CONTINUOUS_START)
        m.id = D.PING1D_DISTANCE_SIMPLE
        self._asked_s = now_s
        try:
            self.sock.send(bytes(m.pack_msg_data()))
        except OSError:
            pass  # nobody listens yet: asked again after the silence

    def poll(self, now_s: float) -> list[Altitude]:
        """The readings waiting (bounded); asks for the stream at first and after a silence."""
        out: list[Altitude] = []
        for _ in range(32):
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                continue
            for b in data:
                if self.parser.parse_byte(b) == PingParser.NEW_MESSAGE:
                    msg = self.parser.rx_msg
                    if msg.message_id == D.PING1D_DISTANCE_SIMPLE:
                        out.append(Altitude(now_s, msg.distance / 1000.0, int(msg.confidence)))
        if out:
            self.last_s = now_s
            self.readings += len(out)
        elif now_s - max(self.last_s if self.last_s is not None else -math.inf, self._asked_s) >= self.silence_s:
            self._ask(now_s)
        return out

    def close(self) -> None:
        self.sock.close()
