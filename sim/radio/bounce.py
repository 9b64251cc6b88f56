"""Multi-bounce specular paths by shooting and bouncing rays (SBR), accumulated on a receiver plane.

As Sionna RT's radio-map solver does: rays leave the transmitter on a Fibonacci sphere (each the
solid angle 4 pi / N), reflect specularly off every box face they hit (metal losslessly, dielectrics
with their Fresnel power), and split at dielectric faces into a reflected ray and a ray transmitted
through the box (ITU-R P.2040 slab power over its thickness), so every leg pays the slabs it
crosses. Where a ray that has already reflected ``min_order`` times crosses the plane z = h, it
adds its power over the ray tube's footprint there, which makes the path gain of a map node

    G = (lambda / 4 pi)^2 * (4 pi / N) * sum(w / |cos theta_z|) / A_node

(Friis for a single ray tube in free space; ``w`` the ray's accumulated reflection and transmission
power, theta_z its angle from the plane normal, A_node the node's area). TE and TM powers are
carried separately and averaged at the end (``polarization='average'``), keeping each surface's
plane of incidence (no depolarisation). Each crossing spreads over the ray tube's footprint (longer for
grazing rays), sampled bilinearly onto the nodes.
Deterministic: the ray set is fixed by N, no random sampling.
"""

from __future__ import annotations

import numpy as np

from sim.radio.bounce_kernel import escaping, reflect_rays, splat_legs, table_lookup
from sim.radio.em import C_M_PER_S, fresnel_reflection_loss_db, slab_transmission_loss_db
from sim.radio.scene import RadioScene

_N_COS = 1025  # nodes of the reflection / transmission tables over the incidence cosine
_MAX_SPREAD = 64  # most samples one grazing ray tube's footprint is spread over
_MIN_COS_Z = 0.005  # a guard for rays running in the plane: their footprint is spread, not their weight capped
_MIN_WEIGHT = 1e-7  # rays whose power fell 70 dB below the transmitter's are dropped
_MAX_TRANSMISSIONS = 8  # most slab crossings of a ray besides its reflections (each costs >= 0.5 dB but glass)
_STEP_M = 1e-4  # distance a new ray starts from the surface it leaves [m]
_POLS = ("te", "tm")
_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)  # [8, 3]


def fibonacci_directions(n: int) -> np.ndarray:
    """``n`` unit vectors spread evenly over the sphere (Fibonacci lattice) # [n, 3]."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5.0**0.5) * i
    rho = np.sqrt(1.0 - z * z)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def bounce_gain_grid(
    scene: RadioScene,
    tx_m: np.ndarray,
    height_m: float,
    origin_m: tuple[float, float],
    shape: tuple[int, int],
    resolution_m: float,
    *,
    min_order: int = 2,
    max_order: int = 3,
    n_rays: int = 1_000_000,
    polarization: str = "average",
) -> np.ndarray:
    """Path gain [linear] of all specular paths with ``min_order`` to ``max_order`` reflections on
    the grid ``origin_m + (ix, iy) * resolution_m`` at z = ``height_m`` # [ny, nx] (0 where none)."""
    if polarization not in ("average", "te", "tm"):
        raise ValueError(f"polarization must be 'average', 'te' or 'tm', got {polarization!r}")
    ny, nx = shape
    acc = np.zeros(ny * nx)  # the polarisation's power is linear in (TE, TM): one accumulator
    if scene.n_boxes == 0 or max_order < min_order or n_rays <= 0:
        return np.zeros(shape)
    embree, tri_normal = scene._embree_scene()
    tri_normal = tri_normal.astype(np.float32)
    # float32 as embree takes them: 4e-6 m at 60 m, far below the step off a surface.
    u = fibonacci_directions(int(n_rays)).astype(np.float32)
    o = np.broadcast_to(np.asarray(tx_m, dtype=np.float32), u.shape).copy()
    w = np.ones((len(u), 2), dtype=np.float32)  # [K, 2] TE, TM power
    order = np.zeros(len(u), dtype=np.int8)
    travelled = np.zeros(len(u), dtype=np.float32)  # unfolded path length at each ray's origin [m]
    tube_m = 2.0 / np.sqrt(n_rays)  # a ray tube's radius per metre travelled (solid angle 4 pi / N)
    tables = _SurfaceTables(scene)
    corners = scene.centers_m[:, None, :] + np.einsum("mij,kj->mki", scene.rotations, _CORNERS) * scene.half_sizes_m[:, None, :]
    lo_m, hi_m = corners.reshape(-1, 3).min(axis=0), corners.reshape(-1, 3).max(axis=0)  # the scene's bounding box
    # Boxes on a face of the bounding box (floor, ceiling, outer walls): a ray through them towards
    # that face leaves the scene for good, so it is not followed.
    box_lo, box_hi = corners.min(axis=1), corners.max(axis=1)  # [M, 3]
    on_lo, on_hi = box_lo <= lo_m + _STEP_M, box_hi >= hi_m - _STEP_M  # [M, 3]
    for _ in range(max_order + _MAX_TRANSMISSIONS + 1):
        if len(u) == 0:
            break
        res = embree.run(o, u, output=1)
        prim = res["primID"].astype(np.int64)
        t_hit = np.where(prim >= 0, res["tfar"], np.float32(np.inf))
        counted = order >= min_order
        if counted.any():
            _splat(acc, o[counted], u[counted], _weight(w[counted], polarization), t_hit[counted], tube_m * travelled[counted],
                   tube_m, height_m, origin_m, shape, resolution_m)
        hit = prim >= 0
        o, u, w, order, prim, t_hit = o[hit], u[hit], w[hit], order[hit], prim[hit], t_hit[hit]
        s_hit = travelled[hit] + t_hit
        box = prim // 12
        normal = tri_normal[prim]  # [K, 3] outward normal of the face hit
        p = o + u * t_hit[:, None]
        u_n = np.einsum("ij,ij->i", u, normal)
        cos_i = np.abs(u_n)
        # A face met from inside belongs to a box the ray is already in (overlapping solids were
        # crossed as the box it entered first): it passes on unchanged.
        leaving = u_n > 0
        metal = scene.conductor[box]
        # Reflected rays (every hit below the top order); dielectric ones keep their Fresnel power.
        r = np.nonzero((order < max_order) & ~leaving)[0]
        r_w = w[r] * tables.reflection(box[r], cos_i[r]).astype(np.float32)
        r_u, r_o = reflect_rays(u, normal, p, r, np.float32(_STEP_M))
        # Transmitted rays (dielectric hits): through the box to its exit face, same direction.
        escapes = escaping(box, u, on_lo, on_hi)
        t_idx = np.nonzero(~metal & ~escapes & ~leaving)[0]
        k_idx = np.nonzero(leaving)[0]
        chord = _exit_distance(scene, box[t_idx], p[t_idx], u[t_idx])
        t_w = w[t_idx] * tables.transmission(box[t_idx], cos_i[t_idx], chord * cos_i[t_idx]).astype(np.float32)
        t_o = p[t_idx] + u[t_idx] * (chord + _STEP_M).astype(np.float32)[:, None]
        k_o = p[k_idx] + np.float32(_STEP_M) * u[k_idx]
        o = np.concatenate([r_o, t_o, k_o])
        u = np.concatenate([r_u, u[t_idx], u[k_idx]])
        w = np.concatenate([r_w, t_w, w[k_idx]])
        order = np.concatenate([order[r] + 1, order[t_idx], order[k_idx]])
        travelled = np.concatenate([s_hit[r], s_hit[t_idx] + chord.astype(np.float32), s_hit[k_idx]])
        alive = _weight(w, polarization) > _MIN_WEIGHT
        o, u, w, order, travelled = o[alive], u[alive], w[alive], order[alive], travelled[alive]
    lam = C_M_PER_S / scene.frequency_hz
    scale = (lam / (4.0 * np.pi)) ** 2 * (4.0 * np.pi / n_rays) / resolution_m**2
    return (scale * acc).reshape(shape)


def _weight(w: np.ndarray, polarization: str) -> np.ndarray:
    """Power of [K, 2] (TE, TM) weights for ``polarization`` # [K]."""
    if polarization == "te":
        return w[:, 0]
    if polarization == "tm":
        return w[:, 1]
    return 0.5 * (w[:, 0] + w[:, 1])


def _exit_distance(scene: RadioScene, box: np.ndarray, p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Distance from entry points ``p`` [K, 3] on ``box`` [K] along ``u`` [K, 3] to the far face [m] # [K]."""
    rot = scene.rotations[box]  # [K, 3, 3] box -> world
    d = p - scene.centers_m[box]
    lo = d[:, 0, None] * rot[:, 0] + d[:, 1, None] * rot[:, 1] + d[:, 2, None] * rot[:, 2]  # [K, 3] box frame
    lu = u[:, 0, None] * rot[:, 0] + u[:, 1, None] * rot[:, 1] + u[:, 2, None] * rot[:, 2]
    h = scene.half_sizes_m[box]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(np.abs(lu) > 1e-12, (np.copysign(h, lu) - lo) / lu, np.inf)
    return np.maximum(t.min(axis=1), 0.0)


class _SurfaceTables:
    """Fresnel reflection and full-thickness slab transmission powers (TE, TM) per box, tabulated
    over the incidence cosine (``_N_COS`` nodes, linear in between: within 1e-3 dB of the closed
    forms); slabs crossed over less than their thickness (corner clips) get the closed form."""

    def __init__(self, scene: RadioScene):
        self.scene = scene
        c = np.linspace(0.0, 1.0, _N_COS)
        keys = sorted({(complex(scene.eta[i]), float(scene.thickness_m[i])) for i in range(scene.n_boxes)}, key=repr)
        self.row = np.array([keys.index((complex(scene.eta[i]), float(scene.thickness_m[i]))) for i in range(scene.n_boxes)])
        self.r2 = np.empty((len(keys), 2, _N_COS))  # [U, 2, C]
        self.t2 = np.empty((len(keys), 2, _N_COS))
        for j, (eta, thickness) in enumerate(keys):
            for k, pol in enumerate(_POLS):
                self.r2[j, k] = 10.0 ** (-fresnel_reflection_loss_db(eta, c, pol) / 10.0)
                self.t2[j, k] = 10.0 ** (-slab_transmission_loss_db(eta, thickness, scene.frequency_hz, c, pol) / 10.0)
        metal = scene.conductor
        self.r2[self.row[metal]] = 1.0  # a perfect conductor reflects everything
        self.t2[self.row[metal]] = 0.0

    def _lookup(self, table: np.ndarray, box: np.ndarray, cos: np.ndarray) -> np.ndarray:
        return table_lookup(table.ravel(), _N_COS, self.row[box], np.asarray(cos, dtype=np.float32))  # [K, 2]

    def reflection(self, box: np.ndarray, cos: np.ndarray) -> np.ndarray:
        """|R|^2 (TE, TM) at incidence cosines ``cos`` [K] on ``box`` [K] # [K, 2]."""
        return self._lookup(self.r2, box, cos)

    def transmission(self, box: np.ndarray, cos: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """|T|^2 (TE, TM) through ``box`` [K] over min(thickness, ``depth_m`` [K]) # [K, 2]."""
        out = self._lookup(self.t2, box, cos)
        s = self.scene
        short = np.nonzero(depth_m < s.thickness_m[box] - 1e-6)[0]
        if short.size:
            b = box[short]
            for k, pol in enumerate(_POLS):
                out[short, k] = 10.0 ** (
                    -slab_transmission_loss_db(s.eta[b], np.maximum(depth_m[short], 0.0), s.frequency_hz, cos[short], pol) / 10.0
                )
        return out


def _splat(acc, o, u, w, t_hit, radius0_m, tube_m, height_m, origin_m, shape, resolution_m) -> None:
    """Add w / |cos theta_z| of the legs ``o + t u`` (0 < t < t_hit) crossing z = h to the nodes
    under each ray tube's footprint, in place; ``w`` [K] power, ``radius0_m`` [K] the tube radius at
    ``o``, growing by ``tube_m`` per metre, ``acc`` [ny * nx].

    A tube of radius r meets the plane in an ellipse 2 r / |cos theta_z| long along the ray: its
    power is spread over that length in up to ``_MAX_SPREAD`` bilinear samples (the part of the
    footprint beyond the leg's end is shadowed and dropped), so grazing rays do not pile into one
    node (``sim.radio.bounce_kernel``)."""
    ny, nx = shape
    splat_legs(acc, o, u, w, t_hit, radius0_m, float(tube_m), float(height_m), float(origin_m[0]), float(origin_m[1]),
               nx, ny, float(resolution_m), _MIN_COS_Z, float(_MAX_SPREAD))
