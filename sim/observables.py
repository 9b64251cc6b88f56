"""The robot's sensors as composer observables, keyed by ``sim.constants.OBS_*``.

``SensorSuite`` builds them (``observables``, for ``SourceSeekingTask.task_observables``):
the lidar and the SNR sensor update every ``lidar_steps`` / ``snr_steps`` physics steps
(composer's ``update_interval``; their values are held in between), the rest at the end of each
control step. The lidar's noise and dropouts are its observable's corruptor, drawn from the
environment's random state; the pose sensor and the SNR sensor get generators drawn from it at
each episode start. ``*_fresh`` say whether a new scan / sample was taken during the control step.
Every observable has an explicit spec, so composer never calls one just to learn its shape.
"""

from __future__ import annotations

import collections
from collections.abc import Callable
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from dm_control.composer.observation import observable
from dm_env import specs

from sim import constants as C
from sim.sensors import Lidar, LidarConfig, PoseSensor, PoseSensorConfig, lidar_directions

if TYPE_CHECKING:
    from sim.radio.sensor import SnrSensor
    from sim.sensors import ConstantSnr

_SEED_BITS = 2**32  # generators for the pose and SNR sensors are seeded with one draw below this


class _Specified(observable.Generic):
    """A ``Generic`` observable with a declared array spec."""

    def __init__(self, raw_observation_callable, spec: specs.Array, **kwargs):
        super().__init__(raw_observation_callable, **kwargs)
        self._spec = spec
        self.enabled = True

    @property
    def array_spec(self) -> specs.Array:
        return self._spec


class SensorSuite:
    """Lidar, pose sensor, SNR sensor and proprioception of one walker, as composer observables."""

    def __init__(
        self,
        lidar: LidarConfig,
        pose_sensor: PoseSensorConfig,
        snr_sensor: SnrSensor | ConstantSnr | None,
        lidar_steps: int,
        snr_steps: int,
        recovering: Callable[[], bool],
    ):
        self._lidar_config = lidar
        self._pose_config = pose_sensor
        self._snr = snr_sensor
        self._lidar: Lidar | None = None
        self._pose = PoseSensor(pose_sensor, np.random.default_rng(0))  # replaced at each episode start
        self.lidar_scans = self.snr_samples = 0
        self._scans_before = self._samples_before = -1  # counts at the control step's start
        self._snr_db = float("nan")
        n = lidar.n_rays
        directions = lidar_directions(lidar)  # [n, 3] sensor frame
        f, b = np.float64, np.bool_

        def spec(shape, dtype, name):
            return specs.Array(shape, dtype, name)

        obs = collections.OrderedDict()
        obs[C.OBS_TIME] = _Specified(lambda p: np.asarray(p.time(), dtype=f), spec((), f, C.OBS_TIME))
        obs[C.OBS_POSE] = _Specified(lambda p: self._pose.measure(p.base_pose(), p.time()), spec((3,), f, C.OBS_POSE))
        obs[C.OBS_POSE_TRUE] = _Specified(lambda p: p.base_pose(), spec((3,), f, C.OBS_POSE_TRUE))
        obs[C.OBS_BASE_VELOCITY] = _Specified(lambda p: p.base_velocity(), spec((3,), f, C.OBS_BASE_VELOCITY))
        obs[C.OBS_GYRO] = _Specified(lambda p: p.imu_gyro(), spec((3,), f, C.OBS_GYRO))
        obs[C.OBS_ACCEL] = _Specified(lambda p: p.imu_accel(), spec((3,), f, C.OBS_ACCEL))
        obs[C.OBS_QUAT] = _Specified(lambda p: p.imu_quat(), spec((4,), f, C.OBS_QUAT))
        obs[C.OBS_FOOT_CONTACT] = _Specified(lambda p: p.foot_contacts(), spec((4,), b, C.OBS_FOOT_CONTACT))
        # ranges before hit: the hit mask is the one the ranges' corruptor left in the same update
        obs[C.OBS_LIDAR_RANGES] = _Specified(self._true_ranges, spec((n,), f, C.OBS_LIDAR_RANGES),
                                             update_interval=lidar_steps, corruptor=self._corrupt)
        obs[C.OBS_LIDAR_HIT] = _Specified(lambda p: self._lidar.last_hit.copy(), spec((n,), b, C.OBS_LIDAR_HIT),
                                          update_interval=lidar_steps)
        obs[C.OBS_LIDAR_DIRECTIONS] = _Specified(lambda p: directions.copy(), spec((n, 3), f, C.OBS_LIDAR_DIRECTIONS))
        obs[C.OBS_LIDAR_FRESH] = _Specified(lambda p: np.asarray(self.lidar_scans > self._scans_before),
                                            spec((), b, C.OBS_LIDAR_FRESH))
        obs[C.OBS_SNR] = _Specified(self._sample_snr, spec((), f, C.OBS_SNR), update_interval=snr_steps)
        obs[C.OBS_SNR_FRESH] = _Specified(lambda p: np.asarray(self._snr_fresh()), spec((), b, C.OBS_SNR_FRESH))
        obs[C.OBS_ANTENNA_HEIGHT] = _Specified(lambda p: np.asarray(p.antenna_position()[2], dtype=f),
                                               spec((), f, C.OBS_ANTENNA_HEIGHT))
        obs[C.OBS_RECOVERING] = _Specified(lambda p: np.asarray(recovering()), spec((), b, C.OBS_RECOVERING))
        self.observables = obs

    @property
    def lidar(self) -> Lidar:
        """The lidar of the compiled world (after ``bind``)."""
        if self._lidar is None:
            raise RuntimeError("SensorSuite.lidar: the world is not compiled yet")
        return self._lidar

    def bind(self, model: mujoco.MjModel) -> None:
        """Look up the lidar's site and the robot's geoms in the compiled world."""
        self._lidar = Lidar(self._lidar_config, model)

    def reset(self, random_state: np.random.RandomState) -> None:
        """New episode: counters to zero, the pose and SNR sensors reseeded from ``random_state``."""
        pose_seed, snr_seed = random_state.randint(_SEED_BITS, size=2)
        self._pose = PoseSensor(self._pose_config, np.random.default_rng(int(pose_seed)))
        if self._snr is not None:
            self._snr.reset(np.random.default_rng(int(snr_seed)))
        self.lidar_scans = self.snr_samples = 0
        self._scans_before = self._samples_before = 0
        self._snr_db = float("nan")

    def start_step(self) -> None:
        """A control step begins: what is sampled from now on is fresh."""
        self._scans_before, self._samples_before = self.lidar_scans, self.snr_samples

    def fresh_snr_db(self) -> float:
        """The SNR sample [dB] taken during this control step; NaN when none was (or a dropout)."""
        return self._snr_db if self._snr_fresh() else float("nan")

    def _snr_fresh(self) -> bool:
        return self.snr_samples > self._samples_before

    def _true_ranges(self, physics) -> np.ndarray:
        d = physics.data.ptr
        mujoco.mj_kinematics(physics.model.ptr, d)  # site and geom poses at the current qpos
        self.lidar_scans += 1
        return self._lidar.true_ranges(d)

    def _corrupt(self, true_ranges_m: np.ndarray, random_state) -> np.ndarray:
        return self._lidar.corrupt(true_ranges_m, random_state)

    def _sample_snr(self, physics) -> np.ndarray:
        if self._snr is None:
            return np.asarray(float("nan"))
        mujoco.mj_kinematics(physics.model.ptr, physics.data.ptr)  # the antenna site at the current qpos
        self._snr_db = float(self._snr.sample(physics.antenna_position(), float(physics.time())))
        self.snr_samples += 1
        return np.asarray(self._snr_db)
