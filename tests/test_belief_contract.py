"""The SignalModel contract every model keeps: the same roadmaps accepted and rejected, absurd
input refused without NaN / inf / warnings, predict_global leaves the model's state alone, and a
planner's replan solves the local graph exactly once."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from _lidar import cast_scan

from seeker.belief import BeliefInputError, LocalRoadmap, make_model
from seeker.planner import PlanContext, make_planner
from seeker.world import WorldBelief, WorldConfig
from sim.geometry import occupancy_grid
from sim.layout import Layout

MODELS = ("fg", "gp", "gp_limited")


def grid(rows=5, cols=6, origin=(0.0, 0.0), p=None):
    ys, xs = np.mgrid[0:rows, 0:cols]
    pos = np.stack([xs.ravel(), ys.ravel()], 1).astype(float) + np.asarray(origin)
    p_occ = np.zeros(rows * cols) if p is None else p
    return LocalRoadmap(pos, p_occ, np.zeros((0, 2), int), center_m=pos.mean(0), shape=(rows, cols))


def fed(name, n=40, **params):
    m = make_model(name, **params)
    rng = np.random.default_rng(0)
    pos = np.cumsum(rng.normal(0, 0.4, (n, 2)), axis=0) + 2.0
    for t, p in enumerate(pos):
        m.add_measurement(p, 0.5 + 0.2 * np.sin(p[0]), float(t))
    return m


BAD_ROADMAPS = {
    "no nodes": lambda: LocalRoadmap(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2), int), np.zeros(2)),
    "p_occ": lambda: LocalRoadmap(np.zeros((2, 2)), np.array([0.2, 1.5]), np.zeros((0, 2), int), np.zeros(2)),
    "p_occ ": lambda: LocalRoadmap(np.zeros((2, 2)), np.array([-0.1, 0.5]), np.zeros((0, 2), int), np.zeros(2)),
    "shape": lambda: LocalRoadmap(np.zeros((6, 2)), np.zeros(6), np.zeros((0, 2), int), np.zeros(2), shape=(2, 2)),
    "beyond": lambda: LocalRoadmap(np.array([[0.0, 0.0], [2e6, 0.0]]), np.zeros(2), np.zeros((0, 2), int), np.zeros(2)),
}


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("bad", sorted(BAD_ROADMAPS))
def test_models_reject_the_same_roadmaps_and_stay_unchanged(name, bad):
    m = fed(name)
    rm = grid(origin=(0.0, 0.0))
    m.set_local_roadmap(rm)
    before = m.predict_local()
    with pytest.raises(BeliefInputError, match=bad.strip().split()[0]):
        m.set_local_roadmap(BAD_ROADMAPS[bad]())
    assert m.stats.rejected_inputs == 1
    np.testing.assert_array_equal(m.predict_local().mean, before.mean)
    with pytest.raises(BeliefInputError, match="robot_m"):
        m.set_local_roadmap(rm, robot_m=np.array([np.nan, 0.0]))


@pytest.mark.parametrize("name", MODELS)
def test_models_accept_the_same_roadmaps(name):
    m = fed(name)
    for rm in (grid(), grid(rows=1, cols=1), LocalRoadmap(np.array([[1.0, 1.0], [2.0, 1.0]]), np.array([0.0, 1.0]),
                                                          np.array([[0, 1]]), np.array([1.5, 1.0]))):
        m.set_local_roadmap(rm)
        p = m.predict_local()
        assert p.mean.shape == (len(rm.positions_m),) and np.all(np.isfinite(p.var)) and np.all(p.var > 0)


@pytest.mark.parametrize("name", MODELS)
def test_absurd_input_is_rejected_without_warnings(name):
    m = fed(name)
    m.set_local_roadmap(grid())
    ref = m.predict(np.array([[3.0, 3.0], [50.0, 50.0]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning (overflow, invalid value) on the way
        for pos, val, match in (([2e6, 0.0], 0.5, "position_m"), ([0.0, -1e7], 0.5, "position_m"),
                                ([1.0, 1.0], 1e300, "value"), ([1.0, 1.0], -1e7, "value")):
            with pytest.raises(BeliefInputError, match=match):
                m.add_measurement(np.array(pos), val, 0.0)
        with pytest.raises(BeliefInputError, match="query_m"):
            m.predict(np.array([[1e6 + 1.0, 0.0]]))
        with pytest.raises(BeliefInputError, match="query_m"):
            m.predict_global(np.array([[0.0, 3e8]]))
        with pytest.raises(BeliefInputError, match="hypothetical_m"):
            m.predict_local(np.array([[5e6, 0.0]]), np.array([0.5]))
        with pytest.raises(BeliefInputError, match="hypothetical_values"):
            m.predict(np.zeros((1, 2)), np.zeros((1, 2)), np.array([1e300]))
        with pytest.raises(BeliefInputError, match="values"):
            m.add_measurements(np.zeros((2, 2)), np.array([0.5, 1e300]))
        # the largest accepted inputs still give a finite posterior
        edge = m.predict(np.array([[1e6, -1e6]]), np.array([[1e6, 1e6]]), np.array([1e6]))
        assert np.all(np.isfinite(edge.mean)) and np.all(np.isfinite(edge.var))
    assert m.stats.rejected_inputs == 9
    after = m.predict(np.array([[3.0, 3.0], [50.0, 50.0]]))
    np.testing.assert_array_equal(after.mean, ref.mean)
    np.testing.assert_array_equal(after.var, ref.var)


@pytest.mark.parametrize("name", MODELS)
def test_predict_global_leaves_the_state_alone(name):
    m = fed(name)
    m.set_local_roadmap(grid())
    hyp, hv = np.array([[2.0, 2.0]]), np.array([0.9])
    local = m.predict_local(hyp, hv)
    solves = m.stats.local_solves
    hits = m.stats.cache_hits
    q = np.array([[1.0, 1.0], [3.0, 2.0], [30.0, 40.0]])
    g1 = m.predict_global(q)
    g2 = m.predict_global(q, hyp, hv)
    np.testing.assert_array_equal(m.predict_global(q).mean, g1.mean)
    assert m.stats.local_solves == solves
    again = m.predict_local(hyp, hv)  # still cached: the global queries did not touch the local graph
    np.testing.assert_array_equal(again.mean, local.mean)
    if name == "fg":
        assert m.stats.cache_hits == hits + 1
        assert not np.allclose(g1.mean, g2.mean)  # hypotheticals reach the global route too
    else:  # a GP has one belief: global = predict
        np.testing.assert_array_equal(g1.mean, m.predict(q).mean)


def _corridor_world():
    lay = Layout(
        footprint=dict(size_x_m=24.0, size_y_m=10.0),
        walls=[dict(start_m=(0.3, 4.0), end_m=(10.5, 4.0)), dict(start_m=(13.5, 4.0), end_m=(23.7, 4.0)),
               dict(start_m=(0.3, 6.5), end_m=(23.7, 6.5))],
    )
    truth = occupancy_grid(lay, 0.05)
    w = WorldBelief(WorldConfig(), np.array([12.0, 5.2]))
    for p in [(12.0, 5.2, 0.0), (8.0, 5.2, 0.0), (16.0, 5.2, 0.0)]:
        r, h, d = cast_scan(truth, np.array(p), n_rays=360, max_range_m=6.0)
        w.integrate(np.array(p), r, h, d)
    return w


def test_a_replan_solves_the_local_graph_once():
    w = _corridor_world()
    m = make_model("fg")
    for x in np.arange(6.0, 12.01, 0.3):
        m.add_measurement(np.array([x, 5.2]), 0.3 + 0.02 * x, 0.0)
    planner = make_planner("hierarchical")
    for k, pose in enumerate((np.array([12.0, 5.2, 0.0]), np.array([13.0, 5.0, 0.0]))):
        local = w.local_roadmap(pose[:2])
        m.set_local_roadmap(local, robot_m=pose[:2])
        assert m.stats.local_solves == k + 1  # one per new local roadmap
        ctx = PlanContext(time_s=0.0, pose=pose, world=w, model=m, local=local, incumbent=0.5,
                          time_remaining_s=600.0, rng=np.random.default_rng(0))
        calls = m.stats.predict_calls
        assert planner.plan(ctx) is not None
        assert m.stats.predict_calls > calls + 1  # the local and global policies asked
        assert m.stats.local_solves == k + 1  # and not one more local solve
        hits = m.stats.cache_hits
        m.predict_local()  # the base posterior is cached: a hit, no solve
        assert (m.stats.cache_hits, m.stats.local_solves) == (hits + 1, k + 1)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("seed", range(4))
def test_batched_local_prediction_equals_one_set_at_a_time(name, seed):
    """Random sets (repeats, permutations of one set, several on one node, none) answered in one
    ``predict_local_batch`` call agree with ``predict_local`` per set, on a fresh model each."""
    rng = np.random.default_rng(seed)
    rm = grid(rows=7, cols=8, origin=(rng.uniform(-1, 3), rng.uniform(-1, 3)), p=rng.uniform(0, 1, 56) * (rng.uniform(size=56) < 0.3))
    h = int(rng.integers(0, 7))
    n_sets = int(rng.integers(1, 10))
    hyp = rm.positions_m[rng.integers(0, 56, (n_sets, h))] + rng.normal(0, 0.2, (n_sets, h, 2))
    vals = rng.uniform(0, 1, (n_sets, h))
    if n_sets > 2 and h > 1:
        order = rng.permutation(h)
        hyp[2], vals[2] = hyp[0][order], vals[0][order]  # the same set in another order
        hyp[1], vals[1] = hyp[0], vals[0]  # and once more as it is
    one, batch = fed(name), fed(name)
    one.set_local_roadmap(rm)
    batch.set_local_roadmap(rm)
    got = batch.predict_local_batch(hyp, vals)
    assert got.mean.shape == got.var.shape == (n_sets, 56)
    for b in range(n_sets):
        ref = one.predict_local(hyp[b], vals[b])
        np.testing.assert_allclose(got.mean[b], ref.mean, atol=1e-10, rtol=0)
        np.testing.assert_allclose(got.var[b], ref.var, atol=1e-10, rtol=0)
    if name == "fg":  # the same cache: as many hits and misses as one set at a time
        assert (batch.stats.cache_hits, batch.stats.cache_misses) == (one.stats.cache_hits, one.stats.cache_misses)
        assert batch.stats.predict_calls == one.stats.predict_calls


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("seed", range(3))
def test_prediction_at_roadmap_nodes_equals_the_batch_at_their_positions(name, seed):
    """``predict_local_at_nodes(nodes, vals)`` answers what ``predict_local_batch`` answers with
    the hypotheticals at those nodes' positions (to the bit: the same nearest graph nodes, the same
    cache), on models fed alike, and the cache counts agree."""
    rng = np.random.default_rng(seed)
    rm = grid(rows=7, cols=8, origin=(rng.uniform(-1, 3), rng.uniform(-1, 3)), p=rng.uniform(0, 1, 56) * (rng.uniform(size=56) < 0.3))
    h, n_sets = int(rng.integers(0, 6)), int(rng.integers(1, 9))
    nodes = rng.integers(0, 56, (n_sets, h))
    vals = rng.uniform(0, 1, (n_sets, h))
    if n_sets > 1:
        nodes[-1], vals[-1] = nodes[0], vals[0]  # a repeated set: a cache hit for both
    by_node, by_pos = fed(name), fed(name)
    by_node.set_local_roadmap(rm)
    by_pos.set_local_roadmap(rm)
    got = by_node.predict_local_at_nodes(nodes, vals)
    ref = by_pos.predict_local_batch(rm.positions_m[nodes], vals)
    np.testing.assert_array_equal(got.mean, ref.mean)
    np.testing.assert_array_equal(got.var, ref.var)
    if name == "fg":
        assert (by_node.stats.cache_hits, by_node.stats.cache_misses) == (by_pos.stats.cache_hits, by_pos.stats.cache_misses)


@pytest.mark.parametrize("name", MODELS)
def test_prediction_at_roadmap_nodes_rejects_bad_input(name):
    m = fed(name)
    with pytest.raises(BeliefInputError, match="local roadmap"):
        m.predict_local_at_nodes(np.zeros((1, 1), dtype=int), np.zeros((1, 1)))
    m.set_local_roadmap(grid())
    n = len(grid().positions_m)
    before = m.predict_local()
    for nodes, vals, match in ((np.zeros(2, dtype=int), np.zeros(2), r"nodes must have shape \[B, H\]"),
                               (np.zeros((0, 1), dtype=int), np.zeros((0, 1)), "B >= 1"),
                               (np.zeros((1, 2)), np.zeros((1, 2)), "integer roadmap indices"),
                               (np.zeros((2, 3), dtype=int), np.zeros((2, 2)), "hypothetical_values shape"),
                               (np.array([[0, n]]), np.zeros((1, 2)), f"index the roadmap's {n} nodes"),
                               (np.array([[-1, 0]]), np.zeros((1, 2)), "index the roadmap"),
                               (np.zeros((1, 2), dtype=int), np.array([[0.5, np.nan]]), "hypothetical_values contains non-finite")):
        with pytest.raises(BeliefInputError, match=match):
            m.predict_local_at_nodes(nodes, vals)
    assert m.stats.rejected_inputs == 7
    np.testing.assert_array_equal(m.predict_local().mean, before.mean)


@pytest.mark.parametrize("name", MODELS)
def test_batched_local_prediction_rejects_bad_input(name):
    m = fed(name)
    with pytest.raises(BeliefInputError, match="local roadmap"):
        m.predict_local_batch(np.zeros((1, 1, 2)), np.zeros((1, 1)))
    m.set_local_roadmap(grid())
    before = m.predict_local()
    for hyp, vals, match in ((np.zeros((2, 2)), np.zeros(2), r"hypothetical_m must have shape \[B, H, 2\]"),
                             (np.zeros((0, 1, 2)), np.zeros((0, 1)), "B >= 1"),
                             (np.zeros((2, 3, 2)), np.zeros((2, 2)), "hypothetical_values shape"),
                             (np.full((1, 2, 2), np.nan), np.zeros((1, 2)), "hypothetical_m contains non-finite"),
                             (np.zeros((1, 2, 2)), np.array([[0.5, np.inf]]), "hypothetical_values contains non-finite")):
        with pytest.raises(BeliefInputError, match=match):
            m.predict_local_batch(hyp, vals)
    assert m.stats.rejected_inputs == 5
    np.testing.assert_array_equal(m.predict_local().mean, before.mean)
