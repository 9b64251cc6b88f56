"""The robot's footprint: an oriented box, checked along a candidate plan against the mapped
obstacles with python-fcl, and over the next control horizon against the latest lidar returns.

Plans: the box is swept along the polyline facing along each segment (one box per segment, exact)
and turning in place at each waypoint (convex hulls of the box at successive headings, grown by
the chord error so they cover the corners' arcs). The occupied cells of the occupancy grid near
the sweep, merged into rectangles, are the obstacles; fcl answers box / convex against box.
Motions: the box's signed distance to each return is evaluated at poses sampled along the motion
and lowered by the most any box point can move between two samples, so the clearance reported
never exceeds the true one.
"""

from __future__ import annotations

import functools
import math

import fcl
import numba
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from seeker.world.grid import OccupancyMap

_BOX_HEIGHT_M = 1.0  # fcl is 3-D: every solid here is a prism over the same height, so overlap is 2-D overlap


class FootprintConfig(BaseModel):
    """The robot's footprint (defaults: the MJCF bumper box of the Spot-like walker,
    ``models/spot.xml``, half sizes 0.53 x 0.22 m, which covers the legs) and the plan check."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    length_m: float = Field(1.06, gt=0, le=5.0, description="footprint length along the body x axis [m]")
    width_m: float = Field(0.44, gt=0, le=5.0, description="footprint width along the body y axis [m]")
    lidar_offset_m: tuple[float, float] = Field((0.05, 0.0), description="lidar position in the body frame, x, y [m] (the MJCF lidar site); returns are measured from there")
    plan_margin_m: float = Field(0.0, ge=0, le=1.0, description="clearance the swept footprint keeps from occupied cells when a plan is checked [m] (the cells themselves already extend up to one cell in front of the surface they saw)")
    plan_check_length_m: float = Field(8.0, gt=0, description="only the first this much of a plan is swept [m]: the rest is replanned before the robot gets there")
    plan_turn_step_rad: float = Field(0.5, gt=0.05, le=1.6, description="turns are swept in pieces of at most this angle [rad]")
    plan_collision_risk: float = Field(0.25, ge=0, le=1, description="failure probability a plan gets per segment or turn whose sweep overlaps an occupied cell (1: such plans are never preferred); a preference only: the follower keeps the body clear")


_TWO_PI = 2 * math.pi
_NO_PIECES = np.zeros((0, 8, 2))  # the turn pieces of a sweep without turns
_CORNER_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # [4, 2] counter-clockwise


def box_corners(poses: np.ndarray, half_length_m: float | np.ndarray, half_width_m: float | np.ndarray) -> np.ndarray:
    """Corners of the box at ``poses`` # [P, 3] (x, y, yaw) -> [P, 4, 2], counter-clockwise; the
    half sizes are scalars or one per pose # [P]."""
    p = np.atleast_2d(np.asarray(poses, dtype=float))
    hl, hw = np.asarray(half_length_m, dtype=float)[..., None], np.asarray(half_width_m, dtype=float)[..., None]
    lx = hl * _CORNER_SIGNS[:, 0]  # [4] or [P, 4] corner offsets in the box frame
    ly = hw * _CORNER_SIGNS[:, 1]
    c, s = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
    x = p[:, None, 0] + c * lx - s * ly
    y = p[:, None, 1] + s * lx + c * ly
    return np.stack([x, y], axis=-1)


@numba.njit(cache=True, nogil=True)
def occupied_rectangles(cells):  # pragma: no cover - compiled
    """Cover a boolean cell mask # [h, w] exactly with axis-aligned rectangles: runs along each row,
    merged with identical runs in the rows above. Returns [n, 4] (row0, row1, col0, col1),
    half-open cell indices, ordered by (col0, col1, row0)."""
    h, w = cells.shape
    runs = np.empty((h * ((w + 1) // 2), 3), np.int64)  # (row, col0, col1) of each run, row-major
    n = 0
    for r in range(h):
        c = 0
        while c < w:
            if cells[r, c]:
                start = c
                while c < w and cells[r, c]:
                    c += 1
                runs[n, 0], runs[n, 1], runs[n, 2] = r, start, c
                n += 1
            c += 1
    key = np.empty(n, np.int64)  # (col0, col1, row) as one number, all distinct
    for k in range(n):
        key[k] = (runs[k, 1] * (w + 1) + runs[k, 2]) * h + runs[k, 0]
    out = np.empty((n, 4), np.int64)
    m = 0
    for k in np.argsort(key):
        r, c0, c1 = runs[k, 0], runs[k, 1], runs[k, 2]
        if m > 0 and out[m - 1, 2] == c0 and out[m - 1, 3] == c1 and out[m - 1, 1] == r:
            out[m - 1, 1] = r + 1  # the same run one row further: the rectangle grows
        else:
            out[m, 0], out[m, 1], out[m, 2], out[m, 3] = r, r + 1, c0, c1
            m += 1
    return out[:m].copy()


@numba.njit(cache=True, nogil=True)
def box_clearance(x, y, c, s, points, half_length, half_width):  # pragma: no cover - compiled
    """The smallest signed distance [m] from the box at (x, y) with yaw cosine ``c`` and sine ``s``
    to the points # [M, 2] (+inf without any); ``Footprint.clearance`` per element, operation for
    operation (so the two agree to the bit), for compiled callers."""
    best = np.inf
    for j in range(len(points)):
        dx, dy = points[j, 0] - x, points[j, 1] - y
        ex = abs(c * dx + s * dy) - half_length
        ey = abs((-s) * dx + c * dy) - half_width
        d = math.hypot(ex if ex >= 0.0 else 0.0, ey if ey >= 0.0 else 0.0) + min(ex if ex >= ey else ey, 0.0)
        if d < best:
            best = d
    return best


@numba.njit(cache=True, nogil=True)
def _turn_yaws(yaw_from, step, n_piece):  # pragma: no cover - compiled
    """The headings # [sum(n + 1)] of the boxes along each turn # [T]: ``yaw_from + step * j`` for
    j = 0 .. n (``n_piece``) per turn, in turn order."""
    out = np.empty(n_piece.sum() + len(n_piece))
    p = 0
    for t in range(len(n_piece)):
        for j in range(n_piece[t] + 1):
            out[p] = yaw_from[t] + step[t] * j
            p += 1
    return out


@numba.njit(cache=True, nogil=True)
def _turn_corner_pairs(xy, n_piece, cos_yaw, sin_yaw, half_length, half_width):  # pragma: no cover - compiled
    """Per piece of each turn # [T] at ``xy`` # [T, 2] (``n_piece`` each, boxes of half sizes
    ``half_length``, ``half_width`` # [T] at the ``_turn_yaws`` headings, their cosines and sines
    # [P]): the corners of the box at its start, then at its end # [sum n, 8, 2] (``box_corners``'
    arithmetic) and the same about ``xy``."""
    n = n_piece.sum()
    pairs, about = np.empty((n, 8, 2)), np.empty((n, 8, 2))
    p, q = 0, 0  # the pose, the turn's first piece
    for t in range(len(n_piece)):
        cx, cy = xy[t, 0], xy[t, 1]
        for j in range(n_piece[t] + 1):
            c, s = cos_yaw[p], sin_yaw[p]
            for k in range(4):
                lx, ly = half_length[t] * _CORNER_SIGNS[k, 0], half_width[t] * _CORNER_SIGNS[k, 1]
                x, y = cx + c * lx - s * ly, cy + s * lx + c * ly
                if j < n_piece[t]:
                    pairs[q + j, k, 0], pairs[q + j, k, 1], about[q + j, k, 0], about[q + j, k, 1] = x, y, x - cx, y - cy
                if j > 0:
                    pairs[q + j - 1, 4 + k, 0], pairs[q + j - 1, 4 + k, 1] = x, y
                    about[q + j - 1, 4 + k, 0], about[q + j - 1, 4 + k, 1] = x - cx, y - cy
            p += 1
        q += n_piece[t]
    return pairs, about


@numba.njit(cache=True, nogil=True)
def _polyline(w):  # pragma: no cover - compiled
    """The polyline # [k, 2] without its segments of 1e-9 m or less: (waypoints [k', 2], their
    segments as they were # [k' - 1, 2], lengths [k' - 1], arc length at each waypoint [k']);
    numpy's diff, 2-long norm (sqrt of x * x + y * y) and cumsum arithmetic."""
    k = len(w)
    keep_w = np.empty((k, 2))
    seg = np.empty((max(k - 1, 0), 2))
    lens = np.empty(max(k - 1, 0))
    arc = np.empty(k)
    if k == 0:
        return keep_w, seg, lens, arc
    keep_w[0, 0], keep_w[0, 1], arc[0] = w[0, 0], w[0, 1], 0.0
    n = 0
    for i in range(k - 1):
        sx, sy = w[i + 1, 0] - w[i, 0], w[i + 1, 1] - w[i, 1]
        ln = math.sqrt(sx * sx + sy * sy)
        if ln > 1e-9:
            seg[n, 0], seg[n, 1], lens[n] = sx, sy, ln
            keep_w[n + 1, 0], keep_w[n + 1, 1] = w[i + 1, 0], w[i + 1, 1]
            arc[n + 1] = arc[n] + ln
            n += 1
    return keep_w[: n + 1], seg[:n], lens[:n], arc[: n + 1]


@numba.njit(cache=True, nogil=True)
def _sweep_boxes(w, seg, lens, arc, heading, skip_m, end_m, box_length_m, box_width_m):  # pragma: no cover - compiled
    """``Footprint.sweep``'s per-segment pass over ``_polyline``'s arrays and the segments'
    ``heading`` [k - 1]: (boxes [B, 5] cx, cy, yaw, length, width (``box_length_m`` added to the
    covered arc), the indices of the turning waypoints [T])."""
    m = len(seg)
    boxes = np.empty((m, 5))
    turns = np.empty(m, np.int64)
    nb, nt = 0, 0
    for i in range(m):
        if arc[i] > end_m:
            break  # this segment and the ones after start beyond the checked length: no box, no turn
        a, b = max(arc[i], skip_m), min(arc[i + 1], end_m)
        if b > a:
            t = 0.5 * (a + b) - arc[i]
            boxes[nb, 0], boxes[nb, 1] = w[i, 0] + seg[i, 0] / lens[i] * t, w[i, 1] + seg[i, 1] / lens[i] * t
            boxes[nb, 2], boxes[nb, 3], boxes[nb, 4] = heading[i], (b - a) + box_length_m, box_width_m
            nb += 1
        if i > 0 and skip_m <= arc[i]:
            # |remainder(d, 2 pi)| of a heading change d in [-2 pi, 2 pi]: |d| up to pi, else
            # 2 pi - |d| (exact there: Sterbenz), as math.remainder gives it
            d = abs(heading[i] - heading[i - 1])
            if min(d, _TWO_PI - d) > 1e-6:
                turns[nt] = i
                nt += 1
    return boxes[:nb], turns[:nt]


@numba.njit(cache=True, nogil=True)
def _sweep_bounds(boxes, ex, ey, pieces):  # pragma: no cover - compiled
    """Axis-aligned bounds (x0, y0, x1, y1) # [B + P, 4] of the sweep's boxes (centres
    ``boxes[:, :2]`` # [B, 5], half extents ``ex``, ``ey`` # [B]), then of its turn pieces' corners
    # [P, 8, 2] (their minima and maxima)."""
    nb = len(boxes)
    out = np.empty((nb + len(pieces), 4))
    for i in range(nb):
        out[i, 0], out[i, 1] = boxes[i, 0] - ex[i], boxes[i, 1] - ey[i]
        out[i, 2], out[i, 3] = boxes[i, 0] + ex[i], boxes[i, 1] + ey[i]
    for j in range(len(pieces)):
        x0 = x1 = pieces[j, 0, 0]
        y0 = y1 = pieces[j, 0, 1]
        for v in range(1, pieces.shape[1]):
            x0, x1 = min(x0, pieces[j, v, 0]), max(x1, pieces[j, v, 0])
            y0, y1 = min(y0, pieces[j, v, 1]), max(y1, pieces[j, v, 1])
        out[nb + j, 0], out[nb + j, 1], out[nb + j, 2], out[nb + j, 3] = x0, y0, x1, y1
    return out


@numba.njit(cache=True, nogil=True)
def _overlaps(aabbs, rects):  # pragma: no cover - compiled
    """Per bound p # [P, 4] the rectangles q # [Q, 4] (x0, y0, x1, y1 each) whose interiors overlap
    it (strict inequalities), ascending: CSR (ptr [P + 1], q [K])."""
    ptr = np.zeros(len(aabbs) + 1, np.int64)
    idx = np.empty(len(aabbs) * len(rects), np.int64)
    k = 0
    for p in range(len(aabbs)):
        for q in range(len(rects)):
            if (aabbs[p, 0] < rects[q, 2] and rects[q, 0] < aabbs[p, 2]
                    and aabbs[p, 1] < rects[q, 3] and rects[q, 1] < aabbs[p, 3]):
                idx[k] = q
                k += 1
        ptr[p + 1] = k
    return ptr, idx[:k]


def _per_turn(pieces: np.ndarray, n_piece: list[int]) -> list[np.ndarray]:
    """A batch of turn pieces # [sum n, 8, 2] split per turn (``n_piece``) # [n, 8, 2] each."""
    return np.split(pieces, np.cumsum(n_piece)[:-1]) if n_piece else []


def _transform(x: float, y: float, yaw: float = 0.0) -> fcl.Transform:
    return fcl.Transform(np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]), np.array([x, y, 0.0]))


@functools.cache
def _prism_faces(k: int) -> np.ndarray:
    """fcl face list of a prism over a k-gon (``_prism``'s vertex order): the bottom (reversed),
    the top, then one quad per side."""
    faces = [k, *range(k - 1, -1, -1), k, *range(k, 2 * k)]
    for i in range(k):
        j = (i + 1) % k
        faces += [4, i, j, k + j, k + i]
    return np.array(faces, dtype=np.int64)


def _prism(polygon: np.ndarray) -> fcl.Convex:
    """fcl convex prism over a convex counter-clockwise polygon # [k, 2]."""
    k = len(polygon)
    z = 0.5 * _BOX_HEIGHT_M
    verts = np.empty((2 * k, 3))  # the polygon at -z, then at +z
    verts[:k, :2], verts[k:, :2], verts[:k, 2], verts[k:, 2] = polygon, polygon, -z, z
    return fcl.Convex(verts, k + 2, _prism_faces(k))


class Footprint:
    """The robot's oriented box (``FootprintConfig``): ``clearance`` (and the compiled
    ``box_clearance``) for the follower's motion check, ``sweep`` / ``path_collisions`` for
    candidate plans."""

    def __init__(self, config: FootprintConfig | None = None):
        self.config = config or FootprintConfig()
        self.half_length_m = 0.5 * self.config.length_m
        self.half_width_m = 0.5 * self.config.width_m
        self.circumradius_m = math.hypot(self.half_length_m, self.half_width_m)  # corner distance from the centre
        self.lidar_offset_m = np.asarray(self.config.lidar_offset_m, dtype=float)  # [2]

    # ---- the follower: a short motion against lidar returns -----------------------------------
    def clearance(self, poses: np.ndarray, points_m: np.ndarray) -> np.ndarray:
        """Signed distance [m] from the box at each pose # [P, 3] to each point # [M, 2], both in
        one frame -> [P, M]; negative inside."""
        p = np.atleast_2d(np.asarray(poses, dtype=float))
        c, s = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
        dx = points_m[None, :, 0] - p[:, 0:1]
        dy = points_m[None, :, 1] - p[:, 1:2]
        ex = np.abs(c * dx + s * dy) - self.half_length_m  # [P, M] outside the box along its x
        ey = np.abs(-s * dx + c * dy) - self.half_width_m
        return np.hypot(np.maximum(ex, 0.0), np.maximum(ey, 0.0)) + np.minimum(np.maximum(ex, ey), 0.0)

    # ---- candidate plans: the sweep against the occupancy grid --------------------------------
    def sweep(self, waypoints_m: np.ndarray, skip_m: float = 0.0) -> tuple[list[tuple[float, float, float, float, float]], list[np.ndarray]]:
        """The box swept along the polyline # [k, 2], its centre from arc length ``skip_m`` to
        ``plan_check_length_m``: (one box per segment (cx, cy, yaw, length, width), one set of
        convex pieces # [n, 8, 2] per turning waypoint), all grown by ``plan_margin_m``."""
        boxes, pieces, n_piece = self._sweep(waypoints_m, skip_m)
        return [tuple(b) for b in boxes.tolist()], _per_turn(pieces, n_piece)

    def _sweep(self, waypoints_m: np.ndarray, skip_m: float) -> tuple[np.ndarray, np.ndarray, list[int]]:
        """``sweep`` as arrays: (boxes # [B, 5], the turns' pieces # [sum n, 8, 2], n per turn)."""
        m = self.config.plan_margin_m
        w, seg, lens, arc = _polyline(np.ascontiguousarray(np.asarray(waypoints_m, dtype=float).reshape(-1, 2)))
        heading = np.arctan2(seg[:, 1], seg[:, 0])  # [k-1]
        boxes, turns = _sweep_boxes(w, seg, lens, arc, heading, float(skip_m), float(self.config.plan_check_length_m),
                                    2 * (self.half_length_m + m), 2 * (self.half_width_m + m))
        return boxes, *self._turn_piece_batch(w[turns], heading[turns - 1], heading[turns])

    def _turn_piece_batch(self, xy: np.ndarray, yaw_from: np.ndarray, yaw_to: np.ndarray) -> tuple[np.ndarray, list[int]]:
        """Per turn in place at ``xy`` # [T, 2] from one heading to the other # [T] each (the
        shorter way), the convex pieces # [n, 8, 2] covering the turning box, in one batch:
        (pieces # [sum n, 8, 2], n per turn)."""
        cfg = self.config
        n_piece, step, grow = [], [], []
        for a, b in zip(yaw_from.tolist(), yaw_to.tolist(), strict=True):
            delta = math.remainder(b - a, 2 * math.pi)
            n = max(1, math.ceil(abs(delta) / cfg.plan_turn_step_rad))
            n_piece.append(n)
            step.append(delta / n)
            # a corner's arc leaves the chord between its end positions by at most R (1 - cos(step / 2))
            grow.append(cfg.plan_margin_m + (self.circumradius_m + cfg.plan_margin_m) * (1 - math.cos(0.5 * step[-1])))
        if not n_piece:
            return _NO_PIECES, n_piece
        n_piece_a, grow_a = np.asarray(n_piece), np.asarray(grow)  # [T]
        yaw = _turn_yaws(np.ascontiguousarray(yaw_from, dtype=float), np.asarray(step), n_piece_a)  # [P] each box's heading
        pairs, d = _turn_corner_pairs(np.ascontiguousarray(xy, dtype=float), n_piece_a, np.cos(yaw), np.sin(yaw),
                                      self.half_length_m + grow_a, self.half_width_m + grow_a)  # [sum n, 8, 2] each
        # both boxes' corners lie on one circle around xy, so all eight are hull vertices: sorted by
        # angle they are the hull, counter-clockwise
        order = np.argsort(np.arctan2(d[..., 1], d[..., 0]), axis=1)  # [sum n, 8]
        return pairs[np.arange(len(pairs))[:, None], order], n_piece

    def path_collisions(self, grid: OccupancyMap, waypoints_m: np.ndarray, skip_m: float | None = None) -> int:
        """Number of segments and turns of the sweep (``sweep``) along the polyline # [k, 2] that
        overlap an occupied cell of ``grid`` (fcl). ``skip_m`` defaults to the half length: the
        robot turns or slides clear of where it stands under the follower's own check."""
        b, t, n_piece = self._sweep(waypoints_m, self.half_length_m if skip_m is None else skip_m)  # [B, 5], [T, 8, 2] all turn pieces
        if not len(b) and not n_piece:
            return 0
        boxes = b.tolist()  # cx, cy, yaw, length, width
        ex = 0.5 * (np.abs(np.cos(b[:, 2])) * b[:, 3] + np.abs(np.sin(b[:, 2])) * b[:, 4])  # [B] half extents
        ey = 0.5 * (np.abs(np.sin(b[:, 2])) * b[:, 3] + np.abs(np.cos(b[:, 2])) * b[:, 4])
        # which segment or turn each piece belongs to
        event = [*range(len(boxes)), *(len(boxes) + i for i, n in enumerate(n_piece) for _ in range(n))]
        aabbs = _sweep_bounds(b, ex, ey, t)  # [P, 4] x0, y0, x1, y1
        rects = self._rectangles(grid, aabbs)  # [Q, 4] world x0, y0, x1, y1
        if len(rects) == 0:
            return 0
        ptr, near = _overlaps(aabbs, rects)  # per piece, the rectangles its bounds overlap
        ptr, near = ptr.tolist(), near.tolist()
        request = fcl.CollisionRequest()
        hit = [False] * (len(boxes) + len(n_piece))
        cells: dict[int, fcl.CollisionObject] = {}  # rectangle -> its solid, built when first tested
        for p in range(len(aabbs)):
            if ptr[p] == ptr[p + 1] or hit[event[p]]:
                continue
            if p < len(boxes):
                cx, cy, yaw, length, width = boxes[p]
                piece = fcl.CollisionObject(fcl.Box(length, width, _BOX_HEIGHT_M), _transform(cx, cy, yaw))
            else:
                piece = fcl.CollisionObject(_prism(t[p - len(boxes)]), _transform(0.0, 0.0))
            for q in near[ptr[p] : ptr[p + 1]]:
                cell = cells.get(q)
                if cell is None:
                    x0, y0, x1, y1 = rects[q]
                    cell = cells[q] = fcl.CollisionObject(fcl.Box(x1 - x0, y1 - y0, _BOX_HEIGHT_M), _transform(0.5 * (x0 + x1), 0.5 * (y0 + y1)))
                if fcl.collide(piece, cell, request, fcl.CollisionResult()):
                    hit[event[p]] = True
                    break
        return sum(hit)

    @staticmethod
    def _rectangles(grid: OccupancyMap, aabbs: np.ndarray) -> np.ndarray:
        """Occupied cells inside the union box of ``aabbs`` # [P, 4] as world rectangles # [Q, 4]."""
        lo = np.floor((aabbs[:, :2].min(axis=0) - grid.origin_m) / grid.resolution_m).astype(int)
        hi = np.floor((aabbs[:, 2:].max(axis=0) - grid.origin_m) / grid.resolution_m).astype(int) + 1
        ny, nx = grid.shape
        ix0, iy0 = max(lo[0], 0), max(lo[1], 0)
        ix1, iy1 = min(hi[0], nx), min(hi[1], ny)
        if ix1 <= ix0 or iy1 <= iy0:
            return np.zeros((0, 4))
        r = occupied_rectangles(grid.occupied[iy0:iy1, ix0:ix1])  # [Q, 4] row0, row1, col0, col1
        res = grid.resolution_m
        return np.column_stack([grid.origin_m[0] + (ix0 + r[:, 2]) * res, grid.origin_m[1] + (iy0 + r[:, 0]) * res,
                                grid.origin_m[0] + (ix0 + r[:, 3]) * res, grid.origin_m[1] + (iy0 + r[:, 1]) * res])
