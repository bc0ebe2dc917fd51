"""Bounded waits for tests and test tools: poll a condition until it holds or the time is up."""

from __future__ import annotations

import time
from typing import Callable


def wait_until(predicate: Callable[[], object], timeout_s: float, *, poll_s: float = 0.01) -> bool:
    """True as soon as ``predicate()`` is truthy; False after ``timeout_s`` of wall clock (asked
    once more at the end, so a condition met during the last sleep counts). ``poll_s``: seconds
    between tries."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())
