"""The roadmaps' compiled graph builders (numba): the global roadmap's node graph (and its start
node's links) and a refined segment's fine-cell window graph, as CSR arrays for scipy's
Dijkstra, shortest times between chosen nodes (``pair_times``), predecessor walks, the cells,
edges and bent edges' windows a roadmap sync recomputes and a refined segment's simplification
mask.

Why compiled: each replan builds the node graph (~500 nodes) and a few window graphs (~250
cells each); numpy needs ~20 passes and temporaries for each (~250 us per node graph, ~80 us
per window), the loops one. Entries come out in the order the numpy formulation gave them and
the costs are its operations in its order, so the searches over them are the same, ties
included. Compiled once per machine (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

# 8-neighbour steps (dy, dx) in the flat (row-major) order of the cells they reach
NEIGH8 = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)], dtype=np.int64)  # [8, 2]
DIR_INDEX = np.full((3, 3), -1, dtype=np.int64)  # [dy + 1, dx + 1] -> d (7 - d reverses d)
DIR_INDEX[tuple((NEIGH8 + 1).T)] = np.arange(8)
HALF_STRAIGHT, HALF_DIAGONAL = 0.5, math.hypot(1, 1) * 0.5  # half the length of a step, in cells


@numba.njit(cache=True, nogil=True)
def node_graph(node_xy, edge_time, frontier, blocked):  # pragma: no cover - compiled
    """The global roadmap's node graph: nodes are the cells with a position (``node_xy`` [cy, cx, 2],
    NaN where none), numbered row-major; an entry per finite ``edge_time`` [cy, cx, 8] (per
    ``NEIGH8`` direction) to a neighbour with a node, by node then direction, i.e. in (row,
    column) order. Returns (positions [N, 2], frontier and not blocked [N], coarse (cy, cx)
    [N, 2], entries per row [N + 1] (the last 0, for a start node), columns int32 [E], times [E])."""
    ny, nx = frontier.shape
    lin = np.full((ny, nx), -1, np.int64)
    n = 0
    for y in range(ny):
        for x in range(nx):
            if not np.isnan(node_xy[y, x, 0]):
                lin[y, x] = n
                n += 1
    pos = np.empty((n, 2))
    fr = np.empty(n, np.bool_)
    cidx = np.empty((n, 2), np.int64)
    counts = np.zeros(n + 1, np.int64)
    cols = np.empty(8 * n, np.int32)
    w = np.empty(8 * n)
    e = 0
    for y in range(ny):
        for x in range(nx):
            i = lin[y, x]
            if i < 0:
                continue
            pos[i, 0], pos[i, 1] = node_xy[y, x, 0], node_xy[y, x, 1]
            fr[i] = frontier[y, x] and not blocked[y, x]
            cidx[i, 0], cidx[i, 1] = y, x
            for d in range(8):
                t = edge_time[y, x, d]
                if not np.isfinite(t):
                    continue
                yy, xx = y + NEIGH8[d, 0], x + NEIGH8[d, 1]
                if yy < 0 or yy >= ny or xx < 0 or xx >= nx or lin[yy, xx] < 0:
                    continue
                cols[e], w[e] = lin[yy, xx], t
                counts[i] += 1
                e += 1
    return pos, fr, cidx, counts, cols[:e].copy(), w[:e].copy()


@numba.njit(cache=True, nogil=True)
def distances_from(pos, x, y):  # pragma: no cover - compiled
    """Distance of each point # [N, 2] from (x, y) # [N] (numpy's 2-long norm of pos - (x, y):
    sqrt(dx * dx + dy * dy))."""
    out = np.empty(len(pos))
    for i in range(len(pos)):
        dx, dy = pos[i, 0] - x, pos[i, 1] - y
        out[i] = math.sqrt(dx * dx + dy * dy)
    return out


@numba.njit(cache=True, nogil=True)
def with_start(counts, cols, w, links, link_w):  # pragma: no cover - compiled
    """The node graph's CSR arrays (``node_graph``: ``counts`` [N + 1], ``cols`` [E], ``w`` [E])
    with a start node N linked both ways to the ascending ``links`` [L] at times ``link_w`` [L]:
    N ends each linked row, and its own row lists the links in order (the canonical order).
    Returns (indptr int32 [N + 2], columns int32 [E + 2L], times [E + 2L])."""
    n, nl = len(counts) - 1, len(links)
    indptr = np.zeros(n + 2, np.int32)
    out_c = np.empty(len(cols) + 2 * nl, np.int32)
    out_w = np.empty(len(cols) + 2 * nl)
    e, src, j = 0, 0, 0
    for i in range(n):
        for _ in range(counts[i]):
            out_c[e], out_w[e] = cols[src], w[src]
            e += 1
            src += 1
        if j < nl and links[j] == i:
            out_c[e], out_w[e] = n, link_w[j]
            e += 1
            j += 1
        indptr[i + 1] = e
    for j in range(nl):
        out_c[e], out_w[e] = links[j], link_w[j]
        e += 1
    indptr[n + 1] = e
    return indptr, out_c, out_w


@numba.njit(cache=True, nogil=True)
def window_graph(ok, dist, pref_m):  # pragma: no cover - compiled
    """The fine-cell graph of a window: the ``ok`` [h, w] cells, numbered row-major, each linked to
    its ``ok`` 8-neighbours at cost step length x (1 + 3 * clearance deficit / pref) averaged over
    both ends (``dist`` [h, w]: clearance [m]; ``pref_m``: preferred clearance). A cell's entries
    list its later neighbours (ascending), then its earlier ones (ascending): the order in which
    scipy's undirected Dijkstra scans them over the pairs' upper-triangular CSR matrix (its row,
    then its transpose's), so the directed search over these entries is that search. Returns
    (indptr int32 [n + 1], columns int32 [E], costs [E], (y, x) per cell [n, 2])."""
    h, wd = ok.shape
    idx = np.full((h, wd), -1, np.int64)
    pen = np.empty((h, wd))
    p = max(pref_m, 1e-6)
    n = 0
    for y in range(h):
        for x in range(wd):
            pen[y, x] = 1.0 + 3.0 * max(pref_m - dist[y, x], 0.0) / p
            if ok[y, x]:
                idx[y, x] = n
                n += 1
    cells = np.empty((n, 2), np.int64)
    indptr = np.zeros(n + 1, np.int32)
    cols = np.empty(8 * n, np.int32)
    data = np.empty(8 * n)
    e = 0
    for y in range(h):
        for x in range(wd):
            i = idx[y, x]
            if i < 0:
                continue
            cells[i, 0], cells[i, 1] = y, x
            for later in (True, False):
                for d in range(8):
                    dy, dx = NEIGH8[d, 0], NEIGH8[d, 1]
                    if (dy > 0 or (dy == 0 and dx > 0)) != later:
                        continue
                    yy, xx = y + dy, x + dx
                    if yy < 0 or yy >= h or xx < 0 or xx >= wd or idx[yy, xx] < 0:
                        continue
                    half = HALF_DIAGONAL if dy != 0 and dx != 0 else HALF_STRAIGHT
                    cols[e], data[e] = idx[yy, xx], half * (pen[y, x] + pen[yy, xx])
                    e += 1
            indptr[i + 1] = e
    return indptr, cols[:e].copy(), data[:e].copy(), cells


@numba.njit(cache=True, nogil=True)
def path_nodes(pred, source, target):  # pragma: no cover - compiled
    """Node sequence source..target from a predecessor array [N] (negative: none) # [m]; empty if
    target is unreachable."""
    if source == target:
        out = np.empty(1, np.int64)
        out[0] = source
        return out
    m, k = 1, target
    while k != source:
        k = pred[k]
        if k < 0:
            return np.empty(0, np.int64)
        m += 1
    out = np.empty(m, np.int64)
    k = target
    for i in range(m - 1, -1, -1):
        out[i] = k
        if i:
            k = pred[k]
    return out


@numba.njit(cache=True, nogil=True)
def dependent_edges(cells, ny, nx):  # pragma: no cover - compiled
    """The edges that depend on the coarse ``cells`` [M, 2] of an ny x nx roadmap, each once: a
    cell's 8 edges and the anti-diagonal of each 2 x 2 block around it, stored from the end that
    sees the other below or to the right, within the roadmap, by (cell, direction) code. Returns
    (cy, cx, d, neighbour cy, neighbour cx) # [E] each."""
    codes = np.empty(12 * len(cells), np.int64)
    e = 0
    for i in range(len(cells)):
        y, x = cells[i, 0], cells[i, 1]
        for k in range(12):
            if k < 8:  # own edge along NEIGH8[k]
                sy, sx, dy, dx = y, x, NEIGH8[k, 0], NEIGH8[k, 1]
            else:  # the block's other diagonal: from (y + dy, x) along (-dy, dx)
                q = (0, 2, 5, 7)[k - 8]
                sy, sx, dy, dx = y + NEIGH8[q, 0], x, -NEIGH8[q, 0], NEIGH8[q, 1]
            if dy < 0 or (dy == 0 and dx < 0):  # stored from the other end
                sy, sx, dy, dx = sy + dy, sx + dx, -dy, -dx
            ty, tx = sy + dy, sx + dx
            if sy < 0 or sx < 0 or sx >= nx or ty >= ny or tx < 0 or tx >= nx:
                continue
            codes[e] = (sy * nx + sx) * 8 + DIR_INDEX[dy + 1, dx + 1]
            e += 1
    codes = np.unique(codes[:e])
    d = codes % 8
    cy, cx = codes // 8 // nx, codes // 8 % nx
    return cy, cx, d, cy + NEIGH8[d, 0], cx + NEIGH8[d, 1]


@numba.njit(cache=True, nogil=True)
def pair_windows(a_xy, b_xy, origin_xy, res, k, ny, nx):  # pragma: no cover - compiled
    """Per pair of points (# [E, 2] each): their cells (iy, ix) # [E, 2] each (``OccupancyMap.index``'s
    floor((xy - origin) / res)) and the half-open fine window (iy0, iy1, ix0, ix1) # [E, 4] of the
    k x k coarse cells spanning both, cut at the ny x nx grid's far edges."""
    m = len(a_xy)
    a_c, b_c = np.empty((m, 2), np.int64), np.empty((m, 2), np.int64)
    win = np.empty((m, 4), np.int64)
    for e in range(m):
        ay, ax = math.floor((a_xy[e, 1] - origin_xy[1]) / res), math.floor((a_xy[e, 0] - origin_xy[0]) / res)
        by, bx = math.floor((b_xy[e, 1] - origin_xy[1]) / res), math.floor((b_xy[e, 0] - origin_xy[0]) / res)
        a_c[e, 0], a_c[e, 1], b_c[e, 0], b_c[e, 1] = ay, ax, by, bx
        win[e, 0], win[e, 1] = (min(ay, by) // k) * k, min((max(ay, by) // k + 1) * k, ny)
        win[e, 2], win[e, 3] = (min(ax, bx) // k) * k, min((max(ax, bx) // k + 1) * k, nx)
    return a_c, b_c, win


@numba.njit(cache=True, nogil=True)
def clearance_mask(ok, dist, min_dist, sa, sb, r):  # pragma: no cover - compiled
    """The ``ok`` [h, w] cells with clearance ``dist`` >= ``min_dist`` or within r cells of cell
    ``sa`` or ``sb`` ((y, x) each: start and goal may sit near walls) # [h, w] bool."""
    h, w = ok.shape
    out = np.zeros((h, w), np.bool_)
    for y in range(h):
        for x in range(w):
            if ok[y, x]:
                out[y, x] = (dist[y, x] >= min_dist or (y - sa[0]) ** 2 + (x - sa[1]) ** 2 <= r * r
                             or (y - sb[0]) ** 2 + (x - sb[1]) ** 2 <= r * r)
    return out


@numba.njit(cache=True, nogil=True)
def store_changes(ok, known, fy0, fx0, k, ncy, ncx):  # pragma: no cover - compiled
    """Store the window's known-traversable cells ``ok`` [h, w] into ``known`` at (fy0, fx0) (in
    place); returns which of the window's ncy x ncx coarse cells (k x k fine cells each, from
    (fy0, fx0)) had a cell change # [ncy, ncx] bool."""
    changed = np.zeros((ncy, ncx), np.bool_)
    h, w = ok.shape
    for y in range(h):
        for x in range(w):
            if ok[y, x] != known[fy0 + y, fx0 + x]:
                known[fy0 + y, fx0 + x] = ok[y, x]
                changed[y // k, x // k] = True
    return changed


@numba.njit(cache=True, nogil=True)
def pair_times(indptr, cols, w, sources):  # pragma: no cover - compiled
    """Shortest-path lengths between the distinct ``sources`` [C] of the CSR graph (``indptr`` [N + 1],
    ``cols`` [E], non-negative ``w`` [E]; row i lists i's out-edges) # [C, C], inf where unreachable.

    A binary-heap Dijkstra from each source that stops once every source is settled. Why the
    same floats as scipy's: with non-negative weights, every correct label-setting search ends
    with d[v] = min over v's in-neighbours u settled before it of (d[u] + w), one IEEE sum each,
    which holds for a single labelling whatever order ties are settled in."""
    n, c = len(indptr) - 1, len(sources)
    slot = np.full(n, -1, np.int64)  # node -> its index among the sources
    for j in range(c):
        slot[sources[j]] = j
    out = np.full((c, c), np.inf)
    dist = np.empty(n)
    done = np.empty(n, np.bool_)
    heap_d = np.empty(len(cols) + 1)  # lazy deletion: one entry per successful relaxation at most
    heap_v = np.empty(len(cols) + 1, np.int64)
    for i in range(c):
        dist[:] = np.inf
        done[:] = False
        dist[sources[i]] = 0.0
        heap_d[0], heap_v[0] = 0.0, sources[i]
        size, left = 1, c
        while size and left:
            du, u = heap_d[0], heap_v[0]
            size -= 1
            _sift_down(heap_d, heap_v, size)
            if done[u]:
                continue
            done[u] = True
            if slot[u] >= 0:
                out[i, slot[u]] = du
                left -= 1
            for e in range(indptr[u], indptr[u + 1]):
                v = cols[e]
                dv = du + w[e]
                if dv < dist[v] and not done[v]:
                    dist[v] = dv
                    _push(heap_d, heap_v, size, dv, v)
                    size += 1
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _push(heap_d, heap_v, size, d, v):  # pragma: no cover - compiled
    """Add (d, v) to the binary min-heap of ``size`` entries."""
    k = size
    while k:
        parent = (k - 1) >> 1
        if heap_d[parent] <= d:
            break
        heap_d[k], heap_v[k] = heap_d[parent], heap_v[parent]
        k = parent
    heap_d[k], heap_v[k] = d, v


@numba.njit(cache=True, nogil=True, inline="always")
def _sift_down(heap_d, heap_v, size):  # pragma: no cover - compiled
    """Restore the heap after its root was taken: the entry at ``size`` (the old last) moves down
    from the root."""
    if size == 0:
        return
    d, v = heap_d[size], heap_v[size]
    k = 0
    while True:
        child = 2 * k + 1
        if child >= size:
            break
        if child + 1 < size and heap_d[child + 1] < heap_d[child]:
            child += 1
        if heap_d[child] >= d:
            break
        heap_d[k], heap_v[k] = heap_d[child], heap_v[child]
        k = child
    heap_d[k], heap_v[k] = d, v
