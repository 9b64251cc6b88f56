"""The global graph's k-nearest search against a brute-force stable sort over every point."""

from __future__ import annotations

import numpy as np
import pytest

from seeker.belief.arrays import GrowingKNN, farther_than


def brute(pts, q, k):
    d = np.sqrt(np.sum((q[:, None, :] - pts[None, :, :]) ** 2, axis=2))
    order = np.argsort(d, axis=1, kind="stable")[:, :k]
    return np.take_along_axis(d, order, 1), order


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("ties", [False, True])
def test_growing_knn_equals_brute_force_as_it_grows(seed, ties):
    """Queries between inserts (tree + tail, tails longer and shorter than k) give the same
    neighbours as a brute-force search; with points on a lattice (many equal distances) the
    nearer index wins a tie as in a stable sort over the tree's answers then the tail."""
    rng = np.random.default_rng(seed)
    pts = rng.integers(0, 6, (400, 2)).astype(float) if ties else np.cumsum(rng.normal(0, 0.4, (400, 2)), axis=0)
    knn = GrowingKNN(tail_max=37)
    for n in (1, 3, 20, 38, 39, 120, 400):
        q = pts[rng.integers(0, n, 15)] + (0.0 if ties else rng.normal(0, 0.3, (15, 2)))
        for k in (1, 4, 50):
            d, i = knn.query(pts[:n], q, k)
            if ties and n <= knn.tail_max:  # no tree yet: ties go to the lower index
                np.testing.assert_array_equal(i, brute(pts[:n], q, k)[1])
            elif ties:  # equal distances may come from the tree in any order: compare distances
                np.testing.assert_allclose(d, brute(pts[:n], q, k)[0], rtol=0, atol=1e-12)
                np.testing.assert_allclose(np.linalg.norm(pts[:n][i] - q[:, None], axis=2), d, rtol=0, atol=1e-12)
            else:
                bd, bi = brute(pts[:n], q, k)
                np.testing.assert_array_equal(i, bi)
                np.testing.assert_allclose(d, bd, rtol=0, atol=1e-12)


def test_farther_than_equals_the_nearest_distance_compared_with_the_radius():
    """``farther_than`` equals ``GrowingKNN.query``'s nearest distance >= r for every query (tree
    and tail alike), for queries exactly r from a point (True: not nearer) and for none."""
    rng = np.random.default_rng(4)
    pts = 5.0 * np.round(rng.uniform(0, 30, size=(700, 2)))  # a 5 m lattice: a point 2 m from one is 3 m from the next
    pts = np.vstack([pts, rng.uniform(-3, 160, size=(300, 2))])  # and points anywhere
    r = 2.0
    q = np.vstack([rng.uniform(-5, 165, size=(2000, 2)), pts[:50] + [r, 0.0], pts[50:60] + [0.0, 1.5]])
    assert farther_than(np.zeros((0, 2)), q, r).all()
    for n in (1, 5, 300, 1000):
        got = farther_than(pts[:n], q, r)
        ref = GrowingKNN(256).query(pts[:n], q, 1)[0][:, 0] >= r
        assert np.array_equal(got, ref)
        assert 0 < got.sum() < len(got) or n < 300
    assert farther_than(pts[:700], q[2000:2050], r).all()  # exactly r away counts as beyond
    assert not farther_than(pts[:700], q[2050:], r).any()
