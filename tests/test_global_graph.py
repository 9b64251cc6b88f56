"""The roadmaps' CSR graphs built directly, against scipy: the global graph holds the very arrays
scipy's COO conversion gives and is symmetric, so the directed search over it is scipy's
undirected one; the window graph's steps make the directed search equal the undirected search
over the pairs, ties included."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse import random as sparse_random
from scipy.sparse.csgraph import dijkstra
from test_world_belief import _mapped

from seeker.world.roadmap import extract_path, travel_times
from seeker.world.roadmap_kernel import (
    DIR_INDEX,
    NEIGH8,
    clearance_mask,
    dependent_edges,
    distances_from,
    pair_windows,
    path_nodes,
    store_changes,
    window_graph,
)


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
    # every finite edge time between two nodes, and nothing else (a dense walk over the cells)
    rm = w.roadmap
    lin = {tuple(c): i for i, c in enumerate(cidx.tolist())}
    ref_entries = set()
    for (cy, cx), i in lin.items():
        for d, (dy, dx) in enumerate(NEIGH8.tolist()):
            j = lin.get((cy + dy, cx + dx))
            if j is not None and np.isfinite(rm.edge_time[cy, cx, d]):
                ref_entries.add((i, j, float(rm.edge_time[cy, cx, d])))
    got_entries = {(int(i), int(j), float(t)) for i, j, t in zip(coo.row, coo.col, coo.data, strict=True) if i < len(cidx) and j < len(cidx)}
    assert got_entries == ref_entries
    np.testing.assert_array_equal(pos[: len(cidx)], rm.node_xy[cidx[:, 0], cidx[:, 1]])
    np.testing.assert_array_equal(fr[: len(cidx)], rm.frontier[cidx[:, 0], cidx[:, 1]] & ~rm.blocked[cidx[:, 0], cidx[:, 1]])
    if start is not None:  # the start is linked to nodes within the link radius only
        links = mat.indices[mat.indptr[n - 1] : mat.indptr[n]]
        assert len(links) > 0
        assert np.all(np.linalg.norm(pos[links] - pos[-1], axis=1) <= w.config.roadmap.start_link_radius_m)
    src = np.arange(0, n, 7)
    d1, p1 = dijkstra(mat, directed=True, indices=src, return_predecessors=True)
    d2, p2 = dijkstra(mat, directed=False, indices=src, return_predecessors=True)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(p1, p2)


def test_global_graph_start_out_of_reach_is_an_isolated_last_node():
    w = _mapped([(3.0, 3.0, 0.0), (5.0, 10.0, 0.0)])
    plain = w.roadmap.graph(None)[0]
    mat, pos, _, _ = w.roadmap.graph(np.array([-80.0, -80.0]))
    n = plain.shape[0]
    assert mat.shape == (n + 1, n + 1) and mat.indptr[-1] == mat.indptr[-2] == plain.nnz
    np.testing.assert_array_equal(pos[-1], [-80.0, -80.0])
    for a in ("indices", "data"):
        np.testing.assert_array_equal(getattr(mat, a), getattr(plain, a))


def _upper_pairs(h: int, w: int):
    """Every 8-neighbour pair of an h x w window once (flat a < b) and its step length."""
    a, b, step = [], [], []
    for y in range(h):
        for x in range(w):
            for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
                if 0 <= y + dy < h and 0 <= x + dx < w:
                    a.append(y * w + x)
                    b.append((y + dy) * w + x + dx)
                    step.append(math.hypot(dy, dx))
    return np.array(a), np.array(b), np.array(step)


@pytest.mark.parametrize("h, w", [(1, 5), (2, 2), (4, 4), (9, 13), (20, 17)])
def test_window_graph_searches_as_scipys_undirected_search_over_the_pairs(h, w):
    """For random masks and clearances (few distinct costs: many equal paths), the window graph
    holds, per cell, the row of the pairs' upper-triangular CSR matrix (scipy's COO conversion,
    cost = step x mean penalty of its ends) then the row of its transpose; and the directed
    search over it gives the undirected search's distances and predecessors."""
    a, b, step = _upper_pairs(h, w)
    rng = np.random.default_rng(h * w)
    pref = 0.5
    for _ in range(20):
        ok = rng.random((h, w)) < 0.8
        n = int(ok.sum())
        if n == 0:
            continue
        dist = rng.choice([0.0, 0.25, 0.5, 1.0], (h, w))
        indptr, cols, cost, cells = window_graph(ok, dist, pref)
        np.testing.assert_array_equal(cells, np.argwhere(ok))
        idx = np.cumsum(ok.ravel()) - 1  # the ok cells numbered in order
        pen = (1.0 + 3.0 * np.clip(pref - dist, 0.0, None) / pref).ravel()
        both = ok.ravel()[a] & ok.ravel()[b]
        upper = coo_matrix((0.5 * step[both] * (pen[a[both]] + pen[b[both]]), (idx[a[both]], idx[b[both]])), shape=(n, n)).tocsr()
        lower = upper.T.tocsr()
        ours = csr_matrix((cost, cols, indptr), shape=(n, n))
        for i in range(n):
            for part in ("indices", "data"):
                got = getattr(ours, part)[ours.indptr[i] : ours.indptr[i + 1]]
                ref = np.concatenate([getattr(m, part)[m.indptr[i] : m.indptr[i + 1]] for m in (upper, lower)])
                np.testing.assert_array_equal(got, ref)
        src = rng.integers(0, n, 3)
        d1, p1 = dijkstra(ours, directed=True, indices=src, return_predecessors=True)
        d2, p2 = dijkstra(upper, directed=False, indices=src, return_predecessors=True)
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_array_equal(p1, p2)


@pytest.mark.parametrize("weights", ["integer", "tenths", "uniform"])
def test_travel_times_are_scipys_distances(weights):
    """The early-stopping pairwise search gives scipy's Dijkstra distances bit for bit on random
    directed and symmetric graphs, many with equal-length paths (a few distinct weights),
    unreachable pairs included."""
    rng = np.random.default_rng(len(weights))
    for trial in range(300):
        n = int(rng.integers(2, 120))
        mat = sparse_random(n, n, density=rng.uniform(0.005, 0.15), random_state=rng, format="csr")
        mat.data = {"integer": rng.integers(1, 4, mat.nnz).astype(float), "tenths": rng.integers(1, 4, mat.nnz) * 0.1,
                    "uniform": rng.uniform(0.01, 3.0, mat.nnz)}[weights]
        if trial % 2:
            mat = (mat + mat.T).tocsr()
        nodes = rng.choice(n, int(rng.integers(1, n + 1)), replace=False)
        ref = dijkstra(mat, directed=True, indices=nodes)[:, nodes]
        np.testing.assert_array_equal(travel_times(mat, nodes), ref)


@pytest.mark.parametrize("start", [(3.0, 3.0), (14.0, 10.0)])
def test_travel_times_on_the_roadmap_graph(start):
    w = _mapped([(3.0, 3.0, 0.0), (5.0, 10.0, 0.0), (14.0, 10.0, 0.0), (15.0, 4.0, 0.0)])
    mat, pos, fr, _ = w.roadmap.graph(np.array(start))
    nodes = np.append(np.arange(0, len(pos) - 1, 5), len(pos) - 1)  # a spread of nodes and the start
    assert len(nodes) > 10
    np.testing.assert_array_equal(travel_times(mat, nodes), dijkstra(mat, directed=True, indices=nodes)[:, nodes])


def test_path_nodes_walk_the_predecessors():
    pred = np.array([-9999, 0, 1, 1, -9999, 3], dtype=np.int32)
    assert extract_path(pred, 0, 5) == [0, 1, 3, 5]
    assert extract_path(pred, 0, 0) == [0]
    assert extract_path(pred, 0, 4) == []
    np.testing.assert_array_equal(path_nodes(pred, 0, 2), [0, 1, 2])


def _dependent_edges_numpy(cells, ny, nx):
    """The numpy formulation: each cell's 8 edges and its blocks' anti-diagonals, stored from the
    end that sees the other below or to the right, in bounds, by unique (cell, direction) code."""
    diag = NEIGH8[[0, 2, 5, 7]]
    src = np.concatenate([np.repeat(cells, 8, axis=0), (cells[:, None, :] + diag * (1, 0)).reshape(-1, 2)])
    step = np.concatenate([np.tile(NEIGH8, (len(cells), 1)), np.tile(diag * (-1, 1), (len(cells), 1))])
    dst = src + step
    flip = (step[:, 0] < 0) | ((step[:, 0] == 0) & (step[:, 1] < 0))
    src, dst = np.where(flip[:, None], dst, src), np.where(flip[:, None], src, dst)
    inb = (src[:, 0] >= 0) & (src[:, 1] >= 0) & (src[:, 1] < nx) & (dst[:, 0] < ny) & (dst[:, 1] >= 0) & (dst[:, 1] < nx)
    code = np.unique((src[inb, 0] * nx + src[inb, 1]) * 8 + DIR_INDEX[tuple((dst[inb] - src[inb] + 1).T)])
    cy, cx, d = code // 8 // nx, code // 8 % nx, code % 8
    return cy, cx, d, cy + NEIGH8[d, 0], cx + NEIGH8[d, 1]


@pytest.mark.parametrize("ny, nx", [(1, 1), (1, 6), (5, 5), (40, 23)])
def test_dependent_edges_equal_the_numpy_formulation(ny, nx):
    rng = np.random.default_rng(ny * nx)
    for m in (1, 3, 30):
        cells = np.stack([rng.integers(0, ny, m), rng.integers(0, nx, m)], axis=1)
        got, ref = dependent_edges(cells, ny, nx), _dependent_edges_numpy(cells, ny, nx)
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_array_equal(g, r)
        cy, cx, d, ty, tx = got
        assert np.all((d >= 4) & (ty >= 0) & (ty < ny) & (tx >= 0) & (tx < nx))


def test_clearance_mask_equals_the_numpy_formulation():
    rng = np.random.default_rng(5)
    for h, w in ((1, 1), (3, 7), (30, 24)):
        ok = rng.random((h, w)) < 0.8
        dist = rng.choice([0.0, 0.1, 0.25, 0.5], (h, w))
        for r in (1, 3):
            sa, sb = (int(rng.integers(h)), int(rng.integers(w))), (int(rng.integers(h)), int(rng.integers(w)))
            yy, xx = np.arange(h)[:, None], np.arange(w)[None, :]
            disc = np.zeros((h, w), dtype=bool)
            for cy, cx in (sa, sb):
                disc |= (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
            ref = ok & ((dist >= 0.25 - 1e-9) | disc)
            np.testing.assert_array_equal(clearance_mask(ok, dist, 0.25 - 1e-9, np.array(sa), np.array(sb), r), ref)


def test_store_changes_equals_the_numpy_formulation():
    rng = np.random.default_rng(8)
    for (ny, nx), k in (((7, 9), 2), ((40, 40), 4), ((40, 37), 5)):
        known = rng.random((ny, nx)) < 0.5
        fy0, fx0 = int(rng.integers(0, 3)) * k, int(rng.integers(0, 3)) * k
        ncy, ncx = -(-(ny - fy0) // k), -(-(nx - fx0) // k)  # coarse cells to the grid's edge
        ok = known[fy0:, fx0:] ^ (rng.random((ny - fy0, nx - fx0)) < 0.05)
        diff = ok != known[fy0:, fx0:]
        ref = np.pad(diff, ((0, ncy * k - ok.shape[0]), (0, ncx * k - ok.shape[1]))).reshape(ncy, k, ncx, k).any(axis=(1, 3))
        got = store_changes(ok, known, fy0, fx0, k, ncy, ncx)
        np.testing.assert_array_equal(got, ref)
        np.testing.assert_array_equal(known[fy0:, fx0:], ok)
        assert ref.any() and not ref.all()


def test_pair_windows_equal_the_numpy_formulation():
    """Cells by ``OccupancyMap.index`` and the coarse-cell windows spanning each pair, cut at the
    grid's far edges, as numpy's elementwise minimum / maximum / floor division give them."""
    w = _mapped([(3.0, 3.0, 0.0)])
    g, k = w.grid, w.roadmap.k
    rng = np.random.default_rng(2)
    lo, hi = g.origin_m, g.origin_m + np.array(g.shape[::-1]) * g.resolution_m
    a = rng.uniform(lo, hi, (500, 2))
    b = np.clip(a + rng.normal(scale=3.0, size=a.shape), lo, hi - 1e-9)
    a_c, b_c, win = pair_windows(a, b, g.origin_m, float(g.resolution_m), k, *g.shape)
    ay, ax = g.index(a)
    by, bx = g.index(b)
    ref = np.stack([(np.minimum(ay, by) // k) * k, np.minimum((np.maximum(ay, by) // k + 1) * k, g.shape[0]),
                    (np.minimum(ax, bx) // k) * k, np.minimum((np.maximum(ax, bx) // k + 1) * k, g.shape[1])], axis=1)
    np.testing.assert_array_equal(a_c, np.column_stack([ay, ax]))
    np.testing.assert_array_equal(b_c, np.column_stack([by, bx]))
    np.testing.assert_array_equal(win, ref)
    assert np.any(win[:, 1] == g.shape[0]) or np.any(win[:, 3] == g.shape[1])  # some cut at the far edge


def test_distances_from_equal_numpys_norm():
    rng = np.random.default_rng(6)
    pos = rng.uniform(-80, 80, (3000, 2))
    for x, y in [(0.0, 0.0), (3.3, -7.1), (pos[5, 0], pos[5, 1])]:
        np.testing.assert_array_equal(distances_from(pos, x, y), np.linalg.norm(pos - np.array([x, y]), axis=1))
    assert len(distances_from(pos[:0], 1.0, 2.0)) == 0
