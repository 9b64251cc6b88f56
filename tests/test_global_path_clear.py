"""The global plan's path is clear end to end, so its success probability is not zeroed by a
straight node-to-node segment far ahead (a door seen from 30 m away)."""

from __future__ import annotations

import numpy as np
from _lidar import cast_scan
from _standin import TinyGP

from seeker.planner import PlannerConfig, plan_global
from seeker.planner.base import PlanContext
from seeker.world import WorldBelief, WorldConfig
from sim.geometry import occupancy_grid
from sim.layout import Layout


def _long_hall_with_a_door():
    """A 40 x 8 m hall; a wall at x = 34 with a 1.2 m door near its south end (y 1.0-2.2) closes
    a room in the east. The robot starts at the west end; scans along the hall map it all."""
    lay = Layout(
        footprint=dict(size_x_m=40.0, size_y_m=8.0),
        outer_walls=dict(thickness_m=0.3),
        walls=[dict(start_m=(34.0, 0.3), end_m=(34.0, 7.7), thickness_m=0.25, openings=[dict(center_m=1.3, width_m=1.2)])],
    )
    truth = occupancy_grid(lay, 0.05)
    w = WorldBelief(WorldConfig(), np.array([2.0, 6.0]))
    for x in np.arange(2.0, 33.1, 3.0):
        for y in (2.0, 6.0):
            r, h, d = cast_scan(truth, np.array([x, y, 0.0]), n_rays=720)
            w.integrate(np.array([x, y, 0.0]), r, h, d)
    return w


def _dense_points(wps: np.ndarray, step_m: float) -> np.ndarray:
    pts = [wps[0]]
    for a, b in zip(wps[:-1], wps[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step_m)), 1)
        pts.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.asarray(pts)


def test_far_door_does_not_zero_the_global_plan():
    w = _long_hall_with_a_door()
    gp = TinyGP()
    for x in np.arange(1.0, 33.1, 1.0):  # the hall is measured all over: the room's frontiers win
        for y in (2.0, 4.0, 6.0):
            gp.add_measurement(np.array([x, y]), 0.2, 0.0)
    pose = np.array([2.0, 6.0, 0.0])
    local = w.local_roadmap(pose[:2])
    gp.set_local_roadmap(local)
    ctx = PlanContext(time_s=0.0, pose=pose, world=w, model=gp, local=local, incumbent=0.2,
                      time_remaining_s=600.0, rng=np.random.default_rng(0))
    plan = plan_global(ctx, PlannerConfig())
    assert plan is not None
    assert plan.targets_m[0][0] > 34.0, plan.targets_m  # the room behind the door
    # independent check on the grid: every point of the path (after the robot's own radius) lies
    # in a cell that is not within the robot radius of an obstacle
    g = w.grid
    pts = _dense_points(plan.waypoints_m, 0.5 * g.resolution_m)
    pts = pts[np.linalg.norm(pts - pose[:2], axis=1) > g.config.robot_radius_m]
    iy, ix = g.index(pts)
    assert not g.inflated[iy, ix].any(), pts[g.inflated[iy, ix]][:3]
    assert plan.p_success > 0.0
