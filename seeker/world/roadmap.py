"""Information roadmaps built from the occupancy map (their configuration, and the global one).

* Local IRM: a metre-level lattice around the robot (``seeker.world.lattice``).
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

from seeker.world.grid import OccupancyMap
from seeker.world.roadmap_kernel import (
    clearance_mask,
    dependent_edges,
    distances_from,
    node_graph,
    pair_times,
    pair_windows,
    path_nodes,
    store_changes,
    window_graph,
    with_start,
)
from seeker.world.scan_kernel import coarse_nodes, simplify_cells, windows_connected

_DETOUR = 1.4  # travel-time factor of an edge without a straight line between its nodes
_SEGMENT_CACHE_SIZE = 4096  # refined segments remembered (emptied when full)
_NOT_FRONTIER = np.zeros(1, dtype=bool)  # the start node's frontier flag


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
        # fine offsets inside a coarse cell sorted by distance to its centre (representative choice)
        oy, ox = np.mgrid[0 : self.k, 0 : self.k]
        d = (oy + 0.5 - self.k / 2) ** 2 + (ox + 0.5 - self.k / 2) ** 2
        order = np.argsort(d.ravel(), kind="stable")
        self._offs = np.stack([oy.ravel()[order], ox.ravel()[order]], axis=1)  # [k*k, 2]
        self._ok = np.zeros(grid.shape, dtype=bool)  # known-traversable cells as of the last update
        # refined segments so far: (a, b) -> (the cells the refinement read, its path)
        self._segments: dict[tuple[bytes, bytes], tuple[tuple[np.ndarray, np.ndarray], np.ndarray | None]] = {}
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
        m = g.inflate_cells + 1
        iy0, iy1, ix0, ix1 = window
        cy0, cy1 = max((iy0 - m) // k, 0), min((iy1 + m - 1) // k + 1, self.cshape[0])
        cx0, cx1 = max((ix0 - m) // k, 0), min((ix1 + m - 1) // k + 1, self.cshape[1])
        fy0, fy1, fx0, fx1 = cy0 * k, min(cy1 * k, g.shape[0]), cx0 * k, min(cx1 * k, g.shape[1])
        ok, fr = g.traversable_and_frontier((fy0, fy1, fx0, fx1))  # [h, w] each
        changed = store_changes(ok, self._ok, fy0, fx0, k, cy1 - cy0, cx1 - cx0)  # [cy, cx]
        pad = ((0, (cy1 - cy0) * k - ok.shape[0]), (0, (cx1 - cx0) * k - ok.shape[1]))
        if pad[0][1] or pad[1][1]:  # the window ends at the grid's edge inside a coarse cell
            ok = np.pad(ok, pad)
        self._update_nodes(cy0, cx0, ok, fr)
        self._update_edges(np.argwhere(changed) + (cy0, cx0))

    def _update_nodes(self, cy0, cx0, ok: np.ndarray, fr: np.ndarray) -> None:
        """Nodes and frontier flags of the coarse cells from (cy0, cx0) that ``ok`` covers: their
        known-traversable fine mask, zero-padded to whole coarse cells, and ``fr`` their frontier
        cells (not padded)."""
        g = self.grid
        coarse_nodes(ok, fr, self.k, self._offs, cy0, cx0, g.origin_m, float(g.resolution_m), self.config.min_frontier_cells,
                     self.node_xy, self.frontier)

    def _update_edges(self, cells: np.ndarray) -> None:
        """Recompute every edge that depends on a coarse cell in ``cells`` # [M, 2]: its 8 edges,
        and the diagonals of the 2 x 2 blocks around it (a diagonal edge's segment and window
        cover all four cells of its block). Both directions are stored."""
        if len(cells) == 0:
            return
        cy, cx, d, ny_, nx_ = dependent_edges(cells, *self.cshape)  # [E] each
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
        known-traversable cells inside the fine window of their coarse cells?"""
        g = self.grid
        a_cells, b_cells, windows = pair_windows(np.ascontiguousarray(a_xy, dtype=float), np.ascontiguousarray(b_xy, dtype=float),
                                                 g.origin_m, float(g.resolution_m), self.k, *g.shape)
        return windows_connected(self._ok, a_cells, b_cells, windows)

    def _segment_cells(self, a_xy: np.ndarray, b_xy: np.ndarray):
        """What a refined segment a -> b reads of the grid: (iy0, ix0 of its fine-cell window (the
        coarse cells of a and b), a's and b's cell in it, the window's known-traversable mask # [h, w],
        the occupied cells of the window grown by ``_clearance_cells`` # [h', w'])."""
        g, k = self.grid, self.k
        (ay, ax), (by, bx) = g.cell(*a_xy.tolist()), g.cell(*b_xy.tolist())
        y0 = (min(ay, by) // k) * k
        x0 = (min(ax, bx) // k) * k
        y1 = min((max(ay, by) // k + 1) * k, g.shape[0])
        x1 = min((max(ax, bx) // k + 1) * k, g.shape[1])
        m = self._clearance_cells()
        occ = g.occupied[max(y0 - m, 0) : min(y1 + m, g.shape[0]), max(x0 - m, 0) : min(x1 + m, g.shape[1])]
        return y0, x0, (ay - y0, ax - x0), (by - y0, bx - x0), g.known_traversable((y0, y1, x0, x1)), occ

    def _clearance_cells(self) -> int:
        """Fine cells beyond a segment's window whose obstacles its clearance sees."""
        return max(1, int(math.ceil(self.config.preferred_clearance_m / self.grid.resolution_m)) + 1)

    def _window_path(self, y0: int, x0: int, sa, sb, ok: np.ndarray, occ: np.ndarray) -> np.ndarray | None:
        """Shortest 8-connected fine-cell path from cell ``sa`` to ``sb`` of the window at (y0, x0)
        with known-traversable mask ``ok`` and occupied cells ``occ`` (``_segment_cells``) # [m, 2]
        world positions, or None. It prefers cells with ``preferred_clearance_m`` to the nearest
        obstacle (door centres, not jambs: the body is longer than the inflation radius) and falls
        back to the plain traversable cells where that does not connect; simplified by line of
        sight in that mask."""
        if not (ok[sa] and ok[sb]):
            return None
        g = self.grid
        m = self._clearance_cells()
        dist = ndimage.distance_transform_edt(~occ) * g.resolution_m
        oy, ox = y0 - max(y0 - m, 0), x0 - max(x0 - m, 0)
        dist = dist[oy : oy + ok.shape[0], ox : ox + ok.shape[1]]
        cells = _cheapest(ok, dist, sa, sb, self.config.preferred_clearance_m)
        if cells is None:
            return None
        # simplify without going below the path's own bottleneck clearance (or the preferred one)
        d_path = dist[cells[:, 0], cells[:, 1]]
        inner = d_path[2:-2] if len(d_path) > 4 else d_path
        floor = min(self.config.preferred_clearance_m, float(inner.min()) if len(inner) else 0.0)
        mask = clearance_mask(ok, dist, floor - 1e-9, np.asarray(sa, dtype=np.int64), np.asarray(sb, dtype=np.int64), m)
        cells = cells[simplify_cells(mask, cells)]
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
            p = self._refined_segment(w[i], w[i + 1])
            if p is not None and len(p) > 2:
                out.extend(p[1:-1])
            out.append(w[i + 1])
        out.extend(w[n + 1 :])
        return np.asarray(out)

    def _refined_segment(self, a_xy: np.ndarray, b_xy: np.ndarray) -> np.ndarray | None:
        """``_window_path`` for the segment a -> b, remembered with the cells it read and reused
        while they are unchanged (the segments between roadmap nodes recur from replan to replan)."""
        y0, x0, sa, sb, ok, occ = self._segment_cells(a_xy, b_xy)
        key = (a_xy.tobytes(), b_xy.tobytes())
        hit = self._segments.get(key)
        if hit is not None and np.array_equal(hit[0][0], ok) and np.array_equal(hit[0][1], occ):
            return hit[1]
        path = self._window_path(y0, x0, sa, sb, ok, occ)
        if len(self._segments) >= _SEGMENT_CACHE_SIZE:
            self._segments.clear()
        self._segments[key] = ((ok, occ.copy()), path)
        return path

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

        Returns (csr_matrix [N(+1), N(+1)] in canonical (row, column) order, symmetric (both
        directions of an edge, one time), positions [N(+1), 2], frontier flags [N(+1)], coarse
        (cy, cx) per node [N, 2])."""
        pos, fr, cidx, counts, cols, w = node_graph(self.node_xy, self.edge_time, self.frontier, self.blocked)
        n = len(pos)
        if start_xy_m is not None:
            s = np.asarray(start_xy_m, dtype=float)[:2]
            dist = distances_from(pos, float(s[0]), float(s[1]))  # [N]
            cand = np.nonzero(dist <= self.config.start_link_radius_m)[0]
            links = cand
            if len(cand):
                clear = self.grid.segment_clear(np.repeat(s[None], len(cand), 0), pos[cand], allow_unknown=True, skip_start_m=self.grid.config.robot_radius_m + 0.1)
                links = cand[clear]  # ascending
                if len(links) == 0:  # fall back to the nearest node so the robot is never cut off
                    links = cand[np.argsort(dist[cand])[:1]]
            indptr, cols, w = with_start(counts, cols, w, links, dist[links] / self.config.nominal_speed_mps + 1e-3)
            pos, fr = np.concatenate([pos, s[None]]), np.concatenate([fr, _NOT_FRONTIER])
            n += 1
        else:
            indptr = np.zeros(n + 1, dtype=np.int32)
            np.cumsum(counts[:n], out=indptr[1:])
        return csr_matrix((w, cols, indptr), shape=(n, n)), pos, fr, cidx


def _cheapest(ok: np.ndarray, dist: np.ndarray, sa, sb, pref_m: float) -> np.ndarray | None:
    """Cheapest 8-connected path in ``ok``: step length x (1 + 3 * clearance deficit / pref)."""
    if not (ok[sa] and ok[sb]):
        return None
    indptr, cols, cost, cells = window_graph(ok, dist, float(pref_m))
    n = len(cells)
    flat = ok.ravel()  # a cell's number: the ok cells before it in row-major order
    s, t = (int(np.count_nonzero(flat[: c[0] * ok.shape[1] + c[1]])) for c in (sa, sb))
    _, pred = dijkstra(csr_matrix((cost, cols, indptr), shape=(n, n)), directed=True, indices=s, return_predecessors=True)
    path = path_nodes(pred, s, t)
    return cells[path] if len(path) else None


def extract_path(pred: np.ndarray, source: int, target: int) -> list[int]:
    """Node sequence source..target from a predecessor array ([] if unreachable)."""
    return path_nodes(pred, int(source), int(target)).tolist()


def travel_times(graph: csr_matrix, nodes: np.ndarray) -> np.ndarray:
    """Shortest travel times between the distinct ``nodes`` [C] of a ``GlobalRoadmap.graph`` # [C, C]
    (inf where unreachable): scipy's Dijkstra's numbers, from searches that stop once every one
    of ``nodes`` is reached (``pair_times``)."""
    return pair_times(graph.indptr, graph.indices, graph.data, np.asarray(nodes, dtype=np.int64))
