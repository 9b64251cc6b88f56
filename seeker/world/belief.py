"""The world belief: occupancy map + global roadmap, fed by lidar scans; builds local lattices."""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from seeker.belief.base import LocalRoadmap
from seeker.world.grid import GridConfig, OccupancyMap
from seeker.world.roadmap import GlobalRoadmap, RoadmapConfig, build_local_roadmap


class WorldConfig(BaseModel):
    """World-belief parameters (grid, roadmaps, path risk)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    grid: GridConfig = Field(default_factory=GridConfig, description="occupancy grid")
    roadmap: RoadmapConfig = Field(default_factory=RoadmapConfig, description="local lattice and global roadmap")
    unknown_cell_risk: float = Field(0.01, ge=0, le=1, description="failure probability per unobserved cell a path crosses")
    free_cell_risk: float = Field(0.0, ge=0, le=1, description="failure probability per known-free cell a path crosses")


class WorldBelief:
    """Occupancy map and global roadmap kept in sync; ``integrate`` one scan at a time."""

    def __init__(self, config: WorldConfig, start_xy_m: np.ndarray):
        self.config = config
        self.grid = OccupancyMap(config.grid, start_xy_m)
        self.roadmap = GlobalRoadmap(self.grid, config.roadmap)
        self.last_window: tuple[int, int, int, int] | None = None

    def integrate(self, pose: np.ndarray, ranges_m: np.ndarray, hit: np.ndarray, directions: np.ndarray) -> bool:
        """Add a scan taken at ``pose`` [3]; returns whether any cell changed."""
        w = self.grid.integrate_scan(pose, ranges_m, hit, directions)
        self.last_window = w
        self.roadmap.update(w)
        return w is not None

    def local_roadmap(self, robot_xy_m: np.ndarray) -> LocalRoadmap:
        return build_local_roadmap(self.grid, robot_xy_m, self.config.roadmap)

    def path_success_probability(self, waypoints_m: np.ndarray) -> float:
        """P(success) of following the polyline (# [k, 2]): the product over the distinct fine cells
        it crosses of (1 - r), r = 1 for cells within the robot radius of an obstacle,
        ``unknown_cell_risk`` for unobserved cells, ``free_cell_risk`` for known-free ones. The
        first robot radius is not counted (the robot stands there already)."""
        w = np.atleast_2d(np.asarray(waypoints_m, dtype=float))
        if len(w) < 2:
            return 1.0
        g = self.grid
        seg = np.diff(w, axis=0)
        lens = np.linalg.norm(seg, axis=1)
        total = lens.sum()
        if total <= 0:
            return 1.0
        n = int(math.ceil(total / (0.5 * g.resolution_m))) + 1
        s = np.linspace(0, total, n)
        cum = np.concatenate([[0.0], np.cumsum(lens)])
        k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
        frac = np.where(lens[k] > 0, (s - cum[k]) / np.maximum(lens[k], 1e-12), 0.0)
        pts = w[k] + seg[k] * frac[:, None]
        pts = pts[s > g.config.robot_radius_m]
        if len(pts) == 0:
            return 1.0
        iy, ix = g.index(pts)
        ok = g.inside(iy, ix)
        if not np.all(ok):
            return 0.0
        flat = np.unique(iy * g.shape[1] + ix)
        fy, fx = np.divmod(flat, g.shape[1])
        if np.any(g.inflated[fy, fx]):
            return 0.0
        n_unknown = int(np.count_nonzero(~g.observed[fy, fx]))
        n_free = len(flat) - n_unknown
        return float((1 - self.config.unknown_cell_risk) ** n_unknown * (1 - self.config.free_cell_risk) ** n_free)
