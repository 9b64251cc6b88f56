"""The compiled whole-scan integration against the per-ray numpy code it replaced (kept here as the
reference), and the incremental layers (inflation, occupied bounds, global roadmap) against
dense recomputations on the same grid."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from _lidar import cast_scan
from scipy import ndimage

from seeker.world import GridConfig, WorldBelief, WorldConfig
from seeker.world.grid import OccupancyMap
from seeker.world.roadmap import _DETOUR, GlobalRoadmap
from seeker.world.roadmap_kernel import NEIGH8
from seeker.world.scan_kernel import simplify_cells, windows_connected
from sim.geometry import occupancy_grid
from sim.layout import Layout

LAYOUT = Layout(
    footprint=dict(size_x_m=24.0, size_y_m=14.0),
    outer_walls=dict(thickness_m=0.3),
    walls=[dict(start_m=(12.0, 0.3), end_m=(12.0, 9.0), thickness_m=0.2)],
    pillars=[dict(origin_m=(5.0, 4.0), spacing_m=(4.0, 4.0), count=(2, 2), size_m=0.6)],
)
TRUTH = occupancy_grid(LAYOUT, 0.05)


# ---- reference: the per-ray integration (sampled every half cell, de-duplicated with unique) ----
class _RefGrid:
    def __init__(self, config: GridConfig, center_m):
        self.config, self.res = config, config.resolution_m
        n = int(math.ceil(2 * config.half_extent_m / config.resolution_m))
        self.origin = np.asarray(center_m, dtype=float)[:2] - n * config.resolution_m / 2
        self.shape = (n, n)
        self.log_odds = np.zeros(self.shape, dtype=np.float32)
        self.observed = np.zeros(self.shape, dtype=bool)

    def index(self, xy):
        ij = np.floor((np.atleast_2d(xy) - self.origin) / self.res).astype(np.int64)
        return ij[:, 1], ij[:, 0]

    def integrate(self, pose, ranges_m, hit, directions):
        cfg = self.config
        finite = np.isfinite(ranges_m) & np.all(np.isfinite(directions), axis=1)
        d2 = directions[:, :2]
        horiz = np.linalg.norm(d2, axis=1)
        elev_ok = np.abs(directions[:, 2]) <= math.sin(cfg.max_elevation_rad) * np.linalg.norm(directions, axis=1)
        use = finite & elev_ok & (horiz > 1e-6) & (ranges_m > 0)
        if not np.any(use):
            return None
        c, s = math.cos(pose[2]), math.sin(pose[2])
        dw = d2[use] / horiz[use, None]
        dw = np.stack([c * dw[:, 0] - s * dw[:, 1], s * dw[:, 0] + c * dw[:, 1]], axis=1)
        r, h = ranges_m[use] * horiz[use], hit[use]
        free_len = np.maximum(np.where(h, r - 0.75 * self.res, np.minimum(r, cfg.no_return_clear_m)), 0.0)
        step = 0.5 * self.res
        t = np.arange(int(math.ceil(free_len.max() / step)) + 1) * step
        pts = pose[None, None, :2] + dw[:, None, :] * t[None, :, None]
        fy, fx = self.index(pts[t[None, :] < free_len[:, None]])
        ny, nx = self.shape
        ok = (fy >= 0) & (fy < ny) & (fx >= 0) & (fx < nx)
        free = np.unique(fy[ok] * nx + fx[ok])
        hy, hx = self.index(pose[None, :2] + dw[h] * r[h, None])
        ok = (hy >= 0) & (hy < ny) & (hx >= 0) & (hx < nx)
        hits = np.unique(hy[ok] * nx + hx[ok])
        free = np.setdiff1d(free, hits, assume_unique=True)
        lo = self.log_odds.reshape(-1)
        lo[free] -= cfg.log_odds_miss
        lo[hits] += cfg.log_odds_hit
        touched = np.concatenate([free, hits])
        if touched.size == 0:
            return None
        lo[touched] = np.clip(lo[touched], -cfg.log_odds_clamp, cfg.log_odds_clamp)
        self.observed.reshape(-1)[touched] = True
        ty, tx = np.divmod(touched, nx)
        return int(ty.min()), int(ty.max()) + 1, int(tx.min()), int(tx.max()) + 1


def _scans(seed: int, n: int):
    """Lidar scans from random poses in the layout, with noise, dropouts and steep rays."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        pose = np.array([rng.uniform(1.0, 23.0), rng.uniform(1.0, 13.0), rng.uniform(-np.pi, np.pi)])
        r, h, d = cast_scan(TRUTH, pose, n_rays=360, max_range_m=rng.choice([8.0, 30.0]))
        r = r + rng.normal(0, 0.03, len(r)) * h  # noisy returns flip cells at obstacle edges
        r[rng.random(len(r)) < 0.02] = np.nan
        d = d.copy()
        d[rng.random(len(d)) < 0.05, 2] = 0.5  # floor / ceiling rays are not mapped
        yield pose, r, h, d


def _inflated_reference(g: OccupancyMap) -> np.ndarray:
    disc_r = (g.inflate_cells + 0.3) * g.resolution_m
    return ndimage.distance_transform_edt(~g.occupied) * g.resolution_m <= disc_r


@pytest.mark.parametrize("config", [GridConfig(), GridConfig(resolution_m=0.1, half_extent_m=15.0, robot_radius_m=0.45),
                                    GridConfig(robot_radius_m=0.0, half_extent_m=12.0)])
def test_scan_integration_matches_the_per_ray_reference(config):
    # half_extent 12-15 m from (12, 7): rays leave the map, so the in-map test is exercised too
    g, ref = OccupancyMap(config, np.array([12.0, 7.0])), _RefGrid(config, np.array([12.0, 7.0]))
    for pose, r, h, d in _scans(0, 25):
        assert g.integrate_scan(pose, r, h, d) == ref.integrate(pose, r, h, d)
        np.testing.assert_array_equal(g.log_odds, ref.log_odds)  # bit for bit
        np.testing.assert_array_equal(g.observed, ref.observed)
    np.testing.assert_array_equal(g.occupied, ref.log_odds > config.occupied_log_odds)
    np.testing.assert_array_equal(g.inflated, _inflated_reference(g))
    iy, ix = np.nonzero(g.occupied)
    assert g.occupied_bounds() == (iy.min(), iy.max() + 1, ix.min(), ix.max() + 1)


def _segment_clear_reference(g, a, b, allow_unknown, skip_start_m, n_samples):
    """The numpy formulation the compiled segment check replaced: every sample of every segment
    at once, then a reduction per segment."""
    length = np.linalg.norm(b - a, axis=1)
    n = n_samples if n_samples is not None else int(math.ceil(length.max() / (0.5 * g.resolution_m))) + 1
    u = np.linspace(0.0, 1.0, max(n, 2))
    pts = a[:, None, :] + (b - a)[:, None, :] * u[None, :, None]  # [N, S, 2]
    iy, ix = g.index(pts.reshape(-1, 2))
    ok = g.inside(iy, ix)
    good = np.zeros(len(iy), dtype=bool)
    gc = ~g.inflated[iy[ok], ix[ok]]
    if not allow_unknown:
        gc &= g.observed[iy[ok], ix[ok]] & (g.log_odds[iy[ok], ix[ok]] < g.config.free_log_odds)
    good[ok] = gc
    good = good.reshape(len(a), -1)
    if skip_start_m > 0:
        good |= (u[None, :] * length[:, None]) < skip_start_m
    return np.all(good, axis=1)


@pytest.mark.parametrize("allow_unknown", [True, False])
@pytest.mark.parametrize("skip_start_m", [0.0, 0.4])
@pytest.mark.parametrize("n_samples", [None, 3, 31])
def test_segment_check_matches_the_numpy_reference(allow_unknown, skip_start_m, n_samples):
    """Random segments over a mapped grid (through walls, margins, unknown space and off the
    map) are judged as the numpy formulation judges them."""
    g = OccupancyMap(GridConfig(half_extent_m=14.0), np.array([12.0, 7.0]))
    for pose, r, h, d in _scans(2, 6):
        g.integrate_scan(pose, r, h, d)
    rng = np.random.default_rng(int(allow_unknown) + 10 * n_samples if n_samples else 5)
    a = rng.uniform(-4.0, 28.0, (400, 2))
    b = a + rng.normal(0.0, 3.0, (400, 2))
    b[:50] = a[:50]  # zero-length segments
    got = g.segment_clear(a, b, allow_unknown=allow_unknown, skip_start_m=skip_start_m, n_samples=n_samples)
    ref = _segment_clear_reference(g, a, b, allow_unknown, skip_start_m, n_samples)
    np.testing.assert_array_equal(got, ref)
    assert 40 < ref.sum() < 360  # both outcomes are exercised


def _simplify_reference(mask, cells):
    """The numpy line-of-sight simplification the compiled one replaced."""
    def line_in_mask(a, b):
        n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1])) * 2) + 2
        ys = np.rint(np.linspace(a[0], b[0], n)).astype(int)
        xs = np.rint(np.linspace(a[1], b[1], n)).astype(int)
        return bool(np.all(mask[ys, xs]))

    out, i = [cells[0]], 0
    while i < len(cells) - 1:
        j = len(cells) - 1
        while j > i + 1 and not line_in_mask(cells[i], cells[j]):
            j -= 1
        out.append(cells[j])
        i = j
    return np.asarray(out)


def test_cell_path_simplification_matches_the_numpy_reference():
    """Random walks through random masks (half-way rounding included: odd and even offsets) keep
    the cells the numpy formulation keeps."""
    rng = np.random.default_rng(3)
    kept = []
    for trial in range(300):
        h, w = rng.integers(3, 30, 2)
        mask = rng.random((h, w)) < rng.uniform(0.5, 0.95)
        cells = [rng.integers(0, (h, w))]
        for _ in range(rng.integers(0, 40)):
            cells.append(np.clip(cells[-1] + rng.integers(-1, 2, 2), 0, (h - 1, w - 1)))
        cells = np.asarray(cells, dtype=np.int64)
        mask[cells[:, 0], cells[:, 1]] = True  # the path runs through the mask, as a refined one does
        got = cells[simplify_cells(mask, cells)]
        np.testing.assert_array_equal(got, _simplify_reference(mask, cells), err_msg=f"trial {trial}")
        kept.append(len(got) / len(cells))
    assert min(kept) < 0.3 and max(kept) == 1.0  # long lines of sight and none


def test_window_connectivity_matches_a_labelling():
    """Random windows of a random mask: two cells are connected inside their window exactly
    when an 8-connected labelling of the window gives both the same nonzero label."""
    rng = np.random.default_rng(7)
    ok = rng.random((60, 60)) < 0.6
    n = 2000
    y0, x0 = rng.integers(0, 50, n), rng.integers(0, 50, n)
    y1, x1 = np.minimum(y0 + rng.integers(1, 21, n), 60), np.minimum(x0 + rng.integers(1, 21, n), 60)
    a = np.stack([rng.integers(y0, y1), rng.integers(x0, x1)], axis=1)
    b = np.stack([rng.integers(y0, y1), rng.integers(x0, x1)], axis=1)
    got = windows_connected(ok, a, b, np.stack([y0, y1, x0, x1], axis=1))
    ref = np.zeros(n, dtype=bool)
    for e in range(n):
        lab, _ = ndimage.label(ok[y0[e] : y1[e], x0[e] : x1[e]], structure=np.ones((3, 3)))
        la, lb = lab[a[e, 0] - y0[e], a[e, 1] - x0[e]], lab[b[e, 0] - y0[e], b[e, 1] - x0[e]]
        ref[e] = la > 0 and la == lb
    np.testing.assert_array_equal(got, ref)
    assert 100 < ref.sum() < n - 100  # both outcomes, windows cut through components


def test_cleared_obstacles_release_their_margin():
    """Cells that stop being occupied (a moved car) give back their inflation and bounds."""
    g = OccupancyMap(GridConfig(half_extent_m=10.0), np.zeros(2))
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    for _ in range(3):  # an obstacle 3 m ahead and one 6 m to the left
        g.integrate_scan(np.zeros(3), np.array([3.0, 6.0]), np.array([True, True]), dirs)
    assert g.occupied.sum() == 2
    for _ in range(15):  # then both are gone (no return within 8 m)
        g.integrate_scan(np.zeros(3), np.array([8.0, 8.0]), np.array([False, False]), dirs)
    assert not g.occupied.any() and not g.inflated.any()
    assert g.occupied_bounds() is None
    assert g.integrate_scan(np.zeros(3), np.array([np.nan, np.nan]), np.array([True, True]), dirs) is None


def test_incremental_roadmap_equals_a_rebuild_from_scratch():
    w = WorldBelief(WorldConfig(), np.array([12.0, 7.0]))
    for i, (pose, r, h, d) in enumerate(_scans(1, 30)):
        w.integrate(pose, r, h, d, update_roadmap=False)
        if i % 4 == 3:  # the agent syncs once per plan, after several scans
            w.sync()
    w.sync()
    fresh = GlobalRoadmap(w.grid, w.config.roadmap)
    fresh.update((0, w.grid.shape[0], 0, w.grid.shape[1]))
    rm = w.roadmap
    np.testing.assert_array_equal(np.isnan(fresh.node_xy), np.isnan(rm.node_xy))
    np.testing.assert_array_equal(np.nan_to_num(fresh.node_xy), np.nan_to_num(rm.node_xy))
    np.testing.assert_array_equal(fresh.frontier, rm.frontier)
    np.testing.assert_array_equal(fresh.edge_time, rm.edge_time)
    assert rm.n_edges() > 50


def test_bent_edges_follow_window_connectivity():
    """Every stored edge without a straight line is connected inside its window (checked with a
    plain labelling of that window), and no straight-blocked pair that is connected is missing."""
    w = WorldBelief(WorldConfig(), np.array([12.0, 7.0]))
    for pose, r, h, d in _scans(2, 20):
        w.integrate(pose, r, h, d)
    rm, g, k = w.roadmap, w.grid, w.roadmap.k
    ok = g.known_traversable((0, g.shape[0], 0, g.shape[1]))
    has_node = ~np.isnan(rm.node_xy[..., 0])
    assert not np.isfinite(rm.edge_time[~has_node]).any()
    n_bent = 0
    for (cy, cx), dd in itertools.product(np.argwhere(has_node), range(8)):
        dy, dx = NEIGH8[dd]
        ny_, nx_ = cy + dy, cx + dx
        if not (0 <= ny_ < rm.cshape[0] and 0 <= nx_ < rm.cshape[1] and has_node[ny_, nx_]):
            assert not np.isfinite(rm.edge_time[cy, cx, dd])
            continue
        a, b = rm.node_xy[cy, cx], rm.node_xy[ny_, nx_]
        straight = g.segment_clear(a[None], b[None], allow_unknown=False, n_samples=rm._edge_samples)[0]
        (ay,), (ax,) = g.index(a[None])
        (by,), (bx,) = g.index(b[None])
        y0, x0 = min(cy, ny_) * k, min(cx, nx_) * k
        lab, _ = ndimage.label(ok[y0 : (max(cy, ny_) + 1) * k, x0 : (max(cx, nx_) + 1) * k], structure=np.ones((3, 3)))
        connected = lab[ay - y0, ax - x0] > 0 and lab[ay - y0, ax - x0] == lab[by - y0, bx - x0]
        t = np.linalg.norm(b - a) / rm.config.nominal_speed_mps
        if straight:
            assert rm.edge_time[cy, cx, dd] == pytest.approx(t)
        elif connected:
            n_bent += 1
            assert rm.edge_time[cy, cx, dd] == pytest.approx(_DETOUR * t)
        else:
            assert not np.isfinite(rm.edge_time[cy, cx, dd])
    assert n_bent > 0  # the detour branch is exercised
