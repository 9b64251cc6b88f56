"""Lidar rays against the static part of a MuJoCo world, as ``mujoco.mj_multiRay`` casts them.

``StaticRayCaster.for_model`` takes the geoms a lidar's rays test (``mj_multiRay``'s filters:
geom group, visible, not on the excluded body) and, when every one of them is fixed to the world
and is a box or a plane (the garage: box solids, the floor plane), casts the rays itself in a
compiled loop; otherwise it returns None and the lidar keeps ``mj_multiRay``. The intersection
tests are MuJoCo's (``engine_ray.c`` ``ray_box`` / ``ray_plane``), operation for operation, and
the nearest hit wins with MuJoCo's tie rule (the lower geom id), so distances and geom ids are
MuJoCo's bit for bit (``tests/test_raycast.py``, on random points, rays and cutoffs). What differs
is the culling: each ray visits the geoms nearest first and stops at the first one farther than
its hit, and skips those whose world bounding box it cannot reach (azimuth sector, height),
instead of MuJoCo's per-ray pass over every body, the robot's included (about 0.05 ms against
0.15 ms for 360 rays in a garage of 56 boxes).
"""

from __future__ import annotations

import math

import mujoco
import numba
import numpy as np

_BOX, _PLANE = int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_PLANE)
_MINVAL = mujoco.mjMINVAL  # MuJoCo's "zero" in the ray tests


@numba.njit(cache=True, nogil=True)
def _ray_sphere(cx, cy, cz, dist_sqr, px, py, pz, vx, vy, vz):  # pragma: no cover - compiled
    """engine_ray.c ray_sphere with ray_quad: the first non-negative root, or -1."""
    dx, dy, dz = px - cx, py - cy, pz - cz
    a = vx * vx + vy * vy + vz * vz
    b = vx * dx + vy * dy + vz * dz
    c = dx * dx + dy * dy + dz * dz - dist_sqr
    det = b * b - a * c
    if det < _MINVAL:
        return -1.0
    det = math.sqrt(det)
    x0 = (-b - det) / a
    x1 = (-b + det) / a
    if x0 >= 0:
        return x0
    if x1 >= 0:
        return x1
    return -1.0


@numba.njit(cache=True, nogil=True, inline="always")
def _local(g, xpos, xmat, px, py, pz, vx, vy, vz):  # pragma: no cover - compiled
    """engine_ray.c ray_map: the ray's point and direction in the frame of geom ``g``."""
    d0, d1, d2 = px - xpos[g, 0], py - xpos[g, 1], pz - xpos[g, 2]
    lp0 = xmat[g, 0] * d0 + xmat[g, 3] * d1 + xmat[g, 6] * d2
    lp1 = xmat[g, 1] * d0 + xmat[g, 4] * d1 + xmat[g, 7] * d2
    lp2 = xmat[g, 2] * d0 + xmat[g, 5] * d1 + xmat[g, 8] * d2
    lv0 = xmat[g, 0] * vx + xmat[g, 3] * vy + xmat[g, 6] * vz
    lv1 = xmat[g, 1] * vx + xmat[g, 4] * vy + xmat[g, 7] * vz
    lv2 = xmat[g, 2] * vx + xmat[g, 5] * vy + xmat[g, 8] * vz
    return (lp0, lp1, lp2), (lv0, lv1, lv2)


@numba.njit(cache=True, nogil=True, inline="always")
def _ray_box(g, xpos, xmat, size, px, py, pz, vx, vy, vz):  # pragma: no cover - compiled
    """engine_ray.c ray_box for geom ``g``: distance to the nearest face hit, or -1."""
    s = (size[g, 0], size[g, 1], size[g, 2])
    ssz = s[0] * s[0] + s[1] * s[1] + s[2] * s[2]
    if _ray_sphere(xpos[g, 0], xpos[g, 1], xpos[g, 2], ssz, px, py, pz, vx, vy, vz) < 0:
        return -1.0
    lp, lv = _local(g, xpos, xmat, px, py, pz, vx, vy, vz)
    x = -1.0
    for i in range(3):
        if abs(lv[i]) > _MINVAL:
            j0 = 1 if i == 0 else 0
            j1 = 1 if i == 2 else 2
            for side in (-1.0, 1.0):
                sol = (side * s[i] - lp[i]) / lv[i]
                if sol >= 0:
                    q0 = lp[j0] + sol * lv[j0]
                    q1 = lp[j1] + sol * lv[j1]
                    if abs(q0) <= s[j0] and abs(q1) <= s[j1]:
                        if x < 0 or sol < x:
                            x = sol
    return x


@numba.njit(cache=True, nogil=True, inline="always")
def _ray_plane(g, xpos, xmat, size, px, py, pz, vx, vy, vz):  # pragma: no cover - compiled
    """engine_ray.c ray_plane for geom ``g``: distance to the front face within the rendered rectangle, or -1."""
    lp, lv = _local(g, xpos, xmat, px, py, pz, vx, vy, vz)
    if lv[2] > -_MINVAL:
        return -1.0
    x = -lp[2] / lv[2]
    if x < 0:
        return -1.0
    q0 = lp[0] + x * lv[0]
    q1 = lp[1] + x * lv[1]
    if (size[g, 0] <= 0 or abs(q0) <= size[g, 0]) and (size[g, 1] <= 0 or abs(q1) <= size[g, 1]):
        return x
    return -1.0


@numba.njit(cache=True, nogil=True)
def _sectors(pnt, xpos, lo, hi, radius, pad):  # pragma: no cover - compiled
    """Per geom, nearest first: (order [g], the least distance from ``pnt`` [g], azimuth sector
    [g, 2] of its footprint seen from ``pnt`` (-pi..pi, a0 > a1 when it wraps; all: -inf, inf))."""
    n_geom = len(radius)
    near = np.empty(n_geom)
    sector = np.empty((n_geom, 2))
    for g in range(n_geom):
        sector[g, 0], sector[g, 1] = -np.inf, np.inf
        if radius[g] < 0:  # a plane
            near[g] = 0.0
            continue
        d0, d1, d2 = xpos[g, 0] - pnt[0], xpos[g, 1] - pnt[1], xpos[g, 2] - pnt[2]
        near[g] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - radius[g] - pad
        if lo[g, 0] - pad <= pnt[0] <= hi[g, 0] + pad and lo[g, 1] - pad <= pnt[1] <= hi[g, 1] + pad:
            continue  # pnt above or below the footprint: every azimuth
        mid = math.atan2(0.5 * (lo[g, 1] + hi[g, 1]) - pnt[1], 0.5 * (lo[g, 0] + hi[g, 0]) - pnt[0])
        dmin, dmax = np.inf, -np.inf
        for k in range(4):
            off = math.atan2((lo[g, 1] if k & 2 else hi[g, 1]) - pnt[1], (lo[g, 0] if k & 1 else hi[g, 0]) - pnt[0]) - mid
            off = off - 2 * math.pi if off > math.pi else (off + 2 * math.pi if off < -math.pi else off)
            dmin, dmax = min(dmin, off), max(dmax, off)
        a0, a1 = mid + dmin - pad, mid + dmax + pad
        sector[g, 0] = a0 + 2 * math.pi if a0 < -math.pi else a0
        sector[g, 1] = a1 - 2 * math.pi if a1 > math.pi else a1
    order = np.argsort(near)
    return order, near, sector


@numba.njit(cache=True, nogil=True)
def _cast(pnt, dirs, cutoff, xpos, xmat, size, lo, hi, radius, ids, geomid, dist):  # pragma: no cover - compiled
    """The nearest hit of each ray among the geoms within ``cutoff``: ``dist`` [n] (-1: none) and
    ``geomid`` [n] (``ids`` of the geom, -1: none; the lowest among equal distances, as MuJoCo's loop).

    Each ray visits the geoms nearest first until one is farther than its hit, and tests only those
    whose world bounding box ``lo``/``hi`` [g, 3] it can reach (azimuth sector, height); planes
    (``radius`` < 0) meet every ray, boxes are bounded by a sphere of ``radius`` [g] about ``xpos``."""
    pad = 1e-6  # [m] / [rad]: the culls keep every ray within this of a bounding box
    order, near, sector = _sectors(pnt, xpos, lo, hi, radius, pad)
    px, py, pz = pnt[0], pnt[1], pnt[2]
    for i in range(len(dirs)):
        vx, vy, vz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        steep = vx * vx + vy * vy < 1e-12  # no azimuth to speak of: every sector
        az = math.atan2(vy, vx)
        best, best_g = -1.0, -1
        for g in order:
            if best >= 0 and near[g] > best:
                break  # every geom from here on is farther than the hit
            if radius[g] < 0:
                d = _ray_plane(g, xpos, xmat, size, px, py, pz, vx, vy, vz)
            else:
                a0, a1 = sector[g, 0], sector[g, 1]
                if not steep and ((a0 <= a1 and (az < a0 or az > a1)) or (a0 > a1 and a1 < az < a0)):
                    continue
                if (vz >= 0 and pz > hi[g, 2] + pad) or (vz <= 0 and pz < lo[g, 2] - pad):
                    continue  # the ray's heights from pnt on cannot reach the box's
                d = _ray_box(g, xpos, xmat, size, px, py, pz, vx, vy, vz)
            if d >= 0 and (best < 0 or d < best or (d == best and g < best_g)):
                best, best_g = d, g
        if best_g < 0 or best > cutoff:
            dist[i], geomid[i] = -1.0, -1
        else:
            dist[i], geomid[i] = best, ids[best_g]


def _tested_geoms(model: mujoco.MjModel, geomgroup: np.ndarray | None, bodyexclude: int) -> np.ndarray:
    """Geom ids ``mj_multiRay`` tests (flg_static on), in MuJoCo's order (engine_ray.c ray_eliminate)."""
    m = model
    mat_alpha = np.where(m.geom_matid >= 0, m.mat_rgba[np.maximum(m.geom_matid, 0), 3], 1.0)
    visible = np.where(m.geom_matid >= 0, mat_alpha != 0, m.geom_rgba[:, 3] != 0)
    keep = (m.geom_bodyid != bodyexclude) & visible
    if geomgroup is not None:
        flat = np.isin(m.geom_type, (_PLANE, int(mujoco.mjtGeom.mjGEOM_HFIELD)))
        group = np.clip(m.geom_group, 0, mujoco.mjNGROUP - 1)
        keep &= flat | (geomgroup[group] != 0)
    return np.flatnonzero(keep)


class StaticRayCaster:
    """Casts rays from a point against a fixed set of static box/plane geoms (see the module docstring)."""

    def __init__(self, model: mujoco.MjModel, geom_ids: np.ndarray):
        m = model
        data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, data)  # static geoms: the same poses at any qpos
        self.geom_ids = np.asarray(geom_ids, dtype=np.int32)  # [g] MuJoCo ids
        self._xpos = np.ascontiguousarray(data.geom_xpos[geom_ids])  # [g, 3]
        self._xmat = np.ascontiguousarray(data.geom_xmat[geom_ids])  # [g, 9]
        self._size = np.ascontiguousarray(m.geom_size[geom_ids])  # [g, 3]
        # World bounding box of each box (its 8 corners) and bounding-sphere radius; planes: radius -1.
        signs = np.array([[(1 if v & 1 else -1), (1 if v & 2 else -1), (1 if v & 4 else -1)] for v in range(8)])
        R = self._xmat.reshape(-1, 3, 3)
        corners = self._xpos[:, None, :] + np.einsum("gij,gkj->gki", R, signs[None] * self._size[:, None, :])
        box = m.geom_type[geom_ids] == _BOX
        self._lo = np.ascontiguousarray(np.where(box[:, None], corners.min(axis=1), -np.inf))  # [g, 3]
        self._hi = np.ascontiguousarray(np.where(box[:, None], corners.max(axis=1), np.inf))  # [g, 3]
        self._radius = np.where(box, np.linalg.norm(self._size, axis=1), -1.0)  # [g]

    @classmethod
    def for_model(cls, model: mujoco.MjModel, geomgroup: np.ndarray | None, bodyexclude: int) -> StaticRayCaster | None:
        """The caster for ``mj_multiRay(model, ..., geomgroup, flg_static=1, bodyexclude, ...)``, or
        None when a geom it would test moves (not welded to the world, or mocap) or is not a box or plane."""
        ids = _tested_geoms(model, geomgroup, bodyexclude)
        bodies = model.geom_bodyid[ids]
        static = (model.body_weldid[bodies] == 0) & (model.body_mocapid[bodies] < 0)
        if not np.all(static) or not np.all(np.isin(model.geom_type[ids], (_BOX, _PLANE))):
            return None
        return cls(model, ids)

    def cast(self, origin: np.ndarray, directions: np.ndarray, cutoff_m: float,
             geomid: np.ndarray, dist: np.ndarray) -> None:
        """``mj_multiRay``'s outputs in place: ``dist`` [n] (-1: no hit) and MuJoCo ``geomid`` [n] (-1)
        for rays from ``origin`` [3] along ``directions`` [n, 3]."""
        _cast(origin, directions, float(cutoff_m), self._xpos, self._xmat, self._size, self._lo, self._hi,
              self._radius, self.geom_ids, geomid, dist)
