"""Standard normal draws handed out ``k`` at a time from blocks drawn ahead.

The simulation draws 14 normals per sensor sample (100 Hz) and 2-3 per current step (40 Hz);
``Generator.standard_normal(k)`` costs ~1 us a call whatever ``k``, most of it call overhead. A
``numpy.random.Generator`` fills an array one normal after the other from its bit stream, in C
order for a 2-D shape (no state carried between calls, unlike the legacy ``RandomState.gauss``),
so ``take()`` returns exactly the values that ``standard_normal(k)`` calls on the same generator
would (a test checks it). The generator itself runs ahead by up to one block: share it with
nothing else.
"""

from __future__ import annotations

import numpy as np


class NormalStream:
    """``take()`` = ``rng.standard_normal(k).tolist()``, from blocks of ``rows`` such draws."""

    def __init__(self, rng: np.random.Generator, k: int, rows: int = 256) -> None:
        if k < 1 or rows < 1:
            raise ValueError(f"k and rows must be >= 1, got {k} and {rows}")
        self.rng = rng
        self.k = int(k)
        self.rows = int(rows)
        self._rows = iter(())

    def take(self) -> list[float]:
        """The next ``k`` standard normals (Python floats)."""
        row = next(self._rows, None)
        if row is None:
            self._rows = iter(self.rng.standard_normal((self.rows, self.k)).tolist())
            row = next(self._rows)
        return row
