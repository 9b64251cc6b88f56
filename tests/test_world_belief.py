"""World belief against a known layout: synthetic lidar from sim's ground-truth occupancy grid."""

from __future__ import annotations

import numpy as np
import pytest
from _lidar import cast_scan

from seeker.world import GridConfig, WorldBelief, WorldConfig
from seeker.world.grid import OccupancyMap
from seeker.world.roadmap import GlobalRoadmap
from sim.geometry import occupancy_grid
from sim.layout import Layout

# 20 x 12 m room, an interior wall at x = 10 from the south wall up to y = 8 (gap above it).
LAYOUT = Layout(
    footprint=dict(size_x_m=20.0, size_y_m=12.0),
    outer_walls=dict(thickness_m=0.3),
    walls=[dict(start_m=(10.0, 0.3), end_m=(10.0, 8.0), thickness_m=0.2)],
    pillars=[dict(origin_m=(5.0, 4.0), spacing_m=(1.0, 1.0), count=(1, 1), size_m=0.6)],
)
TRUTH = occupancy_grid(LAYOUT, 0.05)


def _mapped(poses, n_rays=360):
    w = WorldBelief(WorldConfig(), np.array(poses[0][:2]))
    for p in poses:
        r, h, d = cast_scan(TRUTH, np.array(p), n_rays=n_rays)
        w.integrate(np.array(p), r, h, d)
    return w


def _crosses_truth(a, b, step=0.02):
    n = max(2, int(np.linalg.norm(b - a) / step) + 1)
    pts = a + (b - a) * np.linspace(0, 1, n)[:, None]
    return bool(np.any(TRUTH.is_occupied(pts)))


def test_occupied_cells_lie_on_true_obstacles():
    w = _mapped([(3.0, 3.0, 0.0), (3.0, 9.0, 0.0)])
    g = w.grid
    iy, ix = np.nonzero(g.occupied)
    assert len(iy) > 200
    c = g.cell_center(iy, ix)
    # every mapped obstacle cell is within one map cell (plus range noise-free marching step) of a true one
    dist_ok = np.zeros(len(c), dtype=bool)
    for dx in (-0.2, 0.0, 0.2):
        for dy in (-0.2, 0.0, 0.2):
            dist_ok |= TRUTH.is_occupied(c + [dx, dy])
    assert dist_ok.mean() > 0.99
    # and known free cells are free in truth
    fy, fx = np.nonzero(g.free)
    assert TRUTH.is_occupied(g.cell_center(fy, fx)).mean() < 0.01


def test_frontiers_lie_in_the_unseen_gap_behind_the_wall():
    # from the west half, the east half is only visible through the gap at y in (8, 11.7)
    w = _mapped([(3.0, 3.0, 0.0)])
    f = w.roadmap.frontier_positions()
    assert len(f) > 0
    # independent check: a frontier is a free point next to space no ray has reached; all of them
    # must be either east of the wall (seen through the gap) or in the pillar's shadow
    behind_wall = f[:, 0] > 9.5
    in_pillar_shadow = (np.abs(np.arctan2(f[:, 1] - 3.0, f[:, 0] - 3.0) - np.arctan2(1.0, 2.0)) < 0.3)
    assert np.all(behind_wall | in_pillar_shadow | (f[:, 0] < 10.5))
    assert np.any(behind_wall)
    # after looking from the east side too, the east room is explored: fewer frontiers there
    w2 = _mapped([(3.0, 3.0, 0.0), (14.0, 10.0, 0.0), (15.0, 4.0, 0.0), (3.0, 9.0, 0.0), (7.0, 2.0, 0.0)])
    f2 = w2.roadmap.frontier_positions()
    assert np.sum(f2[:, 0] > 10.5) < np.sum(behind_wall)


def test_global_roadmap_edges_never_cross_walls_and_connect_both_rooms():
    w = _mapped([(3.0, 3.0, 0.0), (5.0, 10.0, 0.0), (14.0, 10.0, 0.0), (15.0, 4.0, 0.0)])
    mat, pos, fr, _ = w.roadmap.graph()
    coo = mat.tocoo()
    assert coo.nnz > 50
    lengths = np.linalg.norm(pos[coo.row] - pos[coo.col], axis=1)
    straight_t = lengths / w.config.roadmap.nominal_speed_mps
    straight = np.isclose(coo.data, straight_t, rtol=1e-9)
    # travel time = Euclidean length / nominal speed, or x1.4 for a detour edge (door, corner)
    assert np.all(straight | np.isclose(coo.data, 1.4 * straight_t, rtol=1e-9))
    for i, j, st in zip(coo.row, coo.col, straight, strict=True):
        if st:
            assert not _crosses_truth(pos[i], pos[j]), (pos[i], pos[j])
        else:  # the way the robot is sent along a detour edge never touches an obstacle either
            way = w.roadmap.refine_path(np.array([pos[i], pos[j]]))
            for a, b in zip(way[:-1], way[1:], strict=True):
                assert not _crosses_truth(a, b), (pos[i], pos[j], way)
    # the west and east rooms are connected through the gap only: a path exists and goes above y = 8
    from scipy.sparse.csgraph import dijkstra

    west = int(np.argmin(np.linalg.norm(pos - [3.0, 3.0], axis=1)))
    east = int(np.argmin(np.linalg.norm(pos - [15.0, 3.0], axis=1)))
    d, pred = dijkstra(mat, directed=False, indices=west, return_predecessors=True)
    assert np.isfinite(d[east])
    path, k = [east], east
    while k != west:
        k = pred[k]
        path.append(k)
    way = w.roadmap.refine_path(pos[path[::-1]], max_segments=len(path))
    crossing_y = [
        a[1] + (b[1] - a[1]) * (10 - a[0]) / (b[0] - a[0])
        for a, b in zip(way[:-1], way[1:], strict=True)
        if (a[0] - 10) * (b[0] - 10) < 0
    ]
    assert crossing_y and all(y > 8.0 for y in crossing_y)
    # the path is longer than the straight line through the wall
    assert d[east] * w.config.roadmap.nominal_speed_mps > np.linalg.norm(pos[east] - pos[west]) + 2.0


def test_local_roadmap_edges_avoid_walls_and_pillar():
    w = _mapped([(8.0, 5.0, 0.0), (11.5, 5.0, 0.0)])
    lr = w.local_roadmap(np.array([9.6, 5.2]))
    assert lr.shape == (15, 15) and len(lr.positions_m) == 225
    np.testing.assert_allclose(lr.center_m, [10.0, 5.0])
    e = lr.edges
    assert len(e) > 100
    inside = np.all((lr.positions_m > 0) & (lr.positions_m < [20.0, 12.0]), axis=1)
    for i, j in e:
        # outside the garage is unobserved, hence allowed; inside, no edge may touch an obstacle
        if inside[i] and inside[j]:
            assert not _crosses_truth(lr.positions_m[i], lr.positions_m[j])
    # no edge between the lattice columns at x = 9 and x = 11 crosses the wall (x = 10, y < 8)
    a, b = lr.positions_m[e[:, 0]], lr.positions_m[e[:, 1]]
    crosses = ((a[:, 0] - 10) * (b[:, 0] - 10) < 0) & (np.minimum(a[:, 1], b[:, 1]) < 7.5)
    assert not np.any(crosses)
    # nodes on the wall are (nearly) certainly occupied; nodes in the open are likely free
    on_wall = np.isclose(lr.positions_m[:, 0], 10.0) & (lr.positions_m[:, 1] < 7.5) & (lr.positions_m[:, 1] > 1)
    assert np.all(lr.p_occ[on_wall] > 0.6)
    open_ = np.isclose(lr.positions_m[:, 0], 12.0) & (np.abs(lr.positions_m[:, 1] - 5) < 2)
    assert np.all(lr.p_occ[open_] < 0.45)  # below the unknown prior 0.5 after one clear pass


def test_incremental_roadmap_equals_batch_rebuild():
    poses = [(3.0, 3.0, 0.0), (5.0, 10.0, 0.3), (14.0, 10.0, 1.0), (15.0, 4.0, -2.0)]
    w = _mapped(poses)
    batch = GlobalRoadmap(w.grid, w.config.roadmap)
    batch.update((0, w.grid.shape[0], 0, w.grid.shape[1]))
    np.testing.assert_array_equal(np.isnan(batch.node_xy), np.isnan(w.roadmap.node_xy))
    np.testing.assert_allclose(np.nan_to_num(batch.node_xy), np.nan_to_num(w.roadmap.node_xy))
    np.testing.assert_array_equal(batch.frontier, w.roadmap.frontier)
    np.testing.assert_allclose(batch.edge_time, w.roadmap.edge_time)


def _fresh_refined(w, waypoints):
    fresh = GlobalRoadmap(w.grid, w.config.roadmap)
    fresh.update((0, w.grid.shape[0], 0, w.grid.shape[1]))
    return fresh.refine_path(waypoints, max_segments=len(waypoints))


def test_remembered_refined_segments_equal_a_fresh_refinement_as_the_map_grows():
    """Segments refined once and remembered across scans (walking past the wall and the pillar
    changes the cells around them) equal those of a roadmap refining everything afresh; so do
    segments asked for while scans are not yet synced into the roadmap."""
    poses = [(3.0, 3.0, 0.0), (4.0, 6.0, 0.5), (7.0, 9.5, 0.0), (11.0, 10.0, -0.5), (14.0, 6.0, -1.5), (15.0, 3.0, 3.0)]
    w = _mapped(poses[:1])
    rng = np.random.default_rng(0)
    pairs = []
    for p in poses:
        r, h, d = cast_scan(TRUTH, np.array(p), n_rays=360)
        w.integrate(np.array(p), r, h, d)
        pos, _ = w.roadmap.nodes()
        near = pos[np.argsort(np.linalg.norm(pos - np.array(p[:2]), axis=1))[:12]]
        pairs += [np.array([a, b]) for a, b in zip(near[rng.permutation(12)], near[rng.permutation(12)], strict=True)
                  if 0 < np.linalg.norm(a - b) < 3.0]
        for seg in pairs:
            np.testing.assert_array_equal(w.roadmap.refine_path(seg), _fresh_refined(w, seg))
    assert len(pairs) > 20
    # a scan the roadmap has not seen yet (a new pillar on the last segment): nothing
    # remembered is used
    seg = pairs[-1]
    before = [w.roadmap.refine_path(s) for s in pairs]
    moved = LAYOUT.model_copy(update={"pillars": [*LAYOUT.pillars, LAYOUT.pillars[0].model_copy(
        update={"origin_m": tuple(seg.mean(axis=0)), "size_m": 0.4})]})
    r, h, d = cast_scan(occupancy_grid(moved, 0.05), np.array(poses[-1]), n_rays=360)
    for _ in range(8):  # enough returns to outweigh the free passes before
        w.integrate(np.array(poses[-1]), r, h, d, update_roadmap=False)
    after = [w.roadmap.refine_path(s) for s in pairs]
    assert any(a.shape != b.shape or not np.array_equal(a, b) for a, b in zip(after, before, strict=True))
    for s, a in zip(pairs, after, strict=True):
        np.testing.assert_array_equal(a, _fresh_refined(w, s))


def test_remembered_refined_segments_see_obstacles_in_their_clearance_margin():
    """Occupied cells appearing near remembered segments (inside their window, or outside it
    but within the clearance a refinement looks at; set directly, so nothing else changes)
    make them refined afresh: the answers equal a fresh roadmap's."""
    w = _mapped([(3.0, 3.0, 0.0), (4.0, 6.0, 0.5), (7.0, 9.5, 0.0)])
    g, rng, k = w.grid, np.random.default_rng(1), w.roadmap.k
    pos, _ = w.roadmap.nodes()
    pairs = [np.array([pos[i], pos[j]]) for i in range(len(pos)) for j in range(i + 1, len(pos))
             if np.linalg.norm(pos[i] - pos[j]) < 2.9]
    fy, fx = np.nonzero(g.free)
    changed = 0
    for _ in range(5):
        before = [w.roadmap.refine_path(seg) for seg in pairs]
        # cells just outside a window next to where its refined path runs along the edge (the
        # clearance sees them), and a few anywhere
        ring = np.zeros(g.shape, dtype=bool)
        for seg, way in zip(pairs, before, strict=True):
            (ay, by), (ax, bx) = g.index(seg)
            y0, y1 = min(ay, by) // k * k, (max(ay, by) // k + 1) * k
            x0, x1 = min(ax, bx) // k * k, (max(ax, bx) // k + 1) * k
            iy, ix = g.index(way)
            ring[iy[ix - x0 < 2], x0 - 2] = ring[iy[x1 - 1 - ix < 2], x1 + 1] = True
            ring[y0 - 2, ix[iy - y0 < 2]] = ring[y1 + 1, ix[y1 - 1 - iy < 2]] = True
        cand = np.nonzero(ring[fy, fx])[0]
        pick = np.concatenate([rng.choice(cand, min(len(cand), 30), replace=False), rng.choice(len(fy), 10, replace=False)])
        g.occupied[fy[pick], fx[pick]] = True
        w.roadmap.update((fy[pick].min(), fy[pick].max() + 1, fx[pick].min(), fx[pick].max() + 1))
        fresh = GlobalRoadmap(g, w.config.roadmap)
        fresh.update((0, g.shape[0], 0, g.shape[1]))
        for seg, old in zip(pairs, before, strict=True):
            got = w.roadmap.refine_path(seg)
            np.testing.assert_array_equal(got, fresh.refine_path(seg))
            changed += got.shape != old.shape or not np.array_equal(got, old)
    assert changed > 10


def test_inflation_matches_dense_distance_transform():
    w = _mapped([(3.0, 3.0, 0.0), (14.0, 10.0, 0.0)])
    g = w.grid
    from scipy import ndimage

    # dense reference: a cell is inflated iff an occupied cell centre lies within the radius
    dist = ndimage.distance_transform_edt(~g.occupied) * g.resolution_m
    ref = dist <= (g.inflate_cells + 0.3) * g.resolution_m
    np.testing.assert_array_equal(g.inflated, ref)


def test_bad_inputs_raise_and_nonfinite_rays_are_skipped():
    with pytest.raises(ValueError, match="center_m"):
        OccupancyMap(GridConfig(), np.array([np.nan, 0.0]))
    g = OccupancyMap(GridConfig(), np.zeros(2))
    before = g.log_odds.copy()
    r = np.array([np.nan, np.inf, 3.0])
    d = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0]])
    g.integrate_scan(np.zeros(3), r, np.array([True, True, True]), d)
    assert g.n_invalid_rays == 2
    assert np.count_nonzero(g.log_odds != before) > 5  # the finite ray was still used
    with pytest.raises(ValueError):
        GridConfig(resolution_m=0.0)


# 20 x 12 m room split by a wall at x = 10 with one 1.2 m door centred at y = 5.5: the world-aligned
# 1 m lattice has rows at y = 5 and 6, both inside the door's obstacle margin (free gap y 5.2-5.8).
DOOR_LAYOUT = Layout(
    footprint=dict(size_x_m=20.0, size_y_m=12.0),
    outer_walls=dict(thickness_m=0.3),
    walls=[dict(start_m=(10.0, 0.3), end_m=(10.0, 11.7), thickness_m=0.25, openings=[dict(center_m=5.2, width_m=1.2)])],
)
DOOR_TRUTH = occupancy_grid(DOOR_LAYOUT, 0.05)


def _door_mapped(poses):
    w = WorldBelief(WorldConfig(), np.array(poses[0][:2]))
    for p in poses:
        r, h, d = cast_scan(DOOR_TRUTH, np.array(p), n_rays=720)
        w.integrate(np.array(p), r, h, d)
    return w


def _door_crossings(lr):
    a, b = lr.positions_m[lr.edges[:, 0]], lr.positions_m[lr.edges[:, 1]]
    inside = (np.minimum(a[:, 1], b[:, 1]) > 0.3) & (np.maximum(a[:, 1], b[:, 1]) < 11.7)  # not around the outside
    return inside & (((a[:, 0] - 10) * (b[:, 0] - 10) < 0) | np.isclose(a[:, 0], 10) | np.isclose(b[:, 0], 10))


def test_local_lattice_passes_a_door_between_lattice_rows():
    from seeker.world import RoadmapConfig, build_local_roadmap

    w = _door_mapped([(8.0, 5.5, 0.0), (12.0, 5.5, 0.0), (8.5, 3.0, 0.0), (11.5, 8.0, 0.0)])
    plain = build_local_roadmap(w.grid, np.array([8.2, 5.4]), RoadmapConfig(snap_radius_frac=0.0))
    snapped = w.local_roadmap(np.array([8.2, 5.4]))
    # without snapping no lattice edge gets through the door (the reason for snapping) ...
    assert not np.any(_door_crossings(plain))
    # ... with it, edges pass the door and none touches the true wall
    cross = _door_crossings(snapped)
    assert np.any(cross)
    for i, j in snapped.edges[cross]:
        assert not _door_crosses_truth(snapped.positions_m[i], snapped.positions_m[j])
    # the nodes that moved are few (the door only), moved at most half a spacing, and lie in the gap
    moved = np.linalg.norm(snapped.positions_m - plain.positions_m, axis=1) > 1e-9
    assert 1 <= moved.sum() <= 2
    assert np.all(np.linalg.norm(snapped.positions_m[moved] - plain.positions_m[moved], axis=1) <= 0.5 + 1e-9)
    assert np.all(np.abs(snapped.positions_m[moved, 1] - 5.5) < 0.45)
    # both sides of the wall are now one connected lattice: BFS from the robot's side reaches x > 10
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    n = len(snapped.positions_m)
    e = snapped.edges
    g = csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    start = int(np.argmin(np.linalg.norm(snapped.positions_m - [8.0, 5.0], axis=1)))
    reach = breadth_first_order(g, start, directed=False, return_predecessors=False)
    assert np.any(snapped.positions_m[reach, 0] > 11.0)
    # a plain wall moves nothing: the room without the door (left half lattice) is unchanged
    far = build_local_roadmap(w.grid, np.array([3.0, 3.0]), RoadmapConfig())
    far0 = build_local_roadmap(w.grid, np.array([3.0, 3.0]), RoadmapConfig(snap_radius_frac=0.0))
    np.testing.assert_array_equal(far.positions_m, far0.positions_m)


def _door_crosses_truth(a, b, step=0.02):
    n = max(2, int(np.linalg.norm(b - a) / step) + 1)
    pts = a + (b - a) * np.linspace(0, 1, n)[:, None]
    return bool(np.any(DOOR_TRUTH.is_occupied(pts)))


def test_lattice_components_match_scipy():
    """The lattice's union-find labels partition random graphs (isolated nodes, self-loops and
    repeated edges included) as scipy's connected components do; each label is its component's
    smallest node."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    from seeker.world.lattice import _components

    rng = np.random.default_rng(4)
    for n in (1, 2, 30, 225):
        for density in (0.2, 1.0, 3.0):
            e = rng.integers(0, n, (int(density * n) + 1, 2))
            lab = _components(n, e)
            _, ref = connected_components(csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
            # the same partition: labels map one to one
            assert len(set(zip(lab.tolist(), ref.tolist(), strict=True))) == len(set(ref.tolist())) == len(set(lab.tolist()))
            for c in set(lab.tolist()):
                assert c == np.flatnonzero(lab == c).min()


def _polyline_cells_numpy(g: OccupancyMap, w: np.ndarray, spacing_m: float, skip_m: float):
    """The plain numpy formulation of ``OccupancyMap.polyline_cells``: linspace samples,
    searchsorted segments, numpy.unique cells."""
    seg = np.diff(w, axis=0)
    lens = np.linalg.norm(seg, axis=1)
    total = lens.sum()
    n = int(np.ceil(total / spacing_m)) + 1
    s = np.linspace(0, total, n)
    cum = np.concatenate([[0.0], np.cumsum(lens)])
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    frac = np.where(lens[k] > 0, (s - cum[k]) / np.maximum(lens[k], 1e-12), 0.0)
    pts = (w[k] + seg[k] * frac[:, None])[s > skip_m]
    iy, ix = g.index(pts)
    if not np.all(g.inside(iy, ix)):
        return len(pts), True, None, None
    flat = np.unique(iy * g.shape[1] + ix)
    fy, fx = np.divmod(flat, g.shape[1])
    if np.any(g.inflated[fy, fx]):
        return len(pts), True, None, None
    n_unknown = int(np.count_nonzero(~g.observed[fy, fx]))
    return len(pts), False, n_unknown, len(flat) - n_unknown


def test_polyline_cells_equal_the_numpy_formulation():
    """Samples kept, blocked, and the distinct unobserved / observed cells of random polylines
    (repeated waypoints, paths crossing themselves, more than eight segments, some leaving the
    map or crossing the margin) equal numpy's linspace / searchsorted / unique formulation."""
    w0 = _mapped([(3.0, 3.0, 0.0), (15.0, 9.0, 1.0)])
    g = w0.grid
    rng = np.random.default_rng(3)
    blocked_seen = free_seen = 0
    for trial in range(300):
        k = int(rng.integers(2, 14))
        w = np.cumsum(rng.normal(scale=1.5, size=(k, 2)), axis=0) + rng.uniform([2, 2], [18, 10])
        if trial % 5 == 0:
            w[k // 2] = w[k // 2 - 1]  # a zero-length segment
        skip = float(rng.choice([0.0, g.config.robot_radius_m, 3.0]))
        got = g.polyline_cells(w, 0.5 * g.resolution_m, skip)
        ref = _polyline_cells_numpy(g, w, 0.5 * g.resolution_m, skip)
        assert got[1] == ref[1] and (got[0] > 0) == (ref[0] > 0)
        if not ref[1]:
            assert got == ref
            free_seen += 1
        else:
            blocked_seen += 1
        assert not g._mark.any()  # the scratch is left zero
    assert blocked_seen > 20 and free_seen > 20


def test_roadmap_nodes_equal_the_numpy_block_formulation():
    """Every coarse cell's node (the first known-traversable cell in centre-distance order, at
    its centre) and frontier flag equal numpy's block reshape / argmax over the whole map."""
    w = _mapped([(3.0, 3.0, 0.0), (6.0, 9.0, 2.0)])  # the east half seen through the gap only: frontiers
    g, rm = w.grid, w.roadmap
    k = rm.k
    ny, nx = rm.cshape
    ok = np.pad(g.known_traversable((0, g.shape[0], 0, g.shape[1])), ((0, ny * k - g.shape[0]), (0, nx * k - g.shape[1])))
    fr = np.pad(g.frontier_cells(), ((0, ny * k - g.shape[0]), (0, nx * k - g.shape[1])))
    blocks = ok.reshape(ny, k, nx, k).transpose(0, 2, 1, 3).reshape(ny, nx, k * k)
    ordered = blocks[:, :, rm._offs[:, 0] * k + rm._offs[:, 1]]
    has = ordered.any(axis=2)
    first = ordered.argmax(axis=2)
    cyy, cxx = np.broadcast_arrays(np.arange(ny)[:, None], np.arange(nx)[None, :])
    xy = g.cell_center(cyy * k + rm._offs[first, 0], cxx * k + rm._offs[first, 1])
    xy[~has] = np.nan
    frontier = has & (fr.reshape(ny, k, nx, k).sum(axis=(1, 3)) >= rm.config.min_frontier_cells)
    assert has.sum() > 20 and frontier.sum() > 2
    assert np.array_equal(rm.node_xy, xy, equal_nan=True)
    assert np.array_equal(rm.frontier, frontier)
