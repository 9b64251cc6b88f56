"""Growing point sets for the global graph (internal): amortised-doubling columns and a
k-nearest search that stays O(1) per insert."""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy.spatial import cKDTree


class GrowableColumns:
    """Named float columns of equal length with amortised O(1) append (capacity doubling).
    ``cols[name]`` is the full buffer; only the first ``n`` rows are valid."""

    def __init__(self, shapes: dict[str, tuple[int, ...]], capacity: int = 1024):
        self.n = 0
        self.cols = {name: np.zeros((capacity, *shape)) for name, shape in shapes.items()}

    def append(self) -> int:
        """Reserve one zeroed row; returns its index."""
        cap = len(next(iter(self.cols.values())))
        if self.n == cap:
            for name, arr in self.cols.items():
                new = np.zeros((2 * cap, *arr.shape[1:]))
                new[:cap] = arr
                self.cols[name] = new
        self.n += 1
        return self.n - 1

    def __getitem__(self, name: str) -> np.ndarray:
        return self.cols[name]


class GrowingKNN:
    """k-nearest search over a growing point set: a cKDTree over a prefix plus a brute-force
    tail, rebuilt when the tail reaches ``tail_max`` (so inserts stay O(1))."""

    def __init__(self, tail_max: int):
        self.tail_max = tail_max
        self.tree: cKDTree | None = None
        self.n_tree = 0

    def query(self, pts_all: np.ndarray, q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Distances and indices [Q, k'] (k' = min(k, n)) of the nearest of ``pts_all`` [n, 2]
        to ``q`` [Q, 2], sorted by distance."""
        n = len(pts_all)
        if n - self.n_tree > self.tail_max:
            self.tree = cKDTree(pts_all)
            self.n_tree = n
        k = min(k, n)
        q = np.ascontiguousarray(q, dtype=np.float64)
        if self.tree is not None and self.n_tree > 0:
            kt = min(k, self.n_tree)
            d, i = self.tree.query(q, k=kt)
            tree_d, tree_i = np.asarray(d).reshape(len(q), kt), np.asarray(i, dtype=np.int64).reshape(len(q), kt)
        else:
            tree_d, tree_i = np.zeros((len(q), 0)), np.zeros((len(q), 0), dtype=np.int64)
        if n == self.n_tree:
            return tree_d, tree_i
        return _merge_tail(tree_d, tree_i, q, np.ascontiguousarray(pts_all[self.n_tree :]), self.n_tree, k)


@numba.njit(cache=True, nogil=True)
def _merge_tail(tree_d, tree_i, q, tail, offset, k):  # pragma: no cover - compiled
    """The k nearest per query among the tree's answers (``tree_d``, ``tree_i`` [Q, kt], sorted)
    and the brute-force ``tail`` [T, 2] (indices from ``offset``): what a stable sort of the
    tree's answers followed by the tail would put first, ties to the earlier. Distances as
    numpy's norm computes them, sqrt(dx^2 + dy^2). Returns distances, indices [Q, k]."""
    out_d = np.empty((len(q), k))
    out_i = np.empty((len(q), k), np.int64)
    for r in range(len(q)):
        m = 0  # entries so far, sorted; a new one goes after every entry not farther
        for c in range(tree_d.shape[1] + len(tail)):
            if c < tree_d.shape[1]:
                d, i = tree_d[r, c], tree_i[r, c]
            else:
                dx, dy = q[r, 0] - tail[c - tree_d.shape[1], 0], q[r, 1] - tail[c - tree_d.shape[1], 1]
                d, i = math.sqrt(dx * dx + dy * dy), offset + c - tree_d.shape[1]
            if m == k and not d < out_d[r, k - 1]:
                continue
            p = m if m < k else k - 1
            while p > 0 and out_d[r, p - 1] > d:
                if p < k:
                    out_d[r, p], out_i[r, p] = out_d[r, p - 1], out_i[r, p - 1]
                p -= 1
            out_d[r, p], out_i[r, p] = d, i
            m = min(m + 1, k)
    return out_d, out_i


def farther_than(points_m: np.ndarray, q_m: np.ndarray, r_m: float) -> np.ndarray:
    """Per query ``q_m`` [Q, 2]: whether every point of ``points_m`` [n, 2] is at least ``r_m`` > 0
    away (the nearest distance sqrt(dx^2 + dy^2) >= r_m, as ``GrowingKNN.query`` computes it;
    True without points) -> bool [Q]. Points are binned in cells of ``r_m``, so each query reads
    only the points of the cells around it."""
    pts = np.ascontiguousarray(points_m, dtype=np.float64).reshape(-1, 2)
    q = np.ascontiguousarray(q_m, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return np.ones(len(q), dtype=bool)
    return _farther_than(pts, q, float(r_m))


@numba.njit(cache=True, nogil=True)
def _farther_than(pts, q, r):  # pragma: no cover - compiled
    """``farther_than``: points bucketed by cell (floor(x / r), floor(y / r)) in CSR order; a point
    nearer than r lies within two cells of the query's along each axis (one, but for the
    rounding of the divisions), and is tested with the exact distance."""
    n = len(pts)
    cx, cy = np.empty(n, np.int64), np.empty(n, np.int64)
    for i in range(n):
        cx[i], cy[i] = int(math.floor(pts[i, 0] / r)), int(math.floor(pts[i, 1] / r))
    x0, y0 = cx.min(), cy.min()
    w, h = cx.max() - x0 + 1, cy.max() - y0 + 1
    start = np.zeros(w * h + 1, np.int64)
    for i in range(n):
        start[(cy[i] - y0) * w + (cx[i] - x0) + 1] += 1
    for c in range(w * h):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        c = (cy[i] - y0) * w + (cx[i] - x0)
        order[fill[c]] = i
        fill[c] += 1
    out = np.ones(len(q), np.bool_)
    for k in range(len(q)):
        qx, qy = q[k, 0], q[k, 1]
        kx, ky = int(math.floor(qx / r)) - x0, int(math.floor(qy / r)) - y0
        for gy in range(max(ky - 2, 0), min(ky + 3, h)):
            for gx in range(max(kx - 2, 0), min(kx + 3, w)):
                c = gy * w + gx
                for j in range(start[c], start[c + 1]):
                    p = order[j]
                    dx, dy = qx - pts[p, 0], qy - pts[p, 1]
                    if not math.sqrt(dx * dx + dy * dy) >= r:
                        out[k] = False
                        break
                if not out[k]:
                    break
            if not out[k]:
                break
    return out
