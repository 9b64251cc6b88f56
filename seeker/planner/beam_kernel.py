"""One depth of the local policy's beam search, compiled (numba, internal).

Why compiled: a depth expands about 40 children of up to 8 beams, merges children that end at the
same node with the same visited set and keeps the best few; in Python that bookkeeping cost more
than the batched conditioning that scores the children. The arithmetic is the same scalar
operations in the same order as the numpy formulation (``ucb`` = mean + beta * var, plus the
gradient bonus, times the node weight, discounted onto the parent's score), so scores agree to
the bit. Compiled once per machine (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def expand_beams(paths, score, nbr_ptr, nbr_idx, mean, var, beta, bonus, use_bonus, w_node, disc, width):  # pragma: no cover - compiled
    """Children of beams ``paths`` # [B, L] (scores # [B]) over the CSR adjacency (node i's
    neighbours ``nbr_idx[nbr_ptr[i]:nbr_ptr[i + 1]]``, in that order), unvisited neighbours only,
    each scored ``score[b] + disc * (mean[b, j] + beta * var[b, j] (+ bonus[j]) ) * w_node[j]``
    (``mean``, ``var`` # [B, n]: the beams' conditioned posteriors). Children with the same node
    and the same visited set merge into the first seen, taking a strictly better score and its
    parent; the best ``width`` by score are kept, ties in first-seen order.
    Returns (parent [m], node [m], score [m], dead [B]: beams without a child)."""
    n_beams, length = paths.shape
    # beams with the same visited set share a class (the smallest such beam): paths do not
    # revisit nodes, so equal sets are equal sorted paths
    srt = np.empty_like(paths)
    for b in range(n_beams):
        srt[b] = np.sort(paths[b])
    cls = np.arange(n_beams)
    for b in range(n_beams):
        for a in range(b):
            if cls[a] == a and np.array_equal(srt[a], srt[b]):
                cls[b] = a
                break
    cap = 0
    for b in range(n_beams):
        last = paths[b, length - 1]
        cap += nbr_ptr[last + 1] - nbr_ptr[last]
    e_score = np.empty(cap)
    e_parent = np.empty(cap, dtype=np.int64)
    e_node = np.empty(cap, dtype=np.int64)
    e_cls = np.empty(cap, dtype=np.int64)
    m = 0
    dead = np.zeros(n_beams, dtype=np.bool_)
    for b in range(n_beams):
        last = paths[b, length - 1]
        any_child = False
        for t in range(nbr_ptr[last], nbr_ptr[last + 1]):
            j = nbr_idx[t]
            seen = False
            for k in range(length):
                if paths[b, k] == j:
                    seen = True
                    break
            if seen:
                continue
            any_child = True
            r = mean[b, j] + beta * var[b, j]
            if use_bonus:
                r = r + bonus[j]
            r = r * w_node[j]
            sc = score[b] + disc * r
            found = -1
            for u in range(m):
                if e_node[u] == j and e_cls[u] == cls[b]:
                    found = u
                    break
            if found < 0:
                e_score[m], e_parent[m], e_node[m], e_cls[m] = sc, b, j, cls[b]
                m += 1
            elif e_score[found] < sc:
                e_score[found], e_parent[found] = sc, b
        dead[b] = not any_child
    order = np.argsort(-e_score[:m], kind="mergesort")[:width]
    return e_parent[order], e_node[order], e_score[order], dead
