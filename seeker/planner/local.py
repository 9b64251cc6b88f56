"""Local policy: receding-horizon beam search over lattice paths of the local roadmap.

Reward of visiting node ``n`` at step k: ``gamma^(k-1) * UCB(n | hypothetical measurements at the
path's earlier nodes)``; hypothetical values are the predicted means there, so a path collects
little for information it has already gathered (non-myopic). Each depth of the search costs one
``model.predict_local_at_nodes(prefix nodes, prefix values)`` over all its beams, which scores
every child at once; repeated prefixes are answered from the model's cache. Nodes are not
revisited within a path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seeker.belief.base import LocalRoadmap, neighbours_csr
from seeker.planner.acquisition import expected_improvement, front_loading
from seeker.planner.base import Plan, PlanContext, PlannerConfig, exploiting
from seeker.planner.beam_kernel import expand_beams


@dataclass(frozen=True)
class Adjacency:
    """Neighbours of each lattice node, CSR: node i's are ``idx[ptr[i]:ptr[i + 1]]``, in the order
    of the roadmap's edge list."""

    ptr: np.ndarray  # [n + 1]
    idx: np.ndarray  # [2 e]

    def __getitem__(self, i: int) -> np.ndarray:
        return self.idx[self.ptr[i] : self.ptr[i + 1]]


def adjacency(roadmap: LocalRoadmap) -> Adjacency:
    """Neighbour lists of every node from the undirected edge list."""
    edges = np.asarray(roadmap.edges, dtype=np.int64).reshape(-1, 2)
    return Adjacency(*neighbours_csr(len(roadmap.positions_m), edges))


def start_node(ctx: PlanContext, roadmap: LocalRoadmap, adj: Adjacency) -> int | None:
    """The nearest lattice node with neighbours that the robot can reach in a straight line."""
    xy = ctx.pose[:2]
    d = np.linalg.norm(roadmap.positions_m - xy, axis=1)
    order = np.argsort(d)[:9]
    degree = adj.ptr[order + 1] - adj.ptr[order]
    cand = order[degree > 0].tolist()
    if not cand:
        return None
    clear = ctx.world.grid.segment_clear(
        np.repeat(xy[None], len(cand), 0), roadmap.positions_m[cand], skip_start_m=ctx.world.grid.config.robot_radius_m + 0.1
    )
    for i, c in zip(cand, clear, strict=True):
        if c:
            return i
    return cand[0]


def lattice_start(ctx: PlanContext) -> tuple[LocalRoadmap, Adjacency, int] | None:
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
    use_bonus = grad_bonus is not None
    bonus = grad_bonus if use_bonus else w_node  # (unread without the bonus)
    # beams of one depth, as arrays (all beams of a depth have the same length, so one batched
    # prediction answers them all): paths [B, k+1], hypothetical values there [B, k+1] (the start
    # node's prior mean, then each step's predicted mean), scores [B], the steps' predicted
    # variances [B, k]
    paths = np.array([[s]], dtype=np.int64)
    hyps = base.mean[paths]
    score = np.zeros(1)
    step_var = np.zeros((1, 0))
    finished = []  # (score, path, step means, step vars) of beams that ran out of nodes
    n_calls = 0
    for k in range(cfg.horizon_steps):
        pred = model.predict_local_at_nodes(paths, hyps)  # [B, n]
        n_calls += len(paths)
        parent, node, child_score, dead = expand_beams(paths, score, adj.ptr, adj.idx, pred.mean, pred.var, cfg.beta, bonus,
                                                        use_bonus, w_node, cfg.gamma**k, cfg.beam_width)
        finished += [(float(score[b]), paths[b], hyps[b, 1:], step_var[b]) for b in np.flatnonzero(dead).tolist()]
        if len(node) == 0:
            break
        mu, v = pred.mean[parent, node], pred.var[parent, node]
        paths = np.concatenate([paths[parent], node[:, None]], axis=1)
        hyps = np.concatenate([hyps[parent], mu[:, None]], axis=1)
        step_var = np.concatenate([step_var[parent], v[:, None]], axis=1)
        score = child_score
    pool = [(float(score[b]), paths[b], hyps[b, 1:], step_var[b]) for b in range(len(paths))] + finished
    pool = [b for b in pool if len(b[1]) > 1]
    if not pool:
        return None
    score, path, mu, var = max(pool, key=lambda b: b[0])
    path = path.tolist()
    t_k = step_time_s * np.arange(1, len(mu) + 1)
    ei = expected_improvement(mu, var, ctx.incumbent, cfg.xi) * w_node[path[1:]]
    # (the gradient term shapes the search only; selection stays in EI units: adding it here let
    # the local policy win everywhere near a local maximum and trapped the robot there)
    utility = float(np.sum(front_loading(t_k, cfg.front_loading_tau_s) * ei))
    wps = np.vstack([ctx.pose[None, :2], pos[path]])
    p_succ = ctx.world.path_success_probability(wps)
    return Plan(name, wps, utility=utility, p_success=p_succ, targets_m=pos[path[-1:]],
                info={"ucb_score": score, "predict_calls": n_calls, "nodes": path})
