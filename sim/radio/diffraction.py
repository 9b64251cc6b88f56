"""Diffraction paths (ITU-R P.526 knife edges): around the free vertical edges of boxes that block a
ray and over the tops of low boxes (Deygout), from a source to receivers.

The same routines give the diffraction of reflected paths by image sources: reflection-diffraction
(Tx -> face -> edge -> Rx) is the diffraction from the Tx's image in the face's plane, and
diffraction-reflection (Tx -> edge -> face -> Rx) the diffraction towards the Rx's image. They are
solved in the unfolded space (only blockers on the real side of the plane count), and ``Fold``
gives the point where a leg through the plane folds back, so ``PathSolver`` charges penetration on
the real legs and the face's Fresnel loss at that point. The functions return path-level data
(gains before penetration, the legs to charge); ``PathSolver`` charges and sums them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.radio.em import C_M_PER_S, NO_PATH_DB, free_space_path_loss_db
from sim.radio.scene import CORNER_SIGNS_XY, RadioScene, _Crossings

MAX_BLOCKERS = 3  # edge diffraction is traced for rays blocked by at most this many boxes
_EDGE_OFFSET_M = 1e-3  # a diffraction point's distance from its box corner [m]
_ON_PLANE_M = 1e-6  # a leg start this close to a mirror plane lies on it [m]
_ROOF_CLEARANCE_M = 0.05  # a box this far below the ceiling slab leaves no room over its top [m]


def knife_edge_db(nu: np.ndarray) -> np.ndarray:
    """ITU-R P.526 single knife-edge loss J(nu) [dB]; 0 for nu <= -0.78 (no obstruction) and -inf nu."""
    nu = np.asarray(nu, dtype=float)
    safe = np.where(np.isfinite(nu) & (nu > -0.78), nu, 0.0)
    j = 6.9 + 20.0 * np.log10(np.sqrt((safe - 0.1) ** 2 + 1.0) + safe - 0.1)
    return np.where(np.isfinite(nu) & (nu > -0.78), j, 0.0)


@dataclass(frozen=True)
class Fold:
    """A reflecting box face as a mirror plane: ``center_m``, unit ``normal`` (into the open side),
    in-plane axes ``u``, ``v`` [3] with half extents ``hu_m``, ``hv_m``, and the face's ``box``."""

    center_m: np.ndarray
    normal: np.ndarray
    u: np.ndarray
    v: np.ndarray
    hu_m: float
    hv_m: float
    box: int

    def height_m(self, p: np.ndarray) -> np.ndarray:
        """Signed distance of points ``p`` [..., 3] in front of the plane [m] # [...]."""
        return (p - self.center_m) @ self.normal

    def image(self, p: np.ndarray) -> np.ndarray:
        """Mirror images of points ``p`` [..., 3] in the plane # [..., 3]."""
        return p - 2.0 * self.height_m(p)[..., None] * self.normal

    def fold(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where segments ``a`` -> ``b`` [k, 3] (``a`` in front, ``b`` behind) cross the plane:
        (points [k, 3], whether the crossing lies on the face [k] bool, incidence cosine [k]). A
        leg from a point on the plane does not fold (its shortest path through that edge point
        reflects on the other leg: the path of the other kind, diffraction-reflection for
        reflection-diffraction)."""
        ha, hb = self.height_m(a), self.height_m(b)
        span = ha - hb
        ok = (ha > _ON_PLANE_M) & (hb < 0.0)
        t = np.where(ok, ha / np.where(ok, span, 1.0), 0.0)
        q = a + t[:, None] * (b - a)
        loc = q - self.center_m
        ok &= (np.abs(loc @ self.u) <= self.hu_m) & (np.abs(loc @ self.v) <= self.hv_m)
        cos = np.abs(span) / np.maximum(np.linalg.norm(b - a, axis=1), 1e-12)
        return q, ok, cos


def edge_paths(scene: RadioScene, src: np.ndarray, rx: np.ndarray, cr: _Crossings):
    """Knife-edge paths around the two outermost vertical edges (one on each side of the ray, so
    the choice is reciprocal) of every box blocking a ray ``src`` [3] -> ``rx`` [n, 3] (rays
    blocked by at most ``MAX_BLOCKERS`` boxes; ``cr`` the rays' crossings).

    Returns (gain before penetration [k] dB, receiver index [k], leg start towards the source
    [k, 3], leg start towards the receiver [k, 3]) or None where no path exists."""
    n = len(rx)
    vertical = scene.vertical()
    if cr.ray.size == 0 or not vertical.any():
        return None
    keep = vertical[cr.box]
    # Single-edge diffraction only helps where a few boxes block the ray: around one of many,
    # the legs still cross the others (and it would cost the most rays).
    n_block = np.bincount(cr.ray[keep], minlength=n)
    keep &= n_block[cr.ray] <= MAX_BLOCKERS
    ray0, box0 = cr.ray[keep], cr.box[keep]
    if ray0.size == 0:
        return None
    cx, cy = scene.edge_corners_xy(box0)  # [C, 4]
    r0 = rx[ray0]
    dx, dy = r0[:, 0] - src[0], r0[:, 1] - src[1]
    side = dx[:, None] * (cy - src[1]) - dy[:, None] * (cx - src[0])  # signed offset of each corner
    rank = np.argsort(side, axis=1)
    # Per side of the ray, the outermost corner (the edge) and the next one out: a box's end face
    # is a pair of edges, and each leg leaves from the pair's corner nearer its own end (the
    # source's or the receiver's, so the choice is reciprocal): a thin screen acts as one knife
    # edge, and no leg cuts back through the box.
    pick = rank[:, [3, 0]]  # [C, 2]
    pair = rank[:, [2, 1]]  # [C, 2]
    # An outermost corner that touches another solid is no edge of the merged outline: the
    # wave has to go around that solid, whose own corners are traced when it blocks the ray.
    pick_ok = scene.free_edges()[box0[:, None], pick].ravel()
    ray, box = np.repeat(ray0, 2)[pick_ok], np.repeat(box0, 2)[pick_ok]
    cidx = np.repeat(np.arange(ray0.size), 2)[pick_ok]
    k_corner, k_pair = pick.ravel()[pick_ok], pair.ravel()[pick_ok]
    ex, ey = cx[cidx, k_corner], cy[cidx, k_corner]
    e_main = _edge_points(scene, box, k_corner, ex, ey)
    e_pair = _edge_points(scene, box, k_pair, cx[cidx, k_pair], cy[cidx, k_pair])
    half, cen = scene.half_sizes_m[box], scene.centers_m[box]
    r = rx[ray]
    main_src = np.hypot(*(e_main[:, :2] - src[:2]).T) <= np.hypot(*(e_pair[:, :2] - src[:2]).T)
    main_rx = np.hypot(*(e_main[:, :2] - r[:, :2]).T) <= np.hypot(*(e_pair[:, :2] - r[:, :2]).T)
    via_src = np.where(main_src[:, None], e_main, e_pair)
    via_rx = np.where(main_rx[:, None], e_main, e_pair)
    # Edge point on the shortest source-edge-receiver path: z interpolated by horizontal distances.
    h1 = np.hypot(ex - src[0], ey - src[1])
    h2 = np.hypot(r[:, 0] - ex, r[:, 1] - ey)
    z = src[2] + (r[:, 2] - src[2]) * h1 / np.maximum(h1 + h2, 1e-12)
    z = np.clip(z, cen[:, 2] - half[:, 2], cen[:, 2] + half[:, 2])
    e = np.column_stack([ex, ey, z])
    via_src[:, 2] = via_rx[:, 2] = z
    d1 = np.linalg.norm(e - src, axis=1)
    d2 = np.linalg.norm(r - e, axis=1)
    direct = r - src
    dlen = np.linalg.norm(direct, axis=1)
    clearance = np.linalg.norm(np.cross(e - src, direct), axis=1) / np.maximum(dlen, 1e-12)
    lam = C_M_PER_S / scene.frequency_hz
    nu = clearance * np.sqrt(2.0 / lam * (1.0 / np.maximum(d1, 1e-6) + 1.0 / np.maximum(d2, 1e-6)))
    g = -free_space_path_loss_db(np.maximum(dlen, 1e-3), scene.frequency_hz) - knife_edge_db(nu)
    return g, ray, via_src, via_rx


def roof_paths(scene: RadioScene, src: np.ndarray, rx: np.ndarray, cr: _Crossings):
    """Paths over the tops of boxes lower than the ceiling (cars, low walls) crossed by the rays
    ``src`` [3] -> ``rx`` [n, 3], each modelled as a knife edge at its top above the chord's
    midpoint, after Deygout: the main edge (largest nu) plus the worst edge on each side of it, each
    J(nu) of ITU-R P.526. The path keeps the ray's plan, so it pays the penetration of the other
    (full-height) solids the ray crosses.

    Returns (gain before penetration [n] dB, NO_PATH_DB where none; those other crossings; the
    main edge point [n, 3]) or None where no ray has such a path."""
    n = len(rx)
    vertical = scene.vertical()
    if cr.ray.size == 0 or not vertical.any():
        return None
    top = scene.centers_m[:, 2] + scene.half_sizes_m[:, 2]
    # Over the top needs room below the ceiling slab (no ceiling: open above every box).
    ceilings = [i for i, s in enumerate(scene.solids) if s.kind == "ceiling"]
    ceiling_z = min((scene.centers_m[i, 2] - scene.half_sizes_m[i, 2] for i in ceilings), default=np.inf)
    low = vertical & (top < ceiling_z - _ROOF_CLEARANCE_M)
    rows = low[cr.box]
    if not rows.any():
        return None
    ray, box = cr.ray[rows], cr.box[rows]
    dist = np.linalg.norm(rx - src, axis=1)  # [n]
    d = dist[ray]
    s_ = np.clip(cr.t_mid_m[rows] / np.maximum(d, 1e-9), 1e-6, 1 - 1e-6)
    z_src, z_rx = src[2], rx[ray, 2]
    lam = C_M_PER_S / scene.frequency_hz
    h = top[box] - (z_src + s_ * (z_rx - z_src))
    nu = h * np.sqrt(2.0 / lam * (1.0 / (s_ * d) + 1.0 / ((1.0 - s_) * d)))
    # Main edge per ray: the largest nu.
    order = np.lexsort((nu, ray))
    last = np.r_[ray[order][1:] != ray[order][:-1], True]
    main = order[last]
    nu_m = np.full(n, -np.inf)
    s_m = np.zeros(n)
    top_m = np.zeros(n)
    nu_m[ray[main]], s_m[ray[main]], top_m[ray[main]] = nu[main], s_[main], top[box[main]]
    has = np.isfinite(nu_m)
    sm, tm = s_m[ray], top_m[ray]
    # Sub-paths: source -> main edge and main edge -> receiver, each with its worst obstruction.
    before, after = s_ < sm - 1e-9, s_ > sm + 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        zb = z_src + (s_ / sm) * (tm - z_src)
        nb = (top[box] - zb) * np.sqrt(2.0 / lam * (1.0 / (s_ * d) + 1.0 / ((sm - s_) * d)))
        za = tm + ((s_ - sm) / (1.0 - sm)) * (z_rx - tm)
        na = (top[box] - za) * np.sqrt(2.0 / lam * (1.0 / ((s_ - sm) * d) + 1.0 / ((1.0 - s_) * d)))
    nu_b = np.full(n, -np.inf)
    nu_a = np.full(n, -np.inf)
    np.maximum.at(nu_b, ray[before], nb[before])
    np.maximum.at(nu_a, ray[after], na[after])
    loss = knife_edge_db(nu_m) + knife_edge_db(nu_b) + knife_edge_db(nu_a)
    g = -free_space_path_loss_db(np.maximum(dist, 1e-3), scene.frequency_hz) - loss
    g = np.where(has, g, NO_PATH_DB)
    main_m = src + s_m[:, None] * (rx - src)  # [n, 3] the main edge in plan, at its top
    main_m[:, 2] = top_m
    return g, has, cr.subset(~low[cr.box]), main_m


def _edge_points(scene: RadioScene, box: np.ndarray, corner: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Points just outside vertical edges ``corner`` [K] of ``box`` [K] at (x, y) [K], along the
    corner's outward diagonal, so legs from them pay for every solid they cross, their own box
    included # [K, 3] (z left 0 for the caller)."""
    rot = scene.rotations[box]
    sgn = CORNER_SIGNS_XY[corner]  # [K, 2]
    out_x = rot[:, 0, 0] * sgn[:, 0] + rot[:, 0, 1] * sgn[:, 1]
    out_y = rot[:, 1, 0] * sgn[:, 0] + rot[:, 1, 1] * sgn[:, 1]
    step = _EDGE_OFFSET_M / np.sqrt(2.0)
    return np.column_stack([x + step * out_x, y + step * out_y, np.zeros_like(x)])
