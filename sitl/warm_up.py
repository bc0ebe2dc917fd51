"""``python -m sitl.warm_up``: compile (or load from numba's on-disk cache) the emulator's kernels
now, with the argument types an emulator start uses, so its first start only loads them.

``python -m lab.warm_up`` (which ``make demo`` runs after installing) compiles its two parts in
processes of their own, beside the planner's: the ~20 s of CPU a fresh install's first emulator
start would spend compiling. :func:`controllers` needs only numpy and numba, :func:`physics` scipy
too (and our own sources on the path). The kernels are
the ones a real start compiles: the physics step (through a real :class:`Simulation` with a world
that has an obstacle), the clearance search, the sensor sample and the emulator's per-step
estimate, the 6-DOF mixer, and the autopilot's controllers (:mod:`sitl.autopilot.control_kernel`,
built at import: their signatures are explicit).
"""

from __future__ import annotations

import sys

import numpy as np


def controllers() -> None:
    """Compile (or load) the autopilot's controller kernels: they are built at import, with explicit
    signatures, and need only numpy and numba (no scipy)."""
    import sitl.autopilot.control_kernel  # noqa: F401


def physics() -> None:
    """Build what an emulator start builds that calls a compiled kernel, but for the controllers
    (:func:`controllers`; this part never imports them, so the two can compile side by side)."""
    from companion.planning.grid import GridMap
    from sitl import kernel
    from sitl.autopilot.motors import make_mixer
    from sitl.autopilot.position_filter import PositionFilter
    from sitl.environment import EnvironmentParams, World
    from sitl.simulation import Simulation
    from sitl.vehicle import preset

    occupied = np.zeros((3, 3), dtype=bool)
    occupied[0, 0] = True
    world = World(GridMap(occupied=occupied, inflated=occupied.copy(), cell_size_m=1.0))
    vehicle = preset("bluerov2-heavy")
    sim = Simulation(vehicle, EnvironmentParams(), np.random.default_rng(0), world=world, north_m=1.5, east_m=1.5)
    sim.sense()
    # The emulator's per-step estimate (sitl.emulator.Emulator.estimate), with its argument types.
    sim.sample_with(kernel.estimate, PositionFilter(velocity_noise_m_s=0.0, position_noise_m=0.0).state,
                    np.zeros(kernel.E_SIZE), 0.0, 0.0)
    make_mixer(vehicle.frame)


def warm_up() -> None:
    """Build what an emulator start builds that calls a compiled kernel (nothing is kept)."""
    controllers()
    physics()


def main() -> int:
    from sitl.kernel import AVAILABLE

    if not AVAILABLE:
        print("sitl.warm_up: numba is not installed; the emulator runs its kernels as plain Python", file=sys.stderr)
        return 0
    warm_up()
    return 0


if __name__ == "__main__":
    sys.exit(main())
