"""The hot loops of ``sim.radio.bounce`` compiled (numba): the ray-tube splat, the surface table
lookup, the specular reflection of the rays and the test for rays leaving the scene.

Why compiled: at order 6 a million shot rays make some 10 million legs, each spread over up to
``max_spread`` footprint samples and 4 bilinear nodes, and each hit looks up two polarisations
of a table; numpy needs a dozen passes and temporary arrays over all of them (most of a 60 x 40 m
map's time), a loop one pass with no temporaries. The splat's arithmetic is the numpy
formulation's in float64, the others' the same operations in the same types (equal results).
Compiled once per machine (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, error_model="numpy")  # IEEE division: a ray in the plane gives inf, skipped
def splat_legs(acc, o, u, w, t_hit, radius0_m, tube_m, height_m, origin_x, origin_y, nx, ny, resolution_m,
               min_cos_z, max_spread):  # pragma: no cover - compiled
    """Add w / |cos theta_z| of each leg ``o + t u`` (0 < t < t_hit) crossing z = ``height_m`` to
    the nodes under its ray tube's footprint, in place: ``acc`` [ny * nx]; per leg [K]: ``o``,
    ``u`` [K, 3], power ``w``, ``t_hit``, tube radius ``radius0_m`` at ``o`` (growing by
    ``tube_m`` per metre). The footprint, 2 r / |cos theta_z| long along the ray's horizontal
    direction, is sampled at n = 2^ceil(log2(ceil(length / resolution))) (1 .. ``max_spread``)
    points, each carrying 1 / n of the power bilinearly; samples beyond the leg are dropped."""
    for k in range(o.shape[0]):
        uz = u[k, 2]
        t = (height_m - o[k, 2]) / uz
        if not (math.isfinite(t) and t > 0.0 and t < t_hit[k]):
            continue
        cos_z = max(abs(uz), min_cos_z)
        length = 2.0 * (radius0_m[k] + tube_m * t) / cos_z
        n_sub = min(max(math.ceil(length / resolution_m), 1.0), max_spread)
        n = 1 << int(math.ceil(math.log2(n_sub)))
        val = w[k] / cos_z / n
        step = length / max(math.hypot(u[k, 0], u[k, 1]), 1e-9) if n > 1 else 0.0
        for j in range(n):
            tt = t + ((j + 0.5) / n - 0.5) * step
            if not (tt > 0.0 and tt < t_hit[k]):
                continue
            fx = (o[k, 0] + tt * u[k, 0] - origin_x) / resolution_m
            fy = (o[k, 1] + tt * u[k, 1] - origin_y) / resolution_m
            ix, iy = math.floor(fx), math.floor(fy)
            ax, ay = fx - ix, fy - iy
            ix, iy = int(ix), int(iy)
            for dy in range(2):
                jy = iy + dy
                if jy < 0 or jy >= ny:
                    continue
                wy = ay if dy else 1.0 - ay
                for dx in range(2):
                    jx = ix + dx
                    if 0 <= jx < nx:
                        acc[jy * nx + jx] += val * wy * (ax if dx else 1.0 - ax)


@numba.njit(cache=True, nogil=True)
def table_lookup(flat, n_nodes, row, cos):  # pragma: no cover - compiled
    """Linear interpolation of tables over the cosine in [0, 1]: ``flat`` [U * 2 * n_nodes] holds
    per table row ``row`` [K] its TE then TM values at ``n_nodes`` evenly spaced cosines; ``cos``
    [K] float32 -> [K, 2] (TE, TM)."""
    out = np.empty((cos.shape[0], 2))
    scale = np.float32(n_nodes - 1)
    for k in range(cos.shape[0]):
        f = min(max(cos[k], np.float32(0.0)), np.float32(1.0)) * scale
        i = min(int(f), n_nodes - 2)
        a = f - i
        base = 2 * n_nodes * row[k] + i
        for pol in range(2):
            lo = flat[base + pol * n_nodes]
            out[k, pol] = lo + a * (flat[base + pol * n_nodes + 1] - lo)
    return out


@numba.njit(cache=True, nogil=True)
def reflect_rays(u, normal, p, idx, step_m):  # pragma: no cover - compiled
    """Specular reflections of the rays ``idx`` [R] (``u`` [K, 3] float32 directions hitting faces
    of outward ``normal`` [K, 3] at ``p`` [K, 3]): (directions u - 2 (u.n) n [R, 3], origins
    ``step_m`` off the face on the reflected side [R, 3]), in float32 as numpy computes them."""
    r_u = np.empty((idx.shape[0], 3), dtype=np.float32)
    r_o = np.empty((idx.shape[0], 3), dtype=np.float32)
    two = np.float32(2.0)
    for j in range(idx.shape[0]):
        k = idx[j]
        d = u[k, 0] * normal[k, 0] + u[k, 1] * normal[k, 1] + u[k, 2] * normal[k, 2]
        for c in range(3):
            r_u[j, c] = u[k, c] - two * d * normal[k, c]
        s = r_u[j, 0] * normal[k, 0] + r_u[j, 1] * normal[k, 1] + r_u[j, 2] * normal[k, 2]
        off = step_m * (np.float32(1.0) if s > 0 else (np.float32(-1.0) if s < 0 else np.float32(0.0)))
        for c in range(3):
            r_o[j, c] = p[k, c] + off * normal[k, c]
    return r_u, r_o


@numba.njit(cache=True, nogil=True)
def escaping(box, u, on_lo, on_hi):  # pragma: no cover - compiled
    """Rays ``u`` [K, 3] entering ``box`` [K] towards a face of the scene's bounding box that the
    box lies on (``on_lo``, ``on_hi`` [M, 3] bool per axis) # [K] bool."""
    out = np.zeros(box.shape[0], dtype=np.bool_)
    for k in range(box.shape[0]):
        b = box[k]
        for c in range(3):
            if (on_lo[b, c] and u[k, c] < 0) or (on_hi[b, c] and u[k, c] > 0):
                out[k] = True
                break
    return out
