"""Shared argparse ``type=`` validators for every CLI (``companion ...`` and ``companion-sitl``).

Each raises :class:`argparse.ArgumentTypeError`, so argparse prints its usage line and
``error: argument --NAME: ...`` and exits with code 2 (bad input), never a traceback.
"""

from __future__ import annotations

import argparse
import math


def _int(text: str, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None


def _float(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text}")
    return value


def positive_int(text: str) -> int:
    value = _int(text, "a positive integer")
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def non_negative_int(text: str) -> int:
    value = _int(text, "a non-negative integer")
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {value}")
    return value


def positive_float(text: str) -> float:
    value = _float(text, "a positive number")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def non_negative_float(text: str) -> float:
    value = _float(text, "a non-negative number")
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative number, got {text}")
    return value


def speedup(text: str) -> float:
    """``N`` (> 0) times real time, or ``max`` (returned as ``inf``: as fast as possible)."""
    if text.strip().lower() == "max":
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'max', got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number or 'max', got {text!r}")
    return value


def speedup_text(value: float) -> str:
    """The ``--speedup`` spelling of a :func:`speedup` value (for a child ``companion-sitl``)."""
    return "max" if math.isinf(value) else f"{value:g}"


def current_ne(text: str) -> tuple[float, float]:
    """``N,E``: a mean water current, m/s north and east."""
    parts = text.split(",")
    try:
        n, e = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--current must be N,E in m/s (e.g. 0.2,-0.1), got {text!r}") from None
    if not (math.isfinite(n) and math.isfinite(e)):
        raise argparse.ArgumentTypeError(f"--current must be finite, got {text!r}")
    return n, e


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line ``companion: error: ...`` and exit code 2.

    The same shape as every other bad input (README), instead of argparse's usage block and its
    ``companion plan: error:`` prefix; the line ends with where to read the usage.
    """

    def __init__(self, *args, **kwargs) -> None:
        # No prefix abbreviations: `--connect udp:...` must be named as unknown, not be taken for
        # `--connect-timeout` and fail as "invalid float value" (abbreviations also break when an
        # option is added later).
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"companion: error: {message} (see '{self.prog} --help')\n")
