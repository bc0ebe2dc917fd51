"""numba's ``njit``, or where numba is missing or broken an ``njit`` that leaves the function as it is
(the same results, as plain Python, slowly): one shim for the planner's and the emulator's kernels.
Part of the layer both programs share (tests/test_layers.py SHARED_LAYER)."""

from __future__ import annotations

from typing import Any

try:  # numba is a dependency, but a broken or missing install must not stop A*, APF or the emulator
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False

    def njit(*args: Any, **kwargs: Any) -> Any:  # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

__all__ = ["AVAILABLE", "njit"]
