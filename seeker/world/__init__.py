"""World (traversability) belief: occupancy grid, local lattice and global roadmap with frontiers."""

from seeker.world.belief import WorldBelief, WorldConfig
from seeker.world.grid import GridConfig, OccupancyMap
from seeker.world.lattice import build_local_roadmap
from seeker.world.roadmap import GlobalRoadmap, RoadmapConfig

__all__ = ["GlobalRoadmap", "GridConfig", "OccupancyMap", "RoadmapConfig", "WorldBelief", "WorldConfig", "build_local_roadmap"]
