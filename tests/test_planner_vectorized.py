"""The compiled orienteering search against the scalar search it replaced (kept here as the
reference): the same sequences and values on random instances, with and without a forced first
visit, including unreachable pairs and tight budgets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seeker.planner.orienteering import MIN_GAIN, orienteer, sequence_value, worth_visiting


# ---- reference: the visit-by-visit search ------------------------------------------------------
def _ref_value(seq, t0, tt, reward, budget_s, tau_s):
    if not seq:
        return 0.0
    t = t0[seq[0]]
    val = math.exp(-t / tau_s) * reward[seq[0]]
    for a, b in zip(seq[:-1], seq[1:], strict=True):
        t = t + tt[a][b]
        val += math.exp(-t / tau_s) * reward[b] if t < 1e300 else 0.0
    if not t <= budget_s:
        return -math.inf
    return float(val)


def _ref_insert(seq, val, t0, tt, reward, budget_s, tau_s, lo=0):
    while True:
        best = (val, None)
        for j in range(len(reward)):
            if j in seq:
                continue
            for p in range(lo, len(seq) + 1):
                cand = seq[:p] + [j] + seq[p:]
                v = _ref_value(cand, t0, tt, reward, budget_s, tau_s)
                if v > best[0] + 1e-12:
                    best = (v, cand)
        if best[1] is None:
            return seq, val
        val, seq = best


def _ref_improve(seq, val, t0, tt, reward, budget_s, tau_s, max_rounds, first=None):
    c = len(reward)
    for _ in range(max_rounds):
        improved, moves, n = False, [], len(seq)
        for i in range(n):
            for k in range(i + 1, n):
                moves.append(seq[:i] + seq[i : k + 1][::-1] + seq[k + 1 :])
            rest = seq[:i] + seq[i + 1 :]
            moves.append(rest)
            moves += [rest[:p] + [seq[i]] + rest[p:] for p in range(n) if p != i]
            moves += [seq[:i] + [j] + seq[i + 1 :] for j in range(c) if j not in seq]
        for j in range(c):
            if j not in seq:
                moves += [seq[:p] + [j] + seq[p:] for p in range(n + 1)]
        for m in moves:
            if first is not None and (not m or m[0] != first):
                continue
            v = _ref_value(m, t0, tt, reward, budget_s, tau_s)
            if v > val + 1e-12:
                val, seq, improved = v, m, True
        if not improved:
            break
    return seq, val


def _ref_orienteer(t0, tt, reward, budget_s, tau_s, n_starts=4, max_rounds=30, first=None):
    t0, tt, reward = list(map(float, t0)), np.asarray(tt, dtype=float).tolist(), list(map(float, reward))
    if first is not None:
        v0 = _ref_value([first], t0, tt, reward, budget_s, tau_s)
        if not np.isfinite(v0):
            return [], -np.inf
        seq, val = _ref_insert([first], v0, t0, tt, reward, budget_s, tau_s, lo=1)
        return _ref_improve(seq, val, t0, tt, reward, budget_s, tau_s, max_rounds, first=first)
    single = np.array([_ref_value([j], t0, tt, reward, budget_s, tau_s) for j in range(len(reward))])
    starts = [[]] + [[int(j)] for j in np.argsort(-single)[:n_starts] if np.isfinite(single[j])]
    best = ([], 0.0)
    for st in starts:
        v0 = _ref_value(st, t0, tt, reward, budget_s, tau_s)
        seq, val = _ref_insert(list(st), v0, t0, tt, reward, budget_s, tau_s)
        seq, val = _ref_improve(seq, val, t0, tt, reward, budget_s, tau_s, max_rounds)
        if val > best[1] + 1e-12:
            best = (seq, val)
    return best


def _instance(seed: int, c: int):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 40, (c, 2))
    t0 = np.linalg.norm(pts - 20.0, axis=1) / 0.8
    tt = np.linalg.norm(pts[:, None] - pts[None], axis=-1) / 0.8 * rng.uniform(1.0, 1.4, (c, c))
    tt = np.minimum(tt, tt.T)
    cut = np.triu(rng.random((c, c)) < 0.1, 1)  # some pairs unreachable from each other
    tt[cut | cut.T] = np.inf
    reward = rng.uniform(0.0, 1.0, c) * (rng.random(c) < 0.9)
    return t0, tt, reward


@pytest.mark.parametrize("seed", range(12))
def test_orienteer_matches_the_scalar_search(seed):
    c = 3 + seed % 10
    t0, tt, reward = _instance(seed, c)
    budget, tau = [40.0, 90.0, 300.0][seed % 3], 60.0
    seq, val = orienteer(t0, tt, reward, budget, tau)
    rseq, rval = _ref_orienteer(t0, tt, reward, budget, tau)
    assert seq == rseq
    assert val == pytest.approx(rval, rel=1e-12, abs=1e-15)
    first = int(np.argmin(t0))
    seq, val = orienteer(t0, tt, reward, budget, tau, first=first)
    rseq, rval = _ref_orienteer(t0, tt, reward, budget, tau, first=first)
    assert seq == rseq
    assert val == pytest.approx(rval, rel=1e-12, abs=1e-15)


def test_sequence_value_matches_the_scalar_value():
    t0, tt, reward = _instance(3, 8)
    rng = np.random.default_rng(1)
    seqs = [[]] + [list(rng.permutation(8)[: rng.integers(1, 9)]) for _ in range(200)]
    for budget in (30.0, 80.0, math.inf):
        got = np.array([sequence_value(s, t0, tt, reward, budget, 50.0) for s in seqs])
        ref = np.array([_ref_value(s, list(t0), tt.tolist(), list(reward), budget, 50.0) for s in seqs])
        np.testing.assert_array_equal(np.isinf(got), np.isinf(ref))
        np.testing.assert_allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-13, atol=0)
        assert np.any(np.isinf(ref)) == (budget < math.inf)  # the budget check is exercised


@pytest.mark.parametrize("scale", [1.0, 1e-9, 1e-13, 0.0])
def test_worth_visiting_means_a_non_empty_sequence(scale):
    """``worth_visiting`` is True exactly where some single visit's value exceeds ``MIN_GAIN``
    (the direct formula), and then the unconstrained search returns a non-empty sequence."""
    rng = np.random.default_rng(int(scale * 1e12) % 97)
    for _ in range(50):
        c = int(rng.integers(1, 12))
        t0 = rng.uniform(0, 40, c)
        tt = rng.uniform(1, 20, (c, c))
        reward = rng.uniform(0, 1, c) * scale
        budget, tau = 30.0, 25.0
        single = np.where(t0 <= budget, np.exp(-t0 / tau) * reward, -np.inf)
        worth = worth_visiting(t0, reward, budget, tau)
        assert worth == bool(np.any(single > MIN_GAIN))
        if worth:
            assert orienteer(t0, tt, reward, budget, tau)[0]
