"""Pacing the emulator's vehicle time against the wall clock, pure (times are passed in).

The loop asks :meth:`Pacer.wait_s` before each control period how long to sleep. A loop that
fell behind (a slow step) catches up by not sleeping, but at most :data:`MAX_LAG_S` of wall
clock: after a longer stall (the process stopped with SIGSTOP, a starved machine) the time
beyond that is dropped and vehicle time simply resumes where it was. Replaying it would run
seconds of vehicle time in a burst of milliseconds in which no frame from outside can arrive: a
companion that stopped its pilot input while the autopilot was silent would find the
pilot-input failsafe (FS_PILOT_TIMEOUT, 3 s of vehicle time) tripped before it could resume.
ArduPilot's SITL does the same (``Aircraft::sync_frame_time`` caps its sleep debt at -0.1 s).
"""

from __future__ import annotations

import math

from companion.errors import ParameterError

#: Wall-clock seconds the loop may catch up after falling behind (ArduPilot SITL: 0.1 s).
MAX_LAG_S = 0.1


class Pacer:
    """Vehicle time (s) runs ``speedup`` times faster than the wall clock (s) from :meth:`start`;
    ``dropped_s`` counts the wall seconds of stalls beyond ``max_lag_s`` that were not replayed."""

    def __init__(self, speedup: float, *, max_lag_s: float = MAX_LAG_S) -> None:
        if not speedup > 0:
            raise ParameterError(f"speedup must be positive, got {speedup!r}")
        self.speedup = speedup
        self.max_lag_s = max_lag_s
        self.dropped_s = 0.0
        self._wall0 = 0.0
        self._sim0 = 0.0

    @property
    def paced(self) -> bool:
        return math.isfinite(self.speedup)

    def start(self, wall_s: float, sim_s: float) -> None:
        self._wall0, self._sim0 = wall_s, sim_s

    def wait_s(self, wall_s: float, sim_s: float) -> float:
        """Wall seconds to wait before the control period that begins at vehicle time ``sim_s``
        (<= 0: step now). Falling more than ``max_lag_s`` behind moves the anchor instead."""
        if not self.paced:
            return 0.0
        wait = self._wall0 + (sim_s - self._sim0) / self.speedup - wall_s
        if wait < -self.max_lag_s:
            drop = -wait - self.max_lag_s
            self._wall0 += drop
            self.dropped_s += drop
            wait = -self.max_lag_s
        return wait
