"""The Seeker agent: sensor readings in, body-frame velocity commands out.

Each ``act`` integrates the lidar scan into the world belief, adds a fresh finite SNR sample to the
signal belief, (re)plans at ``planner.replan_hz`` and on events (plan finished, plan blocked by a
newly seen obstacle, stuck), and follows the active plan. Compute time counts: a plan computed at
sim time t becomes active at t + cpu_time * cpu_factor (``latency="measured"``; the process CPU
time of the replan, so a machine loaded by other jobs does not slow the robot down, while the
planning work itself counts in full); meanwhile the robot follows the previous plan, and no new
plan starts before that. With measured latency, runs are reproducible only up to timing jitter; ``latency="zero"`` activates plans at once and makes
runs exactly deterministic for a given seed.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Mapping
from typing import Any

import numba
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from seeker.belief.arrays import GrowableColumns
from seeker.belief.base import BeliefInputError, LocalRoadmap, SignalModel, SnrScale
from seeker.belief.config import ModelName
from seeker.planner.base import Plan, PlanContext, PlannerConfig, StageTimes
from seeker.planner.follower import FollowerConfig, PathFollower, VelocityLimits
from seeker.planner.planners import PlannerName, make_planner
from seeker.readings import Readings
from seeker.world.belief import WorldBelief, WorldConfig
from seeker.world.footprint import Footprint

TELEMETRY_GLOBAL_NODES = 400  # global-node dots in the telemetry (video overlay): beyond that, every k-th
_BLOCK_CHECK_M = np.arange(0.0, 4.0, 0.5)  # [8] arc lengths ahead of the progress the blocked check samples [m]
_OBSTACLE_MAX_ABS_DZ = 0.26  # returns of rays steeper than this (direction z; floor, ceiling) are no obstacles to the follower


@numba.njit(cache=True, nogil=True)
def _scan_returns(ranges, hit, directions, max_abs_dz):  # pragma: no cover - compiled
    """(rays with a finite range, the returns # [K, 2] (lidar frame) of the rays with a finite range,
    a hit and a direction's |z| below ``max_abs_dz``: direction x, y times the range) of a scan
    # [n], [n], [n, 3]."""
    n_finite, n_use = 0, 0
    out = np.empty((len(ranges), 2))
    for k in range(len(ranges)):
        r = ranges[k]
        if math.isfinite(r):
            n_finite += 1
            if hit[k] and abs(directions[k, 2]) < max_abs_dz:
                out[n_use, 0], out[n_use, 1] = directions[k, 0] * r, directions[k, 1] * r
                n_use += 1
    return n_finite, out[:n_use].copy()


def top_k_desc(v: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` largest of ``v`` [m], largest first, equal values by index: equal to
    ``np.argsort(-v, kind="stable")[:k]`` in O(m) (a partition, then a sort of the few kept)."""
    if k < len(v):
        kth = -np.partition(-v, k - 1)[k - 1]  # the k-th largest value
        keep = np.flatnonzero(v >= kth)  # [>= k] every value tied with it too, in index order
    else:
        keep = np.arange(len(v))
    return keep[np.argsort(-v[keep], kind="stable")[:k]]


class SeekerConfig(BaseModel):
    """Everything the seeker needs: signal model, planner, world belief, follower, SNR scale."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    model: ModelName = Field(ModelName.fg, description="signal belief model (seeker.belief.make_model)")
    model_params: dict[str, Any] = Field(default_factory=dict, description="keyword parameters of the model")
    planner: PlannerName = Field(PlannerName.hierarchical, description="planner (seeker.planner.make_planner)")
    planner_params: PlannerConfig = Field(default_factory=PlannerConfig, description="planner parameters")
    world: WorldConfig = Field(default_factory=WorldConfig, description="world (traversability) belief parameters")
    follower: FollowerConfig = Field(default_factory=FollowerConfig, description="path follower parameters")
    snr_min_db: float = Field(-10.0, description="SNR mapped to model value 0 [dB]")
    snr_max_db: float = Field(40.0, description="SNR mapped to model value 1 [dB]")
    stuck_time_s: float = Field(4.0, gt=0, description="no progress for this long while commanding motion = stuck [s]")
    stuck_distance_m: float = Field(0.3, gt=0, description="progress below this distance over stuck_time_s counts as none [m]")
    backoff_time_s: float = Field(1.5, ge=0, description="back off for this long after getting stuck [s]")
    backoff_speed_mps: float = Field(0.3, gt=0, description="back-off speed [m/s]")
    incumbent_places: int = Field(20, ge=1, description="measured places (highest SNR) used for the EI incumbent")
    gradient_window_m: float = Field(6.0, gt=0, description="radius of recent measurements used to fit the SNR gradient [m]")


class Seeker:
    """The agent. ``reset(readings)`` then ``act(readings) -> [vx, vy, yaw_rate]`` each control step."""

    def __init__(self, config: SeekerConfig | None = None, limits: VelocityLimits | None = None,
                 seed: int | np.random.Generator = 0, model: SignalModel | None = None):
        """``limits``: the robot's command limits (default ``VelocityLimits()``); ``model``
        overrides ``config.model`` (tests, or a caller-built model)."""
        self.config = config or SeekerConfig()
        self.limits = limits if limits is not None else VelocityLimits()
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.scale = SnrScale(self.config.snr_min_db, self.config.snr_max_db)
        self._model_override = model
        self.model: SignalModel | None = None
        self.world: WorldBelief | None = None
        self.planner = make_planner(self.config.planner, self.config.planner_params)
        self.follower = PathFollower(self.config.follower, self.limits, Footprint(self.config.world.footprint))

    # ---- lifecycle ------------------------------------------------------------------------------
    def reset(self, readings: Readings | Mapping) -> None:
        """Start a mission at the current readings (new model, map centred on the pose)."""
        r = readings if isinstance(readings, Readings) else Readings.from_observation(readings)
        if self._model_override is not None:
            self.model = self._model_override
        else:
            from seeker.belief import make_model  # D's package; imported late so tests can stub it

            self.model = make_model(self.config.model, **self.config.model_params)
        self.world = WorldBelief(self.config.world, r.pose[:2])
        self.planner = make_planner(self.config.planner, self.config.planner_params)
        self.follower = PathFollower(self.config.follower, self.limits, Footprint(self.config.world.footprint))
        self.t0 = r.time_s
        self.active: Plan | None = None
        self.pending: Plan | None = None
        self.pending_at_s = -math.inf
        self.busy_until_s = -math.inf
        self.last_plan_s = -math.inf
        self.counters = {"snr_skipped": 0, "snr_used": 0, "lidar_dropouts": 0, "lidar_invalid_rays": 0, "scans": 0,
                         "plans": 0, "replans_event": 0, "stuck": 0, "blocked": 0, "no_plan": 0}
        self.model_time_s = 0.0
        self.planner_time_s = 0.0
        self.planner_cpu_s = 0.0
        self.last_plan_wall_s = 0.0
        self.last_plan_cpu_s = 0.0
        self._last_local: LocalRoadmap | None = None
        self._meas = GrowableColumns({"xy": (2,), "v": ()})  # the SNR measurements used (position, model value)
        self._hist: deque = deque()
        self._hist_moving = 0  # entries of _hist commanding motion
        self.timer = StageTimes()
        self._backoff_until = -math.inf
        self._backoff_dir = np.zeros(2)
        self._obstacles_body = np.zeros((0, 2))
        self._last_cmd = np.zeros(3)
        self._ingest(r)

    # ---- sensing --------------------------------------------------------------------------------
    def _ingest(self, r: Readings) -> None:
        if r.lidar_fresh:
            n_finite, returns = _scan_returns(r.lidar_ranges_m, r.lidar_hit, r.lidar_directions, _OBSTACLE_MAX_ABS_DZ)
            if n_finite == 0:
                self.counters["lidar_dropouts"] += 1
            else:
                self.counters["scans"] += 1
                with self.timer.stage("occupancy"):
                    self.world.integrate(r.pose, r.lidar_ranges_m, r.lidar_hit, r.lidar_directions, update_roadmap=False)
                self.counters["lidar_invalid_rays"] = self.world.grid.n_invalid_rays
                self._obstacles_body = returns
        if r.snr_fresh:
            if not math.isfinite(r.snr_db):
                self.counters["snr_skipped"] += 1
            else:
                v = float(self.scale.to_model(r.snr_db))
                t = time.perf_counter()
                with self.timer.stage("belief"):
                    try:
                        self.model.add_measurement(np.asarray(r.pose[:2], dtype=float), v, float(r.time_s))
                        self.counters["snr_used"] += 1
                        i = self._meas.append()
                        self._meas["xy"][i], self._meas["v"][i] = r.pose[:2], v
                    except BeliefInputError:
                        self.counters["snr_skipped"] += 1
                self.model_time_s += time.perf_counter() - t

    # ---- planning helpers -----------------------------------------------------------------------
    @property
    def _meas_xy(self) -> np.ndarray:
        """Positions of the measurements used so far # [m, 2] (a view: do not write)."""
        return self._meas["xy"][: self._meas.n]

    @property
    def _meas_v(self) -> np.ndarray:
        """Their model values # [m] (a view)."""
        return self._meas["v"][: self._meas.n]

    def _incumbent(self) -> tuple[float, np.ndarray | None]:
        """(max posterior mean over the ``incumbent_places`` best measured places, that place)."""
        if not self._meas.n:
            return -math.inf, None
        idx = top_k_desc(self._meas_v, self.config.incumbent_places)
        xy = self._meas_xy[idx]
        p = self.model.predict(xy)
        j = int(np.argmax(p.mean))
        return float(p.mean[j]), xy[j].copy()

    def _gradient(self, xy: np.ndarray) -> np.ndarray | None:
        """Least-squares plane fit of recent measurements within ``gradient_window_m``: [2] slope."""
        if self._meas.n < 8:
            return None
        P = self._meas_xy[-400:]
        v = self._meas_v[-400:]
        near = np.linalg.norm(P - xy, axis=1) < self.config.gradient_window_m
        if near.sum() < 8:
            return None
        A = np.column_stack([P[near] - xy, np.ones(near.sum())])
        if np.linalg.matrix_rank(A) < 3:
            return None
        coef, *_ = np.linalg.lstsq(A, v[near], rcond=None)
        return coef[:2]

    def _replan(self, r: Readings) -> None:
        cfg = self.config.planner_params
        t_wall, t_cpu = time.perf_counter(), time.process_time()
        timer = self.timer
        with timer.stage("roadmap"):
            self.world.sync()  # roadmap update counts as planning time
        with timer.stage("local_plan"):
            local = self.world.local_roadmap(r.pose[:2])
        with timer.stage("belief"):
            self.model.set_local_roadmap(local, robot_m=r.pose[:2])
            incumbent, best_xy = self._incumbent()
            want_grad = cfg.gradient_weight > 0 or (cfg.exploit_gradient_weight > 0 and incumbent >= cfg.exploit_threshold)
            gradient = self._gradient(r.pose[:2]) if want_grad else None
        ctx = PlanContext(
            time_s=r.time_s, pose=np.asarray(r.pose, dtype=float), world=self.world, model=self.model, local=local,
            incumbent=incumbent, time_remaining_s=max(cfg.time_budget_s - (r.time_s - self.t0), 0.0),
            rng=self.rng, gradient=gradient,
            active_policy=self.active.policy if self.active is not None else None, best_xy=best_xy,
            measured_xy=self._meas_xy.copy() if self._meas.n else None, timer=timer,
        )
        with timer.stage(self.planner.stage):
            plan = self.planner.plan(ctx)
        wall = time.perf_counter() - t_wall
        cpu = time.process_time() - t_cpu
        self.last_plan_wall_s = wall
        self.last_plan_cpu_s = cpu
        self.planner_time_s += wall
        self.planner_cpu_s += cpu
        self.counters["plans"] += 1
        self.last_plan_s = r.time_s
        self._last_local = local
        if plan is None:
            self.counters["no_plan"] += 1
        delay = 0.0 if cfg.latency == "zero" else cpu * cfg.cpu_factor
        self.pending, self.pending_at_s = plan, r.time_s + delay
        self.busy_until_s = r.time_s + delay
        if delay <= 0.0:
            self._activate()

    def _activate(self) -> None:
        self.active, self.pending = self.pending, None
        self.follower.set_path(self.active.waypoints_m if self.active is not None else np.zeros((0, 2)))

    def _plan_blocked(self, xy: np.ndarray) -> bool:
        """The next few metres of the active path cross a (newly seen) obstacle margin."""
        p = self.follower.path
        if self.active is None or len(p) < 2:
            return False
        ahead = self.follower.points_at(self.follower.progress_m + _BLOCK_CHECK_M)  # [8, 2]
        pts = np.concatenate((xy[None], ahead))  # [9, 2]
        clear = self.world.grid.segment_clear(pts[:-1], ahead, skip_start_m=0.0)
        # the robot itself may stand in the margin: ignore the first robot radius
        d = ahead - xy
        d_from_robot = np.sqrt((d * d).sum(axis=1))  # np.linalg.norm(d, axis=1)'s arithmetic, without its dispatch
        return bool((~clear & (d_from_robot > self.config.world.grid.robot_radius_m + 0.3)).any())

    def _stuck(self, t: float, xy: np.ndarray) -> bool:
        cfg = self.config
        # desired (pre-safety) speed: a robot held back by the safety check is stuck too
        v = self._last_cmd[:2]
        # norms as np.linalg.norm computes them (the same dot product), without its dispatch
        want = max(math.sqrt(v.dot(v)), self.follower.desired_speed_mps if self.active is not None else 0.0)
        self._hist.append((t, xy.copy(), want))
        self._hist_moving += want > 0.1
        while self._hist and self._hist[0][0] < t - cfg.stuck_time_s:
            self._hist_moving -= self._hist.popleft()[2] > 0.1
        if len(self._hist) < 3 or t - self._hist[0][0] < 0.9 * cfg.stuck_time_s:
            return False
        if not self._hist_moving / len(self._hist) > 0.7:
            return False
        p0 = self._hist[0][1]
        # a robot that got away from where it was stuck_time_s ago is not stuck (the common case:
        # one distance instead of the whole window's spread)
        d = xy - p0
        if not math.sqrt(d.dot(d)) < cfg.stuck_distance_m:
            return False
        return bool(max(np.linalg.norm(p - p0) for _, p, _ in self._hist) < cfg.stuck_distance_m)

    # ---- control --------------------------------------------------------------------------------
    def act(self, readings: Readings | Mapping) -> np.ndarray:
        """Body-frame command [vx m/s, vy m/s, yaw_rate rad/s] for this control step."""
        if self.world is None:
            raise RuntimeError("Seeker.act called before reset")
        r = readings if isinstance(readings, Readings) else Readings.from_observation(readings)
        self._ingest(r)
        # the control logic is the follower's stage; the replans inside it time their own stages
        with self.timer.stage("follower"):
            cmd = self._control(r)
            self.follower.track(cmd, r.time_s)
        return cmd

    def _control(self, r: Readings) -> np.ndarray:
        t, xy = float(r.time_s), np.asarray(r.pose[:2], dtype=float)
        cfg = self.config.planner_params
        if self.pending is not None and t >= self.pending_at_s:
            self._activate()
        # back-off after getting stuck
        if t < self._backoff_until:
            return self._emit(self._backoff_cmd(r))
        if self._stuck(t, xy):
            self.counters["stuck"] += 1
            target = self.active.targets_m[-1] if self.active is not None and len(self.active.targets_m) else xy
            self.world.roadmap.block_near(target)
            self._backoff_until = t + self.config.backoff_time_s
            self._backoff_dir = self._away_direction(r)
            self._hist.clear()
            self._hist_moving = 0
            self.active = None
            self.follower.set_path(np.zeros((0, 2)))
            self.busy_until_s = -math.inf
            return self._emit(self._backoff_cmd(r))
        idle = t >= self.busy_until_s
        due = t - self.last_plan_s >= 1.0 / cfg.replan_hz
        event = False
        if idle and not due and t - self.last_plan_s >= cfg.min_replan_interval_s:
            if self.active is None or self.follower.remaining_m < cfg.goal_reached_m:
                event = True
            elif self.follower.blocked or self._plan_blocked(xy):
                self.counters["blocked"] += 1
                event = True
        if idle and (due or event):
            self.counters["replans_event"] += int(event and not due)
            self._replan(r)
        cmd, _reached = self.follower.command(r.pose, self._obstacles_body)
        if self.active is None and not cmd.any():
            cmd = np.array([0.0, 0.0, 0.5 * self.limits.yaw_rad_s])  # look around while waiting for a plan
        return self._emit(cmd)

    def _away_direction(self, r: Readings) -> np.ndarray:
        pts = self._obstacles_body
        if len(pts) == 0:
            return np.array([-1.0, 0.0])
        near = pts[np.linalg.norm(pts, axis=1) < 1.5]
        if len(near) == 0:
            near = pts[[np.argmin(np.linalg.norm(pts, axis=1))]]
        w = near / np.maximum(np.linalg.norm(near, axis=1, keepdims=True), 1e-6) ** 2
        d = -w.sum(axis=0)
        n = np.linalg.norm(d)
        return d / n if n > 1e-9 else np.array([-1.0, 0.0])

    def _backoff_cmd(self, r: Readings) -> np.ndarray:
        v = self.config.backoff_speed_mps * self._backoff_dir
        v[0] = np.clip(v[0], -self.limits.backward_m_s, self.limits.forward_m_s)
        v[1] = np.clip(v[1], -self.limits.lateral_m_s, self.limits.lateral_m_s)
        v = self.follower.safe_command(np.array([v[0], v[1], 0.0]), self._obstacles_body)
        return np.array([v[0], v[1], 0.0])

    def _emit(self, cmd: np.ndarray) -> np.ndarray:
        lim = self.limits
        out = np.array([
            min(max(float(cmd[0]), -lim.backward_m_s), lim.forward_m_s),
            min(max(float(cmd[1]), -lim.lateral_m_s), lim.lateral_m_s),
            min(max(float(cmd[2]), -lim.yaw_rad_s), lim.yaw_rad_s),
        ])
        self._last_cmd = out
        return out

    # ---- telemetry ------------------------------------------------------------------------------
    @property
    def started(self) -> bool:
        """Whether ``reset`` has been called (a mission is under way)."""
        return self.world is not None

    @property
    def policy(self) -> str:
        """The active plan's policy ("local", "global", a baseline's name), "none" without a plan."""
        return self.active.policy if self.active is not None else "none"

    @property
    def n_measurements(self) -> int:
        """SNR measurements added to the belief since ``reset``."""
        return self.counters["snr_used"]

    def telemetry(self) -> dict:
        """Plain dict for metrics and recordings (numpy arrays, floats, ints, strings)."""
        active = self.active
        local = self._last_local
        out = {
            "policy": self.policy,
            "plan_waypoints_m": active.waypoints_m.copy() if active is not None else np.zeros((0, 2)),  # [k, 2]
            "plan_targets_m": active.targets_m.copy() if active is not None else np.zeros((0, 2)),
            "plan_value": active.value if active is not None else 0.0,
            "frontiers_m": self.world.roadmap.frontier_positions() if self.world is not None else np.zeros((0, 2)),  # [f, 2]
            "model_time_s": self.model_time_s,
            "planner_time_s": self.planner_time_s,
            "planner_cpu_s": self.planner_cpu_s,  # process time: what other jobs on the machine do not inflate
            "last_plan_wall_s": self.last_plan_wall_s,
            "last_plan_cpu_s": self.last_plan_cpu_s,
            "n_measurements": self.counters["snr_used"],
            "counters": dict(self.counters),
            "stage_time_s": self.timer.totals_s(),  # wall time per seeker stage (seeker.planner.base.STAGES)
        }
        if local is not None and self.model is not None:
            try:
                p = self.model.predict_local()
                out["local_nodes_m"] = local.positions_m.copy()  # [n, 2]
                out["local_mean"] = self.scale.to_db(p.mean)  # [n] dB
                out["local_var"] = self.scale.var_to_db2(p.var)  # [n] dB^2
            except Exception:  # noqa: BLE001 - telemetry must never break control
                pass
        if self._meas.n and self.model is not None:
            try:
                # the measured places (the global nodes), thinned to at most ~TELEMETRY_GLOBAL_NODES dots for the video
                xy = self._meas_xy[:: max(1, self._meas.n // TELEMETRY_GLOBAL_NODES)].copy()  # [g, 2]
                out["global_nodes_m"] = xy
                out["global_mean"] = self.scale.to_db(self.model.predict(xy).mean)  # [g] dB
            except Exception:  # noqa: BLE001 - telemetry must never break control
                pass
        if self.model is not None:
            stats = self.model.stats
            out["model_stats"] = {"n_measurements": stats.n_measurements, "n_nodes": stats.n_nodes, "solves": stats.solves,
                                  "cache_hits": stats.cache_hits, "cache_misses": stats.cache_misses,
                                  "predict_time_s": stats.predict_time_s, "update_time_s": stats.update_time_s,
                                  "roadmap_time_s": stats.roadmap_time_s}
        return out
