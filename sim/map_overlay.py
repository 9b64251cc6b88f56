"""Image overlays of the video's top-down panel, drawn with numpy into the rendered map (no GL):
the belief heat map, coloured dots and polylines (``MapOverlay``, ``composite_map_overlay``), in
the pixel frame of an orthographic camera looking straight down (``OrthoView``)."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class MapOverlay:
    """What the top-down panel shows over the garage, in world coordinates, composited into the
    image (no scene geoms): a heat map of ``heat_values`` [n] at lattice nodes ``heat_xy_m`` [n, 2]
    (each node fills its lattice cell), dots ``dots_xy_m`` [g, 2] coloured by ``dots_values`` [g],
    and polylines ``paths`` (each [k, 2] with an RGB colour in [0, 1]). Values map to ``cmap``
    over [``vmin``, ``vmax``]; NaN values are not drawn."""

    heat_xy_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    heat_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dots_xy_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    dots_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    paths: tuple[tuple[np.ndarray, tuple[float, float, float]], ...] = ()
    vmin: float = -10.0
    vmax: float = 40.0
    cmap: str = "viridis"
    heat_alpha: float = 0.6
    dot_radius_px: int = 2
    line_width_px: int = 2

    def __post_init__(self):
        for xy, v, what in ((self.heat_xy_m, self.heat_values, "heat"), (self.dots_xy_m, self.dots_values, "dots")):
            if np.shape(xy) != (len(v), 2):
                raise ValueError(f"MapOverlay: {what} positions {np.shape(xy)} do not match {len(v)} values (need [n, 2] and [n])")
        if not self.vmax > self.vmin:
            raise ValueError(f"MapOverlay: vmax ({self.vmax}) must exceed vmin ({self.vmin})")
        if not 0.0 <= self.heat_alpha <= 1.0:
            raise ValueError(f"MapOverlay: heat_alpha must be in [0, 1], got {self.heat_alpha}")


@functools.lru_cache(maxsize=4)
def _lut(cmap: str) -> np.ndarray:
    """A colour map as 256 RGB rows # [256, 3] uint8."""
    from matplotlib import colormaps

    return rgb8(colormaps[cmap](np.linspace(0.0, 1.0, 256))[:, :3])


def rgb8(rgb: np.ndarray) -> np.ndarray:
    """Colours in [0, 1] # [..., 3] as uint8 (rounded)."""
    return np.rint(np.clip(np.asarray(rgb, float), 0.0, 1.0) * 255.0).astype(np.uint8)


class OrthoView:
    """Pixel <-> world mapping of an orthographic camera looking straight down (fixed in the world):
    the camera at ``pos_m`` [2], its right and up axes ``ax_x``, ``ax_y`` [2] in world xy,
    ``px_per_m`` pixels per metre, an image of ``width`` x ``height`` px."""

    def __init__(self, pos_m, ax_x, ax_y, px_per_m: float, width: int, height: int):
        self.pos = np.asarray(pos_m, float)[:2]  # [2]
        self.ax_x, self.ax_y = np.asarray(ax_x, float), np.asarray(ax_y, float)  # [2], [2]
        self.px_per_m = float(px_per_m)
        self.width, self.height = width, height

    @classmethod
    def of_camera(cls, model, data, cam_id: int, width: int, height: int) -> OrthoView:
        """The view of camera ``cam_id`` of a ``mujoco.MjModel`` / ``MjData`` rendered at ``width`` x ``height``."""
        mat = np.array(data.cam_xmat[cam_id]).reshape(3, 3)
        # orthographic: fovy is the visible height [m]
        return cls(data.cam_xpos[cam_id][:2], mat[:2, 0], mat[:2, 1], height / float(model.cam_fovy[cam_id]), width, height)

    def to_px(self, xy_m: np.ndarray) -> np.ndarray:
        """Continuous (col, row) image coordinates # [n, 2] of world points # [n, 2] (pixel i spans [i, i + 1))."""
        d = np.asarray(xy_m, float) - self.pos
        u, v = d @ self.ax_x, d @ self.ax_y
        return np.column_stack([self.width / 2 + u * self.px_per_m, self.height / 2 - v * self.px_per_m])

    def to_world(self, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """World xy # [n, 2] of pixel centres (``cols``, ``rows`` [n])."""
        u = (cols + 0.5 - self.width / 2) / self.px_per_m
        v = (self.height / 2 - rows - 0.5) / self.px_per_m
        return self.pos + np.outer(u, self.ax_x) + np.outer(v, self.ax_y)


def _colour(values: np.ndarray, ov: MapOverlay) -> np.ndarray:
    """uint8 RGB # [n, 3] of ``values`` [n], binned as matplotlib does: [vmin, vmax] in 256 equal bins."""
    k = np.clip(np.floor((values - ov.vmin) / (ov.vmax - ov.vmin) * 256.0), 0, 255).astype(np.intp)
    return _lut(ov.cmap)[k]


def stamp(img: np.ndarray, px: np.ndarray, rgb: np.ndarray, radius: int) -> None:
    """Filled squares of half width ``radius`` px at pixel positions ``px`` [n, 2] in colours ``rgb`` [n, 3]."""
    h, w = img.shape[:2]
    c = np.floor(px).astype(np.intp)  # continuous pixel coordinates: pixel i spans [i, i + 1)
    for dr in range(-radius, radius + 1):
        for dc in range(-radius, radius + 1):
            rr, cc = c[:, 1] + dr, c[:, 0] + dc
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            img[rr[ok], cc[ok]] = rgb[ok]


def _lattice(nodes_m: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(spacing [m], origin [2] (a lattice point), cell indices [n, 2]) of nodes on a world-aligned square lattice.

    The spacing is the median nearest-neighbour distance and the origin the circular mean of the
    nodes' phases, so a few nodes moved off the lattice (snapped into passages) still land in their cells."""
    from scipy.spatial import cKDTree

    cell_m = float(np.median(cKDTree(nodes_m).query(nodes_m, k=2)[0][:, 1]))
    if not cell_m > 0:
        raise ValueError("MapOverlay: heat map nodes coincide (no lattice spacing)")
    phase = np.angle(np.exp(2j * np.pi * nodes_m / cell_m).sum(axis=0))  # [2]
    origin = phase * cell_m / (2 * np.pi)
    return cell_m, origin, np.floor((nodes_m - origin) / cell_m + 0.5).astype(np.intp)


def _composite_heat(img: np.ndarray, view: OrthoView, ov: MapOverlay) -> None:
    """Blend the heat map into ``img``: a pixel takes the colour of the lattice cell that holds its centre."""
    ok = np.isfinite(ov.heat_values)
    if ok.sum() < 2:
        return
    nodes, vals = np.asarray(ov.heat_xy_m, float)[ok], np.asarray(ov.heat_values, float)[ok]
    cell_m, origin, ij = _lattice(nodes)
    lo = ij.min(axis=0) - 1  # a border of empty cells: indices clipped into it draw nothing
    node_of_cell = np.full(tuple(ij.max(axis=0) - lo + 2), -1, np.intp)  # [nx, ny]; -1: no node
    node_of_cell[ij[:, 0] - lo[0], ij[:, 1] - lo[1]] = np.arange(len(nodes))
    corners = origin + (np.array([[0, 0], [0, 1], [1, 0], [1, 1]]) * node_of_cell.shape + lo - 0.5) * cell_m  # [4, 2]
    px = view.to_px(corners)
    c0, r0 = np.maximum(np.floor(px.min(axis=0)).astype(int), 0)
    c1, r1 = np.minimum(np.ceil(px.max(axis=0)).astype(int), (view.width, view.height))
    if c1 <= c0 or r1 <= r0:
        return
    # cell coordinates of the pixel centres are affine in (col, row): q = base + col * dq_dcol + row * dq_drow
    base = (view.to_world(np.array([c0]), np.array([r0]))[0] - origin) / cell_m + 0.5 - lo  # [2]
    dq_dcol, dq_drow = view.ax_x / (view.px_per_m * cell_m), -view.ax_y / (view.px_per_m * cell_m)  # [2], [2]
    cols, rows = np.arange(c1 - c0)[None, :], np.arange(r1 - r0)[:, None]
    kx, ky = (np.clip(np.floor(base[i] + cols * dq_dcol[i] + rows * dq_drow[i]).astype(np.intp), 0, node_of_cell.shape[i] - 1)
              for i in (0, 1))  # [h, w] each
    node = node_of_cell[kx, ky]  # [h, w]
    hit = node >= 0
    patch = img[r0:r1, c0:c1]  # a view: the blend writes into img
    colour = _colour(vals, ov).astype(np.float32)  # [n, 3]
    patch[hit] = ((1 - ov.heat_alpha) * patch[hit] + ov.heat_alpha * colour[node[hit]] + 0.5).astype(np.uint8)  # rounded


def composite_map_overlay(img: np.ndarray, view: OrthoView, ov: MapOverlay) -> None:
    """Draw ``ov`` into the top-down image # [H, W, 3] uint8 in place: the heat map blended with
    ``heat_alpha``, then the paths, then the dots (opaque)."""
    _composite_heat(img, view, ov)
    for xy, rgb in ov.paths:
        xy = np.asarray(xy, float).reshape(-1, 2)
        if len(xy) < 2:
            continue
        px = view.to_px(xy)
        seg = np.linalg.norm(np.diff(px, axis=0), axis=1)
        pts = [np.linspace(a, b, max(int(n * 2), 2)) for a, b, n in zip(px[:-1], px[1:], seg, strict=True)]  # 0.5 px steps
        dense = np.concatenate(pts)
        stamp(img, dense, np.tile(rgb8(rgb), (len(dense), 1)), ov.line_width_px // 2)
    ok = np.isfinite(ov.dots_values)
    if ok.any():
        stamp(img, view.to_px(np.asarray(ov.dots_xy_m, float)[ok]), _colour(np.asarray(ov.dots_values, float)[ok], ov), ov.dot_radius_px)
