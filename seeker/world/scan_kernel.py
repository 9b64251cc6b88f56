"""The occupancy grid's compiled loops (numba): a scan's integration (ray traversal, log-odds
update and the derived layers of the cells whose occupancy flipped) and segment checks.

Why compiled: a 360-ray scan visits ~30,000 half-cell samples; numpy needs a dozen passes over
them and over the touched window (about 0.8 ms per scan on a 2-core machine), the loop one
(well under 0.3 ms). The arithmetic is the numpy formulation's, operation for operation (cell
= floor((pose + direction * distance - origin) / resolution); float32 log-odds), so results do
not depend on which one computed them. Compiled once per machine (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

FREE, HIT = 1, 2  # scratch marks: a ray passed the cell / a ray ended in it (wins)


@numba.njit(cache=True, nogil=True, error_model="numpy")  # IEEE division: no zero check per sample
def integrate_rays(layers, counts, mark, touched, pose_xy, dwx, dwy, free_len, end_r, hit, t, origin_xy, res,
                   log_odds_update, occupied_log_odds, disc_dy, disc_dx):  # pragma: no cover - compiled
    """Integrate one scan into the grid layers in place; returns (touched cells, iy0, iy1, ix0, ix1).

    ``layers``: (log_odds f32, observed, occupied, inflated) [ny, nx]; ``counts``: (occupied cells
    within the disc per cell [ny + 2m, nx + 2m] (padded by the disc radius m), occupied cells per
    row [ny], per column [nx]); ``mark`` [ny, nx] uint8 scratch, all zero (left zero);
    ``touched`` [>= samples + rays] int64 scratch. Per ray [R]: world direction ``dwx, dwy``,
    ``free_len`` (samples at ``t`` [S] below it clear their cell), ``end_r`` and ``hit`` (the
    cell at ``end_r`` holds a return). ``log_odds_update``: f32 (miss, hit, clamp);
    ``occupied_log_odds`` f32; ``disc_dy, disc_dx`` [D] inflation disc offsets."""
    log_odds, observed, occupied, inflated = layers
    infl_count, occ_rows, occ_cols = counts
    miss, gain, clamp = log_odds_update
    ny, nx = log_odds.shape
    px, py = pose_xy[0], pose_xy[1]
    ox, oy = origin_xy[0], origin_xy[1]
    m = (infl_count.shape[0] - ny) // 2
    n = 0
    for k in range(len(dwx)):  # returns first: a cell with a return is not cleared by another ray
        if hit[k]:
            ix = int(math.floor((px + dwx[k] * end_r[k] - ox) / res))
            iy = int(math.floor((py + dwy[k] * end_r[k] - oy) / res))
            if 0 <= iy < ny and 0 <= ix < nx and mark[iy, ix] != HIT:
                mark[iy, ix] = HIT
                touched[n] = iy * nx + ix
                n += 1
    for k in range(len(dwx)):
        for i in range(len(t)):
            if not t[i] < free_len[k]:
                break
            ix = int(math.floor((px + dwx[k] * t[i] - ox) / res))
            iy = int(math.floor((py + dwy[k] * t[i] - oy) / res))
            if 0 <= iy < ny and 0 <= ix < nx and mark[iy, ix] == 0:
                mark[iy, ix] = FREE
                touched[n] = iy * nx + ix
                n += 1
    y0, y1, x0, x1 = ny, -1, nx, -1
    for j in range(n):
        iy, ix = touched[j] // nx, touched[j] % nx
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
    return n, y0, y1 + 1, x0, x1 + 1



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
