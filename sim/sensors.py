"""Robot sensors over MuJoCo physics: a ray-cast lidar with its noise and dropouts, a pose sensor
with noise and drift, and ``ConstantSnr``, a stand-in for ``sim.radio.SnrSensor`` in tests.

No global RNG: the lidar's noise is drawn from the random state it is handed (composer passes the
environment's to the observable's corruptor); the pose sensor takes a ``numpy.random.Generator``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from sim import constants as C
from sim.raycast import StaticRayCaster


class _Config(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# ---- lidar ------------------------------------------------------------------------------------


class LidarConfig(_Config):
    """A spinning multi-ring lidar; rays are cast from the ``constants.LIDAR_SITE`` site."""

    vertical_angles_deg: tuple[float, ...] = Field(
        (0.0,), min_length=1, description="elevation of each ring above the horizontal [deg], in (-90, 90)"
    )
    horizontal_resolution_deg: float = Field(
        1.0, gt=0, le=90, description="azimuth step between rays of a ring [deg]; 360 must be a multiple of it"
    )
    max_range_m: float = Field(30.0, gt=0, description="returns beyond this are dropped; no return reads max_range_m")
    min_range_m: float = Field(0.0, ge=0, description="returns closer than this are dropped (sensor blind zone) [m]")
    noise_std_m: float = Field(0.01, ge=0, description="Gaussian range noise on every return [m]")
    dropout_probability: float = Field(0.0, ge=0, le=1, description="probability that a ray gives no return")
    rate_hz: float = Field(10.0, gt=0, description="scan rate [Hz]")
    geom_groups: tuple[int, ...] | None = Field(
        (0, 3),
        description="MuJoCo geom groups the rays test (None: all); the arena is in 0 and 3, the robot's legs in 1 and 2",
    )
    stabilized: bool = Field(
        True,
        description="cast in the yaw-only (gravity-levelled) frame of the site instead of its full orientation",
    )

    @field_validator("vertical_angles_deg")
    @classmethod
    def _check_angles(cls, v):
        for a in v:
            if not (math.isfinite(a) and -90.0 < a < 90.0):
                raise ValueError(f"vertical angle {a!r} deg must lie in (-90, 90)")
        return v

    @field_validator("geom_groups")
    @classmethod
    def _check_groups(cls, v):
        if v is not None:
            if not v:
                raise ValueError("geom_groups: give at least one group, or null for all")
            for g in v:
                if not 0 <= g < mujoco.mjNGROUP:
                    raise ValueError(f"geom group {g!r} must lie in [0, {mujoco.mjNGROUP - 1}]")
        return v

    @field_validator("horizontal_resolution_deg")
    @classmethod
    def _check_resolution(cls, v):
        n = 360.0 / v
        if abs(n - round(n)) > 1e-6:
            raise ValueError(f"horizontal_resolution_deg={v!r} does not divide 360")
        return v

    @property
    def n_rays(self) -> int:
        return len(self.vertical_angles_deg) * int(round(360.0 / self.horizontal_resolution_deg))


def lidar_directions(config: LidarConfig) -> np.ndarray:
    """Unit ray directions in the sensor frame # [n_rays, 3]; ring-major, azimuth from +x counter-clockwise."""
    n_az = int(round(360.0 / config.horizontal_resolution_deg))
    az = np.arange(n_az) * (2 * math.pi / n_az)  # [n_az]
    el = np.radians(np.asarray(config.vertical_angles_deg, dtype=float))  # [n_el]
    ce, se = np.cos(el)[:, None], np.sin(el)[:, None]
    dirs = np.stack(
        [np.broadcast_to(ce * np.cos(az), (len(el), n_az)),
         np.broadcast_to(ce * np.sin(az), (len(el), n_az)),
         np.broadcast_to(se, (len(el), n_az))],
        axis=-1,
    )  # [n_el, n_az, 3]
    return np.ascontiguousarray(dirs.reshape(-1, 3))


class LidarScan(tuple):
    """(ranges_m [n], hit [n] bool); a tuple so callers can unpack it."""

    __slots__ = ()

    @property
    def ranges_m(self) -> np.ndarray:
        return self[0]

    @property
    def hit(self) -> np.ndarray:
        return self[1]


class Lidar:
    """Casts ``config.n_rays`` rays with ``mujoco.mj_multiRay`` from the lidar site, ignoring the
    robot's own geoms (every body under ``exclude_root_body``). Where every geom the rays test is
    static (the garage), ``sim.raycast.StaticRayCaster`` casts them instead, with MuJoCo's results.

    ``true_ranges`` is the noise-free scan; ``corrupt`` adds the noise and dropouts (a composer
    corruptor: ``corrupt(value, random_state=...)``) and keeps the scan's hit mask as ``last_hit``.
    """

    _MAX_PASSES = 4  # re-casts past own-body hits (a ray can cross a leg and then the torso)

    def __init__(
        self,
        config: LidarConfig,
        model: mujoco.MjModel,
        site: str = C.walker_name(C.LIDAR_SITE),
        exclude_root_body: str | int | None = C.walker_name(C.ROOT_BODY),
    ):
        self.config = config
        self._model = model
        self._site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self._site_id < 0:
            raise ValueError(f"lidar site {site!r} not found in the model")
        if exclude_root_body is None:
            root = -1
        elif isinstance(exclude_root_body, str):
            root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, exclude_root_body)
            if root < 0:
                raise ValueError(f"exclude_root_body {exclude_root_body!r} not found in the model")
        else:
            root = int(exclude_root_body)
        self._root = root
        # Geoms whose tree root is the robot: the lidar must see through them.
        if root >= 0:
            self._own_geom = model.body_rootid[model.geom_bodyid] == model.body_rootid[root]  # [ngeom]
        else:
            self._own_geom = np.zeros(model.ngeom, dtype=bool)
        self.directions = lidar_directions(config)  # [n, 3] sensor frame
        n = len(self.directions)
        self._geomid = np.zeros(n, dtype=np.int32)
        self._dist = np.zeros(n, dtype=np.float64)
        if config.geom_groups is None:
            self._geomgroup = None
        else:
            self._geomgroup = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
            self._geomgroup[list(config.geom_groups)] = 1
        self.last_hit = np.zeros(n, dtype=bool)  # [n] hit mask of the last corrupted scan
        self._caster = StaticRayCaster.for_model(model, self._geomgroup, root)

    @property
    def n_rays(self) -> int:
        return len(self.directions)

    def site_frame(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Origin [3] and sensor-to-world rotation [3, 3] used for the rays (yaw-only when stabilized)."""
        pos = data.site_xpos[self._site_id].copy()
        xmat = data.site_xmat[self._site_id].reshape(3, 3)
        if not self.config.stabilized:
            return pos, xmat.copy()
        yaw = math.atan2(xmat[1, 0], xmat[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        return pos, np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def true_ranges(self, data: mujoco.MjData) -> np.ndarray:
        """Noise-free distance along each ray to the first non-robot geom, ``inf`` when none # [n]."""
        origin, rot = self.site_frame(data)
        world_dirs = np.ascontiguousarray(self.directions @ rot.T)  # [n, 3]
        if self._caster is not None:  # only static geoms in the rays' way: no re-casts past the robot
            self._caster.cast(origin, world_dirs, self.config.max_range_m, self._geomid, self._dist)
            return np.where(self._geomid >= 0, self._dist, np.inf)
        n = self.n_rays
        mujoco.mj_multiRay(
            self._model, data, origin, world_dirs.reshape(-1), self._geomgroup, True, self._root,
            self._geomid, self._dist, None, n, self.config.max_range_m,
        )
        out = np.where(self._geomid >= 0, self._dist, np.inf)  # [n]
        # Rays that hit another robot body (a leg): step past the hit and cast again, one by one.
        own = np.flatnonzero((self._geomid >= 0) & self._own_geom[np.maximum(self._geomid, 0)])
        gid = np.zeros(1, dtype=np.int32)
        for i in own:
            travelled, pnt = 0.0, origin.copy()
            dist, g = float(self._dist[i]), int(self._geomid[i])
            for _ in range(self._MAX_PASSES):
                if g < 0 or not self._own_geom[g]:
                    break
                step = dist + 1e-4
                travelled += step
                pnt = pnt + world_dirs[i] * step
                dist = mujoco.mj_ray(self._model, data, pnt, world_dirs[i], self._geomgroup, 1, self._root, gid)
                g = int(gid[0])
            out[i] = travelled + dist if g >= 0 and not self._own_geom[g] else np.inf
        return out

    def corrupt(self, true_ranges_m: np.ndarray, random_state) -> np.ndarray:
        """Ranges [n] m (``max_range_m`` where no return) from noise-free ones [n] (``inf``: none):
        Gaussian noise and dropouts drawn from ``random_state`` (``numpy.random.RandomState`` or
        ``Generator``); the hit mask [n] is left in ``last_hit``."""
        cfg = self.config
        r = true_ranges_m
        hit = np.isfinite(r) & (r <= cfg.max_range_m) & (r >= cfg.min_range_m)
        if cfg.noise_std_m > 0:
            r = r + random_state.normal(0.0, cfg.noise_std_m, size=r.shape)
        if cfg.dropout_probability > 0:
            hit &= random_state.random(r.shape) >= cfg.dropout_probability
        self.last_hit = hit
        return np.where(hit, np.clip(r, 0.0, cfg.max_range_m), cfg.max_range_m)

    def scan(self, data: mujoco.MjData, random_state) -> LidarScan:
        """One scan at ``data``'s kinematics: ranges [n] (``max_range_m`` where no return) and the hit mask [n] bool."""
        ranges = self.corrupt(self.true_ranges(data), random_state)
        return LidarScan((ranges, self.last_hit))


# ---- pose sensor --------------------------------------------------------------------------------


class PoseSensorConfig(_Config):
    """Planar pose (x, y, yaw) = truth + random-walk drift + white noise."""

    position_noise_std_m: float = Field(0.0, ge=0, description="white noise on x and y [m]")
    yaw_noise_std_rad: float = Field(0.0, ge=0, description="white noise on yaw [rad]")
    position_drift_std_m_per_sqrt_s: float = Field(
        0.0, ge=0, description="random-walk drift of x and y: std grows as this times sqrt(t) [m/sqrt(s)]"
    )
    yaw_drift_std_rad_per_sqrt_s: float = Field(
        0.0, ge=0, description="random-walk drift of yaw [rad/sqrt(s)]"
    )


def wrap_angle(a):
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


class PoseSensor:
    """Measures (x [m], y [m], yaw [rad]); drift accumulates between calls by elapsed time."""

    def __init__(self, config: PoseSensorConfig, rng: np.random.Generator):
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.config = config
        self._rng = rng
        self.reset()

    def reset(self) -> None:
        self._bias = np.zeros(3)  # [3] current drift (x, y, yaw)
        self._last_time_s: float | None = None

    @property
    def drift(self) -> np.ndarray:
        """Current drift (x [m], y [m], yaw [rad]) # [3]."""
        return self._bias.copy()

    def measure(self, true_pose: np.ndarray, time_s: float) -> np.ndarray:
        """Noisy pose # [3] for the true pose # [3] at ``time_s`` (non-decreasing between calls)."""
        pose = np.asarray(true_pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"true_pose must be 3 finite numbers, got {true_pose!r}")
        if not math.isfinite(time_s):
            raise ValueError(f"time_s must be finite, got {time_s!r}")
        cfg = self.config
        if self._last_time_s is not None:
            dt = time_s - self._last_time_s
            if dt < 0:
                raise ValueError(f"time_s={time_s} goes backwards (last {self._last_time_s})")
            if dt > 0 and (cfg.position_drift_std_m_per_sqrt_s > 0 or cfg.yaw_drift_std_rad_per_sqrt_s > 0):
                sd = np.array([cfg.position_drift_std_m_per_sqrt_s] * 2 + [cfg.yaw_drift_std_rad_per_sqrt_s])
                self._bias = self._bias + self._rng.normal(0.0, 1.0, 3) * sd * math.sqrt(dt)
        self._last_time_s = float(time_s)
        out = pose + self._bias
        if cfg.position_noise_std_m > 0 or cfg.yaw_noise_std_rad > 0:
            sd = np.array([cfg.position_noise_std_m] * 2 + [cfg.yaw_noise_std_rad])
            out = out + self._rng.normal(0.0, 1.0, 3) * sd
        if not -math.pi <= out[2] < math.pi:  # wrap only when needed: exact truth stays exact
            out[2] = float(wrap_angle(out[2]))
        return out


# ---- SNR stand-in ------------------------------------------------------------------------------


class ConstantSnr:
    """A trivial SNR sensor with ``sim.radio.SnrSensor``'s interface (tests, smoke runs): a fixed
    value, or free-space decay from a source; no randomness."""

    def __init__(self, snr_db: float = 20.0, source_m: np.ndarray | None = None, reference_m: float = 1.0):
        self.snr_db = float(snr_db)
        self.source_m = None if source_m is None else np.asarray(source_m, dtype=float)
        self.reference_m = float(reference_m)

    def reset(self, seed: np.random.Generator | None = None) -> None:
        """New episode; nothing to reseed."""

    def sample(self, position_m: np.ndarray, time_s: float) -> float:
        if self.source_m is None:
            return self.snr_db
        d = max(float(np.linalg.norm(np.asarray(position_m) - self.source_m)), self.reference_m)
        return self.snr_db - 20.0 * math.log10(d / self.reference_m)
