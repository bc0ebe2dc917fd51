"""A seeded UDP fault proxy: drops, duplicates, reorders and delays datagrams, per direction.

Put it between two MAVLink programs on loopback::

    proxy = FaultProxy(upstream=("127.0.0.1", emulator_port), down=Faults(drop=0.2), up=Faults(drop=0.2), seed=1)
    proxy.start()              # a thread; the client talks to proxy.address instead of the emulator
    ...
    proxy.stop(); print(proxy.stats)

"up" is client -> upstream, "down" upstream -> client (the client is whoever sent last to the
proxy's port). Each direction has its own seeded random stream, so a run is repeatable for the
same traffic. The decision for one datagram (:meth:`Faults.decide`) is pure.
"""

from __future__ import annotations

import heapq
import select
import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from companion.errors import ParameterError


@dataclass(frozen=True, kw_only=True)
class Faults:
    """Fault rates for one direction: probabilities in 0..1, delays in seconds."""

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0       # hold this datagram back by reorder_s, so later ones overtake it
    reorder_s: float = 0.02
    delay_s: float = 0.0       # fixed one-way delay
    jitter_s: float = 0.0      # plus uniform 0..jitter_s (which also reorders)

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate", "reorder"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ParameterError(f"{name} must be a probability in 0..1, got {v}")
        if self.delay_s < 0 or self.jitter_s < 0 or self.reorder_s < 0:
            raise ParameterError("delays must be >= 0")

    def decide(self, rng: np.random.Generator) -> tuple[int, bool, float]:
        """(copies to deliver 0..2, hold back for reordering, delay s) for one datagram."""
        if rng.random() < self.drop:
            return 0, False, 0.0
        copies = 2 if rng.random() < self.duplicate else 1
        hold = rng.random() < self.reorder
        delay = self.delay_s + (rng.random() * self.jitter_s if self.jitter_s else 0.0)
        return copies, hold, delay


@dataclass
class DirectionStats:
    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0


@dataclass
class ProxyStats:
    up: DirectionStats = field(default_factory=DirectionStats)
    down: DirectionStats = field(default_factory=DirectionStats)


class FaultProxy:
    """UDP proxy with :class:`Faults` each way (see module docstring). ``listen`` port 0 = any free port."""

    def __init__(self, upstream: tuple[str, int], *, up: Faults = Faults(), down: Faults = Faults(), seed: int = 0,
                 listen: tuple[str, int] = ("127.0.0.1", 0)) -> None:
        self.upstream = upstream
        self.faults = {"up": up, "down": down}
        seeds = np.random.SeedSequence(seed).spawn(2)
        self._rng = {"up": np.random.default_rng(seeds[0]), "down": np.random.default_rng(seeds[1])}
        self.stats = ProxyStats()
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(listen)
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        for s in (self.front, self.back):
            s.setblocking(False)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.client: tuple | None = None
        self._queue: list[tuple[float, int, str, bytes]] = []  # (due, n, direction, data)
        self._n = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        return self.front.getsockname()

    def set_faults(self, *, up: Faults | None = None, down: Faults | None = None) -> None:
        if up is not None:
            self.faults["up"] = up
        if down is not None:
            self.faults["down"] = down

    def _schedule(self, direction: str, data: bytes, now: float) -> None:
        st = getattr(self.stats, direction)
        st.received += 1
        copies, hold, delay = self.faults[direction].decide(self._rng[direction])
        if copies == 0:
            st.dropped += 1
            return
        if copies == 2:
            st.duplicated += 1
        if hold:
            st.reordered += 1
            delay += self.faults[direction].reorder_s  # later datagrams overtake it
        for _ in range(copies):
            self._n += 1
            heapq.heappush(self._queue, (now + delay, self._n, direction, data))

    def _deliver(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._queue)
            try:
                if direction == "up":
                    self.back.sendto(data, self.upstream)
                elif self.client is not None:
                    self.front.sendto(data, self.client)
                else:
                    continue
            except OSError:
                continue
            getattr(self.stats, direction).delivered += 1

    def _loop(self) -> None:
        while not self._stop.is_set():
            timeout = 0.02
            if self._queue:
                timeout = max(0.0, min(timeout, self._queue[0][0] - time.monotonic()))
            ready, _, _ = select.select([self.front, self.back], [], [], timeout)
            now = time.monotonic()
            for sock in ready:
                for _ in range(256):
                    try:
                        data, addr = sock.recvfrom(65535)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    if sock is self.front:
                        self.client = addr
                        self._schedule("up", data, now)
                    else:
                        self._schedule("down", data, now)
            self._deliver(time.monotonic())

    def start(self) -> FaultProxy:
        self._thread = threading.Thread(target=self._loop, name="fault-proxy", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the sockets (idempotent; ``stats`` stay readable)."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        self.front.close()
        self.back.close()

    def __enter__(self) -> FaultProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
