"""Factor-graph belief against independent references: dense Gaussians built here from the
paper's factor definitions, and gtsam batch solves with gtsam.Marginals."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from _spd import block_tridiagonal
from hypothesis import given, settings
from hypothesis import strategies as st

from seeker.belief import (
    BeliefInputError,
    FactorGraphConfig,
    LocalRoadmap,
    SignalModel,
    make_model,
)
from seeker.belief._linalg import BlockTridiagonal

TOL = 1e-8


# ---------------------------------------------------------------- independent references
def sig_dist(cfg, d):
    return cfg.eps_var + cfg.alpha_dist * np.asarray(d, float)


def global_factors(cfg, positions, values):
    """Node positions and factor lists per the paper's Algorithm 1 (new node after > d_min
    from the last node; otherwise the factor stacks on the last node)."""
    nodes, unary, links = [], [], []
    for p, v in zip(positions, values, strict=True):
        if not nodes or np.linalg.norm(p - nodes[-1]) > cfg.d_min_m:
            if nodes:
                links.append((len(nodes) - 1, len(nodes), float(sig_dist(cfg, np.linalg.norm(p - nodes[-1])))))
            nodes.append(np.array(p, float))
        unary.append((len(nodes) - 1, float(v), cfg.meas_var))
    unary.append((0, cfg.prior_mean, cfg.prior_var))
    return np.array(nodes), unary, links


def dense_gaussian(n, unary, links):
    """mean, covariance of a scalar linear-Gaussian graph: Lambda = A^T W A, eta = A^T W b."""
    rows, b, w = [], [], []
    for i, y, var in unary:
        a = np.zeros(n)
        a[i] = 1.0
        rows.append(a), b.append(y), w.append(1.0 / var)
    for i, j, var in links:
        a = np.zeros(n)
        a[i], a[j] = -1.0, 1.0
        rows.append(a), b.append(0.0), w.append(1.0 / var)
    A, b, W = np.array(rows), np.array(b), np.diag(w)
    lam = A.T @ W @ A
    cov = np.linalg.inv(lam)
    return cov @ (A.T @ W @ b), cov


def gtsam_batch(n, unary, links):
    """The same graph as gtsam JacobianFactors: batch solve + gtsam.Marginals."""
    g = gtsam.GaussianFactorGraph()
    for i, y, var in unary:
        g.add(gtsam.JacobianFactor(i, np.eye(1), np.array([y]), gtsam.noiseModel.Isotropic.Variance(1, var)))
    for i, j, var in links:
        g.add(gtsam.JacobianFactor(i, -np.eye(1), j, np.eye(1), np.zeros(1), gtsam.noiseModel.Isotropic.Variance(1, var)))
    sol = g.optimize()
    marg = gtsam.Marginals(g, sol)
    mean = np.array([sol.at(i)[0] for i in range(n)])
    var = np.array([marg.marginalCovariance(i)[0, 0] for i in range(n)])
    return mean, var


def grid_links(rm):
    """Every cell of a grid roadmap linked to its 8 neighbours (the signal graph: occupancy
    raises a link's variance, it never cuts it), from ``rm.shape`` alone."""
    rows, cols = rm.shape
    out = []
    for r in range(rows):
        for c in range(cols):
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                if 0 <= r + dr < rows and 0 <= c + dc < cols:
                    out.append((r * cols + c, (r + dr) * cols + c + dc))
    return out


def unanchored_nodes(n, links, anchored):
    """Nodes whose linked part (breadth-first over ``links``) holds no node of ``anchored``."""
    nbrs = [[] for _ in range(n)]
    for i, j, _ in links:
        nbrs[i].append(j), nbrs[j].append(i)
    seen, out = [False] * n, []
    for s in range(n):
        if seen[s]:
            continue
        part, todo, seen[s] = [], [s], True
        while todo:
            i = todo.pop()
            part.append(i)
            for j in nbrs[i]:
                if not seen[j]:
                    seen[j] = True
                    todo.append(j)
        if not set(part) & set(anchored):
            out += part
    return out


def local_factors(cfg, rm, gpos, gmean, gcov, hyp=None, hvals=None, links=None):
    """Algorithm 2 (+ Algorithm 3 hypotheticals) factors on a roadmap, built independently: no
    prior on every value (``local_prior="every_cell"``) or only on the values of a linked part
    without a global factor (``"unanchored"``); a hypothetical's variance is meas_var or (``hypothetical_variance="prior"``)
    the node's variance in the graph without hypotheticals. ``links`` [(i, j, var)] replace the
    roadmap's own (a subsampled graph's series links)."""
    n = len(rm.positions_m)
    unary = []
    if links is None:
        links = []
        for i, j in (rm.edges if rm.shape is None else grid_links(rm)):
            d = np.linalg.norm(rm.positions_m[i] - rm.positions_m[j])
            links.append((int(i), int(j), float(sig_dist(cfg, d) + cfg.alpha_occ * (rm.p_occ[i] + rm.p_occ[j]))))
    if len(gpos):
        near = np.argsort(np.linalg.norm(gpos - rm.center_m, axis=1), kind="stable")[: cfg.k_global]
        for g in near:
            dl = np.linalg.norm(rm.positions_m - gpos[g], axis=1)
            li = int(np.argmin(dl))
            unary.append((li, gmean[g], gcov[g, g] + float(sig_dist(cfg, dl[li]))))
    weak = range(n) if cfg.local_prior == "every_cell" else unanchored_nodes(n, links, [u[0] for u in unary])
    unary += [(i, cfg.prior_mean, cfg.local_prior_var) for i in weak]
    if hyp is not None:
        base_var = np.diag(dense_gaussian(n, unary, links)[1])
        for h, v in zip(hyp, hvals, strict=True):
            li = int(np.argmin(np.linalg.norm(rm.positions_m - h, axis=1)))
            unary.append((li, float(v), cfg.meas_var if cfg.hypothetical_variance == "measurement" else float(base_var[li])))
    return n, unary, links


def grid_roadmap(rows, cols, spacing, origin, p_occ=None, diag=False):
    ys, xs = np.mgrid[0:rows, 0:cols]
    pos = np.stack([origin[0] + xs.ravel() * spacing, origin[1] + ys.ravel() * spacing], axis=1)
    idx = np.arange(rows * cols).reshape(rows, cols)
    e = [np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1), np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1)]
    if diag:
        e.append(np.stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()], 1))
    p = np.zeros(rows * cols) if p_occ is None else p_occ
    return LocalRoadmap(pos, p, np.concatenate(e), center_m=pos.mean(0), shape=(rows, cols))


def stream(rng, n, step=0.4, start=(5.0, 5.0)):
    pos = np.cumsum(rng.normal(0, step, (n, 2)), axis=0) + np.asarray(start)
    vals = 0.5 + 0.3 * np.sin(pos[:, 0] / 3.0) * np.cos(pos[:, 1] / 4.0) + rng.normal(0, 0.02, n)
    return pos, vals


def fed_model(cfg, pos, vals):
    m = make_model("fg", config=cfg)
    for t, (p, v) in enumerate(zip(pos, vals, strict=True)):
        m.add_measurement(p, v, float(t))
    return m


# ---------------------------------------------------------------- global graph
def test_global_chain_equals_dense_and_isam2():
    rng = np.random.default_rng(1)
    cfg = FactorGraphConfig(gtsam_flush_every=7)
    pos, vals = stream(rng, 250, step=0.3)  # many steps < d_min: stacked factors
    m = fed_model(cfg, pos, vals)
    nodes, unary, links = global_factors(cfg, pos, vals)
    assert m.stats.n_nodes == len(nodes) < 250
    np.testing.assert_allclose(m.global_positions_m, nodes)
    mean, cov = dense_gaussian(len(nodes), unary, links)
    fast = m.global_posterior()
    np.testing.assert_allclose(fast.mean, mean, atol=TOL, rtol=0)
    np.testing.assert_allclose(fast.var, np.diag(cov), atol=TOL, rtol=0)
    gt = fed_model(cfg.model_copy(update={"backend": "gtsam"}), pos, vals).global_posterior()  # from ISAM2
    np.testing.assert_allclose(gt.mean, mean, atol=TOL, rtol=0)
    np.testing.assert_allclose(gt.var, np.diag(cov), atol=TOL, rtol=0)


def test_global_query_outside_roadmap_equals_dense_extension():
    rng = np.random.default_rng(2)
    cfg = FactorGraphConfig(query_k_global=3, kdtree_tail=8)
    pos, vals = stream(rng, 120, step=0.5)
    m = fed_model(cfg, pos, vals)
    nodes, unary, links = global_factors(cfg, pos, vals)
    n = len(nodes)
    queries = np.array([[4.0, 6.0], [8.0, 1.0], pos[50] + 0.1])
    hyp = np.array([pos[10] + 0.05, pos[60]])
    hv = np.array([0.9, 0.1])
    for use_h in (False, True):
        got = m.predict(queries, hyp if use_h else None, hv if use_h else None)
        for qi, q in enumerate(queries):
            # v_q is node n: weak prior + links to its 3 nearest global nodes.
            d = np.linalg.norm(nodes - q, axis=1)
            near = np.argsort(d)[:3]
            u = unary + [(n, cfg.prior_mean, cfg.prior_var)]
            lk = links + [(int(j), n, float(sig_dist(cfg, d[j]))) for j in near]
            if use_h:
                g_var = np.diag(dense_gaussian(n, unary, links)[1])
                for h, v in zip(hyp, hv, strict=True):
                    j = int(np.argmin(np.linalg.norm(nodes - h, axis=1)))
                    u.append((j, float(v), float(g_var[j])))  # default: the node's prior uncertainty
            mean, cov = dense_gaussian(n + 1, u, lk)
            assert got.mean[qi] == pytest.approx(mean[n], abs=TOL)
            assert got.var[qi] == pytest.approx(cov[n, n], abs=TOL)


# ---------------------------------------------------------------- local graph
def _local_stream():
    return stream(np.random.default_rng(3), 200, step=0.45, start=(3.0, 3.0))


@pytest.fixture(scope="module")
def local_setup():
    rng = np.random.default_rng(33)
    cfg = FactorGraphConfig(k_global=40, kdtree_tail=16)  # exercise KD-tree + brute-force tail
    pos, vals = _local_stream()
    m = fed_model(cfg, pos, vals)
    nodes, unary, links = global_factors(cfg, pos, vals)
    gmean, gcov = dense_gaussian(len(nodes), unary, links)
    p_occ = rng.uniform(0, 1, 11 * 9) * (rng.uniform(size=11 * 9) < 0.3)
    rm = grid_roadmap(11, 9, 0.7, origin=pos[-1] - 3.0, p_occ=p_occ, diag=True)
    m.set_local_roadmap(rm)
    return cfg, m, rm, nodes, gmean, gcov


def test_local_graph_equals_dense(local_setup):
    cfg, m, rm, nodes, gmean, gcov = local_setup
    n, unary, links = local_factors(cfg, rm, nodes, gmean, gcov)
    mean, cov = dense_gaussian(n, unary, links)
    got = m.predict_local()
    np.testing.assert_allclose(got.mean, mean, atol=TOL, rtol=0)
    np.testing.assert_allclose(got.var, np.diag(cov), atol=TOL, rtol=0)


def _with_hypothetical_variance(local_setup, hyp_var):
    """``local_setup`` with its model rebuilt for ``hyp_var`` (same data and roadmap) if it differs."""
    cfg, m, rm, nodes, gmean, gcov = local_setup
    if hyp_var != cfg.hypothetical_variance:
        cfg = cfg.model_copy(update={"hypothetical_variance": hyp_var})
        m = make_model("fg", config=cfg)
        m.add_measurements(*_local_stream())
        m.set_local_roadmap(rm)
    return cfg, m, rm, nodes, gmean, gcov


@pytest.mark.parametrize("hyp_var", ["prior", "measurement"])
def test_hypothetical_low_rank_equals_dense_and_gtsam(local_setup, hyp_var):
    cfg, m, rm, nodes, gmean, gcov = _with_hypothetical_variance(local_setup, hyp_var)
    rng = np.random.default_rng(4)
    hyp = rm.positions_m[rng.choice(len(rm.positions_m), 10)] + rng.normal(0, 0.1, (10, 2))
    hyp[1] = hyp[0] + 0.01  # two hypotheticals on one node
    hv = rng.uniform(0, 1, 10)
    got = m.predict_local(hyp, hv)
    n, unary, links = local_factors(cfg, rm, nodes, gmean, gcov, hyp, hv)
    mean, cov = dense_gaussian(n, unary, links)
    np.testing.assert_allclose(got.mean, mean, atol=TOL, rtol=0)
    np.testing.assert_allclose(got.var, np.diag(cov), atol=TOL, rtol=0)
    gm, gv = gtsam_batch(n, unary, links)
    np.testing.assert_allclose(got.mean, gm, atol=TOL, rtol=0)
    np.testing.assert_allclose(got.var, gv, atol=TOL, rtol=0)
    # A second set sharing some nodes with the first (reuses solved covariance columns).
    hyp2 = np.vstack([hyp[:4], rm.positions_m[[0, 50, 98]]])
    hv2 = rng.uniform(0, 1, 7)
    got2 = m.predict_local(hyp2, hv2)
    n, u2, l2 = local_factors(cfg, rm, nodes, gmean, gcov, hyp2, hv2)
    mean2, cov2 = dense_gaussian(n, u2, l2)
    np.testing.assert_allclose(got2.mean, mean2, atol=TOL, rtol=0)
    np.testing.assert_allclose(got2.var, np.diag(cov2), atol=TOL, rtol=0)
    # predict() inside the roadmap answers from the same conditioned local graph.
    q = rm.positions_m[[3, 40]] + 0.05
    pq = m.predict(q, hyp, hv)
    np.testing.assert_allclose(pq.mean, mean[[3, 40]], atol=TOL, rtol=0)


@pytest.mark.parametrize("hyp_var", ["prior", "measurement"])
def test_batched_hypotheticals_equal_dense(local_setup, hyp_var):
    """One ``predict_local_batch`` call: each set's posterior equals the dense Gaussian with that
    set's hypothetical factors (Algorithm 3 per set, independently of the others)."""
    cfg, m, rm, nodes, gmean, gcov = _with_hypothetical_variance(local_setup, hyp_var)
    rng = np.random.default_rng(8)
    n_sets, h = 5, 6
    hyp = rm.positions_m[rng.choice(len(rm.positions_m), (n_sets, h))] + rng.normal(0, 0.1, (n_sets, h, 2))
    hyp[3, 1] = hyp[3, 0] + 0.01  # two hypotheticals on one node
    hv = rng.uniform(0, 1, (n_sets, h))
    got = m.predict_local_batch(hyp, hv)
    for b in range(n_sets):
        n, unary, links = local_factors(cfg, rm, nodes, gmean, gcov, hyp[b], hv[b])
        mean, cov = dense_gaussian(n, unary, links)
        np.testing.assert_allclose(got.mean[b], mean, atol=TOL, rtol=0)
        np.testing.assert_allclose(got.var[b], np.diag(cov), atol=TOL, rtol=0)


def test_cache_hits_equal_fresh_solve_and_invalidation():
    rng = np.random.default_rng(5)
    cfg = FactorGraphConfig(k_global=30)
    pos, vals = stream(rng, 80)
    m = fed_model(cfg, pos, vals)
    rm = grid_roadmap(8, 8, 1.0, origin=pos[-1] - 3.5)
    m.set_local_roadmap(rm)
    hyp = rm.positions_m[[5, 17, 30]] + 0.1
    hv = np.array([0.2, 0.7, 0.4])
    first = m.predict_local(hyp, hv)
    h0, m0 = m.stats.cache_hits, m.stats.cache_misses
    again = m.predict_local(hyp[::-1].copy(), hv[::-1].copy())  # same set, other order
    assert (m.stats.cache_hits, m.stats.cache_misses) == (h0 + 1, m0)
    fresh = fed_model(cfg, pos, vals)
    fresh.set_local_roadmap(rm)
    ref = fresh.predict_local(hyp, hv)
    np.testing.assert_array_equal(again.mean, first.mean)
    np.testing.assert_allclose(again.mean, ref.mean, atol=1e-12)
    np.testing.assert_allclose(again.var, ref.var, atol=1e-12)
    # A new measurement empties the cache: the next query is a miss and sees the measurement.
    m.add_measurement(rm.positions_m[17], 0.95, 100.0)
    fresh.add_measurement(rm.positions_m[17], 0.95, 100.0)
    fresh.set_local_roadmap(rm)
    after = m.predict_local(hyp, hv)
    assert m.stats.cache_misses == m0 + 1
    np.testing.assert_allclose(after.mean, fresh.predict_local(hyp, hv).mean, atol=1e-12)
    assert not np.allclose(after.mean, first.mean)
    # A new roadmap empties it too.
    m.predict_local(hyp, hv)
    misses = m.stats.cache_misses
    m.set_local_roadmap(rm)
    m.predict_local(hyp, hv)
    assert m.stats.cache_misses == misses + 1


def test_wall_raises_variance_behind_it():
    cfg = FactorGraphConfig(k_global=50)
    rows, cols = 9, 15
    occ = np.zeros(rows * cols)
    occ.reshape(rows, cols)[:, 7] = 1.0  # a wall across the grid at column 7
    rm_open = grid_roadmap(rows, cols, 1.0, origin=(0.0, 0.0))
    rm_wall = grid_roadmap(rows, cols, 1.0, origin=(0.0, 0.0), p_occ=occ)
    results = []
    for rm in (rm_open, rm_wall):
        m = make_model("fg", config=cfg)
        for t, y in enumerate(np.linspace(0.0, 8.0, 30)):  # measured only west of the wall
            m.add_measurement(np.array([1.0 + (t % 3), y]), 0.6, float(t))
        m.set_local_roadmap(rm)
        results.append(m.predict_local().var.reshape(rows, cols))
    open_var, wall_var = results
    # Behind the wall (east) the variance is clearly higher; in the measured strip it is not.
    assert np.all(wall_var[:, 8:] > 1.15 * open_var[:, 8:])
    np.testing.assert_allclose(wall_var[:, 1:4], open_var[:, 1:4], rtol=0.01)


def test_wall_variance_grows_smoothly_with_its_occupancy():
    """The signal links through a wall (the robot's lattice does not): the variance behind it
    rises steadily with the wall's p_occ, with no cliff to the weak local prior, and the wall's
    own cells keep a finite variance well below that prior."""
    cfg = FactorGraphConfig(k_global=50)
    rows, cols = 9, 15
    m = make_model("fg", config=cfg)
    for t, y in enumerate(np.linspace(0.0, 8.0, 30)):  # measured only west of the wall
        m.add_measurement(np.array([1.0 + (t % 3), y]), 0.6, float(t))
    behind, wall = [], []
    p_levels = np.linspace(0.0, 1.0, 21)
    for p in p_levels:
        occ = np.zeros((rows, cols))
        occ[:, 7] = p
        rm = grid_roadmap(rows, cols, 1.0, origin=(0.0, 0.0), p_occ=occ.ravel(), diag=True)
        # the robot's lattice: no edge into a cell it cannot enter (the wall, once p >= 0.5)
        walk = rm.edges[np.all(rm.p_occ[rm.edges] < 0.5, axis=1)]
        m.set_local_roadmap(LocalRoadmap(rm.positions_m, rm.p_occ, walk, rm.center_m, shape=rm.shape))
        var = m.predict_local().var.reshape(rows, cols)
        behind.append(var[4, 9])
        wall.append(var[:, 7].max())
    behind, wall = np.array(behind), np.array(wall)
    steps = np.diff(behind)
    assert np.all(steps > 0)  # monotone in p_occ
    assert steps.max() < 3.0 * steps.min()  # smooth: no step dominates (no cliff)
    assert behind[-1] > 1.5 * behind[0]
    assert behind[-1] < 0.2 * cfg.local_prior_var  # still informed by the measured side
    assert np.all(np.isfinite(wall)) and wall.max() < 0.2 * cfg.local_prior_var


def test_unanchored_local_prior_leaves_values_linked_to_data_without_prior():
    """local_prior="unanchored" (Algorithm 2 has no local prior): a chain of cells fed by one global node reads
    that node's mean everywhere (no pull to prior_mean, however many unmeasured cells) with the
    series variance of the links, in closed form; a cell no link joins to the data keeps the weak
    local prior exactly."""
    occ = np.array([0.0, 0.2, 1.0, 0.5, 0.5, 0.5, 0.5])
    pos = np.stack([np.arange(7) * 1.0 + 0.1, np.zeros(7)], axis=1)
    chain = LocalRoadmap(pos, occ, np.zeros((0, 2), int), center_m=np.zeros(2), shape=(1, 7))
    for backend in ("native", "gtsam"):
        cfg = FactorGraphConfig(k_global=1, backend=backend, local_prior="unanchored")
        m = make_model("fg", config=cfg)
        m.add_measurement(np.array([0.0, 0.0]), 0.9, 0.0)
        g = m.global_posterior()
        m.set_local_roadmap(chain)
        p = m.predict_local()
        link = sig_dist(cfg, 1.0) + cfg.alpha_occ * (occ[:-1] + occ[1:])
        var0 = g.var[0] + sig_dist(cfg, 0.1)
        np.testing.assert_allclose(p.mean, g.mean[0], atol=1e-12)
        np.testing.assert_allclose(p.var, var0 + np.concatenate([[0.0], np.cumsum(link)]), atol=1e-12)
    # the robot's lattice (no shape) joins cells 0-1 only: cells 2..6 are cut off from the data
    lattice = LocalRoadmap(pos, occ, np.array([[0, 1]]), center_m=np.zeros(2))
    m.set_local_roadmap(lattice)
    p = m.predict_local()
    np.testing.assert_allclose(p.mean[:2], g.mean[0], atol=1e-12)
    np.testing.assert_allclose(p.mean[2:], cfg.prior_mean, atol=1e-12)
    np.testing.assert_allclose(p.var[2:], cfg.local_prior_var, rtol=1e-12)


@pytest.mark.parametrize("subsample,local_prior", [(1, "every_cell"), (2, "every_cell"), (1, "unanchored")])
@pytest.mark.parametrize("hyp_var", ["prior", "measurement"])
def test_backends_native_and_gtsam_agree(subsample, local_prior, hyp_var):
    rng = np.random.default_rng(8)
    pos, vals = stream(rng, 300, step=0.4)
    occ = rng.uniform(0, 1, 9 * 11) * (rng.uniform(size=9 * 11) < 0.4)
    rm = grid_roadmap(9, 11, 0.8, origin=pos[-1] - 4.0, p_occ=occ, diag=True)
    hyp = rm.positions_m[rng.choice(len(rm.positions_m), 6)] + 0.1
    hv = rng.uniform(0, 1, 6)
    q = np.vstack([rm.positions_m[[0, 40]], pos[[10, 100]] + 0.3, [[40.0, 40.0]]])
    out = {}
    for backend in ("native", "gtsam"):
        cfg = FactorGraphConfig(k_global=60, backend=backend, gtsam_flush_every=16, local_subsample=subsample,
                                hypothetical_variance=hyp_var, local_prior=local_prior)
        m = fed_model(cfg, pos[:250], vals[:250])
        m.set_local_roadmap(rm, robot_m=pos[249])
        first = m.predict_local(hyp, hv)
        m.add_measurements(pos[250:], vals[250:])  # stale local graph, rebuilt on the next query
        out[backend] = (m.global_posterior(), first, m.predict_local(), m.predict_local(hyp, hv), m.predict(q, hyp, hv),
                        m.predict_global(q, hyp[:3], hv[:3]))
    for a, b in zip(out["native"], out["gtsam"], strict=True):
        np.testing.assert_allclose(a.mean, b.mean, atol=1e-9, rtol=0)
        np.testing.assert_allclose(a.var, b.var, atol=1e-9, rtol=0)


def test_subsampled_local_graph_equals_dense_series_links():
    rng = np.random.default_rng(6)
    cfg = FactorGraphConfig(k_global=20, local_subsample=2)
    pos, vals = stream(rng, 60)
    m = fed_model(cfg, pos, vals)
    occ = rng.uniform(0, 1, 7 * 9)
    rm = grid_roadmap(7, 9, 0.5, origin=pos[-1] - 2.0, p_occ=occ)
    m.set_local_roadmap(rm)
    # Reference: the kept 4 x 5 grid; a kept link is the series of the two original links.
    idx = np.arange(63).reshape(7, 9)
    kept = idx[::2, ::2]
    kpos = rm.positions_m[kept.ravel()]
    klinks = []
    pos_of = {int(g): k for k, g in enumerate(kept.ravel())}

    def series(chain):
        return sum(
            float(sig_dist(cfg, np.linalg.norm(rm.positions_m[a] - rm.positions_m[b])) + cfg.alpha_occ * (occ[a] + occ[b]))
            for a, b in zip(chain[:-1], chain[1:], strict=True)
        )

    for r in range(0, 7, 2):
        for c in range(0, 9, 2):
            if c + 2 < 9:
                klinks.append((pos_of[idx[r, c]], pos_of[idx[r, c + 2]], series(idx[r, c : c + 3])))
            if r + 2 < 7:
                klinks.append((pos_of[idx[r, c]], pos_of[idx[r + 2, c]], series(idx[r : r + 3, c])))
    sub = LocalRoadmap(kpos, occ[kept.ravel()], np.zeros((0, 2), int), center_m=rm.center_m)
    nodes, unary, links = global_factors(cfg, pos, vals)
    gmean, gcov = dense_gaussian(len(nodes), unary, links)
    n, u, _ = local_factors(cfg, sub, nodes, gmean, gcov, links=klinks)
    mean, cov = dense_gaussian(n, u, klinks)
    rr, cc = np.divmod(np.arange(63), 9)
    nearest = (rr // 2) * 5 + cc // 2  # documented: grid node (r, c) reads kept node (r//2, c//2)
    got = m.predict_local()
    np.testing.assert_allclose(got.mean, mean[nearest], atol=TOL, rtol=0)
    np.testing.assert_allclose(got.var, np.diag(cov)[nearest], atol=TOL, rtol=0)


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(2, 40),
    seed=st.integers(0, 10_000),
    edge_p=st.floats(0.0, 0.5),
    n_hyp=st.integers(0, 6),
    local_prior=st.sampled_from(["every_cell", "unanchored"]),
)
def test_property_random_graphs_fast_path_equals_dense(n, seed, edge_p, n_hyp, local_prior):
    """Arbitrary (non-grid, possibly disconnected) roadmaps through the RCM/block solver."""
    rng = np.random.default_rng(seed)
    cfg = FactorGraphConfig(k_global=5, local_snap_m=100.0, local_prior=local_prior)
    pts = rng.uniform(0, 6, (n, 2))
    pairs = np.array([(i, j) for i in range(n) for j in range(i + 1, n) if rng.uniform() < edge_p], int).reshape(-1, 2)
    rm = LocalRoadmap(pts, rng.uniform(0, 1, n), pairs, center_m=np.array([3.0, 3.0]))
    pos, vals = stream(rng, 15, step=0.6, start=(3.0, 3.0))
    m = fed_model(cfg, pos, vals)
    m.set_local_roadmap(rm)
    hyp = rng.uniform(0, 6, (n_hyp, 2))
    hv = rng.uniform(0, 1, n_hyp)
    got = m.predict_local(hyp, hv)
    nodes, unary, links = global_factors(cfg, pos, vals)
    gmean, gcov = dense_gaussian(len(nodes), unary, links)
    k, u, lk = local_factors(cfg, rm, nodes, gmean, gcov, hyp, hv)
    mean, cov = dense_gaussian(k, u, lk)
    np.testing.assert_allclose(got.mean, mean, atol=TOL, rtol=0)
    np.testing.assert_allclose(got.var, np.diag(cov), atol=TOL, rtol=0)


# ---------------------------------------------------------------- edges of the contract
def test_empty_model_predicts_prior_and_no_roadmap_uses_global():
    cfg = FactorGraphConfig()
    m = make_model("fg", config=cfg)
    assert isinstance(m, SignalModel)
    p = m.predict(np.array([[1.0, 2.0], [30.0, 4.0]]))
    np.testing.assert_array_equal(p.mean, [cfg.prior_mean] * 2)
    np.testing.assert_array_equal(p.var, [cfg.prior_var] * 2)
    with pytest.raises(BeliefInputError, match="roadmap"):
        m.predict_local()
    rm = grid_roadmap(4, 4, 1.0, origin=(0.0, 0.0))
    m.set_local_roadmap(rm)  # no data at all: every local value is its weak prior
    lp = m.predict_local()
    np.testing.assert_allclose(lp.mean, cfg.prior_mean, atol=1e-12)
    n, u, lk = local_factors(cfg, rm, np.zeros((0, 2)), None, None)
    np.testing.assert_allclose(lp.var, np.diag(dense_gaussian(n, u, lk)[1]), atol=TOL)
    lone = LocalRoadmap(rm.positions_m, rm.p_occ, np.zeros((0, 2), int), rm.center_m)
    m.set_local_roadmap(lone)  # no links: each value is exactly its weak prior
    np.testing.assert_allclose(m.predict_local().var, cfg.local_prior_var, rtol=1e-12)
    m.add_measurement(np.array([1.0, 1.0]), 0.9, 0.0)
    m.set_local_roadmap(None)
    g = m.predict(np.array([[1.0, 1.2]]))
    # one global node g (prior + measurement), the query linked to it:
    var_g = 1.0 / (1.0 / cfg.prior_var + 1.0 / cfg.meas_var)
    mean_g = var_g * (cfg.prior_mean / cfg.prior_var + 0.9 / cfg.meas_var)
    c = var_g + sig_dist(cfg, 0.2)
    prec = 1.0 / cfg.prior_var + 1.0 / c
    assert g.var[0] == pytest.approx(1.0 / prec, abs=1e-12)
    assert g.mean[0] == pytest.approx((cfg.prior_mean / cfg.prior_var + mean_g / c) / prec, abs=1e-12)


@pytest.mark.parametrize(
    "pos,val,t,match",
    [
        ([np.nan, 1.0], 0.5, 0.0, "position_m"),
        ([1.0, np.inf], 0.5, 0.0, "position_m"),
        ([1.0, 1.0], np.nan, 0.0, "value"),
        ([1.0, 1.0], np.inf, 0.0, "value"),
        ([1.0, 1.0], 0.5, np.nan, "time_s"),
        ([1.0, 1.0, 1.0], 0.5, 0.0, "position_m"),
    ],
)
def test_bad_measurement_rejected_model_unchanged(pos, val, t, match):
    rng = np.random.default_rng(7)
    p, v = stream(rng, 30)
    m = fed_model(FactorGraphConfig(k_global=10), p, v)
    rm = grid_roadmap(5, 5, 1.0, origin=p[-1] - 2.0)
    m.set_local_roadmap(rm)
    before = m.predict_local()
    before_g = m.predict(np.array([[40.0, 40.0]]))
    stats_before = {k: val for k, val in vars(m.stats).items() if k not in ("rejected_inputs", "extra")}
    with pytest.raises(BeliefInputError, match=match):
        m.add_measurement(np.array(pos), val, t)
    stats_after = {k: val for k, val in vars(m.stats).items() if k not in ("rejected_inputs", "extra")}
    # predict() calls above change counters; compare the model state, not our own calls.
    assert stats_after == stats_before
    assert m.stats.rejected_inputs == 1
    np.testing.assert_array_equal(m.predict_local().mean, before.mean)
    np.testing.assert_array_equal(m.predict(np.array([[40.0, 40.0]])).var, before_g.var)


def test_bad_hypotheticals_and_queries_rejected():
    m = make_model("fg")
    m.add_measurement(np.array([0.0, 0.0]), 0.5, 0.0)
    with pytest.raises(BeliefInputError, match="hypothetical_values"):
        m.predict(np.zeros((1, 2)), np.zeros((2, 2)), np.array([0.1, np.nan]))
    with pytest.raises(BeliefInputError, match="hypothetical_m"):
        m.predict(np.zeros((1, 2)), np.array([[0.0, np.inf]]), np.array([0.1]))
    with pytest.raises(BeliefInputError, match="query_m"):
        m.predict(np.array([[np.nan, 0.0]]))
    with pytest.raises(BeliefInputError, match="together"):
        m.predict(np.zeros((1, 2)), np.zeros((1, 2)), None)
    with pytest.raises(BeliefInputError, match="p_occ"):
        m.set_local_roadmap(LocalRoadmap(np.zeros((1, 2)), np.array([1.5]), np.zeros((0, 2), int), np.zeros(2)))


def test_configs_are_frozen_and_strict():
    from pydantic import ValidationError

    cfg = FactorGraphConfig()
    assert (cfg.meas_var, cfg.alpha_dist, cfg.alpha_occ, cfg.d_min_m, cfg.k_global) == (0.01, 0.1, 0.5, 0.25, 200)
    with pytest.raises(ValidationError):
        FactorGraphConfig(meas_vra=0.1)
    with pytest.raises(ValidationError):
        cfg.meas_var = 0.2
    with pytest.raises(ValueError, match="unknown signal model"):
        make_model("kriging")
    assert make_model("fg", k_global=100).config.k_global == 100


@pytest.mark.parametrize("m, b", [(1, 4), (2, 3), (5, 4), (15, 16)])
def test_block_tridiagonal_covariance_equals_dense_inverse(m, b):
    """The banded solver's whole covariance (a forward pass that skips the still-zero columns)
    equals the dense inverse of the information matrix, and its diagonal the selected inversion's
    variances."""
    rng = np.random.default_rng(m * 100 + b)
    diag, lower, dense = block_tridiagonal(rng, m, b)
    bt = BlockTridiagonal(diag, lower, rng.normal(size=m * b))
    sigma = np.linalg.inv(dense)
    np.testing.assert_allclose(bt.covariance(), sigma, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(bt.var, np.diag(sigma), rtol=1e-10, atol=1e-13)
