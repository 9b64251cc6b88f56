"""Local IRM: a metre-level lattice around the robot (``build_local_roadmap`` ->
``seeker.belief.base.LocalRoadmap``), 8-connected between traversable nodes, each edge's straight
segment checked on the inflated grid (unknown space counts as traversable; obstacles never), with
nodes in an obstacle margin snapped into doorways where that joins lattice parts.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

from seeker.belief.base import LocalRoadmap, grid_links, neighbours_csr
from seeker.world.grid import OccupancyMap
from seeker.world.roadmap import RoadmapConfig

_SNAP_CLEARANCE_CAP_M = 0.4  # a snapped lattice node prefers clearance up to this [m]


def build_local_roadmap(grid: OccupancyMap, robot_xy_m: np.ndarray, config: RoadmapConfig) -> LocalRoadmap:
    """The local lattice centred on the lattice point nearest the robot (world-aligned, so
    consecutive roadmaps share node positions). ``p_occ`` is the max occupancy probability within
    a quarter spacing of the node (0.5 unknown)."""
    s = config.local_spacing_m
    rows, cols = config.local_rows, config.local_cols
    c = np.round(np.asarray(robot_xy_m, dtype=float)[:2] / s) * s
    xs = c[0] + (np.arange(cols) - (cols - 1) / 2) * s
    ys = c[1] + (np.arange(rows) - (rows - 1) / 2) * s
    pos = np.column_stack([np.tile(xs, rows), np.repeat(ys, cols)])  # [rows*cols, 2] row-major
    p_occ = grid.occupancy_probability_at(pos, half_width_m=0.25 * s)
    trav = grid.traversable_at(pos)
    e_all, nbr_ptr, nbr_idx = _lattice_pairs(rows, cols)
    e = e_all[trav[e_all[:, 0]] & trav[e_all[:, 1]]]
    if len(e):
        e = e[grid.segment_clear(pos[e[:, 0]], pos[e[:, 1]], allow_unknown=True)]
    if config.snap_radius_frac > 0:
        lattice_pos = pos
        pos, e = _snap_passages(grid, pos, trav, e, e_all, nbr_ptr, nbr_idx, config.snap_radius_frac * s)
        moved = np.flatnonzero(np.any(pos != lattice_pos, axis=1))
        if len(moved):  # the occupancy of a node depends on its position only
            p_occ[moved] = grid.occupancy_probability_at(pos[moved], half_width_m=0.25 * s)
    return LocalRoadmap(positions_m=pos, p_occ=np.clip(p_occ, 0.0, 1.0), edges=e.astype(np.int64).reshape(-1, 2), center_m=c, shape=(rows, cols))


@functools.cache
def _lattice_pairs(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 8-neighbour pairs of a row-major ``rows`` x ``cols`` lattice (``grid_links``) and per
    node its neighbours in CSR form (``neighbours_csr``: node i's are
    ``nbr_idx[nbr_ptr[i]:nbr_ptr[i + 1]]``). Read-only (shared by every lattice of that shape)."""
    e = grid_links(rows, cols)
    nbr_ptr, nbr_idx = neighbours_csr(rows * cols, e)
    nbr_ptr.flags.writeable = nbr_idx.flags.writeable = False
    return e, nbr_ptr, nbr_idx


@numba.njit(cache=True, nogil=True)
def _components(n, edges):  # pragma: no cover - compiled
    """Connected-component label per node # [n] of the undirected ``edges`` # [e, 2] (union-find;
    a component's label is its smallest node)."""
    root = np.arange(n)
    for k in range(len(edges)):
        a, b = edges[k, 0], edges[k, 1]
        while root[a] != a:
            a = root[a]
        while root[b] != b:
            b = root[b]
        if a < b:
            root[b] = a
        elif b < a:
            root[a] = b
    for i in range(n):  # roots are smaller than their members: one pass in index order resolves all
        root[i] = root[root[i]]
    return root


@numba.njit(cache=True, nogil=True)
def _snap_targets(iy, ix, node_m, inflated, origin_m, res, pad, gap, radius_m, cap_m):  # pragma: no cover - compiled
    """Per candidate node b (cell iy[b], ix[b], position node_m[b]; # [B], [B], [B, 2]): the free
    cell centre of its (2 pad + 1)^2 window within ``radius_m`` that maximizes min(clearance,
    cap_m) - 0.05 distance (the first in row-major order on ties), and whether there is one.
    Clearance is the Euclidean distance to the nearest inflated cell of the window (exact, as
    an exact distance transform gives it); only values up to ``cap_m`` matter, so only the cells
    within ``gap`` >= cap_m / res cells are searched. Returns (best [B, 2], keep [B])."""
    n = len(iy)
    w = 2 * pad + 1
    best = np.zeros((n, 2))
    keep = np.zeros(n, dtype=np.bool_)
    for b in range(n):
        y0, x0 = iy[b] - pad, ix[b] - pad
        top = -np.inf
        for u in range(w):
            cy = origin_m[1] + (y0 + u + 0.5) * res
            oy = cy - node_m[b, 1]
            for v in range(w):
                if inflated[y0 + u, x0 + v]:
                    continue
                cx = origin_m[0] + (x0 + v + 0.5) * res
                ox = cx - node_m[b, 0]
                dist = np.sqrt(ox * ox + oy * oy)
                if not dist <= radius_m + 1e-9:
                    continue
                d2 = -1
                for du in range(max(-gap, -u), min(gap, w - 1 - u) + 1):
                    for dv in range(max(-gap, -v), min(gap, w - 1 - v) + 1):
                        if inflated[y0 + u + du, x0 + v + dv]:
                            e2 = du * du + dv * dv
                            if d2 < 0 or e2 < d2:
                                d2 = e2
                clear = cap_m if d2 < 0 else min(np.sqrt(np.float64(d2)) * res, cap_m)
                score = clear - 0.05 * dist
                if score > top:
                    top = score
                    best[b, 0], best[b, 1] = cx, cy
                    keep[b] = True
    return best, keep


def _snap_passages(grid: OccupancyMap, pos: np.ndarray, trav: np.ndarray, e: np.ndarray, e_all: np.ndarray,
                   nbr_ptr: np.ndarray, nbr_idx: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Doorway-aware lattice: a lattice node inside an obstacle margin is moved (within
    ``radius_m``) to the free cell of most clearance near it, but only where that joins lattice
    parts that are not connected otherwise (a 1.2 m door between two lattice columns has no node
    of the world-aligned lattice in its free gap, so the local policy could never pass it; next to
    a plain wall nothing moves). ``nbr_ptr``, ``nbr_idx``: the lattice neighbours (``_lattice_pairs``).
    Returns (positions [n, 2], edges [e, 2])."""
    n = len(pos)
    blocked = np.nonzero(~trav)[0]
    if len(blocked) == 0 or len(e) == 0:
        return pos, e
    lab = _components(n, e)
    # lattice neighbours of each blocked node (from the full 8-neighbour pair list)
    src = np.concatenate([e_all[:, 0], e_all[:, 1]])
    dst = np.concatenate([e_all[:, 1], e_all[:, 0]])
    # only blocked nodes whose traversable neighbours lie in two or more components can join
    # anything (joining merges components, so the loop below never needs more)
    to_trav = ~trav[src] & trav[dst]
    lab_lo, lab_hi = np.full(n, n), np.full(n, -1)
    np.minimum.at(lab_lo, src[to_trav], lab[dst[to_trav]])
    np.maximum.at(lab_hi, src[to_trav], lab[dst[to_trav]])
    blocked = blocked[lab_hi[blocked] > lab_lo[blocked]]
    res = grid.resolution_m
    r = max(1, int(math.ceil(radius_m / res)))
    pad = r + 3
    iy, ix = grid.index(pos[blocked])
    inside = (iy >= pad) & (ix >= pad) & (iy + pad + 1 <= grid.shape[0]) & (ix + pad + 1 <= grid.shape[1])
    blocked, iy, ix = blocked[inside], iy[inside], ix[inside]
    if len(blocked) == 0:
        return pos, e
    best, keep = _snap_targets(iy, ix, pos[blocked], grid.inflated, grid.origin_m, float(res), pad,
                               int(math.ceil(_SNAP_CLEARANCE_CAP_M / res)), float(radius_m), _SNAP_CLEARANCE_CAP_M)
    blocked, best = blocked[keep], best[keep]
    if len(blocked) == 0:
        return pos, e
    pos, new_edges = _join_parts(blocked, best, pos, trav, lab, nbr_ptr, nbr_idx, grid.origin_m, float(res), grid.inflated)
    if len(new_edges):
        e = np.concatenate([e, new_edges.astype(e.dtype)])
    return pos, e


@numba.njit(cache=True, nogil=True)
def _join_parts(blocked, best, pos, trav, lab, nbr_ptr, nbr_idx, origin_m, res, inflated):  # pragma: no cover - compiled
    """Snap candidates ``blocked`` # [B] (in order) to ``best`` # [B, 2] where the clear straight
    links from there to their traversable lattice neighbours join two or more components of
    ``lab`` # [n] (updated as parts merge, each to its smallest label). A link is clear when
    every sample of it, evenly spaced at most half a cell apart along the longest link of that
    candidate (``numpy.linspace``'s points, as ``OccupancyMap.segment_clear`` samples it), lies
    in the grid and outside ``inflated`` (unknown space counts as traversable). Returns
    (positions [n, 2], a copy; the links added [m, 2], (min, max) node pairs)."""
    ny, nx = inflated.shape
    ox, oy = origin_m[0], origin_m[1]
    lattice = pos  # links run to the lattice positions (no neighbour of a candidate moves)
    pos = pos.copy()
    out = np.empty((0, 2), dtype=np.int64)
    nb = np.empty(8, dtype=np.int64)
    link = np.empty(8, dtype=np.bool_)
    for c in range(len(blocked)):
        i = blocked[c]
        m = 0
        for t in range(nbr_ptr[i], nbr_ptr[i + 1]):
            if trav[nbr_idx[t]]:
                nb[m] = nbr_idx[t]
                m += 1
        # join only where the neighbours span two components and the clear links reach two
        first, many = -1, False
        for t in range(m):
            if first < 0:
                first = lab[nb[t]]
            elif lab[nb[t]] != first:
                many = True
        if not many:
            continue
        qx, qy = best[c, 0], best[c, 1]
        longest = 0.0
        for t in range(m):
            dx, dy = lattice[nb[t], 0] - qx, lattice[nb[t], 1] - qy
            longest = max(longest, math.sqrt(dx * dx + dy * dy))
        n_s = max(int(math.ceil(longest / (0.5 * res))) + 1, 2)
        step = 1.0 / (n_s - 1)
        for t in range(m):
            dx, dy = lattice[nb[t], 0] - qx, lattice[nb[t], 1] - qy
            ok = True
            for k in range(n_s):
                u = 1.0 if k == n_s - 1 else k * step + 0.0
                ix = int(math.floor((qx + dx * u - ox) / res))
                iy = int(math.floor((qy + dy * u - oy) / res))
                if not (0 <= iy < ny and 0 <= ix < nx) or inflated[iy, ix]:
                    ok = False
                    break
            link[t] = ok
        lo, hi = -1, -1
        for t in range(m):
            if link[t]:
                lt = lab[nb[t]]
                lo = lt if lo < 0 else min(lo, lt)
                hi = max(hi, lt)
        if lo == hi:
            continue
        joined = np.zeros(len(lab), dtype=np.bool_)  # labels being merged, by label value
        for t in range(m):
            if link[t]:
                joined[lab[nb[t]]] = True
        pos[i, 0], pos[i, 1] = qx, qy
        for v in range(len(lab)):
            if joined[lab[v]]:
                lab[v] = lo
        lab[i] = lo
        grow = 0
        for t in range(m):
            if link[t]:
                grow += 1
        add = np.empty((out.shape[0] + grow, 2), dtype=np.int64)
        add[: out.shape[0]] = out
        r = out.shape[0]
        for t in range(m):
            if link[t]:
                add[r, 0], add[r, 1] = min(i, nb[t]), max(i, nb[t])
                r += 1
        out = add
    return pos, out
