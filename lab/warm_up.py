"""``python -m lab.warm_up [PART ...]``: compile (or load from numba's on-disk cache) every kernel a
first ``companion demo`` compiles, by doing what it does: plan the demo's mission (the planner's
kernels, with exactly its argument types) and build what an emulator start builds
(:mod:`sitl.warm_up`). The parts compile side by side, one process each; ``make demo`` and
``make test`` run it once after installing, so a first demo or test only loads the kernels (and,
where bytecode writing is on, finds the bytecode of what it imports).
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

from companion.errors import UsageError

#: The parts, each compiled in its own process (numba's cache takes concurrent writers: each file is
#: written whole). "controllers" needs only numpy and numba; "planner" and "physics" need scipy too.
WARM_UP_PARTS = ("controllers", "planner", "physics")


def _check(parts: tuple[str, ...]) -> None:
    unknown = set(parts) - set(WARM_UP_PARTS)
    if unknown:
        raise UsageError(f"unknown warm-up part(s) {', '.join(sorted(unknown))}; "
                         f"choose from {', '.join(WARM_UP_PARTS)}")


def warm_up(*parts: str, mission_name: str | None = None) -> None:
    """Compile (or load) ``parts`` (default all of :data:`WARM_UP_PARTS`) in this process; the planner
    part plans ``mission_name`` (default the demo's mission)."""
    from sitl import warm_up as emulator_kernels

    _check(parts)
    for part in parts or WARM_UP_PARTS:
        if part == "controllers":
            emulator_kernels.controllers()
        elif part == "physics":
            emulator_kernels.physics()
        else:
            from companion.mission.spec import load_mission
            from companion.planning.registry import plan
            from lab.commands.demo import DEFAULT_MISSION

            mission = load_mission(mission_name or DEFAULT_MISSION)
            grid = mission.safe_grid(mission.start, mission.goal).grid  # the grid the companion plans on
            plan(grid, mission.start, mission.goal, mission.algorithm, params=dict(mission.planner))


def warm_up_side_by_side(parts: tuple[str, ...] = WARM_UP_PARTS) -> None:
    """:func:`warm_up` of each part in a process of its own, all at once: forked after importing
    what every part needs (numpy, scipy, numba: ~1.5 s of CPU a process would spend again), none of
    the kernels, so each part compiles its own."""
    _check(parts)  # before starting any
    import numba  # noqa: F401
    import scipy.ndimage  # noqa: F401
    import scipy.sparse.csgraph  # noqa: F401

    import companion.mission.spec  # noqa: F401

    with ProcessPoolExecutor(max_workers=len(parts), mp_context=get_context("fork")) as pool:
        for done in [pool.submit(warm_up, part) for part in parts]:
            done.result()
    # The bytecode of what the two programs import (written where bytecode writing is on), now the
    # kernels are cached: otherwise each start compiles those modules from source again.
    import companion.cli  # noqa: F401
    import companion.runtime  # noqa: F401
    import sitl.__main__  # noqa: F401
    import sitl.server  # noqa: F401


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lab.warm_up", description=__doc__.split("\n\n")[0])
    parser.add_argument("parts", nargs="*", metavar="PART",
                        help=f"what to compile (default all: {', '.join(WARM_UP_PARTS)})")
    args = parser.parse_args(argv)
    try:
        _check(tuple(args.parts))
    except UsageError as exc:
        parser.error(str(exc))
    from sitl.kernel import AVAILABLE

    if not AVAILABLE:
        print("lab.warm_up: numba is not installed; the kernels run as plain Python", file=sys.stderr)
        return 0
    warm_up_side_by_side(tuple(args.parts) or WARM_UP_PARTS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
