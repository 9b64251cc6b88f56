"""Sensors against analytic references: lidar ranges in a rectangular room and to the floor, own-body
exclusion, dropout and noise statistics, pose-sensor noise and random-walk drift statistics."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from pydantic import ValidationError

from sim import constants as C
from sim.arena.garage import GarageArena
from sim.layout import Footprint, Layout
from sim.sensors import (
    ConstantSnr,
    Lidar,
    LidarConfig,
    PoseSensor,
    PoseSensorConfig,
    lidar_directions,
)
from sim.walker.config import RobotConfig
from sim.world import build_physics

ROOM = (10.0, 8.0)  # footprint; outer walls 0.3 m thick, so the free interior is [0.3, 9.7] x [0.3, 7.7]
T = 0.3
POSE = (3.0, 4.0, 0.3)


@pytest.fixture(scope="module")
def room_physics():
    layout = Layout(footprint=Footprint(size_x_m=ROOM[0], size_y_m=ROOM[1]))
    return build_physics(GarageArena(layout), RobotConfig(base="legged"), POSE)


def _box_distance(x, y, angles):
    """Distance from (x, y) along each world angle to the inner faces of the room # [n]."""
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (ROOM[0] - T - x) / c, np.where(c < 0, (T - x) / c, np.inf))
        ty = np.where(s > 0, (ROOM[1] - T - y) / s, np.where(s < 0, (T - y) / s, np.inf))
    return np.minimum(tx, ty)


def _site(physics):
    m, d = physics.model.ptr, physics.data.ptr
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, C.walker_name(C.LIDAR_SITE))
    return m, d, d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()


def test_directions_are_unit_and_ordered():
    cfg = LidarConfig(vertical_angles_deg=(-10.0, 0.0, 15.0), horizontal_resolution_deg=2.0)
    d = lidar_directions(cfg)
    assert d.shape == (3 * 180, 3) == (cfg.n_rays, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.degrees(np.arcsin(d[::180, 2])), [-10.0, 0.0, 15.0], atol=1e-9)
    np.testing.assert_allclose(np.degrees(np.arctan2(d[180 + 45, 1], d[180 + 45, 0])), 90.0, atol=1e-9)


def test_horizontal_ranges_match_room_geometry(room_physics):
    m, d, pos, xmat = _site(room_physics)
    yaw = math.atan2(xmat[1, 0], xmat[0, 0])
    assert yaw == pytest.approx(POSE[2], abs=1e-6)
    noise = 0.01
    lidar = Lidar(LidarConfig(noise_std_m=noise), m)
    ranges, hit = lidar.scan(d, np.random.default_rng(1))
    az = np.arange(360) * math.pi / 180
    expected = _box_distance(pos[0], pos[1], yaw + az)
    assert hit.all()
    err = ranges - expected
    assert np.max(np.abs(err)) < 5 * noise
    assert abs(np.std(err) - noise) < 0.15 * noise  # 360 samples: std of the std estimate ~3.7 %
    # Noise-free ranges agree to floating point.
    np.testing.assert_allclose(lidar.true_ranges(d), expected, atol=1e-9)


def test_max_range_gives_no_return(room_physics):
    m, d, pos, xmat = _site(room_physics)
    yaw = math.atan2(xmat[1, 0], xmat[0, 0])
    lidar = Lidar(LidarConfig(noise_std_m=0.0, max_range_m=3.0), m)
    ranges, hit = lidar.scan(d, np.random.default_rng(0))
    expected = _box_distance(pos[0], pos[1], yaw + np.arange(360) * math.pi / 180)
    np.testing.assert_array_equal(hit, expected <= 3.0)
    np.testing.assert_allclose(ranges[~hit], 3.0)
    np.testing.assert_allclose(ranges[hit], expected[hit], atol=1e-9)


@pytest.mark.parametrize("groups", [(0, 3), None])  # group filter, or the re-cast past own geoms
def test_own_body_is_excluded(room_physics, groups):
    """A steep ring looks down past the torso and legs: with exclusion every ray reaches the floor
    at h / sin(60 deg); without it, some rays stop on the robot."""
    m, d, pos, _ = _site(room_physics)
    cfg = LidarConfig(vertical_angles_deg=(-60.0,), noise_std_m=0.0, horizontal_resolution_deg=2.0,
                      geom_groups=groups)
    expected = pos[2] / math.sin(math.radians(60.0))
    ranges, hit = Lidar(cfg, m).scan(d, np.random.default_rng(0))
    assert hit.all()
    np.testing.assert_allclose(ranges, expected, atol=1e-6)
    ranges_self, _ = Lidar(cfg, m, exclude_root_body=None).scan(d, np.random.default_rng(0))
    assert np.sum(ranges_self < expected - 0.05) > 10


def test_dropout_rate(room_physics):
    m, d, _, _ = _site(room_physics)
    p = 0.3
    lidar = Lidar(LidarConfig(noise_std_m=0.0, dropout_probability=p), m)
    rng = np.random.RandomState(5)  # composer's kind of random state
    misses = [~lidar.scan(d, rng).hit for _ in range(20)]
    frac = np.mean(misses)
    assert abs(frac - p) < 4 * math.sqrt(p * (1 - p) / (20 * 360))
    ranges, hit = lidar.scan(d, rng)
    assert ranges.shape == hit.shape == (360,) and hit.dtype == bool
    assert np.all(ranges[~hit] == lidar.config.max_range_m)


def test_dropout_zero_and_one(room_physics):
    m, d, _, _ = _site(room_physics)
    none = Lidar(LidarConfig(dropout_probability=1.0), m).scan(d, np.random.default_rng(0))
    assert not none.hit.any() and np.all(none.ranges_m == 30.0)
    assert Lidar(LidarConfig(dropout_probability=0.0), m).scan(d, np.random.default_rng(0)).hit.all()


@pytest.mark.parametrize("kwargs, needle", [
    (dict(horizontal_resolution_deg=0.7), "does not divide 360"),
    (dict(vertical_angles_deg=(95.0,)), "(-90, 90)"),
    (dict(dropout_probability=1.5), "dropout_probability"),
    (dict(max_range_m=-1.0), "max_range_m"),
    (dict(rate_hz=0.0), "rate_hz"),
    (dict(unknown=1), "unknown"),
    (dict(geom_groups=(0, 6)), "geom group 6"),
    (dict(geom_groups=()), "at least one group"),
])
def test_lidar_config_validation(kwargs, needle):
    with pytest.raises(ValidationError) as err:
        LidarConfig(**kwargs)
    assert needle in str(err.value)


def test_lidar_rejects_bad_site(room_physics):
    with pytest.raises(ValueError, match="nosuchsite"):
        Lidar(LidarConfig(), room_physics.model.ptr, site="nosuchsite")


# ---- pose sensor ----------------------------------------------------------------------------------


def test_pose_white_noise_statistics():
    sd_xy, sd_yaw = 0.05, 0.02
    sensor = PoseSensor(PoseSensorConfig(position_noise_std_m=sd_xy, yaw_noise_std_rad=sd_yaw), np.random.default_rng(3))
    true = np.array([2.0, -1.0, 0.5])
    n = 4000
    err = np.array([sensor.measure(true, 0.05 * k) for k in range(n)]) - true  # [n, 3]
    assert np.all(np.abs(err.mean(axis=0)) < 4 * np.array([sd_xy, sd_xy, sd_yaw]) / math.sqrt(n))
    # Std estimate of a normal sample: relative std 1 / sqrt(2 n) ~ 1.1 %; allow 5 %.
    np.testing.assert_allclose(err.std(axis=0), [sd_xy, sd_xy, sd_yaw], rtol=0.05)
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 4 / math.sqrt(n)


def test_pose_random_walk_variance_grows_linearly():
    """Drift of a random walk after T seconds has variance sigma^2 T (independent of the step)."""
    sigma, sigma_yaw, horizon_s = 0.1, 0.01, 4.0
    cfg = PoseSensorConfig(position_drift_std_m_per_sqrt_s=sigma, yaw_drift_std_rad_per_sqrt_s=sigma_yaw)
    ends = []
    seq = np.random.SeedSequence(11)
    for child in seq.spawn(1500):
        sensor = PoseSensor(cfg, np.random.default_rng(child))
        for k in range(9):  # uneven steps: 0, 0.25, ..., then one long step
            sensor.measure(np.zeros(3), 0.25 * k)
        ends.append(sensor.measure(np.zeros(3), horizon_s))
    ends = np.array(ends)  # [1500, 3]
    var = ends.var(axis=0)
    np.testing.assert_allclose(var, [sigma**2 * horizon_s] * 2 + [sigma_yaw**2 * horizon_s], rtol=0.12)


def test_pose_yaw_wraps_and_truth_without_noise():
    sensor = PoseSensor(PoseSensorConfig(yaw_noise_std_rad=0.2), np.random.default_rng(0))
    yaws = np.array([sensor.measure(np.array([0.0, 0.0, math.pi - 0.01]), 0.0)[2] for _ in range(200)])
    assert np.all((yaws >= -math.pi) & (yaws < math.pi))
    assert np.any(yaws < 0)  # some wrapped across +-pi
    exact = PoseSensor(PoseSensorConfig(), np.random.default_rng(0))
    np.testing.assert_array_equal(exact.measure(np.array([1.0, 2.0, 0.3]), 0.0), [1.0, 2.0, 0.3])


def test_pose_sensor_rejects_bad_input():
    sensor = PoseSensor(PoseSensorConfig(position_drift_std_m_per_sqrt_s=0.1), np.random.default_rng(0))
    sensor.measure(np.zeros(3), 1.0)
    drift = sensor.drift
    with pytest.raises(ValueError, match="backwards"):
        sensor.measure(np.zeros(3), 0.5)
    with pytest.raises(ValueError, match="true_pose"):
        sensor.measure(np.array([0.0, np.nan, 0.0]), 2.0)
    np.testing.assert_array_equal(sensor.drift, drift)  # state unchanged


def test_constant_snr_stand_in():
    src = ConstantSnr(30.0, source_m=np.array([0.0, 0.0, 1.0]))
    src.reset(np.random.default_rng(0))  # the interface of sim.radio.SnrSensor
    # Free-space decay: 20 log10(10) = 20 dB lower at 10 m than at 1 m.
    assert src.sample(np.array([10.0, 0.0, 1.0]), 0.0) == pytest.approx(10.0)
    assert src.sample(np.array([1.0, 0.0, 1.0]), 0.0) == pytest.approx(30.0)
