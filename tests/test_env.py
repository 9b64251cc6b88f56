"""The composer environment: specs, smoke run, the hooks (controller rate, observables' update
intervals, corruptor noise from the environment's random state, termination on fall, time limit
and invalid state), determinism, action checks, collisions."""

from __future__ import annotations

import math

import dm_env
import mujoco
import numpy as np
import pytest
from pydantic import ValidationError

from sim import constants as C
from sim.arena.garage import GarageArena, StartPoseError
from sim.env import EnvConfig, EpisodeStatus, make_env
from sim.layout import Footprint, Layout, PillarGrid
from sim.sensors import ConstantSnr, LidarConfig, PoseSensorConfig
from sim.walker.config import RobotConfig
from sim.walker.controllers import make_controller
from sim.world import build_physics

STATUS_FALLEN, STATUS_RUNNING, STATUS_TIME_LIMIT = EpisodeStatus.FALLEN, EpisodeStatus.RUNNING, EpisodeStatus.TIME_LIMIT

ROOM = Layout(
    footprint=Footprint(size_x_m=12.0, size_y_m=10.0),
    pillars=[PillarGrid(origin_m=(8.0, 7.5), spacing_m=(4.0, 4.0), count=(1, 1))],
)
PLANAR = RobotConfig(base="planar")
SMALL_LIDAR = LidarConfig(horizontal_resolution_deg=4.0)


def _env(robot=PLANAR, seed=0, start=(4.0, 4.0, 0.0), snr=True, **cfg):
    cfg.setdefault("lidar", SMALL_LIDAR)
    return make_env(ROOM, robot, EnvConfig(**cfg), start_pose=start, seed=seed,
                    snr_sensor=ConstantSnr(20.0, source_m=np.array([10.0, 8.0, 1.0])) if snr else None,
                    transmitter_m=np.array([10.0, 8.0, 1.0]))


def _check_obs(env, obs):
    spec = env.observation_spec()
    assert set(obs) == set(spec)
    for k, s in spec.items():
        s.validate(obs[k])  # shape and dtype as declared
        if k != C.OBS_SNR and np.issubdtype(s.dtype, np.floating):
            assert np.all(np.isfinite(obs[k])), k


@pytest.mark.parametrize("base", ["legged", "planar"])
def test_smoke_random_commands(base):
    env = _env(RobotConfig(base=base), seed=3)
    rng = np.random.default_rng(0)
    ts = env.reset()
    assert ts.first() and env.status == STATUS_RUNNING
    _check_obs(env, ts.observation)
    spec = env.action_spec()
    for k in range(40):  # 2 s
        if k % 10 == 0:
            a = rng.uniform(spec.minimum, spec.maximum)
        ts = env.step(a)
        _check_obs(env, ts.observation)
        assert np.isfinite(ts.observation[C.OBS_SNR])  # 10 Hz samples, held in between
    assert ts.mid() and env.status == STATUS_RUNNING, env.events
    assert ts.observation[C.OBS_TIME] == pytest.approx(2.0)
    assert env.stats["steps"] == 40 and env.stats["clipped_actions"] == 0
    assert ts.observation[C.OBS_ANTENNA_HEIGHT] > 0.5


def test_action_spec_is_the_robot_limits():
    env = _env()
    spec = env.action_spec()
    lim = PLANAR.limits
    assert isinstance(spec, dm_env.specs.BoundedArray) and spec.shape == (3,)
    np.testing.assert_array_equal(spec.minimum, [-lim.backward_m_s, -lim.lateral_m_s, -lim.yaw_rad_s])
    np.testing.assert_array_equal(spec.maximum, [lim.forward_m_s, lim.lateral_m_s, lim.yaw_rad_s])
    custom = _env(command_min=(-0.2, -0.1, -0.3), command_max=(0.5, 0.1, 0.3)).action_spec()
    np.testing.assert_array_equal(custom.maximum, [0.5, 0.1, 0.3])


def test_bad_actions_raise_and_leave_state_unchanged():
    env = _env()
    env.reset()
    env.step([0.2, 0.0, 0.0])
    t, stats = env.time_s, dict(env.stats)
    for bad in ([np.nan, 0.0, 0.0], [0.0, np.inf, 0.0]):
        with pytest.raises(ValueError, match="finite"):
            env.step(bad)
    with pytest.raises(ValueError, match="shape"):
        env.step([0.1, 0.2])
    assert env.time_s == t and env.stats == stats


def test_clipped_actions_counted_and_speed_bounded():
    env = _env(start=(2.0, 2.0, 0.0))
    env.reset()
    for _ in range(40):
        ts = env.step([5.0, 0.0, 0.0])
    assert env.stats["clipped_actions"] == 40
    assert ts.observation[C.OBS_BASE_VELOCITY][0] == pytest.approx(PLANAR.limits.forward_m_s, abs=0.03)


class _Recorder:
    """Stands in for a walker's apply_action and an SNR sensor: records the physics time of each call."""

    def __init__(self, wrapped):
        self.times: list[float] = []
        self._wrapped = wrapped

    def __call__(self, physics, *args):
        self.times.append(float(physics.data.time))
        return self._wrapped(physics, *args)


def test_rates_and_controller_period():
    env = _env(control_rate_hz=20.0, snr_rate_hz=5.0)
    walker = env.task.walker
    calls = walker.apply_action = _Recorder(walker.apply_action)
    # composer substeps of 10 MuJoCo steps (50 ms, the common period of 50, 100 and 200 ms); the
    # controller's 20 ms ticks run inside them
    assert env.task.mj_steps_per_substep == 10 and env.task.observables[C.OBS_LIDAR_RANGES].update_interval == 2
    ts = env.reset()
    assert ts.observation[C.OBS_LIDAR_FRESH] and ts.observation[C.OBS_SNR_FRESH]
    lidar_fresh, snr_fresh, snr, ranges = [], [], [], []
    for _ in range(20):
        ts = env.step([0.3, 0.0, 0.1])
        lidar_fresh.append(bool(ts.observation[C.OBS_LIDAR_FRESH]))
        snr_fresh.append(bool(ts.observation[C.OBS_SNR_FRESH]))
        snr.append(float(ts.observation[C.OBS_SNR]))
        ranges.append(ts.observation[C.OBS_LIDAR_RANGES])
        assert ts.reward == (snr[-1] if snr_fresh[-1] else 0.0)
    # 10 Hz lidar at 20 Hz control: every second step; 5 Hz SNR: every fourth.
    assert lidar_fresh == [False, True] * 10
    assert snr_fresh == [False, False, False, True] * 5
    assert env.stats["lidar_scans"] == 11 and env.stats["snr_samples"] == 6
    # Between updates composer holds the last value: the robot moves, the stale readings do not.
    for k in range(0, 20, 2):
        assert not lidar_fresh[k] and np.array_equal(ranges[k], ranges[k - 1] if k else ranges[k])
    assert snr[0] == snr[1] == snr[2] != snr[3]
    # Controller at 50 Hz: 50 calls in 1 s, at multiples of 0.02 s.
    assert len(calls.times) == 50
    np.testing.assert_allclose(np.diff(calls.times), PLANAR.control_period_s, atol=1e-9)


def test_lidar_updates_at_10_hz_on_the_legged_step():
    """At 500 Hz physics and 20 Hz control, composer updates the lidar every 2 substeps of 25
    MuJoCo steps (0.1 s): a fresh scan (the noise-free ranges of that moment) every second step,
    held in between."""
    env = _env(RobotConfig(base="legged"), lidar=LidarConfig(horizontal_resolution_deg=4.0, noise_std_m=0.0))
    task = env.task
    assert task.mj_steps_per_substep == 25 and task.physics_steps_per_control_step == 1
    assert task.observables[C.OBS_LIDAR_RANGES].update_interval == 2
    last = env.reset().observation[C.OBS_LIDAR_RANGES]
    lidar = env.task.sensors.lidar
    fresh = []
    for _ in range(10):
        obs = env.step([0.0, 0.0, 0.6]).observation  # turning: every scan differs
        fresh.append(bool(obs[C.OBS_LIDAR_FRESH]))
        truth = np.minimum(lidar.true_ranges(env.physics.data.ptr), lidar.config.max_range_m)
        if fresh[-1]:
            np.testing.assert_allclose(obs[C.OBS_LIDAR_RANGES], truth, atol=1e-9)
        else:
            np.testing.assert_array_equal(obs[C.OBS_LIDAR_RANGES], last)
            assert not np.allclose(obs[C.OBS_LIDAR_RANGES], truth, atol=1e-6)
        last = obs[C.OBS_LIDAR_RANGES]
    assert fresh == [False, True] * 5


@pytest.mark.parametrize("base", ["legged", "planar"])
def test_batched_substeps_match_single_mujoco_steps(base):
    """A substep of several MuJoCo steps changes nothing but the hook count: against an env whose
    odd SNR rate forces one MuJoCo step per substep, the true trajectory is the same bit for bit."""
    batched = _env(RobotConfig(base=base), snr=False)
    single = _env(RobotConfig(base=base), snr=False, snr_rate_hz=3.0)
    assert batched.task.mj_steps_per_substep > 1 and single.task.mj_steps_per_substep == 1
    a, b = _run(batched, 40), _run(single, 40)
    for oa, ob in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa[C.OBS_POSE_TRUE], ob[C.OBS_POSE_TRUE])
        np.testing.assert_array_equal(oa[C.OBS_LIDAR_RANGES], ob[C.OBS_LIDAR_RANGES])


def test_lidar_noise_is_a_corruptor_seeded_by_the_environment():
    """Noise-free ranges against the corruptor's output: Gaussian with the configured std, the
    same draws for the same environment seed, others for another seed."""
    cfg = dict(lidar=LidarConfig(horizontal_resolution_deg=4.0, noise_std_m=0.05))
    a, b, c = (_env(seed=s, **cfg) for s in (7, 7, 8))
    obs = [e.reset().observation[C.OBS_LIDAR_RANGES] for e in (a, b, c)]
    true = a.task.sensors.lidar.true_ranges(a.physics.data.ptr)
    hit = a.reset().observation[C.OBS_LIDAR_HIT]
    np.testing.assert_array_equal(obs[0], obs[1])
    assert not np.array_equal(obs[0], obs[2])
    err = (obs[0] - true)[hit]
    assert abs(err.mean()) < 0.05 * 4 / math.sqrt(err.size)
    assert err.std() == pytest.approx(0.05, rel=0.25)


def test_no_snr_sensor_gives_nan():
    env = _env(snr=False)
    ts = env.reset()
    for _ in range(5):
        ts = env.step([0.0, 0.0, 0.0])
        assert math.isnan(ts.observation[C.OBS_SNR]) and not ts.observation[C.OBS_SNR_FRESH]
        assert ts.reward == 0.0


def test_snr_is_sampled_at_the_antenna():
    src = np.array([10.0, 8.0, 1.0])
    env = _env(snr_rate_hz=20.0)
    env.reset()
    ts = env.step([0.3, 0.0, 0.0])
    ant = env.physics.antenna_position()
    # ConstantSnr: 20 dB at 1 m, free-space decay (the sample was taken at the end of the step).
    expected = 20.0 - 20.0 * math.log10(np.linalg.norm(ant - src))
    assert ts.observation[C.OBS_SNR] == pytest.approx(expected, abs=1e-6)
    assert ts.reward == pytest.approx(expected, abs=1e-6)
    assert ts.observation[C.OBS_ANTENNA_HEIGHT] == pytest.approx(ant[2])


@pytest.mark.parametrize("base", ["legged", "planar"])
def test_controller_ticks_inside_the_substep_as_a_plain_loop(base):
    """The env ticks the base controller inside its 50 ms substeps; a plain loop that applies the
    command every controller period and steps MuJoCo one step at a time gives the same state, bit for bit."""
    robot = RobotConfig(base=base)
    env = _env(robot, snr=False)
    assert env.task.mj_steps_per_substep * env.task.physics_steps_per_control_step > 1
    physics = build_physics(GarageArena(ROOM, robot.default_timestep_s), robot, (4.0, 4.0, 0.0))
    ctl = make_controller(robot)
    ctl.reset(physics)
    m, d = physics.model.ptr, physics.data.ptr
    per_tick = int(round(robot.control_period_s / m.opt.timestep))
    per_step = int(round(env.control_timestep_s / m.opt.timestep))
    env.reset()
    k = 0
    for i in range(30):
        cmd = np.array([0.5, 0.2 * math.sin(i / 3), 0.4])
        env.step(cmd)
        for _ in range(per_step):
            if k % per_tick == 0:
                ctl.apply(physics, cmd)
            mujoco.mj_step(m, d)
            k += 1
    np.testing.assert_array_equal(env.physics.data.qpos, d.qpos)
    np.testing.assert_array_equal(env.physics.data.qvel, d.qvel)


def _run(env, n=20):
    ts = env.reset()
    out = [ts.observation]
    for k in range(n):
        ts = env.step([0.5, 0.2 * math.sin(k / 3), 0.4])
        out.append(ts.observation)
    return out


def test_same_seed_same_trajectory_other_seed_differs():
    noisy = dict(pose_sensor=PoseSensorConfig(position_noise_std_m=0.05, yaw_drift_std_rad_per_sqrt_s=0.01),
                 lidar=LidarConfig(horizontal_resolution_deg=4.0, noise_std_m=0.02, dropout_probability=0.1))
    a = _run(_env(RobotConfig(), seed=5, **noisy))
    b = _run(_env(RobotConfig(), seed=5, **noisy))
    c = _run(_env(RobotConfig(), seed=6, **noisy))
    for oa, ob in zip(a, b, strict=True):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k], err_msg=k)
    assert not np.array_equal(a[-1][C.OBS_POSE], c[-1][C.OBS_POSE])
    assert not np.array_equal(a[-1][C.OBS_LIDAR_RANGES], c[-1][C.OBS_LIDAR_RANGES])
    # The physics itself has no noise: the true trajectory does not depend on the seed.
    np.testing.assert_array_equal(a[-1][C.OBS_POSE_TRUE], c[-1][C.OBS_POSE_TRUE])


def test_time_limit_truncates_then_restarts():
    env = _env(time_limit_s=0.5)
    env.reset()
    steps = [env.step([0.1, 0.0, 0.0]) for _ in range(10)]
    assert all(s.mid() for s in steps[:-1]) and steps[-1].last()
    assert steps[-1].discount == 1.0 and env.status == STATUS_TIME_LIMIT
    assert env.events[-1][1] == STATUS_TIME_LIMIT and env.events[-1][0] == pytest.approx(0.5)
    ts = env.step([0.1, 0.0, 0.0])
    assert ts.first() and env.status == STATUS_RUNNING and env.time_s == 0.0


def test_fall_terminates():
    env = _env(RobotConfig(base="legged"))
    env.reset()
    roll = 1.4  # beyond fall_max_tilt_rad
    env.physics.place_base(env.physics.base_position(), [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    env.physics.forward()
    ts = env.step([0.0, 0.0, 0.0])
    assert ts.last() and ts.discount == 0.0
    assert env.status == STATUS_FALLEN and env.events[-1][1] == STATUS_FALLEN
    assert env.task.should_terminate_episode(env.physics)


def test_collision_with_wall_is_counted_and_blocks_motion():
    # Facing the east wall (inner face at x = 12 - 0.3) from 3 m away, driving at 1 m/s for 5 s.
    env = _env(start=(8.0, 3.0, 0.0))
    env.reset()
    xs = []
    for _ in range(100):
        ts = env.step([1.0, 0.0, 0.0])
        xs.append(ts.observation[C.OBS_POSE_TRUE][0])
    kinds = [e for e in env.events if e[1] == "collision"]
    assert env.stats["collisions"] >= 1 and kinds
    assert kinds[0][2]["obstacle"] == "outer_east_0"
    # The bumper box (half length 0.53 m) stops at the face: the torso centre never passes 11.7 - 0.53.
    face = 12.0 - 0.3
    assert max(xs) < face - 0.53 + 0.03
    assert max(xs) > face - 0.53 - 0.05
    assert env.stats["distance_travelled_m"] == pytest.approx(max(xs) - 8.0, abs=0.05)


def test_no_collisions_in_free_motion():
    env = _env(start=(3.0, 3.0, 0.0))
    env.reset()
    for _ in range(20):
        env.step([0.5, 0.0, 0.0])
    assert env.stats["collisions"] == 0


def test_bad_configs_and_start_pose():
    with pytest.raises(ValidationError, match="control_rate_hz"):
        EnvConfig(control_rate_hz=30.0, physics_timestep_s=0.002)
    with pytest.raises(ValueError, match="control_rate_hz=30.0 is not a whole number of physics steps of 0.005"):
        make_env(ROOM, PLANAR, EnvConfig(control_rate_hz=30.0), start_pose=(4.0, 4.0, 0.0))  # planar default step
    with pytest.raises(ValidationError, match="command_min"):
        EnvConfig(command_min=(0.1, -0.1, -0.1), command_max=(0.5, 0.1, 0.1))
    with pytest.raises(StartPoseError, match="start_pose"):
        _env(start=(8.0, 7.5, 0.0))  # inside the pillar
    with pytest.raises(ValueError, match="seed"):
        _env(seed=-1)
    with pytest.raises(ValueError, match="transmitter_m"):
        make_env(ROOM, PLANAR, EnvConfig(), start_pose=(4.0, 4.0, 0.0), transmitter_m=[1.0, np.nan, 0.0])


def test_nan_state_ends_with_physics_error():
    """MuJoCo silently resets a NaN state; the env must not: it ends the episode and says why."""
    env = _env()
    env.reset()
    env.physics.data.qvel[0] = np.nan
    ts = env.step([0.0, 0.0, 0.0])
    assert ts.last() and ts.discount == 0.0
    assert env.status == "physics_error" and env.events[-1][1] == "physics_error"
