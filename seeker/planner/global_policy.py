"""Global policy: a budget-feasible frontier sequence maximising sum_n F(t_p(n)) EI(n).

EI is taken under the global posterior (``model.predict`` at the frontier nodes); travel times are
shortest paths on the global roadmap. The orienteering problem is solved by greedy insertion
followed by local improvement (2-opt segment reversal, swapping a visited frontier for an unvisited
one, removal) until no move improves the value.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from seeker.planner.acquisition import expected_improvement, front_loading
from seeker.planner.base import Plan, PlanContext, PlannerConfig, exploiting
from seeker.world.roadmap import extract_path


def sequence_value(seq: list[int], t0, tt, reward, budget_s: float, tau_s: float) -> float:
    """Value sum F(t_p(n)) reward(n) of visiting candidates ``seq`` in order; -inf if the arrival
    at the last one exceeds ``budget_s``. ``t0`` [C] start->candidate times, ``tt`` [C, C]
    (arrays or nested lists; plain-float arithmetic because this is the search's inner loop)."""
    if not seq:
        return 0.0
    t = t0[seq[0]]
    val = math.exp(-t / tau_s) * reward[seq[0]]
    for a, b in zip(seq[:-1], seq[1:], strict=True):
        t = t + tt[a][b]
        val += math.exp(-t / tau_s) * reward[b] if t < 1e300 else 0.0
    if not t <= budget_s:  # also catches inf / nan
        return -math.inf
    return float(val)


def _insert_greedy(seq, val, t0, tt, reward, budget_s, tau_s, lo=0):
    c = len(reward)
    while True:
        best = (val, None)
        for j in range(c):
            if j in seq:
                continue
            for p in range(lo, len(seq) + 1):
                cand = seq[:p] + [j] + seq[p:]
                v = sequence_value(cand, t0, tt, reward, budget_s, tau_s)
                if v > best[0] + 1e-12:
                    best = (v, cand)
        if best[1] is None:
            return seq, val
        val, seq = best


def _improve(seq, val, t0, tt, reward, budget_s, tau_s, max_rounds, first=None):
    c = len(reward)
    for _ in range(max_rounds):
        improved = False
        moves = []
        n = len(seq)
        for i in range(n):
            for k in range(i + 1, n):
                moves.append(seq[:i] + seq[i : k + 1][::-1] + seq[k + 1 :])  # 2-opt
            rest = seq[:i] + seq[i + 1 :]
            moves.append(rest)  # drop
            for p in range(n):
                if p != i:
                    moves.append(rest[:p] + [seq[i]] + rest[p:])  # relocate
            for j in range(c):
                if j not in seq:
                    moves.append(seq[:i] + [j] + seq[i + 1 :])  # swap in
        for j in range(c):
            if j not in seq:
                moves += [seq[:p] + [j] + seq[p:] for p in range(n + 1)]  # insert
        for m in moves:
            if first is not None and (not m or m[0] != first):
                continue
            v = sequence_value(m, t0, tt, reward, budget_s, tau_s)
            if v > val + 1e-12:
                val, seq, improved = v, m, True
        if not improved:
            break
    return seq, val


def orienteer(t0: np.ndarray, tt: np.ndarray, reward: np.ndarray, budget_s: float, tau_s: float,
              n_starts: int = 4, max_rounds: int = 30, first: int | None = None) -> tuple[list[int], float]:
    """Budget-constrained orienteering with front-loading: greedy insertion from the empty tour and
    from each of the ``n_starts`` best single visits, each followed by local improvement
    (2-opt, relocate, swap, insert, drop); returns the best (sequence, value). ``first`` forces
    the sequence to start at that candidate (([], -inf) if it is not reachable in the budget)."""
    t0, tt, reward = list(map(float, t0)), np.asarray(tt, dtype=float).tolist(), list(map(float, reward))
    if first is not None:
        v0 = sequence_value([first], t0, tt, reward, budget_s, tau_s)
        if not np.isfinite(v0):
            return [], -np.inf
        seq, val = _insert_greedy([first], v0, t0, tt, reward, budget_s, tau_s, lo=1)
        return _improve(seq, val, t0, tt, reward, budget_s, tau_s, max_rounds, first=first)
    single = np.array([sequence_value([j], t0, tt, reward, budget_s, tau_s) for j in range(len(reward))])
    starts = [[]] + [[int(j)] for j in np.argsort(-single)[:n_starts] if np.isfinite(single[j])]
    best: tuple[list[int], float] = ([], 0.0)
    for st in starts:
        v0 = sequence_value(st, t0, tt, reward, budget_s, tau_s)
        seq, val = _insert_greedy(list(st), v0, t0, tt, reward, budget_s, tau_s)
        seq, val = _improve(seq, val, t0, tt, reward, budget_s, tau_s, max_rounds)
        if val > best[1] + 1e-12:
            best = (seq, val)
    return best


def frontier_graph(ctx: PlanContext):
    """(graph, node positions, frontier flags, start index, start->all travel times, predecessors)."""
    mat, pos, fr, _ = ctx.world.roadmap.graph(ctx.pose[:2])
    s = len(pos) - 1
    d, pred = dijkstra(mat, directed=False, indices=s, return_predecessors=True)
    return mat, pos, fr, s, d, pred


def global_posterior(ctx: PlanContext, xy_m: np.ndarray):
    """The global signal posterior at ``xy_m`` [C, 2] (the local roadmap is taken out of the model
    for the query and put back). Why: near the robot a model may answer from its local graph,
    where a lattice node without traversable edges (inside a car's margin, say) keeps its weak
    local prior (variance 10 for the factor graph); a free candidate next to such a node then got
    a huge EI and lured the global policy into every parking bay."""
    if ctx.local is None:
        return ctx.model.predict(xy_m)
    ctx.model.set_local_roadmap(None)
    try:
        return ctx.model.predict(xy_m)
    finally:
        ctx.model.set_local_roadmap(ctx.local)


def plan_global(ctx: PlanContext, cfg: PlannerConfig, name: str = "global", commit_m: np.ndarray | None = None) -> Plan | None:
    """The best budget-feasible frontier sequence; waypoints lead to its first frontier. None when
    no frontier is reachable within the remaining time. ``commit_m`` [2]: keep that frontier first
    (if it is still one, reachable in the budget)."""
    mat, pos, fr, s, d, pred = frontier_graph(ctx)
    budget = ctx.time_remaining_s
    targets = fr.copy()
    exploit = exploiting(ctx, cfg)
    if exploit and cfg.exploit_unmeasured_m > 0 and ctx.measured_xy is not None and len(ctx.measured_xy):
        dm, _ = cKDTree(ctx.measured_xy).query(pos)
        unmeasured = dm >= cfg.exploit_unmeasured_m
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
    dall = dijkstra(mat, directed=False, indices=cand)  # [C, N]
    tt = dall[:, cand]
    seq, val = orienteer(d[cand], tt, ei, budget, cfg.front_loading_tau_s)
    if not seq:
        return None
    # target commitment: while ``commit_m`` is given (the first frontier of the active global
    # plan, still a frontier), the sequence must start there
    if commit_m is not None:
        dist = np.linalg.norm(pos[cand] - commit_m, axis=1)
        jc = int(np.argmin(dist))
        if dist[jc] <= 1.3 * ctx.world.config.roadmap.node_spacing_m:
            kseq, kval = orienteer(d[cand], tt, ei, budget, cfg.front_loading_tau_s, first=jc)
            if kseq:
                seq, val = kseq, kval
    first = int(cand[seq[0]])
    nodes = extract_path(pred, s, first)
    if not nodes:
        return None
    wps = ctx.world.roadmap.refine_path(pos[nodes])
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
