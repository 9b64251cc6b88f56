"""The paper's factor-graph signal belief (Signal Belief section, Algorithms 1-3): the model that
routes measurements and queries between the global graph (``global_chain``) and the local graph
(``local_graph``).

* Measurements go into the global chain (Algorithm 1); each one empties the hypothetical cache
  and makes the local graph stale: it is rebuilt (same roadmap) at the next local query.
* ``set_local_roadmap`` builds and solves the local graph once (Algorithm 2) from the k_g global
  nodes nearest the robot (``robot_m``, default the roadmap centre).
* Hypothetical measurements (Algorithm 3) are unary factors on the closest local value with
  variance ``hypothetical_variance`` (the node's variance before the hypotheticals, or meas_var);
  each set's posterior is cached (key: the sorted node indices and value bytes), so repeated
  sets are lookups. Returned arrays are read-only (shared with the cache).
* ``predict`` answers within local_snap_m of a roadmap node from the local graph, else through
  the global graph; ``predict_global`` always through the global graph (each query its own
  one-variable extension of the global chain) and never touches the local graph or its cache.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from seeker.belief.base import BeliefInputError, LocalRoadmap, ModelStats, Prediction
from seeker.belief.config import FactorGraphConfig
from seeker.belief.global_chain import GtsamChain, make_global_graph, predict_through_global
from seeker.belief.local_graph import BandedSolve, GtsamSolve, LocalFactors, assemble, make_solver
from seeker.belief.validation import (
    check_hypothetical_batch,
    check_hypothetical_inputs,
    check_measurement,
    check_node_batch,
    check_points,
    check_prediction_inputs,
    check_roadmap,
    check_stream,
    counted,
)


@dataclass
class _Local:
    """A solved local graph for the installed roadmap."""

    factors: LocalFactors
    solver: BandedSolve | GtsamSolve
    tree: cKDTree  # over the graph nodes
    full_tree: cKDTree  # over every roadmap node
    node_of: np.ndarray  # [n_roadmap] the graph node nearest each roadmap node (what lattice planners condition on)


class FactorGraphModel:
    """Global chain + local roadmap factor graph (the paper's signal belief)."""

    name = "fg"

    def __init__(self, config: FactorGraphConfig | None = None):
        self.config = config or FactorGraphConfig()
        self._global = make_global_graph(self.config)
        self._stats = ModelStats()
        self._stats.extra.update(local_nodes=0)
        self._roadmap: LocalRoadmap | None = None
        self._robot_m: np.ndarray | None = None
        self._local: _Local | None = None
        self._cache: OrderedDict = OrderedDict()

    # ------------------------------------------------------------------ global graph
    @property
    def global_positions_m(self) -> np.ndarray:
        """Global node positions [n, 2] (copy)."""
        return self._global.positions_m.copy()

    def add_measurement(self, position_m: np.ndarray, value: float, time_s: float) -> None:
        """Algorithm 1: add a measurement (``position_m`` [2] m, ``value`` model units, ``time_s``).
        Raises ``BeliefInputError`` on bad input, leaving the model unchanged."""
        with counted(self._stats):
            pos, v, _ = check_measurement(position_m, value, time_s)
        t0 = time.perf_counter()
        self._global.add(pos, v)
        self._stats.n_measurements += 1
        self._stats.n_nodes = self._global.n
        self._stats.solves += 1
        self._clear_cache()
        # The global posterior the local graph was built on changed (Algorithm 3: the cache is
        # emptied); the local graph is rebuilt at the next local query.
        self._local = None
        self._stats.update_time_s += time.perf_counter() - t0

    def add_measurements(self, positions_m: np.ndarray, values: np.ndarray, times_s: np.ndarray | None = None) -> None:
        """Add a stream (``positions_m`` [N, 2], ``values`` [N], ``times_s`` [N]) in order;
        all rows are validated first, so a bad row leaves the model unchanged."""
        with counted(self._stats):
            pts, vals, times = check_stream(positions_m, values, times_s)
        for p, v, t in zip(pts, vals, times, strict=True):
            self.add_measurement(p, v, t)

    def global_posterior(self, indices: np.ndarray | None = None) -> Prediction:
        """Posterior marginals of global nodes ``indices`` [k] (default all), from the backend."""
        idx = np.arange(self._global.n) if indices is None else np.asarray(indices, dtype=int)
        return Prediction(*self._global.posterior(idx))

    # ------------------------------------------------------------------ local graph
    def set_local_roadmap(self, roadmap: LocalRoadmap | None, robot_m: np.ndarray | None = None) -> None:
        """Algorithm 2: install a new local roadmap (``None`` removes it) and solve its graph once;
        the k_g global nodes nearest ``robot_m`` [2] (default ``roadmap.center_m``) feed it.
        Empties the cache. Raises ``BeliefInputError`` on a bad roadmap, leaving the model unchanged."""
        with counted(self._stats):
            check_roadmap(roadmap)
            robot = None if robot_m is None else check_points("robot_m", robot_m)[0]
            if roadmap is not None and self.config.local_subsample > 1 and roadmap.shape is None:
                raise BeliefInputError("local_subsample > 1 needs roadmap.shape (a row-major grid)")
        self._roadmap = roadmap
        self._robot_m = robot
        self._local = None
        self._clear_cache()
        if roadmap is not None:
            self._build_local()

    def _clear_cache(self):
        self._cache.clear()

    def _build_local(self):
        t0 = time.perf_counter()
        rm, c = self._roadmap, self.config
        robot = rm.center_m if self._robot_m is None else self._robot_m
        if self._global.n:
            gi = np.sort(self._global.nearest(np.asarray(robot, float).reshape(1, 2), c.k_global)[1][0])
        else:
            gi = np.zeros(0, dtype=int)
        g_mean, g_var = self._global.posterior(gi)
        lf, tree = assemble(c, rm, self._global.positions_m[gi], g_mean, g_var)
        solver = make_solver(c, lf)
        full_tree = tree if lf.full_map is None else cKDTree(rm.positions_m)
        # planners condition on the roadmap's own nodes: their nearest graph nodes in one query
        node_of = np.asarray(tree.query(rm.positions_m)[1], dtype=np.int64)
        self._local = _Local(lf, solver, tree, full_tree, node_of)
        self._cache[b""] = self._finish(solver.mean, solver.var)
        self._stats.local_solves += 1
        self._stats.solves += 1
        self._stats.extra["local_nodes"] = len(lf.nodes)
        self._stats.roadmap_time_s += time.perf_counter() - t0

    def _finish(self, mean: np.ndarray, var: np.ndarray, fresh: bool = False) -> Prediction:
        """Map graph-node arrays ([..., n]) to every roadmap node, read-only (cached and shared);
        ``fresh``: the arrays are the caller's own (not copied unless mapped)."""
        fm = self._local.factors.full_map
        if fm is not None:
            mean, var = mean[..., fm], var[..., fm]
        elif not fresh:
            mean, var = np.array(mean), np.array(var)
        mean.flags.writeable = False
        var.flags.writeable = False
        return Prediction(mean, var)

    def _ensure_local(self):
        if self._roadmap is not None and self._local is None:
            self._clear_cache()
            self._build_local()

    @staticmethod
    def _set_keys(idx: np.ndarray, vals: np.ndarray) -> list[bytes]:
        """Cache keys of hypothetical sets: per row of ``idx`` / ``vals`` [S, H] its nodes and
        values sorted, so the same set in another order is a hit."""
        order = np.lexsort((vals, idx), axis=1)
        row = np.arange(len(order))[:, None]
        s, h = idx.shape
        ib = idx[row, order].astype(np.int64).view(np.uint8).reshape(s, 8 * h)
        vb = np.ascontiguousarray(vals[row, order], dtype=np.float64).view(np.uint8).reshape(s, 8 * h)
        # each row's node bytes then value bytes, one bytes object per row (a void view's tolist)
        return np.concatenate((ib, vb), axis=1).view(np.dtype((np.void, 16 * h))).ravel().tolist()

    def _nearest_node(self, pts: np.ndarray) -> np.ndarray:
        """Nearest local graph node of each point # [B, H, 2] -> [B, H]."""
        b, h = pts.shape[:2]
        if h == 0:
            return np.zeros((b, 0), dtype=np.int64)
        return np.asarray(self._local.tree.query(pts.reshape(-1, 2))[1], dtype=np.int64).reshape(b, h)

    def _local_conditioned(self, node: np.ndarray, vals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Algorithm 3 on the local graph with the cache, for B sets at once (``node`` [B, H] the
        graph node of each hypothetical, ``vals`` [B, H]): the posterior per set, mean and var
        [B, n] (read-only), the sets not cached conditioned in one batch."""
        n_sets, h = vals.shape
        keys = [b""] * n_sets if h == 0 else self._set_keys(node, vals)
        cache = self._cache
        hits: dict[int, Prediction] = {}  # set -> its cached posterior
        miss: dict[bytes, list[int]] = {}  # key -> the sets asking for it, in order
        for b, key in enumerate(keys):
            hit = cache.get(key)
            if hit is not None:
                cache.move_to_end(key)
                hits[b] = hit
            else:
                miss.setdefault(key, []).append(b)
        self._stats.cache_hits += n_sets - len(miss)
        self._stats.cache_misses += len(miss)
        if not miss:
            return self._stacked([hits[b] for b in range(n_sets)])
        first = [sets[0] for sets in miss.values()]
        idx = node[first]
        solver = self._local.solver
        noise = solver.var[idx] if self.config.hypothetical_variance == "prior" else np.full(idx.shape, self.config.meas_var)
        done = self._finish(*solver.condition(idx, vals[first], noise), fresh=True)  # [M, n] each
        size = self.config.cache_size
        rows: list[Prediction | None] = [None] * n_sets
        for r, (key, sets) in enumerate(miss.items()):
            pred = Prediction(done.mean[r], done.var[r])
            for b in sets:
                rows[b] = pred
            cache[key] = pred
            if len(cache) > size:
                cache.popitem(last=False)
        self._stats.solves += len(miss)
        if len(first) == n_sets:  # every set its own miss, in order (the usual batch): done is the answer
            return done.mean, done.var
        for b, pred in hits.items():
            rows[b] = pred
        return self._stacked(rows)

    @staticmethod
    def _stacked(rows: list[Prediction]) -> tuple[np.ndarray, np.ndarray]:
        """Per-set posteriors [n] each as (mean, var) [B, n], read-only."""
        mean, var = np.array([p.mean for p in rows]), np.array([p.var for p in rows])  # (np.stack: 3x the cost)
        mean.flags.writeable = False
        var.flags.writeable = False
        return mean, var

    def predict_local(self, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior at every roadmap node (read-only arrays [n]), conditioned on hypotheticals.
        Raises ``BeliefInputError`` on bad input or when no local roadmap is set."""
        t0 = time.perf_counter()
        hyp, vals = check_hypothetical_inputs(self._stats, hypothetical_m, hypothetical_values)
        self._require_local()
        mean, var = self._local_conditioned(self._nearest_node(hyp[None]), vals[None])
        out = Prediction(mean[0], var[0])
        self._stats.predict_calls += 1
        self._stats.predict_time_s += time.perf_counter() - t0
        return out

    def predict_local_batch(self, hypothetical_m, hypothetical_values) -> Prediction:
        """``predict_local`` for B sets at once (``hypothetical_m`` [B, H, 2],
        ``hypothetical_values`` [B, H] -> mean, var [B, n]), through the same cache: row b equals
        ``predict_local(hypothetical_m[b], hypothetical_values[b])``. Raises
        ``BeliefInputError`` on bad input or when no local roadmap is set."""
        t0 = time.perf_counter()
        hyp, vals = check_hypothetical_batch(self._stats, hypothetical_m, hypothetical_values)
        self._require_local()
        out = Prediction(*self._local_conditioned(self._nearest_node(hyp), vals))
        self._stats.predict_calls += len(vals)
        self._stats.predict_time_s += time.perf_counter() - t0
        return out

    def predict_local_at_nodes(self, nodes, hypothetical_values) -> Prediction:
        """``predict_local_batch`` with the hypotheticals on roadmap nodes (``nodes`` [B, H] int,
        ``hypothetical_values`` [B, H] -> mean, var [B, n]), through the same cache and with the
        same answers (a roadmap node's nearest graph node is looked up once per local graph).
        Raises ``BeliefInputError`` on bad input or when no local roadmap is set."""
        t0 = time.perf_counter()
        idx, vals = check_node_batch(self._stats, nodes, hypothetical_values, len(self._required_roadmap().positions_m))
        self._ensure_local()
        out = Prediction(*self._local_conditioned(self._local.node_of[idx], vals))
        self._stats.predict_calls += len(vals)
        self._stats.predict_time_s += time.perf_counter() - t0
        return out

    def _required_roadmap(self) -> LocalRoadmap:
        """The installed roadmap; raises ``BeliefInputError`` when none is set."""
        if self._roadmap is None:
            raise BeliefInputError("predict_local needs a local roadmap (set_local_roadmap)")
        return self._roadmap

    def _require_local(self) -> None:
        self._required_roadmap()
        self._ensure_local()

    # ------------------------------------------------------------------ queries
    def predict(self, query_m, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior mean / variance [Q] at ``query_m`` [Q, 2]: from the local graph within
        ``local_snap_m`` of a roadmap node, else through the global graph."""
        t0 = time.perf_counter()
        q, hyp, vals = check_prediction_inputs(self._stats, query_m, hypothetical_m, hypothetical_values)
        mean = np.empty(len(q))
        var = np.empty(len(q))
        outside = np.ones(len(q), dtype=bool)
        if self._roadmap is not None and len(q):
            self._ensure_local()
            d, i = self._local.full_tree.query(q)
            inside = d <= self.config.local_snap_m
            if np.any(inside):
                loc_mean, loc_var = self._local_conditioned(self._nearest_node(hyp[None]), vals[None])
                mean[inside] = loc_mean[0, i[inside]]
                var[inside] = loc_var[0, i[inside]]
            outside = ~inside
        if np.any(outside):
            mean[outside], var[outside] = predict_through_global(self._global, q[outside], hyp, vals)
        self._stats.predict_calls += 1
        self._stats.predict_time_s += time.perf_counter() - t0
        return Prediction(mean, var)

    def predict_global(self, query_m, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior mean / variance [Q] at ``query_m`` [Q, 2] through the global graph only
        (hypotheticals on their nearest global node); the local graph and cache are not touched."""
        t0 = time.perf_counter()
        q, hyp, vals = check_prediction_inputs(self._stats, query_m, hypothetical_m, hypothetical_values)
        out = Prediction(*predict_through_global(self._global, q, hyp, vals))
        self._stats.predict_calls += 1
        self._stats.predict_time_s += time.perf_counter() - t0
        return out

    @property
    def stats(self) -> ModelStats:
        if isinstance(self._global, GtsamChain):
            self._stats.extra["gtsam_flushes"] = self._global.flushes
        return self._stats
