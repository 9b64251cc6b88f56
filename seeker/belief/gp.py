"""The paper's Gaussian-process baselines: full GP and GP (limited) to the k nearest measurements.

Squared-exponential kernel k(a, b) = signal_var * exp(-|a - b|^2 / (2 length_scale^2)), constant
prior mean, exact inference by Cholesky. A new training point is made only after moving more than
d_min_m from the last one; a closer measurement is averaged into the last point, whose noise
becomes noise_var / count (the same information as the factor graph's stacked unary factors).
The full GP's Cholesky factor is extended by one row per new point (O(n^2)); hypothetical
measurements are extra observations (noise_var each) appended by a rank-H Cholesky extension.
GP (limited) factors only the ``limit_k`` training points nearest the robot (the local roadmap
centre, else the last measurement position) at each inference.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular
from scipy.spatial.distance import cdist

from seeker.belief.base import BeliefInputError, LocalRoadmap, ModelStats, Prediction
from seeker.belief.config import GPConfig
from seeker.belief.factor_graph import _check_points, check_measurement, check_prediction_inputs


class GPModel:
    """Exact squared-exponential GP signal belief (``limit_k`` None: full; else limited)."""

    def __init__(self, config: GPConfig | None = None):
        self.config = config or GPConfig()
        self.name = "gp" if self.config.limit_k is None else "gp_limited"
        self._x = np.zeros((256, 2))  # [cap, 2] training positions
        self._ysum = np.zeros(256)  # sum of values per training point
        self._cnt = np.zeros(256)  # measurements averaged into each point
        self._n = 0
        self._chol = np.zeros((256, 256)) if self.config.limit_k is None else None  # lower L of K + D
        self._alpha: np.ndarray | None = None
        self._chol_f: np.ndarray | None = None  # contiguous copy of the n x n factor
        self._last_pos: np.ndarray | None = None
        self._roadmap: LocalRoadmap | None = None
        self._stats = ModelStats()

    # ------------------------------------------------------------------ training data
    def kernel(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Kernel matrix [len(a), len(b)] between point sets a [A, 2] and b [B, 2]."""
        d2 = cdist(a, b, "sqeuclidean")
        return self.config.signal_var * np.exp(-0.5 * d2 / self.config.length_scale_m**2)

    @property
    def training_positions_m(self) -> np.ndarray:
        """Training positions [n, 2] (copy)."""
        return self._x[: self._n].copy()

    @property
    def training_values(self) -> np.ndarray:
        """Averaged training values [n] (copy)."""
        return self._ysum[: self._n] / self._cnt[: self._n]

    @property
    def training_noise_var(self) -> np.ndarray:
        """Per-point observation noise [n]: noise_var / count."""
        return self.config.noise_var / self._cnt[: self._n]

    def _grow(self):
        cap = 2 * len(self._ysum)
        for name in ("_ysum", "_cnt"):
            arr = getattr(self, name)
            new = np.zeros(cap)
            new[: len(arr)] = arr
            setattr(self, name, new)
        x = np.zeros((cap, 2))
        x[: self._n] = self._x[: self._n]
        self._x = x

    def add_measurement(self, position_m, value, time_s) -> None:
        """Add a measurement (``position_m`` [2] m, ``value`` model units); raises
        ``BeliefInputError`` on non-finite input, leaving the model unchanged."""
        try:
            pos, v, _ = check_measurement(position_m, value, time_s)
        except BeliefInputError:
            self._stats.rejected_inputs += 1
            raise
        t0 = time.perf_counter()
        new = self._n == 0 or float(np.hypot(*(pos - self._x[self._n - 1]))) > self.config.d_min_m
        if new:
            if self._n == len(self._ysum):
                self._grow()
            i = self._n
            self._x[i] = pos
            self._ysum[i] = v
            self._cnt[i] = 1.0
            self._n += 1
            if self._chol is not None:
                self._extend_row(i)
        else:
            i = self._n - 1
            self._ysum[i] += v
            self._cnt[i] += 1.0
            if self._chol is not None:
                # The last point is the last row of L: only its diagonal depends on its noise.
                row = self._chol[i, :i]
                kii = self.config.signal_var + self.config.noise_var / self._cnt[i]
                self._chol[i, i] = np.sqrt(kii - row @ row)
        self._alpha = None
        self._chol_f = None
        self._last_pos = pos
        self._stats.n_measurements += 1
        self._stats.n_nodes = self._n
        self._stats.update_time_s += time.perf_counter() - t0

    def add_measurements(self, positions_m, values, times_s=None) -> None:
        """Add a stream ([N, 2], [N], [N]); validated first. The full GP is refactored once
        (one O(n^3) Cholesky) instead of N row extensions."""
        pts = _check_points("positions_m", positions_m, allow_none=False)
        vals = np.asarray(values, dtype=float).reshape(-1)
        if vals.shape != (len(pts),) or not np.all(np.isfinite(vals)):
            raise BeliefInputError(f"values must be finite with shape ({len(pts)},), got {vals.shape}")
        chol, self._chol = self._chol, None
        try:
            for p, v in zip(pts, vals, strict=True):
                self.add_measurement(p, v, 0.0)
        finally:
            self._chol = chol
        if chol is not None and self._n:
            n = self._n
            if len(self._chol) < n:
                self._chol = np.zeros((n + n // 4, n + n // 4))
            k = self.kernel(self._x[:n], self._x[:n])
            k[np.diag_indices(n)] += self.training_noise_var
            self._chol[:n, :n] = cholesky(k, lower=True)
        self._alpha = None
        self._chol_f = None

    def _extend_row(self, i: int):
        """Row i of L for K + D with rows < i fixed (rank-one Cholesky extension, O(i^2))."""
        if i >= len(self._chol):
            cap = max(2 * len(self._chol), i + 1)
            ch = np.zeros((cap, cap))
            ch[:i, :i] = self._chol[:i, :i]
            self._chol = ch
        x = self._x[i : i + 1]
        kii = self.config.signal_var + self.config.noise_var / self._cnt[i]
        if i == 0:
            self._chol[0, 0] = np.sqrt(kii)
            return
        kvec = self.kernel(self._x[:i], x)[:, 0]
        row = solve_triangular(self._chol[:i, :i], kvec, lower=True, check_finite=False)
        self._chol[i, :i] = row
        self._chol[i, i] = np.sqrt(kii - row @ row)

    # ------------------------------------------------------------------ inference
    def set_local_roadmap(self, roadmap: LocalRoadmap | None) -> None:
        """Install the local roadmap whose nodes ``predict_local`` answers for."""
        if roadmap is not None and not isinstance(roadmap, LocalRoadmap):
            raise BeliefInputError(f"roadmap must be a LocalRoadmap, got {type(roadmap).__name__}")
        t0 = time.perf_counter()
        self._roadmap = roadmap
        self._stats.roadmap_time_s += time.perf_counter() - t0

    def robot_position_m(self) -> np.ndarray | None:
        """Where GP (limited) centres its neighbourhood: roadmap centre, else last measurement."""
        if self._roadmap is not None:
            return np.asarray(self._roadmap.center_m, dtype=float)
        return self._last_pos

    def active_indices(self) -> np.ndarray:
        """Training-point indices used at inference: all, or the limit_k nearest the robot."""
        k = self.config.limit_k
        if k is None or self._n <= k:
            return np.arange(self._n)
        d = np.linalg.norm(self._x[: self._n] - self.robot_position_m(), axis=1)
        return np.sort(np.argpartition(d, k - 1)[:k])

    def _posterior(self, q: np.ndarray, hyp: np.ndarray, vals: np.ndarray):
        c = self.config
        if self._chol is not None:
            idx = None
            n = self._n
            if self._chol_f is None:
                # One Fortran-ordered copy per training-set change, so the triangular solves
                # below do not each copy the strided n x n view.
                self._chol_f = np.asfortranarray(self._chol[:n, :n])
            chol = self._chol_f
            x = self._x[:n]
            y = self.training_values - c.prior_mean
        else:
            idx = self.active_indices()
            x = self._x[idx]
            n = len(idx)
            k = self.kernel(x, x)
            k[np.diag_indices(n)] += c.noise_var / self._cnt[idx]
            chol = cholesky(k, lower=True) if n else np.zeros((0, 0))
            y = self._ysum[idx] / self._cnt[idx] - c.prior_mean
        if len(x) + len(hyp) == 0:
            return np.full(len(q), c.prior_mean), np.full(len(q), c.signal_var)
        # Posterior from the (possibly extended) factor [[L, 0], [L21, L22]] by partitioned
        # triangular solves; alpha = K^-1 y depends on the training data only (full GP: cached).
        if idx is None and self._alpha is not None:
            alpha = self._alpha
        else:
            alpha = cho_solve((chol, True), y, check_finite=False) if n else np.zeros(0)
            if idx is None:
                self._alpha = alpha
        ks = self.kernel(x, q)  # [n, Q]
        v1 = solve_triangular(chol, ks, lower=True, check_finite=False) if n else np.zeros((0, len(q)))
        mean = c.prior_mean + ks.T @ alpha
        var = c.signal_var - np.sum(v1 * v1, axis=0)
        if len(hyp):
            # Rank-H Cholesky extension with the hypothetical observations (noise_var each).
            k12 = self.kernel(x, hyp)  # [n, H]
            l21 = solve_triangular(chol, k12, lower=True, check_finite=False).T if n else np.zeros((len(hyp), 0))
            k22 = self.kernel(hyp, hyp) + c.noise_var * np.eye(len(hyp))
            l22 = cholesky(k22 - l21 @ l21.T, lower=True)
            # Innovation of the hypotheticals given the data, whitened: z = L22^-1 (y_h - m_h).
            z1 = solve_triangular(chol, y, lower=True, check_finite=False) if n else np.zeros(0)
            z2 = solve_triangular(l22, (vals - c.prior_mean) - l21 @ z1, lower=True, check_finite=False)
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

    def predict_local(self, hypothetical_m=None, hypothetical_values=None) -> Prediction:
        """Posterior at every node of the local roadmap; raises if none is set."""
        if self._roadmap is None:
            raise BeliefInputError("predict_local needs a local roadmap (set_local_roadmap)")
        return self.predict(self._roadmap.positions_m, hypothetical_m, hypothetical_values)

    @property
    def stats(self) -> ModelStats:
        return self._stats
