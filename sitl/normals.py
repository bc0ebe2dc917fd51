"""Standard normal draws handed out a few at a time from blocks drawn ahead.

The simulation draws 14 normals per sensor sample (100 Hz) and 2-3 per current step (40 Hz);
``Generator.standard_normal(k)`` costs ~1 us a call whatever ``k``, most of it call overhead. A
``numpy.random.Generator`` fills an array one normal after the other from its bit stream (no
state carried between calls, unlike the legacy ``RandomState.gauss``), so ``take(k)`` calls
return exactly the values that ``standard_normal(k)`` calls on the same generator would (a test
checks it). The generator itself runs ahead by up to one block: share it with nothing else.
"""

from __future__ import annotations

import numpy as np


class NormalStream:
    """``take(k)`` = ``rng.standard_normal(k).tolist()``, from blocks of ``block`` draws."""

    def __init__(self, rng: np.random.Generator, block: int = 2048) -> None:
        if block < 1:
            raise ValueError(f"block must be >= 1, got {block}")
        self.rng = rng
        self.block = int(block)
        self._buf: list[float] = []
        self._i = 0

    def take(self, k: int) -> list[float]:
        """The next ``k`` standard normals (Python floats)."""
        i = self._i
        j = i + k
        if j > len(self._buf):
            rest = self._buf[i:]
            self._buf = rest + self.rng.standard_normal(max(self.block, k - len(rest))).tolist()
            i, j = 0, k
        self._i = j
        return self._buf[i:j]
