"""One entry point for the six planners by name, with mission ``[planner]`` keys as parameters.

Parameter keys (from a mission's ``[planner]`` table or the ``params`` argument):

* ``seed``, ``ants``, ``iterations``: shared; used by the ant planners, ignored by ``astar``/``apf``.
  The explicit ``seed``/``ants``/``iterations`` arguments of :func:`plan` win over these keys.
* any other top-level key names a parameter field (e.g. ``alpha``, ``beta``, ``rho``, ``xi`` for
  ant planners, ``zeta``, ``eta``, ``d0``, ``variant``, ``max_steps`` for ``apf``); it applies to
  the selected planner when that planner has the field, so one mission can carry settings for
  several planners. A key no planner knows is an error naming it (a typo must not pass silently).
* a sub-table named after a planner (``[planner.apf]``, ``[planner.apf-ac]``...) applies to that
  planner only; a key in it that the planner does not have is an error.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
from typing import TYPE_CHECKING, Any, Callable

from companion.errors import PlanningError

if TYPE_CHECKING:  # light at import: `companion plan --help` reads ALGORITHMS without numpy
    from companion.planning.grid import Cell, GridMap
    from companion.planning.result import PlanResult

ALGORITHMS = ("astar", "apf", "aco", "iaco", "apf-ac", "apf-ac-geodesic")
SHARED_KEYS = ("seed", "ants", "iterations")
IGNORED_KEYS = ("algorithm",)  # chosen by the caller, not a planner parameter

# name -> (module, params class, plan function); imported lazily so a missing or broken ant
# planner does not stop A* and APF from working.
_PLANNERS: dict[str, tuple[str, str | None, str]] = {
    "astar": ("companion.planning.astar", None, "plan_astar"),
    "apf": ("companion.planning.apf", "ApfParams", "plan_apf"),
    "aco": ("companion.planning.aco", "AcoParams", "plan_aco"),
    "iaco": ("companion.planning.iaco", "IacoParams", "plan_iaco"),
    "apf-ac": ("companion.planning.apf_ac", "ApfAcParams", "plan_apf_ac"),
    "apf-ac-geodesic": ("companion.planning.apf_ac_geodesic", "ApfAcGeodesicParams", "plan_apf_ac_geodesic"),
}
#: one line per planner: what it is (``companion plan --help``, the README's Planning section)
DESCRIPTIONS = {
    "astar": "A*, the exact shortest path (8-connected, no corner cutting)",
    "apf": "artificial potential field descent, the paper's improved field (eq. 13-16); deadlocks in traps",
    "aco": "traditional ant colony, eq. 1-4 with eta = 1/d (the paper's baseline)",
    "iaco": "improved ant colony of the paper's reference [40], our reading of its four points",
    "apf-ac": "the paper's APF-AC (STEPs 1-9), the same information as aco/iaco",
    "apf-ac-geodesic": "ours, not the paper's: ant colony guided by the exact cost-to-go (knows more than the others)",
}
_ANT_PLANNERS = ("aco", "iaco", "apf-ac", "apf-ac-geodesic")


def _load(algorithm: str) -> tuple[type | None, Callable[..., PlanResult]]:
    if algorithm not in _PLANNERS:
        raise PlanningError(f"unknown algorithm {algorithm!r} (choose one of {', '.join(ALGORITHMS)})")
    module_name, params_name, func_name = _PLANNERS[algorithm]
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise PlanningError(f"planner {algorithm!r} is not available: {exc}") from None
    params_cls = getattr(module, params_name) if params_name else None
    return params_cls, getattr(module, func_name)


def _field_names(algorithm: str) -> set[str]:
    params_cls, _ = _load(algorithm)
    return {f.name for f in dataclasses.fields(params_cls)} if params_cls is not None else set()


def _check_type(algorithm: str, key: str, value: Any, default: Any) -> None:
    """Catch TOML values of the wrong kind (e.g. ``ants = "40"``) before a planner trips on them."""
    if default is None or value is None:
        return
    ok: bool
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    else:
        ok = True
    if not ok:
        raise PlanningError(f"planner parameter {key!r} of {algorithm} must be like {default!r}, got {value!r}")


def build_params(algorithm: str, params: dict[str, Any] | None = None, *, ants: int | None = None,
                 iterations: int | None = None) -> Any:
    """The frozen params object of ``algorithm`` (None for astar) with ``params`` applied.

    Raises :class:`PlanningError` naming any unknown key or a value of the wrong kind.
    """
    params_cls, _ = _load(algorithm)
    params = dict(params or {})
    own = params.pop(algorithm, None)
    if own is not None and not isinstance(own, dict):
        raise PlanningError(f"planner.{algorithm} must be a table of parameters")
    for name in ALGORITHMS:  # other planners' tables are not ours to judge here
        params.pop(name, None)
    fields = _field_names(algorithm)
    overrides: dict[str, Any] = {}
    for key, value in params.items():
        if key in IGNORED_KEYS:
            continue
        if key in SHARED_KEYS and key not in fields:
            continue
        if key in fields:
            overrides[key] = value
            continue
        known_elsewhere = False
        for other in ALGORITHMS:
            if other == algorithm:
                continue
            try:
                known_elsewhere = key in _field_names(other)
            except PlanningError:
                continue  # an unavailable planner cannot vouch for the key
            if known_elsewhere:
                break
        if not known_elsewhere:
            raise PlanningError(f"unknown planner parameter {key!r}")
    for key, value in (own or {}).items():
        if key not in fields:
            known = ", ".join(sorted(fields)) or "none"
            raise PlanningError(f"unknown parameter {key!r} for planner {algorithm} (known: {known})")
        overrides[key] = value
    if ants is not None and "ants" in fields:
        overrides["ants"] = ants
    if iterations is not None and "iterations" in fields:
        overrides["iterations"] = iterations
    if params_cls is None:
        return None
    return _replace(algorithm, params_cls(), overrides)


def _replace(algorithm: str, base: Any, overrides: dict[str, Any]) -> Any:
    """``dataclasses.replace`` with type checks; a TOML table sets a nested params dataclass."""
    names = {f.name for f in dataclasses.fields(base)}
    for key, value in list(overrides.items()):
        if key not in names:
            raise PlanningError(f"unknown parameter {key!r} for planner {algorithm}")
        default = getattr(base, key)
        if dataclasses.is_dataclass(default) and isinstance(value, dict):
            overrides[key] = _replace(algorithm, default, dict(value))
        else:
            _check_type(algorithm, key, value, default)
    try:
        return dataclasses.replace(base, **overrides)
    except (TypeError, ValueError) as exc:
        raise PlanningError(f"bad parameters for planner {algorithm}: {exc}") from None


def plan(grid: GridMap, start: Cell, goal: Cell, algorithm: str, *, seed: int | None = None,
         iterations: int | None = None, ants: int | None = None, params: dict[str, Any] | None = None) -> PlanResult:
    """Run planner ``algorithm`` (one of :data:`ALGORITHMS`) from ``start`` to ``goal`` (cells).

    ``seed`` (or ``params["seed"]``) seeds the ant planners' ``numpy.random.Generator``; None draws
    fresh entropy. Raises :class:`PlanningError` subclasses for bad endpoints, an unreachable goal
    (A*) or bad parameters; a planner that merely fails (APF deadlock) returns ``success=False``.
    """
    params = dict(params or {})
    if seed is None:
        seed = params.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise PlanningError(f"planner seed must be a non-negative integer, got {seed!r}")
    import numpy as np

    built = build_params(algorithm, params, ants=ants, iterations=iterations)
    _, func = _load(algorithm)
    if algorithm == "astar":
        return func(grid, start, goal)
    if algorithm == "apf":
        return func(grid, start, goal, built)
    load_s, ready_compile_s = kernels_ready()
    with _compile_timer() as compiled:
        result = func(grid, start, goal, built, np.random.default_rng(seed))
    run_compile_s = compiled.duration if compiled is not None and compiled.done else 0.0
    if load_s <= 0.0 and ready_compile_s + run_compile_s <= 0.0:
        return result
    # The kernels' loading and compiling are not the algorithm's run time.
    return dataclasses.replace(result, runtime_s=max(0.0, result.runtime_s - run_compile_s),
                               compile_s=ready_compile_s + run_compile_s, load_s=load_s)


_KERNELS_READY = False


def kernels_ready() -> tuple[float, float]:
    """Get the compiled ant kernels ready once per process: ``(load_s, compile_s)``, seconds spent
    loading them from numba's on-disk cache and compiling them (a cold cache); ``(0, 0)`` once done
    or without numba. Called before an ant planner's clock starts, so its ``runtime_s`` is the
    algorithm's alone."""
    global _KERNELS_READY
    if _KERNELS_READY:
        return 0.0, 0.0
    import time

    from companion.planning import kernels

    _KERNELS_READY = True
    if not kernels.AVAILABLE:
        return 0.0, 0.0
    t0 = time.perf_counter()
    with _compile_timer() as compiled:
        kernels.warm_up()
    total = time.perf_counter() - t0
    compile_s = compiled.duration if compiled is not None and compiled.done else 0.0
    return max(0.0, total - compile_s), compile_s


def _compile_timer() -> contextlib.AbstractContextManager[Any]:
    """numba's own timer of its "numba:compile" events (nested compiles counted once); a null
    context without numba (the ant planners then run in Python)."""
    try:
        from numba.core import event
    except ImportError:
        return contextlib.nullcontext()
    return event.install_listener("numba:compile", event.TimingListener())  # type: ignore[no-untyped-call]
