"""Exact linear-Gaussian solvers behind the factor-graph belief (internal).

* ``chain_smooth``: posterior marginals of a scalar Gauss-Markov chain (the global graph) from a
  forward Kalman filter, by a vectorised parallel-prefix RTS backward pass.
* ``BlockTridiagonal``: block LDL^T of a banded SPD information matrix (the local graph), giving
  the mean, every marginal variance (block selected inversion) and the whole covariance.
"""

from __future__ import annotations

import numpy as np

from seeker.belief.local_kernel import block_covariance, block_ldl, block_solve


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

    Cost O(n b^2) for the mean and every variance (block selected inversion), in compiled loops
    over the small blocks (``seeker.belief.local_kernel``), so it does not depend on
    multithreaded LAPACK (banded pbtrf is pathologically slow when OpenBLAS threads contend on
    a loaded machine).
    """

    def __init__(self, diag: np.ndarray, lower: np.ndarray, eta: np.ndarray):
        m, b, _ = diag.shape
        self.n = m * b
        self.sinv, self.gain, self.var = block_ldl(np.ascontiguousarray(diag, dtype=float),
                                                   np.ascontiguousarray(lower, dtype=float).reshape(max(m - 1, 0), b, b))
        self.mean = block_solve(self.sinv, self.gain, np.ascontiguousarray(eta, dtype=float))

    def covariance(self, order: np.ndarray | None = None) -> np.ndarray:
        """The whole covariance ``Sigma = Lambda^-1`` [n, n], exactly symmetric; with ``order``
        [k] its rows and columns in that order (``out[i, j] = Sigma[order[i], order[j]]``)."""
        order = np.arange(self.n) if order is None else np.ascontiguousarray(order, dtype=np.int64)
        return block_covariance(self.sinv, self.gain, order)
