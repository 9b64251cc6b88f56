"""Path following: pure pursuit with yaw alignment to body-frame velocity commands within limits,
with a lidar safety check that slows the robot before its footprint would touch a return."""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class VelocityLimits(BaseModel):
    """Body-frame command limits (plain numbers passed in from the robot's config)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    forward_m_s: float = Field(1.0, gt=0, description="max forward speed [m/s]")
    backward_m_s: float = Field(0.5, ge=0, description="max backward speed [m/s]")
    lateral_m_s: float = Field(0.4, ge=0, description="max sideways speed [m/s]")
    yaw_rad_s: float = Field(0.8, gt=0, description="max yaw rate [rad/s]")


class FollowerConfig(BaseModel):
    """Pure-pursuit follower parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    lookahead_m: float = Field(0.9, gt=0.05, description="pure-pursuit look-ahead distance [m]")
    cruise_speed_mps: float = Field(0.8, gt=0, description="desired speed (capped by the limits) [m/s]")
    yaw_gain: float = Field(1.5, gt=0, description="yaw rate per rad of heading error [1/s]")
    slow_radius_m: float = Field(0.8, gt=0, description="slow down within this distance of the path end [m]")
    goal_tolerance_m: float = Field(0.35, gt=0, description="path end reached within this distance [m]")
    turn_in_place_rad: float = Field(2.2, gt=0, description="heading errors above this (target behind) mostly turn in place [rad]; below it the base also translates (holonomic)")
    body_half_length_m: float = Field(0.53, gt=0, description="footprint half length (x) for the safety check [m] (the MJCF bumper box)")
    body_half_width_m: float = Field(0.22, gt=0, description="footprint half width (y) for the safety check [m] (the MJCF bumper box)")
    safety_margin_m: float = Field(0.08, ge=0, description="clearance kept between footprint and lidar returns [m]")
    safety_horizon_s: float = Field(0.6, ge=0, description="the commanded motion over this time must stay clear [s]")


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


class PathFollower:
    """Follows a waypoint polyline; ``command(pose, obstacles_body)`` -> (cmd [3], reached)."""

    def __init__(self, config: FollowerConfig, limits: VelocityLimits):
        self.config = config
        self.limits = limits
        self.path = np.zeros((0, 2))
        self._progress_s = 0.0
        self._cum = np.zeros(1)
        self.desired_speed_mps = 0.0

    def set_path(self, waypoints_m: np.ndarray) -> None:
        w = np.atleast_2d(np.asarray(waypoints_m, dtype=float))
        if w.size and (w.ndim != 2 or w.shape[1] != 2 or not np.all(np.isfinite(w))):
            raise ValueError(f"waypoints_m must be a finite [k, 2] array, got shape {w.shape}")
        # drop consecutive duplicates
        if len(w) > 1:
            keep = np.concatenate([[True], np.linalg.norm(np.diff(w, axis=0), axis=1) > 1e-6])
            w = w[keep]
        # leading waypoints right next to the start only make the robot zigzag: skip them
        while len(w) > 2 and np.linalg.norm(w[1] - w[0]) < 0.6:
            w = np.vstack([w[:1], w[2:]])
        self.path = w
        self._cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))]) if len(w) else np.zeros(1)
        self._progress_s = 0.0

    @property
    def progress_m(self) -> float:
        """Arc length of the path covered so far [m]."""
        return self._progress_s

    @property
    def remaining_m(self) -> float:
        return float(self._cum[-1] - self._progress_s) if len(self.path) else 0.0

    def points_at(self, s_m: np.ndarray) -> np.ndarray:
        """Path points at arc lengths ``s_m`` # [N] (clipped to the path) -> [N, 2]; needs a path of
        at least two waypoints."""
        s = np.minimum(np.maximum(np.asarray(s_m, dtype=float), 0.0), self._cum[-1])
        k = np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self.path) - 2)
        seg = self.path[k + 1] - self.path[k]  # [N, 2]
        length = self._cum[k + 1] - self._cum[k]
        frac = np.where(length > 0, (s - self._cum[k]) / np.where(length > 0, length, 1.0), 0.0)
        return self.path[k] + seg * frac[:, None]

    def _project(self, xy: np.ndarray) -> float:
        """Arc length of the closest point on the path, never moving backwards by more than 0.5 m."""
        a, b = self.path[:-1], self.path[1:]
        ab = b - a
        L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
        u = np.clip(np.sum((xy - a) * ab, axis=1) / L2, 0, 1)
        d = np.linalg.norm(a + ab * u[:, None] - xy, axis=1)
        s = self._cum[:-1] + u * np.sqrt(L2)
        # only consider the path ahead of the current progress (avoid jumping to a later loop)
        ok = (s >= self._progress_s - 0.5) & (s <= self._progress_s + 3.0)
        if not np.any(ok):
            ok = np.ones_like(ok)
        i = int(np.argmin(np.where(ok, d, np.inf)))
        return max(self._progress_s, float(s[i]))

    def command(self, pose: np.ndarray, obstacles_body_m: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """Velocity command [vx, vy, yaw_rate] (body frame) towards the look-ahead point and whether
        the path end is reached. ``obstacles_body_m`` [M, 2]: recent lidar returns in the body frame."""
        cfg, lim = self.config, self.limits
        if len(self.path) == 0:
            return np.zeros(3), True
        xy, yaw = np.asarray(pose[:2], dtype=float), float(pose[2])
        end = self.path[-1]
        if np.linalg.norm(end - xy) < cfg.goal_tolerance_m:
            return np.zeros(3), True
        if len(self.path) == 1:
            target = end
        else:
            self._progress_s = self._project(xy)
            target = self.points_at(np.array([self._progress_s + cfg.lookahead_m]))[0]
            if self._progress_s >= self._cum[-1] - 1e-6:
                target = end
        dvec = target - xy
        dist_end = np.linalg.norm(end - xy)
        heading = math.atan2(dvec[1], dvec[0])
        err = float(_wrap(heading - yaw))
        speed = min(cfg.cruise_speed_mps, lim.forward_m_s)
        speed *= min(1.0, max(dist_end / cfg.slow_radius_m, 0.25))
        if abs(err) > cfg.turn_in_place_rad:
            speed *= 0.15  # mostly turn; a little translation keeps the legs stepping
        # translate towards the target in the body frame (holonomic), turn to face it
        v = speed * np.array([math.cos(err), math.sin(err)])
        v[0] = np.clip(v[0], -lim.backward_m_s, lim.forward_m_s)
        v[1] = np.clip(v[1], -lim.lateral_m_s, lim.lateral_m_s)
        wz = float(np.clip(cfg.yaw_gain * err, -lim.yaw_rad_s, lim.yaw_rad_s))
        self.desired_speed_mps = float(np.linalg.norm(v))  # before the safety check (stuck detection)
        v = self._safe(v, obstacles_body_m)
        return np.array([v[0], v[1], wz]), False

    def _safe(self, v: np.ndarray, pts: np.ndarray | None) -> np.ndarray:
        """Scale ``v`` down so the footprint swept over the safety horizon keeps ``safety_margin_m``
        from every return in ``pts``, or at least does not get closer than it already is."""
        cfg = self.config
        if pts is None or len(pts) == 0 or not np.any(v):
            return v
        hx, hy = cfg.body_half_length_m, cfg.body_half_width_m

        def clearance(offset):  # Chebyshev-style distance from the shifted footprint to the points
            p = pts - offset
            return float(np.min(np.maximum(np.abs(p[:, 0]) - hx, np.abs(p[:, 1]) - hy)))

        c0 = clearance(np.zeros(2))
        # the command scaled down, then its sideways and its forward part alone (slide to line up
        # with a door instead of pushing a corner), at decreasing speeds
        side, fwd = np.array([0.0, v[1]]), np.array([v[0], 0.0])
        for cand in (v, 0.6 * v, 0.3 * v, side, 0.5 * side, fwd * 0.5):
            if not np.any(cand):
                continue
            d = cand * cfg.safety_horizon_s
            c = min(clearance(0.5 * d), clearance(d))
            if c >= cfg.safety_margin_m or c >= c0 + 1e-3:
                return cand
        return np.zeros(2)
