"""The local graph's compiled loops (numba, internal): block LDL^T of a block-tridiagonal
information matrix with its marginal variances, its whole covariance, and the exact low-rank
(Woodbury) conditioning of a solved posterior on B sets of hypothetical unary factors.

Why compiled: a local graph is 15 blocks of 16 x 16; numpy's per-call cost on such small blocks
(a few dozen products and inversions per graph, a handful of array passes per conditioning)
was most of the work. The covariance recursion writes only the upper block triangle and mirrors
it, so the covariance is symmetric to the bit and costs half the products of a solve of the
identity. Results equal the numpy formulation up to round-off (another summation order, a
Cholesky instead of an inverse for the small H x H systems); the tests compare them with dense
inverses. Compiled once per machine (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def block_ldl(diag, lower):  # pragma: no cover - compiled
    """Block LDL^T of the SPD block-tridiagonal matrix with diagonal blocks ``diag`` [m, b, b] and
    ``lower[k] = Lambda[block k+1, block k]`` [m-1, b, b]: (S_k^-1 [m, b, b] (symmetrised),
    G_k = S_k^-1 lower[k]^T [m-1, b, b], marginal variances [m*b] by block selected inversion
    Sigma_kk = S_k^-1 + G_k Sigma_{k+1,k+1} G_k^T)."""
    m, b, _ = diag.shape
    sinv = np.empty((m, b, b))
    gain = np.empty((max(m - 1, 0), b, b))
    for k in range(m):
        s = diag[k].copy()
        if k > 0:
            s -= lower[k - 1] @ gain[k - 1]
        si = np.linalg.inv(s)
        sinv[k] = 0.5 * (si + si.T)
        if k + 1 < m:
            gain[k] = sinv[k] @ np.ascontiguousarray(lower[k].T)
    var = np.empty(m * b)
    sig = sinv[m - 1].copy()
    for i in range(b):
        var[(m - 1) * b + i] = sig[i, i]
    for k in range(m - 2, -1, -1):
        g = gain[k]
        sig = sinv[k] + (g @ sig) @ np.ascontiguousarray(g.T)
        for i in range(b):
            var[k * b + i] = sig[i, i]
    return sinv, gain, var


@numba.njit(cache=True, nogil=True)
def block_solve(sinv, gain, rhs):  # pragma: no cover - compiled
    """``Lambda^-1 rhs`` for one right-hand side ``rhs`` [m*b] from ``block_ldl``'s factors:
    L z = rhs with L_{k,k-1} = G_{k-1}^T, then x_k = S_k^-1 z_k - G_k x_{k+1}."""
    m, b, _ = sinv.shape
    z = rhs.copy()
    for k in range(1, m):
        g = gain[k - 1]
        for i in range(b):
            s = 0.0
            for t in range(b):
                s += g[t, i] * z[(k - 1) * b + t]
            z[k * b + i] -= s
    x = np.empty(m * b)
    for k in range(m - 1, -1, -1):
        si = sinv[k]
        for i in range(b):
            s = 0.0
            for t in range(b):
                s += si[i, t] * z[k * b + t]
            if k + 1 < m:
                g = gain[k]
                for t in range(b):
                    s -= g[i, t] * x[(k + 1) * b + t]
            x[k * b + i] = s
    return x


@numba.njit(cache=True, nogil=True)
def block_covariance(sinv, gain, order):  # pragma: no cover - compiled
    """The covariance Sigma = Lambda^-1 in the order ``order`` [n] (out[i, j] = Sigma[order[i],
    order[j]]), from ``block_ldl``'s factors, by the backward recursion Sigma_{k,j} = -G_k
    Sigma_{k+1,j} (j > k), Sigma_kk = S_k^-1 - G_k Sigma_{k+1,k}; exactly symmetric."""
    m, b, _ = sinv.shape
    nt = m * b
    sig = np.zeros((nt, nt))
    a = (m - 1) * b
    sig[a:, a:] = sinv[m - 1]
    for k in range(m - 2, -1, -1):
        a0, a1 = k * b, (k + 1) * b
        g = gain[k]
        blk = -(g @ np.ascontiguousarray(sig[a1 : a1 + b, a1:]))  # [b, nt - a1] Sigma_{k, j > k}
        sig[a0:a1, a1:] = blk
        sig[a1:, a0:a1] = blk.T
        d = sinv[k] - g @ np.ascontiguousarray(blk[:, :b].T)  # Sigma_{k+1,k} = Sigma_{k,k+1}^T
        for r in range(b):
            for c in range(b):
                sig[a0 + r, a0 + c] = 0.5 * (d[r, c] + d[c, r])
    n = len(order)
    out = np.empty((n, n))
    for i in range(n):
        src = sig[order[i]]
        for j in range(n):
            out[i, j] = src[order[j]]
    return out


@numba.njit(cache=True, nogil=True)
def woodbury_condition(cov, mean, var, idx, vals, noise_var):  # pragma: no cover - compiled
    """Posterior mean, var [B, n] of B conditionings of the Gaussian (``mean``, ``var`` [n],
    symmetric covariance ``cov`` [n, n]) on the unary factors N(l_idx[b] | vals[b], noise_var[b])
    ([B, H] each): with K = Sigma_SS + R = L L^T (Cholesky) and W = L^-1 Sigma_S, mean +
    W^T L^-1 (vals - mean_S) and var - sum_h W_h^2. Raises ValueError if a K is not positive
    definite."""
    n_sets, h = idx.shape
    n = len(mean)
    mu = np.empty((n_sets, n))
    va = np.empty((n_sets, n))
    low = np.zeros((h, h))
    w = np.empty((h, n))
    u = np.empty(h)
    for bset in range(n_sets):
        ib = idx[bset]
        for i in range(h):  # Cholesky of K, row by row
            for j in range(i + 1):
                s = cov[ib[i], ib[j]]
                if i == j:
                    s += noise_var[bset, i]
                for t in range(j):
                    s -= low[i, t] * low[j, t]
                if i == j:
                    if not s > 0.0:
                        raise ValueError("hypothetical conditioning: Sigma_SS + R is not positive definite")
                    low[i, i] = np.sqrt(s)
                else:
                    low[i, j] = s / low[j, j]
        for i in range(h):  # W = L^-1 Sigma[idx, :], u = L^-1 innovation
            wi = w[i]
            wi[:] = cov[ib[i]]
            s = vals[bset, i] - mean[ib[i]]
            for t in range(i):
                lt = low[i, t]
                wt = w[t]
                for c in range(n):
                    wi[c] -= lt * wt[c]
                s -= lt * u[t]
            d = low[i, i]
            for c in range(n):
                wi[c] /= d
            u[i] = s / d
        m_out, v_out = mu[bset], va[bset]
        m_out[:] = mean
        v_out[:] = var
        for i in range(h):
            wi, ui = w[i], u[i]
            for c in range(n):
                m_out[c] += ui * wi[c]
                v_out[c] -= wi[c] * wi[c]
    return mu, va
