"""GP baselines against scikit-learn's GaussianProcessRegressor with the same fixed kernel."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from seeker.belief import BeliefInputError, GPConfig, LocalRoadmap, SignalModel, make_model

TOL = 1e-6


def sk_predict(cfg, x, y, alpha, q):
    kern = ConstantKernel(cfg.signal_var, constant_value_bounds="fixed") * RBF(cfg.length_scale_m, length_scale_bounds="fixed")
    gp = GaussianProcessRegressor(kern, alpha=alpha, optimizer=None, normalize_y=False)
    gp.fit(x, y - cfg.prior_mean)
    mean, std = gp.predict(q, return_std=True)
    return mean + cfg.prior_mean, std**2


def thinned(cfg, pos, vals):
    """The documented d_min rule: a point only after moving > d_min from the last point; closer
    measurements are dropped (the paper) or averaged into it (noise / count)."""
    pts, sums, cnt = [], [], []
    for p, v in zip(pos, vals, strict=True):
        if not pts or np.linalg.norm(p - pts[-1]) > cfg.d_min_m:
            pts.append(p), sums.append(v), cnt.append(1)
        elif cfg.d_min_rule == "average":
            sums[-1] += v
            cnt[-1] += 1
    cnt = np.array(cnt, float)
    return np.array(pts), np.array(sums) / cnt, cfg.noise_var / cnt


def stream(rng, n, step=0.35):
    pos = np.cumsum(rng.normal(0, step, (n, 2)), axis=0) + 10.0
    vals = 0.5 + 0.3 * np.sin(pos[:, 0] / 3.0) + rng.normal(0, 0.02, n)
    return pos, vals


@pytest.mark.parametrize("rule", ["drop", "average"])
@pytest.mark.parametrize("batch", [False, True])
def test_gp_equals_sklearn(batch, rule):
    rng = np.random.default_rng(0)
    cfg = GPConfig(d_min_rule=rule)
    pos, vals = stream(rng, 150)
    m = make_model("gp", config=cfg)
    assert isinstance(m, SignalModel)
    if batch:
        m.add_measurements(pos, vals)
    else:
        for t, (p, v) in enumerate(zip(pos, vals, strict=True)):
            m.add_measurement(p, v, float(t))
    x, y, alpha = thinned(cfg, pos, vals)
    assert len(x) < len(pos)
    assert m.stats.n_nodes == len(x) and m.stats.n_measurements == len(pos)
    q = rng.uniform(5, 15, (40, 2))
    got = m.predict(q)
    mean, var = sk_predict(cfg, x, y, alpha, q)
    np.testing.assert_allclose(got.mean, mean, atol=TOL, rtol=0)
    np.testing.assert_allclose(got.var, var, atol=TOL, rtol=0)
    # hypotheticals are extra observations with noise_var each
    hyp = rng.uniform(5, 15, (10, 2))
    hv = rng.uniform(0, 1, 10)
    got = m.predict(q, hyp, hv)
    mean, var = sk_predict(cfg, np.vstack([x, hyp]), np.concatenate([y, hv]), np.concatenate([alpha, np.full(10, cfg.noise_var)]), q)
    np.testing.assert_allclose(got.mean, mean, atol=TOL, rtol=0)
    np.testing.assert_allclose(got.var, var, atol=TOL, rtol=0)


def test_gp_limited_uses_exactly_k_nearest():
    rng = np.random.default_rng(1)
    m = make_model("gp_limited", limit_k=25)
    cfg = m.config
    pos, vals = stream(rng, 200, step=0.6)
    for t, (p, v) in enumerate(zip(pos, vals, strict=True)):
        m.add_measurement(p, v, float(t))
    x, y, alpha = thinned(cfg, pos, vals)
    centre = np.array([9.0, 11.0])
    grid = np.stack(np.meshgrid(np.arange(5.0), np.arange(4.0)), -1).reshape(-1, 2) + centre - 2.0
    rm = LocalRoadmap(grid, np.zeros(len(grid)), np.zeros((0, 2), int), center_m=centre)
    robot = centre + np.array([1.4, -0.6])  # the robot, off the lattice centre
    m.set_local_roadmap(rm, robot_m=robot)
    near = np.argsort(np.linalg.norm(x - robot, axis=1))[:25]
    assert not np.array_equal(np.sort(near), np.sort(np.argsort(np.linalg.norm(x - centre, axis=1))[:25]))
    np.testing.assert_array_equal(m.active_indices(), np.sort(near))
    hyp, hv = grid[[2, 7]], np.array([0.3, 0.8])
    got = m.predict_local(hyp, hv)
    mean, var = sk_predict(cfg, np.vstack([x[near], hyp]), np.concatenate([y[near], hv]), np.concatenate([alpha[near], [cfg.noise_var] * 2]), grid)
    np.testing.assert_allclose(got.mean, mean, atol=TOL, rtol=0)
    np.testing.assert_allclose(got.var, var, atol=TOL, rtol=0)
    # without the robot's position the neighbourhood is centred on the last measurement
    m.set_local_roadmap(rm)
    near = np.argsort(np.linalg.norm(x - pos[-1], axis=1))[:25]
    np.testing.assert_array_equal(m.active_indices(), np.sort(near))


@pytest.mark.parametrize("name", ["gp", "gp_limited"])
def test_gp_batched_local_prediction_equals_sklearn(name):
    """Each set of one ``predict_local_batch`` call is the GP with that set's hypotheticals as
    extra observations (noise_var each), fitted by scikit-learn on its own."""
    rng = np.random.default_rng(3)
    m = make_model(name, **({"limit_k": 30} if name == "gp_limited" else {}))
    cfg = m.config
    pos, vals = stream(rng, 120, step=0.5)
    for t, (p, v) in enumerate(zip(pos, vals, strict=True)):
        m.add_measurement(p, v, float(t))
    x, y, alpha = thinned(cfg, pos, vals)
    centre = pos[-1]
    nodes = np.stack(np.meshgrid(np.arange(6.0), np.arange(5.0)), -1).reshape(-1, 2) + centre - 2.5
    m.set_local_roadmap(LocalRoadmap(nodes, np.zeros(len(nodes)), np.zeros((0, 2), int), center_m=centre), robot_m=centre)
    use = np.argsort(np.linalg.norm(x - centre, axis=1))[:30] if name == "gp_limited" else np.arange(len(x))
    hyp = nodes[rng.integers(0, len(nodes), (4, 3))] + rng.normal(0, 0.1, (4, 3, 2))
    hv = rng.uniform(0, 1, (4, 3))
    got = m.predict_local_batch(hyp, hv)
    for b in range(4):
        mean, var = sk_predict(cfg, np.vstack([x[use], hyp[b]]), np.concatenate([y[use], hv[b]]),
                               np.concatenate([alpha[use], np.full(3, cfg.noise_var)]), nodes)
        np.testing.assert_allclose(got.mean[b], mean, atol=TOL, rtol=0)
        np.testing.assert_allclose(got.var[b], var, atol=TOL, rtol=0)


def test_gp_empty_prior_and_bad_input_leaves_model_unchanged():
    m = make_model("gp")
    p = m.predict(np.array([[0.0, 0.0]]))
    assert p.mean[0] == m.config.prior_mean and p.var[0] == m.config.signal_var
    m.add_measurement(np.array([1.0, 2.0]), 0.7, 0.0)
    before = m.predict(np.array([[1.5, 2.0]]))
    n_before = (m.stats.n_measurements, m.stats.n_nodes)
    for pos, val in (([np.nan, 0.0], 0.5), ([5.0, 5.0], np.inf)):
        with pytest.raises(BeliefInputError):
            m.add_measurement(np.array(pos), val, 1.0)
    assert (m.stats.n_measurements, m.stats.n_nodes) == n_before
    assert m.stats.rejected_inputs == 2
    after = m.predict(np.array([[1.5, 2.0]]))
    assert (after.mean[0], after.var[0]) == (before.mean[0], before.var[0])
    with pytest.raises(BeliefInputError, match="roadmap"):
        m.predict_local()
    with pytest.raises(ValueError, match="contradicts"):
        make_model("gp", limit_k=10)


def test_growing_cholesky_equals_numpy_across_merges():
    """Row-by-row growth with a tiny block (several merges into the frozen factor) against
    numpy's Cholesky of the whole matrix; the solves against dense triangular solves."""
    from seeker.belief.cholesky import GrowingCholesky

    rng = np.random.default_rng(3)
    x = rng.uniform(0, 10, (23, 2))
    k = np.exp(-0.5 * np.sum((x[:, None] - x[None]) ** 2, axis=2) / 4.0) + 0.05 * np.eye(23)
    ch = GrowingCholesky(block=4)
    for i in range(23):
        ch.append(k[:i, i], k[i, i])
        np.testing.assert_allclose(ch.dense(), np.linalg.cholesky(k[: i + 1, : i + 1]), atol=1e-12)
    low = np.linalg.cholesky(k)
    rhs = rng.normal(size=(23, 3))
    np.testing.assert_allclose(ch.solve_lower(rhs), np.linalg.solve(low, rhs), atol=1e-10)
    np.testing.assert_allclose(ch.solve_upper(rhs), np.linalg.solve(low.T, rhs), atol=1e-10)
    for n_rows in (22, 20):  # the last row in the tail, then right after a merge
        ch = GrowingCholesky(block=4)
        for i in range(n_rows):
            ch.append(k[:i, i], k[i, i])
        k2 = k[:n_rows, :n_rows].copy()
        k2[-1, -1] += 0.3
        ch.set_last_diagonal(k2[-1, -1])
        np.testing.assert_allclose(ch.dense(), np.linalg.cholesky(k2), atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        GrowingCholesky().append(np.zeros(0), -1.0)
