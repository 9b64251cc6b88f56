"""The local lattice's compiled doorway-snap scorer (seeker.world.lattice._snap_targets) against a
reference built on scipy's exact Euclidean distance transform, one window at a time."""

import math

import numpy as np
import pytest
from scipy import ndimage

from seeker.world.lattice import _SNAP_CLEARANCE_CAP_M, _snap_targets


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
