"""The paper's Gaussian-process baselines: full GP and GP (limited) to the k nearest measurements.

Squared-exponential kernel k(a, b) = signal_var * exp(-|a - b|^2 / (2 length_scale^2)), constant
prior mean, exact inference by Cholesky. A new training point is made only after moving more than
d_min_m from the last one; a closer measurement is dropped (the paper's rule, ``d_min_rule="drop"``)
or averaged into the last point, whose noise becomes noise_var / count (``"average"``).
The full GP's Cholesky factor is extended by one row per new point (O(n^2), ``GrowingCholesky``);
hypothetical measurements are extra observations (noise_var each) appended by a rank-H Cholesky
extension. GP (limited) factors only the ``limit_k`` training points nearest the robot position
(``set_local_roadmap``'s ``robot_m``, else the last measurement) at each inference.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg import cholesky, solve_triangular
from scipy.spatial.distance import cdist

from seeker.belief.arrays import GrowableColumns
from seeker.belief.base import BeliefInputError, LocalRoadmap, ModelStats, Prediction
from seeker.belief.cholesky import GrowingCholesky
from seeker.belief.config import GPConfig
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


class GPModel:
    """Exact squared-exponential GP signal belief (``limit_k`` None: full; else limited)."""

    def __init__(self, config: GPConfig | None = None):
        self.config = config or GPConfig()
        self.name = "gp" if self.config.limit_k is None else "gp_limited"
        # training points: position, sum of the values averaged into it, their count
        self._data = GrowableColumns({"x": (2,), "ysum": (), "cnt": ()}, capacity=256)
        self._chol = GrowingCholesky() if self.config.limit_k is None else None  # full GP: L of K + D
        self._alpha: np.ndarray | None = None
        self._last_pos: np.ndarray | None = None
        self._robot_m: np.ndarray | None = None
        self._roadmap: LocalRoadmap | None = None
        self._stats = ModelStats()
        self._stats.extra.update(dropped=0)

    # ------------------------------------------------------------------ training data
    @property
    def _n(self) -> int:
        return self._data.n

    def kernel(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Kernel matrix [len(a), len(b)] between point sets a [A, 2] and b [B, 2]."""
        d2 = cdist(a, b, "sqeuclidean")
        return self.config.signal_var * np.exp(-0.5 * d2 / self.config.length_scale_m**2)

    @property
    def training_values(self) -> np.ndarray:
        """Averaged training values [n] (copy)."""
        return self._data["ysum"][: self._n] / self._data["cnt"][: self._n]

    @property
    def training_noise_var(self) -> np.ndarray:
        """Per-point observation noise [n]: noise_var / count."""
        return self.config.noise_var / self._data["cnt"][: self._n]

    def add_measurement(self, position_m, value, time_s) -> None:
        """Add a measurement (``position_m`` [2] m, ``value`` model units); raises
        ``BeliefInputError`` on bad input, leaving the model unchanged."""
        with counted(self._stats):
            pos, v, _ = check_measurement(position_m, value, time_s)
        self._add(pos, v, incremental=True)

    def _add(self, pos: np.ndarray, v: float, incremental: bool) -> None:
        t0 = time.perf_counter()
        c, d = self.config, self._data
        n = self._n
        new = n == 0 or float(np.hypot(*(pos - d["x"][n - 1]))) > c.d_min_m
        if new:
            i = d.append()
            d["x"][i], d["ysum"][i], d["cnt"][i] = pos, v, 1.0
            if self._chol is not None and incremental:
                self._chol.append(self.kernel(d["x"][:i], d["x"][i : i + 1])[:, 0], c.signal_var + c.noise_var)
        elif c.d_min_rule == "average":
            d["ysum"][n - 1] += v
            d["cnt"][n - 1] += 1.0
            if self._chol is not None and incremental:
                self._chol.set_last_diagonal(c.signal_var + c.noise_var / d["cnt"][n - 1])
        else:
            self._stats.extra["dropped"] += 1
        self._alpha = None
        self._last_pos = pos
        self._stats.n_measurements += 1
        self._stats.n_nodes = self._n
        self._stats.update_time_s += time.perf_counter() - t0

    def add_measurements(self, positions_m, values, times_s=None) -> None:
        """Add a stream ([N, 2], [N], [N]); validated first, so a bad row leaves the model
        unchanged. The full GP is refactored once (one O(n^3) Cholesky) instead of N row extensions."""
        with counted(self._stats):
            pts, vals, _ = check_stream(positions_m, values, times_s)
        for p, v in zip(pts, vals, strict=True):
            self._add(p, v, incremental=False)
        if self._chol is not None:
            x = self._data["x"][: self._n]
            k = self.kernel(x, x)
            k[np.diag_indices(self._n)] += self.training_noise_var
            self._chol.reset(k)

    # ------------------------------------------------------------------ inference
    def set_local_roadmap(self, roadmap: LocalRoadmap | None, robot_m: np.ndarray | None = None) -> None:
        """Install the local roadmap whose nodes ``predict_local`` answers for, built for the
        robot at ``robot_m`` [2]; raises ``BeliefInputError`` on a bad roadmap (model unchanged)."""
        t0 = time.perf_counter()
        with counted(self._stats):
            check_roadmap(roadmap)
            robot = None if robot_m is None else check_points("robot_m", robot_m)[0]
        self._roadmap = roadmap
        self._robot_m = robot
        self._stats.roadmap_time_s += time.perf_counter() - t0

    def robot_position_m(self) -> np.ndarray | None:
        """Where GP (limited) centres its neighbourhood: ``robot_m`` of the installed roadmap,
        else the last measurement position (the robot's, a reading ago)."""
        if self._roadmap is not None and self._robot_m is not None:
            return self._robot_m
        return self._last_pos

    def active_indices(self) -> np.ndarray:
        """Training-point indices used at inference: all, or the limit_k nearest the robot."""
        k = self.config.limit_k
        if k is None or self._n <= k:
            return np.arange(self._n)
        d = np.linalg.norm(self._data["x"][: self._n] - self.robot_position_m(), axis=1)
        return np.sort(np.argpartition(d, k - 1)[:k])

    def _posterior(self, q: np.ndarray, hyp: np.ndarray, vals: np.ndarray):
        """Mean, var [B, Q] at ``q`` [Q, 2] for B hypothetical sets ``hyp`` [B, H, 2], ``vals``
        [B, H]; the training-data part is solved once for all sets."""
        c, d = self.config, self._data
        n_sets, h = vals.shape
        if self._chol is not None:
            chol = self._chol
            x = d["x"][: self._n]
            y = self.training_values - c.prior_mean
        else:
            idx = self.active_indices()
            x = d["x"][idx]
            k = self.kernel(x, x)
            k[np.diag_indices(len(idx))] += c.noise_var / d["cnt"][idx]
            chol = GrowingCholesky()
            chol.reset(k)
            y = d["ysum"][idx] / d["cnt"][idx] - c.prior_mean
        if len(x) + h == 0:
            return np.full((n_sets, len(q)), c.prior_mean), np.full((n_sets, len(q)), c.signal_var)
        # Posterior from the (possibly extended) factor [[L, 0], [L21, L22]] by partitioned
        # triangular solves; alpha = K^-1 y depends on the training data only (full GP: cached).
        z1 = chol.solve_lower(y[:, None])  # [n, 1]
        if self._chol is not None and self._alpha is not None:
            alpha = self._alpha
        else:
            alpha = chol.solve_upper(z1)[:, 0]
            if self._chol is not None:
                self._alpha = alpha
        ks = self.kernel(x, q)  # [n, Q]
        v1 = chol.solve_lower(ks)
        mean = np.tile(c.prior_mean + ks.T @ alpha, (n_sets, 1))  # [B, Q]
        var = np.tile(c.signal_var - np.sum(v1 * v1, axis=0), (n_sets, 1))
        if h:
            # Rank-H Cholesky extension per set with its hypothetical observations (noise_var each).
            flat = hyp.reshape(-1, 2)  # [B*H, 2]
            sets = np.arange(n_sets)
            l21 = chol.solve_lower(self.kernel(x, flat)).T.reshape(n_sets, h, -1)  # [B, H, n]
            k22 = self.kernel(flat, flat).reshape(n_sets, h, n_sets, h)[sets, :, sets, :] + c.noise_var * np.eye(h)  # [B, H, H]
            l22 = cholesky(k22 - l21 @ l21.transpose(0, 2, 1), lower=True)
            # Innovation of the hypotheticals given the data, whitened: z = L22^-1 (y_h - m_h).
            z2 = solve_triangular(l22, ((vals - c.prior_mean) - l21 @ z1[:, 0])[:, :, None], lower=True, check_finite=False)
            kq = self.kernel(flat, q).reshape(n_sets, h, -1)  # [B, H, Q]
            v2 = solve_triangular(l22, kq - l21 @ v1, lower=True, check_finite=False)  # [B, H, Q]
            mean = mean + (v2.transpose(0, 2, 1) @ z2)[:, :, 0]
            var = var - np.sum(v2 * v2, axis=1)
        self._stats.solves += 1
        return mean, var

    def predict(self, query_m, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior mean / variance [Q] at ``query_m`` [Q, 2] given optional hypotheticals."""
        t0 = time.perf_counter()
        q, hyp, vals = check_prediction_inputs(self._stats, query_m, hypothetical_m, hypothetical_values)
        mean, var = self._posterior(q, hyp[None], vals[None])
        self._stats.predict_calls += 1
        self._stats.predict_time_s += time.perf_counter() - t0
        return Prediction(mean[0], var[0])

    def predict_global(self, query_m, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """The same as ``predict``: a GP has no local graph, its one belief is global."""
        return self.predict(query_m, hypothetical_m, hypothetical_values)

    def predict_local(self, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior at every node of the local roadmap; raises if none is set."""
        hyp, vals = check_hypothetical_inputs(self._stats, hypothetical_m, hypothetical_values)
        return self.predict(self._local_nodes(), hyp, vals)

    def predict_local_batch(self, hypothetical_m, hypothetical_values) -> Prediction:
        """``predict_local`` for B hypothetical sets at once ([B, H, 2], [B, H] -> mean, var
        [B, n]); the training data is solved once for all of them. Raises if no roadmap is set."""
        t0 = time.perf_counter()
        hyp, vals = check_hypothetical_batch(self._stats, hypothetical_m, hypothetical_values)
        mean, var = self._posterior(self._local_nodes(), hyp, vals)
        self._stats.predict_calls += len(vals)
        self._stats.predict_time_s += time.perf_counter() - t0
        return Prediction(mean, var)

    def predict_local_at_nodes(self, nodes, hypothetical_values) -> Prediction:
        """``predict_local_batch`` with the hypotheticals on roadmap nodes (``nodes`` [B, H] int,
        ``hypothetical_values`` [B, H] -> mean, var [B, n]). Raises if no roadmap is set."""
        pos = self._local_nodes()
        idx, vals = check_node_batch(self._stats, nodes, hypothetical_values, len(pos))
        return self.predict_local_batch(pos[idx], vals)

    def _local_nodes(self) -> np.ndarray:
        if self._roadmap is None:
            raise BeliefInputError("predict_local needs a local roadmap (set_local_roadmap)")
        return self._roadmap.positions_m

    @property
    def stats(self) -> ModelStats:
        return self._stats
