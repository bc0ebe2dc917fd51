"""Ending a child process the lab or a test started: a signal, a bounded wait, SIGKILL after it."""

from __future__ import annotations

import signal
import subprocess
from typing import Any


def stop_process(proc: Any, *, sig: int = signal.SIGTERM, timeout_s: float = 10.0, drain: bool = True) -> bool:
    """Send ``sig`` to ``proc`` (a :class:`subprocess.Popen` or :class:`lab.forked.ForkedProcess`) if
    it still runs and wait ``timeout_s`` s for it; SIGKILL and wait for it if it did not end. A
    Popen's pipes are drained meanwhile (a child blocked on a full pipe would never end), unless
    ``drain`` is False: the caller's own threads read them (draining here too would close the pipes
    under those threads and take their last lines). True if it ended without the SIGKILL; its exit
    status is then ``proc.returncode``."""
    if proc.poll() is not None:
        return True
    communicate = getattr(proc, "communicate", None) if drain and (proc.stdout or proc.stderr) else None
    wait = (lambda t: communicate(timeout=t)) if communicate else proc.wait
    proc.send_signal(sig)
    try:
        wait(timeout_s)
        return True
    except subprocess.TimeoutExpired:
        proc.kill()
        wait(None)
        return False
