"""Seeded random garages: pillar grids, car rows between them, closed bays (rooms with doors) in
corners and partition walls between pillars, always valid and with connected free space.

``random_garage(seed)`` returns the layout and a free start pose; ``random_layout(seed)`` only the
layout. ``free_space_connected(layout, radius_m)`` is the flood-fill check both rely on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from sim.geometry import occupancy_grid
from sim.layout import Car, Footprint, Layout, Opening, OuterWalls, PillarGrid, Wall

_CAR_SIZE_M = (4.5, 1.8, 1.5)
_PILLAR_M = 0.6
_WALL_T_M = 0.2
_OUTER_T_M = 0.3
_EDGE_CLEAR_M = 1.6  # free corridor kept along the outer walls
_START_CLEAR_M = 2.0  # half side of the square kept empty around the start pose


@dataclass(frozen=True)
class GeneratedGarage:
    layout: Layout
    start_pose: tuple[float, float, float]  # (x [m], y [m], yaw [rad]), free for the robot


def _rng(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise TypeError(f"seed must be an int or a numpy.random.Generator, got {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    return np.random.default_rng(int(seed))


def _overlaps(box_a, box_b, margin: float = 0.0) -> bool:
    """Axis-aligned rectangles (x0, y0, x1, y1) overlap, grown by ``margin``."""
    return not (
        box_a[2] + margin <= box_b[0] or box_b[2] + margin <= box_a[0]
        or box_a[3] + margin <= box_b[1] or box_b[3] + margin <= box_a[1]
    )


def free_space_mask(layout: Layout, radius_m: float, resolution_m: float = 0.2) -> tuple[np.ndarray, object]:
    """Cells where a disc of ``radius_m`` fits # [ny, nx] bool, and the occupancy grid it came from."""
    grid = occupancy_grid(layout, resolution_m=resolution_m)
    occ = grid.occupied.copy()
    # Outside the outer walls counts as occupied already; also block the footprint border cells.
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    dist = ndimage.distance_transform_edt(~occ) * resolution_m  # [ny, nx] distance to nearest occupied cell centre
    # A cell centre is free for the disc when the nearest occupied cell is more than radius (plus
    # half a cell, the occupied cell's extent) away.
    return dist > radius_m + 0.5 * resolution_m, grid


def free_space_connected(layout: Layout, radius_m: float = 0.35, resolution_m: float = 0.2) -> bool:
    """True when every cell free for a disc of ``radius_m`` is 4-connected to every other one."""
    free, _ = free_space_mask(layout, radius_m, resolution_m)
    _, n = ndimage.label(free)
    return n == 1


def _candidate(rng: np.random.Generator, fx: float, fy: float, start_xy, n_bays: int, n_partitions: int,
               car_density: float) -> Layout:
    t = _OUTER_T_M
    ix0, iy0, ix1, iy1 = t, t, fx - t, fy - t  # interior
    reserved: list[tuple[float, float, float, float]] = []  # boxes kept clear of pillars and cars
    sx, sy = start_xy
    reserved.append((sx - _START_CLEAR_M, sy - _START_CLEAR_M, sx + _START_CLEAR_M, sy + _START_CLEAR_M))

    walls: list[Wall] = []
    # Closed bays: rooms in corners, two interior walls each (the outer walls close the rest),
    # one door in each interior wall so the room is never a dead end behind one door only.
    corners = [(0, 0), (1, 0), (0, 1), (1, 1)]
    order = rng.permutation(4)
    for k in range(n_bays):
        cx_side, cy_side = corners[order[k]]
        w, d = float(rng.uniform(4.0, 7.0)), float(rng.uniform(4.0, 6.0))
        x_in = ix0 + w if cx_side == 0 else ix1 - w  # x of the room's interior (vertical) wall
        y_in = iy0 + d if cy_side == 0 else iy1 - d  # y of the room's horizontal wall
        room = (min(x_in, ix0 if cx_side == 0 else ix1), min(y_in, iy0 if cy_side == 0 else iy1),
                max(x_in, ix0 if cx_side == 0 else ix1), max(y_in, iy0 if cy_side == 0 else iy1))
        if any(_overlaps(room, r, 1.5) for r in reserved):
            continue
        reserved.append(room)
        # Horizontal wall from the outer wall to just past the corner, vertical one likewise.
        x_out = ix0 if cx_side == 0 else ix1
        y_out = iy0 if cy_side == 0 else iy1
        x_end = x_in + (_WALL_T_M / 2 if cx_side == 0 else -_WALL_T_M / 2)
        y_end = y_in + (_WALL_T_M / 2 if cy_side == 0 else -_WALL_T_M / 2)
        h_len, v_len = abs(x_end - x_out), abs(y_end - y_out)
        door = 1.4
        h_door = float(rng.uniform(1.0 + door / 2, h_len - 1.0 - door / 2))
        v_door = float(rng.uniform(1.0 + door / 2, v_len - 1.0 - door / 2))
        walls.append(Wall(start_m=(x_out, y_in), end_m=(x_end, y_in), thickness_m=_WALL_T_M,
                          material=str(rng.choice(["concrete", "brick", "drywall"])),
                          openings=[Opening(center_m=h_door, width_m=door)]))
        walls.append(Wall(start_m=(x_in, y_out), end_m=(x_in, y_end), thickness_m=_WALL_T_M,
                          material=str(rng.choice(["concrete", "brick", "drywall"])),
                          openings=[Opening(center_m=v_door, width_m=door)]))

    # Pillar grid: keep a corridor along the outer walls.
    spx, spy = float(rng.uniform(7.0, 9.0)), float(rng.uniform(7.0, 9.0))
    lo_x, hi_x = ix0 + _EDGE_CLEAR_M + _PILLAR_M / 2, ix1 - _EDGE_CLEAR_M - _PILLAR_M / 2
    lo_y, hi_y = iy0 + _EDGE_CLEAR_M + _PILLAR_M / 2, iy1 - _EDGE_CLEAR_M - _PILLAR_M / 2
    nx = max(int(math.floor((hi_x - lo_x) / spx)) + 1, 1)
    ny = max(int(math.floor((hi_y - lo_y) / spy)) + 1, 1)
    ox = lo_x + ((hi_x - lo_x) - (nx - 1) * spx) * float(rng.uniform(0.0, 1.0))
    oy = lo_y + ((hi_y - lo_y) - (ny - 1) * spy) * float(rng.uniform(0.0, 1.0))
    pillar_xy = {(i, j): (ox + i * spx, oy + j * spy) for i in range(nx) for j in range(ny)}
    half = _PILLAR_M / 2
    skip = [
        (i, j) for (i, j), (px, py) in pillar_xy.items()
        if any(_overlaps((px - half, py - half, px + half, py + half), r, 0.8) for r in reserved)
    ]
    kept = {k: v for k, v in pillar_xy.items() if k not in skip}
    pillar_boxes = [(px - half, py - half, px + half, py + half) for px, py in kept.values()]

    # Partition walls between neighbouring pillars of a row, at most one per pillar row.
    rows = sorted({j for (_, j) in kept})
    for j in list(rng.permutation(rows))[:n_partitions] if rows else []:
        pairs = [(i, j) for i in range(nx - 1) if (i, j) in kept and (i + 1, j) in kept]
        if not pairs:
            continue
        i, j = pairs[int(rng.integers(len(pairs)))]
        (x0, y), (x1, _) = kept[(i, j)], kept[(i + 1, j)]
        a, b = x0 + half + 0.05, x1 - half - 0.05
        if any(_overlaps((a, y - 0.1, b, y + 0.1), r, 0.8) for r in reserved):
            continue
        walls.append(Wall(start_m=(a, y), end_m=(b, y), thickness_m=_WALL_T_M,
                          material=str(rng.choice(["concrete", "brick", "glass"]))))
        reserved.append((a, y - 0.1, b, y + 0.1))

    # Car rows: at most one row per band between pillar lines (so rows never overlap), its cars'
    # near ends 0.2 m from one of the band's pillar lines, the rest of the band is the aisle.
    cars: list[Car] = []
    L, W, H = _CAR_SIZE_M
    spacing = float(rng.uniform(2.5, 3.0))
    lines = [oy + j * spy for j in range(ny)]
    offset = half + 0.2 + L / 2  # pillar line to car centre
    for b in range(ny + 1):
        options = []
        if b > 0:
            options.append(lines[b - 1] + offset)  # north of the band's lower line
        if b < ny:
            options.append(lines[b] - offset)  # south of the band's upper line
        options = [c for c in options
                   if c - L / 2 >= iy0 + _EDGE_CLEAR_M and c + L / 2 <= iy1 - _EDGE_CLEAR_M]
        if not options:
            continue
        cy = options[int(rng.integers(len(options)))]
        x = ix0 + _EDGE_CLEAR_M + W / 2 + float(rng.uniform(0.0, spacing))
        while x + W / 2 <= ix1 - _EDGE_CLEAR_M:
            car_box = (x - W / 2, cy - L / 2, x + W / 2, cy + L / 2)
            if (rng.random() < car_density
                    and not any(_overlaps(car_box, p, 0.2) for p in pillar_boxes)
                    and not any(_overlaps(car_box, r, 0.6) for r in reserved)):
                cars.append(Car(center_m=(round(x, 3), round(cy, 3)), yaw_deg=90.0, size_m=_CAR_SIZE_M,
                                material=str(rng.choice(["metal", "metal", "glass"]))))
            x += spacing

    return Layout(
        name="random",
        footprint=Footprint(size_x_m=fx, size_y_m=fy, ceiling_height_m=float(rng.uniform(2.4, 3.0))),
        outer_walls=OuterWalls(thickness_m=t),
        pillars=[PillarGrid(origin_m=(ox, oy), spacing_m=(spx, spy), count=(nx, ny), size_m=_PILLAR_M, skip=skip)],
        walls=walls,
        cars=cars,
    )


def random_garage(
    seed: int | np.random.Generator,
    size_m: tuple[float, float] = (40.0, 30.0),
    n_bays: int | None = None,
    n_partitions: int | None = None,
    car_density: float = 0.75,
    robot_radius_m: float = 0.35,
    start_clearance_m: float = 0.6,
    max_attempts: int = 20,
) -> GeneratedGarage:
    """A random valid garage with connected free space for a disc of ``robot_radius_m``, and a free
    start pose near the west wall facing east. Same seed, same garage.

    The start pose is free for a disc of ``start_clearance_m`` (``RobotConfig.clearance_radius_m``).
    ``n_bays`` (0-2 closed rooms) and ``n_partitions`` (walls between pillars) are drawn when None.
    Raises ``ValueError`` for a footprint under 16 x 12 m or out-of-range counts.
    """
    rng = _rng(seed)
    fx, fy = (float(v) for v in size_m)
    if not (math.isfinite(fx) and math.isfinite(fy)) or fx < 16.0 or fy < 12.0:
        raise ValueError(f"size_m must be at least (16, 12) m, got {size_m!r}")
    if n_bays is not None and not 0 <= n_bays <= 2:
        raise ValueError(f"n_bays must be 0, 1 or 2, got {n_bays!r}")
    if n_partitions is not None and n_partitions < 0:
        raise ValueError(f"n_partitions must be non-negative, got {n_partitions!r}")
    if not 0.0 <= car_density <= 1.0:
        raise ValueError(f"car_density must be in [0, 1], got {car_density!r}")
    if not robot_radius_m > 0:
        raise ValueError(f"robot_radius_m must be positive, got {robot_radius_m!r}")
    for attempt in range(max_attempts):
        bays = int(rng.integers(0, 3)) if n_bays is None else n_bays
        parts = int(rng.integers(0, 3)) if n_partitions is None else n_partitions
        # The start sits in the west edge corridor, mid-height, facing east.
        start = (_OUTER_T_M + 1.0, float(rng.uniform(0.35, 0.65)) * fy, 0.0)
        # Late attempts drop the features most likely to close passages.
        if attempt >= max_attempts // 2:
            bays, parts = 0, 0
        layout = _candidate(rng, fx, fy, start[:2], bays, parts, car_density)
        if layout.is_free(start[0], start[1], max(robot_radius_m, start_clearance_m)) and free_space_connected(layout, robot_radius_m):
            return GeneratedGarage(layout, start)
    raise RuntimeError(f"no connected garage after {max_attempts} attempts for size {size_m}")  # pragma: no cover


def random_layout(seed: int | np.random.Generator, size_m: tuple[float, float] = (40.0, 30.0), **kwargs) -> Layout:
    """The layout of ``random_garage(seed, size_m, **kwargs)``."""
    return random_garage(seed, size_m, **kwargs).layout


def find_free_pose(
    layout: Layout, rng: np.random.Generator, radius_m: float = 0.6, max_tries: int = 10_000
) -> tuple[float, float, float]:
    """A uniformly drawn pose (x, y, yaw) where a disc of ``radius_m`` is free; raises ``RuntimeError``
    when none is found in ``max_tries`` draws."""
    x0, y0, x1, y1 = layout.bounds_m
    for _ in range(max_tries):
        x, y = float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))
        if layout.is_free(x, y, radius_m):
            return (x, y, float(rng.uniform(-math.pi, math.pi)))
    raise RuntimeError(f"no free pose of radius {radius_m} m found in {max_tries} draws")
