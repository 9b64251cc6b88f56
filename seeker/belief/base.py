"""The one interface every signal-belief model implements (factor graph, GP, GP limited).

Positions are 2-D world coordinates [m]; values are in model units (see ``SnrScale``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


class BeliefInputError(ValueError):
    """A non-finite or malformed input; the model is left unchanged."""


@dataclass(frozen=True)
class SnrScale:
    """Affine map from SNR [dB] to model units: ``(snr_db - min_db) / (max_db - min_db)``.

    The default spans a receiver's dynamic range, so values lie roughly in [0, 1].
    """

    min_db: float = -10.0
    max_db: float = 40.0

    def __post_init__(self):
        if not (np.isfinite(self.min_db) and np.isfinite(self.max_db) and self.max_db > self.min_db):
            raise ValueError(f"SnrScale needs finite min_db < max_db, got {self.min_db}, {self.max_db}")

    def to_model(self, snr_db):
        return (np.asarray(snr_db, dtype=float) - self.min_db) / (self.max_db - self.min_db)

    def to_db(self, value):
        return np.asarray(value, dtype=float) * (self.max_db - self.min_db) + self.min_db

    def var_to_db2(self, var):
        return np.asarray(var, dtype=float) * (self.max_db - self.min_db) ** 2


@dataclass(frozen=True)
class LocalRoadmap:
    """The local information roadmap handed to the belief: a lattice around the robot.

    ``positions_m`` [n, 2] node positions, ``p_occ`` [n] occupancy probabilities in [0, 1],
    ``edges`` [e, 2] int node-index pairs (undirected, each once: the robot's traversability
    lattice; the factor graph links a grid's cells from ``shape`` instead), ``shape`` (rows, cols)
    when the nodes are a row-major grid, ``center_m`` [2] the lattice centre it was built at.
    """

    positions_m: np.ndarray
    p_occ: np.ndarray
    edges: np.ndarray
    center_m: np.ndarray
    shape: tuple[int, int] | None = None

    def __post_init__(self):
        n = len(self.positions_m)
        if self.positions_m.shape != (n, 2) or self.p_occ.shape != (n,):
            raise BeliefInputError(
                f"LocalRoadmap: positions_m {self.positions_m.shape} and p_occ {self.p_occ.shape} disagree"
            )
        if self.edges.size and (self.edges.ndim != 2 or self.edges.shape[1] != 2 or self.edges.min() < 0 or self.edges.max() >= n):
            raise BeliefInputError(f"LocalRoadmap: edges must be [e, 2] indices into {n} nodes")
        if not (np.all(np.isfinite(self.positions_m)) and np.all(np.isfinite(self.p_occ))):
            raise BeliefInputError("LocalRoadmap: non-finite positions or occupancy probabilities")


GRID_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))  # (drow, dcol): each undirected 8-neighbour pair once


@functools.cache
def grid_links(rows: int, cols: int) -> np.ndarray:
    """The 8-neighbour links of a row-major ``rows`` x ``cols`` grid, each undirected pair once,
    by ``GRID_NEIGHBOURS`` (row-major within each) # [e, 2] (read-only: shared by every roadmap of
    that shape)."""
    grid = np.arange(rows * cols).reshape(rows, cols)
    pairs = []
    for dr, dc in GRID_NEIGHBOURS:
        c0, c1 = max(0, -dc), cols - max(0, dc)
        pairs.append(np.stack([grid[: rows - dr, c0:c1].ravel(), grid[dr:, c0 + dc : c1 + dc].ravel()], axis=1))
    e = np.concatenate(pairs)
    e.flags.writeable = False
    return e


def neighbours_csr(n: int, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each node's neighbours over the undirected ``edges`` # [e, 2] (int) of ``n`` nodes, CSR:
    node i's are ``idx[ptr[i]:ptr[i + 1]]`` (ptr # [n + 1], idx # [2 e]), in the order they appear
    in the first column, then the second."""
    src = np.concatenate([edges[:, 0], edges[:, 1]])
    dst = np.concatenate([edges[:, 1], edges[:, 0]])
    order = np.argsort(src, kind="stable")
    return np.searchsorted(src[order], np.arange(n + 1)), dst[order]

@dataclass(frozen=True)
class Prediction:
    """Posterior marginals at query points: ``mean`` [Q], ``var`` [Q] in model units (for a batch
    of hypothetical sets [B, Q])."""

    mean: np.ndarray
    var: np.ndarray


@dataclass
class ModelStats:
    """Counters and timings for the scaling study; times are wall seconds, summed."""

    n_measurements: int = 0  # measurements received (accepted)
    n_nodes: int = 0  # global nodes / GP training points
    solves: int = 0  # full or incremental solves
    local_solves: int = 0  # local graphs built and solved (one per new roadmap or stale graph)
    cache_hits: int = 0
    cache_misses: int = 0
    predict_calls: int = 0
    predict_time_s: float = 0.0
    update_time_s: float = 0.0
    roadmap_time_s: float = 0.0
    rejected_inputs: int = 0
    extra: dict = field(default_factory=dict)


@runtime_checkable
class SignalModel(Protocol):
    """A signal belief. Implementations: ``seeker.belief.make_model(name, **params)``."""

    name: str

    def add_measurement(self, position_m: np.ndarray, value: float, time_s: float) -> None:
        """Add a real measurement (``position_m`` [2], ``value`` in model units).
        Raises ``BeliefInputError`` on non-finite or absurd input, leaving the model unchanged."""

    def set_local_roadmap(self, roadmap: LocalRoadmap | None, robot_m: np.ndarray | None = None) -> None:
        """Install a new local roadmap (``None`` removes it) built for the robot at ``robot_m``
        [2] (default ``roadmap.center_m``); empties hypothetical caches. Raises
        ``BeliefInputError`` on a bad roadmap (no nodes, p_occ outside [0, 1], ...)."""

    def predict(
        self,
        query_m: np.ndarray,
        hypothetical_m: np.ndarray | None = None,
        hypothetical_values: np.ndarray | None = None,
    ) -> Prediction:
        """Posterior mean and variance at ``query_m`` [Q, 2], conditioned on hypothetical
        measurements at ``hypothetical_m`` [H, 2] with ``hypothetical_values`` [H]."""

    def predict_global(
        self,
        query_m: np.ndarray,
        hypothetical_m: np.ndarray | None = None,
        hypothetical_values: np.ndarray | None = None,
    ) -> Prediction:
        """Like ``predict`` but from the model's global belief only (never its local graph),
        without changing the model's state; what a global planner asks at far targets."""

    def predict_local(
        self, hypothetical_m: np.ndarray | None = None, hypothetical_values: np.ndarray | None = None
    ) -> Prediction:
        """Posterior at every node of the current local roadmap (fast path for the planner)."""

    def predict_local_batch(self, hypothetical_m: np.ndarray, hypothetical_values: np.ndarray) -> Prediction:
        """``predict_local`` for B hypothetical sets in one call: ``hypothetical_m`` [B, H, 2],
        ``hypothetical_values`` [B, H] -> ``mean``, ``var`` [B, n]; row b is what
        ``predict_local(hypothetical_m[b], hypothetical_values[b])`` answers (up to round-off)."""

    def predict_local_at_nodes(self, nodes: np.ndarray, hypothetical_values: np.ndarray) -> Prediction:
        """``predict_local_batch`` with every hypothetical on a node of the local roadmap (what a
        lattice planner conditions on): ``nodes`` [B, H] int indices into its ``positions_m``,
        ``hypothetical_values`` [B, H] -> ``mean``, ``var`` [B, n]; the same answer as
        ``predict_local_batch(positions_m[nodes], hypothetical_values)``. Raises
        ``BeliefInputError`` for an index outside the roadmap, a bad value, or no roadmap."""

    @property
    def stats(self) -> ModelStats: ...
