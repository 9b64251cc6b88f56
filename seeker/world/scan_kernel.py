"""The occupancy grid's compiled loops (numba): a scan's integration (ray traversal, log-odds
update and the derived layers of the cells whose occupancy flipped), a window's traversable and
frontier cells, windowed maxima, segment checks, window connectivity, and the line-of-sight simplification of
fine-cell paths.

Why compiled: a 360-ray scan visits ~20,000-30,000 half-cell samples; numpy needs a dozen
passes over them and over the touched window (about 0.8 ms per scan on a 2-core machine), the
loop one (0.15 ms of CPU per scan of a planar garage_a run, ray selection included). The
arithmetic is the numpy formulation's, operation for operation (cell = floor((pose + direction
* distance - origin) / resolution); float32 log-odds), so results do not depend on which one
computed them. Compiled once per machine (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

FREE, HIT = 1, 2  # scratch marks: a ray passed the cell / a ray ended in it (wins)


@numba.njit(cache=True, nogil=True, error_model="numpy")  # IEEE division: no zero check per sample
def integrate_rays(layers, counts, mark, pose, ranges, hit, directions, origin_xy, res, sin_max_elevation,
                   no_return_clear_m, log_odds_update, occupied_log_odds, disc_dy, disc_dx):  # pragma: no cover - compiled
    """Integrate one scan into the grid layers in place; returns (invalid rays, touched cells,
    iy0, iy1, ix0, ix1).

    ``layers``: (log_odds f32, observed, occupied, inflated) [ny, nx]; ``counts``: (occupied cells
    within the disc per cell [ny + 2m, nx + 2m] (padded by the disc radius m), occupied cells per
    row [ny], per column [nx]); ``mark`` [ny, nx] uint8 scratch, all zero (left zero). The scan:
    ``pose`` [3], per ray [R] ``ranges``, ``hit``, body-yaw-frame ``directions`` [R, 3]; rays with
    a non-finite range or direction are invalid, those steeper than the elevation limit, without
    horizontal extent or with a range <= 0 are not mapped. ``log_odds_update``: f32 (miss, hit,
    clamp); ``occupied_log_odds`` f32; ``disc_dy, disc_dx`` [D] inflation disc offsets."""
    log_odds, observed, occupied, inflated = layers
    infl_count, occ_rows, occ_cols = counts
    miss, gain, clamp = log_odds_update
    ny, nx = log_odds.shape
    px, py = pose[0], pose[1]
    ox, oy = origin_xy[0], origin_xy[1]
    m = (infl_count.shape[0] - ny) // 2
    # the rays to map, in the world frame: direction, horizontal range, free length
    n_rays = len(ranges)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dwx, dwy = np.empty(n_rays), np.empty(n_rays)
    end_r, free_len = np.empty(n_rays), np.empty(n_rays)
    ret = np.empty(n_rays, np.bool_)
    invalid, n_use, longest = 0, 0, 0.0
    for k in range(n_rays):
        dx, dy, dz = directions[k, 0], directions[k, 1], directions[k, 2]
        if not (math.isfinite(ranges[k]) and math.isfinite(dx) and math.isfinite(dy) and math.isfinite(dz)):
            invalid += 1
            continue
        horiz = math.sqrt(dx * dx + dy * dy)
        if not (abs(dz) <= sin_max_elevation * math.sqrt((dx * dx + dy * dy) + dz * dz) and horiz > 1e-6 and ranges[k] > 0):
            continue
        ux, uy = dx / horiz, dy / horiz
        dwx[n_use], dwy[n_use] = c * ux - s * uy, s * ux + c * uy
        r = ranges[k] * horiz
        f = r - 0.75 * res if hit[k] else min(r, no_return_clear_m)
        end_r[n_use], ret[n_use], free_len[n_use] = r, hit[k], max(f, 0.0)
        longest = max(longest, free_len[n_use])
        n_use += 1
    if n_use == 0:
        return invalid, 0, 0, 0, 0, 0
    step = 0.5 * res
    t = np.arange(int(math.ceil(longest / step)) + 1) * step  # [S] sample distances
    n_free = np.empty(n_use, np.int64)  # per ray: samples with t < its free length
    for k in range(n_use):
        n_free[k] = np.searchsorted(t, free_len[k])
    ty = np.empty(n_free.sum() + n_use, np.int64)  # touched cells
    tx = np.empty_like(ty)
    n = 0
    for k in range(n_use):  # returns first: a cell with a return is not cleared by another ray
        if ret[k]:
            ix = int(math.floor((px + dwx[k] * end_r[k] - ox) / res))
            iy = int(math.floor((py + dwy[k] * end_r[k] - oy) / res))
            if 0 <= iy < ny and 0 <= ix < nx and mark[iy, ix] != HIT:
                mark[iy, ix] = HIT
                ty[n], tx[n] = iy, ix
                n += 1
    cx, cy = np.empty(len(t), np.int64), np.empty(len(t), np.int64)  # one ray's sample cells
    for k in range(n_use):
        ns, ax, ay = n_free[k], dwx[k], dwy[k]
        for i in range(ns):  # branch-free, so the compiler vectorises it
            cx[i] = int(math.floor((px + ax * t[i] - ox) / res))
            cy[i] = int(math.floor((py + ay * t[i] - oy) / res))
        nd, lx, ly = 0, -1, -1
        for i in range(ns):  # branch-free: each run of samples in one cell kept once (the mark test is the slow part)
            ix, iy = cx[i], cy[i]
            cx[nd], cy[nd] = ix, iy
            nd += (ix != lx) | (iy != ly)
            lx, ly = ix, iy
        # branch-free too (whether a cell is new is unpredictable): a cell outside the map reads and
        # rewrites a border cell unchanged; one not new is kept in ty, tx only until the next
        for i in range(nd):
            ix, iy = cx[i], cy[i]
            inside = (iy >= 0) & (iy < ny) & (ix >= 0) & (ix < nx)
            jy, jx = min(max(iy, 0), ny - 1), min(max(ix, 0), nx - 1)
            was = mark[jy, jx]
            new = inside & (was == 0)
            mark[jy, jx] = was | (FREE * new)
            ty[n], tx[n] = iy, ix
            n += new
    y0, y1, x0, x1 = ny, -1, nx, -1
    for j in range(n):
        iy, ix = ty[j], tx[j]
        v = log_odds[iy, ix] - miss if mark[iy, ix] == FREE else log_odds[iy, ix] + gain
        v = min(max(v, -clamp), clamp)
        log_odds[iy, ix] = v
        observed[iy, ix] = True
        mark[iy, ix] = 0
        y0, y1, x0, x1 = min(y0, iy), max(y1, iy), min(x0, ix), max(x1, ix)
        occ = v > occupied_log_odds
        if occ != occupied[iy, ix]:
            occupied[iy, ix] = occ
            d = 1 if occ else -1
            occ_rows[iy] += d
            occ_cols[ix] += d
            for q in range(len(disc_dy)):
                cy, cx = iy + disc_dy[q], ix + disc_dx[q]
                infl_count[cy + m, cx + m] += d
                if 0 <= cy < ny and 0 <= cx < nx:
                    inflated[cy, cx] = infl_count[cy + m, cx + m] > 0
    return invalid, n, y0, y1 + 1, x0, x1 + 1



@numba.njit(cache=True, nogil=True)
def longest_segment(a_xy, b_xy):  # pragma: no cover - compiled
    """The longest of the segments a -> b (``a_xy``, ``b_xy`` [N, 2], N >= 1) [m]: numpy's
    ``sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]).max()`` of ``d = b - a``, operation for operation."""
    longest = -np.inf
    for i in range(len(a_xy)):
        dx, dy = b_xy[i, 0] - a_xy[i, 0], b_xy[i, 1] - a_xy[i, 1]
        longest = max(longest, math.sqrt(dx * dx + dy * dy))
    return longest


@numba.njit(cache=True, nogil=True)
def segments_clear(a_xy, b_xy, u, skip_start_m, origin_xy, res, inflated, observed, log_odds, free_log_odds,
                   allow_unknown):  # pragma: no cover - compiled
    """Per segment a -> b (``a_xy``, ``b_xy`` [N, 2]): True where every sample point
    a + (b - a) u (``u`` [S] in [0, 1]) at least ``skip_start_m`` from a lies in a cell inside
    the grid that is not ``inflated`` and, unless ``allow_unknown``, ``observed`` with
    ``log_odds`` below ``free_log_odds`` (f32, as the layer). The arithmetic is numpy's
    formulation's, operation for operation. Returns bool [N]."""
    ny, nx = inflated.shape
    ox, oy = origin_xy[0], origin_xy[1]
    out = np.ones(len(a_xy), dtype=np.bool_)
    for i in range(len(a_xy)):
        ax, ay = a_xy[i, 0], a_xy[i, 1]
        dx, dy = b_xy[i, 0] - ax, b_xy[i, 1] - ay
        length = math.sqrt(dx * dx + dy * dy)
        for s in range(len(u)):
            if u[s] * length < skip_start_m:
                continue
            ix = int(math.floor((ax + dx * u[s] - ox) / res))
            iy = int(math.floor((ay + dy * u[s] - oy) / res))
            if not (0 <= iy < ny and 0 <= ix < nx) or inflated[iy, ix] or not (
                    allow_unknown or (observed[iy, ix] and log_odds[iy, ix] < free_log_odds)):
                out[i] = False
                break
    return out


@numba.njit(cache=True, nogil=True)
def traversable_frontier(observed, log_odds, inflated, free_log_odds, iy0, iy1, ix0, ix1, frontier):  # pragma: no cover - compiled
    """The window (iy0, iy1, ix0, ix1)'s known-traversable cells (observed, log-odds below
    ``free_log_odds`` (f32), not inflated) and, of those, the frontier ones (a 4-neighbour inside
    the grid unobserved; all False unless ``frontier``) # ([h, w] bool, [h, w] bool). Branch-free:
    a neighbour index clamped at the grid's edge reads the cell itself, observed wherever it is
    traversable."""
    ny, nx = observed.shape
    ok = np.empty((iy1 - iy0, ix1 - ix0), np.bool_)
    fr = np.zeros((iy1 - iy0, ix1 - ix0), np.bool_)
    for y in range(iy0, iy1):
        obs, lo, infl, out = observed[y], log_odds[y], inflated[y], ok[y - iy0]
        for x in range(ix0, ix1):
            out[x - ix0] = obs[x] & (lo[x] < free_log_odds) & ~infl[x]
    if frontier:
        for y in range(iy0, iy1):
            row, up, down = observed[y], observed[max(y - 1, 0)], observed[min(y + 1, ny - 1)]
            trav, out = ok[y - iy0], fr[y - iy0]
            for x in range(ix0, ix1):
                seen = up[x] & down[x] & row[max(x - 1, 0)] & row[min(x + 1, nx - 1)]
                out[x - ix0] = trav[x - ix0] & ~seen
    return ok, fr


@numba.njit(cache=True, nogil=True)
def window_max(layer, iy, ix, k):  # pragma: no cover - compiled
    """Per cell (``iy``, ``ix`` # [N] each) the maximum of ``layer`` over its (2k + 1)^2 window,
    inf where the window leaves the grid # [N] float64."""
    ny, nx = layer.shape
    out = np.empty(len(iy))
    for i in range(len(iy)):
        y0, x0 = iy[i] - k, ix[i] - k
        if y0 < 0 or x0 < 0 or y0 + 2 * k >= ny or x0 + 2 * k >= nx:
            out[i] = np.inf
            continue
        top = -np.inf
        for y in range(y0, y0 + 2 * k + 1):
            for x in range(x0, x0 + 2 * k + 1):
                v = np.float64(layer[y, x])
                if v > top:
                    top = v
        out[i] = top
    return out


@numba.njit(cache=True, nogil=True)
def simplify_cells(mask, cells):  # pragma: no cover - compiled
    """Greedy line-of-sight simplification of a cell path ``cells`` # [m, 2] (iy, ix) inside the
    boolean ``mask``: from each kept cell, the farthest later one whose straight line stays in the
    mask. A line a -> b is sampled at 2 max(|dy|, |dx|) + 2 points rounded to cells as
    ``numpy.rint(numpy.linspace(a, b, n))`` rounds them, operation for operation. Returns the
    indices of the kept cells # [k]."""
    keep = [0]
    i = 0
    last = len(cells) - 1
    while i < last:
        j = last
        while j > i + 1 and not _line_in_mask(mask, cells[i, 0], cells[i, 1], cells[j, 0], cells[j, 1]):
            j -= 1
        keep.append(j)
        i = j
    return np.array(keep, dtype=np.int64)


@numba.njit(cache=True, nogil=True)
def _line_in_mask(mask, ay, ax, by, bx):  # pragma: no cover - compiled
    n = max(abs(by - ay), abs(bx - ax)) * 2 + 2
    step_y, step_x = (by - ay) / (n - 1), (bx - ax) / (n - 1)  # linspace's step
    for t in range(n - 1):
        if not mask[int(np.rint(t * step_y + ay)), int(np.rint(t * step_x + ax))]:
            return False
    return mask[by, bx]  # linspace's last sample is the end itself


@numba.njit(cache=True, nogil=True)
def windows_connected(ok, a_cells, b_cells, windows):  # pragma: no cover - compiled
    """Per pair e: are cells ``a_cells[e]`` and ``b_cells[e]`` (iy, ix) 8-connected through
    ``ok`` cells inside the half-open window ``windows[e]`` (iy0, iy1, ix0, ix1)? (Flood fill from
    a; False when a or b is not ``ok``.) Returns bool [E]."""
    out = np.zeros(len(a_cells), dtype=np.bool_)
    for e in range(len(a_cells)):
        y0, y1, x0, x1 = windows[e, 0], windows[e, 1], windows[e, 2], windows[e, 3]
        ay, ax, by, bx = a_cells[e, 0], a_cells[e, 1], b_cells[e, 0], b_cells[e, 1]
        if not (ok[ay, ax] and ok[by, bx]):
            continue
        h, w = y1 - y0, x1 - x0
        seen = np.zeros((h, w), dtype=np.bool_)
        stack = np.empty(h * w, dtype=np.int64)
        seen[ay - y0, ax - x0] = True
        stack[0] = (ay - y0) * w + (ax - x0)
        top = 1
        while top > 0 and not seen[by - y0, bx - x0]:
            top -= 1
            cy, cx = divmod(stack[top], w)
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    ny, nx = cy + dy, cx + dx
                    if 0 <= ny < h and 0 <= nx < w and not seen[ny, nx] and ok[y0 + ny, x0 + nx]:
                        seen[ny, nx] = True
                        stack[top] = ny * w + nx
                        top += 1
        out[e] = seen[by - y0, bx - x0]
    return out


@numba.njit(cache=True, nogil=True)
def polyline_lengths(w):  # pragma: no cover - compiled
    """Segments of the polyline # [k, 2]: (w[i + 1] - w[i] # [k - 1, 2], their lengths (numpy's
    2-long norm: sqrt(x * x + y * y)) # [k - 1], the running arc length from 0 # [k])."""
    k = len(w)
    seg = np.empty((max(k - 1, 0), 2))
    lens = np.empty(max(k - 1, 0))
    cum = np.zeros(max(k, 1))
    for i in range(k - 1):
        sx, sy = w[i + 1, 0] - w[i, 0], w[i + 1, 1] - w[i, 1]
        seg[i, 0], seg[i, 1] = sx, sy
        lens[i] = math.sqrt(sx * sx + sy * sy)
        cum[i + 1] = cum[i] + lens[i]
    return seg, lens, cum


@numba.njit(cache=True, nogil=True)
def polyline_cells(w, seg, lens, cum, total, n, skip_m, origin_xy, res, inflated, observed, mark):  # pragma: no cover - compiled
    """The distinct cells that ``n`` evenly spaced samples of the polyline ``w`` # [k, 2] read
    beyond arc length ``skip_m`` (``seg``, ``lens`` [k-1] its segments and their lengths, ``cum``
    [k] the arc length at each waypoint, ``total`` numpy's sum of ``lens``; samples at
    ``numpy.linspace(0, total, n)``, placed as
    ``WorldBelief.path_success_probability``'s numpy formulation places them, operation for
    operation). ``mark`` [ny, nx] uint8 scratch, all zero (left zero). Returns (samples kept (up to
    the first blocked one), any of them outside the grid or in an ``inflated`` cell, distinct
    cells not ``observed``, observed ones)."""
    ny, nx = inflated.shape
    ox, oy = origin_xy[0], origin_xy[1]
    step = total / (n - 1)
    last_seg = len(seg) - 1
    cells = np.empty(n, dtype=np.int64)
    n_cells, kept, blocked = 0, 0, False
    k = 0
    for i in range(n):
        s = i * step + 0.0 if i < n - 1 else total
        while k + 1 < len(cum) and cum[k + 1] <= s:  # searchsorted(cum, s, "right") - 1: s never decreases
            k += 1
        if not s > skip_m:
            continue
        kk = min(max(k, 0), last_seg)
        length = lens[kk]
        frac = (s - cum[kk]) / max(length, 1e-12) if length > 0 else 0.0
        ix = int(math.floor((w[kk, 0] + seg[kk, 0] * frac - ox) / res))
        iy = int(math.floor((w[kk, 1] + seg[kk, 1] * frac - oy) / res))
        kept += 1
        if not (0 <= iy < ny and 0 <= ix < nx) or inflated[iy, ix]:
            blocked = True
            break
        if mark[iy, ix] == 0:
            mark[iy, ix] = 1
            cells[n_cells] = iy * nx + ix
            n_cells += 1
    n_unknown = 0
    for c in range(n_cells):
        iy, ix = cells[c] // nx, cells[c] % nx
        mark[iy, ix] = 0
        if not observed[iy, ix]:
            n_unknown += 1
    return kept, blocked, n_unknown, n_cells - n_unknown


@numba.njit(cache=True, nogil=True)
def coarse_nodes(ok, fr, k, offs, cy0, cx0, origin_xy, res, min_frontier, node_xy, frontier):  # pragma: no cover - compiled
    """The global roadmap's nodes of the coarse cells (``k`` x ``k`` fine cells) from (``cy0``,
    ``cx0``) on, written in place: per coarse cell of the known-traversable mask ``ok`` (fine
    cells, zero-padded to whole coarse cells) its node (``node_xy`` [.., .., 2]) at the centre of
    the first ``ok`` cell in the order ``offs`` [k*k, 2] (NaN if none), and whether it is a
    frontier (``frontier``): a node with ``min_frontier`` cells of ``fr`` (frontier cells, not
    padded) or more."""
    ny, nx = ok.shape[0] // k, ok.shape[1] // k
    fh, fw = fr.shape
    for i in range(ny):
        for j in range(nx):
            first = -1
            for q in range(len(offs)):
                if ok[i * k + offs[q, 0], j * k + offs[q, 1]]:
                    first = q
                    break
            if first >= 0:
                node_xy[cy0 + i, cx0 + j, 0] = origin_xy[0] + ((cx0 + j) * k + offs[first, 1] + 0.5) * res
                node_xy[cy0 + i, cx0 + j, 1] = origin_xy[1] + ((cy0 + i) * k + offs[first, 0] + 0.5) * res
            else:
                node_xy[cy0 + i, cx0 + j, 0] = np.nan
                node_xy[cy0 + i, cx0 + j, 1] = np.nan
            n_fr = 0
            for y in range(i * k, min((i + 1) * k, fh)):
                for x in range(j * k, min((j + 1) * k, fw)):
                    n_fr += fr[y, x]
            frontier[cy0 + i, cx0 + j] = first >= 0 and n_fr >= min_frontier
