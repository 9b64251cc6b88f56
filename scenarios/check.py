"""``seeker check``: validate a scenario without running it.

Loading already checks the schema, the geometry (every solid against every other and the
footprint, ``sim.layout.check_layout``), the start pose and the transmitter's placement
(``scenarios.schema``). This module adds the question a run would answer only after minutes:
can the robot get from its start to within ``mission.goal_radius_m`` of the transmitter? The free
space for the robot's footprint is the interior minus every obstacle grown by the radius the seeker
plans with (``seeker.world.grid.robot_radius_m``: the body's half width and a margin, since the
robot walks through a door facing along it) (shapely); the path is a shortest 8-connected path over
its cells (scipy's Dijkstra).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenarios.schema import Scenario

PATH_RESOLUTION_M = 0.1  # cell size of the path search [m]; the path is at most ~8 % longer than the true one


class UnreachableError(ValueError):
    """The transmitter cannot be reached from the start; the message names the cause."""


@dataclass(frozen=True)
class CheckResult:
    """What ``check_scenario`` found: counts, the robot's radius, the path length [m] to the goal disc."""

    n_solids: int
    robot_radius_m: float
    start_m: tuple[float, float]
    transmitter_m: tuple[float, float, float]
    path_length_m: float


def check_scenario(scenario: Scenario) -> CheckResult:
    """Check that the transmitter is reachable from the start for the robot's footprint; raises
    ``UnreachableError`` naming the blocking cause (a sealed area and the solids around it)."""
    from shapely import unary_union
    from shapely.geometry import MultiPolygon, Point, Polygon, box

    layout = scenario.resolved_layout()
    solids = layout.solids()
    r = scenario.seeker.world.grid.robot_radius_m
    fx, fy = layout.footprint.size_x_m, layout.footprint.size_y_m
    obstacles = [s for s in solids if s.blocks_motion]
    blocked = unary_union([Polygon(s.footprint_polygon()) for s in obstacles])
    free = box(0.0, 0.0, fx, fy).difference(blocked).buffer(-r)  # where the robot's centre may be
    parts = list(free.geoms) if isinstance(free, MultiPolygon) else [free]
    x0, y0, _ = scenario.start_pose()
    tx = tuple(float(v) for v in scenario.radio.transmitter.position_m)
    goal_r = scenario.mission.goal_radius_m
    goal = Point(tx[0], tx[1]).buffer(goal_r)
    start_part = next((p for p in parts if p.covers(Point(x0, y0))), None)
    if start_part is None:
        raise UnreachableError(f"robot.start: ({x0}, {y0}) m has no room for a robot of radius {r} m")
    if not start_part.intersects(goal):
        raise UnreachableError(_blocking_cause(parts, goal, tx, goal_r, r, obstacles))
    length = _path_length(start_part, (x0, y0), goal.intersection(start_part))
    return CheckResult(len(solids), r, (x0, y0), tx, length)


def _blocking_cause(parts, goal, tx, goal_r: float, r: float, obstacles) -> str:
    from shapely.geometry import Polygon

    where = f"radio.transmitter.position_m: ({tx[0]}, {tx[1]}) m is not reachable from the start for a robot of radius {r} m"
    near = [p for p in parts if p.intersects(goal)]
    if not near:
        return f"{where}: no room for the robot within mission.goal_radius_m = {goal_r} m of it"
    area = max(near, key=lambda p: p.intersection(goal).area)
    ring = area.buffer(r + 0.05).exterior  # the sealed area's outline, out to the solids around it
    around = [s for s in obstacles if Polygon(s.footprint_polygon()).intersects(ring)]
    names = ", ".join(f"{s.kind} {s.name} ({s.source})" for s in around[:4]) + (" ..." if len(around) > 4 else "")
    return f"{where}: it lies in a sealed area of {area.area:.1f} m^2 enclosed by {names}"


def _path_length(region, start_xy: tuple[float, float], goal_region) -> float:
    """Shortest 8-connected path [m] over the cells of ``region`` from ``start_xy`` to any cell in
    ``goal_region`` (NaN when the goal is thinner than the grid sees)."""
    import shapely
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    res = PATH_RESOLUTION_M
    bx0, by0, bx1, by1 = region.bounds
    xs = np.arange(bx0 + res / 2, bx1, res)  # [nx]
    ys = np.arange(by0 + res / 2, by1, res)  # [ny]
    gx, gy = np.meshgrid(xs, ys)  # [ny, nx]
    shapely.prepare(region)
    ok = shapely.contains_xy(region, gx, gy)  # [ny, nx] free cells
    ix = np.clip(np.round((start_xy[0] - xs[0]) / res).astype(int), 0, len(xs) - 1)
    iy = np.clip(np.round((start_xy[1] - ys[0]) / res).astype(int), 0, len(ys) - 1)
    ok[iy, ix] = True  # the start itself, even when it sits between cell centres
    index = -np.ones(ok.shape, dtype=np.int64)
    index[ok] = np.arange(int(ok.sum()))
    rows, cols, w = [], [], []
    ny, nx = ok.shape
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):  # each undirected neighbour pair once
        a = index[: ny - dy, max(0, -dx): nx - max(0, dx)]  # cell (y, x)
        b = index[dy:, max(0, dx): nx - max(0, -dx)]  # cell (y + dy, x + dx)
        both = (a >= 0) & (b >= 0)
        rows.append(a[both])
        cols.append(b[both])
        w.append(np.full(int(both.sum()), res * math.hypot(dx, dy)))
    n = int(ok.sum())
    graph = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    dist = dijkstra(graph, directed=False, indices=int(index[iy, ix]))  # [n]
    # a goal sliver thinner than a cell still has a cell centre within half a cell of it
    in_goal = ok & shapely.contains_xy(goal_region.buffer(res / 2), gx, gy)
    reach = dist[index[in_goal]]
    return float(np.min(reach)) if reach.size else math.nan
