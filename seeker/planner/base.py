"""Planner configuration, the planning context and the plan a planner returns."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from seeker.belief.base import LocalRoadmap, SignalModel
from seeker.world.belief import WorldBelief


class PlannerConfig(BaseModel):
    """Parameters of the hierarchical planner, its baselines and the re-planning loop."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    beta: float = Field(3.0, ge=0, description="UCB weight on the variance: mu + beta * sigma^2 (paper: 3)")
    gamma: float = Field(0.9, gt=0, le=1, description="local reward discount per lattice step")
    horizon_steps: int = Field(8, ge=1, le=40, description="local receding horizon t_l in lattice steps")
    beam_width: int = Field(8, ge=1, le=200, description="beam search width of the local tree search")
    xi: float = Field(0.01, ge=0, description="EI exploration term (model units)")
    front_loading_tau_s: float = Field(60.0, gt=0, description="front-loading F(t) = exp(-t / tau) [s]")
    time_budget_s: float = Field(600.0, gt=0, description="mission time budget T [s] (keep equal to mission.time_budget_s; the paper scenarios use 600 s); frontiers beyond the remaining time are not planned")
    max_frontiers: int = Field(12, ge=1, le=100, description="frontier candidates kept for the orienteering search")
    selection_hysteresis: float = Field(0.25, ge=0, description="the other policy must beat the active one by this fraction")
    min_policy_dwell_s: float = Field(6.0, ge=0, description="a newly selected policy is kept at least this long [s]")
    commit_timeout_factor: float = Field(2.5, gt=0, description="a committed frontier is dropped after this x its expected arrival time (at least 15 s)")
    replan_hz: float = Field(1.0, gt=0, le=20, description="periodic re-planning rate [Hz]")
    min_replan_interval_s: float = Field(0.3, ge=0, description="event-triggered replans are at least this far apart [s]")
    cpu_factor: float = Field(1.0, ge=0, description="planning CPU time x cpu_factor = sim delay before a plan is active")
    latency: Literal["measured", "zero"] = Field("measured", description="charge the replan's measured CPU time (process time), or none (deterministic)")
    lawnmower_lane_spacing_m: float = Field(4.0, gt=0.2, description="lawnmower lane spacing [m]")
    gradient_weight: float = Field(0.0, ge=0, description="local reward per unit of predicted climb along the SNR gradient fitted to recent measurements (model units; 0 disables). It shapes the local search only (not the selection utility). Off by default: 3.0 helped in one garage seed each but missed the open-room test")
    exploit_threshold: float = Field(1.25, description="exploitation phase once the incumbent (best posterior mean at measured places, model units; 1.25 = 52.5 dB with the default SNR scale, above the 40-48 dB that multi-bounce paths carry 25-30 m from the source in the packaged garages) reaches this: frontier EI is weighted by exp(-d / exploit_radius_m), d = distance from the best measured place, and the local search gets the gradient term at exploit_gradient_weight. Why: a strong signal means the source is near (path loss), so far frontiers, whose large prior variance gives them EI, are unlikely to hold the maximum")
    exploit_patience_s: float = Field(0.0, ge=0, description="hierarchical planner (off by default, ablation_exploit_patience): an exploitation phase whose incumbent has not risen by exploit_margin for this long ends, and the next one needs an incumbent exploit_margin above the stale one (a bright spot far from the source, e.g. multi-bounce energy or leakage through a wall, would otherwise hold the robot for the rest of the mission: planar garage_b seed 1 reached the source with 90 s; but legged garage_a seed 1 left the storage-room door for far frontiers with it); 0 disables [s]")
    exploit_margin: float = Field(0.1, gt=0, description="model units (0.1 = 5 dB with the default SNR scale): the rise that counts as progress, and the lift of the threshold after a stale exploitation phase")
    exploit_radius_m: float = Field(10.0, gt=0, description="exploitation phase: frontier EI weight length scale around the best measured place [m]")
    exploit_unmeasured_m: float = Field(2.0, ge=0, description="exploitation phase: known-free global roadmap nodes at least this far from every measurement are global targets too, like frontiers (a room seen by the lidar through its door has no frontier left but has not been measured); 0 disables [m]")
    exploit_gradient_weight: float = Field(2.0, ge=0, description="exploitation phase: gradient term weight of the local search (see gradient_weight)")
    goal_reached_m: float = Field(0.6, gt=0, description="a plan's end counts as reached within this distance [m]")
    policies: Literal["both", "local", "global"] = Field("both", description="hierarchical planner: which policies compete (both, or an ablation with only the local UCB policy or only the global EI policy)")


STAGES = ("occupancy", "roadmap", "belief", "local_plan", "global_plan", "follower")


class StageTimes:
    """Wall time of the seeker's stages (``STAGES``), one sample per timed call [s]. Stages nest:
    an inner stage's time is not counted in the outer one (samples are exclusive times)."""

    def __init__(self) -> None:
        self.samples_s: dict[str, list[float]] = {k: [] for k in STAGES}
        self._total_s = dict.fromkeys(STAGES, 0.0)
        self._open: list[list[float]] = []  # per open stage: [exclusive time so far, resumed at]

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the body of a ``with`` block as one call of stage ``name`` (KeyError if unknown)."""
        samples = self.samples_s[name]
        now = time.perf_counter()
        if self._open:
            outer = self._open[-1]
            outer[0] += now - outer[1]
        entry = [0.0, now]
        self._open.append(entry)
        try:
            yield
        finally:
            now = time.perf_counter()
            entry[0] += now - entry[1]
            self._open.pop()
            samples.append(entry[0])
            self._total_s[name] += entry[0]
            if self._open:
                self._open[-1][1] = now

    def totals_s(self) -> dict[str, float]:
        """Total wall time per stage [s]."""
        return dict(self._total_s)


@dataclass
class PlanContext:
    """Everything a planner may use at one planning instant."""

    time_s: float
    pose: np.ndarray  # [3] x, y, yaw
    world: WorldBelief
    model: SignalModel
    local: LocalRoadmap | None
    incumbent: float  # max posterior mean at measured places (model units); -inf if none
    time_remaining_s: float
    rng: np.random.Generator
    gradient: np.ndarray | None = None  # [2] fitted SNR gradient (model units per m), if any
    best_xy: np.ndarray | None = None  # [2] measured place with the incumbent value, if any
    measured_xy: np.ndarray | None = None  # [m, 2] places with an SNR measurement so far, if known
    active_policy: str | None = None
    timer: StageTimes | None = None  # where a planner that splits its work (local / global) times it


@dataclass
class Plan:
    """A plan: waypoints [k, 2] from the robot position, the policy that made it and its value."""

    policy: str
    waypoints_m: np.ndarray  # [k, 2]
    utility: float = 0.0
    p_success: float = 1.0
    targets_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # [t, 2] frontier sequence
    info: dict = field(default_factory=dict)

    @property
    def value(self) -> float:
        """Selection value P(success) * utility."""
        return self.p_success * self.utility


def exploiting(ctx: PlanContext, cfg: PlannerConfig) -> bool:
    """Exploitation phase: the incumbent has reached ``cfg.exploit_threshold``."""
    return bool(np.isfinite(ctx.incumbent) and ctx.incumbent >= cfg.exploit_threshold)
