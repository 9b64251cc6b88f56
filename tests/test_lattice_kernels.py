"""The local lattice's compiled doorway snap against references: the window scorer
(seeker.world.lattice._snap_targets) against scipy's exact Euclidean distance transform, one window
at a time; the joining of lattice parts (_join_parts) against its formulation on
OccupancyMap.segment_clear."""

import math

import numpy as np
import pytest
from scipy import ndimage

from seeker.world import GridConfig
from seeker.world.grid import OccupancyMap
from seeker.world.lattice import (
    _SNAP_CLEARANCE_CAP_M,
    _components,
    _join_parts,
    _lattice_pairs,
    _snap_targets,
)


def _reference(iy, ix, node_m, inflated, origin_m, res, pad, radius_m, cap_m):
    """Per node: the free window cell within radius_m maximizing min(EDT clearance, cap) - 0.05 d
    (numpy's argmax: the first maximum in row-major order), or None."""
    out = []
    offs = np.arange(-pad, pad + 1)
    for y, x, q in zip(iy, ix, node_m, strict=True):
        free = ~inflated[y - pad : y + pad + 1, x - pad : x + pad + 1]
        clear = ndimage.distance_transform_edt(free) * res if not free.all() else np.full(free.shape, np.inf)
        cx = origin_m[0] + (x + offs[None, :] + 0.5) * res
        cy = origin_m[1] + (y + offs[:, None] + 0.5) * res
        cx, cy = np.broadcast_arrays(cx, cy)
        dist = np.sqrt((cx - q[0]) ** 2 + (cy - q[1]) ** 2)
        ok = free & (dist <= radius_m + 1e-9)
        if not ok.any():
            out.append(None)
            continue
        score = np.where(ok, np.minimum(clear, cap_m) - 0.05 * dist, -np.inf)
        k = np.argmax(score)
        out.append((cx.flat[k], cy.flat[k]))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_snap_targets_equal_distance_transform_reference(seed):
    """Random clutter (blobs and wall strips, some windows all obstacle): the same target to the
    bit, and the same nodes without one."""
    rng = np.random.default_rng(seed)
    res, pad, radius_m = 0.2, 6, 0.5
    shape = (60, 70)
    inflated = rng.random(shape) < 0.08
    inflated = ndimage.binary_dilation(inflated, iterations=int(rng.integers(1, 3)))
    inflated[20:23, :] = True  # a wall with a door
    inflated[20:23, 30:36] = False
    inflated[40:55, 5:20] = True  # a solid block: windows without a free cell
    origin_m = np.array([-3.1, 2.05])
    n = 40
    iy = rng.integers(pad, shape[0] - pad, n)
    ix = rng.integers(pad, shape[1] - pad, n)
    iy[:3], ix[:3] = 47, 12  # inside the block
    node_m = np.stack([origin_m[0] + (ix + rng.random(n)) * res, origin_m[1] + (iy + rng.random(n)) * res], axis=1)
    gap = int(math.ceil(_SNAP_CLEARANCE_CAP_M / res))
    best, keep = _snap_targets(iy, ix, node_m, inflated, origin_m, res, pad, gap, radius_m, _SNAP_CLEARANCE_CAP_M)
    ref = _reference(iy, ix, node_m, inflated, origin_m, res, pad, radius_m, _SNAP_CLEARANCE_CAP_M)
    assert not keep[:3].any()
    assert keep.sum() > n // 2
    for b, r in enumerate(ref):
        assert keep[b] == (r is not None)
        if r is not None:
            assert (best[b, 0], best[b, 1]) == r


def _join_reference(grid, blocked, best, pos, trav, lab, nbr_ptr, nbr_idx):
    """The Python formulation: links of each candidate checked by OccupancyMap.segment_clear, all
    sampled as finely as that candidate's longest link, then joined in order."""
    lab = lab.copy()
    nbs = [nbr_idx[nbr_ptr[i] : nbr_ptr[i + 1]] for i in blocked.tolist()]
    nbs = [nb[trav[nb]] for nb in nbs]
    links = []
    for q, nb in zip(best, nbs, strict=True):
        if len(nb) == 0:
            links.append(np.zeros(0, dtype=bool))
            continue
        longest = np.linalg.norm(pos[nb] - q, axis=1).max()
        k = int(np.ceil(longest / (0.5 * grid.resolution_m)) + 1)
        links.append(grid.segment_clear(np.repeat(q[None], len(nb), 0), pos[nb], allow_unknown=True, n_samples=k))
    pos = pos.copy()
    new_edges = []
    for i, q, nb, link in zip(blocked.tolist(), best, nbs, links, strict=True):
        if len(set(lab[nb].tolist())) < 2:
            continue
        joined = sorted(set(lab[nb[link]].tolist()))
        if len(joined) < 2:
            continue
        pos[i] = q
        lab[np.isin(lab, joined)] = joined[0]
        lab[i] = joined[0]
        new_edges += [(min(i, j), max(i, j)) for j in nb[link].tolist()]
    return pos, np.asarray(new_edges, dtype=np.int64).reshape(-1, 2), lab


@pytest.mark.parametrize("seed", range(6))
def test_join_parts_equals_segment_clear_reference(seed):
    """Random clutter on a 12 x 12 lattice: the same snapped positions, added links and merged
    labels as the segment_clear formulation, with several candidates joining parts."""
    rng = np.random.default_rng(seed)
    grid = OccupancyMap(GridConfig(half_extent_m=10.0), np.zeros(2))
    inflated = rng.random(grid.shape) < 0.02
    inflated = ndimage.binary_dilation(inflated, iterations=2)
    for x_m in (-2.5, 0.5, 3.5):  # walls on lattice columns, each with a door between two rows
        ix = int((x_m - grid.origin_m[0]) / grid.resolution_m)
        inflated[:, ix - 1 : ix + 2] = True
        door_m = -5.0 + float(rng.integers(0, 10))
        iy = int((door_m - grid.origin_m[1]) / grid.resolution_m)
        inflated[iy - 2 : iy + 2, ix - 1 : ix + 2] = False  # 0.8 m: no lattice node in it
    grid.inflated[:] = inflated
    rows = cols = 12
    xs = (np.arange(cols) - 5.5) * 1.0
    gx, gy = np.meshgrid(xs, xs)
    pos = np.stack([gx.ravel(), gy.ravel()], axis=1)
    e_all, nbr_ptr, nbr_idx = _lattice_pairs(rows, cols)
    trav = grid.traversable_at(pos)
    e = e_all[trav[e_all[:, 0]] & trav[e_all[:, 1]]]
    e = e[grid.segment_clear(pos[e[:, 0]], pos[e[:, 1]], allow_unknown=True)]
    lab = _components(len(pos), e)
    blocked = np.flatnonzero(~trav)
    iy, ix = grid.index(pos[blocked])
    inside = (iy >= 6) & (ix >= 6) & (iy + 7 <= grid.shape[0]) & (ix + 7 <= grid.shape[1])
    blocked, iy, ix = blocked[inside], iy[inside], ix[inside]
    best, keep = _snap_targets(iy, ix, pos[blocked], grid.inflated, grid.origin_m, grid.resolution_m, 6, 2, 0.5, 0.4)
    # the snap's targets, and random ones besides
    best = np.where(keep[:, None], best, pos[blocked] + rng.uniform(-0.5, 0.5, (len(blocked), 2)))
    want = _join_reference(grid, blocked, best, pos, trav, lab, nbr_ptr, nbr_idx)
    got_lab = lab.copy()
    got_pos, got_edges = _join_parts(blocked, best, pos, trav, got_lab, nbr_ptr, nbr_idx, grid.origin_m,
                                     float(grid.resolution_m), grid.inflated)
    assert np.array_equal(got_pos, want[0])
    assert np.array_equal(got_edges, want[1])
    assert np.array_equal(got_lab, want[2])
    assert len(want[1]) > 0
