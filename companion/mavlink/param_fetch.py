"""A full parameter download as a ground station does it, sans-I/O (mavlink.io "Parameter Protocol").

PARAM_REQUEST_LIST, then collect PARAM_VALUE by ``param_index``. Once ``param_count`` is known and
the stream has been quiet for ``idle_s``, ask for up to ``batch`` missing indices with
PARAM_REQUEST_READ (by index): MAVProxy's ``fetch_check`` does exactly this (1 s idle, 10 at a
time), QGroundControl likewise re-requests the missing indices one by one. With nothing heard
at all, the list request is repeated. ``retries`` bounds the rounds without progress.

:meth:`ParamFetch.start`, :meth:`on_message` and :meth:`on_tick` return the messages to send;
``done`` / ``error`` / ``values`` tell the outcome. Times are seconds of an injected clock.
"""

from __future__ import annotations

from typing import Any

from companion.mavlink.link import mavlink

IDLE_S = 1.0
BATCH = 10
RETRIES = 10


def param_name(raw: bytes | str) -> str:
    """PARAM_VALUE.param_id (bytes or str, NUL-padded to 16) -> the name."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


class ParamFetch:
    """Fetch every parameter of (target_system, target_component); see the module docstring."""

    def __init__(self, *, target_system: int, target_component: int = 1, idle_s: float = IDLE_S,
                 batch: int = BATCH, retries: int = RETRIES) -> None:
        self.ts, self.tc = target_system, target_component
        self.idle_s, self.batch, self.retries = idle_s, batch, retries
        self.count: int | None = None
        self.values: dict[str, float] = {}
        self.by_index: dict[int, str] = {}
        self.done = False
        self.error: str | None = None
        self.list_requests = 0
        self.read_requests = 0
        self._heard_s = 0.0
        self._asked_s = 0.0
        self._stalls = 0
        self._have_at_ask = 0

    def start(self, now: float) -> list[Any]:
        self._heard_s = self._asked_s = now
        return [self._list()]

    def _list(self) -> Any:
        self.list_requests += 1
        return mavlink.MAVLink_param_request_list_message(self.ts, self.tc)

    @property
    def missing(self) -> list[int]:
        if self.count is None:
            return []
        return [i for i in range(self.count) if i not in self.by_index]

    def on_message(self, msg: Any, now: float) -> list[Any]:
        if self.done or msg.get_type() != "PARAM_VALUE" or msg.get_srcSystem() != self.ts \
                or msg.get_srcComponent() != self.tc:
            return []
        self._heard_s = now
        if msg.param_count > 0:
            self.count = int(msg.param_count)
        name = param_name(msg.param_id)
        self.values[name] = float(msg.param_value)
        if 0 <= msg.param_index < 65535:  # 65535 (-1): the echo of a PARAM_SET, no index
            self.by_index[int(msg.param_index)] = name
        if self.count is not None and len(self.by_index) >= self.count:
            self.done = True
        return []

    def on_tick(self, now: float) -> list[Any]:
        if self.done or now - max(self._heard_s, self._asked_s) < self.idle_s:
            return []
        have = len(self.by_index)
        self._stalls = 0 if have > self._have_at_ask else self._stalls + 1
        if self._stalls > self.retries:
            self.done = True
            self.error = (f"parameter fetch gave up after {self.retries} rounds without progress: "
                          f"{len(self.missing) if self.count is not None else 'all'} of "
                          f"{self.count if self.count is not None else '?'} missing")
            return []
        self._have_at_ask = have
        self._asked_s = now
        if self.count is None:
            return [self._list()]
        out = []
        for i in self.missing[:self.batch]:
            self.read_requests += 1
            out.append(mavlink.MAVLink_param_request_read_message(self.ts, self.tc, b"", i))
        return out
