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
    check_hypothetical_inputs,
    check_measurement,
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
    def training_positions_m(self) -> np.ndarray:
        """Training positions [n, 2] (copy)."""
        return self._data["x"][: self._n].copy()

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
        c, d = self.config, self._data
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
        if len(x) + len(hyp) == 0:
            return np.full(len(q), c.prior_mean), np.full(len(q), c.signal_var)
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
        mean = c.prior_mean + ks.T @ alpha
        var = c.signal_var - np.sum(v1 * v1, axis=0)
        if len(hyp):
            # Rank-H Cholesky extension with the hypothetical observations (noise_var each).
            l21 = chol.solve_lower(self.kernel(x, hyp)).T  # [H, n]
            k22 = self.kernel(hyp, hyp) + c.noise_var * np.eye(len(hyp))
            l22 = cholesky(k22 - l21 @ l21.T, lower=True)
            # Innovation of the hypotheticals given the data, whitened: z = L22^-1 (y_h - m_h).
            z2 = solve_triangular(l22, (vals - c.prior_mean) - l21 @ z1[:, 0], lower=True, check_finite=False)
            v2 = solve_triangular(l22, self.kernel(hyp, q) - l21 @ v1, lower=True, check_finite=False)
            mean = mean + v2.T @ z2
            var = var - np.sum(v2 * v2, axis=0)
        self._stats.solves += 1
        return mean, var

    def predict(self, query_m, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior mean / variance [Q] at ``query_m`` [Q, 2] given optional hypotheticals."""
        t0 = time.perf_counter()
        q, hyp, vals = check_prediction_inputs(self._stats, query_m, hypothetical_m, hypothetical_values)
        mean, var = self._posterior(q, hyp, vals)
        self._stats.predict_calls += 1
        self._stats.predict_time_s += time.perf_counter() - t0
        return Prediction(mean, var)

    def predict_global(self, query_m, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """The same as ``predict``: a GP has no local graph, its one belief is global."""
        return self.predict(query_m, hypothetical_m, hypothetical_values)

    def predict_local(self, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior at every node of the local roadmap; raises if none is set."""
        hyp, vals = check_hypothetical_inputs(self._stats, hypothetical_m, hypothetical_values)
        if self._roadmap is None:
            raise BeliefInputError("predict_local needs a local roadmap (set_local_roadmap)")
        return self.predict(self._roadmap.positions_m, hyp, vals)

    @property
    def stats(self) -> ModelStats:
        return self._stats
