"""Information roadmaps built from the occupancy map.

* Local IRM: a metre-level lattice around the robot (``build_local_roadmap`` ->
  ``seeker.belief.base.LocalRoadmap``), 8-connected between traversable nodes, each edge's straight
  segment checked on the inflated grid (unknown space counts as traversable; obstacles never).
* Global IRM (``GlobalRoadmap``): a sparse topological graph over known free space, one node per
  coarse cell of ``node_spacing_m`` (the free, traversable fine cell nearest the coarse-cell centre),
  edges to the 8 coarse neighbours whose straight segment lies in known free space, weighted by the
  travel time at ``nominal_speed_mps``; frontier nodes are those whose coarse cell holds frontier
  cells. It is updated incrementally in the coarse cells a scan touched.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from seeker.belief.base import LocalRoadmap
from seeker.world.grid import OccupancyMap

_NEIGH8 = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]  # (dy, dx); 7 - d reverses d
_NEIGH8_ARR = np.array(_NEIGH8)  # [8, 2]
_DIR_INDEX = np.full((3, 3), -1, dtype=np.int64)  # [dy + 1, dx + 1] -> d
_DIR_INDEX[tuple((_NEIGH8_ARR + 1).T)] = np.arange(8)
_DETOUR = 1.4  # travel-time factor of an edge without a straight line between its nodes
_SNAP_CLEARANCE_CAP_M = 0.4  # a snapped lattice node prefers clearance up to this [m]


class RoadmapConfig(BaseModel):
    """Local lattice and global roadmap parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    local_rows: int = Field(15, ge=3, le=101, description="local lattice rows (n)")
    local_cols: int = Field(15, ge=3, le=101, description="local lattice columns (m)")
    local_spacing_m: float = Field(1.0, gt=0.1, description="local lattice spacing [m]")
    node_spacing_m: float = Field(2.0, gt=0.2, description="global roadmap coarse cell size [m]")
    nominal_speed_mps: float = Field(0.8, gt=0, description="speed used for edge travel times [m/s]")
    min_frontier_cells: int = Field(3, ge=1, description="frontier cells a coarse cell needs to be a frontier node")
    start_link_radius_m: float = Field(4.5, gt=0, description="robot-to-node connection radius when planning [m]")
    snap_radius_frac: float = Field(0.5, ge=0, le=0.7, description="a local lattice node inside an obstacle margin moves up to this x spacing to free space where that joins otherwise unconnected lattice parts (doorways); 0 disables")
    preferred_clearance_m: float = Field(0.5, ge=0, description="refined paths keep this clearance from obstacles where they can (door centres) [m]")


def build_local_roadmap(grid: OccupancyMap, robot_xy_m: np.ndarray, config: RoadmapConfig) -> LocalRoadmap:
    """The local lattice centred on the lattice point nearest the robot (world-aligned, so
    consecutive roadmaps share node positions). ``p_occ`` is the max occupancy probability within
    a quarter spacing of the node (0.5 unknown)."""
    s = config.local_spacing_m
    rows, cols = config.local_rows, config.local_cols
    c = np.round(np.asarray(robot_xy_m, dtype=float)[:2] / s) * s
    xs = c[0] + (np.arange(cols) - (cols - 1) / 2) * s
    ys = c[1] + (np.arange(rows) - (rows - 1) / 2) * s
    gx, gy = np.meshgrid(xs, ys)
    pos = np.stack([gx.ravel(), gy.ravel()], axis=1)  # [rows*cols, 2] row-major
    p_occ = grid.occupancy_probability_at(pos, half_width_m=0.25 * s)
    trav = grid.traversable_at(pos)
    idx = np.arange(rows * cols).reshape(rows, cols)
    pairs = []
    for dy, dx in [(0, 1), (1, 0), (1, 1), (1, -1)]:  # dy >= 0: each undirected pair once
        xa = slice(0, cols - dx) if dx >= 0 else slice(-dx, cols)
        xb = slice(dx, cols) if dx >= 0 else slice(0, cols + dx)
        a, b = idx[0 : rows - dy, xa], idx[dy:rows, xb]
        pairs.append(np.stack([a.ravel(), b.ravel()], axis=1))
    e = np.concatenate(pairs)
    e_all = e
    e = e[trav[e[:, 0]] & trav[e[:, 1]]]
    if len(e):
        e = e[grid.segment_clear(pos[e[:, 0]], pos[e[:, 1]], allow_unknown=True)]
    if config.snap_radius_frac > 0:
        pos, e = _snap_passages(grid, pos, trav, e, e_all, config.snap_radius_frac * s)
        p_occ = grid.occupancy_probability_at(pos, half_width_m=0.25 * s)
    return LocalRoadmap(positions_m=pos, p_occ=np.clip(p_occ, 0.0, 1.0), edges=e.astype(np.int64).reshape(-1, 2), center_m=c, shape=(rows, cols))


def _snap_passages(grid: OccupancyMap, pos: np.ndarray, trav: np.ndarray, e: np.ndarray, e_all: np.ndarray,
                   radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Doorway-aware lattice: a lattice node inside an obstacle margin is moved (within
    ``radius_m``) to the free cell of most clearance near it, but only where that joins lattice
    parts that are not connected otherwise (a 1.2 m door between two lattice columns has no node
    of the world-aligned lattice in its free gap, so the local policy could never pass it; next to
    a plain wall nothing moves). Returns (positions [n, 2], edges [e, 2])."""
    from scipy.sparse.csgraph import connected_components

    n = len(pos)
    blocked = np.nonzero(~trav)[0]
    if len(blocked) == 0 or len(e) == 0:
        return pos, e
    ncomp, lab = connected_components(csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    # lattice neighbours of each blocked node (from the full 8-neighbour pair list)
    src = np.concatenate([e_all[:, 0], e_all[:, 1]])
    dst = np.concatenate([e_all[:, 1], e_all[:, 0]])
    # only blocked nodes whose traversable neighbours lie in two or more components can join
    # anything (joining merges components, so the loop below never needs more)
    to_trav = ~trav[src] & trav[dst]
    lab_lo, lab_hi = np.full(n, ncomp), np.full(n, -1)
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
    # every candidate's (2 pad + 1)^2 window at once: free cells, clearance, distance to the node
    w = 2 * pad + 1
    offs = np.arange(-pad, pad + 1)
    wy, wx = iy[:, None, None] + offs[None, :, None], ix[:, None, None] + offs[None, None, :]  # [B, w, 1], [B, 1, w]
    free = ~grid.inflated[wy, wx]  # [B, w, w]
    # clearance in one transform: windows stacked with free rows between them, as many as the
    # capped clearance spans, so no window sees another's margin within the cap (each node's own
    # cell is a margin cell, so every window has one)
    gap = int(math.ceil(_SNAP_CLEARANCE_CAP_M / res))
    stack = np.concatenate([free, np.ones((len(blocked), gap, w), dtype=bool)], axis=1).reshape(-1, w)
    clear = (ndimage.distance_transform_edt(stack) * res).reshape(len(blocked), w + gap, w)[:, :w]
    cc = np.stack(np.broadcast_arrays(grid.origin_m[0] + (wx + 0.5) * res, grid.origin_m[1] + (wy + 0.5) * res), axis=-1)  # [B, w, w, 2]
    dist = np.linalg.norm(cc - pos[blocked][:, None, None, :], axis=-1)
    ok = free & (dist <= radius_m + 1e-9)
    score = np.where(ok, np.minimum(clear, _SNAP_CLEARANCE_CAP_M) - 0.05 * dist, -np.inf).reshape(len(blocked), -1)
    best = cc.reshape(len(blocked), -1, 2)[np.arange(len(blocked)), np.argmax(score, axis=1)]  # [B, 2]
    keep = ok.any(axis=(1, 2))
    blocked, best = blocked[keep], best[keep]
    if len(blocked) == 0:
        return pos, e
    nbs = [nb[trav[nb]] for nb in (dst[src == i] for i in blocked)]
    links = _links_clear(grid, best, pos, nbs)
    pos = pos.copy()
    new_edges = []
    for i, q, nb, link in zip(blocked, best, nbs, links, strict=True):
        if len(np.unique(lab[nb])) < 2:
            continue  # nothing to join (any more)
        joined = np.unique(lab[nb[link]])
        if len(joined) < 2:
            continue
        pos[i] = q
        lab[np.isin(lab, joined)] = joined[0]
        lab[i] = joined[0]
        new_edges += [(min(i, j), max(i, j)) for j in nb[link]]
    if new_edges:
        e = np.concatenate([e, np.asarray(new_edges, dtype=e.dtype).reshape(-1, 2)])
    return pos, e


def _links_clear(grid: OccupancyMap, q: np.ndarray, pos: np.ndarray, nbs: list[np.ndarray]) -> list[np.ndarray]:
    """Per snapped position q[b] (# [B, 2]): which segments q[b] -> pos[nbs[b]] are clear, each
    node's segments sampled as ``segment_clear`` samples them in one call of their own (every half
    cell of the longest), in one call per sample count."""
    n = len(q)
    starts = np.repeat(q, [len(nb) for nb in nbs], axis=0)  # [L, 2]
    ends = pos[np.concatenate(nbs)]
    owner = np.repeat(np.arange(n), [len(nb) for nb in nbs])
    length = np.linalg.norm(ends - starts, axis=1)
    longest = np.zeros(n)
    np.maximum.at(longest, owner, length)
    n_samples = (np.ceil(longest / (0.5 * grid.resolution_m)) + 1).astype(int)[owner]
    clear = np.zeros(len(owner), dtype=bool)
    for k in np.unique(n_samples):
        sel = n_samples == k
        clear[sel] = grid.segment_clear(starts[sel], ends[sel], allow_unknown=True, n_samples=int(k))
    return np.split(clear, np.cumsum([len(nb) for nb in nbs])[:-1])


class GlobalRoadmap:
    """Sparse topological graph of the explored space; see the module docstring."""

    def __init__(self, grid: OccupancyMap, config: RoadmapConfig):
        self.grid = grid
        self.config = config
        self.k = max(1, int(round(config.node_spacing_m / grid.resolution_m)))  # fine cells per coarse cell
        self.cshape = (math.ceil(grid.shape[0] / self.k), math.ceil(grid.shape[1] / self.k))
        self.node_xy = np.full(self.cshape + (2,), np.nan)  # [cy, cx, 2] NaN where no node
        self.frontier = np.zeros(self.cshape, dtype=bool)
        self.edge_time = np.full(self.cshape + (8,), np.inf)  # travel time to each of 8 neighbours [s]
        self.blocked = np.zeros(self.cshape, dtype=bool)  # marked unreachable by the agent
        self.version = 0
        # fine offsets inside a coarse cell sorted by distance to its centre (representative choice)
        oy, ox = np.mgrid[0 : self.k, 0 : self.k]
        d = (oy + 0.5 - self.k / 2) ** 2 + (ox + 0.5 - self.k / 2) ** 2
        order = np.argsort(d.ravel(), kind="stable")
        self._offs = np.stack([oy.ravel()[order], ox.ravel()[order]], axis=1)  # [k*k, 2]
        self._offs_flat = self._offs[:, 0] * self.k + self._offs[:, 1]
        self._ok = np.zeros(grid.shape, dtype=bool)  # known-traversable cells as of the last update
        # every edge samples its segment as densely as the longest possible one (two diagonal
        # coarse cells apart), so an edge's value does not depend on which edges share its batch
        self._edge_samples = int(math.ceil(math.hypot(2 * self.k - 1, 2 * self.k - 1) * 2)) + 1

    # ---- incremental update ---------------------------------------------------------------------
    def update(self, window: tuple[int, int, int, int] | None) -> None:
        """Bring the roadmap up to date after scans that touched the fine ``window``: frontier flags
        in the coarse cells overlapping it (grown by the inflation margin); nodes and edges only of
        the coarse cells whose known-traversable cells changed (an edge depends on nothing else)."""
        if window is None:
            return
        g, k = self.grid, self.k
        m = g._inflate_cells + 1
        iy0, iy1, ix0, ix1 = window
        cy0, cy1 = max((iy0 - m) // k, 0), min((iy1 + m - 1) // k + 1, self.cshape[0])
        cx0, cx1 = max((ix0 - m) // k, 0), min((ix1 + m - 1) // k + 1, self.cshape[1])
        fy0, fy1, fx0, fx1 = cy0 * k, min(cy1 * k, g.shape[0]), cx0 * k, min(cx1 * k, g.shape[1])
        ok = g.known_traversable((fy0, fy1, fx0, fx1))
        diff = ok != self._ok[fy0:fy1, fx0:fx1]
        self._ok[fy0:fy1, fx0:fx1] = ok
        pad = ((0, (cy1 - cy0) * k - ok.shape[0]), (0, (cx1 - cx0) * k - ok.shape[1]))
        ok, diff = np.pad(ok, pad), np.pad(diff, pad)
        self._update_nodes(cy0, cy1, cx0, cx1, ok)
        changed = np.argwhere(diff.reshape(cy1 - cy0, k, cx1 - cx0, k).any(axis=(1, 3))) + (cy0, cx0)  # [M, 2]
        self._update_edges(changed)
        self.version += 1

    def _update_nodes(self, cy0, cy1, cx0, cx1, ok: np.ndarray) -> None:
        """Nodes and frontier flags of coarse cells [cy0, cy1) x [cx0, cx1); ``ok`` is their
        known-traversable fine mask, zero-padded to whole coarse cells."""
        g, k = self.grid, self.k
        fy0, fy1 = cy0 * k, min(cy1 * k, g.shape[0])
        fx0, fx1 = cx0 * k, min(cx1 * k, g.shape[1])
        fr = g.frontier_cells((fy0, fy1, fx0, fx1))
        fr = np.pad(fr, ((0, ok.shape[0] - fr.shape[0]), (0, ok.shape[1] - fr.shape[1])))
        ny, nx = cy1 - cy0, cx1 - cx0
        blocks = ok.reshape(ny, k, nx, k).transpose(0, 2, 1, 3).reshape(ny, nx, k * k)
        ordered = blocks[:, :, self._offs_flat]  # [ny, nx, k*k] in centre-distance order
        has = ordered.any(axis=2)
        first = ordered.argmax(axis=2)
        oy, ox = self._offs[first, 0], self._offs[first, 1]
        cyy, cxx = np.mgrid[cy0:cy1, cx0:cx1]
        xy = g.cell_center(cyy * k + oy, cxx * k + ox)
        xy[~has] = np.nan
        self.node_xy[cy0:cy1, cx0:cx1] = xy
        nfr = fr.reshape(ny, k, nx, k).sum(axis=(1, 3))
        self.frontier[cy0:cy1, cx0:cx1] = has & (nfr >= self.config.min_frontier_cells)

    def _update_edges(self, cells: np.ndarray) -> None:
        """Recompute every edge that depends on a coarse cell in ``cells`` # [M, 2]: its 8 edges,
        and the diagonals of the 2 x 2 blocks around it (a diagonal edge's segment and window
        cover all four cells of its block). Both directions are stored."""
        if len(cells) == 0:
            return
        diag = _NEIGH8_ARR[[0, 2, 5, 7]]  # [4, 2]
        # own edges (cell, d), and the anti-diagonal of each block: from cell + (dy, 0) along (-dy, dx)
        src = np.concatenate([np.repeat(cells, 8, axis=0), (cells[:, None, :] + diag * (1, 0)).reshape(-1, 2)])
        step = np.concatenate([np.tile(_NEIGH8_ARR, (len(cells), 1)), np.tile(diag * (-1, 1), (len(cells), 1))])
        dst = src + step
        # canonical form: stored from the end that sees the other below or to the right (d >= 4)
        flip = (step[:, 0] < 0) | ((step[:, 0] == 0) & (step[:, 1] < 0))
        src, dst = np.where(flip[:, None], dst, src), np.where(flip[:, None], src, dst)
        ny, nx = self.cshape
        inb = (src[:, 0] >= 0) & (src[:, 1] >= 0) & (src[:, 1] < nx) & (dst[:, 0] < ny) & (dst[:, 1] >= 0) & (dst[:, 1] < nx)
        code = np.unique((src[inb, 0] * nx + src[inb, 1]) * 8 + _DIR_INDEX[tuple((dst[inb] - src[inb] + 1).T)])
        cy, cx, d = code // 8 // nx, code // 8 % nx, code % 8
        ny_, nx_ = cy + _NEIGH8_ARR[d, 0], cx + _NEIGH8_ARR[d, 1]
        a, b = self.node_xy[cy, cx], self.node_xy[ny_, nx_]  # [E, 2]
        t = np.full(len(d), np.inf)
        both = ~np.isnan(a[:, 0]) & ~np.isnan(b[:, 0])
        if np.any(both):
            ab, bb = a[both], b[both]
            clear = self.grid.segment_clear(ab, bb, allow_unknown=False, n_samples=self._edge_samples)
            tb = np.linalg.norm(bb - ab, axis=1) / self.config.nominal_speed_mps
            # no straight line (a door, a corner): connected through free cells inside the two
            # coarse cells' window? Then the edge exists with a detour factor; ``refine_path``
            # finds the way.
            bent = np.nonzero(~clear)[0]
            if len(bent):
                conn = self._windows_connected(ab[bent], bb[bent])
                tb[bent] = np.where(conn, tb[bent] * _DETOUR, np.inf)
            t[both] = tb
        self.edge_time[cy, cx, d] = t
        self.edge_time[ny_, nx_, 7 - d] = t  # symmetric

    def _windows_connected(self, a_xy: np.ndarray, b_xy: np.ndarray) -> np.ndarray:
        """Per pair of neighbouring nodes (# [E, 2] each): are they 8-connected through
        known-traversable cells inside the fine window of their coarse cells? All windows are
        stacked (separated by empty rows) and labelled in one call."""
        g, k = self.grid, self.k
        ay, ax = g.index(a_xy)
        by, bx = g.index(b_xy)
        y0, x0 = (np.minimum(ay, by) // k) * k, (np.minimum(ax, bx) // k) * k  # [E]
        y1 = np.minimum((np.maximum(ay, by) // k + 1) * k, g.shape[0])
        x1 = np.minimum((np.maximum(ax, bx) // k + 1) * k, g.shape[1])
        span = 2 * k
        yy = y0[:, None] + np.arange(span + 1)  # [E, 2k+1]: the last row separates windows
        xx = x0[:, None] + np.arange(span)  # [E, 2k]
        vy = (yy < y1[:, None]) & (np.arange(span + 1) < span)
        vx = xx < x1[:, None]
        win = self._ok[np.minimum(yy, g.shape[0] - 1)[:, :, None], np.minimum(xx, g.shape[1] - 1)[:, None, :]]
        win &= vy[:, :, None] & vx[:, None, :]  # [E, 2k+1, 2k]
        lab, _ = ndimage.label(win.reshape(-1, span), structure=np.ones((3, 3), dtype=bool))
        lab = lab.reshape(win.shape)
        e = np.arange(len(ay))
        la, lb = lab[e, ay - y0, ax - x0], lab[e, by - y0, bx - x0]
        return (la > 0) & (la == lb)

    def _window(self, a_xy: np.ndarray, b_xy: np.ndarray):
        """Fine-cell window covering the coarse cells of a and b: (iy0, ix0, passable mask)."""
        g, k = self.grid, self.k
        (ay,), (ax,) = g.index(a_xy[None])
        (by,), (bx,) = g.index(b_xy[None])
        y0 = (min(ay, by) // k) * k
        x0 = (min(ax, bx) // k) * k
        y1 = min((max(ay, by) // k + 1) * k, g.shape[0])
        x1 = min((max(ax, bx) // k + 1) * k, g.shape[1])
        return y0, x0, g.known_traversable((y0, y1, x0, x1)), (ay - y0, ax - x0), (by - y0, bx - x0)

    def _window_path(self, a_xy: np.ndarray, b_xy: np.ndarray) -> np.ndarray | None:
        """Shortest 8-connected fine-cell path a -> b inside their window # [m, 2], or None. It
        prefers cells with ``preferred_clearance_m`` to the nearest obstacle (door centres, not
        jambs: the body is longer than the inflation radius) and falls back to the plain
        traversable cells where that does not connect; simplified by line of sight in that mask."""
        y0, x0, ok, sa, sb = self._window(a_xy, b_xy)
        if not (ok[sa] and ok[sb]):
            return None
        g = self.grid
        m = max(1, int(math.ceil(self.config.preferred_clearance_m / g.resolution_m)) + 1)
        Y0, X0 = max(y0 - m, 0), max(x0 - m, 0)
        Y1, X1 = min(y0 + ok.shape[0] + m, g.shape[0]), min(x0 + ok.shape[1] + m, g.shape[1])
        dist = ndimage.distance_transform_edt(~g.occupied[Y0:Y1, X0:X1]) * g.resolution_m
        dist = dist[y0 - Y0 : y0 - Y0 + ok.shape[0], x0 - X0 : x0 - X0 + ok.shape[1]]
        cells = _cheapest(ok, dist, sa, sb, self.config.preferred_clearance_m)
        if cells is None:
            return None
        # simplify without going below the path's own bottleneck clearance (or the preferred one)
        d_path = dist[cells[:, 0], cells[:, 1]]
        inner = d_path[2:-2] if len(d_path) > 4 else d_path
        floor = min(self.config.preferred_clearance_m, float(inner.min()) if len(inner) else 0.0)
        mask = ok & ((dist >= floor - 1e-9) | _disc_around(ok.shape, (sa, sb), m))
        cells = _simplify_cells(mask, cells)
        return g.cell_center(cells[:, 0] + y0, cells[:, 1] + x0)

    def refine_path(self, waypoints_m: np.ndarray, max_segments: int = 8) -> np.ndarray:
        """Re-route the first ``max_segments`` segments along fine-grid paths that keep the
        preferred clearance where they can (doors, corners); the rest are kept. # [k, 2] -> [k', 2]"""
        w = np.atleast_2d(np.asarray(waypoints_m, dtype=float))
        if len(w) < 2:
            return w
        n = min(len(w) - 1, max_segments)
        out = [w[0]]
        for i in range(n):
            # every executed segment is re-routed through its window so it keeps the preferred
            # clearance (a straight node-to-node segment may graze a door jamb)
            p = self._window_path(w[i], w[i + 1])
            if p is not None and len(p) > 2:
                out.extend(p[1:-1])
            out.append(w[i + 1])
        out.extend(w[n + 1 :])
        return np.asarray(out)

    # ---- queries --------------------------------------------------------------------------------
    def nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions [N, 2], frontier flags [N]) of all current nodes."""
        ok = ~np.isnan(self.node_xy[..., 0])
        return self.node_xy[ok], self.frontier[ok]

    def frontier_positions(self) -> np.ndarray:
        """Frontier node positions # [F, 2] (blocked ones excluded)."""
        ok = ~np.isnan(self.node_xy[..., 0]) & self.frontier & ~self.blocked
        return self.node_xy[ok]

    def n_edges(self) -> int:
        return int(np.isfinite(self.edge_time).sum() // 2)

    def block_near(self, xy_m: np.ndarray, radius_m: float = 1.5) -> None:
        """Mark coarse cells within ``radius_m`` of a point unreachable as targets (stuck recovery)."""
        c = np.floor((np.asarray(xy_m)[:2] - self.grid.origin_m) / (self.k * self.grid.resolution_m)).astype(int)
        r = int(math.ceil(radius_m / (self.k * self.grid.resolution_m)))
        y0, y1 = max(c[1] - r, 0), min(c[1] + r + 1, self.cshape[0])
        x0, x1 = max(c[0] - r, 0), min(c[0] + r + 1, self.cshape[1])
        self.blocked[y0:y1, x0:x1] = True

    def graph(self, start_xy_m: np.ndarray | None = None):
        """Sparse travel-time graph over the current nodes, plus (last index) a virtual start node
        linked to nodes within ``start_link_radius_m`` by clear segments (the first robot radius
        is not checked: the robot may stand in the inflation margin).

        Returns (csr_matrix [N(+1), N(+1)], positions [N(+1), 2], frontier flags [N(+1)],
        coarse (cy, cx) per node [N, 2])."""
        ok = ~np.isnan(self.node_xy[..., 0])
        cidx = np.argwhere(ok)  # [N, 2]
        n = len(cidx)
        lin = -np.ones(self.cshape, dtype=np.int64)
        lin[ok] = np.arange(n)
        pos = self.node_xy[ok]
        rows, cols, w = [], [], []
        for d, (dy, dx) in enumerate(_NEIGH8):
            t = self.edge_time[cidx[:, 0], cidx[:, 1], d]
            good = np.isfinite(t)
            src = np.nonzero(good)[0]
            ty, tx = cidx[good, 0] + dy, cidx[good, 1] + dx
            dst = lin[ty, tx]
            keep = dst >= 0
            rows.append(src[keep])
            cols.append(dst[keep])
            w.append(t[good][keep])
        fr = self.frontier[ok] & ~self.blocked[ok]
        if start_xy_m is not None:
            s = np.asarray(start_xy_m, dtype=float)[:2]
            dist = np.linalg.norm(pos - s, axis=1) if n else np.zeros(0)
            cand = np.nonzero(dist <= self.config.start_link_radius_m)[0]
            if len(cand):
                clear = self.grid.segment_clear(np.repeat(s[None], len(cand), 0), pos[cand], allow_unknown=True, skip_start_m=self.grid.config.robot_radius_m + 0.1)
                cand_ok = cand[clear]
                if len(cand_ok) == 0:  # fall back to the nearest node so the robot is never cut off
                    cand_ok = cand[np.argsort(dist[cand])[:1]]
                rows += [np.full(len(cand_ok), n), cand_ok]
                cols += [cand_ok, np.full(len(cand_ok), n)]
                tt = dist[cand_ok] / self.config.nominal_speed_mps + 1e-3
                w += [tt, tt]
            pos = np.vstack([pos, s[None]])
            fr = np.append(fr, False)
            n += 1
        r = np.concatenate(rows) if rows else np.zeros(0, int)
        c = np.concatenate(cols) if cols else np.zeros(0, int)
        ww = np.concatenate(w) if w else np.zeros(0)
        mat = csr_matrix((ww, (r, c)), shape=(n, n))
        return mat, pos, fr, cidx


def _disc_around(shape, centres, r: int) -> np.ndarray:
    """Cells within r of any of the given (y, x) cells (start and goal may sit near walls)."""
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    out = np.zeros(shape, dtype=bool)
    for cy, cx in centres:
        out |= (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
    return out


def _cheapest(ok: np.ndarray, dist: np.ndarray, sa, sb, pref_m: float) -> np.ndarray | None:
    """Cheapest 8-connected path in ``ok``: step length x (1 + 3 * clearance deficit / pref)."""
    h, w = ok.shape
    if not (ok[sa] and ok[sb]):
        return None
    idx = -np.ones((h, w), dtype=np.int64)
    idx[ok] = np.arange(int(ok.sum()))
    pen = 1.0 + 3.0 * np.clip(pref_m - dist, 0.0, None) / max(pref_m, 1e-6)
    rows, cols, wts = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = ok[max(0, -dy) : h - max(0, dy), max(0, -dx) : w - max(0, dx)]
        b = ok[max(0, dy) : h - max(0, -dy), max(0, dx) : w - max(0, -dx)]
        both = a & b
        ia = idx[max(0, -dy) : h - max(0, dy), max(0, -dx) : w - max(0, dx)][both]
        ib = idx[max(0, dy) : h - max(0, -dy), max(0, dx) : w - max(0, -dx)][both]
        pa = pen[max(0, -dy) : h - max(0, dy), max(0, -dx) : w - max(0, dx)][both]
        pb = pen[max(0, dy) : h - max(0, -dy), max(0, dx) : w - max(0, -dx)][both]
        rows.append(ia)
        cols.append(ib)
        wts.append(math.hypot(dy, dx) * 0.5 * (pa + pb))
    n = int(ok.sum())
    mat = csr_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    s, t = int(idx[sa]), int(idx[sb])
    _, pred = dijkstra(mat, directed=False, indices=s, return_predecessors=True)
    path = extract_path(pred, s, t)
    if not path:
        return None
    yy, xx = np.nonzero(ok)
    order = np.argsort(idx[ok])  # idx increases in row-major order of ok cells
    yy, xx = yy[order], xx[order]
    return np.stack([yy[path], xx[path]], axis=1)


def _line_in_mask(mask: np.ndarray, a, b) -> bool:
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1])) * 2) + 2
    ys = np.rint(np.linspace(a[0], b[0], n)).astype(int)
    xs = np.rint(np.linspace(a[1], b[1], n)).astype(int)
    return bool(np.all(mask[ys, xs]))


def _simplify_cells(mask: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight simplification of a cell path, staying inside ``mask``."""
    out = [cells[0]]
    i = 0
    while i < len(cells) - 1:
        j = len(cells) - 1
        while j > i + 1 and not _line_in_mask(mask, cells[i], cells[j]):
            j -= 1
        out.append(cells[j])
        i = j
    return np.asarray(out)


def shortest_paths_from(mat: csr_matrix, source: int) -> tuple[np.ndarray, np.ndarray]:
    """(travel times [N], predecessors [N]) from one node (inf / -9999 where unreachable)."""
    d, pred = dijkstra(mat, directed=False, indices=source, return_predecessors=True)
    return d, pred


def extract_path(pred: np.ndarray, source: int, target: int) -> list[int]:
    """Node sequence source..target from a predecessor array ([] if unreachable)."""
    if source == target:
        return [source]
    path = [target]
    while path[-1] != source:
        p = pred[path[-1]]
        if p < 0:
            return []
        path.append(int(p))
    return path[::-1]
