"""Planners selectable by name: ``hierarchical`` (default), ``greedy``, ``frontier``, ``lawnmower``.

Every planner maps a ``PlanContext`` to a ``Plan`` (or None: nothing to do) and works with any
signal model. Selection in ``hierarchical``: argmax over {local, global} of P(success) * utility,
where P(success) is the product over the path's cells of (1 - risk) (see
``WorldBelief.path_success_probability``) and both utilities are in one currency: the sum over the
places a plan visits of F(t_arrival) * EI (same F, EI, incumbent and xi); the local policy is
*optimised* with discounted UCB and only *scored* this way. A hysteresis keeps the active policy
unless the other beats it by ``selection_hysteresis``.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from seeker.planner.acquisition import ucb
from seeker.planner.base import Plan, PlanContext, PlannerConfig, StageTimes
from seeker.planner.global_policy import plan_global, plan_nearest_frontier, plan_to_point
from seeker.planner.local import lattice_start, plan_local


def select_plan(candidates: list[Plan | None], active_policy: str | None, hysteresis: float) -> Plan | None:
    """argmax P(success) * utility, preferring ``active_policy`` unless beaten by the hysteresis."""
    plans = [p for p in candidates if p is not None]
    if not plans:
        return None
    best = max(plans, key=lambda p: p.value)
    if active_policy is not None:
        act = [p for p in plans if p.policy == active_policy]
        if act and act[0] is not best and best.value <= (1.0 + hysteresis) * act[0].value:
            return act[0]
    return best


class Planner:
    """Base class: ``plan(ctx) -> Plan | None``; ``name`` is the registry name, ``stage`` the
    timing stage (``seeker.planner.base.STAGES``) a plan counts to, less what the planner times
    as other stages in ``ctx.timer``."""

    name = "base"
    stage = "global_plan"

    def __init__(self, config: PlannerConfig):
        self.config = config

    def plan(self, ctx: PlanContext) -> Plan | None:  # pragma: no cover - abstract
        raise NotImplementedError


class HierarchicalPlanner(Planner):
    """Local UCB receding horizon + global EI frontier orienteering, with risk-aware selection.

    Commitment: once a global plan is chosen, its first frontier stays the global policy's first
    target (the rest of the sequence is re-optimised) until it is reached, stops being a frontier,
    becomes unreachable, or ``commit_timeout_factor`` x its expected arrival time has passed. Without
    it the robot dithers between frontiers of similar value as the belief changes.

    Exploitation patience: an exploitation phase (incumbent above ``exploit_threshold``) whose
    incumbent has not risen by ``exploit_margin`` within ``exploit_patience_s`` ends, and the next
    one needs an incumbent ``exploit_margin`` above the stale one. A bright spot far from the
    source (multi-bounce energy, leakage through a wall) held the robot for the rest of a mission
    without it (planar garage_b, seed 1: 55 dB 25-30 m from the source, 450 s spent around it);
    with it, a legged robot that needed minutes to find a door next to the source gave up on it
    (garage_a, seed 1), so it is off by default until ``ablation_exploit_patience`` settles it."""

    name = "hierarchical"

    def __init__(self, config: PlannerConfig):
        super().__init__(config)
        self._commit: dict | None = None
        self._policy: str | None = None
        self._since = -np.inf
        # exploitation patience: (sim time, incumbent) when the current phase started or last
        # rose by exploit_margin (None: not exploiting), and the threshold lifted after a stale phase
        self._phase: tuple[float, float] | None = None
        self._floor = -np.inf
        self._lifted = config

    def exploitation_config(self, ctx: PlanContext) -> PlannerConfig:
        """The config for this replan: ``exploit_threshold`` lifted ``exploit_margin`` above the
        incumbent of an exploitation phase that made no progress for ``exploit_patience_s``."""
        c = self.config
        if c.exploit_patience_s <= 0 or not np.isfinite(ctx.incumbent):
            return c
        if ctx.incumbent < max(c.exploit_threshold, self._floor):
            self._phase = None
        elif self._phase is None or ctx.incumbent >= self._phase[1] + c.exploit_margin - 1e-9:
            self._phase = (ctx.time_s, ctx.incumbent)
        elif ctx.time_s - self._phase[0] > c.exploit_patience_s:
            self._floor, self._phase = ctx.incumbent + c.exploit_margin, None
            self._lifted = c.model_copy(update={"exploit_threshold": self._floor})
        return self._lifted if self._floor > c.exploit_threshold else c

    def _commit_target(self, ctx: PlanContext) -> np.ndarray | None:
        c = self._commit
        if c is None:
            return None
        expired = ctx.time_s - c["t0"] > max(15.0, self.config.commit_timeout_factor * c["eta_s"])
        reached = np.linalg.norm(ctx.pose[:2] - c["target"]) < 1.5
        if expired or reached or ctx.active_policy != "global":
            self._commit = None
            return None
        return c["target"]

    def plan(self, ctx: PlanContext) -> Plan | None:
        timer = ctx.timer or StageTimes()
        local = glob = commit = None
        cfg = self.exploitation_config(ctx)
        if self.config.policies != "global":
            with timer.stage("local_plan"):
                local = plan_local(ctx, cfg, "local")
        if self.config.policies != "local":
            with timer.stage("global_plan"):
                commit = self._commit_target(ctx)
                glob = plan_global(ctx, cfg, "global", commit_m=commit)
        chosen = select_plan([local, glob], ctx.active_policy, self.config.selection_hysteresis)
        # dwell: a freshly chosen policy is kept for min_policy_dwell_s (values fluctuate as the
        # belief moves with the robot; flip-flopping costs turns and time)
        if self._policy is not None and ctx.time_s - self._since < self.config.min_policy_dwell_s:
            keep = [p for p in (local, glob) if p is not None and p.policy == self._policy]
            if keep:
                chosen = keep[0]
        if chosen is not None and chosen.policy != self._policy:
            self._policy, self._since = chosen.policy, ctx.time_s
        if chosen is not None:
            chosen.info["values"] = {p.policy: p.value for p in (local, glob) if p is not None}
            if chosen.policy == "global":
                tgt = chosen.targets_m[0]
                if commit is None or np.linalg.norm(tgt - commit) > 1e-6:
                    self._commit = {"target": tgt.copy(), "t0": ctx.time_s, "eta_s": float(chosen.info.get("arrival_s", 10.0))}
            else:
                self._commit = None
        return chosen


class GreedyPlanner(Planner):
    """Step to the lattice neighbour with the highest UCB (myopic)."""

    name = "greedy"
    stage = "local_plan"

    def plan(self, ctx: PlanContext) -> Plan | None:
        start = lattice_start(ctx)
        if start is None:
            return None
        rm, adj, s = start
        p = ctx.model.predict_local()
        r = ucb(p.mean, p.var, self.config.beta)
        nb = adj[s]
        j = int(nb[np.argmax(r[nb])])
        wps = np.vstack([ctx.pose[None, :2], rm.positions_m[[s, j]]])
        return Plan("greedy", wps, utility=float(r[j]), p_success=ctx.world.path_success_probability(wps), targets_m=rm.positions_m[[j]])


class FrontierPlanner(Planner):
    """Nearest frontier by travel time, ignoring the signal; greedy steps once none is left."""

    name = "frontier"

    def __init__(self, config: PlannerConfig):
        super().__init__(config)
        self._fallback = GreedyPlanner(config)

    def plan(self, ctx: PlanContext) -> Plan | None:
        return plan_nearest_frontier(ctx, "frontier") or self._fallback.plan(ctx)


class LawnmowerPlanner(Planner):
    """Boustrophedon coverage: lanes along x every ``lawnmower_lane_spacing_m`` over the bounding
    box of the mapped space (recomputed as the map grows), visited in alternating directions; a
    lane end that cannot be reached is replaced by the nearest reachable roadmap node."""

    name = "lawnmower"

    def __init__(self, config: PlannerConfig):
        super().__init__(config)
        self._lane = 0
        self._end = 0  # which end of the lane is the current goal

    def _bbox(self, ctx: PlanContext) -> tuple[float, float, float, float] | None:
        g = ctx.world.grid
        iy, ix = np.nonzero(g.free)
        if len(iy) == 0:
            return None
        lo = g.cell_center(np.array([iy.min()]), np.array([ix.min()]))[0]
        hi = g.cell_center(np.array([iy.max()]), np.array([ix.max()]))[0]
        return lo[0], lo[1], hi[0], hi[1]

    def plan(self, ctx: PlanContext) -> Plan | None:
        box = self._bbox(ctx)
        if box is None:
            return None
        x0, y0, x1, y1 = box
        sp = self.config.lawnmower_lane_spacing_m
        n_lanes = max(1, int(np.floor((y1 - y0) / sp)) + 1)
        for _ in range(2 * n_lanes + 2):
            lane = self._lane % n_lanes
            y = min(y0 + sp / 2 + lane * sp, y1)
            # even sweeps go west->east on even lanes; the end flag alternates along the lane
            goal = np.array([x1 if (lane + self._end) % 2 == 0 else x0, y])
            plan = plan_to_point(ctx, goal, "lawnmower")
            near = plan is not None and np.linalg.norm(plan.waypoints_m[-1] - ctx.pose[:2]) < 1.5
            if plan is not None and not near:
                return plan
            # reached this lane end (or it is unreachable): next end / lane
            if self._end == 0:
                self._end = 1
            else:
                self._end = 0
                self._lane += 1
        return None


class PlannerName(StrEnum):
    """The planners ``make_planner`` builds by name."""

    hierarchical = "hierarchical"
    greedy = "greedy"
    frontier = "frontier"
    lawnmower = "lawnmower"


PLANNERS: dict[PlannerName, type[Planner]] = {
    PlannerName.hierarchical: HierarchicalPlanner,
    PlannerName.greedy: GreedyPlanner,
    PlannerName.frontier: FrontierPlanner,
    PlannerName.lawnmower: LawnmowerPlanner,
}


def make_planner(name: PlannerName | str, config: PlannerConfig | None = None) -> Planner:
    """A planner by registry name; ``ValueError`` naming the known ones otherwise."""
    if name not in PLANNERS:
        raise ValueError(f"unknown planner {name!r}; known: {', '.join(PLANNERS)}")
    return PLANNERS[name](config or PlannerConfig())
