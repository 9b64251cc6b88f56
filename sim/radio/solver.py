"""Path solver in sionna-rt style: ``PathSolver()(scene, tx, rx, points, los=, reflection=, penetration=)``.

Paths: the direct path (Friis + slab penetration per crossed solid) and first-order specular
reflections by the image method off every box face (Fresnel half-space loss, each leg paying its own
penetration), optionally knife-edge diffraction around the vertical edges of boxes that block the
direct ray (ITU-R P.526 single-edge J(nu), relative to free space over the direct distance; each leg
pays its own penetration). Path powers add incoherently. The result's properties derive from each other:
path gain per type [dB] -> total path gain -> received power [dBm] -> SNR [dB].
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from sim.radio.bounce import bounce_gain_grid
from sim.radio.config import RadioConfigError, ReceiverConfig, TransmitterConfig
from sim.radio.em import free_space_path_loss_db, fresnel_reflection_loss_db
from sim.radio.scene import CORNER_SIGNS_XY, RadioScene

NO_PATH_DB = -250.0  # path gain reported where no path reaches the point (all blocked) [dB]
_SIDE_EPS_M = 1e-6  # a point this close to a face plane is not in front of it
_MAX_DIFFRACTION_BLOCKERS = 3  # diffraction is traced for direct rays blocked by at most this many boxes
_CHUNK = 16384  # receivers per reflection batch (bounds memory)
_EDGE_OFFSET_M = 1e-3  # a diffraction point's distance from its box corner [m]


@dataclass(frozen=True)
class Paths:
    """Solver output for N receivers. NaN exactly where ``inside_solid`` is True.

    ``gain_db_by_type``: 'los' [N] (direct path), 'reflection' [N] (incoherent sum of first-order
    reflections), 'bounce' [N] (reflections of order 2 and up, by ray shooting) and 'diffraction'
    [N] (knife-edge around vertical edges of blocking boxes), each >= NO_PATH_DB outside solids;
    ``timings_s`` splits the solve time by path type."""

    gain_db_by_type: dict[str, np.ndarray]
    inside_solid: np.ndarray  # [N] bool
    transmitter: TransmitterConfig
    receiver: ReceiverConfig
    timings_s: dict[str, float] = field(default_factory=dict)
    n_reflection_paths: int = 0
    n_diffraction_paths: int = 0

    @property
    def path_gain_db(self) -> np.ndarray:
        """Incoherent total of all path types [dB] # [N]."""
        with np.errstate(invalid="ignore"):
            total = _db_sum(*self.gain_db_by_type.values())
        return np.where(self.inside_solid, np.nan, total)

    @property
    def received_power_dbm(self) -> np.ndarray:
        """P_tx + G_tx + G_rx + path gain [dBm] # [N]."""
        t, r = self.transmitter, self.receiver
        return t.tx_power_dbm + t.antenna_gain_dbi + r.antenna_gain_dbi + self.path_gain_db

    @property
    def noise_floor_dbm(self) -> float:
        return self.receiver.noise_floor_dbm

    @property
    def snr_db(self) -> np.ndarray:
        """Noise-free SNR received power - (kTB + NF) [dB] # [N] (no sensitivity floor applied)."""
        return self.received_power_dbm - self.noise_floor_dbm


def check_transmitter(scene: RadioScene, transmitter: TransmitterConfig) -> np.ndarray:
    """The transmitter position # [3]; raises ``RadioConfigError`` outside the footprint or inside a solid."""
    if abs(transmitter.frequency_hz - scene.frequency_hz) > 1e-6 * scene.frequency_hz:
        raise RadioConfigError(
            f"transmitter.frequency_hz={transmitter.frequency_hz} differs from the scene's {scene.frequency_hz} Hz"
        )
    tx = np.asarray(transmitter.position_m, dtype=float)
    if scene.bounds_m is not None:
        x0, y0, x1, y1 = scene.bounds_m
        if not (x0 <= tx[0] <= x1 and y0 <= tx[1] <= y1):
            raise RadioConfigError(
                f"transmitter.position_m={tuple(transmitter.position_m)} lies outside the footprint "
                f"[{x0}, {x1}] x [{y0}, {y1}] m"
            )
    i = scene.box_containing(tx)
    if i is not None:
        s = scene.solids[i]
        raise RadioConfigError(
            f"transmitter.position_m={tuple(transmitter.position_m)} lies inside solid {s.name!r} ({s.kind}, {s.material})"
        )
    return tx


def check_points(points_m) -> np.ndarray:
    """Receiver points as a float array # [N, 3]; raises ``RadioConfigError`` on bad shape or non-finite values."""
    p = np.asarray(points_m, dtype=float)
    if p.ndim == 1 and p.shape == (3,):
        p = p[None]
    if p.ndim != 2 or p.shape[1] != 3:
        raise RadioConfigError(f"points_m must have shape [N, 3], got {p.shape}")
    bad = ~np.all(np.isfinite(p), axis=1)
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise RadioConfigError(f"points_m[{i}] = {p[i].tolist()} is not finite ({int(bad.sum())} bad rows)")
    return p


class PathSolver:
    """Computes the noise-free field; stateless, so one instance serves any scene.

    ``polarization`` ('average' | 'te' | 'tm') and ``penetration_cap_db`` follow ``RadioConfig``;
    ``method`` picks the crossing backend ('embree' or the reference 'numpy')."""

    def __init__(self, polarization: str = "average", penetration_cap_db: float = 80.0, method: str = "embree"):
        if polarization not in ("average", "te", "tm"):
            raise RadioConfigError(f"polarization must be 'average', 'te' or 'tm', got {polarization!r}")
        if not penetration_cap_db > 0:
            raise RadioConfigError(f"penetration_cap_db must be positive, got {penetration_cap_db!r}")
        self.polarization = polarization
        self.penetration_cap_db = float(penetration_cap_db)
        self.method = method

    def __call__(
        self,
        scene: RadioScene,
        transmitter: TransmitterConfig,
        receiver: ReceiverConfig,
        points_m: np.ndarray,
        *,
        los: bool = True,
        reflection: bool = True,
        penetration: bool = True,
        diffraction: bool = False,
        max_order: int = 1,
        n_rays: int = 1_000_000,
        grid_resolution_m: float = 0.25,
    ) -> Paths:
        """Paths from ``transmitter`` to receivers at ``points_m`` # [N, 3].

        ``reflection`` with ``max_order`` >= 2 adds reflections of orders 2..``max_order`` by
        shooting ``n_rays`` rays (``sim.radio.bounce``), estimated on a grid of
        ``grid_resolution_m`` at each receiver height and interpolated bilinearly."""
        tx = check_transmitter(scene, transmitter)
        p = check_points(points_m)
        n = len(p)
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        inside = scene.inside_solid(p)
        timings["inside_s"] = time.perf_counter() - t0
        valid = np.nonzero(~inside)[0]
        gains: dict[str, np.ndarray] = {}
        t0 = time.perf_counter()
        cr = None
        if los or diffraction:
            g = np.full(n, np.nan)
            g[valid], cr = self._direct(scene, tx, p[valid], penetration)
            if los:
                gains["los"] = g
        timings["los_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        n_diff = 0
        if diffraction:
            g = np.full(n, np.nan)
            g_edge, n_diff = self._diffraction(scene, tx, p[valid], cr, penetration)
            g_roof, n_roof = self._roof_diffraction(scene, tx, p[valid], cr, penetration)
            g[valid] = _db_sum(g_edge, g_roof)
            n_diff += n_roof
            gains["diffraction"] = g
        timings["diffraction_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        n_refl = 0
        if reflection:
            g = np.full(n, np.nan)
            out = np.empty(len(valid))
            for s in range(0, len(valid), _CHUNK):
                idx = valid[s : s + _CHUNK]
                out[s : s + _CHUNK], k = self._reflections(scene, tx, p[idx], penetration)
                n_refl += k
            g[valid] = out
            gains["reflection"] = g
        timings["reflection_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if reflection and max_order >= 2:
            g = np.full(n, np.nan)
            g[valid] = self._bounces(scene, tx, p[valid], max_order, n_rays, grid_resolution_m)
            gains["bounce"] = g
        timings["bounce_s"] = time.perf_counter() - t0
        return Paths(gains, inside, transmitter, receiver, timings, n_refl, n_diff)

    def _bounces(self, scene: RadioScene, tx: np.ndarray, rx: np.ndarray, max_order: int, n_rays: int,
                 resolution_m: float) -> np.ndarray:
        """Reflections of orders 2..``max_order`` at ``rx`` # [n, 3] -> [n] dB: one ray-shooting
        grid per receiver height over the receivers' extent, bilinear between its nodes."""
        out = np.full(len(rx), NO_PATH_DB)
        if len(rx) == 0:
            return out
        heights, which = np.unique(np.round(rx[:, 2], 6), return_inverse=True)
        for k, h in enumerate(heights):
            idx = np.nonzero(which == k)[0]
            xy = rx[idx, :2]
            origin = xy.min(axis=0)
            shape = tuple((np.floor((xy.max(axis=0) - origin) / resolution_m + 1e-6).astype(int) + 2)[::-1])  # (ny, nx)
            grid = bounce_gain_grid(scene, tx, float(h), (float(origin[0]), float(origin[1])), shape, resolution_m,
                                    min_order=2, max_order=max_order, n_rays=n_rays, polarization=self.polarization)
            fx = (xy[:, 0] - origin[0]) / resolution_m
            fy = (xy[:, 1] - origin[1]) / resolution_m
            ix, iy = np.floor(fx).astype(int), np.floor(fy).astype(int)
            ax, ay = fx - ix, fy - iy
            lin = ((1 - ax) * (1 - ay) * grid[iy, ix] + ax * (1 - ay) * grid[iy, ix + 1]
                   + (1 - ax) * ay * grid[iy + 1, ix] + ax * ay * grid[iy + 1, ix + 1])
            with np.errstate(divide="ignore"):
                out[idx] = np.maximum(10.0 * np.log10(lin), NO_PATH_DB)
        return out

    # ---- path types ----------------------------------------------------------------------------
    def _direct(self, scene: RadioScene, tx: np.ndarray, rx: np.ndarray, penetration: bool):
        """Direct-path gain [n] dB and the crossings of the direct rays (for diffraction)."""
        d = np.linalg.norm(rx - tx, axis=1)
        g = -free_space_path_loss_db(np.maximum(d, 1e-3), scene.frequency_hz)
        # Every blocking box is needed (diffraction edges), so no early stop at metal here.
        cr = scene.crossings(np.broadcast_to(tx, rx.shape), rx, method=self.method, stop_at_metal=False)
        loss, crossed = scene.loss_from_crossings(cr, len(rx), self.polarization, self.penetration_cap_db)
        g = g - loss if penetration else np.where(crossed, NO_PATH_DB, g)
        return np.maximum(g, NO_PATH_DB), cr

    def _diffraction(self, scene: RadioScene, tx: np.ndarray, rx: np.ndarray, cr, penetration: bool) -> tuple[np.ndarray, int]:
        """Knife-edge diffraction (ITU-R P.526 J(nu)) around the two outermost vertical edges (one on
        each side of the direct ray, so the choice is reciprocal) of every box blocking a direct ray
        (rays blocked by at most ``_MAX_DIFFRACTION_BLOCKERS`` boxes);
        legs pay the penetration of the other solids. Incoherent sum [n] dB, number of paths."""
        n = len(rx)
        vertical = scene.vertical()
        if cr.ray.size == 0 or not vertical.any():
            return np.full(n, NO_PATH_DB), 0
        keep = vertical[cr.box]
        # Single-edge diffraction only helps where a few boxes block the ray: around one of many,
        # the legs still cross the others (and it would cost the most rays).
        n_block = np.bincount(cr.ray[keep], minlength=n)
        keep &= n_block[cr.ray] <= _MAX_DIFFRACTION_BLOCKERS
        ray0, box0 = cr.ray[keep], cr.box[keep]
        if ray0.size == 0:
            return np.full(n, NO_PATH_DB), 0
        cx, cy = scene.edge_corners_xy(box0)  # [C, 4]
        r0 = rx[ray0]
        dx, dy = r0[:, 0] - tx[0], r0[:, 1] - tx[1]
        side = dx[:, None] * (cy - tx[1]) - dy[:, None] * (cx - tx[0])  # signed offset of each corner
        rank = np.argsort(side, axis=1)
        # Per side of the direct ray, the outermost corner (the edge) and the next one out: a box's
        # end face is a pair of edges, the Tx leg leaves from the pair's corner nearer the Tx and
        # the Rx leg from the other, so a thin screen acts as one knife edge and no leg cuts back
        # through the box.
        pick = rank[:, [3, 0]]  # [C, 2]
        pair = rank[:, [2, 1]]  # [C, 2]
        # An outermost corner that touches another solid is no edge of the merged outline: the
        # wave has to go around that solid, whose own corners are traced when it blocks the ray.
        pick_ok = scene.free_edges()[box0[:, None], pick].ravel()
        ray, box = np.repeat(ray0, 2)[pick_ok], np.repeat(box0, 2)[pick_ok]
        cidx = np.repeat(np.arange(ray0.size), 2)[pick_ok]
        k_corner, k_pair = pick.ravel()[pick_ok], pair.ravel()[pick_ok]
        ex, ey = cx[cidx, k_corner], cy[cidx, k_corner]
        e_main, e_pair = self._edge_points(scene, box, k_corner, ex, ey), self._edge_points(scene, box, k_pair, cx[cidx, k_pair], cy[cidx, k_pair])
        near_tx = np.hypot(*(e_main[:, :2] - tx[:2]).T) <= np.hypot(*(e_pair[:, :2] - tx[:2]).T)
        via_tx = np.where(near_tx[:, None], e_main, e_pair)
        via_rx = np.where(near_tx[:, None], e_pair, e_main)
        half, cen = scene.half_sizes_m[box], scene.centers_m[box]
        r = rx[ray]
        # Edge point on the shortest Tx-edge-Rx path: z interpolated by horizontal distances.
        h1 = np.hypot(ex - tx[0], ey - tx[1])
        h2 = np.hypot(r[:, 0] - ex, r[:, 1] - ey)
        z = tx[2] + (r[:, 2] - tx[2]) * h1 / np.maximum(h1 + h2, 1e-12)
        z = np.clip(z, cen[:, 2] - half[:, 2], cen[:, 2] + half[:, 2])
        e = np.column_stack([ex, ey, z])
        via_tx[:, 2] = via_rx[:, 2] = z
        d1 = np.linalg.norm(e - tx, axis=1)
        d2 = np.linalg.norm(r - e, axis=1)
        direct = r - tx
        dlen = np.linalg.norm(direct, axis=1)
        clearance = np.linalg.norm(np.cross(e - tx, direct), axis=1) / np.maximum(dlen, 1e-12)
        lam = 299_792_458.0 / scene.frequency_hz
        nu = clearance * np.sqrt(2.0 / lam * (1.0 / np.maximum(d1, 1e-6) + 1.0 / np.maximum(d2, 1e-6)))
        g = -free_space_path_loss_db(np.maximum(dlen, 1e-3), scene.frequency_hz) - _knife_edge_db(nu)
        return self._two_leg_sum_db(scene, g, via_tx, tx, r, ray, n, penetration, via_rx=via_rx)

    def _roof_diffraction(self, scene: RadioScene, tx: np.ndarray, rx: np.ndarray, cr, penetration: bool) -> tuple[np.ndarray, int]:
        """Diffraction over the tops of boxes lower than the ceiling (cars, low walls) crossed by the
        direct ray, each modelled as a knife edge at its top above the chord's midpoint, after
        Deygout: the main edge (largest nu) plus the worst edge on each side of it, each J(nu) of
        ITU-R P.526; the path keeps the direct ray's plan, so it pays the penetration of the other
        (full-height) solids the direct ray crosses. Returns ([n] dB, number of rays with such a path)."""
        n = len(rx)
        m = scene.n_boxes
        if cr.ray.size == 0 or m == 0:
            return np.full(n, NO_PATH_DB), 0
        vertical = scene.vertical()
        top = scene.centers_m[:, 2] + scene.half_sizes_m[:, 2]
        if not vertical.any():
            return np.full(n, NO_PATH_DB), 0
        # Over the top needs room below the ceiling slab (no ceiling: open above every box).
        ceilings = [i for i, s in enumerate(scene.solids) if s.kind == "ceiling"]
        ceiling_z = min((scene.centers_m[i, 2] - scene.half_sizes_m[i, 2] for i in ceilings), default=np.inf)
        low = vertical & (top < ceiling_z - 0.05)
        rows = low[cr.box]
        if not rows.any():
            return np.full(n, NO_PATH_DB), 0
        ray, box = cr.ray[rows], cr.box[rows]
        dist = np.linalg.norm(rx - tx, axis=1)  # [n]
        d = dist[ray]
        s_ = np.clip(cr.t_mid_m[rows] / np.maximum(d, 1e-9), 1e-6, 1 - 1e-6)
        z_tx, z_rx = tx[2], rx[ray, 2]
        lam = 299_792_458.0 / scene.frequency_hz
        h = top[box] - (z_tx + s_ * (z_rx - z_tx))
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
        # Sub-paths: Tx -> main edge and main edge -> Rx, each with its worst obstruction.
        before, after = s_ < sm - 1e-9, s_ > sm + 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            zb = z_tx + (s_ / sm) * (tm - z_tx)
            nb = (top[box] - zb) * np.sqrt(2.0 / lam * (1.0 / (s_ * d) + 1.0 / ((sm - s_) * d)))
            za = tm + ((s_ - sm) / (1.0 - sm)) * (z_rx - tm)
            na = (top[box] - za) * np.sqrt(2.0 / lam * (1.0 / ((s_ - sm) * d) + 1.0 / ((1.0 - s_) * d)))
        nu_b = np.full(n, -np.inf)
        nu_a = np.full(n, -np.inf)
        np.maximum.at(nu_b, ray[before], nb[before])
        np.maximum.at(nu_a, ray[after], na[after])
        loss = _knife_edge_db(nu_m) + _knife_edge_db(nu_b) + _knife_edge_db(nu_a)
        other = cr.subset(~low[cr.box])
        pen, crossed = scene.loss_from_crossings(other, n, self.polarization, self.penetration_cap_db)
        g = -free_space_path_loss_db(np.maximum(dist, 1e-3), scene.frequency_hz) - loss
        g = g - pen if penetration else np.where(crossed, NO_PATH_DB, g)
        g = np.where(has, g, NO_PATH_DB)
        return np.maximum(g, NO_PATH_DB), int(has.sum())

    def _reflections(self, scene: RadioScene, tx: np.ndarray, rx: np.ndarray, penetration: bool) -> tuple[np.ndarray, int]:
        """Incoherent sum of first-order reflections at ``rx`` # [n, 3] -> ([n] dB, number of paths)."""
        n = len(rx)
        if scene.n_boxes == 0 or n == 0:
            return np.full(n, NO_PATH_DB), 0
        fc = _reflector_faces(scene, tx)
        pts, idx, refl_pts, img_d, cos_i, face_box = [], [], [], [], [], []
        for f in range(len(fc["center"])):
            c, nrm = fc["center"][f], fc["normal"][f]
            h_tx = fc["h_tx"][f]
            h_rx = (rx - c) @ nrm  # [n]
            ok = np.nonzero(h_rx > _SIDE_EPS_M)[0]
            if ok.size == 0:
                continue
            img = tx - 2.0 * h_tx * nrm
            r = rx[ok]
            t = h_tx / (h_tx + h_rx[ok])
            q = img + t[:, None] * (r - img)  # specular point on the face plane # [k, 3]
            loc = q - c
            inside_face = (np.abs(loc @ fc["u"][f]) <= fc["hu"][f]) & (np.abs(loc @ fc["v"][f]) <= fc["hv"][f])
            if not inside_face.any():
                continue
            ok, q, r = ok[inside_face], q[inside_face], r[inside_face]
            dist = np.linalg.norm(r - img, axis=1)  # unfolded path length
            leg = np.linalg.norm(r - q, axis=1)
            idx.append(ok)
            refl_pts.append(q)
            pts.append(r)
            img_d.append(dist)
            cos_i.append(h_rx[ok] / np.maximum(leg, 1e-12))
            face_box.append(np.full(ok.size, fc["box"][f]))
        if not idx:
            return np.full(n, NO_PATH_DB), 0
        idx = np.concatenate(idx)
        q = np.concatenate(refl_pts)
        r = np.concatenate(pts)
        dist = np.concatenate(img_d)
        cos_i = np.concatenate(cos_i)
        box = np.concatenate(face_box)
        g = -free_space_path_loss_db(np.maximum(dist, 1e-3), scene.frequency_hz)
        refl_loss = np.zeros(len(idx))
        diel = ~scene.conductor[box]
        refl_loss[diel] = fresnel_reflection_loss_db(scene.eta[box[diel]], cos_i[diel], self.polarization)
        g -= refl_loss
        # Both legs start on the reflecting face and run into its front half-space.
        return self._two_leg_sum_db(scene, g, q, tx, r, idx, n, penetration)

    @staticmethod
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

    def _two_leg_sum_db(self, scene: RadioScene, g, via, tx, rx, owner, n: int, penetration: bool,
                        via_rx: np.ndarray | None = None) -> tuple[np.ndarray, int]:
        """Charge each path its penetration on both legs (``via`` [k, 3] to ``tx``, and ``via_rx``
        [k, 3], default ``via``, to its receiver ``rx`` [k, 3]), then sum path powers per receiver
        ``owner`` [k] incoherently: ([n] dB, k)."""
        k = len(owner)
        starts = np.concatenate([via, via if via_rx is None else via_rx])
        ends = np.concatenate([np.broadcast_to(tx, via.shape), rx])
        loss, crossed = scene.penetration_loss_db(starts, ends, self.polarization, self.penetration_cap_db, self.method)
        if penetration:
            g = g - np.minimum(loss[:k] + loss[k:], self.penetration_cap_db)
        else:
            g = np.where(crossed[:k] | crossed[k:], -np.inf, g)
        power = np.bincount(owner, weights=10.0 ** (g / 10.0), minlength=n)
        with np.errstate(divide="ignore"):
            total = 10.0 * np.log10(power)
        return np.maximum(total, NO_PATH_DB), k


def _db_sum(*gains_db: np.ndarray) -> np.ndarray:
    """Incoherent sum of path gains [dB]; NO_PATH_DB entries are absent paths, not powers."""
    lin = sum(np.where(g > NO_PATH_DB, 10.0 ** (g / 10.0), 0.0) for g in gains_db)
    with np.errstate(divide="ignore"):
        return np.maximum(10.0 * np.log10(lin), NO_PATH_DB)


def _knife_edge_db(nu: np.ndarray) -> np.ndarray:
    """ITU-R P.526 single knife-edge loss J(nu) [dB]; 0 for nu <= -0.78 (no obstruction) and -inf nu."""
    nu = np.asarray(nu, dtype=float)
    safe = np.where(np.isfinite(nu) & (nu > -0.78), nu, 0.0)
    j = 6.9 + 20.0 * np.log10(np.sqrt((safe - 0.1) ** 2 + 1.0) + safe - 0.1)
    return np.where(np.isfinite(nu) & (nu > -0.78), j, 0.0)


def _reflector_faces(scene: RadioScene, tx: np.ndarray) -> dict[str, np.ndarray]:
    """Faces that can reflect the transmitter: it is in front of them, and the face is not buried in
    another box (a wall's end against the outer wall); floor and ceiling are always kept."""
    fc = scene.faces()
    h_tx = np.einsum("ij,ij->i", tx - fc["center"], fc["normal"])
    keep = h_tx > _SIDE_EPS_M
    probe = fc["center"] + 1e-3 * fc["normal"]
    kinds = np.array([scene.solids[b].kind for b in fc["box"]])
    buried = scene.inside_solid(probe) & ~np.isin(kinds, ("floor", "ceiling"))
    keep &= ~buried
    out = {k: v[keep] for k, v in fc.items()}
    out["h_tx"] = h_tx[keep]
    return out
