"""Pictures of maps, planned paths and convergence curves (matplotlib, Agg backend, files only).

Imported only by the CLI and the benchmarks, never by planners. Axes use the cell index frame:
x = column (east), y = row drawn downwards (row 0, the northern row, at the top), like the map file.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from companion.planning.grid import GridMap  # noqa: E402
from companion.planning.result import PlanResult  # noqa: E402
from companion.planning.waypoints import WaypointPlan  # noqa: E402

_MAP_COLOURS = ListedColormap(["#ffffff", "#c8c8c8", "#202020"])  # free, inflated only, raw obstacle


def draw_map(ax, grid: GridMap) -> None:
    """Free cells white, inflated-only cells light grey, raw obstacles black; cell centres on integers."""
    layer = np.where(grid.occupied, 2, np.where(grid.inflated, 1, 0))
    ax.imshow(layer, cmap=_MAP_COLOURS, vmin=0, vmax=2, origin="upper", interpolation="nearest",
              extent=(-0.5, grid.cols - 0.5, grid.rows - 0.5, -0.5))
    ax.set_xlim(-0.5, grid.cols - 0.5)
    ax.set_ylim(grid.rows - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("column (east)")
    ax.set_ylabel("row (south)")


def _draw_result(ax, result: PlanResult, colour: str = "tab:blue") -> None:
    if result.path:
        p = np.asarray(result.path, dtype=float)
        ax.plot(p[:, 1], p[:, 0], "-", color=colour, lw=1.6, label=f"{result.algorithm} path")
    if result.deadlock_cell is not None:
        r, c = result.deadlock_cell
        ax.plot([c], [r], "x", color="tab:red", ms=10, mew=2.5, label="deadlock")


def _draw_endpoints(ax, start, goal) -> None:
    ax.plot([start[1]], [start[0]], "o", color="tab:green", ms=9, label="start")
    ax.plot([goal[1]], [goal[0]], "*", color="tab:red", ms=14, label="goal")


def _length_text(result: PlanResult) -> str:
    return f"length {result.length:.2f} cells" if math.isfinite(result.length) else (result.message or "no path")


def _draw_convergence(ax, result: PlanResult) -> None:
    it = np.arange(1, len(result.best_length_per_iteration) + 1)
    best = np.asarray(result.best_length_per_iteration, dtype=float)
    ax.plot(it, np.where(np.isfinite(best), best, np.nan), "-", color="tab:blue", label="best so far")
    if result.iteration_best_length:
        ib = np.asarray(result.iteration_best_length, dtype=float)
        ax.plot(it[: len(ib)], np.where(np.isfinite(ib), ib, np.nan), ".", color="tab:orange", ms=4,
                label="best of iteration")
    if result.convergence_iteration:
        ax.axvline(result.convergence_iteration, color="grey", ls="--", lw=1,
                   label=f"converged at {result.convergence_iteration}")
    ax.set_xlabel("iteration")
    ax.set_ylabel("path length (cells)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def plot_plan(grid: GridMap, result: PlanResult, waypoints: WaypointPlan | None, out_path: str | Path, *,
              start=None, goal=None, title: str = "") -> Path:
    """Map, inflated cells, path, waypoints and endpoints; a convergence panel for ant planners.

    ``start``/``goal`` default to the path's ends (pass them when the planner failed).
    """
    with_curve = bool(result.best_length_per_iteration)
    fig, axes = plt.subplots(1, 2 if with_curve else 1, figsize=(12 if with_curve else 6.5, 6), squeeze=False)
    ax = axes[0, 0]
    draw_map(ax, grid)
    _draw_result(ax, result)
    if waypoints is not None and waypoints.waypoints:
        w = np.asarray(waypoints.cells, dtype=float)
        ax.plot(w[:, 1], w[:, 0], "--o", color="tab:purple", lw=1.0, ms=5, mfc="none",
                label=f"waypoints ({len(w)}, {waypoints.turns} turns)")
    s = start if start is not None else (result.path[0] if result.path else None)
    g = goal if goal is not None else (result.path[-1] if result.path else None)
    if s is not None and g is not None:
        _draw_endpoints(ax, s, g)
    ax.set_title(title or f"{grid.name or 'map'}: {result.algorithm}, {_length_text(result)}", fontsize=10)
    # Outside the axes, so the legend never hides part of the map.
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    if with_curve:
        _draw_convergence(axes[0, 1], result)
        axes[0, 1].set_title("convergence", fontsize=10)
    return _save(fig, out_path)


def plot_paths(grid: GridMap, results: Mapping[str, PlanResult], out_path: str | Path, *, start=None, goal=None,
               title: str = "") -> Path:
    """Several planners' paths on the same map, one panel each, side by side (paper Fig. 2/4)."""
    n = max(1, len(results))
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.6), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (name, res) in enumerate(results.items()):
        ax = axes[0, i]
        draw_map(ax, grid)
        _draw_result(ax, res, colours[i % len(colours)])
        s = start if start is not None else (res.path[0] if res.path else None)
        g = goal if goal is not None else (res.path[-1] if res.path else None)
        if s is not None and g is not None:
            _draw_endpoints(ax, s, g)
        ax.set_title(f"{name}: {_length_text(res)}", fontsize=9)
    if title:
        fig.suptitle(title)
    return _save(fig, out_path)


def plot_convergence(curves: Mapping[str, np.ndarray], out_path: str | Path, *, title: str = "") -> Path:
    """Best-so-far length per iteration for each planner (paper Fig. 3/5).

    A 1-D curve is drawn as is; a 2-D array ``[runs, iterations]`` is drawn as its mean over runs
    with a +-1 standard deviation band (``inf`` entries, runs without a path yet, are left out).
    """
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, curve in curves.items():
        a = np.asarray(curve, dtype=float)
        a = np.where(np.isfinite(a), a, np.nan)
        if a.ndim == 1:
            ax.plot(np.arange(1, a.size + 1), a, label=name)
            continue
        with np.errstate(all="ignore"), _quiet_nan_warnings():
            mean = np.nanmean(a, axis=0)
            std = np.nanstd(a, axis=0)
        it = np.arange(1, a.shape[1] + 1)
        (line,) = ax.plot(it, mean, label=f"{name} (mean of {a.shape[0]})")
        ax.fill_between(it, mean - std, mean + std, color=line.get_color(), alpha=0.15)
    ax.set_xlabel("iteration")
    ax.set_ylabel("best path length (cells)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return _save(fig, out_path)


class _quiet_nan_warnings:
    """nanmean of an all-NaN column warns; an iteration before any ant arrived is expected."""

    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)


def _save(fig, out_path: str | Path) -> Path:
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=110, bbox_inches="tight")  # keeps the legend below the map
    plt.close(fig)
    return out
