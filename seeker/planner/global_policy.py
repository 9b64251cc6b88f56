"""Global policy: a budget-feasible frontier sequence maximising sum_n F(t_p(n)) EI(n).

EI is taken under the global posterior (``model.predict`` at the frontier nodes); travel times are
shortest paths on the global roadmap. The orienteering problem is solved by greedy insertion
followed by local improvement (2-opt segment reversal, swapping a visited frontier for an unvisited
one, removal) until no move improves the value.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from seeker.planner.acquisition import expected_improvement, front_loading
from seeker.planner.base import Plan, PlanContext, PlannerConfig, exploiting
from seeker.world.roadmap import extract_path


def sequence_values(seqs: np.ndarray, t0: np.ndarray, tt: np.ndarray, reward: np.ndarray, budget_s: float, tau_s: float) -> np.ndarray:
    """Values sum F(t_p(n)) reward(n) of visiting candidates in order, one per row of ``seqs``
    # [M, L] (candidate indices, the tail padded with -1; an all -1 row is the empty tour, 0);
    -inf where the arrival at the last one exceeds ``budget_s``. ``t0`` [C] start->candidate
    times, ``tt`` [C, C], ``reward`` [C] -> [M]. Arrival times and values are accumulated left to
    right, as a visit-by-visit evaluation would."""
    inst = _Instance(t0, tt, reward, budget_s, tau_s)
    seqs = np.asarray(seqs, dtype=np.int64)
    return inst.values(np.where(seqs >= 0, seqs, inst.pad))


class _Instance:
    """One orienteering problem with a padding candidate ``pad`` (index C: no time, no reward), so
    rows of different lengths are scored without masks."""

    def __init__(self, t0, tt, reward, budget_s: float, tau_s: float):
        c = len(reward)
        self.pad = c
        self.t0 = np.append(np.asarray(t0, dtype=float), 0.0)  # [C+1]
        self.tt = np.zeros((c + 1, c + 1))
        self.tt[:c, :c] = tt
        self.reward = np.append(np.asarray(reward, dtype=float), 0.0)  # [C+1]
        self.budget_s, self.tau_s = float(budget_s), float(tau_s)

    def values(self, seqs: np.ndarray) -> np.ndarray:
        """``sequence_values`` of rows padded with ``pad`` # [M, L] -> [M]."""
        m, n = seqs.shape
        if n == 0:
            return np.zeros(m)
        legs = np.empty((m, n))
        legs[:, 0] = self.t0[seqs[:, 0]]
        legs[:, 1:] = self.tt[seqs[:, :-1], seqs[:, 1:]]
        t = np.cumsum(legs, axis=1)  # [M, L] arrival times (padding adds nothing)
        term = np.exp(-t / self.tau_s) * self.reward[seqs]  # 0 past an unreachable leg
        val = np.cumsum(term, axis=1)[:, -1]
        val[~(t[:, -1] <= self.budget_s)] = -np.inf  # also catches inf / nan
        return val


def sequence_value(seq: list[int], t0, tt, reward, budget_s: float, tau_s: float) -> float:
    """``sequence_values`` of one sequence (a list of candidate indices)."""
    row = np.asarray(seq, dtype=np.int64).reshape(1, -1)
    return float(sequence_values(row, np.asarray(t0, dtype=float), np.asarray(tt, dtype=float), np.asarray(reward, dtype=float), budget_s, tau_s)[0])


@functools.lru_cache(maxsize=256)
def _insert_moves(n: int, m: int, lo: int) -> np.ndarray:
    """Insertion moves of a tour of ``n`` visits with ``m`` unvisited candidates, as rows of
    indices into [tour..., unvisited..., pad] # [M, n + 1]: unvisited j (outer) at position
    p >= lo (inner), the order the search scans them in."""
    tour, rows = list(range(n)), []
    for j in range(n, n + m):
        rows += [tour[:p] + [j] + tour[p:] for p in range(lo, n + 1)]
    return np.array(rows, dtype=np.int64).reshape(-1, n + 1)


@functools.lru_cache(maxsize=256)
def _improve_moves(n: int, m: int) -> np.ndarray:
    """Local-search moves of a tour of ``n`` visits with ``m`` unvisited candidates, as rows of
    indices into [tour..., unvisited..., pad] # [M, n + 1], in scan order: per visit i its 2-opt
    reversals, its drop, its relocations and its swaps for an unvisited one; then insertions."""
    pad, tour, rows = n + m, list(range(n)), []
    for i in range(n):
        rows += [tour[:i] + tour[i : k + 1][::-1] + tour[k + 1 :] for k in range(i + 1, n)]
        rest = tour[:i] + tour[i + 1 :]
        rows.append(rest)
        rows += [rest[:p] + [i] + rest[p:] for p in range(n) if p != i]
        rows += [tour[:i] + [j] + tour[i + 1 :] for j in range(n, n + m)]
    rows += [tour[:p] + [j] + tour[p:] for j in range(n, n + m) for p in range(n + 1)]
    return np.array([r + [pad] * (n + 1 - len(r)) for r in rows], dtype=np.int64).reshape(-1, n + 1)


def _best_move(moves: np.ndarray, val: float, inst: _Instance) -> tuple[list[int] | None, float]:
    """Scan ``moves`` # [M, L] in order, taking each that beats the best so far by 1e-12:
    (the last taken, as a list, or None; its value)."""
    v = inst.values(moves)  # [M]
    best = int(np.argmax(v)) if len(v) else 0
    if not len(v) or not v[best] > val + 1e-12:
        return None, val
    if np.any((v > v[best] - 2e-12) & (v != v[best])):  # near-ties: replay the scan
        for k, vk in enumerate(v.tolist()):
            if vk > val + 1e-12:
                best, val = k, vk
    else:  # the scan would stop at the first maximum
        val = float(v[best])
    row = moves[best]
    return row[row != inst.pad].tolist(), val


def _expand(seq: list[int], inst: _Instance, template: np.ndarray) -> np.ndarray:
    """A move template applied to ``seq``: candidate indices, ``inst.pad`` for padding # [M, L]."""
    unvisited = [j for j in range(inst.pad) if j not in seq]
    return np.array(seq + unvisited + [inst.pad], dtype=np.int64)[template]


def _insert_greedy(seq: list[int], val: float, inst: _Instance, lo: int = 0) -> tuple[list[int], float]:
    c = inst.pad
    while True:
        moves = _expand(seq, inst, _insert_moves(len(seq), c - len(seq), lo))
        best, val = _best_move(moves, val, inst)
        if best is None:
            return seq, val
        seq = best


def _improve(seq: list[int], val: float, inst: _Instance, max_rounds: int, first: int | None = None) -> tuple[list[int], float]:
    c = inst.pad
    for _ in range(max_rounds):
        moves = _expand(seq, inst, _improve_moves(len(seq), c - len(seq)))
        if first is not None:
            moves = moves[moves[:, 0] == first]
        best, val = _best_move(moves, val, inst)
        if best is None:
            break
        seq = best
    return seq, val


def orienteer(t0: np.ndarray, tt: np.ndarray, reward: np.ndarray, budget_s: float, tau_s: float,
              n_starts: int = 4, max_rounds: int = 30, first: int | None = None) -> tuple[list[int], float]:
    """Budget-constrained orienteering with front-loading: greedy insertion from the empty tour and
    from each of the ``n_starts`` best single visits, each followed by local improvement
    (2-opt, relocate, swap, insert, drop); returns the best (sequence, value). ``first`` forces
    the sequence to start at that candidate (([], -inf) if it is not reachable in the budget).
    Every round scores all its moves at once (``sequence_values``)."""
    inst = _Instance(t0, tt, reward, budget_s, tau_s)
    single = inst.values(np.arange(inst.pad)[:, None])  # [C]
    if first is not None:
        v0 = float(single[first])
        if not np.isfinite(v0):
            return [], -np.inf
        seq, val = _insert_greedy([first], v0, inst, lo=1)
        return _improve(seq, val, inst, max_rounds, first=first)
    starts = [[]] + [[int(j)] for j in np.argsort(-single)[:n_starts] if np.isfinite(single[j])]
    best: tuple[list[int], float] = ([], 0.0)
    for st in starts:
        seq, val = _insert_greedy(list(st), float(single[st[0]]) if st else 0.0, inst)
        seq, val = _improve(seq, val, inst, max_rounds)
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
