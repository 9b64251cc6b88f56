"""Run metrics: a per-control-step time series and the run summary.

``record`` takes the true pose (metrics may read ground truth; the seeker may not), the step's
SNR reading and the agent's telemetry. Cumulative SNR is the sum of the fresh, finite measured SNR
samples in dB (the paper's cumulative-reward metric); max SNR is the running maximum of those.
``distance_m`` and ``min_distance_m`` are horizontal (2-D): from the robot base's true (x, y) to the
transmitter's (x, y), the same distance ``mission.goal_radius_m`` is measured in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from scenarios.summary import MetricsSummary

COLUMNS = [
    "time_s", "x_m", "y_m", "yaw_rad", "snr_db", "snr_fresh", "max_snr_db", "cumulative_snr",
    "distance_m", "model_time_s", "planner_time_s", "planner_cpu_s", "n_measurements", "policy",
]
_COL = {name: k for k, name in enumerate(COLUMNS)}  # column -> index in a recorded row


class MetricsRecorder:
    """Records one row per control step; ``frame()`` -> DataFrame, ``summary(...)`` -> ``MetricsSummary``."""

    def __init__(self, transmitter_m, goal_radius_m: float = 2.0):
        tx = np.asarray(transmitter_m, dtype=float).reshape(-1)
        if tx.size < 2 or not np.all(np.isfinite(tx[:2])):
            raise ValueError(f"transmitter_m must hold a finite (x, y[, z]) position, got {transmitter_m!r}")
        if not (math.isfinite(goal_radius_m) and goal_radius_m > 0):
            raise ValueError(f"goal_radius_m must be positive, got {goal_radius_m!r}")
        self.transmitter_m = tx[:2].copy()
        self.goal_radius_m = float(goal_radius_m)
        self._rows: list[tuple] = []
        self._max_snr = -math.inf
        self._cum = 0.0
        self._min_dist = math.inf
        self._t_source: float | None = None

    def record(self, time_s: float, pose_true, snr_db: float = float("nan"), snr_fresh: bool = False,
               telemetry: Mapping[str, Any] | None = None) -> None:
        """Add one control step. ``pose_true`` [3] (x, y, yaw) or [2]; ``snr_db`` NaN when absent."""
        p = np.asarray(pose_true, dtype=float).reshape(-1)
        if p.size < 2 or not np.all(np.isfinite(p[:2])) or not math.isfinite(float(time_s)):
            raise ValueError(f"record: need finite time_s and pose_true, got time_s={time_s!r}, pose_true={pose_true!r}")
        snr = float(snr_db)
        fresh = bool(snr_fresh) and math.isfinite(snr)
        if fresh:
            self._max_snr = max(self._max_snr, snr)
            self._cum += snr
        d = float(np.linalg.norm(p[:2] - self.transmitter_m))
        self._min_dist = min(self._min_dist, d)
        if self._t_source is None and d <= self.goal_radius_m:
            self._t_source = float(time_s)
        tel = telemetry or {}
        self._rows.append((
            float(time_s), p[0], p[1], p[2] if p.size > 2 else float("nan"), snr, fresh,
            self._max_snr if math.isfinite(self._max_snr) else float("nan"), self._cum, d,
            float(tel.get("model_time_s", float("nan"))), float(tel.get("planner_time_s", float("nan"))),
            float(tel.get("planner_cpu_s", float("nan"))),
            int(tel.get("n_measurements", 0)), str(tel.get("policy", "")),
        ))

    def frame(self, start: int = 0) -> pd.DataFrame:
        """The time series from row ``start`` on as a DataFrame with ``COLUMNS``."""
        return pd.DataFrame(self._rows[start:], columns=COLUMNS)

    @property
    def reached(self) -> bool:
        return self._t_source is not None

    def summary(self, falls: int = 0, collisions: int = 0) -> MetricsSummary:
        """The run's figures so far; ``falls`` and ``collisions`` are the env's counts."""
        last = self._rows[-1] if self._rows else None
        return MetricsSummary(
            max_snr_db=self._max_snr if math.isfinite(self._max_snr) else None,
            cumulative_snr=self._cum,
            time_to_source_s=self._t_source,
            min_distance_m=self._min_dist if math.isfinite(self._min_dist) else None,
            final_distance_m=last[_COL["distance_m"]] if last else None,
            duration_s=(last[0] - self._rows[0][0]) if last else 0.0,
            n_steps=len(self._rows),
            n_measurements=last[_COL["n_measurements"]] if last else 0,
            falls=int(falls),
            collisions=int(collisions),
            goal_radius_m=self.goal_radius_m,
        )
