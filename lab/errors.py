"""The lab's own error, below the project's one error root (:mod:`companion.errors`)."""

from __future__ import annotations

from companion.errors import CompanionError


class HarnessError(CompanionError, RuntimeError):
    """A trial, bench or test harness could not go on: the emulator did not start or gave no
    summary, the companion ended early, a peer never answered. Also a RuntimeError."""
