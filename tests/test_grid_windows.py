"""A window's known-traversable and frontier cells in one compiled pass, against the numpy
formulations (``known_traversable``, ``frontier_cells``: padding, slicing, elementwise logic)."""

from __future__ import annotations

import numpy as np
import pytest

from seeker.world.grid import GridConfig, OccupancyMap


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
    for win in windows:
        ok, fr = g.traversable_and_frontier(win)
        np.testing.assert_array_equal(ok, g.known_traversable(win))
        np.testing.assert_array_equal(fr, g.frontier_cells(win))
    ok, fr = g.traversable_and_frontier((0, ny, 0, nx))
    assert ok.sum() > 100 and 0 < fr.sum() < ok.sum()
