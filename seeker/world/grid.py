"""Log-odds occupancy mapping from a 2-D lidar, traversability (inflated obstacles) and frontier cells.

The map is a square of ``2 * half_extent_m`` centred on the start position (the robot does not
know the garage's size). Cells: ``L[iy, ix]`` covers ``origin + ((ix, iy) + 0.5) * resolution``.
Updates are incremental: a scan changes the derived layers (occupied, inflated, occupied bounds)
only around the cells whose occupancy it flipped; the whole scan is one compiled loop
(``seeker.world.scan_kernel``).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from seeker.world.scan_kernel import (
    integrate_rays,
    longest_segment,
    polyline_cells,
    polyline_lengths,
    segments_clear,
    traversable_frontier,
    window_max,
)


class GridConfig(BaseModel):
    """Occupancy-grid parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    resolution_m: float = Field(0.2, gt=0.01, le=2.0, description="cell size [m]")
    half_extent_m: float = Field(80.0, gt=1.0, description="map half-width around the start [m]")
    robot_radius_m: float = Field(0.3, ge=0.0, le=2.0, description="obstacle inflation radius [m]: half-width 0.25 m + margin (the follower faces along the path, so the body length does not need to fit sideways)")
    log_odds_hit: float = Field(0.85, gt=0, description="log-odds added to a cell holding a return")
    log_odds_miss: float = Field(0.4, gt=0, description="log-odds removed from a cell a ray passed through")
    log_odds_clamp: float = Field(5.0, gt=0, description="log-odds saturation (keeps the map adaptive)")
    occupied_log_odds: float = Field(0.6, description="cells above this are obstacles (p > 0.65)")
    free_log_odds: float = Field(-0.35, description="cells below this are known free (p < 0.41; one clear pass suffices)")
    max_elevation_rad: float = Field(0.26, gt=0, description="rays steeper than this (floor/ceiling) are not mapped")
    no_return_clear_m: float = Field(40.0, ge=0, description="rays without a return clear free space up to min(reported range, this) [m] (no return = nothing within the lidar range)")


def _disc(radius_cells: int) -> np.ndarray:
    r = radius_cells
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return (xx**2 + yy**2) <= (r + 0.3) ** 2


class OccupancyMap:
    """Log-odds grid with derived layers ``occupied``, ``inflated`` (not traversable), ``free`` and
    ``observed``; all [ny, nx] arrays indexed ``[iy, ix]``."""

    def __init__(self, config: GridConfig, center_m: np.ndarray):
        c = np.asarray(center_m, dtype=float).reshape(-1)[:2]
        if not np.all(np.isfinite(c)):
            raise ValueError(f"OccupancyMap: center_m={center_m!r} must be finite")
        self.config = config
        self.resolution_m = config.resolution_m
        n = int(math.ceil(2 * config.half_extent_m / config.resolution_m))
        self.origin_m = c - n * config.resolution_m / 2  # [2]
        self.shape = (n, n)
        self.log_odds = np.zeros(self.shape, dtype=np.float32)
        self.observed = np.zeros(self.shape, dtype=bool)
        self.occupied = np.zeros(self.shape, dtype=bool)
        self.inflated = np.zeros(self.shape, dtype=bool)  # within robot radius of an obstacle
        self._inflate_cells = max(0, int(math.ceil(config.robot_radius_m / config.resolution_m - 0.25)))
        m = self._inflate_cells
        dy, dx = np.nonzero(_disc(m))
        self._disc_dy, self._disc_dx = dy - m, dx - m  # [D] cell offsets of the inflation disc
        self._infl_count = np.zeros((n + 2 * m, n + 2 * m), dtype=np.int32)  # occupied cells within the disc, padded by m
        self._occ_rows = np.zeros(n, dtype=np.int64)  # occupied cells per row / column (bounds)
        self._occ_cols = np.zeros(n, dtype=np.int64)
        self._mark = np.zeros(self.shape, dtype=np.uint8)  # scan scratch (zero between scans)
        # the kernel updates the float32 log-odds in float32, as numpy's in-place ops on them do
        self._log_odds_update = (np.float32(config.log_odds_miss), np.float32(config.log_odds_hit), np.float32(config.log_odds_clamp))
        self._occupied_log_odds = np.float32(config.occupied_log_odds)
        self._free_log_odds = np.float32(config.free_log_odds)  # compared with the f32 layer in f32, as numpy does
        self.n_invalid_rays = 0
        self._sample_fractions: dict[int, np.ndarray] = {}  # segment sample count -> its fractions (segment_clear)

    # ---- coordinates --------------------------------------------------------------------------
    def index(self, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(iy, ix) int arrays of points # [N, 2]; may lie outside the grid (see ``inside``)."""
        xy = np.atleast_2d(np.asarray(xy_m, dtype=float))
        ij = np.floor((xy - self.origin_m) / self.resolution_m).astype(np.int64)
        return ij[:, 1], ij[:, 0]

    def cell(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(iy, ix) of one point, in plain floats (``index``'s arithmetic)."""
        ox, oy = self.origin_m.tolist()
        return math.floor((y_m - oy) / self.resolution_m), math.floor((x_m - ox) / self.resolution_m)

    @property
    def inflate_cells(self) -> int:
        """Radius of the obstacle margin (``inflated``) in cells: every cell within
        ``inflate_cells + 0.3`` cells of an occupied one is inflated."""
        return self._inflate_cells

    def inside(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        return (iy >= 0) & (iy < self.shape[0]) & (ix >= 0) & (ix < self.shape[1])

    def cell_center(self, iy, ix) -> np.ndarray:
        """World coordinates of cell centres # [N, 2]."""
        return self.origin_m + (np.stack([np.asarray(ix), np.asarray(iy)], axis=-1) + 0.5) * self.resolution_m

    def cell_center_xy(self, iy: int, ix: int) -> tuple[float, float]:
        """World (x, y) of one cell's centre, in plain floats (``cell_center``'s arithmetic)."""
        ox, oy = self.origin_m.tolist()
        return ox + (ix + 0.5) * self.resolution_m, oy + (iy + 0.5) * self.resolution_m

    @property
    def free(self) -> np.ndarray:
        """Known free cells # [ny, nx] bool."""
        return self.observed & (self.log_odds < self.config.free_log_odds)

    def known_traversable(self, window: tuple[int, int, int, int]) -> np.ndarray:
        """Known-free cells outside every obstacle margin in the window (iy0, iy1, ix0, ix1) # [h, w] bool."""
        return traversable_frontier(self.observed, self.log_odds, self.inflated, self._free_log_odds, *self._clipped(window), False)[0]

    # ---- integration --------------------------------------------------------------------------
    def integrate_scan(self, pose: np.ndarray, ranges_m: np.ndarray, hit: np.ndarray, directions: np.ndarray) -> tuple[int, int, int, int] | None:
        """Mark one scan (lidar at the pose, directions in the body-yaw frame). Returns the touched
        cell window (iy0, iy1, ix0, ix1) (half-open) or None if nothing was marked. Non-finite
        ranges are skipped and counted in ``n_invalid_rays``.

        Each ray clears the cells of its samples every half cell up to its free length and marks
        the cell of its return (which no other ray clears); a cell seen by many rays is updated
        once. ``occupied``, ``inflated`` and the occupied bounds change only around the cells
        whose occupancy flipped (``seeker.world.scan_kernel``)."""
        cfg = self.config
        invalid, n, iy0, iy1, ix0, ix1 = integrate_rays(
            (self.log_odds, self.observed, self.occupied, self.inflated), (self._infl_count, self._occ_rows, self._occ_cols),
            self._mark, np.asarray(pose, dtype=float), np.asarray(ranges_m, dtype=float), np.asarray(hit, dtype=bool),
            np.asarray(directions, dtype=float), self.origin_m, float(self.resolution_m), math.sin(cfg.max_elevation_rad),
            float(cfg.no_return_clear_m), self._log_odds_update, self._occupied_log_odds, self._disc_dy, self._disc_dx,
        )
        self.n_invalid_rays += invalid
        if n == 0:
            return None
        return iy0, iy1, ix0, ix1

    def occupied_bounds(self) -> tuple[int, int, int, int] | None:
        """(iy0, iy1, ix0, ix1) half-open bounding box of the occupied cells, None before any."""
        rows, cols = np.flatnonzero(self._occ_rows), np.flatnonzero(self._occ_cols)
        if len(rows) == 0:
            return None
        return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1

    # ---- queries ------------------------------------------------------------------------------
    def frontier_cells(self, window: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Boolean [ny, nx] (or window-sized) mask of known-free, traversable cells 4-adjacent to an
        unobserved cell."""
        iy0, iy1, ix0, ix1 = window if window is not None else (0, self.shape[0], 0, self.shape[1])
        ny, nx = self.shape
        a0, a1, b0, b1 = max(iy0 - 1, 0), min(iy1 + 1, ny), max(ix0 - 1, 0), min(ix1 + 1, nx)
        obs = self.observed[a0:a1, b0:b1]
        unk = np.pad(~obs, 1, constant_values=False)
        adj = unk[:-2, 1:-1] | unk[2:, 1:-1] | unk[1:-1, :-2] | unk[1:-1, 2:]
        lo = self.log_odds[a0:a1, b0:b1]
        f = obs & (lo < self.config.free_log_odds) & ~self.inflated[a0:a1, b0:b1] & adj
        return f[iy0 - a0 : iy1 - a0, ix0 - b0 : ix1 - b0]

    def traversable_and_frontier(self, window: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
        """``known_traversable`` and ``frontier_cells`` of the window (iy0, iy1, ix0, ix1) in one
        compiled pass # ([h, w] bool, [h, w] bool)."""
        return traversable_frontier(self.observed, self.log_odds, self.inflated, self._free_log_odds, *self._clipped(window), True)

    def _clipped(self, window: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        """The window (iy0, iy1, ix0, ix1) cut to the grid as slicing cuts it; raises ValueError
        for a negative start (which slicing would count from the end)."""
        iy0, iy1, ix0, ix1 = window
        if iy0 < 0 or ix0 < 0:
            raise ValueError(f"grid window {window} starts outside the grid")
        ny, nx = self.shape
        iy1, ix1 = min(iy1, ny), min(ix1, nx)
        return iy0, max(iy1, iy0), ix0, max(ix1, ix0)

    def segment_clear(self, a_m: np.ndarray, b_m: np.ndarray, allow_unknown: bool = True, skip_start_m: float = 0.0,
                      n_samples: int | None = None) -> np.ndarray:
        """For segments a->b (# [N, 2] each) True where every sampled cell is traversable: not
        inflated and (``allow_unknown`` or known free). Samples every half cell of the longest
        segment, or ``n_samples`` evenly per segment; the first ``skip_start_m`` of each segment
        is not checked (the robot may start inside the margin). Out-of-map cells are blocked."""
        a, b = np.ascontiguousarray(a_m, dtype=float), np.ascontiguousarray(b_m, dtype=float)
        a, b = (a[None] if a.ndim == 1 else a), (b[None] if b.ndim == 1 else b)  # one point: one segment
        if len(a) == 0:
            return np.zeros(0, dtype=bool)
        if n_samples is None:
            n_samples = int(math.ceil(longest_segment(a, b) / (0.5 * self.resolution_m))) + 1
        n_samples = max(n_samples, 2)
        u = self._sample_fractions.get(n_samples)
        if u is None:
            u = self._sample_fractions[n_samples] = np.linspace(0.0, 1.0, n_samples)  # [S]
        return segments_clear(a, b, u, float(skip_start_m), self.origin_m, float(self.resolution_m), self.inflated,
                              self.observed, self.log_odds, self._free_log_odds, allow_unknown)

    def polyline_cells(self, waypoints_m: np.ndarray, spacing_m: float, skip_m: float) -> tuple[int, bool, int, int]:
        """The cells of a polyline # [k, 2] (k >= 2; none without length) sampled at ``spacing_m`` or
        closer (evenly from its start to its end), samples within ``skip_m`` of the start left
        out: (samples kept (up to the first blocked one), any of them outside the map or inflated,
        distinct unobserved cells, distinct observed ones)."""
        w = np.ascontiguousarray(waypoints_m, dtype=float)
        seg, lens, cum = polyline_lengths(w)  # [k - 1, 2], [k - 1], [k]
        total = float(lens.sum())  # numpy's pairwise sum, not cum[-1]
        if total <= 0:
            return 0, False, 0, 0
        n = int(math.ceil(total / spacing_m)) + 1
        return polyline_cells(w, seg, lens, cum, total, n, float(skip_m), self.origin_m, float(self.resolution_m), self.inflated,
                              self.observed, self._mark)

    def traversable_at(self, xy_m: np.ndarray) -> np.ndarray:
        """Not inflated and inside the map, per point # [N, 2] -> [N] bool (unknown counts as traversable)."""
        iy, ix = self.index(xy_m)
        ok = self.inside(iy, ix)
        out = np.zeros(len(iy), dtype=bool)
        out[ok] = ~self.inflated[iy[ok], ix[ok]]
        return out

    def occupancy_probability_at(self, xy_m: np.ndarray, half_width_m: float = 0.0) -> np.ndarray:
        """Max occupancy probability in a square of half width around each point # [N, 2] -> [N]
        (0.5 for unobserved cells, 1 outside the map)."""
        iy, ix = self.index(xy_m)
        lo = window_max(self.log_odds, iy, ix, int(round(half_width_m / self.resolution_m)))  # [N], inf off the map
        return 1.0 / (1.0 + np.exp(-np.minimum(lo, 50.0)))
