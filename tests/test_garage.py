"""The MuJoCo arena against the layout, the radio mesh and the occupancy grid; bad layouts and start
poses; the random garage generator (validity, determinism, connectivity by an independent BFS)."""

from __future__ import annotations

import math
from collections import deque

import mujoco
import numpy as np
import pytest
from pydantic import ValidationError
from scipy import ndimage
from shapely.geometry import Polygon

from sim import constants as C
from sim.arena.garage import (
    HIDDEN_GEOM_GROUP,
    GarageArena,
    StartPoseError,
    check_start_pose,
    obstacle_geom_mask,
)
from sim.env import make_env
from sim.geometry import occupancy_grid, radio_mesh
from sim.layout import Car, Footprint, Layout, LayoutError, Opening, PillarGrid, Ramp, Wall
from sim.random_garage import find_free_pose, random_garage, random_layout
from sim.walker.config import RobotConfig

PILLAR_XY = (6.0, 5.0)
PILLAR_SIDE = 0.6
WALL_Y = 11.0  # wall centre line from x = 2 to x = 12, 0.2 m thick
CAR_XY, CAR_YAW_DEG = (16.0, 5.0), 30.0


def _layout() -> Layout:
    return Layout(
        footprint=Footprint(size_x_m=20.0, size_y_m=15.0, ceiling_height_m=2.6),
        pillars=[PillarGrid(origin_m=PILLAR_XY, spacing_m=(8.0, 6.0), count=(1, 1), size_m=PILLAR_SIDE)],
        walls=[Wall(start_m=(2.0, WALL_Y), end_m=(12.0, WALL_Y), thickness_m=0.2,
                    openings=[Opening(center_m=5.0, width_m=1.2)])],
        cars=[Car(center_m=CAR_XY, yaw_deg=CAR_YAW_DEG)],
        ramps=[Ramp(center_m=(15.0, 11.0), length_m=4.0, width_m=2.0, rise_m=0.5)],
    )


@pytest.fixture(scope="module")
def arena():
    layout = _layout()
    model = mujoco.MjModel.from_xml_string(GarageArena(layout).mjcf_model.to_xml_string())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return layout, model, data


def _mj_ray(model, data, origin, direction):
    gid = np.zeros(1, dtype=np.int32)
    d = mujoco.mj_ray(model, data, np.asarray(origin, float), np.asarray(direction, float), None, 1, -1, gid)
    return d, (model.geom(int(gid[0])).name if gid[0] >= 0 else None)


def _mesh_ray(scene, origin, direction):
    """First hit of a ray in the trimesh radio scene: (distance, geometry name)."""
    best = (math.inf, None)
    for name, mesh in scene.geometry.items():
        locs, _, _ = mesh.ray.intersects_location([origin], [direction])
        for p in locs:
            d = float(np.linalg.norm(p - np.asarray(origin)))
            if d < best[0]:
                best = (d, name)
    return best


def test_model_options_and_geoms(arena):
    layout, model, _ = arena
    assert model.opt.timestep == pytest.approx(0.002)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    names = {model.geom(i).name for i in range(model.ngeom)}
    assert names == {C.FLOOR_GEOM} | {C.ARENA_PREFIX + s.name for s in layout.solids()}
    ceiling = model.geom(C.ARENA_PREFIX + "ceiling")
    assert ceiling.group[0] == HIDDEN_GEOM_GROUP
    assert mujoco.MjvOption().geomgroup[HIDDEN_GEOM_GROUP] == 0  # default visual options hide it
    assert ceiling.contype[0] != 0  # but it collides
    floor = model.geom(C.FLOOR_GEOM)
    assert floor.type[0] == mujoco.mjtGeom.mjGEOM_PLANE


@pytest.mark.parametrize("kind", ["pillar", "wall", "car", "ramp"])
def test_geoms_match_solids(arena, kind):
    """Every solid is a MuJoCo box with the solid's pose and half sizes (rotation compared as
    matrices, built independently from yaw and pitch)."""
    layout, model, data = arena
    for s in (s for s in layout.solids() if s.kind == kind):
        g = model.geom(C.ARENA_PREFIX + s.name)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX
        np.testing.assert_allclose(data.geom_xpos[g.id], s.center_m, atol=1e-9)
        np.testing.assert_allclose(g.size, s.half_size_m, atol=1e-9)
        cy, sy, cp, sp = math.cos(s.yaw_rad), math.sin(s.yaw_rad), math.cos(s.pitch_rad), math.sin(s.pitch_rad)
        expected = np.array([[cy * cp, -sy, cy * sp], [sy * cp, cy, sy * sp], [-sp, 0.0, cp]])
        np.testing.assert_allclose(data.geom_xmat[g.id].reshape(3, 3), expected, atol=1e-9)


def _three_views(arena, origin, direction, solid_name, expected_m):
    layout, model, data = arena
    d_mj, name_mj = _mj_ray(model, data, origin, direction)
    d_mesh, name_mesh = _mesh_ray(radio_mesh(layout), origin, direction)
    assert name_mj == C.ARENA_PREFIX + solid_name
    assert name_mesh == solid_name
    assert d_mj == pytest.approx(expected_m, abs=1e-6)
    assert d_mesh == pytest.approx(expected_m, abs=1e-6)


def test_pillar_in_all_three_views(arena):
    layout = arena[0]
    px, py = PILLAR_XY
    # From 3 m west of the centre at z = 1 m, looking east: the west face at 3 - 0.3 m.
    _three_views(arena, (px - 3.0, py, 1.0), (1.0, 0.0, 0.0), "pillar_0_0_0", 3.0 - PILLAR_SIDE / 2)
    grid = occupancy_grid(layout, resolution_m=0.1)
    assert grid.is_occupied(np.array([[px, py], [px + 0.25, py - 0.25]])).all()
    assert not grid.is_occupied(np.array([[px + 0.6, py], [px, py - 0.6]])).any()


def test_wall_and_opening_in_all_three_views(arena):
    layout = arena[0]
    # Wall from x = 2 to 12 at y = 11, opening 1.2 m wide centred 5 m from its start (x = 7).
    _three_views(arena, (4.0, WALL_Y - 2.0, 1.0), (0.0, 1.0, 0.0), "wall_0_0", 2.0 - 0.1)
    _three_views(arena, (10.0, WALL_Y + 2.0, 1.0), (0.0, -1.0, 0.0), "wall_0_1", 2.0 - 0.1)
    # Through the opening: the north outer wall (inner face at 15 - 0.3) is the first hit.
    _three_views(arena, (7.0, WALL_Y - 2.0, 1.0), (0.0, 1.0, 0.0), "outer_north_0", (15.0 - 0.3) - (WALL_Y - 2.0))
    grid = occupancy_grid(layout, resolution_m=0.1)
    assert grid.is_occupied(np.array([[4.0, WALL_Y], [11.0, WALL_Y]])).all()
    assert not grid.is_occupied(np.array([[7.0, WALL_Y], [4.0, WALL_Y + 0.3]])).any()


def test_yawed_car_in_all_three_views(arena):
    layout = arena[0]
    length, width = 4.5, 1.8
    yaw = math.radians(CAR_YAW_DEG)
    u = np.array([math.cos(yaw), math.sin(yaw), 0.0])  # long axis
    origin = np.array([*CAR_XY, 0.7]) - 4.0 * u
    _three_views(arena, origin, u, "car_0", 4.0 - length / 2)
    grid = occupancy_grid(layout, resolution_m=0.1)
    inside = np.array(CAR_XY) + 2.0 * u[:2]  # 0.25 m inside the front end
    v = np.array([-u[1], u[0]])
    outside = np.array(CAR_XY) + (width / 2 + 0.3) * v
    assert grid.is_occupied(inside[None])[0] and not grid.is_occupied(outside[None])[0]


def test_ramp_top_surface(arena):
    """Rays straight down onto the ramp hit its top at rise * (fraction along its length)."""
    layout, model, data = arena
    # Ramp centred at (15, 11), 4 m long along x, rising 0.5 m from x = 13 to x = 17.
    for x in (13.5, 15.0, 16.5):
        d, name = _mj_ray(model, data, (x, 11.0, 2.0), (0.0, 0.0, -1.0))
        assert name == C.ARENA_PREFIX + "ramp_0"
        assert 2.0 - d == pytest.approx(0.5 * (x - 13.0) / 4.0, abs=1e-6)


def test_topdown_camera_sees_the_footprint(arena):
    layout, model, data = arena
    cam = model.camera(C.TOPDOWN_CAMERA)
    assert model.cam_projection[cam.id] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    pos = data.cam_xpos[cam.id]
    np.testing.assert_allclose(data.cam_xmat[cam.id].reshape(3, 3), np.eye(3), atol=1e-9)  # looks down -z
    assert pos[2] > layout.footprint.ceiling_height_m + layout.footprint.slab_thickness_m
    half_h = model.cam_fovy[cam.id] / 2  # orthographic: fovy is the visible height [m]
    fx, fy = layout.footprint.size_x_m, layout.footprint.size_y_m
    assert abs(pos[0] - fx / 2) < 1e-9 and abs(pos[1] - fy / 2) < 1e-9
    assert half_h >= fy / 2 and half_h * 4 / 3 >= fx / 2


def test_robot_geoms_collide_with_every_solid():
    layout = _layout()
    env = make_env(layout, RobotConfig(base="planar"), start_pose=(3.0, 3.0, 0.0))
    m = env.physics.model.ptr
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, C.walker_name(C.TORSO_GEOM))
    for s in layout.solids():
        if s.kind == "floor":
            continue  # the floor plane collides instead of the slab under it
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, C.ARENA_PREFIX + s.name)
        assert (m.geom_contype[torso] & m.geom_conaffinity[g]) or (m.geom_contype[g] & m.geom_conaffinity[torso]), s.name
    obstacle = obstacle_geom_mask(m, layout)
    assert obstacle.sum() == sum(1 for s in layout.solids() if s.blocks_motion or s.kind == "ceiling")
    assert not obstacle[torso] and obstacle[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, C.ARENA_PREFIX + "pillar_0_0_0")]


# ---- bad layouts and start poses ---------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(pillars=[PillarGrid(origin_m=(6.0, 11.0), spacing_m=(8, 6), count=(1, 1))],
              walls=[Wall(start_m=(2.0, 11.0), end_m=(12.0, 11.0))]), "pillars[0]"),
        (dict(cars=[Car(center_m=(19.0, 5.0), yaw_deg=0.0)]), "lies outside the footprint"),
        (dict(pillars=[PillarGrid(origin_m=(25.0, 5.0), spacing_m=(8, 6), count=(1, 1))]), "outside the footprint"),
        (dict(walls=[Wall(start_m=(2.0, 2.0), end_m=(2.0, 2.0))]), "zero-length wall"),
        (dict(cars=[Car(center_m=(5.0, 5.0)), Car(center_m=(6.0, 5.5))]), "overlaps car car_1"),
        (dict(cars=[Car(center_m=(5.0, 11.0), yaw_deg=90.0)], walls=[Wall(start_m=(2.0, 11.0), end_m=(12.0, 11.0))]),
         "intersects wall_0_0"),
        (dict(walls=[Wall(start_m=(2.0, 5.0), end_m=(6.0, 5.0), openings=[Opening(center_m=4.0, width_m=1.0)])]),
         "walls[0].openings[0]"),
    ],
)
def test_bad_layouts_raise_naming_the_field(kwargs, needle):
    with pytest.raises((LayoutError, ValidationError)) as err:
        Layout(footprint=Footprint(size_x_m=20.0, size_y_m=15.0), **kwargs)
    assert needle in str(err.value)


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda: PillarGrid(origin_m=(1, 1), spacing_m=(8, 6), count=(1, 1), size_m=-0.5), "size_m"),
        (lambda: Car(center_m=(5, 5), material="unobtainium"), "unobtainium"),
        (lambda: Wall(start_m=(0, 0), end_m=(1, 0), thickness_m=0.0), "thickness_m"),
        (lambda: PillarGrid(origin_m=(1, 1), spacing_m=(-8, 6), count=(1, 1)), "spacing"),
    ],
)
def test_bad_fields_raise(make, needle):
    with pytest.raises(ValidationError) as err:
        make()
    assert needle in str(err.value)


@pytest.mark.parametrize("pose, needle", [((6.0, 5.0, 0.0), "overlaps"), ((25.0, 5.0, 0.0), "outside the footprint"),
                                          ((0.5, 5.0, 0.0), "overlaps"), ((3.0, float("nan"), 0.0), "finite")])
def test_bad_start_pose(pose, needle):
    layout = _layout()
    with pytest.raises(StartPoseError) as err:
        make_env(layout, RobotConfig(base="planar"), start_pose=pose)
    assert needle in str(err.value) and ("start_pose" in str(err.value))
    # 0.6 m clearance: 0.5 m east of the pillar face is too close, 0.7 m is fine.
    with pytest.raises(StartPoseError):
        check_start_pose(layout, (PILLAR_XY[0] + 0.3 + 0.5, PILLAR_XY[1], 0.0), 0.6)
    assert check_start_pose(layout, (PILLAR_XY[0] + 0.3 + 0.7, PILLAR_XY[1], 0.0), 0.6)[0] == pytest.approx(7.0)


# ---- random garages ------------------------------------------------------------------------------


def _bfs_connected(layout: Layout, start_xy, radius_m: float, resolution_m: float = 0.1) -> bool:
    """Independent check: dilate the occupancy grid by a disc, 8-connected BFS from the start cell
    (diagonal neighbours touch in the plane), compare the reached and free cell counts."""
    grid = occupancy_grid(layout, resolution_m=resolution_m)
    r = int(math.ceil(radius_m / resolution_m))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    disc = (xx**2 + yy**2) * resolution_m**2 <= radius_m**2
    blocked = ndimage.binary_dilation(grid.occupied, structure=disc)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    free = ~blocked
    iy, ix = (int(v[0]) for v in grid.index(np.array([start_xy])))
    if not free[iy, ix]:
        return False
    seen = np.zeros_like(free)
    seen[iy, ix] = True
    queue = deque([(iy, ix)])
    while queue:
        y, x = queue.popleft()
        for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            ny, nx = y + dy, x + dx
            if free[ny, nx] and not seen[ny, nx]:
                seen[ny, nx] = True
                queue.append((ny, nx))
    return int(seen.sum()) == int(free.sum())


def test_random_garage_is_deterministic():
    a, b, c = random_garage(7), random_garage(7), random_garage(8)
    assert a.layout.model_dump() == b.layout.model_dump() and a.start_pose == b.start_pose
    assert a.layout.model_dump() != c.layout.model_dump()
    g1 = random_layout(np.random.default_rng(3))
    g2 = random_layout(np.random.default_rng(3))
    assert g1 == g2


def test_twenty_random_garages_valid_and_connected():
    for seed in range(20):
        g = random_garage(seed)
        layout = Layout.model_validate(g.layout.model_dump())  # re-validates from plain data
        kinds = {s.kind for s in layout.solids()}
        assert {"pillar", "car"} <= kinds, seed
        assert layout.is_free(g.start_pose[0], g.start_pose[1], RobotConfig().clearance_radius_m), seed
        assert _bfs_connected(layout, g.start_pose[:2], 0.35), seed
        cars = [Polygon(s.footprint_polygon()) for s in layout.solids() if s.kind == "car"]
        for i in range(len(cars)):
            for j in range(i + 1, len(cars)):
                assert cars[i].intersection(cars[j]).area < 1e-9, (seed, i, j)
    assert any(random_garage(s).layout.walls for s in range(20))  # bays/partitions do occur


def test_random_garage_sizes_and_errors():
    g = random_garage(1, size_m=(20.0, 14.0))
    assert g.layout.footprint.size_x_m == 20.0 and _bfs_connected(g.layout, g.start_pose[:2], 0.35)
    with pytest.raises(ValueError, match="size_m"):
        random_garage(1, size_m=(10.0, 10.0))
    with pytest.raises(ValueError, match="n_bays"):
        random_garage(1, n_bays=5)
    with pytest.raises(TypeError, match="seed"):
        random_garage("x")


def test_random_garage_builds_in_mujoco_and_free_pose():
    g = random_garage(4)
    env = make_env(g.layout, RobotConfig(base="planar"), start_pose=g.start_pose)
    env.reset()
    assert env.physics.base_pose()[0] == pytest.approx(g.start_pose[0], abs=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, y, _ = find_free_pose(g.layout, rng, radius_m=0.6)
        assert g.layout.is_free(x, y, 0.6)


def test_closed_bays_have_doors_and_are_reachable():
    """Two bays: four interior walls with a door each; the room interiors (corner cells) are in the
    free space reached from the start."""
    for seed in (2, 3):
        g = random_garage(seed, n_bays=2, n_partitions=0)
        doors = [w for w in g.layout.walls if w.openings]
        assert len(doors) >= 4 and all(o.width_m >= 1.2 for w in doors for o in w.openings)
        assert _bfs_connected(g.layout, g.start_pose[:2], 0.35)
