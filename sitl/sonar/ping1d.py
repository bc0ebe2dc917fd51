"""The emulated Ping2 echosounder's side of the Ping protocol, sans-I/O (as :mod:`sitl.sonar.ping360`).

A single down-looking beam (30 deg): the distance to the seabed below the vehicle, the emulator's
``[world.seabed]`` at its position less its depth, with 1 % noise (seeded), confidence 100 within
the device's range (0.3..50 m), 0 outside it. What the device answers, as a Ping2 does:

* ``general_request`` for ``protocol_version``, ``device_information`` (type 1, echosounder) and
  the Ping1D messages below; and brping's "legacy" request (a frame with the message's id and no
  payload) for the same;
* ``general_info``, ``distance_simple`` (distance mm, confidence %) and ``distance`` (with the
  ping number, the scanned range and the gain);
* ``continuous_start`` / ``continuous_stop`` of ``distance_simple`` or ``distance``: one message every
  ``ping_interval`` ms (100: 10 Hz) until stopped.
"""

from __future__ import annotations

import struct
from typing import Callable

from brping import definitions as D
from brping.pingmessage import PingParser

from sitl.sonar.ping360 import PROTOCOL_VERSION, frame, nack

DEVICE_TYPE_PING1D = 1
RANGE_M = (0.3, 50.0)
PING_INTERVAL_MS = 100
CONTINUOUS = (D.PING1D_DISTANCE_SIMPLE, D.PING1D_DISTANCE)


class Ping1DDevice:
    """``altitude()`` is the true distance (m) from the transducer to the seabed, or None."""

    def __init__(self, altitude: Callable[[], float | None], *, device_id: int = 1) -> None:
        self.altitude = altitude
        self.device_id = device_id
        # Ping1D's own definitions (brping 0.2.5's payload_dict_all has the S500's in their ids' place).
        self.parser = PingParser(payload_dict={**D.payload_dict_common, **D.payload_dict_ping1d})
        self.continuous: set[int] = set()
        self.ping_number = 0
        self._next_s = 0.0
        self._client = 0

    def _pack(self, mid: int, *values) -> bytes:
        spec = {**D.payload_dict_common, **D.payload_dict_ping1d}[mid]
        return frame(mid, struct.pack("<" + spec["format"], *values), src=self.device_id, dst=self._client)

    def _reading(self) -> tuple[int, int]:
        """(distance mm, confidence %) of one ping."""
        self.ping_number += 1
        alt = self.altitude()
        if alt is None or not RANGE_M[0] <= alt <= RANGE_M[1]:
            return 0, 0
        return int(round(alt * 1000.0)), 100

    def _message(self, mid: int) -> bytes | None:
        if mid == D.COMMON_PROTOCOL_VERSION:
            return self._pack(mid, *PROTOCOL_VERSION, 0)
        if mid == D.COMMON_DEVICE_INFORMATION:
            return self._pack(mid, DEVICE_TYPE_PING1D, 2, 3, 3, 0, 0)
        if mid == D.PING1D_GENERAL_INFO:
            return self._pack(mid, 3, 3, 5000, PING_INTERVAL_MS, 0, 1)
        if mid == D.PING1D_DISTANCE_SIMPLE:
            return self._pack(mid, *self._reading())
        if mid == D.PING1D_DISTANCE:
            mm, conf = self._reading()
            return self._pack(mid, mm, conf, 100, self.ping_number, 0, int(RANGE_M[1] * 1000), 0)
        return None

    def receive(self, data: bytes, now_s: float) -> list[bytes]:
        out: list[bytes] = []
        for b in data:
            if self.parser.parse_byte(b) != PingParser.NEW_MESSAGE:
                continue
            msg = self.parser.rx_msg
            self._client = msg.src_device_id
            mid = msg.message_id
            if mid == D.COMMON_GENERAL_REQUEST:
                reply = self._message(msg.requested_id)
                out.append(reply if reply is not None else nack(mid, f"cannot send message {msg.requested_id}",
                                                                src=self.device_id, dst=self._client))
            elif mid in (D.PING1D_CONTINUOUS_START, D.PING1D_CONTINUOUS_STOP):
                if msg.id not in CONTINUOUS:
                    out.append(nack(mid, f"message {msg.id} cannot stream", src=self.device_id, dst=self._client))
                elif mid == D.PING1D_CONTINUOUS_START:
                    self.continuous.add(msg.id)
                    self._next_s = now_s
                else:
                    self.continuous.discard(msg.id)
            elif msg.payload_length == 0 and (reply := self._message(mid)) is not None:
                out.append(reply)  # brping's legacy request: the message's own id, no payload
            else:
                out.append(nack(mid, f"message {mid} not handled by a Ping2", src=self.device_id, dst=self._client))
        return out

    def poll(self, now_s: float) -> list[bytes]:
        if not self.continuous or now_s < self._next_s:
            return []
        self._next_s = max(self._next_s + PING_INTERVAL_MS / 1000.0, now_s - 1.0)
        return [m for mid in sorted(self.continuous) if (m := self._message(mid)) is not None]
