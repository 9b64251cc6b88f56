"""The local factor graph (the paper's Algorithm 2) and its conditioning on hypothetical
measurements (Algorithm 3) (internal).

One value per cell of the local window, link factors
N(l_i - l_j | 0, sigma2_dist(i, j) + alpha_occ * (p_occ(i) + p_occ(j))) and, for each of the k_g
global nodes nearest the robot, a unary factor on the closest local value with the global posterior
mean and variance + sigma2_dist(local, global). A weak prior N(l | prior_mean, local_prior_var) sits
on every value (``local_prior="every_cell"``), or, as in the paper (whose Algorithm 2 has no local
prior), only on the values of a linked part with no global factor (``"unanchored"``: no data yet,
or cells no link joins to the data), so that those keep a finite, large variance. On every cell the
priors act together: they pull the many unmeasured cells the signal links reach (unknown space, the
far side of walls) towards prior_mean, and the measured region with them.

The signal's links are not the robot's: for a grid roadmap (``LocalRoadmap.shape``) every cell
(free, unknown or occupied) is linked to its 8 grid neighbours, so a wall raises the uncertainty
behind it in proportion to its occupancy probability instead of cutting the graph;
``LocalRoadmap.edges`` (the traversability lattice) is used only for roadmaps without a shape.
With ``local_subsample`` k > 1 (grids only) the graph keeps every k-th row and column, links kept
nodes to their 4 kept neighbours with the series (summed) variance of the k original links between
them, and grid node (r, c) reads kept node (r // k, c // k).

Two solvers give the same posterior:

* ``BandedSolve``: the information matrix in a banded ordering (grids row- or column-major, other
  roadmaps reverse Cuthill-McKee), block LDL^T + block selected inversion for every variance.
* ``GtsamSolve``: a gtsam GaussianFactorGraph eliminated into a Bayes tree (mean, marginals) and
  into a Bayes net (its square-root information R for covariance columns).

Both condition on hypotheticals by the same exact low-rank (Woodbury) update, from covariance
columns solved once per local graph and kept; the tests check it against a re-solve.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import OrderedDict
from dataclasses import dataclass

import gtsam
import numpy as np
from scipy.linalg import solve_triangular
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, reverse_cuthill_mckee
from scipy.spatial import cKDTree

from seeker.belief._linalg import BlockTridiagonal
from seeker.belief.base import LocalRoadmap, grid_links
from seeker.belief.config import FactorGraphConfig
from seeker.belief.global_chain import sigma2_dist
from seeker.belief.local_kernel import woodbury_condition


@dataclass(frozen=True)
class LocalFactors:
    """The factors of one local graph: values are graph nodes ``nodes`` [n] (roadmap indices),
    links ``edges`` [e, 2] (graph indices) with variances ``link_var`` [e], global unary factors
    on ``unary_idx`` [u] with ``unary_mean`` / ``unary_var`` [u], the weak prior on the values
    ``prior_idx`` [p] (see ``FactorGraphConfig.local_prior``), ``full_map`` [N]
    (roadmap node -> graph node; None when they coincide)."""

    positions_m: np.ndarray  # [n, 2]
    nodes: np.ndarray
    edges: np.ndarray
    link_var: np.ndarray
    unary_idx: np.ndarray
    unary_mean: np.ndarray
    unary_var: np.ndarray
    prior_idx: np.ndarray
    full_map: np.ndarray | None
    grid_shape: tuple[int, int] | None  # (rows, cols) of the graph's own grid, if any


def _link_var(cfg: FactorGraphConfig, pos: np.ndarray, p_occ: np.ndarray, a: np.ndarray, b: np.ndarray):
    diff = pos[a] - pos[b]  # [..., 2]
    d = np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1])  # numpy's norm, without its slow 2-long reduction
    return sigma2_dist(cfg, d) + cfg.alpha_occ * (p_occ[a] + p_occ[b])


def signal_links(cfg: FactorGraphConfig, rm: LocalRoadmap):
    """(graph nodes [n] as roadmap indices, links [e, 2] in graph indices, link variances [e],
    graph grid shape or None, full_map [N] or None) for ``rm`` (see the module docstring)."""
    pos, po = rm.positions_m, rm.p_occ
    if rm.shape is None:
        e = rm.edges.reshape(-1, 2).astype(int)
        return np.arange(len(pos)), e, _link_var(cfg, pos, po, e[:, 0], e[:, 1]), None, None
    rows, cols = rm.shape
    k = cfg.local_subsample
    if k == 1:
        e = grid_links(rows, cols)
        return np.arange(rows * cols), e, _link_var(cfg, pos, po, e[:, 0], e[:, 1]), (rows, cols), None
    grid = np.arange(rows * cols).reshape(rows, cols)
    kr, kc = np.arange(0, rows, k), np.arange(0, cols, k)
    gr, gc = len(kr), len(kc)
    nodes = grid[np.ix_(kr, kc)].ravel()
    kept = np.arange(gr * gc).reshape(gr, gc)
    edges, var = [], []
    # A kept link replaces the chain of k original links between its ends by their series variance.
    for axis in (0, 1):
        a = kept[:-1, :] if axis == 0 else kept[:, :-1]
        b = kept[1:, :] if axis == 0 else kept[:, 1:]
        ra, ca = np.divmod(nodes[a.ravel()], cols)
        dr, dc = (1, 0) if axis == 0 else (0, 1)
        steps = np.arange(k)
        r_chain = ra[:, None] + dr * steps  # [m, k] start cell of each original link
        c_chain = ca[:, None] + dc * steps
        u, w = grid[r_chain, c_chain], grid[r_chain + dr, c_chain + dc]
        edges.append(np.stack([a.ravel(), b.ravel()], axis=1))
        var.append(_link_var(cfg, pos, po, u, w).sum(axis=1))
    rr, cc = np.divmod(np.arange(rows * cols), cols)
    full_map = (rr // k) * gc + cc // k
    return nodes, np.concatenate(edges), np.concatenate(var), (gr, gc), full_map


def assemble(cfg: FactorGraphConfig, rm: LocalRoadmap, global_pos: np.ndarray, global_mean: np.ndarray,
             global_var: np.ndarray) -> tuple[LocalFactors, cKDTree]:
    """Algorithm 2's factors for ``rm`` given the posterior (mean, var [k]) of the k_g global
    nodes at ``global_pos`` [k, 2]; also returns a KD-tree over the graph nodes' positions."""
    nodes, edges, link_var, grid_shape, full_map = signal_links(cfg, rm)
    tree = cKDTree(rm.positions_m[nodes])
    if len(global_pos):
        dl, li = tree.query(global_pos)
        unary_idx, unary_var = np.asarray(li, dtype=int), global_var + sigma2_dist(cfg, dl)
    else:
        unary_idx, unary_var = np.zeros(0, dtype=int), np.zeros(0)
    n = len(nodes)
    if cfg.local_prior == "every_cell" or (grid_shape is not None and len(unary_idx) == 0):
        prior_idx = np.arange(n)
    elif grid_shape is not None:  # a grid's links join all its cells: one linked part, anchored
        prior_idx = np.zeros(0, dtype=int)
    else:
        prior_idx = unanchored(n, edges, unary_idx)
    lf = LocalFactors(rm.positions_m[nodes], nodes, edges, link_var, unary_idx, np.asarray(global_mean, float),
                      unary_var, prior_idx, full_map, grid_shape)
    return lf, tree


def unanchored(n: int, edges: np.ndarray, unary_idx: np.ndarray) -> np.ndarray:
    """Graph nodes [p] whose linked part (``edges`` [e, 2] over ``n`` nodes) holds none of the
    global factors on ``unary_idx`` [u]: the only values that need the weak local prior."""
    adj = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, label = connected_components(adj, directed=False)
    return np.nonzero(~np.isin(label, label[unary_idx]))[0]


class _LowRank(ABC):
    """Hypotheticals as an exact low-rank (Woodbury) update of a solved local posterior
    (``mean``, ``var`` [n]), from the covariance solved once per local graph, at its first
    hypothetical (every planner query conditions on some; all columns in one solve cost about
    what a few batches of them did). Subclasses give the covariance."""

    mean: np.ndarray
    var: np.ndarray

    def _init_covariance(self) -> None:
        self._cov: np.ndarray | None = None  # Sigma [n, n] (symmetric), once solved

    @abstractmethod
    def _covariance(self) -> np.ndarray:
        """Sigma [n, n] in graph order, symmetric."""

    def covariance(self) -> np.ndarray:
        """The posterior covariance Sigma [n, n] in graph order (symmetric; kept, read-only)."""
        if self._cov is None:
            self._cov = np.ascontiguousarray(self._covariance())
            self._cov.flags.writeable = False
        return self._cov

    def condition(self, idx: np.ndarray, vals: np.ndarray, noise_var: np.ndarray):
        """Mean, var [B, n] of B conditionings at once: row b given the unary factors
        N(l_idx[b] | vals[b], noise_var[b]) ([B, H] each); K = Sigma_SS + R is H x H SPD and
        well conditioned (>= R on the diagonal), so a Cholesky of it suffices."""
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        return woodbury_condition(self.covariance(), self.mean, self.var, idx,
                                  np.ascontiguousarray(vals, dtype=float), np.ascontiguousarray(noise_var, dtype=float))


class BandedSolve(_LowRank):
    """The local posterior by block LDL^T of the banded information matrix."""

    def __init__(self, cfg: FactorGraphConfig, lf: LocalFactors):
        n = len(lf.nodes)
        lay = _band_layout(lf, n)
        inv, block, nb = lay.inv, lay.block, lay.nb
        # Block-tridiagonal storage in the banded ordering (block >= bandwidth), padded to
        # m * block unknowns; padding values are decoupled (Lambda = 1, eta = 0).
        diag_b = np.zeros((nb, block, block))
        lower_b = np.zeros((max(nb - 1, 0), block, block))
        dvals = np.zeros(n)
        dvals[lf.prior_idx] = 1.0 / cfg.local_prior_var
        eta = np.zeros(nb * block)
        eta[inv[lf.prior_idx]] = cfg.prior_mean / cfg.local_prior_var
        np.add.at(dvals, lf.unary_idx, 1.0 / lf.unary_var)
        np.add.at(eta, inv[lf.unary_idx], lf.unary_mean / lf.unary_var)
        e = lf.edges
        if len(e):
            wl = 1.0 / lf.link_var
            np.add.at(dvals, e[:, 0], wl)
            np.add.at(dvals, e[:, 1], wl)
            w_in, w_across = -wl[lay.in_block], -wl[~lay.in_block]
            np.add.at(diag_b, lay.in_lower, w_in)
            np.add.at(diag_b, lay.in_upper, w_in)
            np.add.at(lower_b, lay.across, w_across)
        pd = np.ones(nb * block)
        pd[inv] = dvals
        diag_b[lay.diagonal] += pd
        self.solver = BlockTridiagonal(diag_b, lower_b, eta)
        self.inv = inv
        self.mean = self.solver.mean[inv]  # [n] graph order
        self.var = self.solver.var[inv]
        self._init_covariance()

    def _covariance(self):
        return self.solver.covariance(self.inv)  # banded ordering -> graph order


@dataclass(frozen=True)
class _BandLayout:
    """Where a graph's factors go in the block-tridiagonal storage of its banded ordering
    (``_band_layout``); index tuples (block, row, column) per link."""

    inv: np.ndarray  # [n] graph index -> banded position
    block: int
    nb: int
    in_block: np.ndarray  # [e] link inside one diagonal block
    in_lower: tuple  # its entry below the diagonal
    in_upper: tuple  # and above
    across: tuple  # a link between blocks k and k + 1: its entry of lower block k
    diagonal: tuple  # every diagonal entry, in banded order


_LAYOUTS: OrderedDict = OrderedDict()  # (n, grid shape, links) -> _BandLayout, most recent last
_LAYOUTS_KEPT = 8  # a mission's lattices share one shape, so its layout is computed once


def _band_layout(lf: LocalFactors, n: int) -> _BandLayout:
    """The banded layout of ``lf``'s graph, remembered by its structure (which recurs from one
    local graph to the next)."""
    key = (n, lf.grid_shape, lf.edges.tobytes())
    lay = _LAYOUTS.get(key)
    if lay is not None:
        _LAYOUTS.move_to_end(key)
        return lay
    _, inv, bw = _ordering(lf, n)
    block = min(max(bw, 16), n)
    nb = -(-n // block)
    e = lf.edges
    pa, pb = inv[e[:, 0]], inv[e[:, 1]]
    hi, lo = np.maximum(pa, pb), np.minimum(pa, pb)
    kh, kl = hi // block, lo // block
    same = kh == kl
    r = np.arange(nb * block)
    lay = _BandLayout(inv, block, nb, same, (kh[same], hi[same] % block, lo[same] % block),
                      (kh[same], lo[same] % block, hi[same] % block), (kl[~same], hi[~same] % block, lo[~same] % block),
                      (r // block, r % block, r % block))
    _LAYOUTS[key] = lay
    if len(_LAYOUTS) > _LAYOUTS_KEPT:
        _LAYOUTS.popitem(last=False)
    return lay


def _ordering(lf: LocalFactors, n: int):
    """(perm, inv, bandwidth): a banded ordering of the graph (inv[graph index] = position)."""
    e = lf.edges
    if lf.grid_shape is not None:
        gr, gc = lf.grid_shape
        perm = np.arange(n) if gc <= gr else np.arange(n).reshape(gr, gc).T.reshape(-1)
    elif len(e):
        a = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
        perm = np.asarray(reverse_cuthill_mckee(a + a.T, symmetric_mode=True))
    else:
        perm = np.arange(n)
    inv = np.empty(n, dtype=int)
    inv[perm] = np.arange(n)
    bw = int(np.max(np.abs(inv[e[:, 0]] - inv[e[:, 1]]))) if len(e) else 0
    return perm, inv, bw


class GtsamSolve(_LowRank):
    """The local posterior from gtsam: the GaussianFactorGraph eliminated into a Bayes tree
    (mean, marginals) and, for the covariance columns, into a Bayes net in key order whose
    square-root information R (Lambda = R^T R) gives Sigma[:, j] by two triangular solves."""

    def __init__(self, cfg: FactorGraphConfig, lf: LocalFactors):
        n = len(lf.nodes)
        g = gtsam.GaussianFactorGraph()
        one = np.eye(1)
        prior = gtsam.noiseModel.Isotropic.Variance(1, cfg.local_prior_var)
        for i in lf.prior_idx.tolist():
            g.add(gtsam.JacobianFactor(i, one, np.array([cfg.prior_mean]), prior))
        for i, y, var in zip(lf.unary_idx.tolist(), lf.unary_mean.tolist(), lf.unary_var.tolist(), strict=True):
            g.add(gtsam.JacobianFactor(i, one, np.array([y]), gtsam.noiseModel.Isotropic.Variance(1, var)))
        for (i, j), var in zip(lf.edges.tolist(), lf.link_var.tolist(), strict=True):
            g.add(gtsam.JacobianFactor(i, -one, j, one, np.zeros(1), gtsam.noiseModel.Isotropic.Variance(1, var)))
        tree = g.eliminateMultifrontal()
        sol = tree.optimize()
        self.mean = np.array([sol.at(i)[0] for i in range(n)])
        self.var = np.array([tree.marginalCovariance(i)[0, 0] for i in range(n)])
        key_order = gtsam.Ordering()
        for i in range(n):
            key_order.push_back(i)
        self._r = np.asfortranarray(g.eliminateSequential(key_order).matrix()[0])  # [n, n] upper
        self._init_covariance()

    def _covariance(self):
        e = np.eye(len(self._r))
        y = solve_triangular(self._r, e, trans="T", check_finite=False)
        sigma = solve_triangular(self._r, y, check_finite=False)
        return 0.5 * (sigma + sigma.T)  # symmetric to the bit, as the conditioning reads it


def make_solver(cfg: FactorGraphConfig, lf: LocalFactors) -> BandedSolve | GtsamSolve:
    """The local solver for ``cfg.backend``."""
    return GtsamSolve(cfg, lf) if cfg.backend == "gtsam" else BandedSolve(cfg, lf)
