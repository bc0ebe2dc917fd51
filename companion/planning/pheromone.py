"""Pheromone stores for APF-AC: the dense table ``tau[cells + 1, 8]`` or a sparse one.

The paper (section 2.4) observes that "after several iterations, the pheromone matrix gradually
appears as a sparse matrix, and it is also feasible to use sparsity for memory release": with
evaporation and the ``tau_min`` floor, every edge no ant touched recently sits at a value shared
by many edges. :class:`SparsePheromone` stores a row of 8 edges only for the cells whose edges
differ from that **background**; the rest is implicit:

* background: the edge into cell j has ``background[j]`` (STEP 3's start/goal ellipse evaluated at
  j, then evaporated and clipped every iteration like any untouched edge; it reaches ``tau_min``
  after about 20 iterations with the defaults), illegal moves have ``fill`` (tau0, likewise).
  Evaporation of the implicit edges is one pass over ``background`` (one float per cell), not
  over 8 edges per cell.
* rows: ``slot[cell]`` (int64, -1 = none) -> ``table[row, 8]``, created when an ant's update first
  touches the cell (in the compiled walk, :func:`companion.planning.kernels.apf_ac_ants`) and
  released after an update that leaves all 8 edges equal to their background again.

Every stored or implicit value goes through exactly the arithmetic of the dense table (the same
multiplications, additions of zero and clips, in the same order), so a plan is identical with
either store for the same seed (tests compare them bit for bit).

Memory: dense 4 tables x 64 bytes per cell (pheromone, eq. 4 deposit, eq. 9/10 batch sums);
sparse 8 (slot) + 8 (background) bytes per cell, and per stored row 64 (pheromone) + 64 (deposit)
+ 8 (owner), + 128 in batch mode (eq. 9/10 sums).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.planning.kernels import PheromoneArrays, dense_pheromone

PHEROMONE_STORES = ("dense", "sparse")


def apply_update(table: np.ndarray, rows: Any, params: Any, deposit: np.ndarray, local_sum: np.ndarray | None,
                 elite: list[tuple[tuple[np.ndarray, np.ndarray], float]]) -> None:
    """Eq. 3/4/11 + STEP 8 on ``table`` in place: evaporation, the deposit, the batch's local sums,
    then ``amount`` along each elite path's edges (cells -> table rows by ``rows``), clipped."""
    table *= 1.0 - params.rho
    table += deposit
    if local_sum is not None:
        table += local_sum
    for (cells, moves), amount in elite:
        table[rows(cells), moves] += amount
    np.clip(table, params.tau_min, params.tau_max, out=table)


class DensePheromone:
    """Every edge stored: ``table[cell, k]`` (cells + 1 rows, the last one the ``done`` sentinel)."""

    sparse = False

    def __init__(self, tau: np.ndarray) -> None:
        self.table = tau
        self.deposit = np.zeros_like(tau)
        self.reward = np.zeros_like(tau)
        self.punish = np.zeros_like(tau)
        self.peak_rows = len(tau)
        self.peak_bytes = self.nbytes

    def rows(self, cells: np.ndarray) -> np.ndarray:
        return cells

    def arrays(self) -> "PheromoneArrays":
        """The arrays the compiled walk reads and writes (:data:`companion.planning.kernels.PheromoneArrays`)."""
        return dense_pheromone(self.table, self.reward, self.punish, self.deposit)

    def grow(self) -> None:  # pragma: no cover - a dense table is never full
        raise AssertionError("a dense pheromone table cannot be full")

    def clear(self, batch: bool) -> None:
        self.deposit.fill(0.0)
        if batch:
            self.reward.fill(0.0)
            self.punish.fill(0.0)

    def update(self, params: Any, local: bool, elite: Any) -> None:
        apply_update(self.table, self.rows, params, self.deposit, None if local else self.reward - self.punish, elite)

    def dense(self) -> np.ndarray:
        return self.table

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.table, self.deposit, self.reward, self.punish))

    def stats(self) -> dict[str, int | str]:
        """What the store held at most: rows (cells with stored edges) and bytes allocated."""
        return {"store": "dense", "cells": len(self.table), "peak_rows": self.peak_rows, "peak_bytes": self.peak_bytes}


class SparsePheromone:
    """Rows only for cells whose edges differ from the background (see the module docstring).

    ``neighbour``/``done``: the colony graph's move targets; ``background``: per-cell value of the
    edges into each cell ``[cells + 1]`` (already clipped), ``fill``: the illegal moves' value;
    ``capacity``: rows allocated at first (doubled when full, never above the cell count)."""

    sparse = True

    def __init__(self, neighbour: np.ndarray, done: int, background: np.ndarray, fill: float, batch: bool,
                 capacity: int) -> None:
        self.neighbour = neighbour
        self.done = done
        self.n1 = done + 1
        self.background = np.ascontiguousarray(background, dtype=float)
        self.fill = float(fill)
        self.batch = batch
        self.slot = np.full(self.n1, -1, dtype=np.int64)
        self.used = np.zeros(1, dtype=np.int64)
        cap = max(1, min(int(capacity), self.n1))
        self.owner = np.zeros(cap, dtype=np.int64)
        self.table = np.zeros((cap, 8))
        self.deposit = np.zeros((cap, 8))
        self.reward = np.zeros((cap if batch else 0, 8))
        self.punish = np.zeros((cap if batch else 0, 8))
        self.peak_rows = 0
        self.peak_bytes = self.nbytes

    @property
    def n_rows(self) -> int:
        return int(self.used[0])

    def _background_rows(self, owners: np.ndarray) -> np.ndarray:
        nb = self.neighbour[owners, :8]
        return np.where(nb != self.done, self.background[nb], self.fill)

    def grow(self, need: int = 0) -> None:
        """Room for at least ``need`` more rows (else double), never more rows than cells."""
        cap = len(self.table)
        new = min(max(2 * cap, self.n_rows + need), self.n1)
        if new <= cap:
            return
        for name in ("owner", "table", "deposit") + (("reward", "punish") if self.batch else ()):
            old = getattr(self, name)
            grown = np.zeros((new,) + old.shape[1:], dtype=old.dtype)
            grown[:cap] = old
            setattr(self, name, grown)
        self.peak_bytes = max(self.peak_bytes, self.nbytes)

    def rows(self, cells: np.ndarray) -> np.ndarray:
        slots: np.ndarray = self.slot[cells]
        return slots

    def arrays(self) -> "PheromoneArrays":
        """The arrays the compiled walk reads and writes (they change when the store grows)."""
        return PheromoneArrays(self.table, self.slot, self.owner, self.used, self.background, self.fill,
                               self.reward, self.punish, self.deposit)

    def ensure(self, cells: np.ndarray) -> None:
        """Rows (with their background values) for every cell of ``cells`` that has none."""
        new = np.unique(cells[self.slot[cells] < 0])
        if not new.size:
            return
        if self.n_rows + new.size > len(self.table):
            self.grow(new.size)
        r0 = self.n_rows
        r = np.arange(r0, r0 + new.size)
        self.slot[new] = r
        self.owner[r] = new
        self.table[r] = self._background_rows(new)
        self.used[0] = r0 + new.size

    def clear(self, batch: bool) -> None:
        pass  # the accumulators are zeroed as they are spent (update)

    def update(self, params: Any, local: bool, elite: Any) -> None:
        """The dense update on the stored rows and on the background, then release the rows that
        are background again."""
        for (cells, _), _ in elite:
            self.ensure(cells)
        n = self.n_rows
        self.peak_rows = max(self.peak_rows, n)
        local_sum = None if local else self.reward[:n] - self.punish[:n]
        apply_update(self.table[:n], self.rows, params, self.deposit[:n], local_sum, elite)
        # spent: zero now, so rows that move or are made anew later start from zero
        self.deposit[:n] = 0.0
        if self.batch:
            self.reward[:n] = 0.0
            self.punish[:n] = 0.0
        # the implicit edges: evaporation, + 0.0 deposit (+ 0.0 local sums), clip, as dense
        bg = self.background
        bg *= 1.0 - params.rho
        np.clip(bg, params.tau_min, params.tau_max, out=bg)
        self.fill = float(np.clip(self.fill * (1.0 - params.rho), params.tau_min, params.tau_max))
        self._release()

    def _release(self) -> None:
        n = self.n_rows
        if not n:
            return
        owners = self.owner[:n]
        keep = (self.table[:n] != self._background_rows(owners)).any(axis=1)
        if keep.all():
            return
        self.slot[owners[~keep]] = -1
        idx = np.flatnonzero(keep)
        m = idx.size
        self.table[:m] = self.table[idx]
        self.owner[:m] = owners[idx]
        self.slot[self.owner[:m]] = np.arange(m)
        self.used[0] = m

    def dense(self) -> np.ndarray:
        """The full ``[cells + 1, 8]`` table this store stands for (for tests and inspection)."""
        out = self._background_rows(np.arange(self.n1))
        out[self.done] = self.fill
        n = self.n_rows
        out[self.owner[:n]] = self.table[:n]
        return out

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.slot, self.background, self.owner, self.table, self.deposit,
                                      self.reward, self.punish))

    def stats(self) -> dict[str, int | str]:
        """What the store held at most: rows (cells with stored edges) and bytes allocated."""
        return {"store": "sparse", "cells": self.n1, "peak_rows": self.peak_rows, "peak_bytes": self.peak_bytes}


def initial_capacity(max_steps: int, cells: int) -> int:
    """Rows a sparse store starts with: one ant's walk, at least 1/64 of the map."""
    return max(max_steps, int(math.ceil(cells / 64)))
