"""The local policy's compiled beam expansion (seeker.planner.beam_kernel.expand_beams) against the
Python expansion it replaced (kept here as the reference): children keyed by (node, visited set)
in a dict, a strictly better score replacing an entry in place, the best kept by a stable sort.
Random lattices with beams that share visited sets and scores that tie."""

from __future__ import annotations

import numpy as np
import pytest

from seeker.planner.acquisition import ucb
from seeker.planner.beam_kernel import expand_beams


def _reference(paths, score, nbrs, mean, var, beta, bonus, w_node, disc, width):
    parent, node, key, dead = [], [], [], []
    for bi, path in enumerate(paths.tolist()):
        visited = frozenset(path)
        nb = [j for j in nbrs[path[-1]] if j not in visited]
        dead.append(not nb)
        parent += [bi] * len(nb)
        node += nb
        key += [(j, visited) for j in nb]
    if not node:
        return [], [], [], dead
    r = ucb(mean[parent, node], var[parent, node], beta)
    if bonus is not None:
        r = r + bonus[node]
    r = r * w_node[node]
    sc = score[parent] + disc * r
    children: dict = {}
    for kc, s, bi, j in zip(key, sc.tolist(), parent, node, strict=True):
        old = children.get(kc)
        if old is None or old[0] < s:
            children[kc] = (s, bi, j)
    best = sorted(children.values(), key=lambda c: -c[0])[:width]
    return [c[1] for c in best], [c[2] for c in best], [c[0] for c in best], dead


def _csr(nbrs):
    ptr = np.cumsum([0] + [len(a) for a in nbrs]).astype(np.int64)
    return ptr, np.array([j for a in nbrs for j in a], dtype=np.int64)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("with_bonus", [False, True])
def test_expand_beams_equals_the_dict_expansion(seed, with_bonus):
    rng = np.random.default_rng(seed)
    rows = cols = 6
    n = rows * cols
    nbrs = []
    for i in range(n):  # 8-connected, a few links cut
        y, x = divmod(i, cols)
        nb = [(y + dy) * cols + (x + dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)
              if (dy or dx) and 0 <= y + dy < rows and 0 <= x + dx < cols]
        nbrs.append([j for j in nb if rng.random() > 0.15])
    length = int(rng.integers(1, 5))
    paths = []
    while len(paths) < 8:  # random self-avoiding walks, some of them permutations of others
        p = [int(rng.integers(n))]
        while len(p) < length:
            nxt = [j for j in nbrs[p[-1]] if j not in p]
            if not nxt:
                break
            p.append(int(rng.choice(nxt)))
        if len(p) == length:
            paths.append(p)
            if length > 2 and rng.random() < 0.4:
                q = p[:-2] + [p[-1], p[-2]]  # same visited set, another last node
                if q[-1] in nbrs[q[-2]]:
                    paths.append(q)
    paths = np.array(paths[:8], dtype=np.int64)
    b = len(paths)
    # coarse values so that scores tie
    mean = np.round(rng.normal(size=(b, n)), 1)
    var = np.round(rng.random((b, n)), 1)
    score = np.round(rng.random(b), 1)
    w_node = np.where(rng.random(n) < 0.2, 0.5, 1.0)
    bonus = np.round(rng.normal(size=n), 1) if with_bonus else None
    ptr, idx = _csr(nbrs)
    got = expand_beams(paths, score, ptr, idx, mean, var, 3.0, bonus if with_bonus else w_node, with_bonus, w_node, 0.9**2, 8)
    want = _reference(paths, score, nbrs, mean, var, 3.0, bonus, w_node, 0.9**2, 8)
    assert got[0].tolist() == want[0]
    assert got[1].tolist() == want[1]
    assert got[2].tolist() == want[2]  # to the bit
    assert got[3].tolist() == want[3]
