"""Exact linear-Gaussian solvers behind the factor-graph belief (internal).

* ``chain_smooth``: posterior marginals of a scalar Gauss-Markov chain (the global graph) from a
  forward Kalman filter, by a vectorised parallel-prefix RTS backward pass.
* ``BlockTridiagonal``: block LDL^T of a banded SPD information matrix (the local graph), giving
  the mean, every marginal variance (block selected inversion) and covariance columns.
"""

from __future__ import annotations

import numpy as np


def affine_suffix_scan(a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Solve ``y[i] = c[i] + a[i] * y[i+1]`` (``a[-1]`` ignored, ``y[-1] = c[-1]``) in O(n log n)
    vectorised steps (Hillis-Steele doubling on composed affine maps; no division, so no blow-up)."""
    a = np.array(a, dtype=float)
    c = np.array(c, dtype=float)
    n = len(a)
    if n == 0:
        return c
    a[-1] = 0.0
    s = 1
    while s < n:
        c_new = c.copy()
        c_new[:-s] += a[:-s] * c[s:]
        a_new = np.zeros_like(a)
        a_new[:-s] = a[:-s] * a[s:]
        a, c = a_new, c_new
        s *= 2
    return c


def chain_smooth(f: np.ndarray, p: np.ndarray, p_pred: np.ndarray):
    """RTS smoother for a random-walk chain: filtered means ``f`` [n], variances ``p`` [n] and
    one-step predicted variances ``p_pred`` [n] (``p_pred[i] = p[i-1] + q[i]``).

    Returns smoothed means [n], variances [n] and gains ``j`` [n] (``j[i] = p[i] / p_pred[i+1]``,
    ``j[-1] = 0``): cross-covariance ``cov(g_i, g_k) = prod(j[i:k]) * var[k]`` for i < k.
    """
    n = len(f)
    j = np.zeros(n)
    if n > 1:
        j[:-1] = p[:-1] / p_pred[1:]
    mean = affine_suffix_scan(j, (1.0 - j) * f)
    var = affine_suffix_scan(j * j, p * (1.0 - j))
    mean[-1] = f[-1]
    var[-1] = p[-1]
    return mean, var, j


class BlockTridiagonal:
    """Exact Gaussian posterior from an SPD information matrix that is block tridiagonal in the
    given ordering (bandwidth <= block size): ``Lambda x = eta``.

    ``lam`` [n, n] dense (already permuted), ``eta`` [n]. Cost O(n b^2) for mean and all variances.
    """

    def __init__(self, lam: np.ndarray, eta: np.ndarray, block: int):
        n = len(eta)
        self.n = n
        self.bounds = [(k, min(k + block, n)) for k in range(0, n, block)]
        m = len(self.bounds)
        self.sinv: list[np.ndarray] = []  # S_k^-1, S_k the block Schur complements
        self.lower: list[np.ndarray | None] = [None]  # B_k = Lambda[blk k, blk k-1]
        s_prev_inv = None
        for k, (a0, a1) in enumerate(self.bounds):
            s_k = lam[a0:a1, a0:a1].copy()
            if k > 0:
                b0, b1 = self.bounds[k - 1]
                b_k = lam[a0:a1, b0:b1]
                self.lower.append(b_k)
                s_k -= b_k @ s_prev_inv @ b_k.T
            s_inv = np.linalg.inv(s_k)
            s_inv = 0.5 * (s_inv + s_inv.T)
            self.sinv.append(s_inv)
            s_prev_inv = s_inv
        self.mean = self.solve(eta[:, None])[:, 0]
        # Block selected inversion: Sigma_kk = S_k^-1 + G_k Sigma_{k+1,k+1} G_k^T, G_k = S_k^-1 B_{k+1}^T.
        var = np.empty(n)
        sig = self.sinv[-1]
        a0, a1 = self.bounds[-1]
        var[a0:a1] = np.diag(sig)
        for k in range(m - 2, -1, -1):
            g = self.sinv[k] @ self.lower[k + 1].T
            sig = self.sinv[k] + g @ sig @ g.T
            a0, a1 = self.bounds[k]
            var[a0:a1] = np.diag(sig)
        self.var = var

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``Lambda^-1 rhs`` for ``rhs`` [n, h] by block forward / backward substitution."""
        z = []
        prev = None
        for k, (a0, a1) in enumerate(self.bounds):
            zk = rhs[a0:a1]
            if k > 0:
                zk = zk - self.lower[k] @ (self.sinv[k - 1] @ prev)
            z.append(zk)
            prev = zk
        out = np.empty((self.n, rhs.shape[1]))
        x_next = None
        for k in range(len(self.bounds) - 1, -1, -1):
            a0, a1 = self.bounds[k]
            rk = z[k]
            if x_next is not None:
                rk = rk - self.lower[k + 1].T @ x_next
            x_next = self.sinv[k] @ rk
            out[a0:a1] = x_next
        return out

    def columns(self, idx: np.ndarray) -> np.ndarray:
        """Covariance columns ``Sigma[:, idx]`` [n, len(idx)]; only blocks from the first
        nonzero one on are touched in the forward pass."""
        e = np.zeros((self.n, len(idx)))
        e[idx, np.arange(len(idx))] = 1.0
        return self.solve(e)
