"""The shared ant-walk engine of the ant colony planners (ACO, IACO, APF-AC geodesic; APF-AC's
ant-by-ant walk is in :mod:`companion.planning.kernels`).

Two implementations make identical moves from the same up-front uniforms ``u[t, ant]``: the
compiled kernel :func:`companion.planning.kernels.batch_walk` (used when numba is installed) and
the numpy reference :func:`walk_ants_numpy`, in which all ants of one iteration step together: the state is a few numpy arrays over ants (current cell,
previous move) plus one flat tabu map ``free[ants * (cells + 1)]`` (1.0 = not yet visited, 0.0 =
visited; a float so masking is one multiply). Each step gathers the 8 move weights of every ant's
cell ``[ants, 8]``, multiplies by ``free`` at the 8 targets, and samples one move per ant with a
single uniform per ant against the cumulative sums (inverse-CDF sampling). The numpy walk costs
``O(steps)`` numpy calls on ``[ants, 8]`` arrays, independent of the map size; memory is
``ants x cells`` for the tabu map plus ``ants x steps`` for the move history.

Pheromone lives **per directed edge** ``tau[cell, k]`` (cell = ``row * cols + col``, k = index into
:data:`~companion.planning.grid.MOVES`): the classic ``tau_ij`` of eq. 1, and it lets the heuristic
depend on the move (APF-AC's angle to the force, IACO's turning angle) without a second table.
The planners fold pheromone and heuristic into one weight table per iteration,
``weights[cell, k] = tau^alpha * eta^beta`` (0 for illegal moves), so the inner loop is the same
for all of them.

Sentinels: cell index ``cells`` ("done") is absorbing, has zero weights and is always visited;
illegal moves point to it. Move index 8 means "no move": an ant whose 8 weights are all zero
after the tabu mask (a dead end) samples k = 8 and goes to "done"; an ant on the goal does the
same (the goal row has zero weights). An ant that did not stand on the goal when it stopped, or
that used up ``max_steps``, is **lost**.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from companion.errors import NoPathError, PlanningError
from companion.planning.grid import MOVES, Cell, GridMap
from companion.planning.result import PlanResult

#: Move index meaning "stopped" (dead end, arrived, or already done).
STOP = 8
#: keeps u * total strictly below total despite rounding (the kernels use the same factor)
SHRINK = 1.0 - 1e-12


@dataclass(frozen=True, eq=False)
class ColonyGraph:
    """Flat move graph of one planning problem.

    Attributes:
        rows, cols: map shape; cells are flattened as ``row * cols + col``.
        done: the absorbing sentinel cell index (``rows * cols``).
        neighbour: int64 ``[cells + 1, 9]``: target cell of move k, ``done`` when illegal; column 8
            (:data:`STOP`) is always ``done``.
        legal: bool ``[cells + 1, 8]``: move k from the cell is legal (and allowed).
        target_rc: int64 ``[cells + 1, 8, 2]``: (row, col) of move k's target, clipped to the map
            (only meaningful where ``legal``).
        start, goal: flat cell indices.
    """

    rows: int
    cols: int
    done: int
    neighbour: np.ndarray
    legal: np.ndarray
    target_rc: np.ndarray
    start: int
    goal: int

    @property
    def cells(self) -> int:
        return self.rows * self.cols

    def flat(self, cell: Cell) -> int:
        return int(cell[0]) * self.cols + int(cell[1])

    def cell(self, index: int) -> Cell:
        r, c = divmod(int(index), self.cols)
        return (r, c)

    def per_move(self, values: np.ndarray, fill: float = 0.0) -> np.ndarray:
        """Look up a per-cell ``[rows, cols]`` array at every move's target: ``[cells + 1, 8]``."""
        out: np.ndarray = values[self.target_rc[..., 0], self.target_rc[..., 1]].astype(float)
        out[~self.legal] = fill
        return out


def build_graph(grid: GridMap, start: Cell, goal: Cell, enterable: np.ndarray | None = None) -> ColonyGraph:
    """Flatten ``grid``'s legal moves (no corner cutting) for the ant walk.

    ``enterable`` (bool ``[rows, cols]``), when given, removes moves into cells marked False
    (APF-AC prunes cells from which the goal is unreachable). Raises
    :class:`InvalidEndpointError` for bad endpoints.
    """
    start = (int(start[0]), int(start[1]))
    goal = (int(goal[0]), int(goal[1]))
    grid.check_endpoint(start, "start")
    grid.check_endpoint(goal, "goal")
    rows, cols = grid.shape
    n = rows * cols
    mask = grid.move_mask().reshape(n, 8).copy()
    rr, cc = np.divmod(np.arange(n), cols)
    tr = np.clip(rr[:, None] + MOVES[None, :, 0], 0, rows - 1)
    tc = np.clip(cc[:, None] + MOVES[None, :, 1], 0, cols - 1)
    if enterable is not None:
        mask &= np.asarray(enterable, dtype=bool)[tr, tc]
    target = tr * cols + tc
    neighbour = np.full((n + 1, 9), n, dtype=np.int64)
    neighbour[:n, :8] = np.where(mask, target, n)
    legal = np.zeros((n + 1, 8), dtype=bool)
    legal[:n] = mask
    target_rc = np.zeros((n + 1, 8, 2), dtype=np.int64)
    target_rc[:n, :, 0] = tr
    target_rc[:n, :, 1] = tc
    for a in (neighbour, legal, target_rc):
        a.setflags(write=False)
    return ColonyGraph(rows=rows, cols=cols, done=n, neighbour=neighbour, legal=legal,
                       target_rc=target_rc, start=start[0] * cols + start[1], goal=goal[0] * cols + goal[1])


@dataclass(frozen=True, eq=False)
class Walks:
    """The walks of one iteration's ants.

    Attributes:
        moves: int8 ``[ants, T]``: move index per step, :data:`STOP` once stopped.
        cells: int64 ``[ants, T]``: flat cell each move starts from (``done`` once stopped).
        steps: int ``[ants]``: moves made.
        arrived: bool ``[ants]``: the ant reached the goal.
        lengths: float ``[ants]``: walked length in cells (for lost ants too, eq. 10 uses it).
    """

    moves: np.ndarray
    cells: np.ndarray
    steps: np.ndarray
    arrived: np.ndarray
    lengths: np.ndarray

    @property
    def lost(self) -> np.ndarray:
        return ~self.arrived

    def path(self, graph: ColonyGraph, ant: int) -> tuple[Cell, ...]:
        """Cells ``(row, col)`` visited by ``ant`` from the start (to the goal if it arrived)."""
        n = int(self.steps[ant])
        flat = np.append(self.cells[ant, :n], graph.neighbour[self.cells[ant, n - 1], self.moves[ant, n - 1]]) \
            if n > 0 else np.array([graph.start])
        r, c = np.divmod(flat, graph.cols)
        return tuple((int(a), int(b)) for a, b in zip(r, c))


#: Upper bound on the arrays one iteration's walk allocates (tabu map + move history).
MAX_WALK_BYTES = 4 << 30


def check_walk_memory(ants: int, cells: int, max_steps: int, compiled: bool = False) -> None:
    """Raise :class:`PlanningError` when ``ants`` walks would need more than :data:`MAX_WALK_BYTES`
    (numpy walk: 8 bytes per ant and cell for the tabu map; both: ~33 per ant and step for the
    uniforms and the history): a typo such as ``--ants 1000000000`` must be refused at once, not
    exhaust the vehicle computer's memory."""
    need = ants * ((0 if compiled else 8 * cells) + 33 * max_steps)
    if need > MAX_WALK_BYTES:
        raise PlanningError(f"{ants} ants on {cells - 1} cells would need {need / 2**30:.1f} GiB per iteration "
                            f"(limit {MAX_WALK_BYTES / 2**30:g} GiB); use fewer ants")


#: Walk implementation: "auto" = the compiled kernel when numba is installed, else numpy.
ENGINE = "auto"


@contextlib.contextmanager
def use_engine(engine: str) -> Iterator[None]:
    """Run the ant planners with walk engine ``"numpy"`` (the reference) or ``"numba"`` inside."""
    global ENGINE
    if engine not in ("auto", "numpy", "numba"):
        raise PlanningError(f"walk engine must be auto, numpy or numba, got {engine!r}")
    old, ENGINE = ENGINE, engine
    try:
        yield
    finally:
        ENGINE = old


def compiled() -> bool:
    """True when the ant walks run in the compiled kernel."""
    from companion.planning import kernels

    if ENGINE == "numba" and not kernels.AVAILABLE:
        raise PlanningError("walk engine numba requested but numba is not installed")
    return ENGINE != "numpy" and kernels.AVAILABLE


def walk_ants(
    graph: ColonyGraph,
    weights: np.ndarray,
    ants: int,
    rng: np.random.Generator,
    max_steps: int,
    *,
    turn: np.ndarray | None = None,
    q0: float = 0.0,
) -> Walks:
    """Let ``ants`` ants walk from the start at once, each sampling moves by ``weights``.

    Args:
        weights: float ``[cells + 1, 8]``, >= 0, zero on illegal moves, on the goal row and on the
            ``done`` row (eq. 1's numerator ``tau^alpha * eta^beta``).
        max_steps: bound on moves per ant; an ant still walking then counts as lost.
        turn: optional ``[9, 8]`` factor by previous move (row 8 = no previous move yet) times
            candidate move (IACO's turning-angle term).
        q0: ACS pseudo-random proportional rule: with probability ``q0`` an ant takes its
            highest-weight move instead of sampling (0 = plain eq. 1 sampling).

    The uniforms ``u[t, ant]`` (and the ACS draws) are drawn up front, so the compiled kernel and
    the numpy walk (:func:`walk_ants_numpy`) make identical moves for the same generator.
    """
    n1 = graph.done + 1
    check_walk_memory(ants, n1, max_steps, compiled())
    uniforms = rng.random((max_steps, ants))
    greedy = rng.random((max_steps, ants)) if q0 > 0.0 else np.ones((1, 1))
    if compiled():
        from companion.planning import kernels

        moves = np.full((ants, max_steps), STOP, dtype=np.int8)
        cells = np.full((ants, max_steps), graph.done, dtype=np.int64)
        stamp = np.zeros(n1, dtype=np.int64)
        use_turn = turn is not None
        steps, arrived, lengths = kernels.batch_walk(
            graph.neighbour, np.ascontiguousarray(weights), graph.start, graph.goal, graph.done, uniforms, greedy,
            float(q0), turn if use_turn else _NO_TURN, use_turn, moves, cells, stamp)
        used = int(steps.max(initial=0))
        return Walks(moves=moves[:, :used], cells=cells[:, :used], steps=steps, arrived=arrived, lengths=lengths)
    return walks_from_moves(graph, walk_ants_numpy(graph, weights, uniforms, greedy, turn=turn, q0=q0))


_NO_TURN = np.ones((9, 8))


def walk_ants_numpy(graph: ColonyGraph, weights: np.ndarray, uniforms: np.ndarray, greedy: np.ndarray, *,
                    turn: np.ndarray | None = None, q0: float = 0.0) -> np.ndarray:
    """The vectorised numpy walk (the reference): int8 moves ``[ants, steps used]``."""
    max_steps, ants = uniforms.shape
    n1 = graph.done + 1
    ar = np.arange(ants)
    offs = ar * n1
    offs8 = offs[:, None]
    ar9 = ar * 9
    # 1.0 = not yet visited; multiplying by it is cheaper than a boolean-mask assignment
    free = np.ones(ants * n1)
    free[offs + graph.done] = 0.0
    free[offs + graph.start] = 0.0
    cur = np.full(ants, graph.start, dtype=np.int64)
    prev = np.full(ants, STOP, dtype=np.int64)
    history: list[np.ndarray] = []
    neighbour = graph.neighbour
    for t in range(max_steps):
        nb = neighbour[cur]
        w = weights[cur]
        w *= free[nb[:, :8] + offs8]
        if turn is not None:
            w *= turn[prev]
        cum = w.cumsum(axis=1)
        r = uniforms[t] * SHRINK * cum[:, 7]  # SHRINK keeps u * total strictly below total
        k = (cum <= r[:, None]).sum(axis=1)
        if q0 > 0.0:
            pick = (greedy[t] < q0) & (k < STOP)
            k = np.where(pick, np.argmax(w, axis=1), k)
        if k.min() == STOP:
            break
        history.append(k)
        cur = nb.ravel()[ar9 + k]
        free[offs + cur] = 0.0
        prev = k
    return np.stack(history, axis=1).astype(np.int8) if history else np.zeros((ants, 0), dtype=np.int8)


def walks_from_moves(graph: ColonyGraph, moves: np.ndarray) -> Walks:
    """Rebuild cells, steps, arrival and lengths from the move history ``[ants, T]``."""
    ants, used = moves.shape
    delta = np.append(MOVES[:, 0] * graph.cols + MOVES[:, 1], 0)
    after = graph.start + np.cumsum(delta[moves], axis=1)
    cells = np.empty_like(after)
    if used:
        cells[:, 0] = graph.start
        cells[:, 1:] = after[:, :-1]
    stopped = moves == STOP
    cells[stopped] = graph.done
    steps = (~stopped).sum(axis=1)
    last = after[np.arange(ants), np.maximum(steps - 1, 0)] if used else np.full(ants, graph.start)
    arrived = np.where(steps > 0, last, graph.start) == graph.goal
    # straight + sqrt 2 * diagonal: the same path always gets the same float, whatever its order
    diagonal = (moves % 2 == 1) & ~stopped
    n_diag = diagonal.sum(axis=1)
    lengths = (steps - n_diag) + math.sqrt(2.0) * n_diag
    return Walks(moves=moves, cells=cells, steps=steps, arrived=arrived, lengths=lengths)


def edge_amounts(graph: ColonyGraph, walks: Walks, per_ant: np.ndarray) -> np.ndarray:
    """Sum ``per_ant[a]`` over every edge ant ``a`` walked: float ``[cells + 1, 8]`` (eq. 4)."""
    if compiled():
        from companion.planning import kernels

        out = np.zeros((graph.done + 1, 8))
        summed: np.ndarray = kernels.edge_sum(walks.cells, walks.moves, walks.steps, np.asarray(per_ant, dtype=float),
                                              out)
        return summed
    moving = walks.moves != STOP
    amount = np.broadcast_to(np.asarray(per_ant, dtype=float)[:, None], walks.moves.shape)
    sel = moving & (amount != 0.0)
    idx = walks.cells[sel] * 8 + walks.moves[sel].astype(np.int64)
    counts = np.bincount(idx, weights=amount[sel], minlength=(graph.done + 1) * 8)
    return counts.reshape(graph.done + 1, 8)


def weight_table(graph: ColonyGraph, tau: np.ndarray, eta_beta: np.ndarray, alpha: float) -> np.ndarray:
    """Eq. 1's numerator ``tau^alpha * eta^beta`` (``eta_beta`` already raised to beta) with zero on
    illegal moves and on the goal and ``done`` rows."""
    w: np.ndarray = (tau if alpha == 1.0 else tau**alpha) * eta_beta
    w[~graph.legal] = 0.0
    w[graph.goal] = 0.0
    w[graph.done] = 0.0
    return w


def inverse_goal_distance(graph: ColonyGraph, shape: tuple[int, int], goal: Cell) -> np.ndarray:
    """The classic heuristic eta = 1 / d(next, goal) (paper eq. 2, Euclidean, cells) per move.

    The distance is floored at 0.1 cell so the move onto the goal gets a finite, largest weight.
    """
    rr, cc = np.indices(shape, dtype=float)
    return graph.per_move(1.0 / np.maximum(np.hypot(rr - goal[0], cc - goal[1]), 0.1))


def default_max_steps(grid: GridMap) -> int:
    """Step bound per ant when the parameters leave it open: 4 x (rows + cols) moves."""
    return 4 * (grid.rows + grid.cols)


def check_common(ants: int, iterations: int, alpha: float, beta: float, rho: float,
                 max_steps: int | None, what: str) -> None:
    """Shared parameter checks of the ant planners (raise :class:`PlanningError`)."""
    for name, v in (("ants", ants), ("iterations", iterations)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise PlanningError(f"{what} {name} must be a positive integer, got {v!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1):
        raise PlanningError(f"{what} max_steps must be a positive integer, got {max_steps!r}")
    for name, number in (("alpha", alpha), ("beta", beta)):
        if not _number(number) or number < 0:
            raise PlanningError(f"{what} {name} must be a non-negative number, got {number!r}")
    if not (_number(rho) and 0 < rho < 1):
        raise PlanningError(f"{what} rho must be in (0, 1), got {rho!r}")


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_numbers(params: object, what: str, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = ()) -> None:
    """Raise :class:`PlanningError` naming the first field of ``params`` in ``positive`` that is not a
    finite number > 0, or in ``non_negative`` that is not a finite number >= 0 (``what``: the planner)."""
    for name in positive:
        v = getattr(params, name)
        if not _number(v) or v <= 0:
            raise PlanningError(f"{what} {name} must be a positive number, got {v!r}")
    for name in non_negative:
        v = getattr(params, name)
        if not _number(v) or v < 0:
            raise PlanningError(f"{what} {name} must be a non-negative number, got {v!r}")


def require_reachable(grid: GridMap, start: Cell, goal: Cell) -> None:
    """Raise :class:`NoPathError` when the start cannot reach the goal (input validation only).

    A breadth-first reachability test over the legal moves; it computes no distances, so the
    planners that call it (ACO, IACO, APF-AC) learn nothing from it.
    """
    from scipy.sparse.csgraph import breadth_first_order

    from companion.planning.astar import move_graph

    cols = grid.cols
    reached = breadth_first_order(move_graph(grid), int(goal[0]) * cols + int(goal[1]), directed=True,
                                  return_predecessors=False)
    if int(start[0]) * cols + int(start[1]) not in set(reached.tolist()):
        raise NoPathError(f"goal {goal[0]},{goal[1]} is not reachable from start {start[0]},{start[1]}")


def step_limit(grid: GridMap, max_steps: int | None) -> int:
    """Moves per ant before it counts as lost: ``max_steps`` or :func:`default_max_steps` (all ant planners)."""
    return max_steps or default_max_steps(grid)


class ColonyRecord:
    """Accumulates the run's figures iteration by iteration and builds the :class:`PlanResult`."""

    def __init__(self, graph: ColonyGraph, algorithm: str, max_steps: int = 0) -> None:
        self.graph = graph
        self.max_steps = max_steps
        self.algorithm = algorithm
        self.best_length = math.inf
        self.best_path: tuple[Cell, ...] = ()
        self.best_moves: tuple[np.ndarray, np.ndarray] | None = None
        self.lost = 0
        self.ant_steps = 0
        self.convergence: int | None = None
        self.best_so_far: list[float] = []
        self.iteration_best: list[float] = []

    def add(self, iteration: int, walks: Walks) -> None:
        """Record iteration ``iteration`` (1-based)."""
        self.lost += int(walks.lost.sum())
        self.ant_steps += int(walks.steps.sum())
        if walks.arrived.any():
            lengths = np.where(walks.arrived, walks.lengths, math.inf)
            ant = int(np.argmin(lengths))
            it_best = float(lengths[ant])
            # A new best must beat the old one by more than rounding noise of the summed steps.
            if it_best < self.best_length - 1e-9:
                self.best_length = it_best
                self.best_path = walks.path(self.graph, ant)
                n = int(walks.steps[ant])
                self.best_moves = (walks.cells[ant, :n].copy(), walks.moves[ant, :n].astype(np.int64))
                self.convergence = iteration
        else:
            it_best = math.inf
        self.iteration_best.append(it_best)
        self.best_so_far.append(self.best_length)

    def best_edges(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(cells, moves) of the best-so-far path's edges, or None before any ant arrived."""
        return self.best_moves

    def result(self, runtime_s: float) -> PlanResult:
        ok = math.isfinite(self.best_length)
        return PlanResult(
            algorithm=self.algorithm,
            path=self.best_path,
            length=self.best_length,
            runtime_s=runtime_s,
            success=ok,
            lost_ants=self.lost,
            ant_steps=self.ant_steps,
            step_limit=self.max_steps,
            convergence_iteration=self.convergence,
            best_length_per_iteration=tuple(self.best_so_far),
            iteration_best_length=tuple(self.iteration_best),
            message="" if ok else f"no ant reached the goal in {len(self.best_so_far)} iterations",
        )


def add_on_edges(table: np.ndarray, edges: tuple[np.ndarray, np.ndarray], amount: float) -> None:
    """Add ``amount`` to ``table[cell, k]`` along one path's edges (in place; edges are distinct)."""
    cells, moves = edges
    table[cells, moves] += amount
