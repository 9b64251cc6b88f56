"""The world belief: occupancy map + global roadmap, fed by lidar scans; builds local lattices."""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from seeker.belief.base import LocalRoadmap
from seeker.world.footprint import Footprint, FootprintConfig
from seeker.world.grid import GridConfig, OccupancyMap
from seeker.world.lattice import build_local_roadmap
from seeker.world.roadmap import GlobalRoadmap, RoadmapConfig


class WorldConfig(BaseModel):
    """World-belief parameters (grid, roadmaps, path risk)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    grid: GridConfig = Field(default_factory=GridConfig, description="occupancy grid")
    roadmap: RoadmapConfig = Field(default_factory=RoadmapConfig, description="local lattice and global roadmap")
    footprint: FootprintConfig = Field(default_factory=FootprintConfig, description="the robot's footprint: plans are swept with it, the follower checks its motion")
    unknown_cell_risk: float = Field(0.01, ge=0, le=1, description="failure probability per unobserved cell a path crosses")
    free_cell_risk: float = Field(0.0, ge=0, le=1, description="failure probability per known-free cell a path crosses")
    outside_weight: float = Field(0.2, ge=0, le=1, description="weight of frontiers beyond the bounding box of every obstacle seen so far (open field outside the structure); 1 disables")
    outside_margin_m: float = Field(0.0, ge=0, description="margin around the obstacle bounding box for outside_weight [m]")


class WorldBelief:
    """Occupancy map and global roadmap kept in sync; ``integrate`` one scan at a time."""

    def __init__(self, config: WorldConfig, start_xy_m: np.ndarray):
        self.config = config
        self.grid = OccupancyMap(config.grid, start_xy_m)
        self.roadmap = GlobalRoadmap(self.grid, config.roadmap)
        self.footprint = Footprint(config.footprint)
        self._dirty: tuple[int, int, int, int] | None = None

    def integrate(self, pose: np.ndarray, ranges_m: np.ndarray, hit: np.ndarray, directions: np.ndarray, update_roadmap: bool = True) -> bool:
        """Add a scan taken at ``pose`` [3]; returns whether any cell changed. With
        ``update_roadmap=False`` the touched window is remembered and the roadmap is brought up to
        date by ``sync()`` (the agent does that once per plan instead of once per scan)."""
        w = self.grid.integrate_scan(pose, ranges_m, hit, directions)
        if w is not None:
            d = self._dirty
            self._dirty = w if d is None else (min(d[0], w[0]), max(d[1], w[1]), min(d[2], w[2]), max(d[3], w[3]))
        if update_roadmap:
            self.sync()
        return w is not None

    def sync(self) -> None:
        """Update the global roadmap in the window touched since the last sync."""
        if self._dirty is not None:
            self.roadmap.update(self._dirty)
            self._dirty = None

    def structure_bounds(self) -> tuple[float, float, float, float] | None:
        """(x0, y0, x1, y1) bounding box of the mapped obstacles [m], None before any."""
        bounds = self.grid.occupied_bounds()
        if bounds is None:
            return None
        iy0, iy1, ix0, ix1 = bounds
        (x0, y0), (x1, y1) = self.grid.cell_center_xy(iy0, ix0), self.grid.cell_center_xy(iy1 - 1, ix1 - 1)
        return x0, y0, x1, y1

    def frontier_weight(self, xy_m: np.ndarray) -> np.ndarray:
        """Prior weight per point # [N, 2] -> [N]: 1 inside the obstacle bounding box (grown by
        ``outside_margin_m``), ``outside_weight`` beyond it. Why: beyond every obstacle seen is
        open field around the structure; the robot should exhaust the structure first."""
        xy = np.atleast_2d(np.asarray(xy_m, dtype=float))
        b = self.structure_bounds()
        if b is None or self.config.outside_weight >= 1.0:
            return np.ones(len(xy))
        m = self.config.outside_margin_m
        inside = (xy[:, 0] >= b[0] - m) & (xy[:, 0] <= b[2] + m) & (xy[:, 1] >= b[1] - m) & (xy[:, 1] <= b[3] + m)
        return np.where(inside, 1.0, self.config.outside_weight)

    def local_roadmap(self, robot_xy_m: np.ndarray) -> LocalRoadmap:
        return build_local_roadmap(self.grid, robot_xy_m, self.config.roadmap)

    def path_success_probability(self, waypoints_m: np.ndarray) -> float:
        """P(success) of following the polyline (# [k, 2]): the product over the distinct fine cells
        it crosses of (1 - r), r = 1 for cells within the robot radius of an obstacle,
        ``unknown_cell_risk`` for unobserved cells, ``free_cell_risk`` for known-free ones, times
        (1 - ``footprint.plan_collision_risk``) per segment or turn of the footprint's sweep along
        it that overlaps an occupied cell (``Footprint.path_collisions``). The first robot radius is not
        counted (the robot stands there already)."""
        w = np.atleast_2d(np.asarray(waypoints_m, dtype=float))
        if len(w) < 2:
            return 1.0
        g = self.grid
        # samples every half cell at most (a compiled loop: numpy's formulation, operation for operation)
        kept, blocked, n_unknown, n_free = g.polyline_cells(w, 0.5 * g.resolution_m, g.config.robot_radius_m)
        if kept == 0:
            return 1.0
        if blocked:
            return 0.0
        n_swept = self.footprint.path_collisions(g, w)
        return float((1 - self.config.unknown_cell_risk) ** n_unknown * (1 - self.config.free_cell_risk) ** n_free
                     * (1 - self.config.footprint.plan_collision_risk) ** n_swept)
