"""Local policy: receding-horizon beam search over lattice paths of the local roadmap.

Reward of visiting node ``n`` at step k: ``gamma^(k-1) * UCB(n | hypothetical measurements at the
path's earlier nodes)``; hypothetical values are the predicted means there, so a path collects
little for information it has already gathered (non-myopic). Each depth of the search costs one
``model.predict_local_batch(prefix positions, prefix values)`` over all its beams, which scores
every child at once; repeated prefixes are answered from the model's cache. Nodes are not
revisited within a path.
"""

from __future__ import annotations

import numpy as np

from seeker.belief.base import LocalRoadmap
from seeker.planner.acquisition import expected_improvement, front_loading, ucb
from seeker.planner.base import Plan, PlanContext, PlannerConfig, exploiting


def adjacency(roadmap: LocalRoadmap) -> list[list[int]]:
    """Neighbour indices per node from the undirected edge list (plain lists: the beam search
    walks them in Python)."""
    n = len(roadmap.positions_m)
    e = roadmap.edges
    if e.size == 0:
        return [[] for _ in range(n)]
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    order = np.argsort(src, kind="stable")
    src, dst = src[order], dst[order].tolist()
    bounds = np.searchsorted(src, np.arange(n + 1)).tolist()
    return [dst[bounds[i] : bounds[i + 1]] for i in range(n)]


def start_node(ctx: PlanContext, roadmap: LocalRoadmap, adj: list[list[int]]) -> int | None:
    """The nearest lattice node with neighbours that the robot can reach in a straight line."""
    xy = ctx.pose[:2]
    d = np.linalg.norm(roadmap.positions_m - xy, axis=1)
    order = np.argsort(d)[:9]
    cand = [int(i) for i in order if len(adj[i]) > 0]
    if not cand:
        return None
    clear = ctx.world.grid.segment_clear(
        np.repeat(xy[None], len(cand), 0), roadmap.positions_m[cand], skip_start_m=ctx.world.grid.config.robot_radius_m + 0.1
    )
    for i, c in zip(cand, clear, strict=True):
        if c:
            return i
    return cand[0]


def lattice_start(ctx: PlanContext) -> tuple[LocalRoadmap, list[list[int]], int] | None:
    """(local roadmap, adjacency, start node) for a lattice search, or None when there is no
    roadmap or the robot has no traversable neighbour."""
    rm = ctx.local
    if rm is None:
        return None
    adj = adjacency(rm)
    s = start_node(ctx, rm, adj)
    return None if s is None else (rm, adj, s)


def plan_local(ctx: PlanContext, cfg: PlannerConfig, name: str = "local") -> Plan | None:
    """Best discounted-UCB lattice path of ``cfg.horizon_steps`` steps (beam search), or None when
    the robot has no traversable neighbour. ``utility`` = sum_k F(t_k) EI_k along the path under
    the same path-conditioned posteriors (the selection currency shared with the global policy)."""
    start = lattice_start(ctx)
    if start is None:
        return None
    rm, adj, s = start
    model = ctx.model
    pos = rm.positions_m
    base = model.predict_local()
    if rm.edges.size:
        d = pos[rm.edges[:, 0]] - pos[rm.edges[:, 1]]  # [e, 2]
        spacing = float(np.median(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])))  # numpy's norm, without its slow 2-long reduction
    else:
        spacing = 1.0
    step_time_s = spacing / ctx.world.config.roadmap.nominal_speed_mps
    grad_bonus = None
    gw = max(cfg.gradient_weight, cfg.exploit_gradient_weight if exploiting(ctx, cfg) else 0.0)
    if gw > 0 and ctx.gradient is not None and np.all(np.isfinite(ctx.gradient)):
        grad_bonus = gw * ((pos - ctx.pose[:2]) @ ctx.gradient)  # [n] predicted climb
    w_node = ctx.world.frontier_weight(pos)  # [n] structure prior (1 inside, outside_weight beyond)
    # beam state: (score, path nodes, hyp values, per-step (mean, var)); all beams of a depth
    # have the same length, so one batched prediction answers them all
    beams = [(0.0, [s], [float(base.mean[s])], [])]
    finished = []
    n_calls = 0
    for k in range(cfg.horizon_steps):
        disc = cfg.gamma**k
        pred = model.predict_local_batch(pos[[b[1] for b in beams]], np.array([b[2] for b in beams]))  # [B, n]
        n_calls += len(beams)
        # every child (beam, unvisited neighbour), beams in order, scored in one gather
        parent, node, key = [], [], []
        for bi, (_, path, _, _) in enumerate(beams):
            visited = frozenset(path)
            nbrs = [j for j in adj[path[-1]] if j not in visited]
            if not nbrs:
                finished.append(beams[bi])
                continue
            parent += [bi] * len(nbrs)
            node += nbrs
            key += [(j, visited) for j in nbrs]
        if not node:
            break
        r = ucb(pred.mean[parent, node], pred.var[parent, node], cfg.beta)  # [C]
        if grad_bonus is not None:
            r = r + grad_bonus[node]
        r = r * w_node[node]
        score = np.array([b[0] for b in beams])[parent] + disc * r
        # child key (node, visited set) -> (score, parent beam, node); a better score replaces an
        # entry in place, so ties keep the first-seen order
        children: dict = {}
        for kc, sc, bi, j in zip(key, score.tolist(), parent, node, strict=True):
            old = children.get(kc)
            if old is None or old[0] < sc:
                children[kc] = (sc, bi, j)
        best = sorted(children.values(), key=lambda c: -c[0])[: cfg.beam_width]
        rows, cols = [c[1] for c in best], [c[2] for c in best]
        mean, var = pred.mean[rows, cols].tolist(), pred.var[rows, cols].tolist()
        beams = [(sc, beams[bi][1] + [j], beams[bi][2] + [mu], beams[bi][3] + [(mu, v)])
                 for (sc, bi, j), mu, v in zip(best, mean, var, strict=True)]
    pool = beams + finished
    pool = [b for b in pool if len(b[1]) > 1]
    if not pool:
        return None
    score, path, _, stats = max(pool, key=lambda b: b[0])
    mu = np.array([m for m, _ in stats])
    var = np.array([v for _, v in stats])
    t_k = step_time_s * np.arange(1, len(stats) + 1)
    ei = expected_improvement(mu, var, ctx.incumbent, cfg.xi) * w_node[path[1:]]
    # (the gradient term shapes the search only; selection stays in EI units: adding it here let
    # the local policy win everywhere near a local maximum and trapped the robot there)
    utility = float(np.sum(front_loading(t_k, cfg.front_loading_tau_s) * ei))
    wps = np.vstack([ctx.pose[None, :2], pos[path]])
    p_succ = ctx.world.path_success_probability(wps)
    return Plan(name, wps, utility=utility, p_success=p_succ, targets_m=pos[path[-1:]],
                info={"ucb_score": score, "predict_calls": n_calls, "nodes": path})
