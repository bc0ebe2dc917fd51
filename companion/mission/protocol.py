"""MAVLink mission protocol (mavlink.io "Mission (Plan) Protocol"): upload and download, sans-I/O.

:class:`Upload` and :class:`Download` are state machines: ``start(now)``, ``on_message(msg, now)``
and ``on_tick(now)`` each return the messages to send; ``done`` / ``error`` / ``items`` tell the
outcome. :func:`run_transfer` drives one over any ``send``/``recv`` pair with an injected clock,
so the handshake is tested without sockets and runs unchanged over a link.

Timeouts as mavlink.io recommends: 1500 ms default and 250 ms per item - we use the larger, 1.5 s,
for every wait (QGroundControl's PlanManager uses 1.5 s too). Retries: 10 resends of the last message
before giving up, where mavlink.io and QGroundControl say 5. The count restarts on every answer, so only
a silence of 11 x 1.5 s = 16.5 s on one step ends a transfer; with 5, a 24-step upload + read-back
failed in 2 of 100 tries at 20 % loss each way and 35 of 100 at 30 % (``companion bench
reliability``), which a vehicle on a lossy tether or radio cannot accept.

* upload: MISSION_COUNT -> (MISSION_REQUEST_INT | MISSION_REQUEST seq) -> MISSION_ITEM_INT ... ->
  MISSION_ACK. ArduPilot asks with MISSION_REQUEST; we always answer MISSION_ITEM_INT.
* download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT seq -> MISSION_ITEM_INT
  ... -> our MISSION_ACK.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Sequence

from companion.errors import MissionUploadError
from companion.mavlink.link import mavlink
from companion.mission.items import MissionItem, item_mismatch

TIMEOUT_S = 1.5
RETRIES = 10
_ACK_NAMES = {k: v for k, v in ((e, mavlink.enums["MAV_MISSION_RESULT"][e].name)
                                for e in mavlink.enums["MAV_MISSION_RESULT"])}


def ack_name(code: int) -> str:
    return str(_ACK_NAMES.get(code, code))


class _Transfer:
    def __init__(self, *, target_system: int, target_component: int, mission_type: int = 0,
                 timeout_s: float = TIMEOUT_S, retries: int = RETRIES) -> None:
        self.ts = target_system
        self.tc = target_component
        self.mission_type = mission_type
        self.timeout_s = timeout_s
        self.retries = retries
        self.done = False
        self.error: str | None = None
        self._last: list[Any] = []
        self._deadline = 0.0
        self._tries = 0
        self.resends = 0

    def start(self, now: float) -> list[Any]:
        """The first messages to send (each transfer says which)."""
        raise NotImplementedError

    def on_message(self, msg: Any, now: float) -> list[Any]:
        """The messages ``msg`` from the target calls for."""
        raise NotImplementedError

    def _from_target(self, msg: Any) -> bool:
        return msg.get_srcSystem() == self.ts and (self.tc == 0 or msg.get_srcComponent() == self.tc) \
            and int(getattr(msg, "mission_type", 0) or 0) == self.mission_type

    def _send(self, msgs: list[Any], now: float) -> list[Any]:
        self._last = msgs
        self._deadline = now + self.timeout_s
        self._tries = 0
        return msgs

    def _fail(self, reason: str) -> list[Any]:
        self.done = True
        self.error = reason
        return []

    def on_tick(self, now: float) -> list[Any]:
        if self.done or now < self._deadline:
            return []
        self._tries += 1
        if self._tries > self.retries:
            return self._fail(f"no answer from the autopilot after {self.retries} retries ({self.waiting_for})")
        self._deadline = now + self.timeout_s
        self.resends += 1
        return list(self._last)

    waiting_for = "answer"


class Upload(_Transfer):
    """Upload ``items`` (seq 0..n-1, seq 0 = home) to the autopilot."""

    def __init__(self, items: Sequence[MissionItem], **kw: Any) -> None:
        super().__init__(**kw)
        self.items = [it.with_seq(i) for i, it in enumerate(items)]
        self.sent_seqs: set[int] = set()
        self.rejected: int | None = None  # the MAV_MISSION_RESULT of a rejecting MISSION_ACK
        self.waiting_for = "MISSION_REQUEST for item 0"

    def start(self, now: float) -> list[Any]:
        return self._send([mavlink.MAVLink_mission_count_message(self.ts, self.tc, len(self.items),
                                                                 self.mission_type)], now)

    def on_message(self, msg: Any, now: float) -> list[Any]:
        if self.done or not self._from_target(msg):
            return []
        t = msg.get_type()
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            if not 0 <= seq < len(self.items):
                return self._fail(f"autopilot requested item {seq} of a {len(self.items)}-item mission")
            self.sent_seqs.add(seq)
            self.waiting_for = (f"MISSION_REQUEST for item {seq + 1}" if seq + 1 < len(self.items)
                                else "MISSION_ACK")
            return self._send([self.items[seq].to_message(self.ts, self.tc)], now)
        if t == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                return []  # a duplicated or reordered item; ArduPilot does not abort on it, the timer resends
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                self.rejected = int(msg.type)
                return self._fail(f"autopilot rejected the mission upload: {ack_name(msg.type)}")
            missing = set(range(len(self.items))) - self.sent_seqs
            if missing and len(self.items) > 0:
                return self._fail(f"autopilot accepted the mission before items {sorted(missing)[:5]} were sent")
            self.done = True
        return []


class Download(_Transfer):
    """Download the autopilot's mission: ``items`` when ``done`` without ``error``."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.count: int | None = None
        self.items: list[MissionItem] = []
        self.waiting_for = "MISSION_COUNT"

    def start(self, now: float) -> list[Any]:
        return self._send([mavlink.MAVLink_mission_request_list_message(self.ts, self.tc, self.mission_type)], now)

    def _request(self, seq: int, now: float) -> list[Any]:
        self.waiting_for = f"item {seq}"
        return self._send([mavlink.MAVLink_mission_request_int_message(self.ts, self.tc, seq, self.mission_type)], now)

    def on_message(self, msg: Any, now: float) -> list[Any]:
        if self.done or not self._from_target(msg):
            return []
        t = msg.get_type()
        if t == "MISSION_COUNT" and self.count is None:
            self.count = int(msg.count)
            if self.count == 0:
                return self._finish(now)
            return self._request(0, now)
        if t in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.count is not None:
            if int(msg.seq) != len(self.items):
                return []  # a late duplicate; the timer re-requests what we still need
            self.items.append(MissionItem.from_message(msg))
            if len(self.items) == self.count:
                return self._finish(now)
            return self._request(len(self.items), now)
        if t == "MISSION_ACK" and msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
            # Never an answer to our requests (we ask only for 0..count-1): the late reply to a
            # duplicated item of the upload before. The timer re-requests what we still need.
            return []
        if t == "MISSION_ACK" and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            return self._fail(f"autopilot refused the mission download: {ack_name(msg.type)}")
        return []

    def _finish(self, now: float) -> list[Any]:
        self.done = True
        return [mavlink.MAVLink_mission_ack_message(self.ts, self.tc, mavlink.MAV_MISSION_ACCEPTED, self.mission_type)]


def run_transfer(transfer: _Transfer, *, send: Callable[[object], None], recv: Callable[[float], object | None],
                 clock: Callable[[], float] = time.monotonic, cancelled: Callable[[], bool] = lambda: False) -> None:
    """Drive ``transfer`` to its end: ``recv(timeout_s)`` returns the next message or None."""
    for m in transfer.start(clock()):
        send(m)
    while not transfer.done:
        if cancelled():
            transfer.done, transfer.error = True, "cancelled"
            break
        msg = recv(0.05)
        now = clock()
        out = transfer.on_message(msg, now) if msg is not None else []
        out += transfer.on_tick(now)
        for m in out:
            send(m)


def upload_mission(items: Sequence[MissionItem], *, send: Callable[[object], None], recv: Callable[[float], object | None], target_system: int, target_component: int,
                   clock: Callable[[], float] = time.monotonic, **kw: Any) -> Upload:
    up = Upload(items, target_system=target_system, target_component=target_component, **kw)
    run_transfer(up, send=send, recv=recv, clock=clock)
    if up.error:
        raise MissionUploadError(f"mission upload failed: {up.error}")
    return up


def download_mission(*, send: Callable[[object], None], recv: Callable[[float], object | None], target_system: int, target_component: int,
                     clock: Callable[[], float] = time.monotonic, **kw: Any) -> list[MissionItem]:
    down = Download(target_system=target_system, target_component=target_component, **kw)
    run_transfer(down, send=send, recv=recv, clock=clock)
    if down.error:
        raise MissionUploadError(f"mission download failed: {down.error}")
    return down.items


def verify_readback(sent: Sequence[MissionItem], got: Sequence[MissionItem]) -> None:
    """Raise :class:`MissionUploadError` unless the read-back equals what was sent.

    Item 0 is skipped: ArduPilot replaces it with its own home position.
    """
    if len(got) != len(sent):
        raise MissionUploadError(f"mission read-back has {len(got)} items, {len(sent)} were uploaded")
    for a, b in zip(sent[1:], got[1:]):
        why = item_mismatch(a, b)
        if why:
            raise MissionUploadError(f"mission read-back differs: {why}")


def upload_and_verify(items: Sequence[MissionItem], **kw: Any) -> list[MissionItem]:
    """Upload, download again and compare; returns the read-back items."""
    upload_mission(items, **kw)
    got = download_mission(**kw)
    verify_readback(items, got)
    return got
