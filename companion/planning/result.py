"""The one result type every planner returns (A*, APF, ACO, IACO, APF-AC, APF-AC geodesic)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

Cell = tuple[int, int]


def _json_float(x: float) -> float | None:
    """JSON has no infinity: an unreached length (``math.inf``) becomes ``None``."""
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True, kw_only=True)
class PlanResult:
    """Outcome of one planner run on a grid.

    Attributes:
        algorithm: planner name, one of :data:`companion.planning.registry.ALGORITHMS`.
        path: best path as cells ``(row, col)`` from start to goal; empty when none was found.
        length: path length in cells (1 per straight step, sqrt 2 per diagonal); ``math.inf``
            when there is no path.
        runtime_s: wall time the planner spent, seconds (measured by the caller or planner), without
            ``compile_s``.
        compile_s: seconds of the call numba spent compiling the planner's kernels: a first run on a
            cold kernel cache (a fresh install); 0 once they are compiled or cached.
        load_s: seconds of the call spent loading the compiled kernels from numba's on-disk cache
            (the first ant planner run of a process); not in ``runtime_s``.
        success: True when ``path`` reaches the goal.
        lost_ants: ant planners: ants that died in a dead end over the whole run.
        convergence_iteration: 1-based iteration where the best length last improved (ant planners).
        best_length_per_iteration: best-so-far length after each iteration (``inf`` until found).
        iteration_best_length: best length of each iteration alone (``inf`` if no ant arrived).
        ant_steps: ant planners: moves walked by all ants over the run (for steps per second).
        step_limit: ant planners: moves an ant may make before it counts as lost.
        deadlock_cell: APF only: the cell where the descent got stuck.
        message: human-readable reason when not ``success``.
        min_hull_gap_m: smallest hull-to-obstacle gap of the waypoint path, metres (set by the
            mission layer, :func:`companion.planning.clearance.with_gap_report`; None = not assessed).
        close_passes: places where that gap is below the mission's danger gap (JSON dicts of
            :class:`companion.planning.clearance.ClosePass`).
    """

    algorithm: str
    path: tuple[Cell, ...]
    length: float
    runtime_s: float
    success: bool
    lost_ants: int = 0
    convergence_iteration: int | None = None
    best_length_per_iteration: tuple[float, ...] = ()
    iteration_best_length: tuple[float, ...] = ()
    ant_steps: int = 0
    step_limit: int = 0
    deadlock_cell: Cell | None = None
    message: str = ""
    min_hull_gap_m: float | None = None
    close_passes: tuple[dict[str, Any], ...] = ()
    compile_s: float = 0.0
    load_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """Plain JSON-able dict; infinite lengths become ``None`` (JSON has no infinity)."""
        return {
            "algorithm": self.algorithm,
            "success": self.success,
            "path": [[int(r), int(c)] for r, c in self.path],
            "length": _json_float(self.length),
            "runtime_s": float(self.runtime_s),
            "compile_s": float(self.compile_s),
            "load_s": float(self.load_s),
            "lost_ants": int(self.lost_ants),
            "convergence_iteration": self.convergence_iteration,
            "best_length_per_iteration": [_json_float(x) for x in self.best_length_per_iteration],
            "iteration_best_length": [_json_float(x) for x in self.iteration_best_length],
            "ant_steps": int(self.ant_steps),
            "step_limit": int(self.step_limit),
            "deadlock_cell": None if self.deadlock_cell is None else [int(v) for v in self.deadlock_cell],
            "message": self.message,
            "min_hull_gap_m": None if self.min_hull_gap_m is None else _json_float(self.min_hull_gap_m),
            "close_passes": [dict(p) for p in self.close_passes],
        }

    def runtime_text(self) -> str:
        """``"0.312 s"``, plus the first run's kernel compile and loading when there were any."""
        load = f" (+{self.load_s:.2f} s loading the compiled kernels: first run only)" if self.load_s >= 0.005 else ""
        return f"{self.runtime_s:.3f} s{compile_note(self.compile_s)}{load}"


def compile_note(compile_s: float | None) -> str:
    """What to say after a planner's run time about its kernel compile (s): nothing when there was
    none, else ``" (+5.4 s compiling the planner's kernels: first run only)"``."""
    if not compile_s:
        return ""
    return f" (+{compile_s:.1f} s compiling the planner's kernels: first run only)"
