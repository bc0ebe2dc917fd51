"""Shared argparse ``type=`` validators and the one-line parser for every CLI (``companion ...``
and ``companion-sitl``): part of the layer both programs share (tests/test_layers.py SHARED_LAYER).

Each validator raises :class:`argparse.ArgumentTypeError`, so argparse prints its usage line and
``error: argument --NAME: ...`` and exits with code 2 (bad input), never a traceback.
"""

from __future__ import annotations

import argparse
import math
from typing import Any, Callable


def _number(convert: Callable[[str], float], what: str, ok: Callable[[float], bool]) -> Callable[[str], Any]:
    """A validator: ``convert(text)``, finite and ``ok``, else "expected WHAT, got TEXT"."""
    def parse(text: str) -> Any:
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not (math.isfinite(value) and ok(value)):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text}")
        return value
    return parse


positive_int: Callable[[str], int] = _number(int, "a positive integer", lambda v: v >= 1)
non_negative_int: Callable[[str], int] = _number(int, "a non-negative integer", lambda v: v >= 0)
positive_float: Callable[[str], float] = _number(float, "a positive number", lambda v: v > 0)
non_negative_float: Callable[[str], float] = _number(float, "a non-negative number", lambda v: v >= 0)


def speedup(text: str) -> float:
    """``N`` (> 0) times real time, or ``max`` (returned as ``inf``: as fast as possible)."""
    if text.strip().lower() == "max":
        return math.inf
    return _SPEEDUP(text)


_SPEEDUP: Callable[[str], float] = _number(float, "a positive number or 'max'", lambda v: v > 0)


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
    """An ``ArgumentParser`` whose errors are one line ``PROGRAM: error: ...`` and exit code 2, PROGRAM
    the first word of ``prog`` (``companion`` for ``companion plan``, or ``companion-sitl``).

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
        self.exit(2, f"{self.prog.split()[0]}: error: {message} (see '{self.prog} --help')\n")
