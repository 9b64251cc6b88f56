"""Test helpers: a tiny exact-GP stand-in signal model and a kinematic robot loop (no MuJoCo)."""

from __future__ import annotations

import numpy as np

from seeker.belief.base import LocalRoadmap, ModelStats, Prediction


class TinyGP:
    """Exact GP (squared exponential, length 3 m, prior var 1, prior mean 0.5, noise 0.01) that keeps
    one measurement per 0.5 m cell (the latest); implements seeker.belief.base.SignalModel."""

    name = "tiny_gp"

    def __init__(self, length_m=3.0, prior_var=1.0, noise_var=0.01, cell_m=0.5, prior_mean=0.5):
        self.length_m, self.prior_var, self.noise_var, self.cell_m = length_m, prior_var, noise_var, cell_m
        self.prior_mean = prior_mean
        self._pts: dict[tuple[int, int], tuple[np.ndarray, float]] = {}
        self._local: LocalRoadmap | None = None
        self._stats = ModelStats()

    def _k(self, a, b):
        d2 = np.sum((a[:, None, :] - b[None, :, :]) ** 2, axis=-1)
        return self.prior_var * np.exp(-0.5 * d2 / self.length_m**2)

    def add_measurement(self, position_m, value, time_s):
        p = np.asarray(position_m, dtype=float)
        key = tuple(np.floor(p / self.cell_m).astype(int))
        self._pts[key] = (p, float(value))
        self._stats.n_measurements += 1

    def set_local_roadmap(self, roadmap, robot_m=None):
        self._local = roadmap

    def predict(self, query_m, hypothetical_m=None, hypothetical_values=None):
        self._stats.predict_calls += 1
        q = np.atleast_2d(np.asarray(query_m, dtype=float))
        xs = [p for p, _ in self._pts.values()]
        ys = [v for _, v in self._pts.values()]
        if hypothetical_m is not None and len(hypothetical_m):
            xs += list(np.atleast_2d(hypothetical_m))
            ys += list(np.asarray(hypothetical_values, dtype=float))
        if not xs:
            return Prediction(np.full(len(q), self.prior_mean), np.full(len(q), self.prior_var))
        X, y = np.asarray(xs), np.asarray(ys) - self.prior_mean
        K = self._k(X, X) + self.noise_var * np.eye(len(X))
        Ks = self._k(q, X)
        L = np.linalg.cholesky(K)
        a = np.linalg.solve(L.T, np.linalg.solve(L, y))
        v = np.linalg.solve(L, Ks.T)
        return Prediction(self.prior_mean + Ks @ a, np.maximum(self.prior_var - np.sum(v * v, axis=0), 1e-9))

    def predict_global(self, query_m, hypothetical_m=None, hypothetical_values=None):
        return self.predict(query_m, hypothetical_m, hypothetical_values)

    def predict_local(self, hypothetical_m=None, hypothetical_values=None):
        return self.predict(self._local.positions_m, hypothetical_m, hypothetical_values)

    def predict_local_batch(self, hypothetical_m, hypothetical_values):
        rows = [self.predict_local(h, v) for h, v in zip(hypothetical_m, hypothetical_values, strict=True)]
        return Prediction(np.stack([p.mean for p in rows]), np.stack([p.var for p in rows]))

    def predict_local_at_nodes(self, nodes, hypothetical_values):
        return self.predict_local_batch(self._local.positions_m[np.asarray(nodes)], hypothetical_values)

    @property
    def stats(self):
        return self._stats


def make_obs(pose, time_s, truth, snr_fn, n_rays=180, max_range_m=20.0, snr=True):
    """An observation dict (sim.constants key strings) for a kinematic robot at ``pose``."""
    from _lidar import cast_scan

    r, h, d = cast_scan(truth, pose, n_rays=n_rays, max_range_m=max_range_m)
    s = float(snr_fn(pose[:2])) if snr else float("nan")
    return {"time_s": np.float64(time_s), "pose": np.asarray(pose, dtype=float), "pose_true": np.asarray(pose, dtype=float),
            "lidar_ranges": r, "lidar_hit": h, "lidar_directions": d, "lidar_fresh": np.bool_(True),
            "snr_db": np.float64(s), "snr_fresh": np.bool_(True), "antenna_height_m": np.float64(0.7)}


def step_kinematic(pose, cmd, dt, truth, radius_m=0.3):
    """Integrate a body-frame command; a move into an obstacle (disc of ``radius_m``) is refused."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    v = np.array([c * cmd[0] - s * cmd[1], s * cmd[0] + c * cmd[1]])
    new = pose.copy()
    new[:2] = pose[:2] + v * dt
    new[2] = (pose[2] + cmd[2] * dt + np.pi) % (2 * np.pi) - np.pi
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = new[:2] + radius_m * np.stack([np.cos(ang), np.sin(ang)], 1)
    if np.any(truth.is_occupied(np.vstack([new[None, :2], ring]))):
        new[:2] = pose[:2]
        return new, True
    return new, False
