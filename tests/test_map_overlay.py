"""The top-down panel's belief overlay (``sim.map_overlay.composite_map_overlay``), without GL: a small
case worked out by hand, pixel by pixel, and a rotated view against a dense nearest-node reference."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import colormaps
from matplotlib.colors import Normalize

from sim.map_overlay import MapOverlay, OrthoView, composite_map_overlay


def test_small_case_by_hand():
    # 8 x 6 px, 2 px per metre, centred on (2, 1.5): pixel (row r, col c) has its centre at
    # x = (c + 0.5) / 2, y = (5.5 - r) / 2, so a 1 m lattice cell is 2 x 2 px.
    view = OrthoView((2.0, 1.5), (1.0, 0.0), (0.0, 1.0), 2.0, 8, 6)
    img = np.full((6, 8, 3), 100, np.uint8)
    ov = MapOverlay(
        # cells (0, 0), (1, 0), (0, 1) (NaN: not drawn) and (2, 1) from a node snapped 0.1 m off the lattice
        heat_xy_m=np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 1.5], [2.6, 1.45]]),
        heat_values=np.array([200.5, 0.5, np.nan, 255.9]),
        dots_xy_m=np.array([[3.75, 2.75]]), dots_values=np.array([30.5]),
        paths=((np.array([[0.25, 2.25], [2.25, 2.25]]), (1.0, 0.0, 0.0)),),
        vmin=0.0, vmax=256.0, cmap="gray", heat_alpha=0.5, dot_radius_px=0, line_width_px=1,
    )
    composite_map_overlay(img, view, ov)
    # [0, 256] in 256 bins: 200.5 -> grey 200, 0.5 -> 0, 255.9 -> 255, 30.5 -> 30;
    # half-and-half over grey 100, rounded: 150, 50, 177.5 -> 178
    expected = np.full((6, 8, 3), 100, np.uint8)
    expected[4:6, 0:2] = 150
    expected[4:6, 2:4] = 50
    expected[2:4, 4:6] = 178
    expected[1, 0:5] = (255, 0, 0)  # the path: y = 2.25 m is row 1, x from 0.25 to 2.25 m is columns 0-4
    expected[0, 7] = 30  # the dot, opaque
    np.testing.assert_array_equal(img, expected)


def test_rotated_view_matches_nearest_node():
    rng = np.random.default_rng(4)
    # camera right = world +y, camera up = world -x; 40 x 30 px at 4 px/m around (5, 4)
    pos, ax_x, ax_y, ppm, w, h = np.array([5.0, 4.0]), np.array([0.0, 1.0]), np.array([-1.0, 0.0]), 4.0, 40, 30
    view = OrthoView(pos, ax_x, ax_y, ppm, w, h)
    i, j = np.meshgrid(np.arange(15), np.arange(12), indexing="ij")
    nodes = np.array([2.13, 1.07]) + 0.5 * np.column_stack([i.ravel(), j.ravel()])  # [180, 2], beyond the image in x
    values = rng.uniform(-10.0, 40.0, len(nodes))
    values[rng.choice(len(nodes), 10, replace=False)] = np.nan
    background = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    img = background.copy()
    ov = MapOverlay(heat_xy_m=nodes, heat_values=values, heat_alpha=1.0, vmin=-10.0, vmax=40.0, cmap="viridis")
    composite_map_overlay(img, view, ov)

    expected = background.copy()
    lut = colormaps["viridis"]
    for r in range(h):
        for c in range(w):
            u, v = (c + 0.5 - w / 2) / ppm, (h / 2 - r - 0.5) / ppm
            xy = pos + u * ax_x + v * ax_y
            k = int(np.argmin(np.linalg.norm(nodes - xy, axis=1)))
            if np.max(np.abs(nodes[k] - xy)) < 0.25 and np.isfinite(values[k]):  # inside node k's cell
                expected[r, c] = np.rint(np.asarray(lut(Normalize(-10.0, 40.0)(values[k])))[:3] * 255)
    assert (expected != background).any(axis=2).sum() > 300  # the case draws a good part of the image
    np.testing.assert_array_equal(img, expected)


def test_off_image_and_degenerate_overlays_draw_nothing():
    view = OrthoView((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), 2.0, 8, 6)
    img = np.full((6, 8, 3), 7, np.uint8)
    far = np.array([[50.0, 50.0], [50.5, 50.0]])
    composite_map_overlay(img, view, MapOverlay(heat_xy_m=far, heat_values=np.ones(2), dots_xy_m=far, dots_values=np.ones(2)))
    composite_map_overlay(img, view, MapOverlay(heat_xy_m=np.zeros((1, 2)), heat_values=np.ones(1)))  # one node: no lattice
    np.testing.assert_array_equal(img, 7)


def test_overlay_checks_its_fields():
    with pytest.raises(ValueError, match=r"heat positions \(3, 2\) do not match 2 values"):
        MapOverlay(heat_xy_m=np.zeros((3, 2)), heat_values=np.zeros(2))
    with pytest.raises(ValueError, match="vmax"):
        MapOverlay(vmin=5.0, vmax=5.0)
    with pytest.raises(ValueError, match="heat_alpha"):
        MapOverlay(heat_alpha=1.5)
