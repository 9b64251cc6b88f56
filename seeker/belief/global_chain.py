"""The global factor graph (the paper's Algorithm 1) and queries against it (internal).

A chain of scalar values, one per global node, with unary measurement factors
N(g_i | y, meas_var), link factors N(g_i - g_{i-1} | 0, sigma2_dist) with
sigma2_dist(a, b) = eps_var + alpha_dist * |a - b|, and a weak prior N(g_0 | prior_mean, prior_var).
A new node is made only when the robot is more than d_min_m from the last node; otherwise the
measurement factor stacks on the last node.

Two interchangeable backends answer the same questions (marginals of some nodes, their joint
covariance):

* ``NativeChain``: an exact forward Kalman filter (O(1) per measurement) and a vectorised RTS
  smoother over the suffix a query needs; cross-covariances from the smoother gains.
* ``GtsamChain``: gtsam's ISAM2 (PriorFactorDouble / BetweenFactorDouble, pushed in batches of
  ``gtsam_flush_every`` factors and always before an answer), marginals and joint marginals from
  its Bayes tree.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import gtsam
import numpy as np

from seeker.belief._linalg import chain_smooth
from seeker.belief.arrays import GrowableColumns, GrowingKNN
from seeker.belief.config import FactorGraphConfig


def sigma2_dist(cfg: FactorGraphConfig, dist_m):
    """Link variance eps_var + alpha_dist * distance [model units^2] for distances [m] (any shape)."""
    return cfg.eps_var + cfg.alpha_dist * np.asarray(dist_m, dtype=float)


class JointView:
    """Posterior means and covariances of a fixed set of global nodes, indexed by node index
    (``mean(idx)``, ``cov(ia, ib)`` broadcast like numpy)."""

    def __init__(self, mean_fn, cov_fn):
        self.mean = mean_fn
        self.cov = cov_fn


class GlobalGraph(ABC):
    """Node positions, nearest-node search and the factor bookkeeping common to both backends."""

    def __init__(self, cfg: FactorGraphConfig):
        self.cfg = cfg
        self.nodes = GrowableColumns({"pos": (2,)})
        self.knn = GrowingKNN(cfg.kdtree_tail)

    @property
    def n(self) -> int:
        return self.nodes.n

    @property
    def positions_m(self) -> np.ndarray:
        """Node positions [n, 2] (a view: do not write)."""
        return self.nodes["pos"][: self.n]

    def nearest(self, q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Distances [m] and node indices [Q, min(k, n)] nearest to ``q`` [Q, 2], sorted."""
        return self.knn.query(self.positions_m, q, k)

    def add(self, pos: np.ndarray, value: float) -> None:
        """Algorithm 1 for one validated measurement at ``pos`` [2]."""
        n = self.n
        step_m = float(np.hypot(*(pos - self.nodes["pos"][n - 1]))) if n else 0.0
        new_node = n == 0 or step_m > self.cfg.d_min_m
        if new_node:
            i = self.nodes.append()
            self.nodes["pos"][i] = pos
        link_var = float(sigma2_dist(self.cfg, step_m)) if new_node and n > 0 else 0.0
        self._add_factors(self.n - 1, new_node, link_var, value)

    @abstractmethod
    def _add_factors(self, i: int, new_node: bool, link_var: float, value: float) -> None:
        """Add node ``i``'s factors: its link (when ``new_node``, variance ``link_var``; none for
        node 0, which gets the weak prior) and the measurement ``value``."""

    @abstractmethod
    def posterior(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Marginal means and variances [k] of nodes ``idx`` [k]."""

    @abstractmethod
    def joint(self, needed: np.ndarray) -> JointView:
        """Means and covariances among the nodes ``needed`` (any int array)."""


class NativeChain(GlobalGraph):
    """Kalman filter + RTS smoother (exact for the chain; no gtsam object is touched)."""

    def __init__(self, cfg: FactorGraphConfig):
        super().__init__(cfg)
        # per node: information vector / information of its unary factors, link variance to the
        # previous node, filtered mean / variance, one-step predicted variance
        self.chain = GrowableColumns({k: () for k in ("h", "w", "q", "f", "p", "p_pred")})
        self._smooth: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None

    def _add_factors(self, i, new_node, link_var, value):
        c, cfg = self.chain, self.cfg
        if new_node:
            c.append()
            c["q"][i] = link_var
        c["h"][i] += value / cfg.meas_var
        c["w"][i] += 1.0 / cfg.meas_var
        if i == 0:
            f_pred, p_pred = cfg.prior_mean, cfg.prior_var
        else:
            f_pred, p_pred = c["f"][i - 1], c["p"][i - 1] + c["q"][i]
        p = 1.0 / (1.0 / p_pred + c["w"][i])
        c["p_pred"][i] = p_pred
        c["p"][i] = p
        c["f"][i] = p * (f_pred / p_pred + c["h"][i])
        self._smooth = None

    def _smoothed(self, start: int):
        """Smoothed (mean, var, gain) [n - start] for nodes start..n-1 (exact: the RTS backward
        pass over a suffix needs only that suffix's filtered values); the longest is kept."""
        if self._smooth is not None and self._smooth[0] <= start:
            s0, m, v, j = self._smooth
            return m[start - s0 :], v[start - s0 :], j[start - s0 :]
        n, c = self.n, self.chain
        m, v, j = chain_smooth(c["f"][start:n], c["p"][start:n], c["p_pred"][start:n])
        self._smooth = (start, m, v, j)
        return m, v, j

    def posterior(self, idx):
        idx = np.asarray(idx, dtype=int)
        if len(idx) == 0:
            return np.zeros(0), np.zeros(0)
        start = int(idx.min())
        m, v, _ = self._smoothed(start)
        return m[idx - start], v[idx - start]

    def joint(self, needed):
        start = int(np.min(needed))
        m, v, j = self._smoothed(start)
        # cov(g_a, g_b) = prod(gain[a:b]) * var[b] for a <= b, from a cumulative log-gain
        # (gains lie in (0, 1), so the logs are finite).
        logc = np.concatenate([[0.0], np.cumsum(np.log(j[:-1]))])

        def cov(ia, ib):
            lo, hi = np.minimum(ia, ib) - start, np.maximum(ia, ib) - start
            return np.exp(logc[hi] - logc[lo]) * v[hi]

        return JointView(lambda idx: m[np.asarray(idx) - start], cov)


def _key(i) -> int:
    return gtsam.symbol("g", int(i))


class GtsamChain(GlobalGraph):
    """The chain in gtsam's ISAM2; every answer comes from its Bayes tree."""

    def __init__(self, cfg: FactorGraphConfig):
        super().__init__(cfg)
        params = gtsam.ISAM2Params()
        # The factors are linear in the values: one Gauss-Newton step is exact, so
        # relinearisation would only cost time.
        params.enableRelinearization = False
        params.evaluateNonlinearError = False
        # Wildfire 0: back-substitution updates every value a new factor reaches, however
        # little it moves (the default 1e-3 leaves the estimate up to ~1e-5 off the posterior).
        gauss_newton = gtsam.ISAM2GaussNewtonParams()
        gauss_newton.setWildfireThreshold(0.0)
        params.setOptimizationParams(gauss_newton)
        self.isam = gtsam.ISAM2(params)
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._pending = 0
        self._meas_noise = gtsam.noiseModel.Isotropic.Variance(1, cfg.meas_var)
        self.flushes = 0

    def _add_factors(self, i, new_node, link_var, value):
        cfg = self.cfg
        if new_node:
            self._values.insert(_key(i), value)
            if i == 0:
                noise = gtsam.noiseModel.Isotropic.Variance(1, cfg.prior_var)
                self._graph.add(gtsam.PriorFactorDouble(_key(0), cfg.prior_mean, noise))
            else:
                noise = gtsam.noiseModel.Isotropic.Variance(1, link_var)
                self._graph.add(gtsam.BetweenFactorDouble(_key(i - 1), _key(i), 0.0, noise))
        self._graph.add(gtsam.PriorFactorDouble(_key(i), value, self._meas_noise))
        self._pending += 1
        if self._pending >= cfg.gtsam_flush_every:
            self.flush()

    def flush(self) -> None:
        """Push the pending factors into ISAM2."""
        if self._pending == 0:
            return
        self.isam.update(self._graph, self._values)
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._pending = 0
        self.flushes += 1

    def posterior(self, idx):
        self.flush()
        idx = np.asarray(idx, dtype=int)
        mean = np.array([self.isam.calculateEstimateDouble(_key(i)) for i in idx])
        var = np.array([self.isam.marginalCovariance(_key(i))[0, 0] for i in idx])
        return mean, var

    def joint(self, needed):
        self.flush()
        u = np.unique(np.asarray(needed, dtype=int))
        cov_u = self.isam.jointMarginalCovariance([_key(i) for i in u]).fullMatrix()  # [U, U]
        mean_u = np.array([self.isam.calculateEstimateDouble(_key(i)) for i in u])

        def pos(idx):
            return np.searchsorted(u, idx)

        return JointView(lambda idx: mean_u[pos(idx)], lambda ia, ib: cov_u[pos(ia), pos(ib)])


def make_global_graph(cfg: FactorGraphConfig) -> GlobalGraph:
    """The global graph for ``cfg.backend`` ("native" | "gtsam")."""
    return GtsamChain(cfg) if cfg.backend == "gtsam" else NativeChain(cfg)


def predict_through_global(graph: GlobalGraph, q: np.ndarray, hyp: np.ndarray, vals: np.ndarray):
    """Each query q [Q, 2] as its own new value v_q with the weak prior N(prior_mean, prior_var)
    and links N(v_q - g_j | 0, sigma2_dist(q, x_j)) to its query_k_global nearest global nodes;
    hypotheticals (hyp [H, 2], vals [H]) are unary factors on their nearest global node with
    variance meas_var or, with ``hypothetical_variance="prior"``, that node's posterior variance.
    Returns mean [Q], var [Q]; with no global node, the prior."""
    cfg = graph.cfg
    if graph.n == 0:
        return np.full(len(q), cfg.prior_mean), np.full(len(q), cfg.prior_var)
    dq, iq = graph.nearest(q, cfg.query_k_global)  # [Q, k]
    ih = graph.nearest(hyp, 1)[1][:, 0] if len(hyp) else np.zeros(0, dtype=int)  # [H]
    jv = graph.joint(np.concatenate([iq.ravel(), ih]))
    m_j = jv.mean(iq)  # [Q, k]
    c_jj = jv.cov(iq[:, :, None], iq[:, None, :])  # [Q, k, k]
    if len(ih):
        c_jh = jv.cov(iq[:, :, None], ih[None, None, :])  # [Q, k, H]
        c_hh = jv.cov(ih[:, None], ih[None, :])  # [H, H]
        r = np.diag(c_hh) if cfg.hypothetical_variance == "prior" else np.full(len(ih), cfg.meas_var)
        gain = c_jh @ np.linalg.inv(c_hh + np.diag(r))  # [Q, k, H]
        m_j = m_j + gain @ (vals - jv.mean(ih))
        c_jj = c_jj - gain @ np.swapaxes(c_jh, 1, 2)
    cmat = c_jj + sigma2_dist(cfg, dq)[:, :, None] * np.eye(iq.shape[1])
    rhs = np.stack([np.ones_like(m_j), m_j], axis=2)  # [Q, k, 2]
    sol = np.linalg.solve(cmat, rhs)
    prec = 1.0 / cfg.prior_var + np.sum(sol[:, :, 0], axis=1)
    mean = (cfg.prior_mean / cfg.prior_var + np.sum(sol[:, :, 1], axis=1)) / prec
    return mean, 1.0 / prec
