"""Child processes that cannot outlive their parent (the demo's emulator, test harnesses).

On Linux the child asks the kernel for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``), so a
parent killed with SIGKILL (or a test runner hitting its timeout) leaves no emulator behind
still spinning on a UDP port. Elsewhere this is a no-op and normal clean-up applies.
"""

from __future__ import annotations

import ctypes
import signal
import sys
from typing import Callable

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def die_with_parent_hook() -> Callable[[], None] | None:
    """A ``preexec_fn`` for :class:`subprocess.Popen` that ties the child's life to ours."""
    return _die_with_parent if sys.platform.startswith("linux") else None
