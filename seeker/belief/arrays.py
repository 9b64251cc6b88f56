"""Growing point sets for the global graph (internal): amortised-doubling columns and a
k-nearest search that stays O(1) per insert."""

from __future__ import annotations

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
        cand_d, cand_i = [], []
        if self.tree is not None and self.n_tree > 0:
            kt = min(k, self.n_tree)
            d, i = self.tree.query(q, k=kt)
            cand_d.append(np.asarray(d).reshape(len(q), kt))
            cand_i.append(np.asarray(i).reshape(len(q), kt))
        if n > self.n_tree:
            tail = pts_all[self.n_tree :]
            dx, dy = q[:, 0:1] - tail[:, 0], q[:, 1:2] - tail[:, 1]  # [Q, T] each
            d = np.sqrt(dx * dx + dy * dy)  # numpy's norm over the pair, without its slow short-axis reduction
            i = np.broadcast_to(np.arange(self.n_tree, n), d.shape)
            if k < d.shape[1]:
                # only the tail's k nearest per query can win: select them (in index order, as
                # the stable sort below would meet them) unless a tie at the k-th distance
                # makes the choice depend on the order, then keep the whole tail
                kth = np.partition(d, k - 1, axis=1)[:, k - 1 : k]  # [Q, 1]
                sel = d <= kth
                if np.all(np.count_nonzero(sel, axis=1) == k):
                    d, i = d[sel].reshape(len(q), k), i[sel].reshape(len(q), k)
            cand_d.append(d)
            cand_i.append(i)
        d = np.concatenate(cand_d, axis=1)
        i = np.concatenate(cand_i, axis=1)
        order = np.argsort(d, axis=1, kind="stable")[:, :k]
        return np.take_along_axis(d, order, 1), np.take_along_axis(i, order, 1)
