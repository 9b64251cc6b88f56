"""Exact linear-Gaussian solvers behind the factor-graph belief (internal).

* ``chain_smooth``: posterior marginals of a scalar Gauss-Markov chain (the global graph) from a
  forward Kalman filter, by a vectorised parallel-prefix RTS backward pass.
* ``BlockTridiagonal``: block LDL^T of a banded SPD information matrix (the local graph), giving
  the mean, every marginal variance (block selected inversion) and the whole covariance.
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
    """Exact Gaussian posterior of ``Lambda x = eta`` for an SPD block-tridiagonal information
    matrix, by block LDL^T: ``diag`` [m, b, b] diagonal blocks, ``lower`` [m-1, b, b] with
    ``lower[k] = Lambda[block k+1, block k]``, ``eta`` [m*b].

    Cost O(n b^2) for the mean and every variance (block selected inversion). Only small dense
    kernels are used, so it does not depend on multithreaded LAPACK (banded pbtrf is
    pathologically slow when OpenBLAS threads contend on a loaded machine).
    """

    def __init__(self, diag: np.ndarray, lower: np.ndarray, eta: np.ndarray):
        m, b, _ = diag.shape
        self.n = m * b
        self.bounds = [(k * b, (k + 1) * b) for k in range(m)]
        self.sinv: list[np.ndarray] = []  # S_k^-1, S_k the block Schur complements
        self.gain: list[np.ndarray] = []  # G_k = S_k^-1 B_{k+1}^T
        for k in range(m):
            s_k = diag[k] - lower[k - 1] @ self.gain[k - 1] if k > 0 else diag[k]
            s_inv = np.linalg.inv(s_k)
            s_inv = 0.5 * (s_inv + s_inv.T)
            self.sinv.append(s_inv)
            if k + 1 < m:
                self.gain.append(s_inv @ lower[k].T)
        self.mean = self.solve(eta[:, None])[:, 0]
        # Block selected inversion: Sigma_kk = S_k^-1 + G_k Sigma_{k+1,k+1} G_k^T.
        var = np.empty(self.n)
        sig = self.sinv[-1]
        var[(m - 1) * b :] = np.diag(sig)
        for k in range(m - 2, -1, -1):
            g = self.gain[k]
            sig = self.sinv[k] + g @ sig @ g.T
            var[k * b : (k + 1) * b] = np.diag(sig)
        self.var = var

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``Lambda^-1 rhs`` for ``rhs`` [n, h] by block forward / backward substitution
        (L z = rhs with L_{k,k-1} = G_{k-1}^T; then x_k = S_k^-1 z_k - G_k x_{k+1})."""
        m = len(self.bounds)
        z: list[np.ndarray | None] = [None] * m
        prev = None
        for k, (a0, a1) in enumerate(self.bounds):
            zk = rhs[a0:a1]
            if prev is not None:
                zk = zk - self.gain[k - 1].T @ prev
            elif not zk.any():
                continue  # leading zero blocks stay zero in the forward pass
            z[k] = zk
            prev = zk
        out = np.empty((self.n, rhs.shape[1]))
        x_next = None
        for k in range(m - 1, -1, -1):
            a0, a1 = self.bounds[k]
            xk = self.sinv[k] @ z[k] if z[k] is not None else np.zeros((a1 - a0, rhs.shape[1]))
            if x_next is not None:
                xk = xk - self.gain[k] @ x_next
            out[a0:a1] = xk
            x_next = xk
        return out

    def covariance(self) -> np.ndarray:
        """The whole covariance ``Sigma = Lambda^-1`` [n, n]: ``solve`` of the identity, whose
        forward pass skips the columns of later blocks (still zero there: half the work)."""
        b = self.n // len(self.bounds)
        prev = None
        z = []  # z_k [b, (k+1) b]: the nonzero columns of block row k of L^-1
        for k, (a0, a1) in enumerate(self.bounds):
            zk = np.zeros((b, a1))
            zk[:, a0:a1] = np.eye(b)
            if prev is not None:
                zk[:, :a0] -= self.gain[k - 1].T @ prev
            z.append(zk)
            prev = zk
        out = np.empty((self.n, self.n))
        x_next = None
        for k in range(len(self.bounds) - 1, -1, -1):
            a0, a1 = self.bounds[k]
            xk = np.zeros((b, self.n))
            xk[:, :a1] = self.sinv[k] @ z[k]
            if x_next is not None:
                xk -= self.gain[k] @ x_next
            out[a0:a1] = xk
            x_next = xk
        return out
