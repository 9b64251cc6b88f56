"""The robot's sensor message: what the seeker is allowed to see of the world.

``Readings.from_observation(obs)`` reads an observation mapping by the key strings below. The
strings are fixed by ``sim/constants.py`` (``OBS_*``); ``seeker`` may not import ``sim``, so the
table is repeated here and ``tests/test_agent.py`` asserts the two agree. ``pose_true`` is never
read.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

# field of Readings -> observation key (must equal sim.constants.OBS_*; checked by a test)
OBSERVATION_KEYS: dict[str, str] = {
    "time_s": "time_s",  # OBS_TIME, [] s
    "pose": "pose",  # OBS_POSE, [3] x m, y m, yaw rad (pose sensor, not ground truth)
    "lidar_ranges_m": "lidar_ranges",  # OBS_LIDAR_RANGES, [n] m
    "lidar_hit": "lidar_hit",  # OBS_LIDAR_HIT, [n] bool
    "lidar_directions": "lidar_directions",  # OBS_LIDAR_DIRECTIONS, [n, 3] body-yaw frame
    "lidar_fresh": "lidar_fresh",  # OBS_LIDAR_FRESH, [] bool
    "snr_db": "snr_db",  # OBS_SNR, [] dB, NaN when no sample
    "snr_fresh": "snr_fresh",  # OBS_SNR_FRESH, [] bool
    "antenna_height_m": "antenna_height_m",  # OBS_ANTENNA_HEIGHT, [] m
}
_REQUIRED = ("time_s", "pose")


class ReadingsError(ValueError):
    """A malformed observation (missing time/pose, wrong shapes); the message names the key."""


@dataclass(frozen=True)
class Readings:
    """One control step's sensor message. Lidar arrays are empty when no scan is present."""

    time_s: float
    pose: np.ndarray  # [3] x [m], y [m], yaw [rad]
    lidar_ranges_m: np.ndarray  # [n]
    lidar_hit: np.ndarray  # [n] bool
    lidar_directions: np.ndarray  # [n, 3]
    lidar_fresh: bool
    snr_db: float  # NaN when no sample / dropout
    snr_fresh: bool
    antenna_height_m: float = float("nan")

    @property
    def has_snr(self) -> bool:
        """A fresh, finite SNR sample is present."""
        return bool(self.snr_fresh) and math.isfinite(self.snr_db)

    @property
    def has_scan(self) -> bool:
        """A fresh scan with at least one ray is present."""
        return bool(self.lidar_fresh) and self.lidar_ranges_m.size > 0

    @classmethod
    def from_observation(cls, obs: Mapping[str, np.ndarray]) -> Readings:
        """Build from an observation dict (keys in ``OBSERVATION_KEYS``).

        ``time_s`` and ``pose`` are required (``ReadingsError`` naming the key otherwise); missing
        lidar keys give an empty scan, a missing SNR gives NaN / not fresh; a scalar key holding
        other than one value is a ``ReadingsError`` naming it."""
        for f in _REQUIRED:
            if OBSERVATION_KEYS[f] not in obs:
                raise ReadingsError(f"observation lacks required key {OBSERVATION_KEYS[f]!r}")
        t = _scalar(obs, "time_s", float)
        pose = np.asarray(obs[OBSERVATION_KEYS["pose"]], dtype=float).reshape(-1)
        if pose.shape != (3,) or not np.isfinite(pose).all() or not math.isfinite(t):
            raise ReadingsError(f"observation {OBSERVATION_KEYS['pose']!r}={pose!r} / time_s={t!r}: need finite [3] pose and time")
        ranges = obs.get(OBSERVATION_KEYS["lidar_ranges_m"])
        dirs = obs.get(OBSERVATION_KEYS["lidar_directions"])
        if ranges is None or dirs is None:
            ranges = np.zeros(0)
            hit = np.zeros(0, dtype=bool)
            dirs = np.zeros((0, 3))
            fresh = False
        else:
            ranges = np.asarray(ranges, dtype=float).reshape(-1)
            dirs = np.asarray(dirs, dtype=float).reshape(-1, 3)
            h = obs.get(OBSERVATION_KEYS["lidar_hit"])
            hit = np.isfinite(ranges) if h is None else np.asarray(h, dtype=bool).reshape(-1)
            if dirs.shape[0] != ranges.shape[0] or hit.shape[0] != ranges.shape[0]:
                raise ReadingsError(
                    f"lidar shapes disagree: lidar_ranges {ranges.shape}, lidar_hit {hit.shape}, lidar_directions {dirs.shape}"
                )
            fresh = _scalar(obs, "lidar_fresh", bool, True)
        snr = _scalar(obs, "snr_db", float, math.nan)
        snr_fresh = _scalar(obs, "snr_fresh", bool, math.isfinite(snr))
        ah = _scalar(obs, "antenna_height_m", float, math.nan)
        return cls(t, pose, ranges, hit, dirs, fresh, snr, snr_fresh, ah)


def _scalar(obs: Mapping[str, np.ndarray], field: str, kind: type, default: float | bool | None = None) -> float | bool:
    """The observation's value for ``field`` (a one-element array or number) as ``kind`` (float or
    bool), ``default`` where the key is missing; ``ReadingsError`` naming the key if it holds other
    than one value."""
    key = OBSERVATION_KEYS[field]
    v = obs.get(key)
    if v is None:
        return default
    a = np.asarray(v)
    if a.size != 1:
        raise ReadingsError(f"observation {key!r} must hold one value, got shape {a.shape}")
    return kind(a.item())
