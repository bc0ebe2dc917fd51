"""Bounded waits for tests and test tools: poll a condition, or take messages, until the time is up.

Both stop by themselves after ``timeout_s`` of wall clock (test rule: every loop is bounded).
"""

from __future__ import annotations

import time
from typing import Callable, TypeVar

T = TypeVar("T")


def wait_until(predicate: Callable[[], object], timeout_s: float, *, poll_s: float = 0.01) -> bool:
    """True as soon as ``predicate()`` is truthy; False after ``timeout_s`` (it is asked once more
    at the end, so a condition met during the last sleep counts). ``poll_s``: seconds between tries."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


def first_match(receive: Callable[[], T | None], timeout_s: float,
                cond: Callable[[T], object] = lambda item: True) -> T | None:
    """The first item from ``receive()`` (a call that blocks briefly and returns None when nothing
    came, as pymavlink's ``recv_match(..., timeout=...)``) for which ``cond`` holds; items that do
    not match are dropped. None after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        item = receive()
        if item is not None and cond(item):
            return item
    return None


def request_until_answered(send: Callable[[], object], answer: Callable[[float], T | None], *, tries: int = 5,
                           every_s: float = 1.0) -> T | None:
    """Send a request and wait ``every_s`` seconds for its answer (``answer(timeout_s)``, e.g. a
    :func:`first_match` over a link), sending again up to ``tries`` times, as a ground station
    repeats a request a lossy link dropped; the answer, or None."""
    for _ in range(tries):
        send()
        reply = answer(every_s)
        if reply is not None:
            return reply
    return None
