"""Path following: pure pursuit with yaw alignment to body-frame velocity commands within limits,
with a lidar safety check: the footprint's motion over the next short horizon, rotation included,
must keep a margin from every return; otherwise the robot slows down, slides, turns in place or
stops turning, steps away, or stops and flags the plan as blocked."""

from __future__ import annotations

import math
from bisect import bisect_right

import numba
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from seeker.world.footprint import Footprint, box_clearance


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
    spike_length_m: float = Field(1.5, ge=0, description="an inner waypoint where the path doubles back after or before a leg shorter than this is dropped [m] (0 keeps all): a roadmap entry node behind the robot")
    spike_turn_rad: float = Field(2.6, gt=0, le=math.pi, description="... doubling back: turning by more than this there [rad] (150 degrees; lattice paths turn by 135 at most)")
    safety_margin_m: float = Field(0.08, ge=0, description="clearance kept between the footprint (seeker.world.footprint) and lidar returns [m]")
    safety_hold_s: float = Field(0.25, gt=0, description="a command is checked as held this long, then braked to a stop; the whole motion must stay clear [s]")
    safety_samples: int = Field(24, ge=2, le=200, description="poses sampled along the checked motion (the clearance is lowered by the most the box moves between two)")
    base_accel_m_s2: float = Field(1.0, gt=0, description="the base's ramp for vx and vy commands [m/s^2] (the trot gait's, sim GaitConfig.linear_accel_m_s2; the planar base ramps faster)")
    base_yaw_accel_rad_s2: float = Field(2.0, gt=0, description="the base's ramp for yaw-rate commands [rad/s^2] (the trot gait's, sim GaitConfig.yaw_accel_rad_s2)")
    blocked_replan_s: float = Field(1.0, ge=0, description="no clear motion for this long flags the plan blocked (a replan) [s]")
    escape_speed_mps: float = Field(0.2, gt=0, description="speed of the step away from the nearest returns when nothing else is clear [m/s]")


_MIN_SPEED_MPS, _MIN_YAW_RATE_RAD_S = 0.05, 0.05  # slower fallback motions count as standing still


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


@numba.njit(cache=True, nogil=True)
def _motion_velocities(twists, current, ramp_limit, brake, dt):  # pragma: no cover - compiled
    """``PathFollower._motion_clearance``'s velocities: per twist c # [C, 3] and step midpoint k, the base's
    velocity u[c, k] # [C, K, 3] (ramping from ``current`` towards the twist by at most
    ``ramp_limit[k]``, then braking by ``brake[k]``), the heading at the steps phi # [C, K+1]
    and at their midpoints # [C, K]; numpy's clip, sign and cumsum, operation for operation."""
    n, k_steps = len(twists), len(ramp_limit)
    u = np.empty((n, k_steps, 3))
    phi = np.zeros((n, k_steps + 1))
    mid = np.empty((n, k_steps))
    for c in range(n):
        for k in range(k_steps):
            for j in range(3):
                x = min(max(twists[c, j] - current[j], -ramp_limit[k, j]), ramp_limit[k, j])
                v = current[j] + x
                b = abs(v) - brake[k, j]
                b = b if b >= 0.0 else 0.0
                u[c, k, j] = (1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)) * b
            dphi = u[c, k, 2] * dt
            phi[c, k + 1] = dphi if k == 0 else phi[c, k] + dphi
            mid[c, k] = phi[c, k] + 0.5 * dphi
    return u, phi, mid


@numba.njit(cache=True, nogil=True)
def _motion_clearances(u, phi, cos_mid, sin_mid, cos_phi, sin_phi, dt, circumradius, points, half_length, half_width):  # pragma: no cover - compiled
    """The footprint's clearance (``box_clearance``) along ``_motion_velocities``' motions: their poses by midpoint
    integration (the headings' cosines and sines at the midpoints and at the steps from numpy),
    no box point moving more than ``dt`` times the fastest box point's speed between two; per
    motion # [C] (a lower bound on the clearance [m] to the points # [M, 2] over the motion, the
    least clearance at the poses after the start), operation for operation."""
    n, k_steps = u.shape[0], u.shape[1]
    lower, ahead = np.empty(n), np.empty(n)
    for c in range(n):
        most = -np.inf
        x = y = 0.0
        least = box_clearance(0.0, 0.0, cos_phi[c, 0], sin_phi[c, 0], points, half_length, half_width)  # the start
        least_ahead = np.inf
        for k in range(k_steps):
            dx = (cos_mid[c, k] * u[c, k, 0] - sin_mid[c, k] * u[c, k, 1]) * dt
            dy = (sin_mid[c, k] * u[c, k, 0] + cos_mid[c, k] * u[c, k, 1]) * dt
            x, y = (dx, dy) if k == 0 else (x + dx, y + dy)
            d = box_clearance(x, y, cos_phi[c, k + 1], sin_phi[c, k + 1], points, half_length, half_width)
            least, least_ahead = min(least, d), min(least_ahead, d)
            most = max(most, math.hypot(u[c, k, 0], u[c, k, 1]) + abs(u[c, k, 2]) * circumradius)
        # a box point between two samples is within half a step of its place at the nearer one
        lower[c], ahead[c] = least - 0.5 * (dt * most), least_ahead
    return lower, ahead


@numba.njit(cache=True, nogil=True)
def _closest_arc(x, y, seg_x, seg_y, seg_dx, seg_dy, seg_len2, seg_s0, seg_len, progress):  # pragma: no cover - compiled
    """``PathFollower._project``'s search: the arc length [m] of the point of the segments (start
    ``seg_x``, ``seg_y``, direction ``seg_dx``, ``seg_dy``, squared length ``seg_len2``, arc length
    at the start ``seg_s0``, length ``seg_len`` # [k-1] each) closest to (``x``, ``y``), among those
    from 0.5 m behind to 3 m ahead of ``progress`` (all of them if none is), the first of equals;
    numpy's minimum, maximum and argmin, operation for operation."""
    best_ok, s_ok, best_all, s_all = np.inf, np.nan, np.inf, np.nan
    for i in range(len(seg_x)):
        v = ((x - seg_x[i]) * seg_dx[i] + (y - seg_y[i]) * seg_dy[i]) / seg_len2[i]
        v = v if v >= 0.0 else 0.0
        u = v if v <= 1.0 else 1.0
        ex, ey = seg_x[i] + seg_dx[i] * u - x, seg_y[i] + seg_dy[i] * u - y
        d = math.sqrt(ex * ex + ey * ey)
        s = seg_s0[i] + u * seg_len[i]
        if d < best_all or np.isnan(s_all):
            best_all, s_all = d, s
        if s >= progress - 0.5 and s <= progress + 3.0 and (d < best_ok or np.isnan(s_ok)):
            best_ok, s_ok = d, s
    return s_all if np.isnan(s_ok) else s_ok


@numba.njit(cache=True, nogil=True)
def _about_centre(returns, offset, half_length, half_width):  # pragma: no cover - compiled
    """Returns # [M, 2] (lidar frame) moved to the box centre by ``offset`` [2]: (the points
    # [M, 2], their squared distances # [M], the box's signed distance to each where it stands
    # [M]); ``Footprint.clearance`` at the zero pose and numpy's einsum, operation for operation."""
    n = len(returns)
    pts = np.empty((n, 2))
    sq = np.empty(n)
    clear = np.empty(n)
    c, s = 1.0, 0.0  # cos and sin of the zero yaw, kept in the formula so the arithmetic is the same
    for j in range(n):
        x, y = returns[j, 0] + offset[0], returns[j, 1] + offset[1]
        pts[j, 0], pts[j, 1] = x, y
        sq[j] = x * x + y * y
        dx, dy = x - 0.0, y - 0.0
        ex = abs(c * dx + s * dy) - half_length
        ey = abs((-s) * dx + c * dy) - half_width
        clear[j] = math.hypot(ex if ex >= 0.0 else 0.0, ey if ey >= 0.0 else 0.0) + min(ex if ex >= ey else ey, 0.0)
    return pts, sq, clear


@numba.njit(cache=True, nogil=True)
def _near_returns(pts, sq, clear, reach_sq):  # pragma: no cover - compiled
    """The points # [M, 2] whose squared distance ``sq`` # [M] is below ``reach_sq`` [m^2], in
    order # [K, 2], and the least of their ``clear`` # [M] (+inf without any)."""
    keep = np.flatnonzero(sq < reach_sq)
    out = np.empty((len(keep), 2))
    least = np.inf
    for i in range(len(keep)):
        j = keep[i]
        out[i, 0], out[i, 1] = pts[j, 0], pts[j, 1]
        least = min(least, clear[j])
    return out, least


@numba.njit(cache=True, nogil=True)
def _points_at(s_m, cum, seg_x, seg_y, seg_dx, seg_dy, seg_arc):  # pragma: no cover - compiled
    """``PathFollower._point_at`` per arc length ``s_m`` # [N] -> [N, 2]: the segment by bisection
    of the arc lengths at the waypoints ``cum`` # [k], the same arithmetic."""
    out = np.empty((len(s_m), 2))
    for i in range(len(s_m)):
        s = min(max(s_m[i], 0.0), cum[-1])
        k = min(max(np.searchsorted(cum, s, side="right") - 1, 0), len(cum) - 2)
        frac = (s - cum[k]) / seg_arc[k] if seg_arc[k] > 0 else 0.0
        out[i, 0], out[i, 1] = seg_x[k] + seg_dx[k] * frac, seg_y[k] + seg_dy[k] * frac
    return out


class PathFollower:
    """Follows a waypoint polyline; ``command(pose, obstacles_body)`` -> (cmd [3], reached).
    ``track(cmd, time_s)`` after each command sent keeps the estimate of the base's velocity (its
    command ramps) that the safety check starts from; ``blocked`` tells whether the check has
    found no clear motion for ``blocked_replan_s``."""

    def __init__(self, config: FollowerConfig, limits: VelocityLimits, footprint: Footprint | None = None):
        self.config = config
        self.limits = limits
        self.footprint = footprint or Footprint()
        self._turn_sign = 0.0  # direction of a turn towards a target behind, kept until it is done
        self._stopped = False  # the last check found no clear motion
        self._stopped_since_s: float | None = None
        self._now_s = 0.0
        self.base_twist = np.zeros(3)  # estimated velocity of the base [vx, vy, yaw rate]
        self._sent: tuple[list[float], float] | None = None  # last command sent, since when [s]
        self._accel = np.array([config.base_accel_m_s2, config.base_accel_m_s2, config.base_yaw_accel_rad_s2])  # [3]
        self._accel_list = self._accel.tolist()
        lim = limits
        # the checked motion: the hold, then the slowest stop from the limits
        self._horizon_s = config.safety_hold_s + max(max(lim.forward_m_s, lim.backward_m_s, lim.lateral_m_s) / config.base_accel_m_s2,
                                                     lim.yaw_rad_s / config.base_yaw_accel_rad_s2)
        # the checked motion's sampling does not change: step midpoints and, per midpoint, the
        # most each velocity component can have ramped towards the command / braked since the hold
        self._dt_s = self._horizon_s / config.safety_samples
        t = (np.arange(config.safety_samples) + 0.5) * self._dt_s  # [K]
        self._ramp_limit = self._accel * np.minimum(t, config.safety_hold_s)[:, None]  # [K, 3]
        self._brake = self._accel * np.maximum(t - config.safety_hold_s, 0.0)[:, None]  # [K, 3]
        self._returns: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None  # see _returns_about_centre
        self.desired_speed_mps = 0.0
        self.set_path(np.zeros((0, 2)))

    def set_path(self, waypoints_m: np.ndarray) -> None:
        w = np.atleast_2d(np.asarray(waypoints_m, dtype=float))
        if w.size and (w.ndim != 2 or w.shape[1] != 2 or not np.all(np.isfinite(w))):
            raise ValueError(f"waypoints_m must be a finite [k, 2] array, got shape {w.shape}")
        # drop consecutive duplicates
        if len(w) > 1:
            keep = np.concatenate([[True], np.linalg.norm(np.diff(w, axis=0), axis=1) > 1e-6])
            w = w[keep]
        w = self._drop_spikes(w)
        # leading waypoints right next to the start only make the robot zigzag: skip them
        while len(w) > 2 and np.linalg.norm(w[1] - w[0]) < 0.6:
            w = np.vstack([w[:1], w[2:]])
        self.path = w
        self._cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))]) if len(w) else np.zeros(1)
        self._progress_s = 0.0
        # per segment, fixed for the path (the projection and the look-ahead run every step)
        a, ab = w[:-1], np.diff(w, axis=0)  # [k-1, 2]
        self._seg_x, self._seg_y, self._seg_dx, self._seg_dy = a[:, 0], a[:, 1], ab[:, 0], ab[:, 1]
        self._seg_len2 = np.maximum(self._seg_dx * self._seg_dx + self._seg_dy * self._seg_dy, 1e-12)
        self._seg_s0, self._seg_len = self._cum[:-1], np.sqrt(self._seg_len2)
        self._seg_arc = np.diff(self._cum)  # [k-1] arc length of each segment (the cumulated one's differences)
        # the same as plain floats, for the handful of points looked up per step
        self._cum_list = self._cum.tolist()
        self._seg_lists = (a[:, 0].tolist(), a[:, 1].tolist(), ab[:, 0].tolist(), ab[:, 1].tolist(), np.diff(self._cum).tolist())

    def _drop_spikes(self, w: np.ndarray) -> np.ndarray:
        """Drop inner waypoints # [k, 2] where the path doubles back (turns by more than
        ``spike_turn_rad``) after or before a leg shorter than ``spike_length_m``: out and back
        costs two turns in place, which near walls the footprint check makes slow, for nothing."""
        cfg = self.config
        i = 1
        while i < len(w) - 1:
            a, b = w[i] - w[i - 1], w[i + 1] - w[i]
            la, lb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
            turn = abs(math.remainder(math.atan2(b[1], b[0]) - math.atan2(a[1], a[0]), 2 * math.pi))
            if min(la, lb) < cfg.spike_length_m and turn > cfg.spike_turn_rad:
                w = np.delete(w, i, axis=0)
                i = max(i - 1, 1)
            else:
                i += 1
        return w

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
        return _points_at(np.asarray(s_m, dtype=float).reshape(-1), self._cum, self._seg_x, self._seg_y, self._seg_dx, self._seg_dy,
                          self._seg_arc)

    def _point_at(self, s: float) -> tuple[float, float]:
        """The path point at arc length ``s`` [m] (clipped to the path), in plain floats."""
        cum = self._cum_list
        s = min(max(s, 0.0), cum[-1])
        k = min(max(bisect_right(cum, s) - 1, 0), len(cum) - 2)
        x, y, dx, dy, length = (c[k] for c in self._seg_lists)
        frac = (s - cum[k]) / length if length > 0 else 0.0
        return x + dx * frac, y + dy * frac

    def _project(self, xy: np.ndarray) -> float:
        """Arc length of the closest point on the path, never moving backwards by more than 0.5 m."""
        s = _closest_arc(float(xy[0]), float(xy[1]), self._seg_x, self._seg_y, self._seg_dx, self._seg_dy, self._seg_len2,
                         self._seg_s0, self._seg_len, self._progress_s)
        return max(self._progress_s, s)

    def track(self, cmd_sent: np.ndarray, time_s: float) -> None:
        """Record the command sent to the base at ``time_s`` [s]: the base's velocity estimate
        ramps towards the previous one over the time since, at the base's accelerations."""
        if self._sent is not None:
            prev, t0 = self._sent
            dt = max(time_s - t0, 0.0)
            # per component in plain floats: numpy's clip, operation for operation, without its call overhead
            (bx, by, bw), (px, py, pw), (ax, ay, aw) = self.base_twist.tolist(), prev, self._accel_list
            self.base_twist = np.array([bx + min(max(px - bx, -(ax * dt)), ax * dt), by + min(max(py - by, -(ay * dt)), ay * dt),
                                        bw + min(max(pw - bw, -(aw * dt)), aw * dt)])
        self._sent = (np.asarray(cmd_sent, dtype=float).tolist(), float(time_s))
        self._now_s = float(time_s)
        if not self._stopped:
            self._stopped_since_s = None
        elif self._stopped_since_s is None:
            self._stopped_since_s = float(time_s)

    @property
    def blocked(self) -> bool:
        """The safety check has found no clear motion at every step for ``blocked_replan_s``
        (a moment's stop while braking does not count): the plan needs replacing."""
        return self._stopped_since_s is not None and self._now_s - self._stopped_since_s >= self.config.blocked_replan_s

    def command(self, pose: np.ndarray, obstacles_body_m: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """Velocity command [vx, vy, yaw_rate] (body frame) towards the look-ahead point and whether
        the path end is reached. ``obstacles_body_m`` [M, 2]: recent lidar returns (lidar frame)."""
        cfg, lim = self.config, self.limits
        if len(self.path) == 0:
            return np.zeros(3), True
        xy, yaw = np.asarray(pose[:2], dtype=float), float(pose[2])
        end = self.path[-1]
        d = end - xy
        dist_end = math.sqrt(d.dot(d))  # np.linalg.norm's arithmetic (the same dot product), without its dispatch
        if dist_end < cfg.goal_tolerance_m:
            return np.zeros(3), True
        if len(self.path) == 1:
            target = end
        else:
            self._progress_s = self._project(xy)
            target = self._point_at(self._progress_s + cfg.lookahead_m)
            if self._progress_s >= self._cum_list[-1] - 1e-6:
                target = end
        heading = math.atan2(target[1] - xy[1], target[0] - xy[0])
        err = float(_wrap(heading - yaw))
        speed = min(cfg.cruise_speed_mps, lim.forward_m_s)
        speed *= min(1.0, max(dist_end / cfg.slow_radius_m, 0.25))
        if abs(err) > cfg.turn_in_place_rad:
            speed *= 0.15  # mostly turn; a little translation keeps the legs stepping
        # translate towards the target in the body frame (holonomic), turn to face it
        v = np.array([min(max(speed * math.cos(err), -lim.backward_m_s), lim.forward_m_s),
                      min(max(speed * math.sin(err), -lim.lateral_m_s), lim.lateral_m_s)])
        # a target behind: keep turning the way the turn started (the error's sign flips as it
        # passes 180 degrees; following it the robot jitters in place)
        if abs(err) <= cfg.turn_in_place_rad:
            self._turn_sign = 0.0
        elif self._turn_sign == 0.0:
            self._turn_sign = math.copysign(1.0, err)
        wz = min(max(cfg.yaw_gain * (self._turn_sign * abs(err) if self._turn_sign else err), -lim.yaw_rad_s), lim.yaw_rad_s)
        self.desired_speed_mps = math.sqrt(v.dot(v))  # before the safety check (stuck detection); np.linalg.norm's arithmetic
        cmd = self.safe_command(np.array([v[0], v[1], wz]), obstacles_body_m, either_way=self._turn_sign != 0.0)
        if self._turn_sign and cmd[2] * wz < 0:  # the other way was clear: go on that way
            self._turn_sign = -self._turn_sign
        return cmd, False

    def safe_command(self, cmd: np.ndarray, returns_m: np.ndarray | None, either_way: bool = False) -> np.ndarray:
        """``cmd`` [vx, vy, yaw_rate], or else the first of its variants (slower, sideways or forward
        only, stepping away from the nearest returns, turning in place; the same without the turn;
        stopping) whose footprint motion (the base ramping from ``base_twist`` to the command for
        ``safety_hold_s``, then braking to a stop) keeps ``safety_margin_m`` from every return in
        ``returns_m`` # [M, 2] (lidar frame), or, already closer, gets no closer (``either_way``:
        turning in place the other way is a variant too). When only the stop
        does, or none: the stop, or a motion that keeps more clearance than stopping, and
        the check counts towards ``blocked``."""
        cfg, fp = self.config, self.footprint
        cmd = np.asarray(cmd, dtype=float)
        current = self.base_twist
        self._stopped = False
        if returns_m is None or len(returns_m) == 0:
            return cmd
        pts, sq, c_start = self._returns_about_centre(returns_m)
        v_max = max(float(np.hypot(cmd[0], cmd[1])), float(np.hypot(current[0], current[1])), cfg.escape_speed_mps)
        reach = fp.circumradius_m + cfg.safety_margin_m + v_max * self._horizon_s
        pts, c0 = _near_returns(pts, sq, c_start, reach * reach)  # only returns the box can reach
        if len(pts) == 0:
            return cmd
        lower, ahead = self._motion_clearance(cmd[None], current, pts)
        if lower[0] >= cfg.safety_margin_m or ahead[0] >= c0 + 1e-3:
            return cmd
        cands = self._variants(cmd, pts, either_way)  # [C, 3]
        lower, ahead = self._motion_clearance(cands, current, pts)
        ok = np.flatnonzero((lower >= cfg.safety_margin_m) | (ahead >= c0 + 1e-3))
        if len(ok) and ok[0] < len(cands) - 1:
            return cands[ok[0]]
        self._stopped = True
        # the stop (the last variant) unless another motion keeps more clearance
        best = int(np.argmax(lower))
        return cands[-1] if lower[-1] >= lower[best] - 1e-9 else cands[best]

    def _returns_about_centre(self, returns_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(returns about the box centre # [M, 2], their squared distances # [M], the box's
        clearance to each where it stands # [M]), kept while the same returns array comes back
        (a scan lasts several control steps)."""
        r = self._returns
        if r is None or r[0] is not returns_m:
            fp = self.footprint
            r = self._returns = (returns_m, *_about_centre(np.ascontiguousarray(returns_m, dtype=float), fp.lidar_offset_m,
                                                            fp.half_length_m, fp.half_width_m))
        return r[1], r[2], r[3]

    def _motion_clearance(self, twists: np.ndarray, current: np.ndarray, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The footprint's clearance [C] along each of the robot's motions (body frame now) commanded
        each twist # [C, 3] for ``safety_hold_s``, then zero, each velocity component ramping at
        the base's acceleration from ``current`` [3] until it stops, sampled ``safety_samples``
        times (midpoint integration), against the points # [M, 2] (centre frame)."""
        fp = self.footprint
        u, phi, mid = _motion_velocities(np.ascontiguousarray(twists, dtype=float), np.asarray(current, dtype=float),
                                         self._ramp_limit, self._brake, self._dt_s)
        return _motion_clearances(u, phi, np.cos(mid), np.sin(mid), np.cos(phi), np.sin(phi), self._dt_s, fp.circumradius_m,
                                  points_m, fp.half_length_m, fp.half_width_m)

    def _variants(self, cmd: np.ndarray, pts: np.ndarray, either_way: bool) -> np.ndarray:
        """Fallback twists for ``cmd`` # [C, 3] in order of preference: keep the turn with a slower,
        sideways-only, forward-only, forward-and-sidestepping, sidestepping (to line up with a door
        instead of pushing a corner; first to the side away from the returns), away-stepping or
        no translation (and with ``either_way`` turning in place the other way); then the same
        translations without the turn; stop."""
        v, wz = cmd[:2], cmd[2]
        w = pts / np.maximum(np.einsum("ij,ij->i", pts, pts), 1e-6)[:, None]  # [M, 2] nearer returns weigh more
        away = -w.sum(axis=0)
        e = self.config.escape_speed_mps
        away *= e / max(float(np.linalg.norm(away)), 1e-9)
        side = e if away[1] >= 0 else -e
        moves = np.array([0.6 * v, 0.3 * v, [0.0, v[1]], [0.0, 0.5 * v[1]], [0.5 * v[0], 0.0],
                          [0.5 * v[0], side], [0.5 * v[0], -side], [0.0, side], [0.0, -side], away, [0.0, 0.0]])  # [11, 2]
        with_turn = np.column_stack([moves, np.full(len(moves), wz)])
        if either_way:
            with_turn = np.vstack([with_turn, [0.0, 0.0, -wz]])
        without = np.column_stack([np.vstack([v[None], moves[:-1]]), np.zeros(len(moves))])
        cands = np.vstack([with_turn, without]) if wz != 0.0 else without
        # motions too slow to get anywhere would pass as "clear" and hold the robot in place
        moving = (np.hypot(cands[:, 0], cands[:, 1]) >= _MIN_SPEED_MPS) | (np.abs(cands[:, 2]) >= _MIN_YAW_RATE_RAD_S)
        return np.vstack([cands[moving], np.zeros((1, 3))])  # the stop only last
