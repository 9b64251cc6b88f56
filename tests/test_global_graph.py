"""The roadmaps' CSR graphs built directly, against scipy: the global graph holds the very arrays
scipy's COO conversion gives and is symmetric, so the directed search over it is scipy's
undirected one; the window graph's steps make the directed search equal the undirected search
over the pairs, ties included."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra
from test_world_belief import _mapped

from seeker.world.roadmap import _window_pairs


@pytest.mark.parametrize("start", [None, (3.0, 3.0), (14.0, 10.0), (9.0, 11.7)])
def test_global_graph_is_scipys_canonical_csr_and_symmetric(start):
    w = _mapped([(3.0, 3.0, 0.0), (5.0, 10.0, 0.0), (14.0, 10.0, 0.0), (15.0, 4.0, 0.0)])
    mat, pos, fr, cidx = w.roadmap.graph(None if start is None else np.array(start))
    n = len(pos)
    assert mat.shape == (n, n) and n == len(cidx) + (start is not None)
    coo = mat.tocoo()
    assert coo.nnz > 50
    perm = np.random.default_rng(n).permutation(coo.nnz)
    ref = csr_matrix((coo.data[perm], (coo.row[perm], coo.col[perm])), shape=(n, n))
    for a in ("indptr", "indices", "data"):
        np.testing.assert_array_equal(getattr(mat, a), getattr(ref, a))
    tr = mat.T.tocsr()
    tr.sort_indices()
    for a in ("indptr", "indices", "data"):
        np.testing.assert_array_equal(getattr(mat, a), getattr(tr, a))
    if start is not None:  # the start is linked to nodes within the link radius only
        links = mat.indices[mat.indptr[n - 1] : mat.indptr[n]]
        assert len(links) > 0
        assert np.all(np.linalg.norm(pos[links] - pos[-1], axis=1) <= w.config.roadmap.start_link_radius_m)
    src = np.arange(0, n, 7)
    d1, p1 = dijkstra(mat, directed=True, indices=src, return_predecessors=True)
    d2, p2 = dijkstra(mat, directed=False, indices=src, return_predecessors=True)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(p1, p2)


@pytest.mark.parametrize("h, w", [(1, 5), (4, 4), (9, 13), (20, 17)])
def test_window_steps_search_as_scipys_undirected_search_over_the_pairs(h, w):
    """Every 8-neighbour pair once per direction with half its step length; per cell, its rows
    are those of the pairs' upper-triangular CSR matrix then of its transpose; and for random
    masks and tie-rich costs, the directed search over any subset of them gives the undirected
    search's distances and predecessors."""
    a, b, half = _window_pairs(h, w)
    ya, xa, yb, xb = a // w, a % w, b // w, b % w
    assert np.all(np.maximum(abs(ya - yb), abs(xa - xb)) == 1)
    np.testing.assert_allclose(half, 0.5 * np.hypot(ya - yb, xa - xb))
    n_pairs = (h - 1) * w + h * (w - 1) + 2 * (h - 1) * (w - 1)
    assert len(set(zip(a.tolist(), b.tolist(), strict=True))) == len(a) == 2 * n_pairs
    rng = np.random.default_rng(h * w)
    for _ in range(20):
        ok = rng.random(h * w) < 0.8
        n = int(ok.sum())
        if n == 0:
            continue
        idx = np.cumsum(ok) - 1  # the ok cells numbered in order
        pen = rng.integers(1, 3, h * w).astype(float)  # few distinct costs: many equal paths
        both = ok[a] & ok[b]
        rows, cols = idx[a[both]], idx[b[both]]
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        data = half[both] * (pen[a[both]] + pen[b[both]])
        ours = csr_matrix((data, cols, indptr), shape=(n, n))
        up = a[both] < b[both]
        upper = coo_matrix((data[up], (rows[up], cols[up])), shape=(n, n)).tocsr()
        lower = upper.T.tocsr()
        for i in range(n):
            row = ours.indices[ours.indptr[i] : ours.indptr[i + 1]]
            ref = np.concatenate([upper.indices[upper.indptr[i] : upper.indptr[i + 1]], lower.indices[lower.indptr[i] : lower.indptr[i + 1]]])
            np.testing.assert_array_equal(row, ref)
        src = rng.integers(0, n, 3)
        d1, p1 = dijkstra(ours, directed=True, indices=src, return_predecessors=True)
        d2, p2 = dijkstra(upper, directed=False, indices=src, return_predecessors=True)
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_array_equal(p1, p2)
