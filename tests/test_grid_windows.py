"""The grid's compiled window passes against the numpy formulations: known-traversable cells
(slicing, elementwise logic), frontier cells (``frontier_cells``: padding), windowed occupancy
maxima (broadcast gathers), one point's cell (``index``)."""

from __future__ import annotations

import numpy as np
import pytest

from seeker.world.grid import GridConfig, OccupancyMap
from seeker.world.scan_kernel import polyline_lengths


@pytest.mark.parametrize("seed", range(6))
def test_traversable_and_frontier_equal_the_numpy_layers(seed):
    g = OccupancyMap(GridConfig(), np.zeros(2))
    rng = np.random.default_rng(seed)
    ny, nx = g.shape
    g.observed[:] = rng.random((ny, nx)) < 0.7
    # log-odds near the free threshold too, so the f32 comparison is exercised
    thr = np.float32(g.config.free_log_odds)
    g.log_odds[:] = rng.choice(np.array([-2.0, np.nextafter(thr, -np.inf), thr, np.nextafter(thr, np.inf), 1.5], dtype=np.float32), (ny, nx))
    g.inflated[:] = rng.random((ny, nx)) < 0.2
    windows = [(0, ny, 0, nx), (0, 7, 0, 9), (ny - 5, ny, nx - 12, nx), (3, 40, 5, 8), (10, 10, 4, 9)]
    for _ in range(20):
        iy0, ix0 = int(rng.integers(0, ny)), int(rng.integers(0, nx))
        windows.append((iy0, int(rng.integers(iy0, ny + 1)), ix0, int(rng.integers(ix0, nx + 1))))
    windows += [(ny - 3, ny + 5, 2, nx + 1), (4, 9, nx + 2, nx + 7)]  # cut by the grid's edge, as slicing cuts
    for win in windows:
        iy0, iy1, ix0, ix1 = win
        ref_ok = g.observed[iy0:iy1, ix0:ix1] & (g.log_odds[iy0:iy1, ix0:ix1] < g.config.free_log_odds) & ~g.inflated[iy0:iy1, ix0:ix1]
        ok, fr = g.traversable_and_frontier(win)
        np.testing.assert_array_equal(ok, ref_ok)
        np.testing.assert_array_equal(g.known_traversable(win), ref_ok)
        np.testing.assert_array_equal(fr, g.frontier_cells(win))
    ok, fr = g.traversable_and_frontier((0, ny, 0, nx))
    assert ok.sum() > 100 and 0 < fr.sum() < ok.sum()


def _occupancy_probability_numpy(g: OccupancyMap, xy: np.ndarray, half_width_m: float) -> np.ndarray:
    """The numpy formulation: every window cell gathered by broadcast indices, inf off the map."""
    k = int(round(half_width_m / g.resolution_m))
    iy, ix = g.index(xy)
    offs = np.arange(-k, k + 1)
    ys, xs = np.broadcast_arrays(iy[:, None, None] + offs[None, :, None], ix[:, None, None] + offs[None, None, :])
    ok = g.inside(ys, xs)
    lo = np.full(ys.shape, np.inf)
    lo[ok] = g.log_odds[ys[ok], xs[ok]]
    lo = lo.reshape(len(xy), -1).max(axis=1)
    return 1.0 / (1.0 + np.exp(-np.minimum(lo, 50.0)))


@pytest.mark.parametrize("half_width_m", [0.0, 0.25, 0.6])
def test_occupancy_probability_equals_the_broadcast_formulation(half_width_m):
    g = OccupancyMap(GridConfig(), np.zeros(2))
    rng = np.random.default_rng(int(half_width_m * 100))
    g.log_odds[:] = rng.normal(0.0, 3.0, g.shape).astype(np.float32)
    lo_xy, hi_xy = g.origin_m, g.origin_m + np.array(g.shape[::-1]) * g.resolution_m
    xy = rng.uniform(lo_xy - 1.0, hi_xy + 1.0, (4000, 2))  # the map's edges and beyond included
    edge = np.column_stack([np.full(50, lo_xy[0] + 0.5 * g.resolution_m), rng.uniform(lo_xy[1], hi_xy[1], 50)])
    xy = np.vstack([xy, edge, hi_xy - 1e-9, lo_xy])
    got = g.occupancy_probability_at(xy, half_width_m)
    np.testing.assert_array_equal(got, _occupancy_probability_numpy(g, xy, half_width_m))
    assert np.any(got == 1.0 / (1.0 + np.exp(-50.0))) and len(np.unique(got)) > 100  # off-map windows and mapped ones


def test_window_starting_outside_the_grid_is_refused():
    g = OccupancyMap(GridConfig(), np.zeros(2))
    with pytest.raises(ValueError, match="starts outside the grid"):
        g.known_traversable((-1, 5, 0, 5))


def test_cell_equals_index():
    g = OccupancyMap(GridConfig(), np.array([0.37, -1.2]))
    rng = np.random.default_rng(3)
    xy = np.vstack([rng.uniform(-60, 60, (2000, 2)), g.origin_m + np.array([[0.0, 0.0], [1e-12, -1e-12]]),
                    g.origin_m + g.resolution_m * rng.integers(-50, 50, (200, 2))])  # on cell borders too
    iy, ix = g.index(xy)
    got = np.array([g.cell(x, y) for x, y in xy.tolist()])
    np.testing.assert_array_equal(got, np.column_stack([iy, ix]))


def test_cell_center_xy_equals_cell_center():
    g = OccupancyMap(GridConfig(resolution_m=0.1), np.array([0.37, -1.2]))
    rng = np.random.default_rng(4)
    iy, ix = rng.integers(-10, g.shape[0] + 10, 500), rng.integers(-10, g.shape[1] + 10, 500)
    got = np.array([g.cell_center_xy(a, b) for a, b in zip(iy.tolist(), ix.tolist(), strict=True)])
    np.testing.assert_array_equal(got, g.cell_center(iy, ix))


def test_polyline_lengths_equal_numpys_diff_norm_cumsum():
    rng = np.random.default_rng(5)
    for k in (1, 2, 3, 17, 200):
        w = np.cumsum(rng.normal(scale=rng.uniform(0.01, 5.0), size=(k, 2)), axis=0)
        seg, lens, cum = polyline_lengths(w)
        ref_seg = np.diff(w, axis=0)
        ref_lens = np.linalg.norm(ref_seg, axis=1)
        np.testing.assert_array_equal(seg, ref_seg)
        np.testing.assert_array_equal(lens, ref_lens)
        np.testing.assert_array_equal(cum, np.concatenate([[0.0], np.cumsum(ref_lens)]))
