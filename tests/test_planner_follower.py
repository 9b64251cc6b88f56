"""Path follower on independent kinematic models (unicycle and holonomic), within the limits."""

from __future__ import annotations

import numpy as np
import pytest

from seeker.planner import FollowerConfig, PathFollower, VelocityLimits

LIMITS = VelocityLimits(forward_m_s=1.0, backward_m_s=0.5, lateral_m_s=0.4, yaw_rad_s=0.8)


def _integrate(pose, cmd, dt, holonomic):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    vy = cmd[1] if holonomic else 0.0
    return np.array([pose[0] + dt * (c * cmd[0] - s * vy), pose[1] + dt * (s * cmd[0] + c * vy), pose[2] + dt * cmd[2]])


@pytest.mark.parametrize("holonomic", [True, False])
def test_follower_reaches_every_waypoint_within_limits(holonomic):
    wps = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 5.0], [-2.0, 1.0]])
    f = PathFollower(FollowerConfig(), LIMITS)
    f.set_path(wps)
    pose = np.array([0.0, 0.0, np.pi / 2])  # facing away from the first leg
    dt, visited, reached = 0.05, np.zeros(len(wps), dtype=bool), False
    max_dev = 0.0
    for _ in range(1200):
        cmd, reached = f.command(pose)
        assert -LIMITS.backward_m_s - 1e-12 <= cmd[0] <= LIMITS.forward_m_s + 1e-12
        assert abs(cmd[1]) <= LIMITS.lateral_m_s + 1e-12 and abs(cmd[2]) <= LIMITS.yaw_rad_s + 1e-12
        if reached:
            break
        pose = _integrate(pose, cmd, dt, holonomic)
        visited |= np.linalg.norm(wps - pose[:2], axis=1) < 0.6
        # deviation from the polyline (dense reference distance)
        seg = np.linspace(0, 1, 200)[:, None]
        dense = np.vstack([a + (b - a) * seg for a, b in zip(wps[:-1], wps[1:], strict=True)])
        max_dev = max(max_dev, np.min(np.linalg.norm(dense - pose[:2], axis=1)))
    assert reached
    assert np.linalg.norm(pose[:2] - wps[-1]) < FollowerConfig().goal_tolerance_m + 0.05
    assert visited.all()
    assert max_dev < 0.8


def test_safety_check_stops_before_a_return_ahead():
    f = PathFollower(FollowerConfig(), LIMITS)
    f.set_path(np.array([[0.0, 0.0], [5.0, 0.0]]))
    wall = np.stack([np.full(21, 0.75), np.linspace(-1, 1, 21)], axis=1)  # returns 0.75 m ahead [21, 2]
    free, _ = f.command(np.zeros(3), wall + [3.0, 0.0])
    assert free[0] > 0.5
    for k in range(30):  # the base gets up to full speed
        f.track(free, 0.05 * k)
    cmd, _ = f.command(np.zeros(3), wall)
    # the box front is 0.75 + 0.05 (lidar offset) - 0.53 = 0.27 m from the wall; at 0.8 m/s,
    # braking at 1 m/s^2 takes 0.32 m: every motion ends inside the 0.08 m margin, so the robot
    # stops (test_follower_footprint.py checks the distances in closed loop)
    np.testing.assert_array_equal(cmd, np.zeros(3))


def test_boxed_in_robot_flags_its_plan_blocked_after_a_while():
    """Returns all round the box, 5 cm off (inside the margin): no motion is clear, the robot
    stays put, and after blocked_replan_s of that the plan counts as blocked (a replan)."""
    f = PathFollower(FollowerConfig(), LIMITS)
    f.set_path(np.array([[0.0, 0.0], [5.0, 0.0]]))
    hx, hy = 0.53 + 0.05, 0.22 + 0.05
    u = np.linspace(-1, 1, 41)
    ring = np.vstack([np.column_stack([hx * u, np.full(41, hy)]), np.column_stack([hx * u, np.full(41, -hy)]),
                      np.column_stack([np.full(41, hx), hy * u]), np.column_stack([np.full(41, -hx), hy * u])])
    returns = ring - [0.05, 0.0]  # measured from the lidar, 5 cm ahead of the centre
    for k in range(25):
        cmd, _ = f.command(np.zeros(3), returns)
        np.testing.assert_array_equal(cmd, np.zeros(3))
        f.track(cmd, 0.05 * k)
        assert f.blocked == (0.05 * k >= FollowerConfig().blocked_replan_s - 1e-9)


def test_bad_path_raises_and_keeps_old_path():
    f = PathFollower(FollowerConfig(), LIMITS)
    f.set_path(np.array([[0.0, 0.0], [1.0, 0.0]]))
    with pytest.raises(ValueError, match="waypoints_m"):
        f.set_path(np.array([[0.0, np.nan], [1.0, 0.0]]))
    assert f.path.shape == (2, 2)


def test_points_at_interpolates_the_polyline():
    """Against np.interp of each coordinate over the cumulative arc length, clipped at both ends."""
    rng = np.random.default_rng(4)
    f = PathFollower(FollowerConfig(), LIMITS)
    f.set_path(np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [6.0, 6.0]]))
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(f.path, axis=0), axis=1))])
    s = np.concatenate([[-1.0, 0.0, 3.0, cum[-1], cum[-1] + 2.0], rng.uniform(0, cum[-1], 50)])
    ref = np.stack([np.interp(s, cum, f.path[:, 0]), np.interp(s, cum, f.path[:, 1])], axis=1)
    np.testing.assert_allclose(f.points_at(s), ref, atol=1e-12)


def test_paths_that_double_back_lose_the_spike_but_lattice_turns_stay():
    """An entry node 0.7 m behind the start (out and back, 166 degrees) is dropped; a lattice
    path's 135-degree turn after 1 m legs is kept."""
    f = PathFollower(FollowerConfig(), LIMITS)
    f.set_path(np.array([[5.1, 35.5], [5.3, 34.7], [5.3, 36.3], [5.7, 36.7]]))
    np.testing.assert_array_equal(f.path, [[5.1, 35.5], [5.3, 36.3], [5.7, 36.7]])
    lattice = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 2.0]])
    f.set_path(lattice)
    np.testing.assert_array_equal(f.path, lattice)


def test_base_velocity_estimate_ramps_at_the_base_accelerations():
    """After a step command the estimate follows the trot gait's ramps (1 m/s^2, 2 rad/s^2):
    v(t) = min(a t, v_cmd) per component."""
    f = PathFollower(FollowerConfig(), LIMITS)
    cmd = np.array([0.8, -0.3, 0.6])
    for k in range(40):
        t = 0.05 * k
        f.track(cmd, t)
        expected = np.sign(cmd) * np.minimum(np.array([1.0, 1.0, 2.0]) * t, np.abs(cmd))
        np.testing.assert_allclose(f.base_twist, expected, atol=1e-12)
