"""The footprint (seeker.world.footprint) against independent references: shapely polygons for the
box's clearance and for a dense sweep of a plan (poses every centimetre and half degree), cell
masks for the rectangle cover; python-fcl does the production check."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely import box as shapely_box
from shapely.geometry import Point, Polygon
from shapely.ops import unary_union

from seeker.world.footprint import Footprint, FootprintConfig, box_corners, occupied_rectangles
from seeker.world.grid import GridConfig, OccupancyMap

FP = Footprint()  # 1.06 x 0.44 m, the MJCF bumper box
HL, HW = FP.half_length_m, FP.half_width_m


def _grid(occupied_xy: list[tuple[float, float, float, float]]) -> OccupancyMap:
    """A 0.2 m grid around the origin with the cells inside each world box (x0, y0, x1, y1) occupied."""
    g = OccupancyMap(GridConfig(half_extent_m=12.0), np.zeros(2))
    for x0, y0, x1, y1 in occupied_xy:
        xs = np.arange(x0, x1, 0.05)
        ys = np.arange(y0, y1, 0.05)
        xx, yy = np.meshgrid(xs, ys)
        iy, ix = g.index(np.column_stack([xx.ravel(), yy.ravel()]))
        g.occupied[iy, ix] = True
    return g


def _cell_polygons(g: OccupancyMap) -> list[Polygon]:
    iy, ix = np.nonzero(g.occupied)
    lo = g.origin_m + np.column_stack([ix, iy]) * g.resolution_m
    return [shapely_box(x, y, x + g.resolution_m, y + g.resolution_m) for x, y in lo]


def _dense_sweep(waypoints: np.ndarray, grow_m: float = 0.0) -> Polygon:
    """The box swept along the polyline as the footprint describes it (facing along each segment,
    turning in place at each waypoint), as a union of boxes every 1 cm and every 0.5 degree."""
    polys = []
    headings = [math.atan2(*(b - a)[::-1]) for a, b in zip(waypoints[:-1], waypoints[1:], strict=True)]
    for i, (a, b) in enumerate(zip(waypoints[:-1], waypoints[1:], strict=True)):
        n = max(2, int(np.linalg.norm(b - a) / 0.01) + 1)
        centres = a + (b - a) * np.linspace(0, 1, n)[:, None]
        poses = np.column_stack([centres, np.full(n, headings[i])])
        polys += [Polygon(c) for c in box_corners(poses, HL + grow_m, HW + grow_m)]
        if i > 0:
            delta = math.remainder(headings[i] - headings[i - 1], 2 * math.pi)
            yaws = headings[i - 1] + delta * np.linspace(0, 1, max(2, int(abs(math.degrees(delta)) / 0.5) + 1))
            poses = np.column_stack([np.repeat(a[None], len(yaws), 0), yaws])
            polys += [Polygon(c) for c in box_corners(poses, HL + grow_m, HW + grow_m)]
    return unary_union(polys)


def test_rectangles_cover_the_cells_exactly_once():
    rng = np.random.default_rng(0)
    for density in (0.05, 0.3, 0.8):
        cells = rng.random((37, 23)) < density
        count = np.zeros(cells.shape, dtype=int)
        for r0, r1, c0, c1 in occupied_rectangles(cells):
            count[r0:r1, c0:c1] += 1
        np.testing.assert_array_equal(count, cells.astype(int))
    # a wall along a row and one along a column are one rectangle each
    wall = np.zeros((10, 10), dtype=bool)
    wall[2, 1:9] = True
    wall[3:9, 5] = True
    assert len(occupied_rectangles(wall)) == 2


def test_clearance_matches_shapely_distances():
    rng = np.random.default_rng(1)
    poses = rng.uniform([-2, -2, -math.pi], [2, 2, math.pi], (40, 3))
    pts = rng.uniform(-3, 3, (60, 2))
    c = FP.clearance(poses, pts)  # [40, 60]
    for i, pose in enumerate(poses):
        poly = Polygon(box_corners(pose[None], HL, HW)[0])
        for j, p in enumerate(pts):
            d = poly.exterior.distance(Point(p))
            ref = -d if poly.contains(Point(p)) else d
            assert c[i, j] == pytest.approx(ref, abs=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_path_sweep_agrees_with_a_dense_sweep_on_random_maps(seed):
    """fcl's verdict on random polylines among random cells: a collision wherever the dense sweep
    overlaps a cell, none wherever the dense sweep grown by the pieces' 2 cm chord allowance clears
    every cell."""
    rng = np.random.default_rng(seed)
    fp = Footprint(FootprintConfig(plan_check_length_m=100.0))
    decided = 0
    for _ in range(12):
        blocks = [(x, y, x + rng.uniform(0.2, 1.0), y + rng.uniform(0.2, 1.0)) for x, y in rng.uniform(-5, 5, (6, 2))]
        g = _grid(blocks)
        cells = unary_union(_cell_polygons(g))
        wps = np.cumsum(np.vstack([rng.uniform(-3, 3, (1, 2)), rng.uniform(-2.5, 2.5, (3, 2))]), axis=0)
        hits = fp.path_collisions(g, wps, skip_m=0.0)
        exact = _dense_sweep(wps).intersects(cells)
        grown = _dense_sweep(wps, grow_m=0.02).intersects(cells)
        if exact:
            assert hits > 0
        if not grown:
            assert hits == 0
        decided += exact or not grown
    assert decided >= 10  # most cases are decisive


def test_turning_sweep_covers_the_corner_arc():
    """A 1.06 m box turning 90 degrees in place swings its corners 0.574 m out: every point of the
    corner arcs lies inside the turn pieces, a cell on the arc (clear of both end poses) is hit,
    one just beyond the arc is not."""
    fp = Footprint(FootprintConfig(plan_check_length_m=100.0))
    r = FP.circumradius_m
    assert r == pytest.approx(0.574, abs=1e-3)
    wps = np.array([[-3.0, 0.0], [0.0, 0.0], [0.0, 3.0]])  # heading 0, then +90 degrees at the origin
    _, turns = fp.sweep(wps, skip_m=0.0)
    assert len(turns) == 1 and len(turns[0]) == 4  # one turn, 90 degrees in 0.5 rad pieces
    pieces = unary_union([Polygon(t) for t in turns[0]])
    corner = math.atan2(HW, HL)
    for a in np.linspace(0, math.pi / 2, 91):  # the front-left corner's arc, and the others'
        for c in (corner, math.pi - corner, math.pi + corner, -corner):
            p = Point(r * math.cos(c + a), r * math.sin(c + a))
            assert pieces.buffer(1e-9).contains(p)
    # the grid cell [0.4, 0.6]^2 lies between the start box (|y| <= 0.22) and the end box (|x| <=
    # 0.22); its nearest point (0.4, 0.4) is 0.566 m out, inside the front-left corner's arc
    g = _grid([(0.45, 0.45, 0.55, 0.55)])
    cells = unary_union(_cell_polygons(g))
    start = Polygon(box_corners(np.array([[0, 0, 0]]), HL, HW)[0])
    end = Polygon(box_corners(np.array([[0, 0, math.pi / 2]]), HL, HW)[0])
    assert not cells.intersects(start) and not cells.intersects(end)
    assert _dense_sweep(wps).intersects(cells)
    assert fp.path_collisions(g, wps, skip_m=2.0) == 1  # the turn (two corners cross it), counted once
    assert fp.path_collisions(g, np.array([[-3.0, 0.0], [3.0, 0.0]]), skip_m=2.0) == 0  # no turn, no hit
    # the next cell out, [0.6, 0.8]^2, is 0.85 m from the centre: beyond every corner
    assert fp.path_collisions(_grid([(0.65, 0.65, 0.75, 0.75)]), wps, skip_m=2.0) == 0


def test_a_door_narrower_than_the_diagonal_passes_only_aligned():
    """A wall at x = 0 with a 0.8 m door (between the box's 0.44 m width and its 1.15 m diagonal):
    a plan straight through is clear; one that crosses it at 45 degrees, or turns in the doorway,
    is not."""
    door = 0.8
    wall = [(-0.1, -6.0, 0.1, -door / 2), (-0.1, door / 2, 0.1, 6.0)]
    g = _grid(wall)
    fp = Footprint(FootprintConfig(plan_check_length_m=100.0))
    assert FP.config.width_m < door < 2 * FP.circumradius_m
    straight = np.array([[-3.0, 0.0], [3.0, 0.0]])
    assert fp.path_collisions(g, straight) == 0
    diagonal = np.array([[-3.0, -3.0], [3.0, 3.0]])
    assert fp.path_collisions(g, diagonal) > 0
    turn_in_door = np.array([[-3.0, 0.0], [0.0, 0.0], [0.0, 3.0]])
    assert fp.path_collisions(g, turn_in_door) > 0
    # the shapely references agree
    cells = unary_union(_cell_polygons(g))
    assert not _dense_sweep(straight).intersects(cells)
    assert _dense_sweep(diagonal).intersects(cells) and _dense_sweep(turn_in_door).intersects(cells)


def test_the_sweep_starts_clear_of_the_robot_and_stops_at_the_check_length():
    """The first half length is not swept (the robot may stand close to a wall behind it), nor what
    lies beyond ``plan_check_length_m``."""
    behind = _grid([(-1.0, -1.0, -0.45, 1.0)])  # a wall 0.45 m behind the centre: inside the box's rear
    ahead = np.array([[0.0, 0.0], [4.0, 0.0]])
    assert Footprint().path_collisions(behind, ahead) == 0
    assert Footprint().path_collisions(behind, ahead, skip_m=0.0) > 0
    far = _grid([(6.0, -0.1, 6.2, 0.1)])
    long_path = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert Footprint(FootprintConfig(plan_check_length_m=4.0)).path_collisions(far, long_path) == 0
    assert Footprint(FootprintConfig(plan_check_length_m=8.0)).path_collisions(far, long_path) > 0


def test_box_clearance_kernel_equals_the_dense_clearance():
    """The compiled per-pose minimum over the returns is the dense [P, M] clearance's row minimum,
    to the bit (points inside, on the edges and outside the box)."""
    from seeker.world.footprint import box_clearance

    fp = Footprint()
    rng = np.random.default_rng(2)
    poses = np.column_stack([rng.normal(0, 0.5, (300, 2)), rng.uniform(-4, 4, 300)])
    for pts in (rng.normal(0.0, 0.8, (8, 2)), np.array([[HL, 0.0], [0.0, HW], [-HL, -HW]]), rng.normal(0, 1.0, (400, 2))):
        got = np.array([box_clearance(x, y, np.cos(t), np.sin(t), pts, HL, HW) for x, y, t in poses])
        ref = fp.clearance(poses, pts).min(axis=1)
        np.testing.assert_array_equal(got, ref)
        if len(pts) == 8:
            assert (ref < 0).any() and (ref > 0).any()


def test_turns_swept_in_one_batch_equal_each_turn_alone():
    """A zigzag's turns, swept together, give each turn the pieces of a three-point path that
    turns there alone, to the bit (the batch mixes no turns)."""
    fp = Footprint(FootprintConfig(plan_check_length_m=100.0))
    wps = np.array([[0.0, 0.0], [2.0, 0.0], [2.5, 1.7], [0.3, 2.9], [1.1, 5.0], [4.0, 4.2]])  # four turns, of several sizes
    _, turns = fp.sweep(wps, skip_m=0.0)
    assert len(turns) == 4
    for i, pieces in enumerate(turns, start=1):
        _, alone = fp.sweep(wps[i - 1 : i + 2], skip_m=0.0)
        assert len(alone) == 1
        np.testing.assert_array_equal(pieces, alone[0])
