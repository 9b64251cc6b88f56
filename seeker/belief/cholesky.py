"""A Cholesky factor that grows by one row at a time and solves on contiguous blocks (internal).

``L = [[A, 0], [B, C]]``: ``A`` [n1, n1] a frozen Fortran-ordered factor, ``B`` [t, n1] and ``C``
[t, t] the rows added since ``A`` was frozen (``t < block``); at ``block`` rows they are merged
into ``A`` (one O(n^2) copy per ``block`` rows). Every triangular solve runs on ``A`` itself and
on the small tail, never on a strided slice of a larger buffer (scipy hands LAPACK a copy of a
non-contiguous slice, i.e. the whole factor, on every call).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cholesky, solve_triangular


class GrowingCholesky:
    """Lower Cholesky factor L of an SPD matrix grown row by row (``append``)."""

    def __init__(self, block: int = 256):
        self.block = block
        self._a = np.zeros((0, 0), order="F")  # [n1, n1]
        self._b = np.zeros((block, 0))  # [block, n1]; rows < t valid
        self._c = np.zeros((block, block))  # [block, block] lower; rows/cols < t valid
        self._t = 0

    @property
    def n(self) -> int:
        return len(self._a) + self._t

    def reset(self, k: np.ndarray) -> None:
        """Factor the SPD matrix ``k`` [n, n] from scratch (one O(n^3) Cholesky)."""
        self._a = np.asfortranarray(cholesky(k, lower=True)) if len(k) else np.zeros((0, 0), order="F")
        self._b = np.zeros((self.block, len(self._a)))
        self._t = 0

    def append(self, k_col: np.ndarray, k_diag: float) -> None:
        """Add row n: ``k_col`` [n] its covariances with the earlier rows, ``k_diag`` its variance.
        Raises ``numpy.linalg.LinAlgError`` if the extended matrix is not positive definite."""
        n1, t = len(self._a), self._t
        r = self.solve_lower(k_col[:, None])[:, 0] if self.n else np.zeros(0)
        d2 = k_diag - r @ r
        if not d2 > 0:
            raise np.linalg.LinAlgError(f"GrowingCholesky.append: matrix not positive definite (pivot {d2:g})")
        self._b[t] = r[:n1]
        self._c[t, :t] = r[n1:]
        self._c[t, t] = np.sqrt(d2)
        self._t += 1
        if self._t == self.block:
            self._merge()

    def set_last_diagonal(self, k_diag: float) -> None:
        """Change the last row's variance (only the last diagonal entry of L depends on it)."""
        n1, t = len(self._a), self._t
        if t:
            row = np.concatenate([self._b[t - 1], self._c[t - 1, : t - 1]])
            self._c[t - 1, t - 1] = np.sqrt(k_diag - row @ row)
        else:
            row = self._a[n1 - 1, : n1 - 1]
            self._a[n1 - 1, n1 - 1] = np.sqrt(k_diag - row @ row)

    def _merge(self) -> None:
        n1, t = len(self._a), self._t
        a = np.zeros((n1 + t, n1 + t), order="F")
        a[:n1, :n1] = self._a
        a[n1:, :n1] = self._b[:t]
        a[n1:, n1:] = self._c[:t, :t]
        self._a = a
        self._b = np.zeros((self.block, n1 + t))
        self._t = 0

    def solve_lower(self, rhs: np.ndarray) -> np.ndarray:
        """``L^-1 rhs`` for ``rhs`` [n, m]."""
        n1, t = len(self._a), self._t
        x1 = solve_triangular(self._a, rhs[:n1], lower=True, check_finite=False) if n1 else rhs[:0]
        if t == 0:
            return x1
        x2 = solve_triangular(self._c[:t, :t], rhs[n1:] - self._b[:t] @ x1, lower=True, check_finite=False)
        return np.concatenate([x1, x2])

    def solve_upper(self, rhs: np.ndarray) -> np.ndarray:
        """``L^-T rhs`` for ``rhs`` [n, m]."""
        n1, t = len(self._a), self._t
        x2 = solve_triangular(self._c[:t, :t], rhs[n1:], lower=True, trans="T", check_finite=False) if t else rhs[n1:]
        if n1 == 0:
            return x2
        x1 = solve_triangular(self._a, rhs[:n1] - self._b[:t].T @ x2, lower=True, trans="T", check_finite=False)
        return np.concatenate([x1, x2])

    def dense(self) -> np.ndarray:
        """L as a dense [n, n] array (for tests and small problems)."""
        n1, t = len(self._a), self._t
        out = np.zeros((n1 + t, n1 + t))
        out[:n1, :n1] = self._a
        out[n1:, :n1] = self._b[:t]
        out[n1:, n1:] = self._c[:t, :t]
        return out
