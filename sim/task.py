"""Source seeking as a dm_control composer task: a walker (``sim.walker``) in a garage (``sim.arena``).

``SourceSeekingTask`` owns the episode: it puts the walker at the start pose and reseeds the
sensors from the environment's random state (``initialize_episode``), checks and clips the
velocity command (``before_step``), runs the base controller at its own rate (every
``walker.control_period_s``, inside the physics step: ``SpotPhysics.run_every``), counts collisions
and detects falls and
the time limit (``after_step``), and reports reward, discount and termination. The sensors are
observables (``sim.observables``) updated by composer at their own rates.

Action: body-frame velocity command ``[vx m/s, vy m/s, yaw_rate rad/s]`` (heading frame). Non-finite
actions raise ``ValueError`` (state unchanged); actions beyond the bounds are clipped and counted.
Reward: the SNR sample [dB] taken during the step when one was (finite), else 0.
Falls end the episode (status ``fallen``, discount 0) unless ``EnvConfig.recovery.enabled``: then
the robot gets up (``sim.walker.recovery``), commands being ignored meanwhile, and ``fall`` /
``recovered`` events and ``stats["falls"]`` / ``stats["recoveries"]`` record it. The time limit
ends it with status ``time_limit`` (discount 1: a truncation).
Composer's substep (``physics_timestep``) is ``mj_steps_per_substep`` MuJoCo steps: the longest run
that divides the control period and the sensor periods (at the default rates the whole control
step: legged 25 x 2 ms, planar 10 x 5 ms), so composer's per-substep work runs only where an
observable can be due; the base controller (50 Hz) does not divide the 20 Hz control step and
ticks inside the substep, as a robot's low-level loop does.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np
from dm_control import composer
from dm_env import specs
from pydantic import BaseModel, ConfigDict, Field, model_validator

from sim import constants as C
from sim.arena.garage import GarageArena, obstacle_geom_mask
from sim.observables import SensorSuite
from sim.sensors import LidarConfig, PoseSensorConfig
from sim.walker.config import check_velocity_command
from sim.walker.recovery import DONE, FAILED, RecoveryConfig, SelfRighting
from sim.walker.spot import SpotWalker

if TYPE_CHECKING:
    from sim.radio.sensor import SnrSensor
    from sim.sensors import ConstantSnr
    from sim.walker.physics import SpotPhysics


class EpisodeStatus(StrEnum):
    """Where an episode stands (``SourceSeekingTask.status``)."""

    NOT_STARTED = "not_started"
    RUNNING = "running"
    FALLEN = "fallen"
    TIME_LIMIT = "time_limit"
    PHYSICS_ERROR = "physics_error"  # composer's invalid-state check: MuJoCo found a NaN/huge qpos/qvel/qacc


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
    """Raise ValueError unless one control period at ``control_rate_hz`` is a whole number of physics
    steps of ``timestep_s`` [s] (composer's condition, checked here when a configuration is read)."""
    steps = 1.0 / (control_rate_hz * timestep_s)
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ValueError(
            f"control_rate_hz={control_rate_hz} is not a whole number of physics steps of {timestep_s} s"
        )


def _command_bounds(config: EnvConfig, walker: SpotWalker) -> tuple[np.ndarray, np.ndarray]:
    """Action bounds # [3], [3]: the env config's, else the walker's velocity limits."""
    if config.command_min is not None:
        return np.asarray(config.command_min, dtype=float), np.asarray(config.command_max, dtype=float)
    lim = walker.config.limits
    return (np.array([-lim.backward_m_s, -lim.lateral_m_s, -lim.yaw_rad_s]),
            np.array([lim.forward_m_s, lim.lateral_m_s, lim.yaw_rad_s]))


def _whole_steps(period_s: float, timestep_s: float) -> int:
    """A periodic event's interval in MuJoCo steps (rounded, at least one)."""
    return max(1, int(math.floor(period_s / timestep_s + 0.5)))


class SourceSeekingTask(composer.Task):
    """The source-seeking episode (see the module docstring); ``status``, ``stats`` and ``events``
    describe the current one."""

    def __init__(
        self,
        arena: GarageArena,
        walker: SpotWalker,
        config: EnvConfig,
        start_pose: tuple[float, float, float],
        snr_sensor: SnrSensor | ConstantSnr | None = None,
        transmitter_m: np.ndarray | None = None,
    ):
        self.transmitter_m: np.ndarray | None = None
        if transmitter_m is not None:
            tx = np.asarray(transmitter_m, dtype=float)
            if tx.shape != (3,) or not np.all(np.isfinite(tx)):
                raise ValueError(f"transmitter_m must be 3 finite numbers [m], got {transmitter_m!r}")
            self.transmitter_m = tx
        self.config = config
        self._arena, self._walker = arena, walker
        self.start_pose = start_pose
        walker.attach_to(arena)
        dt = float(arena.mjcf_model.option.timestep)  # MuJoCo's step
        check_whole_steps(config.control_rate_hz, dt)
        control = _whole_steps(1.0 / config.control_rate_hz, dt)
        ctrl = _whole_steps(walker.control_period_s, dt)
        lidar = _whole_steps(1.0 / config.lidar.rate_hz, dt)
        snr = _whole_steps(1.0 / config.snr_rate_hz, dt)
        # Composer calls its hooks and observables once per substep; the sensors are sampled
        # only at the ends of their periods, so a substep is the longest run of MuJoCo steps that
        # divides the control and sensor periods. The base controller ticks within it.
        self.mj_steps_per_substep = math.gcd(control, lidar, snr)
        self._substep_s = self.mj_steps_per_substep * dt
        self._control_s = control * dt
        self._ctrl_steps = ctrl
        self.sensors = SensorSuite(
            config.lidar, config.pose_sensor, snr_sensor,
            lidar_steps=lidar // self.mj_steps_per_substep, snr_steps=snr // self.mj_steps_per_substep,
            recovering=lambda: self._recovering,
        )
        self._lo, self._hi = _command_bounds(config, walker)
        rc = walker.config
        self._righting = (SelfRighting(config.recovery, rc.gait.standing_height_m, walker.control_period_s)
                          if config.recovery.enabled and rc.base == "legged" else None)
        self._recovering = False
        self._command = np.zeros(3)
        self.status = EpisodeStatus.NOT_STARTED
        self.events: list[tuple[float, str, dict]] = []
        self._stats: dict[str, Any] = {}
        self._episode = 0

    # ---- composer.Task -----------------------------------------------------------------------
    @property
    def root_entity(self) -> GarageArena:
        return self._arena

    @property
    def physics_timestep(self) -> float:
        """Composer's substep [s]: ``mj_steps_per_substep`` MuJoCo steps (``SpotPhysics.step`` batches them)."""
        return self._substep_s

    @property
    def control_timestep(self) -> float:
        """The agent's control period [s], a whole number of substeps."""
        return self._control_s

    @property
    def walker(self) -> SpotWalker:
        return self._walker

    @property
    def stats(self) -> dict[str, Any]:
        """Counters of the current episode (steps, clipped actions, collisions, scans, samples, falls, ...)."""
        self._stats["lidar_scans"], self._stats["snr_samples"] = self.sensors.lidar_scans, self.sensors.snr_samples
        return self._stats

    @property
    def task_observables(self):
        return self.sensors.observables

    def action_spec(self, physics):
        return specs.BoundedArray((3,), np.float64, self._lo.copy(), self._hi.copy(), name="velocity_command")

    def after_compile(self, physics: SpotPhysics, random_state) -> None:
        model = physics.model.ptr
        self.sensors.bind(model)
        self._geom_names = [model.geom(i).name for i in range(model.ngeom)]
        root = physics.root_body_id
        robot = model.body_rootid[model.geom_bodyid] == model.body_rootid[root]  # [ngeom]
        self._geom_role = np.where(robot, 1, 2 * obstacle_geom_mask(model, self._arena.layout)).astype(np.int8)  # [ngeom]

    def initialize_episode(self, physics: SpotPhysics, random_state) -> None:
        """Stand the walker at the start pose and reseed the sensors from ``random_state``."""
        physics.reset_home(*self.start_pose)
        self._walker.reset_controller(physics)
        self.sensors.reset(random_state)
        self._episode += 1
        self._command = np.zeros(3)
        self._touching: set[int] = set()
        self._recovering = False
        self.events = [(0.0, "reset", {"episode": self._episode, "start_pose": tuple(self.start_pose)})]
        self.status = EpisodeStatus.RUNNING
        self._stats = {
            "steps": 0, "clipped_actions": 0, "collisions": 0, "lidar_scans": 0, "snr_samples": 0,
            "distance_travelled_m": 0.0, "min_distance_to_transmitter_m": float("nan"),
            "falls": 0, "recoveries": 0, "recovery_time_s": 0.0,
        }
        self._last_xy = np.asarray(self.start_pose[:2], dtype=float)
        self._update_transmitter_stats(physics)
        physics.run_every(self._ctrl_steps, self._control_tick)  # the first tick before the first step

    def before_step(self, physics: SpotPhysics, action, random_state) -> None:
        """Check and clip the command; raises ValueError (nothing changed) for a bad one."""
        a, _ = check_velocity_command(action, "action")
        clipped = np.minimum(np.maximum(a, self._lo), self._hi)  # np.clip's values at a third of its overhead
        if not np.array_equal(clipped, a):
            self._stats["clipped_actions"] += 1
        self._command = clipped
        self.sensors.start_step()

    def after_step(self, physics: SpotPhysics, random_state) -> None:
        physics.forward()  # observation quantities consistent with qpos at the step's end
        self._check_collisions(physics)
        st = self._stats
        st["steps"] += 1
        xy = physics.base_position()[:2]
        st["distance_travelled_m"] += float(np.linalg.norm(xy - self._last_xy))
        self._last_xy = xy
        self._update_transmitter_stats(physics)
        status = self._fall_status(physics)
        if status is None and physics.time() >= self.config.time_limit_s - 1e-9:
            status = EpisodeStatus.TIME_LIMIT
        if status is not None:
            self._end(physics, status)

    def get_reward(self, physics) -> float:
        value = self.sensors.fresh_snr_db()
        return value if math.isfinite(value) else 0.0

    def get_discount(self, physics) -> float:
        return 0.0 if self.status in (EpisodeStatus.FALLEN, EpisodeStatus.PHYSICS_ERROR) else 1.0

    def should_terminate_episode(self, physics) -> bool:
        return self.status != EpisodeStatus.RUNNING

    # ---- outside composer's hooks --------------------------------------------------------------
    def end_with_physics_error(self, physics: SpotPhysics, message: str) -> None:
        """Composer's invalid-state check fired during the step: the episode ends, saying why."""
        self.events.append((float(physics.time()), EpisodeStatus.PHYSICS_ERROR.value, {"message": message}))
        self.status = EpisodeStatus.PHYSICS_ERROR

    def distance_to_transmitter_m(self, position_m: np.ndarray) -> float:
        """Euclidean distance [m] from ``position_m`` [3] to the transmitter; NaN when none is set."""
        if self.transmitter_m is None:
            return float("nan")
        return float(np.linalg.norm(np.asarray(position_m, dtype=float) - self.transmitter_m))

    # ---- internals -----------------------------------------------------------------------------
    def _control_tick(self, physics: SpotPhysics) -> None:
        """The base controller's tick (or the self-righting routine's), after a collision check."""
        self._check_collisions(physics)
        if self._recovering:
            self._recovery_tick(physics)
        else:
            self._walker.apply_action(physics, self._command)

    def _end(self, physics: SpotPhysics, status: EpisodeStatus) -> None:
        self.status = status
        self.events.append((float(physics.time()), status.value, {"pose_true": tuple(float(v) for v in physics.base_pose())}))

    def _check_collisions(self, physics: SpotPhysics) -> None:
        """Count contact onsets between a robot geom and an obstacle geom (walls, pillars, cars,
        ceiling; not the floor or ramps) as ``collision`` events."""
        d = physics.data.ptr
        ncon = d.ncon
        if not ncon and not self._touching:
            return  # reaching d.contact builds a view: skip it when there is nothing to see
        g = d.contact.geom[:ncon]  # [ncon, 2]
        # geom role: robot 1, obstacle 2, else 0; a robot-obstacle contact has product 2
        hits = np.flatnonzero(self._geom_role[g[:, 0]] * self._geom_role[g[:, 1]] == 2)
        if not len(hits) and not self._touching:
            return  # the usual case: feet on the floor only
        now: dict[int, int] = {}
        for k in hits:
            a, b = int(g[k, 0]), int(g[k, 1])
            robot_id, obst_id = (a, b) if self._geom_role[a] == 1 else (b, a)
            now.setdefault(obst_id, robot_id)
        for obst_id, robot_id in now.items():
            if obst_id not in self._touching:
                self._stats["collisions"] += 1
                self.events.append((float(d.time), "collision", {
                    "obstacle": self._geom_names[obst_id].removeprefix(C.ARENA_PREFIX),
                    "robot_geom": self._geom_names[robot_id] or f"geom{robot_id}",
                }))
        self._touching = set(now)

    def _fall_status(self, physics: SpotPhysics) -> EpisodeStatus | None:
        """FALLEN when a fall ends the episode; starts a recovery when one may get the robot up."""
        if self._recovering:
            return EpisodeStatus.FALLEN if self._righting.status == FAILED else None
        rc = self._walker.config
        if not (self.config.terminate_on_fall and physics.fallen(rc.fall_min_height_m, rc.fall_max_tilt_rad)):
            return None
        self._stats["falls"] += 1
        if self._righting is None or self._stats["recoveries"] >= self.config.recovery.max_recoveries:
            return EpisodeStatus.FALLEN
        pose = tuple(float(v) for v in physics.base_pose())
        self.events.append((float(physics.time()), "fall", {"pose_true": pose, "tilt_rad": physics.torso_tilt_rad()}))
        self._righting.start(physics)
        self._recovering = True
        self._recovery_t0 = float(physics.time())
        return None

    def _recovery_tick(self, physics: SpotPhysics) -> None:
        """One controller tick of the self-righting routine; hands back to the base controller when up."""
        r = self._righting
        if r.step(physics) == DONE:
            self._recovering = False
            self._stats["recoveries"] += 1
            took = float(physics.time()) - self._recovery_t0
            self._stats["recovery_time_s"] += took
            self.events.append((float(physics.time()), "recovered", {"after_s": took, "maneuvers": r.maneuvers}))
            self._walker.reset_controller(physics)
            self._walker.apply_action(physics, self._command)

    def _update_transmitter_stats(self, physics: SpotPhysics) -> None:
        if self.transmitter_m is None:
            return
        dist = self.distance_to_transmitter_m(physics.antenna_position())
        old = self._stats["min_distance_to_transmitter_m"]
        self._stats["min_distance_to_transmitter_m"] = dist if math.isnan(old) else min(old, dist)
