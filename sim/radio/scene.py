"""The radio scene as data: the layout's solids as oriented boxes with their materials at the carrier.

Segment-vs-box crossings come from embree (``embreex``, via the boxes' triangle mesh) or from an
analytic vectorised slab test in numpy; both return the same ``_Crossings`` (a test cross-checks them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.layout import Layout, Solid
from sim.materials import MATERIALS
from sim.radio.config import RadioConfigError
from sim.radio.em import slab_transmission_loss_db

_EPS_M = 1e-4  # step past a hit surface, and the margin kept from segment end points [m]
_MAX_LAYERS = 64  # most surfaces one segment can cross (entry + exit per box)
_EDGE_PROBE_M = 0.02  # radius of the circle probed around a vertical edge for a free side [m]
_EDGE_PROBE_DIRS = 16  # probe directions on that circle
VERTICAL_KINDS = ("wall", "outer_wall", "pillar", "car")  # kinds whose vertical edges can diffract
CORNER_SIGNS_XY = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])  # the 4 vertical edges of a box # [4, 2]

# Box corner signs and the 12 triangles (2 per face), face f = 2 * axis + (0: -side, 1: +side).
_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)  # [8, 3]


def _face_triangles() -> tuple[np.ndarray, np.ndarray]:
    tris, face_of_tri = [], []
    for axis in range(3):
        for side in (-1.0, 1.0):
            quad = [i for i, c in enumerate(_CORNERS) if c[axis] == side]  # 4 corners of this face
            a, b, c, d = _order_quad(quad, axis)
            f = 2 * axis + (side > 0)
            tris += [(a, b, c), (a, c, d)]
            face_of_tri += [f, f]
    return np.array(tris, dtype=np.int32), np.array(face_of_tri, dtype=np.int64)


def _order_quad(quad: list[int], axis: int) -> tuple[int, int, int, int]:
    """Order 4 coplanar corners around the face (winding is irrelevant for ray casting)."""
    k1, k2 = [k for k in range(3) if k != axis]
    ang = [np.arctan2(_CORNERS[i][k2], _CORNERS[i][k1]) for i in quad]
    return tuple(q for _, q in sorted(zip(ang, quad, strict=True)))  # type: ignore[return-value]


_TRIS, _FACE_OF_TRI = _face_triangles()  # [12, 3], [12]


@dataclass(frozen=True)
class _Crossings:
    """One row per (segment, box) crossing: segment index, box index, chord [m], effective cosine."""

    ray: np.ndarray  # [C] int
    box: np.ndarray  # [C] int
    chord_m: np.ndarray  # [C]
    cos_theta: np.ndarray  # [C] the more normal of the entry/exit faces (symmetric under reversal)
    t_mid_m: np.ndarray  # [C] distance from the segment start to the chord's midpoint [m]

    def subset(self, mask: np.ndarray) -> _Crossings:
        return _Crossings(self.ray[mask], self.box[mask], self.chord_m[mask], self.cos_theta[mask], self.t_mid_m[mask])


class RadioScene:
    """Oriented boxes with per-box material parameters at ``frequency_hz``.

    Build with ``RadioScene.from_layout(layout, frequency_hz)`` or ``from_solids(solids, frequency_hz,
    bounds_m=...)``. Raises ``RadioConfigError`` on a non-positive frequency or an unknown material.
    """

    def __init__(self, solids: list[Solid], frequency_hz: float, bounds_m: tuple[float, float, float, float] | None = None):
        try:
            f_ok = bool(np.isfinite(float(frequency_hz)) and float(frequency_hz) > 0)
        except (TypeError, ValueError):
            f_ok = False
        if not f_ok:
            raise RadioConfigError(f"frequency_hz must be a positive finite number, got {frequency_hz!r}")
        for s in solids:
            if s.material not in MATERIALS:
                raise RadioConfigError(
                    f"solid {s.name!r}: unknown material {s.material!r}; known: {', '.join(sorted(MATERIALS))}"
                )
        self.frequency_hz = float(frequency_hz)
        self.bounds_m = bounds_m
        self.solids = tuple(solids)
        m = len(solids)
        self.centers_m = np.array([s.center_m for s in solids], dtype=float).reshape(m, 3)  # [M, 3]
        self.half_sizes_m = np.array([s.half_size_m for s in solids], dtype=float).reshape(m, 3)  # [M, 3]
        self.rotations = np.array([s.rotation() for s in solids], dtype=float).reshape(m, 3, 3)  # [M, 3, 3] box->world
        self.thickness_m = np.array([s.thickness_m for s in solids], dtype=float)  # [M]
        mats = [MATERIALS[s.material] for s in solids]
        self.eta = np.array([mt.relative_permittivity(self.frequency_hz) for mt in mats], dtype=complex)  # [M]
        self.conductor = np.array([mt.perfect_conductor for mt in mats], dtype=bool)  # [M]
        self._embree = None
        self._free_edges: np.ndarray | None = None

    @classmethod
    def from_layout(cls, layout: Layout, frequency_hz: float) -> RadioScene:
        return cls(layout.solids(), frequency_hz, bounds_m=layout.bounds_m)

    @classmethod
    def from_solids(cls, solids: list[Solid], frequency_hz: float, bounds_m=None) -> RadioScene:
        return cls(list(solids), frequency_hz, bounds_m=bounds_m)

    @property
    def n_boxes(self) -> int:
        return len(self.solids)

    # ---- point queries -----------------------------------------------------------------------
    def inside_solid(self, points_m: np.ndarray, margin_m: float = 1e-9) -> np.ndarray:
        """Points strictly inside any box (surfaces count as outside) # [N, 3] -> [N] bool."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 3)
        out = np.zeros(len(p), dtype=bool)
        for i in range(self.n_boxes):
            local = (p - self.centers_m[i]) @ self.rotations[i]
            out |= np.all(np.abs(local) < self.half_sizes_m[i] - margin_m, axis=1)
        return out

    def box_containing(self, point_m) -> int | None:
        """Index of the first box strictly containing ``point_m`` [3], or None."""
        p = np.asarray(point_m, dtype=float).reshape(1, 3)
        for i in range(self.n_boxes):
            local = (p - self.centers_m[i]) @ self.rotations[i]
            if np.all(np.abs(local) < self.half_sizes_m[i] - 1e-9):
                return i
        return None

    def vertical(self) -> np.ndarray:
        """Boxes standing upright whose vertical edges can diffract (walls, pillars, cars) # [M] bool."""
        return np.array([s.kind in VERTICAL_KINDS and s.pitch_rad == 0.0 for s in self.solids], dtype=bool)

    def edge_corners_xy(self, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World x and y of the 4 vertical edges (``CORNER_SIGNS_XY`` order) of ``boxes`` [C] -> ([C, 4], [C, 4])."""
        half, rot, cen = self.half_sizes_m[boxes], self.rotations[boxes], self.centers_m[boxes]
        local = CORNER_SIGNS_XY[None] * half[:, None, :2]  # [C, 4, 2]
        cx = cen[:, None, 0] + rot[:, None, 0, 0] * local[..., 0] + rot[:, None, 0, 1] * local[..., 1]
        cy = cen[:, None, 1] + rot[:, None, 1, 0] * local[..., 0] + rot[:, None, 1, 1] * local[..., 1]
        return cx, cy

    def free_edges(self) -> np.ndarray:
        """Which vertical box edges are free wedges of the union of all solids # [M, 4] bool.

        An edge diffracts only where the solids around it leave more than half of a small circle
        (at the edge's mid-height) free: a lone box corner leaves 3/4, a wall ending flush on
        another wall's face leaves 1/2 (flat) or 1/4 (inner corner), so touching solids act as one
        outline whatever their order in the layout."""
        if self._free_edges is None:
            m = self.n_boxes
            cx, cy = self.edge_corners_xy(np.arange(m))  # [M, 4]
            ang = 2.0 * np.pi * (np.arange(_EDGE_PROBE_DIRS) + 0.5) / _EDGE_PROBE_DIRS
            px = cx[..., None] + _EDGE_PROBE_M * np.cos(ang)  # [M, 4, D]
            py = cy[..., None] + _EDGE_PROBE_M * np.sin(ang)
            pz = np.broadcast_to(self.centers_m[:, 2, None, None], px.shape)
            probe = np.stack([px, py, pz], axis=-1).reshape(-1, 3)
            free = ~self.inside_solid(probe).reshape(m, 4, _EDGE_PROBE_DIRS)
            self._free_edges = free.mean(axis=2) > 0.5 + 0.5 / _EDGE_PROBE_DIRS
        return self._free_edges

    # ---- faces (reflectors) ------------------------------------------------------------------
    def faces(self) -> dict[str, np.ndarray]:
        """All box faces: ``center`` [F, 3], ``normal`` [F, 3] (outward), in-plane axes ``u``, ``v`` [F, 3]
        with half extents ``hu``, ``hv`` [F], and ``box`` [F]; F = 6 M, face f of box i is row 6 i + f."""
        m = self.n_boxes
        center, normal, u, v, hu, hv, box = [], [], [], [], [], [], []
        for i in range(m):
            r, h, c = self.rotations[i], self.half_sizes_m[i], self.centers_m[i]
            for axis in range(3):
                k1, k2 = [k for k in range(3) if k != axis]
                for side in (-1.0, 1.0):
                    n = side * r[:, axis]
                    center.append(c + n * h[axis])
                    normal.append(n)
                    u.append(r[:, k1])
                    v.append(r[:, k2])
                    hu.append(h[k1])
                    hv.append(h[k2])
                    box.append(i)
        as3 = lambda a: np.array(a, dtype=float).reshape(-1, 3)  # noqa: E731
        return {
            "center": as3(center), "normal": as3(normal), "u": as3(u), "v": as3(v),
            "hu": np.array(hu, dtype=float), "hv": np.array(hv, dtype=float), "box": np.array(box, dtype=np.int64),
        }

    # ---- segment crossings -------------------------------------------------------------------
    def _embree_scene(self):
        if self._embree is None:
            from embreex import rtcore_scene
            from embreex.mesh_construction import TriangleMesh

            verts = self.centers_m[:, None, :] + np.einsum("mij,mkj->mki", self.rotations, _CORNERS[None] * self.half_sizes_m[:, None, :])
            faces = (_TRIS[None] + 8 * np.arange(self.n_boxes)[:, None, None]).reshape(-1, 3)  # [12 M, 3]
            scene = rtcore_scene.EmbreeScene()
            TriangleMesh(scene, verts.reshape(-1, 3).astype(np.float32), faces.astype(np.int32))
            # World normal of every triangle: its face's outward box axis.
            face = np.tile(_FACE_OF_TRI, self.n_boxes)
            box = np.repeat(np.arange(self.n_boxes), 12)
            axis, side = face // 2, np.where(face % 2 == 1, 1.0, -1.0)
            tri_normal = self.rotations[box, :, axis] * side[:, None]  # [12 M, 3]
            self._embree = (scene, tri_normal)
        return self._embree

    def crossings(self, start_m: np.ndarray, end_m: np.ndarray, method: str = "embree", ignore_box: np.ndarray | None = None, stop_at_metal: bool = True) -> _Crossings:
        """Boxes crossed by segments ``start_m`` -> ``end_m`` # [K, 3] each; ``method`` 'embree' or 'numpy';
        ``ignore_box`` [K] int: a box index per segment to pass through unseen (-1: none);
        ``stop_at_metal``: embree stops a segment at its first metal box (its loss is the cap anyway)."""
        a = np.asarray(start_m, dtype=float).reshape(-1, 3)
        b = np.asarray(end_m, dtype=float).reshape(-1, 3)
        if self.n_boxes == 0 or len(a) == 0:
            e = np.zeros(0)
            return _Crossings(e.astype(np.int64), e.astype(np.int64), e, e, e)
        ign = np.full(len(a), -1, dtype=np.int64) if ignore_box is None else np.asarray(ignore_box, dtype=np.int64).reshape(len(a))
        if method == "embree":
            return self._crossings_embree(a, b, ign, stop_at_metal)
        if method == "numpy":
            cr = self._crossings_numpy(a, b)
            keep = cr.box != ign[cr.ray]
            return cr.subset(keep)
        raise ValueError(f"method must be 'embree' or 'numpy', got {method!r}")

    def _crossings_numpy(self, a: np.ndarray, b: np.ndarray) -> _Crossings:
        """Analytic slab test of every segment against every box (reference; O(K M))."""
        d = b - a
        length = np.linalg.norm(d, axis=1)
        u = d / np.maximum(length, 1e-300)[:, None]
        rays, boxes, chords, coss, mids = [], [], [], [], []
        for i in range(self.n_boxes):
            o = (a - self.centers_m[i]) @ self.rotations[i]  # [K, 3] box frame
            dl = u @ self.rotations[i]
            h = self.half_sizes_m[i]
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (-h - o) / dl
                t2 = (h - o) / dl
            # Rays parallel to a slab: inside it -> (-inf, inf); outside -> empty.
            par = np.abs(dl) < 1e-15
            inside_slab = np.abs(o) <= h
            tlo = np.where(par, np.where(inside_slab, -np.inf, np.inf), np.minimum(t1, t2))
            thi = np.where(par, np.where(inside_slab, np.inf, -np.inf), np.maximum(t1, t2))
            t_in, t_out = tlo.max(axis=1), thi.min(axis=1)
            ax_in, ax_out = tlo.argmax(axis=1), thi.argmin(axis=1)
            t_in_c = np.maximum(t_in, _EPS_M)
            t_out_c = np.minimum(t_out, length - _EPS_M)
            hit = t_out_c > t_in_c
            if not hit.any():
                continue
            k = np.nonzero(hit)[0]
            cos_in = np.where(t_in[k] > _EPS_M, np.abs(dl[k, ax_in[k]]), 0.0)
            cos_out = np.where(t_out[k] < length[k] - _EPS_M, np.abs(dl[k, ax_out[k]]), 0.0)
            rays.append(k)
            boxes.append(np.full(len(k), i))
            chords.append(t_out_c[k] - t_in_c[k])
            coss.append(np.maximum(cos_in, cos_out))
            mids.append(0.5 * (t_out_c[k] + t_in_c[k]))
        if not rays:
            e = np.zeros(0)
            return _Crossings(e.astype(np.int64), e.astype(np.int64), e, e, e)
        return _Crossings(np.concatenate(rays), np.concatenate(boxes), np.concatenate(chords), np.concatenate(coss), np.concatenate(mids))

    def _crossings_embree(self, a: np.ndarray, b: np.ndarray, ignore: np.ndarray, stop_at_metal: bool) -> _Crossings:
        """Multi-hit embree casting: step past each hit until the segment end, then pair hits per box."""
        scene, tri_normal = self._embree_scene()
        d = b - a
        length = np.linalg.norm(d, axis=1)
        u = d / np.maximum(length, 1e-300)[:, None]
        t_end = length - _EPS_M
        travel = np.full(len(a), _EPS_M)
        active = np.nonzero(t_end > travel)[0]
        hit_ray, hit_tri, hit_t = [], [], []
        u32 = u.astype(np.float32)
        for _ in range(_MAX_LAYERS):
            if active.size == 0:
                break
            org = (a[active] + u[active] * travel[active, None]).astype(np.float32)
            rem = (t_end[active] - travel[active]).astype(np.float32)
            res = scene.run(org, u32[active], dists=rem, output=1)
            prim = res["primID"]
            hit = prim >= 0
            ah = active[hit]
            th = travel[ah] + res["tfar"][hit].astype(float)
            tri_h = prim[hit].astype(np.int64)
            seen = ignore[ah] != tri_h // 12
            hit_ray.append(ah[seen])
            hit_tri.append(tri_h[seen])
            hit_t.append(th[seen])
            travel[ah] = th + _EPS_M
            # A metal box costs the whole cap: nothing further along the segment can matter.
            opaque = self.conductor[tri_h // 12] & seen & stop_at_metal
            active = ah[(travel[ah] < t_end[ah]) & ~opaque]
        if not hit_ray:
            e = np.zeros(0)
            return _Crossings(e.astype(np.int64), e.astype(np.int64), e, e, e)
        ray = np.concatenate(hit_ray)
        tri = np.concatenate(hit_tri)
        t = np.concatenate(hit_t)
        if ray.size == 0:
            e = np.zeros(0)
            return _Crossings(e.astype(np.int64), e.astype(np.int64), e, e, e)
        box = tri // 12
        key = ray * self.n_boxes + box
        order = np.lexsort((t, key))
        key, ray, box, tri, t = key[order], ray[order], box[order], tri[order], t[order]
        first = np.r_[True, key[1:] != key[:-1]]
        i_first = np.nonzero(first)[0]
        i_last = np.r_[i_first[1:] - 1, len(key) - 1]
        r, bx = ray[i_first], box[i_first]
        dot_first = np.einsum("ij,ij->i", u[r], tri_normal[tri[i_first]])
        dot_last = np.einsum("ij,ij->i", u[r], tri_normal[tri[i_last]])
        single = i_first == i_last
        # A lone hit is an exit (segment starts inside) when the ray leaves along the outward normal.
        t_in = np.where(single & (dot_first > 0), _EPS_M, t[i_first])
        t_out = np.where(single & (dot_first <= 0), t_end[r], t[i_last])
        cos_in = np.where(single & (dot_first > 0), 0.0, np.abs(dot_first))
        cos_out = np.where(single & (dot_first <= 0), 0.0, np.abs(dot_last))
        cos = np.maximum(cos_in, cos_out)
        chord = np.maximum(t_out - t_in, 0.0)
        # A lone hit whose segment end is not really inside the box is a corner clip whose second
        # hit fell within the step: a negligible chord, not a crossing to the segment's end.
        if single.any():
            s = np.nonzero(single)[0]
            end_t = np.where(dot_first[s] > 0, _EPS_M, t_end[r[s]])
            p = a[r[s]] + u[r[s]] * end_t[:, None]
            local = np.einsum("ki,kij->kj", p - self.centers_m[bx[s]], self.rotations[bx[s]])
            really = np.all(np.abs(local) <= self.half_sizes_m[bx[s]] + 2 * _EPS_M, axis=1)
            chord[s[~really]] = 0.0
        return _Crossings(r, bx, chord, cos, 0.5 * (t_in + np.maximum(t_out, t_in)))

    def penetration_loss_db(
        self,
        start_m: np.ndarray,
        end_m: np.ndarray,
        polarization: str = "average",
        cap_db: float = 80.0,
        method: str = "embree",
        ignore_box: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Total slab loss along segments # [K, 3] x 2 -> (loss [K] dB capped at ``cap_db``, crossed [K] bool).

        Each crossed box is a slab of its material and thickness d_eff = min(thickness_m, chord * cos),
        at the incidence angle of the more normal of its entry/exit faces; metal costs ``cap_db``."""
        k = len(np.asarray(start_m).reshape(-1, 3))
        return self.loss_from_crossings(self.crossings(start_m, end_m, method, ignore_box), k, polarization, cap_db)

    def loss_from_crossings(self, cr: _Crossings, k: int, polarization: str = "average", cap_db: float = 80.0) -> tuple[np.ndarray, np.ndarray]:
        """(loss [k] dB, crossed [k] bool) of ``k`` segments from their crossings (see ``penetration_loss_db``)."""
        loss = np.zeros(k)
        crossed = np.zeros(k, dtype=bool)
        if cr.ray.size:
            cond = self.conductor[cr.box]
            d_eff = np.minimum(self.thickness_m[cr.box], cr.chord_m * cr.cos_theta)
            per = np.full(cr.ray.size, float(cap_db))
            diel = ~cond
            per[diel & (d_eff <= 1e-12)] = 0.0  # a zero-length chord (grazing a corner) costs nothing
            diel &= d_eff > 1e-12
            if diel.any():
                per[diel] = slab_transmission_loss_db(
                    self.eta[cr.box[diel]], d_eff[diel], self.frequency_hz, cr.cos_theta[diel], polarization
                )
            loss = np.minimum(np.bincount(cr.ray, weights=per, minlength=k), cap_db)
            crossed[cr.ray] = True
        return loss, crossed
