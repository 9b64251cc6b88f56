"""The follower's footprint check in closed loop: a holonomic base that ramps its commands at the
trot gait's accelerations, a 360-ray lidar cast at axis-aligned walls, and the true distance from
the body box to the walls by shapely at every physics step (an independent reference)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely import box as shapely_box
from shapely.geometry import Polygon
from shapely.ops import unary_union

from seeker.planner import FollowerConfig, PathFollower, VelocityLimits
from seeker.world.footprint import Footprint, box_corners

LIMITS = VelocityLimits(forward_m_s=1.0, backward_m_s=0.5, lateral_m_s=0.4, yaw_rad_s=0.8)
ACCEL = np.array([1.0, 1.0, 2.0])  # the trot gait's command ramps (vx, vy m/s^2, yaw rad/s^2)
LIDAR_OFFSET = np.array([0.05, 0.0])
CONTROL_DT, PHYSICS_DT = 0.05, 0.002


def _lidar(pose: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """Returns # [M, 2] in the lidar frame (body yaw) of 360 rays against boxes # [B, 4] (slabs)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    origin = pose[:2] + [c * LIDAR_OFFSET[0] - s * LIDAR_OFFSET[1], s * LIDAR_OFFSET[0] + c * LIDAR_OFFSET[1]]
    ang = np.deg2rad(np.arange(360.0))
    d = np.column_stack([np.cos(ang + pose[2]), np.sin(ang + pose[2])])  # [R, 2] world directions
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t0 = (walls[None, :, 0:2] - origin) * inv[:, None, :]  # [R, B, 2]
        t1 = (walls[None, :, 2:4] - origin) * inv[:, None, :]
    near = np.minimum(t0, t1).max(axis=2)
    far = np.maximum(t0, t1).min(axis=2)
    t = np.where((far >= near) & (far > 0), np.maximum(near, 0.0), np.inf).min(axis=1)  # [R]
    hit = t < 30.0
    return np.column_stack([np.cos(ang), np.sin(ang)])[hit] * t[hit, None]


def _run(follower: PathFollower, pose: np.ndarray, walls: np.ndarray, duration_s: float, stop_xy=None):
    """Closed loop; returns (final pose, smallest true box-to-wall distance, poses)."""
    solid = unary_union([shapely_box(*w) for w in walls])
    twist = np.zeros(3)
    pose = pose.astype(float).copy()
    returns = _lidar(pose, walls)
    d_min, trace = np.inf, [pose.copy()]
    for k in range(int(round(duration_s / CONTROL_DT))):
        if k % 2 == 0:  # lidar at 10 Hz, control at 20 Hz
            returns = _lidar(pose, walls)
        cmd, reached = follower.command(pose, returns)
        follower.track(cmd, k * CONTROL_DT)
        if reached or (stop_xy is not None and np.linalg.norm(pose[:2] - stop_xy) < 0.3):
            break
        for _ in range(int(round(CONTROL_DT / PHYSICS_DT))):
            twist += np.clip(cmd - twist, -ACCEL * PHYSICS_DT, ACCEL * PHYSICS_DT)
            c, s = math.cos(pose[2]), math.sin(pose[2])
            pose += PHYSICS_DT * np.array([c * twist[0] - s * twist[1], s * twist[0] + c * twist[1], twist[2]])
            d_min = min(d_min, Polygon(box_corners(pose[None], 0.53, 0.22)[0]).distance(solid))
        trace.append(pose.copy())
    return pose, d_min, np.array(trace)


def _follower(waypoints) -> PathFollower:
    f = PathFollower(FollowerConfig(), LIMITS)
    f.set_path(np.asarray(waypoints, dtype=float))
    return f


def test_full_speed_at_a_wall_stops_short_of_it():
    """The path runs through a wall 4 m ahead: the base, braking at 1 m/s^2, stops clear of it."""
    walls = np.array([[4.0, -3.0, 4.3, 3.0]])
    pose, d_min, _ = _run(_follower([[0.0, 0.0], [8.0, 0.0]]), np.zeros(3), walls, 12.0)
    assert d_min > 0.02
    assert pose[0] > 4.0 - 0.53 - 0.4  # and it got close (the check is not a blanket stop)


def test_turning_around_beside_a_wall_keeps_the_corners_off_it():
    """Standing 0.1 m from a wall on its left, facing along it, with the path behind: turning in
    place would swing a corner 0.35 m into the wall; the robot must not touch it and still turns."""
    walls = np.array([[-5.0, 0.32, 5.0, 0.6], [-5.0, -3.6, 5.0, -3.3]])  # the wall, and a far one
    f = _follower([[0.0, 0.0], [-1.0, -1.0], [-4.0, -1.0]])
    pose, d_min, trace = _run(f, np.zeros(3), walls, 30.0)
    assert d_min > 0.0
    assert np.linalg.norm(pose[:2] - [-4.0, -1.0]) < 0.6
    # the same turn in place, unchecked, reaches into the wall: the check had something to do
    solid = unary_union([shapely_box(*w) for w in walls])
    swing = [Polygon(box_corners(np.array([[0.0, 0.0, a]]), 0.53, 0.22)[0]).intersects(solid) for a in np.linspace(0, math.pi, 30)]
    assert any(swing)


@pytest.mark.parametrize("offset_m", [0.0, 0.15])
def test_an_aligned_door_between_width_and_diagonal_is_passed_without_contact(offset_m):
    """A 0.8 m door (wider than the 0.44 m box, narrower than its 1.15 m diagonal), the path
    straight through it: the robot passes without touching a jamb."""
    walls = np.array([[-0.1, -6.0, 0.1, -0.4], [-0.1, 0.4, 0.1, 6.0]])
    f = _follower([[-3.0, offset_m], [3.0, offset_m]])
    pose, d_min, _ = _run(f, np.array([-3.0, offset_m, 0.0]), walls, 20.0)
    assert d_min > 0.0
    assert pose[0] > 2.0


def test_motion_clearance_is_a_lower_bound_of_the_dense_motion():
    """For random commands and returns, the clearance the follower's motion check reports never
    exceeds the smallest distance over the same ramped motion integrated every millisecond."""
    rng = np.random.default_rng(3)
    f = PathFollower(FollowerConfig(), LIMITS)
    fp = Footprint()
    for _ in range(20):
        f.base_twist = rng.uniform([-0.5, -0.4, -0.8], [1.0, 0.4, 0.8])
        cmd = rng.uniform([-0.5, -0.4, -0.8], [1.0, 0.4, 0.8])
        pts = rng.uniform(-2.0, 2.0, (30, 2))
        pts = pts[fp.clearance(np.zeros((1, 3)), pts)[0] > 0]
        lower, _ = f._motion_clearance(cmd[None], f.base_twist, pts)
        # dense: the same ramp-then-brake profile, fine Euler steps
        cfg, twist, pose, dense = f.config, f.base_twist.copy(), np.zeros(3), np.inf
        t_end = f._horizon_s
        for t in np.arange(0.0, t_end, 1e-3):
            target = cmd if t < cfg.safety_hold_s else np.zeros(3)
            twist += np.clip(target - twist, -ACCEL * 1e-3, ACCEL * 1e-3)
            c, s = math.cos(pose[2]), math.sin(pose[2])
            pose = pose + 1e-3 * np.array([c * twist[0] - s * twist[1], s * twist[0] + c * twist[1], twist[2]])
            dense = min(dense, float(fp.clearance(pose[None], pts).min()))
        assert lower[0] <= dense + 2e-3


def _motions_reference(f: PathFollower, twists: np.ndarray, current: np.ndarray):
    """The numpy formulation of the checked motions the compiled loops replaced."""
    cfg = f.config
    accel = np.array([cfg.base_accel_m_s2, cfg.base_accel_m_s2, cfg.base_yaw_accel_rad_s2])
    dt = f._horizon_s / cfg.safety_samples
    t = (np.arange(cfg.safety_samples) + 0.5) * dt
    hold = cfg.safety_hold_s
    ramp_up = np.clip(twists[:, None, :] - current, -accel * np.minimum(t, hold)[:, None], accel * np.minimum(t, hold)[:, None])
    u = current + ramp_up
    u = np.sign(u) * np.maximum(np.abs(u) - accel * np.maximum(t - hold, 0.0)[:, None], 0.0)
    dphi = u[..., 2] * dt
    phi = np.concatenate([np.zeros((len(twists), 1)), np.cumsum(dphi, axis=1)], axis=1)
    mid = phi[:, :-1] + 0.5 * dphi
    c, s = np.cos(mid), np.sin(mid)
    dx, dy = (c * u[..., 0] - s * u[..., 1]) * dt, (s * u[..., 0] + c * u[..., 1]) * dt
    zero = np.zeros((len(twists), 1))
    poses = np.stack([np.concatenate([zero, np.cumsum(dx, axis=1)], axis=1), np.concatenate([zero, np.cumsum(dy, axis=1)], axis=1), phi], axis=-1)
    step = dt * np.max(np.hypot(u[..., 0], u[..., 1]) + np.abs(u[..., 2]) * f.footprint.circumradius_m, axis=1)
    return poses, step


def test_checked_motions_match_the_numpy_reference():
    """The compiled ramp, brake, midpoint integration and clearance give, to the bit, the motion
    clearance of the numpy formulation's poses and steps (by the dense ``Footprint.clearance``),
    for commands faster and slower than the current velocity, either sign, zero components and
    the ramp's limits."""
    f = PathFollower(FollowerConfig(), VelocityLimits())
    fp = f.footprint
    rng = np.random.default_rng(5)
    for trial in range(200):
        twists = rng.uniform(-1.0, 1.0, (rng.integers(1, 25), 3)) * rng.integers(0, 2, 3)  # some components zero
        current = rng.uniform(-1.0, 1.0, 3) * (trial % 3 != 0)
        pts = rng.uniform(-3.0, 3.0, (int(rng.integers(1, 40)), 2))
        lower, ahead = f._motion_clearance(twists, current, pts)
        ref_poses, ref_step = _motions_reference(f, twists, current)
        dense = fp.clearance(ref_poses.reshape(-1, 3), pts).min(axis=1).reshape(len(twists), -1)  # [C, T]
        np.testing.assert_array_equal(lower, dense.min(axis=1) - 0.5 * ref_step, err_msg=f"trial {trial}")
        np.testing.assert_array_equal(ahead, dense[:, 1:].min(axis=1), err_msg=f"trial {trial}")


def test_projection_onto_the_path_equals_the_numpy_formulation():
    """The arc length of the closest path point within the progress window (the compiled search)
    equals numpy's clip / argmin formulation, ties to the first segment, on random paths (doubling
    back and crossing themselves) and progress values."""
    rng = np.random.default_rng(2)
    f = PathFollower(FollowerConfig(), VelocityLimits())
    for _ in range(200):
        w = np.cumsum(rng.normal(scale=1.0, size=(int(rng.integers(2, 12)), 2)), axis=0)
        f.set_path(w)
        if len(f.path) < 2:
            continue
        f._progress_s = float(rng.uniform(0.0, f._cum[-1]))
        xy = w[int(rng.integers(len(w)))] + rng.normal(scale=0.7, size=2)
        u = np.minimum(np.maximum(((xy[0] - f._seg_x) * f._seg_dx + (xy[1] - f._seg_y) * f._seg_dy) / f._seg_len2, 0.0), 1.0)
        ex, ey = f._seg_x + f._seg_dx * u - xy[0], f._seg_y + f._seg_dy * u - xy[1]
        d = np.sqrt(ex * ex + ey * ey)
        s = f._seg_s0 + u * f._seg_len
        ok = (s >= f._progress_s - 0.5) & (s <= f._progress_s + 3.0)
        if not ok.any():
            ok[:] = True
        ref = max(f._progress_s, float(s[int(np.argmin(np.where(ok, d, np.inf)))]))
        assert f._project(xy) == ref
