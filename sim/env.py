"""The source-seeking environment: dm_control's ``composer.Environment`` over the garage world.

``make_env`` builds the house: a ``GarageArena`` from the layout (``sim.arena``), the walker for
the robot's base (``sim.walker``), the ``SourceSeekingTask`` (``sim.task``) with the sensors as
observables (``sim.observables``), and the ``SeekingEnv`` that steps it. One ``step(action)``
advances the physics by ``1 / EnvConfig.control_rate_hz`` in composer's substep loop; the base
controller runs every ``walker.control_period_s``, the lidar and the SNR sensor at their rates.

Action: body-frame velocity command ``[vx m/s, vy m/s, yaw_rate rad/s]`` (see ``action_spec()``).
Observation: a dict keyed by ``sim.constants.OBS_*`` (see ``observation_spec()``).
Randomness: one seed, composer's random state: the lidar's noise, the pose sensor and the SNR
sensor's fading and dropouts all draw from it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import dm_env
import numpy as np
from dm_control import composer
from dm_control.rl import control

from sim.arena.garage import GarageArena, check_start_pose
from sim.layout import Layout
from sim.sensors import Lidar
from sim.task import EnvConfig, EpisodeStatus, SourceSeekingTask, check_whole_steps
from sim.updater import ControlStepUpdater
from sim.walker.config import RobotConfig
from sim.walker.physics import SpotPhysics
from sim.walker.spot import make_walker

if TYPE_CHECKING:
    from sim.radio.sensor import SnrSensor
    from sim.sensors import ConstantSnr

__all__ = ["EnvConfig", "EpisodeStatus", "SeekingEnv", "check_whole_steps", "make_env"]


class SeekingEnv(composer.Environment):
    """``composer.Environment`` for ``SourceSeekingTask`` on ``SpotPhysics``.

    Composer compiles a plain ``mjcf.Physics`` and, by default, once more at the first reset;
    here the world is compiled once, as ``SpotPhysics`` (the walker's named getters), which steps
    ``task.mj_steps_per_substep`` MuJoCo steps per composer substep. Composer's invalid-state
    check (``Physics.check_invalid_state``) ends the episode with status ``physics_error`` instead
    of raising. ``status``, ``stats``, ``events`` are the task's.
    """

    def __init__(self, task: SourceSeekingTask, seed: int):
        self._physics = None  # composer's slot, filled once by _recompile_physics
        super().__init__(task, random_state=seed, strip_singleton_obs_buffer_dim=True,
                         recompile_mjcf_every_episode=False, legacy_step=False)

    def _make_observation_updater(self):
        # composer's updater, minus its per-substep schedule for observables read as their latest value
        return ControlStepUpdater(self.task.observables, self.task.physics_steps_per_control_step,
                                  strip_singleton_buffer_dim=True)

    def _recompile_physics(self):
        if self._physics is None:
            self._physics = SpotPhysics.from_mjcf_model(self.task.root_entity.mjcf_model)
            self._physics.legacy_step = self._legacy_step
            self._physics.batch_steps(self.task.mj_steps_per_substep)

    def step(self, action) -> dm_env.TimeStep:
        """Advance one control period with ``action`` = [vx, vy, yaw_rate]; restarts after a last step."""
        try:
            return super().step(action)
        except control.PhysicsError as e:
            self.task.end_with_physics_error(self.physics, str(e))
            self._reset_next_step = True  # composer's flag: the next step() starts a new episode
            return dm_env.termination(0.0, self._observation_updater.get_observation())

    @property
    def status(self) -> EpisodeStatus:
        return self.task.status

    @property
    def stats(self) -> dict:
        return self.task.stats

    @property
    def events(self) -> list[tuple[float, str, dict]]:
        return self.task.events

    @property
    def time_s(self) -> float:
        return float(self.physics.data.time)

    @property
    def control_timestep_s(self) -> float:
        return float(self.control_timestep())

    @property
    def layout(self) -> Layout:
        return self.task.root_entity.layout

    @property
    def lidar(self) -> Lidar:
        return self.task.sensors.lidar


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**32:
        raise ValueError(f"seed must be an int in [0, 2**32), got {seed!r}")
    return int(seed)


def make_env(
    layout: Layout,
    robot_config: RobotConfig | None = None,
    env_config: EnvConfig | None = None,
    start_pose=(2.0, 2.0, 0.0),
    seed: int = 0,
    snr_sensor: SnrSensor | ConstantSnr | None = None,
    transmitter_m: np.ndarray | None = None,
) -> SeekingEnv:
    """The garage of ``layout`` with the walker of ``robot_config`` (default ``RobotConfig()``) at
    ``start_pose`` (x [m], y [m], yaw [rad]), as a ``SeekingEnv``.

    Raises ``StartPoseError`` for a blocked or outside start pose, ``ValueError`` for inconsistent
    rates, a bad seed or transmitter position.
    """
    robot_config = robot_config or RobotConfig()
    env_config = env_config or EnvConfig()
    seed = _check_seed(seed)
    pose = check_start_pose(layout, start_pose, robot_config.clearance_radius_m)
    timestep_s = env_config.physics_timestep_s or robot_config.default_timestep_s
    task = SourceSeekingTask(GarageArena(layout, timestep_s), make_walker(robot_config), env_config, pose,
                             snr_sensor=snr_sensor, transmitter_m=transmitter_m)
    return SeekingEnv(task, seed)
