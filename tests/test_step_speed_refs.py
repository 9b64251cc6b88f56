"""The per-step path's compiled and plain-float rewrites against the numpy formulations they
replaced (kept here as the references), to the bit: a changed float operation would change the
closed loop's decisions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seeker.agent import _scan_returns
from seeker.planner import FollowerConfig, PathFollower, VelocityLimits
from seeker.planner.follower import _about_centre, _near_returns
from seeker.readings import Readings, ReadingsError
from seeker.world.footprint import Footprint, _per_turn, box_corners
from seeker.world.grid import GridConfig, OccupancyMap
from seeker.world.scan_kernel import longest_segment


def _turn_pieces_reference(fp: Footprint, xy, yaw_from, yaw_to):
    """The numpy formulation of ``Footprint._turn_piece_batch``, split per turn."""
    cfg = fp.config
    n_piece, step, grow = [], [], []
    for a, b in zip(yaw_from.tolist(), yaw_to.tolist(), strict=True):
        delta = math.remainder(b - a, 2 * math.pi)
        n = max(1, math.ceil(abs(delta) / cfg.plan_turn_step_rad))
        n_piece.append(n)
        step.append(delta / n)
        grow.append(cfg.plan_margin_m + (fp.circumradius_m + cfg.plan_margin_m) * (1 - math.cos(0.5 * step[-1])))
    owner = np.repeat(np.arange(len(n_piece)), np.asarray(n_piece) + 1)
    first = np.cumsum([0] + [n + 1 for n in n_piece])[:-1]
    k = np.arange(len(owner)) - first[owner]
    poses = np.column_stack([xy[owner], yaw_from[owner] + np.asarray(step)[owner] * k])
    grow_p = np.asarray(grow)[owner]
    corners = box_corners(poses, fp.half_length_m + grow_p, fp.half_width_m + grow_p)
    a = np.flatnonzero(k < np.asarray(n_piece)[owner])
    pairs = np.concatenate([corners[a], corners[a + 1]], axis=1)
    d = pairs - xy[owner[a]][:, None, :]
    order = np.argsort(np.arctan2(d[..., 1], d[..., 0]), axis=1)
    return np.split(np.take_along_axis(pairs, order[..., None], axis=1), np.cumsum(n_piece)[:-1])


@pytest.mark.parametrize("margin", [0.0, 0.1])
def test_turn_pieces_equal_the_numpy_formulation(margin):
    from seeker.world.footprint import FootprintConfig

    fp = Footprint(FootprintConfig(plan_margin_m=margin))
    rng = np.random.default_rng(11)
    for _ in range(100):
        t = int(rng.integers(1, 6))
        xy = rng.uniform(-20, 20, (t, 2))
        yaw_from, yaw_to = rng.uniform(-math.pi, math.pi, t), rng.uniform(-math.pi, math.pi, t)
        got = _per_turn(*fp._turn_piece_batch(xy, yaw_from, yaw_to))
        ref = _turn_pieces_reference(fp, xy, yaw_from, yaw_to)
        assert len(got) == len(ref)
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_array_equal(g, r)


def _sweep_boxes_reference(fp: Footprint, waypoints, skip_m):
    """The numpy-scalar loop of ``Footprint.sweep``: (boxes, turning waypoint indices)."""
    cfg = fp.config
    w = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    seg = np.diff(w, axis=0)
    lens = np.linalg.norm(seg, axis=1)
    keep = lens > 1e-9
    w = np.vstack([w[:1], w[1:][keep]])
    seg, lens = seg[keep], lens[keep]
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    arc = np.concatenate([[0.0], np.cumsum(lens)])
    end, m = cfg.plan_check_length_m, cfg.plan_margin_m
    boxes, turns = [], []
    for i in range(len(seg)):
        a, b = max(arc[i], skip_m), min(arc[i + 1], end)
        if b > a:
            mid = w[i] + seg[i] / lens[i] * (0.5 * (a + b) - arc[i])
            boxes.append((float(mid[0]), float(mid[1]), float(heading[i]), (b - a) + 2 * (fp.half_length_m + m), 2 * (fp.half_width_m + m)))
        if i > 0 and skip_m <= arc[i] <= end and abs(math.remainder(heading[i] - heading[i - 1], 2 * math.pi)) > 1e-6:
            turns.append(i)
    return boxes, _turn_pieces_reference(fp, w[turns], heading[[i - 1 for i in turns]], heading[turns]) if turns else []


def assert_sweep_equals_reference(fp: Footprint, w: np.ndarray, skip_m: float) -> None:
    """``fp.sweep(w, skip_m)`` equals ``_sweep_boxes_reference``: the same boxes, and each turn's
    pieces to the bit."""
    boxes, turns = fp.sweep(w, skip_m)
    ref_boxes, ref_turns = _sweep_boxes_reference(fp, w, skip_m)
    assert boxes == ref_boxes
    assert len(turns) == len(ref_turns)
    for g, r in zip(turns, ref_turns, strict=True):
        np.testing.assert_array_equal(g, r)


def test_sweep_equals_the_numpy_formulation_on_long_and_short_paths():
    fp = Footprint()
    rng = np.random.default_rng(12)
    for trial in range(200):
        w = np.cumsum(rng.normal(scale=rng.uniform(0.3, 4.0), size=(int(rng.integers(2, 25)), 2)), axis=0)
        if trial % 5 == 0 and len(w) > 4:
            w[3:5] = w[2]  # repeated waypoints
        assert_sweep_equals_reference(fp, w, float(rng.choice([0.0, fp.half_length_m, 3.0])))


def test_returns_about_centre_and_near_selection_equal_numpy():
    fp = Footprint()
    rng = np.random.default_rng(13)
    for _ in range(50):
        ret = rng.uniform(-6, 6, (int(rng.integers(0, 400)), 2))
        pts, sq, clear = _about_centre(ret, fp.lidar_offset_m, fp.half_length_m, fp.half_width_m)
        ref_pts = ret + fp.lidar_offset_m
        np.testing.assert_array_equal(pts, ref_pts)
        np.testing.assert_array_equal(sq, np.einsum("ij,ij->i", ref_pts, ref_pts))
        np.testing.assert_array_equal(clear, fp.clearance(np.zeros((1, 3)), ref_pts)[0])
        reach = float(rng.uniform(0.5, 4.0))
        near, least = _near_returns(pts, sq, clear, reach * reach)
        mask = sq < reach * reach
        np.testing.assert_array_equal(near, pts[mask])
        assert least == (clear[mask].min() if mask.any() else np.inf)


def test_points_at_and_track_equal_the_plain_formulations():
    rng = np.random.default_rng(14)
    f = PathFollower(FollowerConfig(), VelocityLimits())
    for _ in range(100):
        f.set_path(np.cumsum(rng.normal(scale=1.5, size=(int(rng.integers(2, 15)), 2)), axis=0))
        if len(f.path) < 2:
            continue
        s = rng.uniform(-2.0, f._cum[-1] + 2.0, 9)
        np.testing.assert_array_equal(f.points_at(s), np.array([f._point_at(v) for v in s.tolist()]))
    accel = f._accel
    twist, sent, t0 = np.zeros(3), None, 0.0
    for k in range(200):
        cmd, t = rng.uniform(-1.0, 1.0, 3), 0.05 * k + rng.uniform(0.0, 0.02)
        f.track(cmd, t)
        if sent is not None:
            step = accel * max(t - t0, 0.0)
            twist = twist + np.clip(sent - twist, -step, step)
        sent, t0 = cmd.copy(), t
        np.testing.assert_array_equal(f.base_twist, twist)


def test_scan_returns_and_longest_segment_equal_numpy():
    rng = np.random.default_rng(15)
    for _ in range(50):
        n = int(rng.integers(0, 400))
        ranges = rng.uniform(0.1, 30.0, n)
        ranges[rng.uniform(size=n) < 0.1] = np.inf
        ranges[rng.uniform(size=n) < 0.05] = np.nan
        hit = rng.uniform(size=n) < 0.8
        dirs = rng.normal(size=(n, 3))
        n_finite, ret = _scan_returns(ranges, hit, dirs, 0.26)
        use = np.isfinite(ranges) & hit & (np.abs(dirs[:, 2]) < 0.26)
        assert n_finite == np.count_nonzero(np.isfinite(ranges))
        np.testing.assert_array_equal(ret, dirs[use, :2] * ranges[use, None])
        a, b = rng.uniform(-10, 10, (max(n, 1), 2)), rng.uniform(-10, 10, (max(n, 1), 2))
        d = b - a
        assert longest_segment(a, b) == np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]).max()


def test_segment_clear_sample_count_follows_the_longest_segment():
    """Samples every half cell of the longest segment: a thin wall crossed only by the long
    segment's samples blocks it; the short one beside it stays clear."""
    g = OccupancyMap(GridConfig(robot_radius_m=0.0), np.zeros(2))
    iy, ix = g.index(np.array([[2.05, 0.0], [2.05, 1.0]]))
    g.inflated[iy, ix] = True
    clear = g.segment_clear(np.array([[0.0, 0.0], [0.0, 1.0]]), np.array([[4.0, 0.0], [1.0, 1.0]]))
    assert clear.tolist() == [False, True]


def test_readings_scalar_with_several_values_is_an_error_naming_the_key():
    obs = {"time_s": np.asarray(1.0), "pose": np.zeros(3), "snr_db": np.zeros(2)}
    with pytest.raises(ReadingsError, match="'snr_db'"):
        Readings.from_observation(obs)
    r = Readings.from_observation({"time_s": np.float32(1.5), "pose": np.zeros(3), "snr_db": np.asarray([3.0]), "snr_fresh": np.asarray(True)})
    assert (r.time_s, r.snr_db, r.snr_fresh, r.lidar_fresh) == (1.5, 3.0, True, False)
    assert math.isnan(r.antenna_height_m)


def _occupied_rectangles_reference(cells):
    """The numpy formulation of ``occupied_rectangles``."""
    h, w = cells.shape
    pad = np.zeros((h, w + 2), dtype=np.int8)
    pad[:, 1:-1] = cells
    d = np.diff(pad, axis=1)
    r0, c0 = np.nonzero(d == 1)
    _, c1 = np.nonzero(d == -1)
    if len(r0) == 0:
        return np.zeros((0, 4), dtype=np.int64)
    order = np.lexsort((r0, c1, c0))
    r0, c0, c1 = r0[order], c0[order], c1[order]
    new = np.ones(len(r0), dtype=bool)
    new[1:] = (c0[1:] != c0[:-1]) | (c1[1:] != c1[:-1]) | (r0[1:] != r0[:-1] + 1)
    first = np.flatnonzero(new)
    last = np.append(first[1:], len(r0)) - 1
    return np.stack([r0[first], r0[last] + 1, c0[first], c1[first]], axis=1).astype(np.int64)


def test_occupied_rectangles_equal_the_numpy_formulation():
    from seeker.world.footprint import occupied_rectangles

    rng = np.random.default_rng(16)
    for trial in range(100):
        h, w = int(rng.integers(0, 40)), int(rng.integers(1, 40))
        cells = rng.random((h, w)) < rng.uniform(0.0, 0.9)
        if trial % 3 == 0:
            cells[:, int(rng.integers(0, w))] = True  # long vertical runs to merge
        np.testing.assert_array_equal(occupied_rectangles(cells), _occupied_rectangles_reference(cells))
