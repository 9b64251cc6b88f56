"""The compiled loops of the ray shooting against the array formulations they replaced (written out here)."""

from __future__ import annotations

import numpy as np

from sim.radio import bounce
from sim.radio.bounce_kernel import escaping, reflect_rays, splat_legs, table_lookup


def _splat_numpy(acc, o, u, w, t_hit, radius0_m, tube_m, height_m, origin_m, shape, resolution_m, min_cos_z, max_spread):
    """The legs' crossings of z = h spread over 2^k footprint samples, each bilinear on 4 nodes."""
    ny, nx = shape
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height_m - o[:, 2]) / u[:, 2]
    ok = np.isfinite(t) & (t > 0) & (t < t_hit)
    t, o, u, w, t_hit = t[ok], o[ok], u[ok], w[ok], t_hit[ok]
    cos_z = np.maximum(np.abs(u[:, 2]), min_cos_z)
    length = 2.0 * (radius0_m[ok] + tube_m * t) / cos_z
    n_sub = 2 ** np.ceil(np.log2(np.clip(np.ceil(length / resolution_m), 1, max_spread))).astype(np.int64)
    u_h = np.hypot(u[:, 0], u[:, 1])
    for n in np.unique(n_sub):
        k = np.nonzero(n_sub == n)[0]
        frac = (np.arange(n) + 0.5) / n - 0.5
        dt = frac[None, :] * (length[k] / np.maximum(u_h[k], 1e-9))[:, None] if n > 1 else np.zeros((len(k), 1))
        tt = t[k, None] + dt
        keep = (tt > 0) & (tt < t_hit[k, None])
        x = (o[k, 0, None] + tt * u[k, 0, None])[keep]
        y = (o[k, 1, None] + tt * u[k, 1, None])[keep]
        v = np.broadcast_to((w[k] / cos_z[k] / n)[:, None], tt.shape)[keep]
        fx, fy = (x - origin_m[0]) / resolution_m, (y - origin_m[1]) / resolution_m
        ix, iy = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
        ax, ay = fx - ix, fy - iy
        for jx, jy, share in ((ix, iy, (1 - ax) * (1 - ay)), (ix + 1, iy, ax * (1 - ay)), (ix, iy + 1, (1 - ax) * ay), (ix + 1, iy + 1, ax * ay)):
            inside = (jx >= 0) & (jx < nx) & (jy >= 0) & (jy < ny)
            acc += np.bincount(jy[inside] * nx + jx[inside], weights=(share * v)[inside], minlength=ny * nx)


def test_compiled_splat_matches_the_array_formulation():
    rng = np.random.default_rng(1)
    k = 20_000
    o = np.column_stack([rng.uniform(-2, 22, k), rng.uniform(-2, 12, k), rng.uniform(0.0, 2.6, k)])
    u = rng.normal(size=(k, 3))
    u[: k // 10, 2] *= 1e-3  # grazing legs: long footprints
    u[k // 10 : k // 10 + 5, 2] = 0.0  # legs in a horizontal plane never cross it
    u /= np.linalg.norm(u, axis=1)[:, None]
    w = rng.uniform(0.0, 1.0, k)
    t_hit = rng.uniform(0.5, 30.0, k)
    t_hit[:100] = np.inf  # legs leaving the scene
    radius0 = rng.uniform(0.0, 0.05, k)
    shape, res, origin = (41, 81), 0.25, (0.0, 0.0)
    args = (o, u, w, t_hit, radius0, 2e-3, 0.8)
    ref = np.zeros(shape[0] * shape[1])
    _splat_numpy(ref, *args, origin, shape, res, bounce._MIN_COS_Z, bounce._MAX_SPREAD)
    acc = np.zeros_like(ref)
    splat_legs(acc, *args, origin[0], origin[1], shape[1], shape[0], res, bounce._MIN_COS_Z, float(bounce._MAX_SPREAD))
    assert ref.sum() > 0 and np.count_nonzero(ref) > 0.5 * ref.size
    np.testing.assert_allclose(acc, ref, rtol=1e-9, atol=1e-12 * ref.max())


def test_compiled_table_lookup_equals_the_array_formulation():
    rng = np.random.default_rng(2)
    n_nodes, rows = 1025, 5
    table = rng.uniform(0.0, 1.0, (rows, 2, n_nodes))
    row = rng.integers(0, rows, 50_000)
    cos = np.concatenate([rng.uniform(0.0, 1.0, 49_996), [0.0, 1.0, -1e-7, 1.0 + 1e-7]]).astype(np.float32)
    f = np.clip(cos, 0.0, 1.0) * (n_nodes - 1)
    i = np.minimum(f.astype(np.int64), n_nodes - 2)
    lo = table[row, :, i]  # [K, 2]
    ref = lo + (f - i)[:, None] * (table[row, :, i + 1] - lo)
    np.testing.assert_array_equal(table_lookup(table.ravel(), n_nodes, row, cos), ref)


def test_compiled_reflection_and_escape_equal_the_array_formulation():
    rng = np.random.default_rng(3)
    k = 50_000
    u = rng.normal(size=(k, 3)).astype(np.float32)
    u /= np.linalg.norm(u, axis=1)[:, None]
    axis = rng.integers(0, 3, k)
    normal = np.zeros((k, 3), dtype=np.float32)
    normal[np.arange(k), axis] = rng.choice([-1.0, 1.0], k)
    normal[:100] = rng.normal(size=(100, 3))  # oblique faces (rotated boxes)
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    p = rng.uniform(-10, 10, (k, 3)).astype(np.float32)
    r = np.sort(rng.choice(k, k // 2, replace=False))
    step = np.float32(1e-4)
    ref_u = u[r] - 2.0 * np.einsum("ij,ij->i", u[r], normal[r])[:, None] * normal[r]
    ref_o = p[r] + step * np.sign(np.einsum("ij,ij->i", ref_u, normal[r]))[:, None] * normal[r]
    r_u, r_o = reflect_rays(u, normal, p, r, step)
    np.testing.assert_array_equal(r_u, ref_u)
    np.testing.assert_array_equal(r_o, ref_o)
    on_lo, on_hi = rng.random((7, 3)) < 0.3, rng.random((7, 3)) < 0.3
    box = rng.integers(0, 7, k)
    np.testing.assert_array_equal(escaping(box, u, on_lo, on_hi), np.any((on_lo[box] & (u < 0)) | (on_hi[box] & (u > 0)), axis=1))
