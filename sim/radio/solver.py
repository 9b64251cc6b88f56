"""Path solver in sionna-rt style: ``PathSolver()(scene, tx, rx, points, los=, reflection=, penetration=)``.

Paths: the direct path (Friis + slab penetration per crossed solid), first-order specular
reflections by the image method off every box face (Fresnel half-space loss, each leg paying its own
penetration), reflections of order 2 and up by ray shooting (``sim.radio.bounce``), knife-edge
diffraction around the free vertical edges and over the tops of boxes that block the direct ray
(ITU-R P.526, ``sim.radio.diffraction``), and the same diffraction of paths reflected once off the
floor or the ceiling (image sources). Path powers add incoherently. The result's properties derive
from each other: path gain per type [dB] -> total path gain -> received power [dBm] -> SNR [dB].
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from sim.radio.bounce import bounce_gain_grid
from sim.radio.config import RadioConfigError, ReceiverConfig, TransmitterConfig
from sim.radio.diffraction import Fold, edge_paths, roof_paths
from sim.radio.em import NO_PATH_DB, db_sum, free_space_path_loss_db, fresnel_reflection_loss_db
from sim.radio.scene import RadioScene, _Crossings

_SIDE_EPS_M = 1e-6  # a point this close to a face plane is not in front of it
_CHUNK = 16384  # receivers per reflection batch (bounds memory)
MIRROR_KINDS = ("floor", "ceiling")  # solids whose faces act as image planes for reflected diffraction


@dataclass(frozen=True)
class Paths:
    """Solver output for N receivers. NaN exactly where ``inside_solid`` is True.

    ``gain_db_by_type``: 'los' [N] (direct path), 'reflection' [N] (incoherent sum of first-order
    reflections), 'bounce' [N] (reflections of order 2 and up, by ray shooting), 'diffraction'
    [N] (knife edges around and over blocking boxes) and 'reflected_diffraction' [N] (the same
    after or before one floor / ceiling reflection), each >= NO_PATH_DB outside solids;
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
            total = db_sum(*self.gain_db_by_type.values())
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
        reflected_diffraction: bool = False,
        max_order: int = 1,
        n_rays: int = 1_000_000,
        grid_resolution_m: float = 0.25,
    ) -> Paths:
        """Paths from ``transmitter`` to receivers at ``points_m`` # [N, 3].

        ``reflection`` with ``max_order`` >= 2 adds reflections of orders 2..``max_order`` by
        shooting ``n_rays`` rays (``sim.radio.bounce``), estimated on a grid of
        ``grid_resolution_m`` at each receiver height and interpolated bilinearly.
        ``reflected_diffraction`` adds the diffraction of paths reflected once off the floor or
        the ceiling (reflection-diffraction and diffraction-reflection, by image sources)."""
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
            g[valid], n_diff = self._diffraction(scene, tx, p[valid], cr, penetration)
            gains["diffraction"] = g
        timings["diffraction_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if reflected_diffraction:
            g = np.full(n, np.nan)
            g[valid], k = self._reflected_diffraction(scene, tx, p[valid], penetration)
            n_diff += k
            gains["reflected_diffraction"] = g
        timings["reflected_diffraction_s"] = time.perf_counter() - t0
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

    def _diffraction(self, scene: RadioScene, tx: np.ndarray, rx: np.ndarray, cr: _Crossings, penetration: bool,
                     fold: tuple[Fold, str, np.ndarray] | None = None) -> tuple[np.ndarray, int]:
        """Edge and roof diffraction (``sim.radio.diffraction``) from ``tx`` [3] to ``rx`` [n, 3]
        along rays with crossings ``cr``; legs pay the penetration of the solids they cross.
        ``fold`` (face, end, real end points): ``tx`` ('tx') or ``rx`` ('rx') is an image in the
        face, whose leg folds back at the face (its Fresnel loss) to the real points [3] or [n, 3].
        Incoherent sum [n] dB, number of paths."""
        n = len(rx)
        out, count = [], 0
        e = edge_paths(scene, tx, rx, cr)
        if e is not None:
            g, ray, via_tx, via_rx = e
            legs = [(via_tx, np.broadcast_to(tx, via_tx.shape)), (via_rx, rx[ray])]
            if fold is not None:
                g = g - self._fold_legs(scene, legs, fold, ray)
            g_edge, k = self._legs_sum_db(scene, g, legs, ray, n, penetration, ignore=None if fold is None else fold[0].box)
            out.append(g_edge)
            count += k
        r = roof_paths(scene, tx, rx, cr)
        if r is not None:
            g, has, other, main_m = r
            pen, crossed = scene.loss_from_crossings(other, n, self.polarization, self.penetration_cap_db)
            if fold is not None:
                face, end, real = fold
                far = np.broadcast_to(tx if end == "tx" else rx, main_m.shape)
                q, on, cos = face.fold(main_m, far)
                g = g - np.where(on, self._face_loss_db(scene, face.box, cos), np.inf)
                leg_loss, leg_crossed = scene.penetration_loss_db(
                    q, np.broadcast_to(real, q.shape), self.polarization, self.penetration_cap_db, self.method,
                    ignore_box=np.full(n, face.box))
                pen, crossed = np.minimum(pen + leg_loss, self.penetration_cap_db), crossed | leg_crossed
            g = g - pen if penetration else np.where(crossed, NO_PATH_DB, g)
            out.append(np.maximum(np.where(has, g, NO_PATH_DB), NO_PATH_DB))
            count += int(has.sum())
        return (db_sum(*out) if out else np.full(n, NO_PATH_DB)), count

    def _reflected_diffraction(self, scene: RadioScene, tx: np.ndarray, rx: np.ndarray, penetration: bool) -> tuple[np.ndarray, int]:
        """Reflection-diffraction (from the Tx's image) and diffraction-reflection (towards the
        Rx's image) for each floor / ceiling face in front of the Tx: [n] dB, number of paths.
        The unfolded rays behind the face run through the mirror world: only their real side is traced."""
        n = len(rx)
        out, count = [], 0
        fc = _reflector_faces(scene, tx)
        for f in np.nonzero(np.isin([scene.solids[b].kind for b in fc["box"]], MIRROR_KINDS))[0]:
            face = Fold(fc["center"][f], fc["normal"][f], fc["u"][f], fc["v"][f], float(fc["hu"][f]), float(fc["hv"][f]), int(fc["box"][f]))
            h_tx, h_rx = face.height_m(tx), face.height_m(rx)
            ok = np.nonzero(h_rx > _SIDE_EPS_M)[0]
            if ok.size == 0:
                continue
            r = rx[ok]
            share = h_tx / (h_tx + h_rx[ok])  # the plane's crossing as a fraction of the unfolded ray from the Tx side
            for end in ("tx", "rx"):
                src = face.image(tx) if end == "tx" else tx
                dst = r if end == "tx" else face.image(r)
                # Only the unfolded rays' real side (from the plane on, or up to it) can block.
                d = np.linalg.norm(dst - src, axis=1)
                on_plane = src + share[:, None] * (dst - src)  # [m, 3]
                a, b = (on_plane, dst) if end == "tx" else (np.broadcast_to(src, dst.shape), on_plane)
                cr = scene.crossings(a, b, self.method, ignore_box=np.full(len(dst), face.box), stop_at_metal=False)
                if end == "tx":  # distances along the whole unfolded ray
                    cr = dataclasses.replace(cr, t_mid_m=cr.t_mid_m + (share * d)[cr.ray])
                g = np.full(n, NO_PATH_DB)
                g[ok], k = self._diffraction(scene, src, dst, cr, penetration, fold=(face, end, tx if end == "tx" else r))
                out.append(g)
                count += k
        return (db_sum(*out) if out else np.full(n, NO_PATH_DB)), count

    def _fold_legs(self, scene: RadioScene, legs: list, fold: tuple[Fold, str, np.ndarray], ray: np.ndarray) -> np.ndarray:
        """Replace, in place, the leg of ``legs`` that runs to the image end of ``fold`` by its two
        real halves (via the face); returns the face's Fresnel loss per path [k] dB (inf off the face)."""
        face, end, real = fold
        i = 0 if end == "tx" else 1
        start, image = legs[i]
        q, on, cos = face.fold(start, image)
        legs[i] = (start, q)
        legs.append((q, np.broadcast_to(real, q.shape) if end == "tx" else real[ray]))
        return np.where(on, self._face_loss_db(scene, face.box, cos), np.inf)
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
        return self._legs_sum_db(scene, g, [(q, np.broadcast_to(tx, q.shape)), (q, r)], idx, n, penetration)

    def _face_loss_db(self, scene: RadioScene, box: int, cos: np.ndarray) -> np.ndarray:
        """Fresnel reflection loss off ``box`` at incidence cosines ``cos`` [k] dB (0 for a conductor)."""
        if scene.conductor[box]:
            return np.zeros_like(cos)
        return fresnel_reflection_loss_db(scene.eta[box], cos, self.polarization)

    def _legs_sum_db(self, scene: RadioScene, g: np.ndarray, legs: list, owner: np.ndarray, n: int, penetration: bool,
                     ignore: int | None = None) -> tuple[np.ndarray, int]:
        """Charge each path [k] the penetration of all its ``legs`` (segments (start [k, 3], end
        [k, 3]); ``ignore``: a box no leg sees), capped per path, then sum path powers per receiver
        ``owner`` [k] incoherently: ([n] dB, k)."""
        k = len(owner)
        starts = np.concatenate([a for a, _ in legs])
        ends = np.concatenate([b for _, b in legs])
        ign = None if ignore is None else np.full(len(starts), ignore)
        loss, crossed = scene.penetration_loss_db(starts, ends, self.polarization, self.penetration_cap_db, self.method, ign)
        loss, crossed = loss.reshape(len(legs), k).sum(axis=0), crossed.reshape(len(legs), k).any(axis=0)
        g = g - np.minimum(loss, self.penetration_cap_db) if penetration else np.where(crossed, -np.inf, g)
        power = np.bincount(owner, weights=10.0 ** (g / 10.0), minlength=n)
        with np.errstate(divide="ignore"):
            total = 10.0 * np.log10(power)
        return np.maximum(total, NO_PATH_DB), k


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
