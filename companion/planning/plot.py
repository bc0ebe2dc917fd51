"""Pictures of maps, planned paths and convergence curves (matplotlib, Agg backend, files only).

Imported only by the CLI and the benchmarks, never by planners. Axes are the mission's local
frame in metres, east right and north up (origin: the map's south-west corner), like the demo and
log plots; the plan plot adds the cell indices (column on top, row on the right) as secondary axes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from companion.planning.grid import Cell, GridMap  # noqa: E402
from companion.planning.result import PlanResult  # noqa: E402
from companion.planning.waypoints import WaypointPlan  # noqa: E402

_MAP_COLOURS = ListedColormap(["#ffffff", "#c8c8c8", "#202020"])  # free, inflated only, raw obstacle


def _east_north(grid: GridMap, cells: Any) -> np.ndarray:
    """(n, 2) array of cell centres as (east, north) metres; ``cells`` are (row, col) pairs."""
    rc = np.asarray(cells, dtype=float).reshape(-1, 2)
    return np.column_stack([(rc[:, 1] + 0.5) * grid.cell_size_m, (grid.rows - rc[:, 0] - 0.5) * grid.cell_size_m])


def draw_map(ax: Any, grid: GridMap, *, cell_axes: bool = False) -> None:
    """Free cells white, inflated-only cells light grey, raw obstacles black, in metres (east,
    north); with ``cell_axes`` the column and row indices as secondary axes (top, right)."""
    layer = np.where(grid.occupied, 2, np.where(grid.inflated, 1, 0))
    size = grid.cell_size_m
    width, height = grid.cols * size, grid.rows * size
    ax.imshow(layer, cmap=_MAP_COLOURS, vmin=0, vmax=2, origin="upper", interpolation="nearest",
              extent=(0.0, width, 0.0, height))
    ax.set_xlim(0.0, width)
    ax.set_ylim(0.0, height)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    if cell_axes:
        rows = grid.rows
        top = ax.secondary_xaxis("top", functions=(lambda e: e / size - 0.5, lambda c: (c + 0.5) * size))
        top.set_xlabel("column", fontsize=8)
        right = ax.secondary_yaxis("right", functions=(lambda n: rows - 0.5 - n / size,
                                                       lambda r: (rows - 0.5 - r) * size))
        right.set_ylabel("row", fontsize=8)
        for sec in (top, right):
            sec.tick_params(labelsize=7)


def _draw_result(ax: Any, grid: GridMap, result: PlanResult, colour: str = "tab:blue") -> None:
    if result.path:
        p = _east_north(grid, result.path)
        ax.plot(p[:, 0], p[:, 1], "-", color=colour, lw=1.6, label=f"{result.algorithm} cell path")
    if result.deadlock_cell is not None:
        d = _east_north(grid, [result.deadlock_cell])
        ax.plot(d[:, 0], d[:, 1], "x", color="tab:red", ms=10, mew=2.5, label="deadlock")


def _draw_endpoints(ax: Any, grid: GridMap, start: Cell | None, goal: Cell | None) -> None:
    (se, sn), (ge, gn) = _east_north(grid, [start, goal])
    ax.plot([se], [sn], "o", color="tab:green", ms=9, label="start")
    ax.plot([ge], [gn], "*", color="tab:red", ms=14, label="goal")


def _length_text(result: PlanResult, cell_size_m: float = 1.0) -> str:
    if not math.isfinite(result.length):
        return result.message or "no path"
    return f"cell path {result.length * cell_size_m:.2f} m"


def _draw_convergence(ax: Any, result: PlanResult, cell_size_m: float = 1.0) -> None:
    """Best-so-far and per-iteration best cell-path lengths, in metres."""
    it = np.arange(1, len(result.best_length_per_iteration) + 1)
    best = np.asarray(result.best_length_per_iteration, dtype=float) * cell_size_m
    ax.plot(it, np.where(np.isfinite(best), best, np.nan), "-", color="tab:blue", label="best so far")
    if result.iteration_best_length:
        ib = np.asarray(result.iteration_best_length, dtype=float) * cell_size_m
        ax.plot(it[: len(ib)], np.where(np.isfinite(ib), ib, np.nan), ".", color="tab:orange", ms=4,
                label="best of iteration")
    if result.convergence_iteration:
        ax.axvline(result.convergence_iteration, color="grey", ls="--", lw=1,
                   label=f"converged at {result.convergence_iteration}")
    ax.set_xlabel("iteration")
    ax.set_ylabel("cell path length (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def plot_plan(grid: GridMap, result: PlanResult, waypoints: WaypointPlan | None, out_path: str | Path, *,
              start: Cell | None = None, goal: Cell | None = None, title: str = "") -> Path:
    """Map, inflated cells, path, waypoints and endpoints; a convergence panel for ant planners.

    ``start``/``goal`` default to the path's ends (pass them when the planner failed).
    """
    with_curve = bool(result.best_length_per_iteration)
    height = max(3.5, 6.0 * grid.rows / max(grid.cols, 1) + 2.2)  # the map panel is 6 in wide
    fig, axes = plt.subplots(1, 2 if with_curve else 1, figsize=(12 if with_curve else 6.5, height), squeeze=False)
    ax = axes[0, 0]
    draw_map(ax, grid, cell_axes=True)
    ax.plot([], [], "s", color=_MAP_COLOURS(2), label="obstacle")
    if np.any(grid.inflated & ~grid.occupied):
        ax.plot([], [], "s", color=_MAP_COLOURS(1), label="inflation margin")
    _draw_result(ax, grid, result)
    line = ""
    if waypoints is not None and waypoints.waypoints:
        w = np.asarray([(p.east_m, p.north_m) for p in waypoints.waypoints], dtype=float)
        ax.plot(w[:, 0], w[:, 1], "-o", color="tab:purple", lw=1.4, ms=5, mfc="none",
                label=f"waypoint line ({len(w)} waypoints, {waypoints.turns} turns)")
        line = f", waypoint line {waypoints.length_m:.2f} m"
    s = start if start is not None else (result.path[0] if result.path else None)
    g = goal if goal is not None else (result.path[-1] if result.path else None)
    if s is not None and g is not None:
        _draw_endpoints(ax, grid, s, g)
    ax.set_title(title or f"{grid.name or 'map'}: {result.algorithm}, {_length_text(result, grid.cell_size_m)}{line}",
                 fontsize=10, pad=24)
    # Below the axes, so the legend never hides part of the map (the right side has the row axis).
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, frameon=False)
    if with_curve:
        _draw_convergence(axes[0, 1], result, grid.cell_size_m)
        axes[0, 1].set_title("convergence", fontsize=10)
    return _save(fig, out_path)


def plot_paths(grid: GridMap, results: Mapping[str, PlanResult], out_path: str | Path, *, start: Cell | None = None,
               goal: Cell | None = None, title: str = "") -> Path:
    """Several planners' paths on the same map, one panel each, side by side (paper Fig. 2/4)."""
    n = max(1, len(results))
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.6), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (name, res) in enumerate(results.items()):
        ax = axes[0, i]
        draw_map(ax, grid)
        _draw_result(ax, grid, res, colours[i % len(colours)])
        s = start if start is not None else (res.path[0] if res.path else None)
        g = goal if goal is not None else (res.path[-1] if res.path else None)
        if s is not None and g is not None:
            _draw_endpoints(ax, grid, s, g)
        ax.set_title(f"{name}: {_length_text(res, grid.cell_size_m)}", fontsize=9)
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

    def __enter__(self) -> None:
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc: Any) -> Any:
        return self._ctx.__exit__(*exc)


def _save(fig: Any, out_path: str | Path) -> Path:
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=110, bbox_inches="tight")  # keeps the legend below the map
    plt.close(fig)
    return out
