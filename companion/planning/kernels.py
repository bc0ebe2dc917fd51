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
from collections import namedtuple

import numpy as np

from companion.planning.jit import AVAILABLE as AVAILABLE  # re-exported: kernels.AVAILABLE
from companion.planning.jit import njit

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
    # an unknown L_jg (inf: a descent that deadlocked, not yet walked by an ant) counts as the worst
    # known candidate; when no candidate is known they all rank alike
    cmax = 0.0
    for k in range(8):
        if cand_ok[k] and cand_cost[k] < math.inf and cand_cost[k] > cmax:
            cmax = cand_cost[k]
    n_ok = 0
    csum = 0.0
    cmin = math.inf
    for k in range(8):
        if cand_ok[k]:
            if cand_cost[k] == math.inf:
                cand_cost[k] = cmax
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


#: APF-AC's static inputs of one plan (see :func:`apf_ac_ants`): the colony graph's ``neighbour``
#: table, ``move_cost`` [8] (cells), the STEP 4 ``angle`` term [cells + 1, 8], the field's L_jg
#: ``l_field`` [cells + 1] (cells; inf = unknown), flat ``start``, ``goal`` and the ``done`` sentinel.
ApfAcMap = namedtuple("ApfAcMap", "neighbour move_cost angle l_field start goal done")
#: One iteration's eq. 1/9/10/12 constants: ``ranking`` 0 printed / 1 best, ``local`` STEP 6 ant by
#: ant, ``learn`` STEP 7 0 off / 1 min / 2 replace, ``version`` a number new to every iteration (it
#: invalidates the cached eq. 12 rows, whose beta changed).
ApfAcRule = namedtuple("ApfAcRule", "alpha beta ranking detour_scale local learn psi punish tau_min tau_max q "
                                    "version")
#: A pheromone store's arrays (:mod:`companion.planning.pheromone`): dense when ``slot`` is empty.
PheromoneArrays = namedtuple("PheromoneArrays", "table slot owner used background fill reward punish deposit")
#: What the ants write: ``moves``/``cells`` [ants, T], ``steps``/``arrived``/``lengths`` [ants], the
#: visit ``stamp`` [cells + 1] (scratch), STEP 7's matrix ``s_dist`` [cells + 1] (cells), and the cache
#: of eq. 12's ``eta^beta`` per edge ``eta_beta`` [cells + 1, 8] with the rule version it was computed
#: for, ``eta_version`` [cells + 1] (ranking "best" only).
AntBuffers = namedtuple("AntBuffers", "moves cells steps arrived lengths stamp s_dist eta_beta eta_version")


def ant_buffers(ants: int, steps: int, n1: int, done: int) -> AntBuffers:
    """Fresh :data:`AntBuffers` for ``ants`` walks of at most ``steps`` moves on ``n1`` = cells + 1."""
    return AntBuffers(np.full((ants, steps), STOP, dtype=np.int8), np.full((ants, steps), done, dtype=np.int64),
                      np.zeros(ants, dtype=np.int64), np.zeros(ants, dtype=np.bool_), np.zeros(ants),
                      np.zeros(n1, dtype=np.int64), np.full(n1, np.inf), np.zeros((n1, 8)),
                      np.full(n1, -1, dtype=np.int64))


def dense_pheromone(table: np.ndarray, reward: np.ndarray, punish: np.ndarray, deposit: np.ndarray) -> PheromoneArrays:
    """The arrays of a dense table ``table[cells + 1, 8]`` (accumulators of the same shape)."""
    no_slot = np.zeros(0, dtype=np.int64)
    return PheromoneArrays(table, no_slot, no_slot, no_slot, table[0], 0.0, reward, punish, deposit)


@njit(cache=True)
def _goal_distance(m, s_dist, learn, j):  # pragma: no cover - compiled
    """L_jg of cell j: the field's, or STEP 7's walked distance (``learn`` 2: where known, 1: if shorter)."""
    lj = m.l_field[j]
    sd = s_dist[j]
    if (learn == 2 and sd < math.inf) or (learn == 1 and sd < lj):
        lj = sd
    return lj


@njit(cache=True)
def _eta_row(m, buf, rule, cur):  # pragma: no cover - compiled
    """Eq. 12 ``(h a)^beta`` for the 8 legal moves of ``cur``, ranking "best": ``h = 1 / (1 + (c_j -
    min c) / detour_scale)`` against the best *legal* neighbour (visited or not, so the row does not
    depend on the ant and is cached until beta or a neighbour's L_jg changes); an unknown L_jg
    counts as the worst known legal neighbour, all alike when none is known."""
    row = buf.eta_beta[cur]
    cmin = math.inf
    cmax = 0.0
    for k in range(8):
        nb = m.neighbour[cur, k]
        if nb == m.done:
            row[k] = -1.0
            continue
        c = m.move_cost[k] + _goal_distance(m, buf.s_dist, rule.learn, nb)
        row[k] = c
        if c < math.inf:
            cmin = min(cmin, c)
            cmax = max(cmax, c)
    for k in range(8):
        c = row[k]
        if c < 0.0:
            row[k] = 0.0
            continue
        if c == math.inf:
            c = cmax
        h = 1.0 if cmin == math.inf else 1.0 / (1.0 + (c - cmin) / rule.detour_scale)
        row[k] = (h * m.angle[cur, k]) ** rule.beta
    buf.eta_version[cur] = rule.version


@njit(cache=True)
def apf_ac_ants(m, rule, ph, buf, uniforms, first_ant):  # pragma: no cover - compiled
    """APF-AC's ants ``first_ant ..`` of one iteration walk one after another (STEP 5), each followed by
    STEP 6/7. Returns the next ant to run: ``ants`` when all ran, less when a sparse store is full.
    ``m``: :data:`ApfAcMap`, ``rule``: :data:`ApfAcRule`, ``ph``: :data:`PheromoneArrays`, ``buf``:
    :data:`AntBuffers`; ``uniforms`` [T, ants] the pre-drawn draws.

    Pheromone: dense when ``ph.slot`` is empty (``table[cell, k]``), else sparse: cell c's edges are
    ``table[slot[c]]`` when ``slot[c] >= 0``, else the background (``background[j]`` for the edge into
    cell j, ``fill`` for illegal moves); a cell gets a row (``owner[row] = c``, ``used[0]`` rows in
    use) when an ant's update touches it. The accumulators (``reward``, ``punish``, ``deposit``) are
    indexed like ``table``. Before each ant a sparse store must have room for one walk; else this
    returns that ant's index and the caller grows the store and calls again.

    STEP 5: per step, candidates j are the legal, not yet visited neighbours (tabu list);
    ``c_j = l_ij + L_jg`` with L_jg from ``l_field[j]``, or STEP 7's ``s_dist[j]`` (an arrived ant's
    walked distance) where it is known (``learn`` 2) or shorter (``learn`` 1); weights from
    :func:`_rank_weights`.
    STEP 6 (``local``): right after the ant, its edges get ``+psi / L_k`` (arrived, eq. 9) or
    ``-punish / l_m`` (lost, eq. 10) in the pheromone (clipped to [tau_min, tau_max]) so the next ant
    sees it; otherwise the amounts are summed into ``reward``/``punish`` for eq. 11.
    STEP 7 (``learn`` > 0): an arrived ant writes, for each cell it passed, its remaining walked length
    to the goal into ``s_dist`` (kept when smaller), right after it arrived when ``local``, else
    after the iteration (done by the caller from the returned walks).
    ``deposit`` receives eq. 4's ``q / L_k`` of every arrived ant (added by the caller in eq. 11).
    """
    T, ants = uniforms.shape
    neighbour, move_cost, done = m.neighbour, m.move_cost, m.done
    table, slot = ph.table, ph.slot
    moves, cells, s_dist, stamp = buf.moves, buf.cells, buf.s_dist, buf.stamp
    learn = rule.learn
    sparse = slot.shape[0] > 0
    w = np.empty(8)
    cand_cost = np.empty(8)
    cand_angle = np.empty(8)
    cand_tau = np.empty(8)
    cand_ok = np.zeros(8, dtype=np.bool_)
    base = stamp.max() + 1
    for a in range(first_ant, ants):
        if sparse and ph.used[0] + min(T, slot.shape[0] - ph.used[0]) > table.shape[0]:
            return a
        mark = base + a
        stamp[m.start] = mark
        stamp[done] = mark
        cur = m.start
        n = 0
        length = 0.0
        for t in range(T):
            if cur == m.goal:
                break
            r = slot[cur] if sparse else cur
            if rule.ranking == 1:
                if buf.eta_version[cur] != rule.version:
                    _eta_row(m, buf, rule, cur)
                total = 0.0
                for k in range(8):
                    nb = neighbour[cur, k]
                    wk = 0.0
                    if stamp[nb] != mark:  # the done sentinel is always marked
                        tk = table[r, k] if r >= 0 else ph.background[nb]
                        wk = (tk if rule.alpha == 1.0 else tk**rule.alpha) * buf.eta_beta[cur, k]
                    w[k] = wk
                    total += wk
            else:
                for k in range(8):
                    nb = neighbour[cur, k]
                    ok = nb != done and stamp[nb] != mark
                    cand_ok[k] = ok
                    if ok:
                        cand_cost[k] = move_cost[k] + _goal_distance(m, s_dist, learn, nb)
                        cand_angle[k] = m.angle[cur, k]
                        cand_tau[k] = table[r, k] if r >= 0 else ph.background[nb]
                total = _rank_weights(cand_cost, cand_angle, cand_tau, cand_ok, rule.ranking, rule.detour_scale,
                                      rule.alpha, rule.beta, w)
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
        buf.steps[a] = n
        buf.lengths[a] = length
        got = cur == m.goal
        buf.arrived[a] = got
        if n == 0:
            continue
        amount = rule.psi / length if got else -rule.punish / length
        for t in range(n):
            c = cells[a, t]
            k = moves[a, t]
            r = _row(c, slot, ph.owner, ph.used, table, neighbour, ph.background, ph.fill, done) if sparse else c
            if got:
                ph.deposit[r, k] += rule.q / length
            if rule.local:
                v = table[r, k] + amount
                table[r, k] = min(max(v, rule.tau_min), rule.tau_max)
            elif got:
                ph.reward[r, k] += amount
            else:
                ph.punish[r, k] -= amount
        if got and learn > 0 and rule.local:
            rest = 0.0
            for t in range(n - 1, -1, -1):
                rest += move_cost[moves[a, t]]
                c = cells[a, t]
                if rest < s_dist[c]:
                    s_dist[c] = rest
                    for k in range(8):  # the cached eq. 12 rows that read L_cg are stale now
                        buf.eta_version[neighbour[c, k]] = -1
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
    for sparse in (False, True):
        table = np.ones((5, 8))
        acc = np.zeros((5, 8))
        ph = dense_pheromone(table, acc, acc, acc)
        if sparse:
            ph = PheromoneArrays(table, np.full(5, -1, dtype=np.int64), np.zeros(5, dtype=np.int64),
                                 np.zeros(1, dtype=np.int64), np.ones(5), 1.0, acc, acc, acc)
        apf_ac_ants(ApfAcMap(nb, np.ones(8), wt, np.zeros(5), 0, 1, 4),
                    ApfAcRule(1.0, 8.0, 1, 3.0, True, 2, 1.0, 1.0, 0.05, 20.0, 1.0, 1), ph, ant_buffers(2, 4, 5, 4), u, 0)
