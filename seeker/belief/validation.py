"""Input checks shared by every signal-belief model: a rejected input raises ``BeliefInputError``
naming the argument and leaves the model unchanged.

Finite is not enough: a coordinate beyond ``MAX_ABS_COORD_M`` or a value beyond
``MAX_ABS_VALUE`` would overflow the squared distances or the information sums of the posterior
(inf / NaN with a RuntimeWarning), so both are rejected as well.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from seeker.belief.base import BeliefInputError, LocalRoadmap, ModelStats

MAX_ABS_COORD_M = 1e6  # far beyond any site the robot could walk; squares stay well inside float range
MAX_ABS_VALUE = 1e6  # model units (SNR scaled to ~[0, 1]): 1e6 is 5e7 dB on the default scale


def check_points(name: str, pts) -> np.ndarray:
    """Positions [N, 2] (a single [2] point becomes [1, 2]), finite and within ``MAX_ABS_COORD_M``."""
    arr = np.asarray(pts, dtype=float)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise BeliefInputError(f"{name} must have shape [N, 2], got {arr.shape}")
    # one comparison on the hot path (planner queries); NaN fails it as well
    if arr.size and not np.abs(arr).max() <= MAX_ABS_COORD_M:
        if not np.all(np.isfinite(arr)):
            raise BeliefInputError(f"{name} contains non-finite values: {arr[~np.isfinite(arr).all(1)][:3].tolist()}")
        far = np.abs(arr).max(axis=1) > MAX_ABS_COORD_M
        raise BeliefInputError(f"{name} lies beyond +-{MAX_ABS_COORD_M:g} m: {arr[far][:3].tolist()}")
    return arr


def check_values(name: str, values, n: int) -> np.ndarray:
    """Values [n], finite and within ``MAX_ABS_VALUE``."""
    vals = np.asarray(values, dtype=float).reshape(-1)
    if vals.shape != (n,):
        raise BeliefInputError(f"{name} shape {vals.shape} does not match {n} positions")
    if vals.size and not np.abs(vals).max() <= MAX_ABS_VALUE:
        if not np.all(np.isfinite(vals)):
            raise BeliefInputError(f"{name} contains non-finite values: {vals[~np.isfinite(vals)][:3].tolist()}")
        big = vals[np.abs(vals) > MAX_ABS_VALUE]
        raise BeliefInputError(f"{name} beyond +-{MAX_ABS_VALUE:g} model units: {big[:3].tolist()}")
    return vals


def check_hypotheticals(hyp_m, hyp_values) -> tuple[np.ndarray, np.ndarray]:
    """A hypothetical set: positions [H, 2] and values [H] (H may be 0)."""
    if hyp_m is None and hyp_values is None:
        return np.zeros((0, 2)), np.zeros(0)
    if hyp_m is None or hyp_values is None:
        raise BeliefInputError("hypothetical_m and hypothetical_values must be given together")
    pts = np.asarray(hyp_m, dtype=float)
    if pts.size == 0:
        pts = pts.reshape(0, 2)
    pts = check_points("hypothetical_m", pts)
    return pts, check_values("hypothetical_values", hyp_values, len(pts))


def check_hypothetical_batch(stats: ModelStats, hyp_m, hyp_values) -> tuple[np.ndarray, np.ndarray]:
    """B hypothetical sets of H each: positions [B, H, 2] and values [B, H] (B >= 1, H may be 0),
    each checked as ``check_hypotheticals``; a rejected call is counted in ``stats.rejected_inputs``."""
    with counted(stats):
        pts = np.asarray(hyp_m, dtype=float)
        vals = np.asarray(hyp_values, dtype=float)
        if pts.ndim != 3 or pts.shape[2] != 2 or len(pts) == 0:
            raise BeliefInputError(f"hypothetical_m must have shape [B, H, 2] with B >= 1, got {pts.shape}")
        if vals.shape != pts.shape[:2]:
            raise BeliefInputError(f"hypothetical_values shape {vals.shape} does not match hypothetical_m {pts.shape[:2]}")
        check_points("hypothetical_m", pts.reshape(-1, 2))
        check_values("hypothetical_values", vals.reshape(-1), vals.size)
    return pts, vals


def check_node_batch(stats: ModelStats, nodes, values, n_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """B hypothetical sets of H roadmap nodes each: indices [B, H] into ``n_nodes`` nodes (B >= 1,
    H may be 0) and values [B, H] as ``check_values``; a rejected call is counted in
    ``stats.rejected_inputs``."""
    with counted(stats):
        idx = np.asarray(nodes)
        vals = np.asarray(values, dtype=float)
        if idx.ndim != 2 or len(idx) == 0:
            raise BeliefInputError(f"nodes must have shape [B, H] with B >= 1, got {idx.shape}")
        if idx.size and idx.dtype.kind not in "iu":
            raise BeliefInputError(f"nodes must be integer roadmap indices, got dtype {idx.dtype}")
        if vals.shape != idx.shape:
            raise BeliefInputError(f"hypothetical_values shape {vals.shape} does not match nodes {idx.shape}")
        if idx.size and not (0 <= idx.min() and idx.max() < n_nodes):
            bad = idx[(idx < 0) | (idx >= n_nodes)]
            raise BeliefInputError(f"nodes must index the roadmap's {n_nodes} nodes, got {bad[:3].tolist()}")
        check_values("hypothetical_values", vals.reshape(-1), vals.size)
    return idx.astype(np.int64, copy=False), vals


def check_prediction_inputs(stats: ModelStats, query_m, hyp_m, hyp_values) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A query's inputs: (query [Q, 2], hypotheticals [H, 2], values [H]); a rejected call is
    counted in ``stats.rejected_inputs`` before the error propagates."""
    with counted(stats):
        q = check_points("query_m", query_m)
        hyp, vals = check_hypotheticals(hyp_m, hyp_values)
    return q, hyp, vals


def check_hypothetical_inputs(stats: ModelStats, hyp_m, hyp_values) -> tuple[np.ndarray, np.ndarray]:
    """``check_hypotheticals`` with the rejection counted in ``stats.rejected_inputs``."""
    with counted(stats):
        return check_hypotheticals(hyp_m, hyp_values)


def check_measurement(position_m, value, time_s) -> tuple[np.ndarray, float, float]:
    """One measurement: (position [2], value, time)."""
    pos = np.asarray(position_m, dtype=float).reshape(-1)
    if pos.shape != (2,):
        raise BeliefInputError(f"position_m must have shape [2], got {np.shape(position_m)}")
    pos = check_points("position_m", pos)[0]
    try:
        v = float(value)
        t = float(time_s)
    except (TypeError, ValueError) as exc:
        raise BeliefInputError(f"value {value!r} / time_s {time_s!r} must be numbers") from exc
    check_values("value", [v], 1)
    if not np.isfinite(t):
        raise BeliefInputError(f"time_s is not finite: {t}")
    return pos, v, t


def check_stream(positions_m, values, times_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A measurement stream: positions [N, 2], values [N], times [N] (default 0..N-1)."""
    pts = check_points("positions_m", positions_m)
    vals = check_values("values", values, len(pts))
    times = np.arange(len(pts), dtype=float) if times_s is None else np.asarray(times_s, dtype=float).reshape(-1)
    if times.shape != (len(pts),) or not np.all(np.isfinite(times)):
        raise BeliefInputError(f"times_s must be finite with shape ({len(pts)},), got {times.shape}")
    return pts, vals, times


def check_roadmap(roadmap) -> LocalRoadmap | None:
    """A local roadmap every model accepts: at least one node, p_occ in [0, 1], positions within
    ``MAX_ABS_COORD_M``, ``shape`` (if given) matching the node count. ``None`` passes."""
    if roadmap is None:
        return None
    if not isinstance(roadmap, LocalRoadmap):
        raise BeliefInputError(f"roadmap must be a LocalRoadmap, got {type(roadmap).__name__}")
    n = len(roadmap.positions_m)
    if n == 0:
        raise BeliefInputError("roadmap has no nodes")
    if np.any(roadmap.p_occ < 0) or np.any(roadmap.p_occ > 1):
        bad = roadmap.p_occ[(roadmap.p_occ < 0) | (roadmap.p_occ > 1)]
        raise BeliefInputError(f"roadmap.p_occ must lie in [0, 1], got {bad[:3].tolist()}")
    if roadmap.shape is not None and roadmap.shape[0] * roadmap.shape[1] != n:
        raise BeliefInputError(f"roadmap.shape {roadmap.shape} does not match {n} nodes")
    check_points("roadmap.positions_m", roadmap.positions_m)
    check_points("roadmap.center_m", roadmap.center_m)
    return roadmap


@contextmanager
def counted(stats: ModelStats):
    """Count a ``BeliefInputError`` raised inside the block in ``stats.rejected_inputs``; re-raise it."""
    try:
        yield
    except BeliefInputError:
        stats.rejected_inputs += 1
        raise
