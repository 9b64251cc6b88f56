"""Global policy: a budget-feasible frontier sequence maximising sum_n F(t_p(n)) EI(n).

EI is taken under the global posterior (``model.predict_global`` at the frontier nodes); travel
times are shortest paths on the global roadmap. The orienteering problem is solved by greedy
insertion followed by local improvement (``seeker.planner.orienteering``).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from seeker.belief.arrays import farther_than
from seeker.planner.acquisition import expected_improvement, front_loading
from seeker.planner.base import Plan, PlanContext, PlannerConfig, exploiting
from seeker.planner.orienteering import orienteer, worth_visiting
from seeker.world.roadmap import extract_path, travel_times


def frontier_graph(ctx: PlanContext):
    """(graph, node positions, frontier flags, start index, start->all travel times, predecessors)."""
    mat, pos, fr, _ = ctx.world.roadmap.graph(ctx.pose[:2])
    s = len(pos) - 1
    # the graph stores both directions of every edge with one time, so the directed search is the
    # undirected one, without scipy's transposed copy
    d, pred = dijkstra(mat, directed=True, indices=s, return_predecessors=True)
    return mat, pos, fr, s, d, pred


def global_posterior(ctx: PlanContext, xy_m: np.ndarray):
    """The global signal posterior at ``xy_m`` [C, 2] (``model.predict_global``: the model's state,
    its local graph and cache included, is left as it is). Why global: frontier targets are far
    from the robot, and the EI that ranks them should come from one belief; the local graph
    answers only the local policy."""
    return ctx.model.predict_global(xy_m)


def plan_global(ctx: PlanContext, cfg: PlannerConfig, name: str = "global", commit_m: np.ndarray | None = None) -> Plan | None:
    """The best budget-feasible frontier sequence; waypoints lead to its first frontier. None when
    no frontier is reachable within the remaining time. ``commit_m`` [2]: keep that frontier first
    (if it is still one, reachable in the budget)."""
    mat, pos, fr, s, d, pred = frontier_graph(ctx)
    budget = ctx.time_remaining_s
    targets = fr.copy()
    exploit = exploiting(ctx, cfg)
    if exploit and cfg.exploit_unmeasured_m > 0 and ctx.measured_xy is not None and len(ctx.measured_xy):
        unmeasured = farther_than(ctx.measured_xy, pos, cfg.exploit_unmeasured_m)
        unmeasured[s] = False
        targets |= unmeasured
    cand = np.nonzero(targets & np.isfinite(d) & (d <= budget))[0]
    if len(cand) == 0:
        return None
    p = global_posterior(ctx, pos[cand])
    ei = expected_improvement(p.mean, p.var, ctx.incumbent, cfg.xi) * ctx.world.frontier_weight(pos[cand])
    if exploit and ctx.best_xy is not None:
        ei = ei * np.exp(-np.linalg.norm(pos[cand] - ctx.best_xy, axis=1) / cfg.exploit_radius_m)
    # keep the most promising candidates by their single-visit value
    single = front_loading(d[cand], cfg.front_loading_tau_s) * ei
    keep = np.argsort(-single)[: cfg.max_frontiers]
    if commit_m is not None:  # the committed target stays a candidate
        jp = int(np.argmin(np.linalg.norm(pos[cand] - commit_m, axis=1)))
        if jp not in keep:
            keep = np.append(keep[: cfg.max_frontiers - 1], jp)
    cand, ei = cand[keep], ei[keep]
    tt = travel_times(mat, cand)  # [C, C] (symmetric graph: see frontier_graph)
    t0, tau_s = d[cand], cfg.front_loading_tau_s
    # target commitment: while ``commit_m`` is given (the first frontier of the active global
    # plan, still a frontier), the sequence must start there
    kseq: list[int] = []
    if commit_m is not None:
        dist = np.linalg.norm(pos[cand] - commit_m, axis=1)
        jc = int(np.argmin(dist))
        if dist[jc] <= 1.3 * ctx.world.config.roadmap.node_spacing_m:
            kseq, kval = orienteer(t0, tt, ei, budget, tau_s, first=jc)
    # the unconstrained sequence counts only where it is empty (no plan), which it cannot be
    # where some single visit is worth visiting
    if kseq and worth_visiting(t0, ei, budget, tau_s):
        seq, val = kseq, kval
    else:
        seq, val = orienteer(t0, tt, ei, budget, tau_s)
        if not seq:
            return None
        if kseq:
            seq, val = kseq, kval
    first = int(cand[seq[0]])
    nodes = extract_path(pred, s, first)
    if not nodes:
        return None
    # every segment re-routed through its window: a node-to-node chord kept straight far ahead can
    # clip a door jamb, zero P(success) and leave the robot dithering on local plans for minutes
    wps = ctx.world.roadmap.refine_path(pos[nodes], max_segments=len(nodes))
    p_succ = ctx.world.path_success_probability(wps)
    return Plan(name, wps, utility=val, p_success=p_succ, targets_m=pos[cand[seq]],
                info={"ei": ei[seq].tolist(), "arrival_s": float(d[first]), "n_frontiers": int(fr.sum())})


def plan_nearest_frontier(ctx: PlanContext, name: str = "frontier") -> Plan | None:
    """Path to the frontier with the shortest travel time (ignores the signal)."""
    mat, pos, fr, s, d, pred = frontier_graph(ctx)
    cand = np.nonzero(fr & np.isfinite(d))[0]
    if len(cand) == 0:
        return None
    # skip frontiers right under the robot (they vanish as soon as it looks)
    far = cand[d[cand] > 1.0 / ctx.world.config.roadmap.nominal_speed_mps]
    cand = far if len(far) else cand
    # nearest by travel time, frontiers outside the structure last (same prior as the global policy)
    cost = d[cand] / np.maximum(ctx.world.frontier_weight(pos[cand]), 1e-3)
    first = int(cand[np.argmin(cost)])
    nodes = extract_path(pred, s, first)
    return Plan(name, ctx.world.roadmap.refine_path(pos[nodes]), utility=1.0, p_success=1.0, targets_m=pos[[first]])


def plan_to_point(ctx: PlanContext, goal_xy_m: np.ndarray, name: str) -> Plan | None:
    """Shortest roadmap path to the reachable node nearest ``goal_xy_m``."""
    mat, pos, fr, s, d, pred = frontier_graph(ctx)
    ok = np.nonzero(np.isfinite(d))[0]
    ok = ok[ok != s]
    if len(ok) == 0:
        return None
    j = int(ok[np.argmin(np.linalg.norm(pos[ok] - goal_xy_m, axis=1))])
    nodes = extract_path(pred, s, j)
    return Plan(name, ctx.world.roadmap.refine_path(pos[nodes]), utility=1.0, p_success=1.0, targets_m=pos[[j]])
