"""The local graph's compiled kernels (seeker.belief.local_kernel) against dense references:
numpy's dense inverse and solve, and conditioning by a dense re-solve in information form."""

import numpy as np
import pytest

from seeker.belief.local_kernel import (
    block_covariance,
    block_ldl,
    block_solve,
    information_blocks,
    woodbury_condition,
)


def _block_tridiagonal(rng, m, b):
    """(diag [m, b, b], lower [m-1, b, b], the dense SPD matrix they make)."""
    lower = rng.normal(size=(m - 1, b, b))
    diag = rng.normal(size=(m, b, b))
    diag = diag @ diag.transpose(0, 2, 1) + 4.0 * b * np.eye(b)
    dense = np.zeros((m * b, m * b))
    for k in range(m):
        dense[k * b : (k + 1) * b, k * b : (k + 1) * b] = diag[k]
        if k + 1 < m:
            dense[(k + 1) * b : (k + 2) * b, k * b : (k + 1) * b] = lower[k]
            dense[k * b : (k + 1) * b, (k + 1) * b : (k + 2) * b] = lower[k].T
    return diag, lower, dense


@pytest.mark.parametrize("m, b", [(1, 3), (2, 4), (6, 5), (15, 16)])
def test_block_kernels_equal_dense_inverse_and_solve(m, b):
    """Variances, one solve and the covariance in a permuted order equal numpy's dense inverse
    and solve; the covariance is symmetric to the bit."""
    rng = np.random.default_rng(10 * m + b)
    diag, lower, dense = _block_tridiagonal(rng, m, b)
    sigma = np.linalg.inv(dense)
    sinv, gain, var = block_ldl(diag, lower.reshape(max(m - 1, 0), b, b))
    np.testing.assert_allclose(var, np.diag(sigma), rtol=1e-10, atol=1e-14)
    rhs = rng.normal(size=m * b)
    np.testing.assert_allclose(block_solve(sinv, gain, rhs), np.linalg.solve(dense, rhs), rtol=1e-9, atol=1e-12)
    order = rng.permutation(m * b)[: max(1, m * b - 2)]  # a subset too: padding left out
    cov = block_covariance(sinv, gain, order)
    np.testing.assert_allclose(cov, sigma[np.ix_(order, order)], rtol=1e-10, atol=1e-14)
    assert np.array_equal(cov, cov.T)


def _dense_conditioned(sigma, mean, idx, vals, noise):
    """Posterior of N(mean, sigma) given unary factors N(x_idx | vals, noise), re-solved in
    information form."""
    info = np.linalg.inv(sigma)
    eta = info @ mean
    for i, v, r in zip(idx, vals, noise, strict=True):
        info[i, i] += 1.0 / r
        eta[i] += v / r
    cov = np.linalg.inv(info)
    return cov @ eta, np.diag(cov)


def test_woodbury_condition_equals_dense_resolve():
    """Each set's mean and variance equal a dense re-solve with its unary factors, sets of one
    length in one call, a node repeated within a set included."""
    rng = np.random.default_rng(7)
    n = 30
    a = rng.normal(size=(n, n))
    sigma = a @ a.T / n + 0.1 * np.eye(n)
    mean = rng.normal(size=n)
    idx = np.array([[0, 5, 9, 29], [3, 3, 17, 2], [11, 12, 13, 14]], dtype=np.int64)  # [B, H]
    vals = rng.normal(size=idx.shape)
    noise = rng.uniform(0.05, 0.5, size=idx.shape)
    mu, va = woodbury_condition(sigma, mean, np.diag(sigma).copy(), idx, vals, noise)
    assert mu.shape == va.shape == (3, n)
    for b in range(len(idx)):
        m_ref, v_ref = _dense_conditioned(sigma, mean, idx[b], vals[b], noise[b])
        np.testing.assert_allclose(mu[b], m_ref, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(va[b], v_ref, rtol=1e-9, atol=1e-12)


def test_woodbury_condition_rejects_a_system_that_is_not_positive_definite():
    """A negative noise variance that makes Sigma_SS + R indefinite is an error, not a NaN."""
    sigma = np.eye(3)
    with pytest.raises(ValueError, match="not positive definite"):
        woodbury_condition(sigma, np.zeros(3), np.ones(3), np.array([[1]], dtype=np.int64), np.zeros((1, 1)), np.array([[-2.0]]))


def test_information_blocks_equal_numpy_add_at_and_the_dense_matrix():
    """The banded blocks equal numpy.add.at's scatter of the same factors to the bit, and put
    together they are the dense information matrix (prior, repeated unary factors, links)."""
    rng = np.random.default_rng(11)
    n, block = 45, 8
    nb = -(-n // block)
    inv = np.ascontiguousarray(np.arange(n)[::-1])  # a banded ordering: links stay within a block of each other
    e = np.array([(i, j) for i in range(n) for j in range(i + 1, min(n, i + 4)) if rng.random() < 0.7], dtype=np.int64)
    link_var = rng.uniform(0.1, 2.0, len(e))
    unary_idx = rng.integers(0, n, 12)  # repeats included
    unary_mean, unary_var = rng.normal(size=12), rng.uniform(0.05, 1.0, 12)
    prior_idx = np.array([0, 7, 30], dtype=np.int64)
    prior_info, prior_eta = 1.0 / 3.0, 0.2 / 3.0
    diag_b, lower_b, eta = information_blocks(nb, block, inv, prior_idx, prior_info, prior_eta, unary_idx, unary_mean,
                                              unary_var, e[:, 0].copy(), e[:, 1].copy(), link_var)
    # numpy.add.at's formulation
    d_ref, l_ref = np.zeros((nb, block, block)), np.zeros((nb - 1, block, block))
    dv = np.zeros(n)
    dv[prior_idx] = prior_info
    eta_ref = np.zeros(nb * block)
    eta_ref[inv[prior_idx]] = prior_eta
    np.add.at(dv, unary_idx, 1.0 / unary_var)
    np.add.at(eta_ref, inv[unary_idx], unary_mean / unary_var)
    wl = 1.0 / link_var
    np.add.at(dv, e[:, 0], wl)
    np.add.at(dv, e[:, 1], wl)
    pa, pb = inv[e[:, 0]], inv[e[:, 1]]
    hi, lo = np.maximum(pa, pb), np.minimum(pa, pb)
    same = hi // block == lo // block
    np.add.at(d_ref, (hi[same] // block, hi[same] % block, lo[same] % block), -wl[same])
    np.add.at(d_ref, (hi[same] // block, lo[same] % block, hi[same] % block), -wl[same])
    np.add.at(l_ref, (lo[~same] // block, hi[~same] % block, lo[~same] % block), -wl[~same])
    pd = np.ones(nb * block)
    pd[inv] = dv
    r = np.arange(nb * block)
    d_ref[r // block, r % block, r % block] += pd
    assert np.array_equal(diag_b, d_ref) and np.array_equal(lower_b, l_ref) and np.array_equal(eta, eta_ref)
    # the dense information matrix in the banded ordering, factor by factor
    dense = np.eye(nb * block)
    dense[inv, inv] = 0.0
    for i in prior_idx:
        dense[inv[i], inv[i]] += prior_info
    for i, v in zip(unary_idx, unary_var, strict=True):
        dense[inv[i], inv[i]] += 1.0 / v
    for (i, j), v in zip(e, link_var, strict=True):
        a, b = inv[i], inv[j]
        dense[a, a] += 1.0 / v
        dense[b, b] += 1.0 / v
        dense[a, b] -= 1.0 / v
        dense[b, a] -= 1.0 / v
    got = np.zeros_like(dense)
    for k in range(nb):
        got[k * block : (k + 1) * block, k * block : (k + 1) * block] = diag_b[k]
        if k + 1 < nb:
            got[(k + 1) * block : (k + 2) * block, k * block : (k + 1) * block] = lower_b[k]
            got[k * block : (k + 1) * block, (k + 1) * block : (k + 2) * block] = lower_b[k].T
    np.testing.assert_allclose(got, dense, rtol=1e-12, atol=1e-12)
