"""The paper's factor-graph signal belief (Signal Belief section, Algorithms 1-3).

Global graph (Algorithm 1): a chain of scalar values, one per global node, with unary measurement
factors N(g_i | y, meas_var) and link factors N(g_i - g_{i-1} | 0, sigma2_dist) where
sigma2_dist(a, b) = eps_var + alpha_dist * |a - b|; plus a weak prior N(g_0 | prior_mean, prior_var)
on the first value. A new node is created only when the robot is more than d_min_m from the
last node's position; otherwise the measurement factor goes on the last node. The graph is kept
in gtsam (PriorFactorDouble / BetweenFactorDouble in an ISAM2, updated incrementally in batches of
``gtsam_flush_every`` factors); the fast path is an exact forward Kalman filter (O(1) per
measurement) and a vectorised RTS smoother, verified in the tests to equal ISAM2 + marginals.

Local graph (Algorithm 2): one value per local-roadmap node with a weak prior
N(l | prior_mean, local_prior_var) (so nodes cut off from data keep a finite, large variance), link
factors between connected nodes with variance sigma2_dist + alpha_occ * (p_occ(i) + p_occ(j)), and,
for each of the k_global global nodes nearest the roadmap centre, a unary factor on the closest
local value with the global posterior mean and variance + sigma2_dist(local, global). It is solved
as a banded sparse linear system (grids in row- or column-major order, other roadmaps in reverse
Cuthill-McKee order; block LDL^T + block selected inversion gives every variance). With
``local_subsample`` k > 1 (grids only) the graph keeps every k-th row and column, a kept link is
the series (summed variance) of the k original links it spans, and grid node (r, c) reads kept
node (r // k, c // k).

Inference (Algorithm 3): hypothetical measurements are unary factors (meas_var) on the closest
local value, applied as an exact low-rank (Woodbury) update of the solved local posterior (the
covariance columns it needs are solved once per local graph and kept) and cached per
hypothetical set (key: the sorted node indices and value bytes), so repeated sets are lookups.
The cache is emptied by a new local roadmap or a new measurement; a new measurement also makes
the local graph stale, and it is rebuilt (same roadmap) at the next query. Returned arrays are
read-only (they are shared with the cache). A query farther than local_snap_m from every roadmap
node is answered by the global graph: it becomes a new value v_q with the weak prior
N(prior_mean, prior_var) and link factors N(v_q - g_j | 0, sigma2_dist(q, x_j)) to its
query_k_global nearest global nodes; hypotheticals on that route are unary factors (meas_var) on
their nearest global node. Each query is its own one-variable extension of the global graph
(queries do not inform one another). With no global nodes, that route returns the prior.
"""

from __future__ import annotations

import time
from collections import OrderedDict

import gtsam
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import reverse_cuthill_mckee
from scipy.spatial import cKDTree

from seeker.belief._linalg import BlockTridiagonal, chain_smooth
from seeker.belief.base import BeliefInputError, LocalRoadmap, ModelStats, Prediction
from seeker.belief.config import FactorGraphConfig


def _key(i: int) -> int:
    return gtsam.symbol("g", int(i))


def _check_points(name: str, pts, allow_none: bool = True) -> np.ndarray | None:
    if pts is None and allow_none:
        return None
    arr = np.asarray(pts, dtype=float)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise BeliefInputError(f"{name} must have shape [N, 2], got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise BeliefInputError(f"{name} contains non-finite values: {arr[~np.isfinite(arr).all(1)][:3].tolist()}")
    return arr


def check_hypotheticals(hyp_m, hyp_values) -> tuple[np.ndarray, np.ndarray]:
    """Validate a hypothetical set: positions [H, 2] and values [H], both finite (H may be 0)."""
    if hyp_m is None and hyp_values is None:
        return np.zeros((0, 2)), np.zeros(0)
    if hyp_m is None or hyp_values is None:
        raise BeliefInputError("hypothetical_m and hypothetical_values must be given together")
    pts = np.asarray(hyp_m, dtype=float)
    if pts.size == 0:
        pts = pts.reshape(0, 2)
    pts = _check_points("hypothetical_m", pts)
    vals = np.asarray(hyp_values, dtype=float).reshape(-1)
    if vals.shape != (len(pts),):
        raise BeliefInputError(f"hypothetical_values shape {vals.shape} does not match hypothetical_m {pts.shape}")
    if not np.all(np.isfinite(vals)):
        raise BeliefInputError(f"hypothetical_values contains non-finite values: {vals[~np.isfinite(vals)][:3].tolist()}")
    return pts, vals


def check_prediction_inputs(stats: ModelStats, query_m, hyp_m, hyp_values) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate a ``predict`` call's inputs: (query [Q, 2], hypotheticals [H, 2], values [H]);
    a rejected call is counted in ``stats.rejected_inputs`` before the error propagates."""
    try:
        q = _check_points("query_m", query_m, allow_none=False)
        hyp, vals = check_hypotheticals(hyp_m, hyp_values)
    except BeliefInputError:
        stats.rejected_inputs += 1
        raise
    return q, hyp, vals


def check_measurement(position_m, value, time_s) -> tuple[np.ndarray, float, float]:
    """Validate one measurement; returns (position [2], value, time)."""
    pos = np.asarray(position_m, dtype=float).reshape(-1)
    if pos.shape != (2,):
        raise BeliefInputError(f"position_m must have shape [2], got {np.shape(position_m)}")
    if not np.all(np.isfinite(pos)):
        raise BeliefInputError(f"position_m is not finite: {pos.tolist()}")
    try:
        v = float(value)
        t = float(time_s)
    except (TypeError, ValueError) as exc:
        raise BeliefInputError(f"value {value!r} / time_s {time_s!r} must be numbers") from exc
    if not np.isfinite(v):
        raise BeliefInputError(f"value is not finite: {v}")
    if not np.isfinite(t):
        raise BeliefInputError(f"time_s is not finite: {t}")
    return pos, v, t


class _GrowingKNN:
    """k-nearest search over a growing point set: a cKDTree over a prefix plus a brute-force
    tail, rebuilt when the tail reaches ``tail_max`` (so inserts stay O(1))."""

    def __init__(self, tail_max: int):
        self.tail_max = tail_max
        self.tree: cKDTree | None = None
        self.n_tree = 0

    def query(self, pts_all: np.ndarray, q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Distances and indices [Q, k'] (k' = min(k, n)) of the nearest points, sorted."""
        n = len(pts_all)
        if n - self.n_tree > self.tail_max:
            self.tree = cKDTree(pts_all)
            self.n_tree = n
        k = min(k, n)
        cand_d, cand_i = [], []
        if self.tree is not None and self.n_tree > 0:
            kt = min(k, self.n_tree)
            d, i = self.tree.query(q, k=kt)
            cand_d.append(np.asarray(d).reshape(len(q), kt))
            cand_i.append(np.asarray(i).reshape(len(q), kt))
        if n > self.n_tree:
            tail = pts_all[self.n_tree :]
            d = np.linalg.norm(q[:, None, :] - tail[None, :, :], axis=2)
            cand_d.append(d)
            cand_i.append(np.broadcast_to(np.arange(self.n_tree, n), d.shape))
        d = np.concatenate(cand_d, axis=1)
        i = np.concatenate(cand_i, axis=1)
        order = np.argsort(d, axis=1, kind="stable")[:, :k]
        return np.take_along_axis(d, order, 1), np.take_along_axis(i, order, 1)


class _LocalGraph:
    """A solved local graph: graph nodes (maybe subsampled), factors, posterior."""

    def __init__(self, **kw):
        self.__dict__.update(kw)


class FactorGraphModel:
    """Global iSAM2 chain + local roadmap factor graph (the paper's signal belief)."""

    name = "fg"

    def __init__(self, config: FactorGraphConfig | None = None):
        self.config = config or FactorGraphConfig()
        c = self.config
        cap = 1024
        self._pos = np.zeros((cap, 2))  # [cap, 2] global node positions
        self._h = np.zeros(cap)  # sum of y / meas_var per node (information vector)
        self._w = np.zeros(cap)  # sum of 1 / meas_var per node (information)
        self._q = np.zeros(cap)  # link variance to the previous node
        self._f = np.zeros(cap)  # filtered mean
        self._p = np.zeros(cap)  # filtered variance
        self._p_pred = np.zeros(cap)  # predicted variance
        self._n = 0
        self._last_pos: np.ndarray | None = None
        self._last_time: float | None = None
        self._knn = _GrowingKNN(c.kdtree_tail)
        self._smooth: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._stats = ModelStats()
        self._stats.extra.update(gtsam_flushes=0, gtsam_flush_time_s=0.0, local_nodes=0, local_block=0)
        self._roadmap: LocalRoadmap | None = None
        self._local: _LocalGraph | None = None
        self._cache: OrderedDict = OrderedDict()
        self._raw_keys: dict = {}
        if c.use_gtsam:
            params = gtsam.ISAM2Params()
            # The factors are linear in the values: one Gauss-Newton step is exact, so
            # relinearisation would only cost time.
            params.enableRelinearization = False
            params.evaluateNonlinearError = False
            self._isam = gtsam.ISAM2(params)
            self._pending_graph = gtsam.NonlinearFactorGraph()
            self._pending_values = gtsam.Values()
            self._pending_count = 0
            self._meas_noise = gtsam.noiseModel.Isotropic.Variance(1, c.meas_var)

    # ------------------------------------------------------------------ global graph
    def _sigma2_dist(self, dist_m):
        return self.config.eps_var + self.config.alpha_dist * np.asarray(dist_m, dtype=float)

    def _grow(self):
        cap = 2 * len(self._h)
        for name in ("_h", "_w", "_q", "_f", "_p", "_p_pred"):
            arr = getattr(self, name)
            new = np.zeros(cap)
            new[: len(arr)] = arr
            setattr(self, name, new)
        pos = np.zeros((cap, 2))
        pos[: len(self._pos)] = self._pos
        self._pos = pos

    def _refilter_last(self):
        i = self._n - 1
        c = self.config
        if i == 0:
            f_pred, p_pred = c.prior_mean, c.prior_var
        else:
            f_pred, p_pred = self._f[i - 1], self._p[i - 1] + self._q[i]
        p = 1.0 / (1.0 / p_pred + self._w[i])
        self._p_pred[i] = p_pred
        self._p[i] = p
        self._f[i] = p * (f_pred / p_pred + self._h[i])

    def add_measurement(self, position_m: np.ndarray, value: float, time_s: float) -> None:
        """Algorithm 1: add a measurement (``position_m`` [2] m, ``value`` model units, ``time_s``).
        Raises ``BeliefInputError`` on non-finite input, leaving the model unchanged."""
        try:
            pos, v, t = check_measurement(position_m, value, time_s)
        except BeliefInputError:
            self._stats.rejected_inputs += 1
            raise
        t0 = time.perf_counter()
        c = self.config
        new_node = self._n == 0 or float(np.hypot(*(pos - self._pos[self._n - 1]))) > c.d_min_m
        if new_node:
            if self._n == len(self._h):
                self._grow()
            i = self._n
            self._pos[i] = pos
            self._h[i] = 0.0
            self._w[i] = 0.0
            self._q[i] = float(self._sigma2_dist(np.hypot(*(pos - self._pos[i - 1])))) if i > 0 else 0.0
            self._n += 1
        i = self._n - 1
        self._h[i] += v / c.meas_var
        self._w[i] += 1.0 / c.meas_var
        self._refilter_last()
        if c.use_gtsam:
            key = _key(i)
            if new_node:
                self._pending_values.insert(key, v)
                if i == 0:
                    self._pending_graph.add(
                        gtsam.PriorFactorDouble(key, c.prior_mean, gtsam.noiseModel.Isotropic.Variance(1, c.prior_var))
                    )
                else:
                    self._pending_graph.add(
                        gtsam.BetweenFactorDouble(
                            _key(i - 1), key, 0.0, gtsam.noiseModel.Isotropic.Variance(1, float(self._q[i]))
                        )
                    )
            self._pending_graph.add(gtsam.PriorFactorDouble(key, v, self._meas_noise))
            self._pending_count += 1
            if self._pending_count >= c.gtsam_flush_every:
                self._flush_gtsam()
        self._smooth = None
        self._last_pos = pos
        self._last_time = t
        self._stats.n_measurements += 1
        self._stats.n_nodes = self._n
        self._stats.solves += 1
        self._clear_cache()
        self._stats.update_time_s += time.perf_counter() - t0
        if self._roadmap is not None:
            # A new measurement changes the global posterior the local graph was built on
            # (Algorithm 3: the cache is emptied); rebuild lazily at the next query.
            self._local = None

    def add_measurements(self, positions_m: np.ndarray, values: np.ndarray, times_s: np.ndarray | None = None) -> None:
        """Add a stream (``positions_m`` [N, 2], ``values`` [N], ``times_s`` [N]) in order;
        all rows are validated first, so a bad row leaves the model unchanged."""
        pts = _check_points("positions_m", positions_m, allow_none=False)
        vals = np.asarray(values, dtype=float).reshape(-1)
        times = np.arange(len(pts), dtype=float) if times_s is None else np.asarray(times_s, dtype=float).reshape(-1)
        if vals.shape != (len(pts),) or times.shape != (len(pts),):
            raise BeliefInputError(f"values {vals.shape} / times_s {times.shape} must match positions_m {pts.shape}")
        if not (np.all(np.isfinite(vals)) and np.all(np.isfinite(times))):
            raise BeliefInputError("values / times_s contain non-finite entries")
        for p, v, t in zip(pts, vals, times, strict=True):
            self.add_measurement(p, v, t)

    def _flush_gtsam(self):
        if not self.config.use_gtsam or self._pending_count == 0:
            return
        t0 = time.perf_counter()
        self._isam.update(self._pending_graph, self._pending_values)
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._pending_count = 0
        self._stats.extra["gtsam_flushes"] += 1
        self._stats.extra["gtsam_flush_time_s"] += time.perf_counter() - t0

    def _smoothed(self, start: int):
        """Smoothed (mean, var, gain) arrays for global nodes ``start..n-1`` (exact: the RTS
        backward pass over a suffix needs only that suffix's filtered values)."""
        if self._smooth is not None and self._smooth[0] <= start:
            s0, m, v, j = self._smooth
            return m[start - s0 :], v[start - s0 :], j[start - s0 :]
        n = self._n
        m, v, j = chain_smooth(self._f[start:n], self._p[start:n], self._p_pred[start:n])
        self._smooth = (start, m, v, j)
        return m, v, j

    @property
    def global_positions_m(self) -> np.ndarray:
        """Global node positions [n, 2] (a copy)."""
        return self._pos[: self._n].copy()

    def global_posterior(self, indices: np.ndarray | None = None) -> Prediction:
        """Posterior marginals of global values (all, or ``indices`` [k]) by the exact chain smoother."""
        if self._n == 0:
            return Prediction(np.zeros(0), np.zeros(0))
        idx = np.arange(self._n) if indices is None else np.asarray(indices, dtype=int)
        start = int(idx.min()) if len(idx) else self._n - 1
        m, v, _ = self._smoothed(start)
        return Prediction(m[idx - start].copy(), v[idx - start].copy())

    def gtsam_global_posterior(self, indices: np.ndarray | None = None) -> Prediction:
        """The same marginals read from gtsam (ISAM2 best estimate + marginalCovariance); slow,
        for verification. Requires ``use_gtsam``."""
        if not self.config.use_gtsam:
            raise RuntimeError("gtsam_global_posterior needs FactorGraphConfig.use_gtsam=True")
        self._flush_gtsam()
        idx = np.arange(self._n) if indices is None else np.asarray(indices, dtype=int)
        est = self._isam.calculateBestEstimate()
        mean = np.array([est.atDouble(_key(i)) for i in idx])
        var = np.array([self._isam.marginalCovariance(_key(i))[0, 0] for i in idx])
        return Prediction(mean, var)

    # ------------------------------------------------------------------ local graph
    def set_local_roadmap(self, roadmap: LocalRoadmap | None) -> None:
        """Algorithm 2: install a new local roadmap (``None`` removes it); empties the cache."""
        if roadmap is not None:
            if not isinstance(roadmap, LocalRoadmap):
                raise BeliefInputError(f"roadmap must be a LocalRoadmap, got {type(roadmap).__name__}")
            if len(roadmap.positions_m) == 0:
                raise BeliefInputError("roadmap has no nodes")
            if np.any(roadmap.p_occ < 0) or np.any(roadmap.p_occ > 1):
                raise BeliefInputError("roadmap.p_occ must lie in [0, 1]")
            if self.config.local_subsample > 1 and roadmap.shape is None:
                raise BeliefInputError("local_subsample > 1 needs roadmap.shape (a row-major grid)")
            if roadmap.shape is not None and roadmap.shape[0] * roadmap.shape[1] != len(roadmap.positions_m):
                raise BeliefInputError(f"roadmap.shape {roadmap.shape} does not match {len(roadmap.positions_m)} nodes")
        self._roadmap = roadmap
        self._local = None
        self._clear_cache()
        if roadmap is not None:
            self._build_local()

    def _clear_cache(self):
        self._cache.clear()
        self._raw_keys.clear()

    def _graph_nodes(self, rm: LocalRoadmap):
        """Graph node indices into the roadmap, and link edges [e, 2] (graph indices) with
        their variances [e]."""
        c = self.config
        k = c.local_subsample
        if k == 1:
            nodes = np.arange(len(rm.positions_m))
            e = rm.edges.reshape(-1, 2).astype(int)
            d = np.linalg.norm(rm.positions_m[e[:, 0]] - rm.positions_m[e[:, 1]], axis=1)
            var = self._sigma2_dist(d) + c.alpha_occ * (rm.p_occ[e[:, 0]] + rm.p_occ[e[:, 1]])
            return nodes, e, var
        # Subsampled 4-neighbour grid: keep every k-th row / column; a kept link replaces the
        # chain of k original links between its ends by their series variance (sum).
        rows, cols = rm.shape
        grid = np.arange(rows * cols).reshape(rows, cols)
        kr, kc = np.arange(0, rows, k), np.arange(0, cols, k)
        nodes = grid[np.ix_(kr, kc)].reshape(-1)
        gidx = -np.ones(rows * cols, dtype=int)
        gidx[nodes] = np.arange(len(nodes))
        pos, po = rm.positions_m, rm.p_occ
        edges, var = [], []
        for r in kr:
            for cc in kc:
                for dr, dc in ((k, 0), (0, k)):
                    r2, c2 = r + dr, cc + dc
                    if r2 >= rows or c2 >= cols:
                        continue
                    chain = grid[r : r2 + 1, cc] if dc == 0 else grid[r, cc : c2 + 1]
                    d = np.linalg.norm(np.diff(pos[chain], axis=0), axis=1)
                    v = np.sum(self._sigma2_dist(d) + c.alpha_occ * (po[chain[:-1]] + po[chain[1:]]))
                    edges.append((gidx[grid[r, cc]], gidx[grid[r2, c2]]))
                    var.append(v)
        return nodes, np.array(edges, dtype=int).reshape(-1, 2), np.array(var)

    def _ordering(self, rm: LocalRoadmap, nodes: np.ndarray, edges: np.ndarray):
        n = len(nodes)
        if rm.shape is not None:
            rows, cols = rm.shape
            k = self.config.local_subsample
            gr, gc = -(-rows // k), -(-cols // k)
            perm = np.arange(n) if gc <= gr else np.arange(n).reshape(gr, gc).T.reshape(-1)
        elif len(edges):
            a = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
            perm = np.asarray(reverse_cuthill_mckee(a + a.T, symmetric_mode=True))
        else:
            perm = np.arange(n)
        inv = np.empty(n, dtype=int)
        inv[perm] = np.arange(n)  # inv[graph index] = position in the ordering
        bw = int(np.max(np.abs(inv[edges[:, 0]] - inv[edges[:, 1]]))) if len(edges) else 0
        return perm, inv, bw

    def _build_local(self):
        t0 = time.perf_counter()
        rm = self._roadmap
        c = self.config
        nodes, edges, link_var = self._graph_nodes(rm)
        gpos = rm.positions_m[nodes]  # [n, 2]
        n = len(nodes)
        node_tree = cKDTree(gpos)
        # Global factors: k_g nearest global nodes to the robot, each on its closest local value.
        if self._n > 0:
            _, gi = self._knn.query(self._pos[: self._n], np.asarray(rm.center_m, float).reshape(1, 2), c.k_global)
            gi = np.sort(gi[0])
            post = self.global_posterior(gi)
            dl, li = node_tree.query(self._pos[gi])
            g_local = np.asarray(li, dtype=int)
            g_var = post.var + self._sigma2_dist(dl)
            g_mean = post.mean
        else:
            gi = np.zeros(0, dtype=int)
            g_local, g_var, g_mean = np.zeros(0, dtype=int), np.zeros(0), np.zeros(0)
        perm, inv, bw = self._ordering(rm, nodes, edges)
        # Block-tridiagonal storage in the banded ordering (block >= bandwidth), padded to
        # m * block unknowns; padding values are decoupled (Lambda = 1, eta = 0).
        block = min(max(bw, 16), n)
        nb = -(-n // block)
        diag_b = np.zeros((nb, block, block))
        lower_b = np.zeros((max(nb - 1, 0), block, block))
        dvals = np.full(n, 1.0 / c.local_prior_var)
        eta = np.zeros(nb * block)
        eta[inv] = c.prior_mean / c.local_prior_var
        np.add.at(dvals, g_local, 1.0 / g_var)
        np.add.at(eta, inv[g_local], g_mean / g_var)
        if len(edges):
            wl = 1.0 / link_var
            np.add.at(dvals, edges[:, 0], wl)
            np.add.at(dvals, edges[:, 1], wl)
            pa, pb = inv[edges[:, 0]], inv[edges[:, 1]]
            hi, lo = np.maximum(pa, pb), np.minimum(pa, pb)
            kh, kl = hi // block, lo // block
            same = kh == kl
            np.add.at(diag_b, (kh[same], hi[same] % block, lo[same] % block), -wl[same])
            np.add.at(diag_b, (kh[same], lo[same] % block, hi[same] % block), -wl[same])
            np.add.at(lower_b, (kl[~same], hi[~same] % block, lo[~same] % block), -wl[~same])
        pd = np.ones(nb * block)
        pd[inv] = dvals
        r = np.arange(nb * block)
        diag_b[r // block, r % block, r % block] += pd
        solver = BlockTridiagonal(diag_b, lower_b, eta)
        mean = solver.mean[inv]
        var = solver.var[inv]
        if len(nodes) == len(rm.positions_m):
            full_map = None
            full_tree = node_tree
        else:
            # Grid node (r, c) reads kept node (r // k, c // k): deterministic, no distance ties.
            full_tree = cKDTree(rm.positions_m)
            k = c.local_subsample
            rows, cols = rm.shape
            rr, cc = np.divmod(np.arange(rows * cols), cols)
            full_map = (rr // k) * (-(-cols // k)) + cc // k
        self._local = _LocalGraph(
            nodes=nodes, positions_m=gpos, tree=node_tree, full_tree=full_tree, full_map=full_map,
            solver=solver, perm=perm, inv=inv, mean=mean, var=var, global_idx=gi,
            global_local=g_local, global_var=g_var, global_mean=g_mean, edges=edges, link_var=link_var,
            cov_rows=None, have=None,
        )
        base = self._finish(mean, var)
        self._cache[b""] = base
        self._stats.solves += 1
        self._stats.extra["local_nodes"] = n
        self._stats.extra["local_block"] = block
        self._stats.roadmap_time_s += time.perf_counter() - t0

    def _finish(self, mean: np.ndarray, var: np.ndarray) -> Prediction:
        """Map graph-node arrays to every roadmap node, read-only (cached and shared)."""
        fm = self._local.full_map
        if fm is not None:
            mean, var = mean[fm], var[fm]
        mean = np.array(mean)
        var = np.array(var)
        mean.flags.writeable = False
        var.flags.writeable = False
        return Prediction(mean, var)

    def _ensure_local(self):
        if self._roadmap is not None and self._local is None:
            self._clear_cache()
            self._build_local()

    def _local_conditioned(self, hyp: np.ndarray, vals: np.ndarray) -> Prediction:
        """Algorithm 3 on the local graph with the cache (hyp [H, 2], vals [H])."""
        raw = (hyp.tobytes(), vals.tobytes())
        key = self._raw_keys.get(raw)
        idx = None
        if key is None:
            if len(hyp) == 0:
                key = b""
            else:
                _, idx = self._local.tree.query(hyp)
                order = np.lexsort((vals, idx))
                key = np.asarray(idx, dtype=np.int64)[order].tobytes() + vals[order].tobytes()
            if len(self._raw_keys) > 4 * self.config.cache_size:
                self._raw_keys.clear()
            self._raw_keys[raw] = key
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            self._stats.cache_hits += 1
            return hit
        self._stats.cache_misses += 1
        if idx is None:
            _, idx = self._local.tree.query(hyp)
        idx = np.asarray(idx, dtype=int)
        loc = self._local
        cols = self._cov_columns(idx)  # [n, H] Sigma[:, S] in graph order
        k_mat = cols[idx] + self.config.meas_var * np.eye(len(idx))  # Sigma_SS + R
        # K is H x H SPD and well conditioned (>= meas_var on the diagonal): invert it once
        # rather than solve against n right-hand sides.
        gain = cols @ np.linalg.inv(k_mat)  # [n, H] Sigma_S K^-1
        mean = loc.mean + gain @ (vals - loc.mean[idx])
        var = loc.var - np.sum(gain * cols, axis=1)
        out = self._finish(mean, var)
        self._cache[key] = out
        if len(self._cache) > self.config.cache_size:
            self._cache.popitem(last=False)
        self._stats.solves += 1
        return out

    def _cov_columns(self, idx: np.ndarray) -> np.ndarray:
        """Posterior covariance columns Sigma[:, idx] [n, H] of the local graph, each solved
        once per local graph and kept (planner paths reuse the nodes near the robot)."""
        loc = self._local
        if loc.cov_rows is None:
            n = len(loc.mean)
            loc.cov_rows = np.empty((n, n))  # row i = Sigma[i, :] (symmetric); read only where have[i]
            loc.have = np.zeros(n, dtype=bool)
        need = np.unique(idx[~loc.have[idx]])
        if len(need):
            x = loc.solver.columns(loc.inv[need])  # [n_pad, k] in the banded ordering
            loc.cov_rows[need] = x[loc.inv].T
            loc.have[need] = True
        return loc.cov_rows[idx].T

    def predict_local(self, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior at every roadmap node (read-only arrays [n]), conditioned on hypotheticals.
        Raises ``BeliefInputError`` on bad input or when no local roadmap is set."""
        t0 = time.perf_counter()
        try:
            hyp, vals = check_hypotheticals(hypothetical_m, hypothetical_values)
        except BeliefInputError:
            self._stats.rejected_inputs += 1
            raise
        if self._roadmap is None:
            raise BeliefInputError("predict_local needs a local roadmap (set_local_roadmap)")
        self._ensure_local()
        out = self._local_conditioned(hyp, vals)
        self._stats.predict_calls += 1
        self._stats.predict_time_s += time.perf_counter() - t0
        return out

    # ------------------------------------------------------------------ queries
    def predict(self, query_m, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior mean / variance [Q] at ``query_m`` [Q, 2]: from the local graph within
        ``local_snap_m`` of a roadmap node, else from the global graph (see module docstring)."""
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
                loc = self._local_conditioned(hyp, vals)
                mean[inside] = loc.mean[i[inside]]
                var[inside] = loc.var[i[inside]]
            outside = ~inside
        if np.any(outside):
            m, v = self._predict_global(q[outside], hyp, vals)
            mean[outside] = m
            var[outside] = v
        self._stats.predict_calls += 1
        self._stats.predict_time_s += time.perf_counter() - t0
        return Prediction(mean, var)

    def _predict_global(self, q: np.ndarray, hyp: np.ndarray, vals: np.ndarray):
        c = self.config
        if self._n == 0:
            return np.full(len(q), c.prior_mean), np.full(len(q), c.prior_var)
        pts = self._pos[: self._n]
        dq, iq = self._knn.query(pts, q, c.query_k_global)  # [Q, k]
        if len(hyp):
            _, ih = self._knn.query(pts, hyp, 1)
            ih = ih[:, 0]
        else:
            ih = np.zeros(0, dtype=int)
        start = int(min(iq.min(), ih.min() if len(ih) else iq.min()))
        m, v, j = self._smoothed(start)
        # Chain cross-covariance cov(g_a, g_b) = prod(gain[a:b]) * var[b] (a <= b), from a
        # cumulative log-gain (gains lie in (0, 1), so the logs are finite).
        logc = np.concatenate([[0.0], np.cumsum(np.log(j[:-1]))])

        def cov(ia, ib):
            lo, hi = np.minimum(ia, ib) - start, np.maximum(ia, ib) - start
            return np.exp(logc[hi] - logc[lo]) * v[hi]

        m_j = m[iq - start]  # [Q, k]
        c_jj = cov(iq[:, :, None], iq[:, None, :])  # [Q, k, k]
        if len(ih):
            c_jh = cov(iq[:, :, None], ih[None, None, :])  # [Q, k, H]
            k_inv = np.linalg.inv(cov(ih[:, None], ih[None, :]) + c.meas_var * np.eye(len(ih)))
            gain = c_jh @ k_inv  # [Q, k, H]
            m_j = m_j + gain @ (vals - m[ih - start])
            c_jj = c_jj - gain @ np.swapaxes(c_jh, 1, 2)
        cmat = c_jj + self._sigma2_dist(dq)[:, :, None] * np.eye(iq.shape[1])
        rhs = np.stack([np.ones_like(m_j), m_j], axis=2)  # [Q, k, 2]
        sol = np.linalg.solve(cmat, rhs)
        prec = 1.0 / c.prior_var + np.sum(sol[:, :, 0], axis=1)
        mean = (c.prior_mean / c.prior_var + np.sum(sol[:, :, 1], axis=1)) / prec
        return mean, 1.0 / prec

    @property
    def stats(self) -> ModelStats:
        return self._stats
