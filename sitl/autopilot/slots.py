"""An attribute kept in a float64 array: how the controllers and the navigator expose the values
their compiled step (:mod:`sitl.autopilot.control_kernel`) reads and writes in place."""

from __future__ import annotations

from typing import Any


class Slot:
    """A float attribute stored in ``instance.slots[index]`` (read back as a Python float)."""

    def __init__(self, index: int, doc: str) -> None:
        self.index = index
        self.__doc__ = doc

    def __get__(self, instance: Any, owner: type | None = None) -> Any:
        if instance is None:
            return self
        return float(instance.slots[self.index])

    def __set__(self, instance: Any, value: float) -> None:
        instance.slots[self.index] = value
