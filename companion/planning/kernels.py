"""Compiled (numba) ant walks: the batch walk of :mod:`companion.planning.colony` and APF-AC's
ant-by-ant iteration.

Why compiled: an ant step is a handful of scalar operations on 8 candidates; numpy pays ~1 us of
call overhead per array operation, so the vectorised walk spends most of its time in overhead on
small maps, and the paper's ant-by-ant pheromone update (APF-AC STEP 6) cannot be vectorised over
ants at all. The kernels loop over ants and steps in machine code and keep one visit-stamp array
``[cells + 1]`` instead of an ``ants x cells`` tabu map (so Berlin_1_256 needs kilobytes, not
hundreds of MB).

Reference: :func:`batch_walk` draws from the same pre-drawn uniforms ``u[t, ant]`` as the numpy
walk (:func:`companion.planning.colony.walk_ants_numpy`) and gives identical moves (tests compare
them). Without numba, :data:`AVAILABLE` is False and every kernel runs as plain Python (same
results, slow): the planners then use the numpy walk where there is one.
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is a dependency, but a broken or missing install must not stop A* and APF
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

STOP = 8
#: keeps u * total strictly below total despite rounding (same factor in the numpy walk)
SHRINK = 1.0 - 1e-12


@njit(cache=True)
def _sample(w, r):  # pragma: no cover - compiled
    """Inverse-CDF pick: the count of cumulative sums of ``w`` that are <= r, as the numpy walk does."""
    k = 0
    cum = 0.0
    for j in range(8):
        cum += w[j]
        if cum <= r:
            k += 1
    return k


@njit(cache=True)
def batch_walk(neighbour, weights, start, goal, done, uniforms, greedy, q0, turn, use_turn,
               moves, cells, stamp):  # pragma: no cover - compiled
    """Walk ``uniforms.shape[1]`` ants on one static weight table (ACO, IACO, APF-AC geodesic).

    Fills ``moves[ant, t]`` (int8, STOP after the ant stopped) and ``cells[ant, t]`` (the cell the
    move starts from, ``done`` after); returns (steps, arrived, lengths) per ant, the lengths as
    ``straight + sqrt 2 * diagonal`` like :func:`companion.planning.colony.walks_from_moves`. ``stamp``
    (int64 ``[cells + 1]``) is scratch: ``stamp[c] == ant + base`` marks c visited by ``ant``.
    Per step: ``w_k = weights[cur, k] * free_k (* turn[prev, k])``, inverse-CDF sample with
    ``u[t, ant] * sum(w)``; with ``greedy[t, ant] < q0`` the argmax instead (ACS rule).
    """
    T, ants = uniforms.shape
    steps = np.zeros(ants, dtype=np.int64)
    arrived = np.zeros(ants, dtype=np.bool_)
    lengths = np.zeros(ants)
    w = np.empty(8)
    base = stamp.max() + 1
    for a in range(ants):
        mark = base + a
        stamp[start] = mark
        stamp[done] = mark
        cur = start
        prev = STOP
        n = 0
        n_diag = 0
        for t in range(T):
            if cur == goal:
                break
            total = 0.0
            best_k = 0
            best_w = -1.0
            for k in range(8):
                nb = neighbour[cur, k]
                wk = weights[cur, k]
                if stamp[nb] == mark:
                    wk = wk * 0.0
                if use_turn:
                    wk = wk * turn[prev, k]
                w[k] = wk
                total += wk
                if wk > best_w:
                    best_w = wk
                    best_k = k
            if total <= 0.0:
                break
            k = _sample(w, uniforms[t, a] * SHRINK * total)
            if k >= STOP:
                break
            if q0 > 0.0 and greedy[t, a] < q0:
                k = best_k
            moves[a, t] = k
            cells[a, t] = cur
            n_diag += k % 2
            cur = neighbour[cur, k]
            stamp[cur] = mark
            prev = k
            n += 1
        steps[a] = n
        arrived[a] = cur == goal
        lengths[a] = (n - n_diag) + math.sqrt(2.0) * n_diag
    return steps, arrived, lengths


@njit(cache=True)
def edge_sum(cells, moves, steps, per_ant, out):  # pragma: no cover - compiled
    """``out[cell, k] += per_ant[a]`` over every edge ant ``a`` walked, in ant-then-step order (the
    order of the numpy ``bincount`` in :func:`companion.planning.colony.edge_amounts`)."""
    for a in range(cells.shape[0]):
        amount = per_ant[a]
        if amount == 0.0:
            continue
        for t in range(steps[a]):
            out[cells[a, t], moves[a, t]] += amount
    return out


@njit(cache=True)
def _rank_weights(cand_cost, cand_angle, cand_tau, cand_ok, ranking, detour_scale, alpha, beta, w):
    """Eq. 1's numerator for the 8 candidates of one step, APF-AC's eq. 12 heuristic.

    ``cand_cost`` = l_ij + L_jg; ranking 0 = eq. 12 as printed, ``1 - c_j / sum_s c_s`` over the
    allowed s; 1 = measured against the best allowed candidate, ``1 / (1 + (c_j - min c) / scale)``.
    With one allowed candidate the printed form is 0/0-like (1 - 1); it gets 1 (probability 1).
    """
    n_ok = 0
    csum = 0.0
    cmin = math.inf
    for k in range(8):
        if cand_ok[k]:
            n_ok += 1
            csum += cand_cost[k]
            if cand_cost[k] < cmin:
                cmin = cand_cost[k]
    total = 0.0
    for k in range(8):
        if not cand_ok[k]:
            w[k] = 0.0
            continue
        if n_ok == 1:
            h = 1.0
        elif ranking == 0:
            h = 1.0 - cand_cost[k] / csum if csum > 0.0 else 1.0
        else:
            h = 1.0 / (1.0 + (cand_cost[k] - cmin) / detour_scale)
        eta = h * cand_angle[k]
        t = cand_tau[k] if alpha == 1.0 else cand_tau[k] ** alpha
        wk = t * eta**beta
        w[k] = wk
        total += wk
    return total


@njit(cache=True)
def apf_ac_iteration(neighbour, move_cost, tau, angle, l_field, s_dist, start, goal, done,
                     uniforms, alpha, beta, ranking, detour_scale, local, learn,
                     psi, punish, tau_min, tau_max,
                     moves, stamp, reward_acc, punish_acc, q, deposit):  # pragma: no cover - compiled
    """One APF-AC iteration on a dense pheromone table ``tau[cells + 1, 8]`` (see :func:`apf_ac_ants`).
    Returns (steps, arrived, lengths, cells); ``moves`` [ants, T] is filled."""
    T, ants = uniforms.shape
    steps = np.zeros(ants, dtype=np.int64)
    arrived = np.zeros(ants, dtype=np.bool_)
    lengths = np.zeros(ants)
    cells = np.full((ants, T), done, dtype=np.int64)
    no_slot = np.zeros(0, dtype=np.int64)
    apf_ac_ants(neighbour, move_cost, tau, no_slot, no_slot, no_slot, tau[0], 0.0, angle, l_field, s_dist, start,
                goal, done, uniforms, alpha, beta, ranking, detour_scale, local, learn, psi, punish, tau_min, tau_max,
                moves, stamp, reward_acc, punish_acc, q, deposit, 0, steps, arrived, lengths, cells)
    return steps, arrived, lengths, cells


@njit(cache=True)
def _row(c, slot, owner, used, table, neighbour, background, fill, done):  # pragma: no cover - compiled
    """Row of cell ``c`` in a sparse store (a new row with the background values if it had none)."""
    r = slot[c]
    if r < 0:
        r = used[0]
        used[0] = r + 1
        slot[c] = r
        owner[r] = c
        for k in range(8):
            nb = neighbour[c, k]
            table[r, k] = background[nb] if nb != done else fill
    return r


@njit(cache=True)
def apf_ac_ants(neighbour, move_cost, table, slot, owner, used, background, fill, angle, l_field, s_dist, start,
                goal, done, uniforms, alpha, beta, ranking, detour_scale, local, learn, psi, punish, tau_min,
                tau_max, moves, stamp, reward_acc, punish_acc, q, deposit, first_ant, steps, arrived, lengths,
                cells):  # pragma: no cover - compiled
    """APF-AC's ants ``first_ant ..`` of one iteration walk one after another (STEP 5), each followed by
    STEP 6/7. Returns the next ant to run: ``ants`` when all ran, less when a sparse store is full.

    Pheromone: dense when ``slot`` is empty (``table[cell, k]``), else sparse: cell c's edges are
    ``table[slot[c]]`` when ``slot[c] >= 0``, else the background (``background[j]`` for the edge into
    cell j, ``fill`` for illegal moves); a cell gets a row (``owner[row] = c``, ``used[0]`` rows in
    use) when an ant's update touches it. The accumulators (``reward_acc``, ``punish_acc``,
    ``deposit``) are indexed like ``table``. Before each ant a sparse store must have room for one
    walk; else this returns that ant's index and the caller grows the store and calls again.

    STEP 5: per step, candidates j are the legal, not yet visited neighbours (tabu list);
    ``c_j = l_ij + L_jg`` with ``L_jg = S[j]`` where an ant has recorded an actual distance
    (STEP 7), else the potential-field distance ``l_field[j]``; weights from :func:`_rank_weights`.
    STEP 6 (``local``): right after the ant, its edges get ``+psi / L_k`` (arrived, eq. 9) or
    ``-punish / l_m`` (lost, eq. 10) in the pheromone (clipped to [tau_min, tau_max]) so the next ant
    sees it; otherwise the amounts are summed into ``reward_acc``/``punish_acc`` for eq. 11.
    STEP 7 (``learn``): an arrived ant writes, for each cell it passed, its remaining walked length
    to the goal into ``s_dist`` (kept when smaller), right after it arrived when ``local``, else
    after the iteration (done by the caller from the returned walks).
    ``deposit`` receives eq. 4's ``q / L_k`` of every arrived ant (added by the caller in eq. 11).
    Fills ``steps``, ``arrived``, ``lengths`` per ant, ``moves`` and ``cells`` [ants, T].
    """
    T, ants = uniforms.shape
    sparse = slot.shape[0] > 0
    w = np.empty(8)
    cand_cost = np.empty(8)
    cand_angle = np.empty(8)
    cand_tau = np.empty(8)
    cand_ok = np.zeros(8, dtype=np.bool_)
    base = stamp.max() + 1
    for a in range(first_ant, ants):
        if sparse and used[0] + min(T, slot.shape[0] - used[0]) > table.shape[0]:
            return a
        mark = base + a
        stamp[start] = mark
        stamp[done] = mark
        cur = start
        n = 0
        length = 0.0
        for t in range(T):
            if cur == goal:
                break
            r = slot[cur] if sparse else cur
            for k in range(8):
                nb = neighbour[cur, k]
                ok = nb != done and stamp[nb] != mark
                cand_ok[k] = ok
                if ok:
                    lj = s_dist[nb] if learn and s_dist[nb] < l_field[nb] else l_field[nb]
                    cand_cost[k] = move_cost[k] + lj
                    cand_angle[k] = angle[cur, k]
                    cand_tau[k] = table[r, k] if r >= 0 else background[nb]
            total = _rank_weights(cand_cost, cand_angle, cand_tau, cand_ok, ranking, detour_scale, alpha, beta, w)
            if total <= 0.0:
                break
            k = _sample(w, uniforms[t, a] * SHRINK * total)
            if k >= STOP:
                break
            moves[a, t] = k
            cells[a, t] = cur
            length += move_cost[k]
            cur = neighbour[cur, k]
            stamp[cur] = mark
            n += 1
        steps[a] = n
        lengths[a] = length
        got = cur == goal
        arrived[a] = got
        if n == 0:
            continue
        amount = psi / length if got else -punish / length
        for t in range(n):
            c = cells[a, t]
            k = moves[a, t]
            r = _row(c, slot, owner, used, table, neighbour, background, fill, done) if sparse else c
            if got:
                deposit[r, k] += q / length
            if local:
                v = table[r, k] + amount
                table[r, k] = min(max(v, tau_min), tau_max)
            elif got:
                reward_acc[r, k] += amount
            else:
                punish_acc[r, k] -= amount
        if got and learn and local:
            rest = 0.0
            for t in range(n - 1, -1, -1):
                rest += move_cost[moves[a, t]]
                c = cells[a, t]
                if rest < s_dist[c]:
                    s_dist[c] = rest
    return ants


def warm_up() -> None:
    """Compile (or load from the on-disk cache) every kernel on a 2x2 problem, with the argument
    types the planners pass (numba compiles, and caches, one specialisation per set of types)."""
    nb = np.array([[1, 4, 4, 4, 4, 4, 4, 4, 4], [4, 4, 4, 4, 4, 4, 0, 4, 4],
                   [4] * 9, [4] * 9, [4] * 9], dtype=np.int64)
    nb.setflags(write=False)  # as the colony graph's table (colony.py): a writable one compiles apart
    wt = np.ones((5, 8))
    u = np.full((4, 2), 0.5)
    batch_walk(nb, wt, 0, 1, 4, u, u, 0.0, np.ones((9, 8)), False,
               np.full((2, 4), STOP, dtype=np.int8), np.full((2, 4), 4, dtype=np.int64), np.zeros(5, dtype=np.int64))
    for used in (4, 2):  # whole walk tables, and the first columns (ACO's deposit: non-contiguous views)
        edge_sum(np.zeros((2, 4), dtype=np.int64)[:, :used], np.zeros((2, 4), dtype=np.int8)[:, :used],
                 np.zeros(2, dtype=np.int64), np.ones(2), np.zeros((5, 8)))
    apf_ac_iteration(nb, np.ones(8), wt.copy(), wt, np.zeros(5), np.full(5, np.inf), 0, 1, 4, u,
                     1.0, 8.0, 1, 3.0, True, True, 1.0, 1.0, 0.05, 20.0,
                     np.full((2, 4), STOP, dtype=np.int8), np.zeros(5, dtype=np.int64),
                     np.zeros((5, 8)), np.zeros((5, 8)), 1.0, np.zeros((5, 8)))
    slot = np.full(5, -1, dtype=np.int64)
    apf_ac_ants(nb, np.ones(8), np.zeros((5, 8)), slot, np.zeros(5, dtype=np.int64), np.zeros(1, dtype=np.int64),
                np.ones(5), 1.0, wt, np.zeros(5), np.full(5, np.inf), 0, 1, 4, u, 1.0, 8.0, 1, 3.0, True, True, 1.0,
                1.0, 0.05, 20.0, np.full((2, 4), STOP, dtype=np.int8), np.zeros(5, dtype=np.int64),
                np.zeros((5, 8)), np.zeros((5, 8)), 1.0, np.zeros((5, 8)), np.int64(0), np.zeros(2, dtype=np.int64),
                np.zeros(2, dtype=np.bool_), np.zeros(2), np.full((2, 4), 4, dtype=np.int64))
