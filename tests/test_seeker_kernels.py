"""The local graph's compiled kernels (seeker.belief.local_kernel) against dense references:
numpy's dense inverse and solve, and conditioning by a dense re-solve in information form."""

import numpy as np
import pytest
from _spd import block_tridiagonal

from seeker.belief.local_kernel import block_covariance, block_ldl, block_solve, woodbury_condition


@pytest.mark.parametrize("m, b", [(1, 3), (2, 4), (6, 5), (15, 16)])
def test_block_kernels_equal_dense_inverse_and_solve(m, b):
    """Variances, one solve and the covariance in a permuted order equal numpy's dense inverse
    and solve; the covariance is symmetric to the bit."""
    rng = np.random.default_rng(10 * m + b)
    diag, lower, dense = block_tridiagonal(rng, m, b)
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
