"""The global policy's orienteering search: a budget-feasible visiting order of frontier
candidates maximising sum_n F(t_arrival(n)) reward(n), F(t) = exp(-t / tau) (front-loading).

Greedy insertion from the empty tour and from the best single visits, each followed by local
improvement (2-opt segment reversal, drop, relocation, swap for an unvisited candidate,
insertion) until no move beats the tour by ``MIN_GAIN``. Every round scans its moves in a fixed
order and takes each that beats the best so far, so the result is that of the plain
visit-by-visit search. A start whose greedy tour repeats an earlier start's skips its
improvement: it would end where that one did (about two starts in three do in the garage
missions). The single visits and every start run in one compiled call (numba). Why compiled: a
replan runs about 70 rounds of 100-200 moves each, and scoring them with numpy cost ~40 us of
call overhead per round. Arrival times and values accumulate left to right along the tour.
"""

from __future__ import annotations

import math

import numba
import numpy as np

MIN_GAIN = 1e-12  # a move must beat the best tour so far by this much (model units)
_EMPTY_TT = np.zeros((0, 0))  # one-visit tours read no candidate-to-candidate time


@numba.njit(cache=True, nogil=True)
def _tour_value(seq, n, t0, tt, reward, budget_s, tau_s):  # pragma: no cover - compiled
    """Value of visiting ``seq[:n]`` in order: sum exp(-t_k / tau) reward_k; -inf past the budget."""
    if n == 0:
        return 0.0
    t = t0[seq[0]]
    val = math.exp(-t / tau_s) * reward[seq[0]]
    for i in range(1, n):
        t = t + tt[seq[i - 1], seq[i]]
        val = val + math.exp(-t / tau_s) * reward[seq[i]]
    return val if t <= budget_s else -math.inf


@numba.njit(cache=True, nogil=True)
def _search(seq0, val, lo, first, max_rounds, t0, tt, reward, budget_s, tau_s):  # pragma: no cover - compiled
    """Greedy insertion into ``seq0`` (value ``val``) at positions >= ``lo``, then up to
    ``max_rounds`` rounds of local improvement keeping ``first`` (>= 0) as the first visit;
    returns (tour [m], value)."""
    seq, n, val = _greedy(seq0, val, lo, t0, tt, reward, budget_s, tau_s)
    return _improve(seq, n, val, first, max_rounds, t0, tt, reward, budget_s, tau_s)


@numba.njit(cache=True, nogil=True)
def _greedy(seq0, val, lo, t0, tt, reward, budget_s, tau_s):  # pragma: no cover - compiled
    """Greedy insertion into ``seq0`` (value ``val``) at positions >= ``lo`` until no insertion
    beats the tour by ``MIN_GAIN``: (buffer [C] holding the tour in its first n, n, value)."""
    c = len(reward)
    seq = np.empty(c, np.int64)
    n = len(seq0)
    seq[:n] = seq0
    cand = np.empty(c + 1, np.int64)
    best = np.empty(c + 1, np.int64)
    visited = np.zeros(c, np.bool_)
    for i in range(n):
        visited[seq[i]] = True
    while True:  # greedy insertion: unvisited j (ascending) at position p (ascending)
        nb = -1
        for j in range(c):
            if visited[j]:
                continue
            for p in range(lo, n + 1):
                cand[:p] = seq[:p]
                cand[p] = j
                cand[p + 1 : n + 1] = seq[p:n]
                v = _tour_value(cand, n + 1, t0, tt, reward, budget_s, tau_s)
                if v > val + MIN_GAIN:
                    val, nb = v, n + 1
                    best[:nb] = cand[:nb]
        if nb < 0:
            break
        seq[:nb] = best[:nb]
        n = nb
        visited[:] = False
        for i in range(n):
            visited[seq[i]] = True
    return seq, n, val


@numba.njit(cache=True, nogil=True)
def _improve(seq, n, val, first, max_rounds, t0, tt, reward, budget_s, tau_s):  # pragma: no cover - compiled
    """Up to ``max_rounds`` rounds of local improvement of the tour ``seq[:n]`` (value ``val``;
    ``seq`` a buffer [C], overwritten) keeping ``first`` (>= 0) as the first visit; returns
    (tour [m], value)."""
    c = len(reward)
    cand = np.empty(c + 1, np.int64)
    best = np.empty(c + 1, np.int64)
    visited = np.zeros(c, np.bool_)
    for i in range(n):
        visited[seq[i]] = True
    for _ in range(max_rounds):
        nb = -1
        for i in range(n):
            for k in range(i + 1, n):  # 2-opt: reverse seq[i..k]
                cand[:n] = seq[:n]
                for q in range(k - i + 1):
                    cand[i + q] = seq[k - q]
                if first < 0 or cand[0] == first:
                    v = _tour_value(cand, n, t0, tt, reward, budget_s, tau_s)
                    if v > val + MIN_GAIN:
                        val, nb = v, n
                        best[:nb] = cand[:nb]
            cand[:i] = seq[:i]  # drop visit i
            cand[i : n - 1] = seq[i + 1 : n]
            if first < 0 or (n > 1 and cand[0] == first):
                v = _tour_value(cand, n - 1, t0, tt, reward, budget_s, tau_s)
                if v > val + MIN_GAIN:
                    val, nb = v, n - 1
                    best[:nb] = cand[:nb]
            for p in range(n):  # relocate visit i to position p of the rest
                if p == i:
                    continue
                for q in range(n):
                    r = q if q < p else q - 1  # index into the rest (seq without i)
                    if q == p:
                        cand[q] = seq[i]
                    else:
                        cand[q] = seq[r] if r < i else seq[r + 1]
                if first < 0 or cand[0] == first:
                    v = _tour_value(cand, n, t0, tt, reward, budget_s, tau_s)
                    if v > val + MIN_GAIN:
                        val, nb = v, n
                        best[:nb] = cand[:nb]
            for j in range(c):  # swap visit i for unvisited j
                if visited[j]:
                    continue
                cand[:n] = seq[:n]
                cand[i] = j
                if first < 0 or cand[0] == first:
                    v = _tour_value(cand, n, t0, tt, reward, budget_s, tau_s)
                    if v > val + MIN_GAIN:
                        val, nb = v, n
                        best[:nb] = cand[:nb]
        for j in range(c):  # insert unvisited j at position p
            if visited[j]:
                continue
            for p in range(n + 1):
                cand[:p] = seq[:p]
                cand[p] = j
                cand[p + 1 : n + 1] = seq[p:n]
                if first < 0 or cand[0] == first:
                    v = _tour_value(cand, n + 1, t0, tt, reward, budget_s, tau_s)
                    if v > val + MIN_GAIN:
                        val, nb = v, n + 1
                        best[:nb] = cand[:nb]
        if nb < 0:
            break
        seq[:nb] = best[:nb]
        n = nb
        visited[:] = False
        for i in range(n):
            visited[seq[i]] = True
    return seq[:n].copy(), val


@numba.njit(cache=True, nogil=True)
def _single_values(t0, tt, reward, budget_s, tau_s):  # pragma: no cover - compiled
    """``_tour_value`` of each one-visit tour # [C]."""
    one = np.zeros(1, np.int64)
    out = np.empty(len(reward))
    for j in range(len(reward)):
        one[0] = j
        out[j] = _tour_value(one, 1, t0, tt, reward, budget_s, tau_s)
    return out


@numba.njit(cache=True, nogil=True)
def _best_of_starts(starts, single, max_rounds, t0, tt, reward, budget_s, tau_s):  # pragma: no cover - compiled
    """``_search`` from the empty tour, then from each one-visit tour ``starts`` # [S] in order;
    the first (tour, value) that beats every earlier one by ``MIN_GAIN`` (the empty tour, 0, if
    none beats it)."""
    best_seq, best_val = np.empty(0, np.int64), 0.0
    st = np.empty(1, np.int64)
    # a start whose greedy tour equals an earlier start's would improve it the same way to the
    # same (tour, value), which cannot beat that one: its improvement is skipped
    seen = np.empty((len(starts) + 1, len(reward)), np.int64)
    seen_n = np.empty(len(starts) + 1, np.int64)
    for s in range(len(starts) + 1):
        if s == 0:
            seq, n, val = _greedy(st[:0], 0.0, 0, t0, tt, reward, budget_s, tau_s)
        else:
            st[0] = starts[s - 1]
            seq, n, val = _greedy(st, single[st[0]], 0, t0, tt, reward, budget_s, tau_s)
        repeat = False
        for r in range(s):
            if seen_n[r] == n and np.array_equal(seen[r, :n], seq[:n]):
                repeat = True
                break
        seen[s, :n], seen_n[s] = seq[:n], n
        if repeat:
            continue
        seq, val = _improve(seq, n, val, -1, max_rounds, t0, tt, reward, budget_s, tau_s)
        if val > best_val + MIN_GAIN:
            best_seq, best_val = seq, val
    return best_seq, best_val


def _instance(t0, tt, reward) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.ascontiguousarray(t0, dtype=np.float64), np.ascontiguousarray(tt, dtype=np.float64),
            np.ascontiguousarray(reward, dtype=np.float64))


def sequence_value(seq: list[int], t0, tt, reward, budget_s: float, tau_s: float) -> float:
    """Value sum F(t_p(n)) reward(n) of visiting candidates ``seq`` in order (``t0`` [C]
    start->candidate times [s], ``tt`` [C, C], ``reward`` [C]); -inf where the arrival at the
    last one exceeds ``budget_s``; 0 for the empty tour."""
    t0, tt, reward = _instance(t0, tt, reward)
    s = np.asarray(seq, dtype=np.int64).reshape(-1)
    return float(_tour_value(s, len(s), t0, tt, reward, float(budget_s), float(tau_s)))


def worth_visiting(t0: np.ndarray, reward: np.ndarray, budget_s: float, tau_s: float) -> bool:
    """Whether some single visit (``t0`` [C] start->candidate times [s], ``reward`` [C]) is worth
    more than ``MIN_GAIN``; then the unconstrained ``orienteer`` returns a non-empty sequence
    (its greedy insertion from the empty tour takes such a visit, and improvement only gains)."""
    t0, _, reward = _instance(t0, _EMPTY_TT, reward)
    return bool(np.any(_single_values(t0, _EMPTY_TT, reward, float(budget_s), float(tau_s)) > MIN_GAIN))


def orienteer(t0: np.ndarray, tt: np.ndarray, reward: np.ndarray, budget_s: float, tau_s: float,
              n_starts: int = 4, max_rounds: int = 30, first: int | None = None) -> tuple[list[int], float]:
    """Budget-constrained orienteering with front-loading (see the module docstring): greedy
    insertion from the empty tour and from each of the ``n_starts`` best single visits, each
    followed by local improvement; returns the best (sequence, value). ``first`` forces the
    sequence to start at that candidate (([], -inf) if it is not reachable in the budget)."""
    t0, tt, reward = _instance(t0, tt, reward)
    budget_s, tau_s = float(budget_s), float(tau_s)
    single = _single_values(t0, tt, reward, budget_s, tau_s)  # [C]
    if first is not None:
        if not np.isfinite(single[first]):
            return [], -np.inf
        seq, val = _search(np.array([first], dtype=np.int64), single[first], 1, int(first), max_rounds, t0, tt, reward, budget_s, tau_s)
        return seq.tolist(), float(val)
    starts = np.argsort(-single)[:n_starts]
    seq, val = _best_of_starts(starts[np.isfinite(single[starts])], single, max_rounds, t0, tt, reward, budget_s, tau_s)
    return seq.tolist(), float(val)
