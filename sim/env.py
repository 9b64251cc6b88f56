"""The source-seeking environment: a ``dm_env.Environment`` over the garage world.

In dm_control's style a walker (``sim.robot``) performs a task (``SourceSeekingTask``) in an arena
(``sim.garage``). One ``step(action)`` advances the physics by ``1 / EnvConfig.control_rate_hz``:
the base controller runs every ``controller.control_period_s``, the lidar at ``lidar.rate_hz``, the
SNR sensor at ``snr_rate_hz``; every event time is rounded to the physics step.

Action: body-frame velocity command ``[vx m/s, vy m/s, yaw_rate rad/s]`` (heading frame). Non-finite
actions raise ``ValueError``; actions beyond ``action_spec()`` are clipped and counted in ``stats``.
Observation: a dict keyed by ``sim.constants.OBS_*`` (see ``observation_spec()``).
Reward: the SNR sample [dB] taken during the step when one was (finite), else 0.
Falls end the episode (status ``fallen``) unless ``EnvConfig.recovery.enabled``: then the robot
gets up (``sim.recovery``), commands being ignored meanwhile, and ``fall`` / ``recovered`` events
and ``stats["falls"]`` / ``stats["recoveries"]`` record it.
Randomness: one seed; every episode draws its sensor generators from ``SeedSequence(seed)``.
"""

from __future__ import annotations

import math
from typing import Any

import dm_env
import mujoco
import numpy as np
from dm_env import specs
from pydantic import BaseModel, ConfigDict, Field, model_validator

from sim import constants as C
from sim.garage import World, build_world
from sim.layout import Layout
from sim.recovery import DONE, FAILED, RecoveryConfig, SelfRighting
from sim.sensors import Lidar, LidarConfig, PoseSensor, PoseSensorConfig, SnrSensor

STATUS_NOT_STARTED = "not_started"
STATUS_RUNNING = "running"
STATUS_FALLEN = "fallen"
STATUS_TIME_LIMIT = "time_limit"
STATUS_PHYSICS_ERROR = "physics_error"  # MuJoCo found a NaN/huge state (bad qpos/qvel/qacc) and reset it
_BAD_STATE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)


def _bad_state_count(data) -> int:
    return sum(int(data.warning[w].number) for w in _BAD_STATE_WARNINGS)


class EnvConfig(BaseModel):
    """Rates, limits and sensors of the environment loop."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    control_rate_hz: float = Field(20.0, gt=0, description="env.step rate: the seeker's control rate [Hz]")
    physics_timestep_s: float | None = Field(
        None, gt=0, le=0.01,
        description="MuJoCo time step [s]; None: the base's default (legged 0.002 s, planar robot.planar.timestep_s)",
    )
    time_limit_s: float = Field(600.0, gt=0, description="episode length; the episode ends with status time_limit [s]")
    lidar: LidarConfig = Field(default_factory=LidarConfig, description="lidar model")
    pose_sensor: PoseSensorConfig = Field(default_factory=PoseSensorConfig, description="pose sensor noise/drift")
    snr_rate_hz: float = Field(10.0, gt=0, description="SNR sampling rate at the antenna [Hz]")
    command_min: tuple[float, float, float] | None = Field(
        None, description="lower action bound (vx [m/s], vy [m/s], yaw_rate [rad/s]); None: the robot's limits"
    )
    command_max: tuple[float, float, float] | None = Field(
        None, description="upper action bound (vx [m/s], vy [m/s], yaw_rate [rad/s]); None: the robot's limits"
    )
    terminate_on_fall: bool = Field(True, description="end the episode (status fallen) when the robot falls")
    recovery: RecoveryConfig = Field(
        default_factory=RecoveryConfig,
        description="get up after a fall (legged base): the episode goes on, the fall and the recovery are events",
    )

    @model_validator(mode="after")
    def _check(self) -> EnvConfig:
        if (self.command_min is None) != (self.command_max is None):
            raise ValueError("command_min and command_max must be given together (or both None)")
        pairs = [] if self.command_min is None else zip(self.command_min, self.command_max, strict=True)
        for i, (lo, hi) in enumerate(pairs):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= 0.0 <= hi and lo < hi):
                raise ValueError(
                    f"command_min[{i}]={lo} / command_max[{i}]={hi}: need finite lo <= 0 <= hi, lo < hi"
                )
        if self.physics_timestep_s is not None:
            check_whole_steps(self.control_rate_hz, self.physics_timestep_s)
        return self


def check_whole_steps(control_rate_hz: float, timestep_s: float) -> None:
    """Raise ValueError unless one control period at ``control_rate_hz`` is a whole number of physics steps."""
    steps = 1.0 / (control_rate_hz * timestep_s)
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ValueError(
            f"control_rate_hz={control_rate_hz} is not a whole number of physics steps of {timestep_s} s"
        )


class SourceSeekingTask:
    """Holds the transmitter (for metrics), counts robot-arena collisions, detects falls and the
    time limit. Collisions are contact onsets between a robot geom and an obstacle geom (walls,
    pillars, cars, ceiling; not the floor or ramps), checked after each batch of physics steps."""

    def __init__(self, world: World, config: EnvConfig, transmitter_m: np.ndarray | None = None):
        if transmitter_m is not None:
            tx = np.asarray(transmitter_m, dtype=float)
            if tx.shape != (3,) or not np.all(np.isfinite(tx)):
                raise ValueError(f"transmitter_m must be 3 finite numbers [m], got {transmitter_m!r}")
            self.transmitter_m: np.ndarray | None = tx
        else:
            self.transmitter_m = None
        self._world = world
        self._config = config
        model = world.physics.model.ptr
        self._geom_names = [model.geom(i).name for i in range(model.ngeom)]
        self._touching: set[int] = set()
        self.collisions = 0

    def initialize_episode(self) -> None:
        self._touching = set()
        self.collisions = 0

    def check_collisions(self, data: mujoco.MjData, time_s: float) -> list[tuple[float, str, dict]]:
        """New robot-obstacle contacts since the last check, as events."""
        ncon = data.ncon
        now: dict[int, int] = {}
        if ncon:
            g = data.contact.geom[:ncon]  # [ncon, 2]
            robot, obst = self._world.robot_geom_mask, self._world.obstacle_geom_mask
            a = robot[g[:, 0]] & obst[g[:, 1]]
            b = robot[g[:, 1]] & obst[g[:, 0]]
            for k in np.flatnonzero(a):
                now.setdefault(int(g[k, 1]), int(g[k, 0]))
            for k in np.flatnonzero(b):
                now.setdefault(int(g[k, 0]), int(g[k, 1]))
        events = []
        for obst_id, robot_id in now.items():
            if obst_id not in self._touching:
                self.collisions += 1
                events.append((time_s, "collision", {
                    "obstacle": self._geom_names[obst_id].removeprefix(C.ARENA_PREFIX),
                    "robot_geom": self._geom_names[robot_id] or f"geom{robot_id}",
                }))
        self._touching = set(now)
        return events

    def has_fallen(self, physics) -> bool:
        """A fall that ends the episode unless the robot gets up (``terminate_on_fall``)."""
        return self._config.terminate_on_fall and physics.fallen(self._world.robot_config)

    def out_of_time(self, time_s: float) -> bool:
        """The episode's time limit is reached at ``time_s`` [s]."""
        return time_s >= self._config.time_limit_s - 1e-9

    def distance_to_transmitter_m(self, position_m: np.ndarray) -> float:
        """Euclidean distance [m] from ``position_m`` [3] to the transmitter; NaN when none is set."""
        if self.transmitter_m is None:
            return float("nan")
        return float(np.linalg.norm(np.asarray(position_m, dtype=float) - self.transmitter_m))


def _command_bounds(config: EnvConfig, robot_config) -> tuple[np.ndarray, np.ndarray]:
    """Action bounds # [3], [3]: the env config's, else the robot's velocity limits."""
    if config.command_min is not None:
        return np.asarray(config.command_min, dtype=float), np.asarray(config.command_max, dtype=float)
    lim = robot_config.limits
    return (np.array([-lim.backward_m_s, -lim.lateral_m_s, -lim.yaw_rad_s]),
            np.array([lim.forward_m_s, lim.lateral_m_s, lim.yaw_rad_s]))


def _seed_sequence(seed) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative int or a numpy SeedSequence, got {seed!r}")
    return np.random.SeedSequence(int(seed))


class GarageEnv(dm_env.Environment):
    """Source seeking in the garage (see the module docstring for the contract)."""

    def __init__(
        self,
        world: World,
        config: EnvConfig | None = None,
        seed: int | np.random.SeedSequence = 0,
        snr_sensor: SnrSensor | None = None,
        transmitter_m: np.ndarray | None = None,
    ):
        self.config = config or EnvConfig()
        if snr_sensor is not None and not callable(getattr(snr_sensor, "sample", None)):
            raise TypeError(f"snr_sensor must have sample(position_m, time_s) -> float, got {type(snr_sensor).__name__}")
        self._world = world
        self._physics = world.physics
        self._controller = world.controller
        self._seed_seq = _seed_sequence(seed)
        self._snr = snr_sensor
        self.task = SourceSeekingTask(world, self.config, transmitter_m)
        m = self._physics.model.ptr
        dt = float(m.opt.timestep)
        if self.config.physics_timestep_s is not None and abs(dt - self.config.physics_timestep_s) > 1e-12:
            raise ValueError(
                f"physics_timestep_s={self.config.physics_timestep_s} differs from the model's timestep {dt}"
            )
        check_whole_steps(self.config.control_rate_hz, dt)
        self._dt = dt
        self._steps_per_control = int(round(1.0 / (self.config.control_rate_hz * dt)))
        period = float(getattr(self._controller, "control_period_s", dt))
        if not period > 0:
            raise ValueError(f"controller.control_period_s must be positive, got {period!r}")
        self._ctrl_period_s = period
        self._lidar_period_s = 1.0 / self.config.lidar.rate_hz
        self._snr_period_s = 1.0 / self.config.snr_rate_hz
        self._lidar = Lidar(self.config.lidar, m, np.random.default_rng(0))  # rng replaced per episode
        rc = world.robot_config
        self._righting = (SelfRighting(self.config.recovery, rc.gait.standing_height_m, period)
                          if self.config.recovery.enabled and self._physics.base_mode == "legged" else None)
        self._recovering = False
        self._pose_sensor = PoseSensor(self.config.pose_sensor, np.random.default_rng(0))
        self._lo, self._hi = _command_bounds(self.config, world.robot_config)
        self._command = np.zeros(3)
        self.events: list[tuple[float, str, dict]] = []
        self.status = STATUS_NOT_STARTED
        self.stats: dict[str, Any] = {}
        self._episode = 0
        self._need_reset = True
        self._bad_state = 0

    # ---- properties ---------------------------------------------------------------------------
    @property
    def physics(self):
        return self._physics

    @property
    def world(self) -> World:
        return self._world

    @property
    def layout(self) -> Layout:
        return self._world.layout

    @property
    def time_s(self) -> float:
        return float(self._physics.data.time)

    @property
    def control_timestep_s(self) -> float:
        return self._steps_per_control * self._dt

    @property
    def lidar(self) -> Lidar:
        return self._lidar

    # ---- specs -----------------------------------------------------------------------------------
    def action_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((3,), np.float64, self._lo.copy(), self._hi.copy(), name="velocity_command")

    def observation_spec(self) -> dict[str, specs.Array]:
        n = self._lidar.n_rays
        f, b = np.float64, np.bool_
        return {
            C.OBS_TIME: specs.Array((), f, C.OBS_TIME),
            C.OBS_POSE: specs.Array((3,), f, C.OBS_POSE),
            C.OBS_POSE_TRUE: specs.Array((3,), f, C.OBS_POSE_TRUE),
            C.OBS_BASE_VELOCITY: specs.Array((3,), f, C.OBS_BASE_VELOCITY),
            C.OBS_GYRO: specs.Array((3,), f, C.OBS_GYRO),
            C.OBS_ACCEL: specs.Array((3,), f, C.OBS_ACCEL),
            C.OBS_QUAT: specs.Array((4,), f, C.OBS_QUAT),
            C.OBS_FOOT_CONTACT: specs.Array((4,), b, C.OBS_FOOT_CONTACT),
            C.OBS_LIDAR_RANGES: specs.Array((n,), f, C.OBS_LIDAR_RANGES),
            C.OBS_LIDAR_HIT: specs.Array((n,), b, C.OBS_LIDAR_HIT),
            C.OBS_LIDAR_DIRECTIONS: specs.Array((n, 3), f, C.OBS_LIDAR_DIRECTIONS),
            C.OBS_LIDAR_FRESH: specs.Array((), b, C.OBS_LIDAR_FRESH),
            C.OBS_SNR: specs.Array((), f, C.OBS_SNR),
            C.OBS_SNR_FRESH: specs.Array((), b, C.OBS_SNR_FRESH),
            C.OBS_ANTENNA_HEIGHT: specs.Array((), f, C.OBS_ANTENNA_HEIGHT),
            C.OBS_RECOVERING: specs.Array((), b, C.OBS_RECOVERING),
        }

    # ---- episode ---------------------------------------------------------------------------------
    def reset(self) -> dm_env.TimeStep:
        """Put the robot at the start pose (home posture), reseed the sensors, take first readings."""
        ep = self._seed_seq.spawn(1)[0]
        lidar_ss, pose_ss, snr_ss = ep.spawn(3)
        self._lidar._rng = np.random.default_rng(lidar_ss)
        self._pose_sensor = PoseSensor(self.config.pose_sensor, np.random.default_rng(pose_ss))
        if self._snr is not None and callable(getattr(self._snr, "reset", None)):
            self._snr.reset(np.random.default_rng(snr_ss))
        x, y, yaw = self._world.start_pose
        self._physics.reset_home(x, y, yaw)
        self._controller.reset(self._physics)
        self.task.initialize_episode()
        self._episode += 1
        self._k = 0
        self._ctrl_i = self._lidar_i = self._snr_i = 0
        self._next_ctrl = self._next_lidar = self._next_snr = 0
        self._command = np.zeros(3)
        self._bad_state = _bad_state_count(self._physics.data)
        self.events = [(0.0, "reset", {"episode": self._episode, "start_pose": tuple(self._world.start_pose)})]
        self.status = STATUS_RUNNING
        self.stats = {
            "steps": 0, "clipped_actions": 0, "collisions": 0, "lidar_scans": 0, "snr_samples": 0,
            "distance_travelled_m": 0.0, "min_distance_to_transmitter_m": float("nan"),
            "falls": 0, "recoveries": 0, "recovery_time_s": 0.0,
        }
        self._recovering = False
        self._last_xy = self._physics.base_position()[:2]
        self._scan = None
        self._snr_value = float("nan")
        self._lidar_fresh = self._snr_fresh = False
        self._run_sensors()  # readings at t = 0
        self._need_reset = False
        self._update_transmitter_stats()
        return dm_env.restart(self._observation())

    def step(self, action) -> dm_env.TimeStep:
        """Advance one control period with ``action`` = [vx, vy, yaw_rate]; restarts after a last step."""
        if self._need_reset:
            return self.reset()
        a = np.asarray(action, dtype=float)
        if a.shape != (3,):
            raise ValueError(f"action must have shape (3,) [vx, vy, yaw_rate], got shape {a.shape}: {action!r}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        clipped = np.clip(a, self._lo, self._hi)
        if np.any(clipped != a):
            self.stats["clipped_actions"] += 1
        self._command = clipped
        self._lidar_fresh = self._snr_fresh = False
        self._snr_value = float("nan")
        m, d = self._physics.model.ptr, self._physics.data.ptr
        end = self._k + self._steps_per_control
        while self._k < end:
            if self._k >= self._next_ctrl:
                if self._recovering:
                    self._recovery_tick()
                else:
                    self._controller.apply(self._physics, self._command)
                self._ctrl_i += 1
                self._next_ctrl = self._event_step(self._ctrl_i, self._ctrl_period_s)
            nxt = min(end, self._next_ctrl, self._next_lidar, self._next_snr)
            mujoco.mj_step(m, d, nxt - self._k)
            self._k = nxt
            self.events.extend(self.task.check_collisions(d, self.time_s))
            self._run_sensors()
        self.stats["steps"] += 1
        self.stats["collisions"] = self.task.collisions
        xy = self._physics.base_position()[:2]
        self.stats["distance_travelled_m"] += float(np.linalg.norm(xy - self._last_xy))
        self._last_xy = xy
        self._update_transmitter_stats()
        mujoco.mj_forward(m, d)  # observation quantities consistent with qpos at time_s
        obs = self._observation()
        bad = _bad_state_count(d) > self._bad_state
        status = STATUS_PHYSICS_ERROR if bad else self._fall_status()
        if status is None and self.task.out_of_time(self.time_s):
            status = STATUS_TIME_LIMIT
        if status is None:
            return dm_env.transition(self._reward(), obs)
        self.status = status
        self.events.append((self.time_s, status, {"pose_true": tuple(float(v) for v in self._physics.base_pose())}))
        self._need_reset = True
        if status == STATUS_TIME_LIMIT:
            return dm_env.truncation(self._reward(), obs)
        return dm_env.termination(self._reward(), obs)

    # ---- internals -------------------------------------------------------------------------------
    def _fall_status(self) -> str | None:
        """STATUS_FALLEN when a fall ends the episode; starts a recovery when one may get the robot up."""
        if self._recovering:
            return STATUS_FALLEN if self._righting.status == FAILED else None
        if not self.task.has_fallen(self._physics):
            return None
        self.stats["falls"] += 1
        pose = tuple(float(v) for v in self._physics.base_pose())
        if self._righting is None or self.stats["recoveries"] >= self.config.recovery.max_recoveries:
            return STATUS_FALLEN
        self.events.append((self.time_s, "fall", {"pose_true": pose, "tilt_rad": self._physics.torso_tilt_rad()}))
        self._righting.start(self._physics)
        self._recovering = True
        self._recovery_t0 = self.time_s
        return None

    def _recovery_tick(self) -> None:
        """One controller tick of the self-righting routine; hands back to the base controller when up."""
        r = self._righting
        status = r.step(self._physics)
        if status == DONE:
            self._recovering = False
            self.stats["recoveries"] += 1
            took = self.time_s - self._recovery_t0
            self.stats["recovery_time_s"] += took
            self.events.append((self.time_s, "recovered", {"after_s": took, "maneuvers": r.maneuvers}))
            self._controller.reset(self._physics)
            self._controller.apply(self._physics, self._command)

    def _event_step(self, i: int, period_s: float) -> int:
        """Physics step index of the i-th tick of a periodic event (rounded to the step)."""
        return int(math.floor(i * period_s / self._dt + 0.5))

    def _run_sensors(self) -> None:
        """Take the lidar scan and the SNR sample that are due at the current physics step."""
        due_lidar, due_snr = self._k >= self._next_lidar, self._k >= self._next_snr
        if not (due_lidar or due_snr):
            return
        m, d = self._physics.model.ptr, self._physics.data.ptr
        mujoco.mj_kinematics(m, d)  # site and geom poses at the current qpos
        if due_lidar:
            self._scan = self._lidar.scan(d)
            self._lidar_fresh = True
            self.stats["lidar_scans"] += 1
            self._lidar_i += 1
            self._next_lidar = self._event_step(self._lidar_i, self._lidar_period_s)
        if due_snr:
            if self._snr is not None:
                value = float(self._snr.sample(self._physics.antenna_position(), self.time_s))
                self._snr_value = value
                self._snr_fresh = True
                self.stats["snr_samples"] += 1
            self._snr_i += 1
            self._next_snr = self._event_step(self._snr_i, self._snr_period_s)

    def _update_transmitter_stats(self) -> None:
        if self.task.transmitter_m is None:
            return
        dist = self.task.distance_to_transmitter_m(self._physics.antenna_position())
        old = self.stats["min_distance_to_transmitter_m"]
        self.stats["min_distance_to_transmitter_m"] = dist if math.isnan(old) else min(old, dist)

    def _reward(self) -> float:
        return self._snr_value if self._snr_fresh and math.isfinite(self._snr_value) else 0.0

    def _observation(self) -> dict[str, np.ndarray]:
        p = self._physics
        t = self.time_s
        true_pose = p.base_pose()
        ranges, hit = self._scan
        return {
            C.OBS_TIME: np.asarray(t, dtype=np.float64),
            C.OBS_POSE: self._pose_sensor.measure(true_pose, t),
            C.OBS_POSE_TRUE: true_pose,
            C.OBS_BASE_VELOCITY: p.base_velocity(),
            C.OBS_GYRO: p.imu_gyro(),
            C.OBS_ACCEL: p.imu_accel(),
            C.OBS_QUAT: p.imu_quat(),
            C.OBS_FOOT_CONTACT: np.asarray(p.foot_contacts(), dtype=bool),
            C.OBS_LIDAR_RANGES: ranges.copy(),
            C.OBS_LIDAR_HIT: hit.copy(),
            C.OBS_LIDAR_DIRECTIONS: self._lidar.directions.copy(),
            C.OBS_LIDAR_FRESH: np.asarray(self._lidar_fresh),
            C.OBS_SNR: np.asarray(self._snr_value, dtype=np.float64),
            C.OBS_SNR_FRESH: np.asarray(self._snr_fresh),
            C.OBS_ANTENNA_HEIGHT: np.asarray(p.antenna_position()[2], dtype=np.float64),
            C.OBS_RECOVERING: np.asarray(self._recovering),
        }


def make_env(
    layout: Layout,
    robot_config: Any = None,
    env_config: EnvConfig | None = None,
    start_pose=(2.0, 2.0, 0.0),
    seed: int | np.random.SeedSequence = 0,
    snr_sensor: SnrSensor | None = None,
    transmitter_m: np.ndarray | None = None,
) -> GarageEnv:
    """Build the world (garage + robot at ``start_pose``) and its environment.

    ``robot_config`` defaults to ``sim.robot.RobotConfig()``; raises ``StartPoseError`` for a
    blocked or outside start pose, ``ValueError`` for inconsistent rates.
    """
    env_config = env_config or EnvConfig()
    world = build_world(layout, robot_config, start_pose, timestep_s=env_config.physics_timestep_s)
    return GarageEnv(world, env_config, seed=seed, snr_sensor=snr_sensor, transmitter_m=transmitter_m)


def benchmark_env(
    base: str = "legged", sim_seconds: float = 10.0, seed: int = 0, size_m: tuple[float, float] = (40.0, 30.0),
    lidar: LidarConfig | None = None,
) -> dict[str, Any]:
    """Speed of the full loop (physics, controller, lidar, pose sensor, collisions) in a random
    garage with piecewise-constant random commands: a JSON-able dict of wall times and real-time factor."""
    import time

    from sim.random_garage import random_garage
    from sim.robot import RobotConfig

    g = random_garage(seed, size_m)
    cfg = EnvConfig(lidar=lidar or LidarConfig())
    t0 = time.perf_counter()
    env = make_env(g.layout, RobotConfig(base=base), cfg, g.start_pose, seed=seed)
    env.reset()
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    spec = env.action_spec()
    n = int(round(sim_seconds * cfg.control_rate_hz))
    t0 = time.perf_counter()
    a = np.zeros(3)
    for k in range(n):
        if k % int(cfg.control_rate_hz * 3) == 0:
            a = rng.uniform(spec.minimum, spec.maximum) * 0.6
        ts = env.step(a)
        if ts.last():
            break
    loop_s = time.perf_counter() - t0
    # Lidar alone: cost of one scan in this garage.
    m, d = env.physics.model.ptr, env.physics.data.ptr
    t1 = time.perf_counter()
    for _ in range(20):
        env.lidar.scan(d)
    scan_s = (time.perf_counter() - t1) / 20
    return {
        "base": base, "ngeom": int(m.ngeom), "n_rays": env.lidar.n_rays, "build_s": build_s,
        "sim_s": env.time_s, "wall_s": loop_s, "real_time_factor": env.time_s / loop_s if loop_s > 0 else float("inf"),
        "lidar_scan_ms": 1e3 * scan_s, "status": env.status, "collisions": env.stats["collisions"],
    }
