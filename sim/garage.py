"""The MuJoCo view of a garage layout: one static box geom per ``Layout.solids()`` entry.

``arena_spec(layout)`` builds the arena alone (no robot); ``build_world(...)`` attaches the
robot (``sim.robot.attach_robot``) at a checked start pose and compiles a ``SpotPhysics``.

Geom conventions (tests and the lidar rely on them):
- every solid is a box named ``constants.ARENA_PREFIX + solid.name`` with the solid's centre,
  half sizes and yaw/pitch, coloured by its material's ``rgba``;
- a collision plane ``constants.FLOOR_GEOM`` at z = 0; the floor slab box under it is kept for
  ray casts and the radio view but does not collide (the plane does) and renders hidden;
- the ceiling slab collides but sits in ``HIDDEN_GEOM_GROUP``, which MuJoCo's default visual
  options do not draw, so cameras above the garage see in;
- arena geoms use ``ARENA_CONTYPE`` / ``ARENA_CONAFFINITY`` (bit 0), so any robot geom with bit 0
  in its contype or conaffinity collides with every solid.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from sim import constants as C
from sim.layout import Layout, Solid
from sim.materials import get_material

PHYSICS_TIMESTEP_S = 0.002  # default step of a bare arena [s]; worlds use the base's default (RobotConfig)
ARENA_GEOM_GROUP = 0  # visible solids
HIDDEN_GEOM_GROUP = 3  # ceiling and floor slab: not drawn by default visual options
ARENA_CONTYPE = getattr(C, "ARENA_CONTYPE", 1)  # robot geoms: contype 2, conaffinity 1 (models/spot.xml)
ARENA_CONAFFINITY = getattr(C, "ARENA_CONAFFINITY", 1)
DEFAULT_ROBOT_RADIUS_M = 0.6  # clearance disc for start poses when the robot config names none


class StartPoseError(ValueError):
    """The requested start pose is outside the footprint or too close to an obstacle."""


def _solid_quat(solid: Solid) -> np.ndarray:
    """wxyz quaternion of the solid's box-to-world rotation # [4]."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, solid.rotation().reshape(-1))
    return quat


def arena_spec(layout: Layout, timestep_s: float = PHYSICS_TIMESTEP_S) -> mujoco.MjSpec:
    """A fresh ``MjSpec`` holding the garage (solids, floor plane, lights, top-down camera).

    Raises ``ValueError`` for a non-positive ``timestep_s``; the layout is validated by pydantic.
    """
    if not (isinstance(timestep_s, int | float) and math.isfinite(timestep_s) and timestep_s > 0):
        raise ValueError(f"timestep_s must be a positive number, got {timestep_s!r}")
    fp = layout.footprint
    fx, fy, h = fp.size_x_m, fp.size_y_m, fp.ceiling_height_m
    spec = mujoco.MjSpec()
    spec.modelname = f"garage_{layout.name}"
    spec.option.timestep = float(timestep_s)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Offscreen buffers large enough for 1280x720 videos (the default is 640x480).
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.35, 0.35, 0.35]
    spec.visual.headlight.specular = [0.05, 0.05, 0.05]
    spec.visual.map.zfar = 200.0
    spec.stat.center = [fx / 2, fy / 2, h / 2]
    spec.stat.extent = float(math.hypot(fx, fy) / 2)

    tex = spec.add_texture()
    tex.name = "garage_grid"
    tex.type = mujoco.mjtTexture.mjTEXTURE_2D
    tex.builtin = mujoco.mjtBuiltin.mjBUILTIN_CHECKER
    tex.width = tex.height = 256
    tex.rgb1 = [0.42, 0.42, 0.44]
    tex.rgb2 = [0.36, 0.36, 0.38]
    mat = spec.add_material()
    mat.name = "garage_floor"
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "garage_grid"
    mat.texrepeat = [fx / 2.0, fy / 2.0]  # 2 m checker squares

    wb = spec.worldbody
    floor = wb.add_geom()
    floor.name = C.FLOOR_GEOM
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.pos = [fx / 2, fy / 2, 0.0]
    floor.size = [fx / 2, fy / 2, 0.1]
    floor.material = "garage_floor"
    floor.contype, floor.conaffinity = ARENA_CONTYPE, ARENA_CONAFFINITY
    floor.group = ARENA_GEOM_GROUP

    for s in layout.solids():
        g = wb.add_geom()
        g.name = C.ARENA_PREFIX + s.name
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.pos = list(s.center_m)
        g.size = list(s.half_size_m)
        g.quat = _solid_quat(s)
        g.rgba = list(get_material(s.material).rgba)
        g.contype, g.conaffinity = ARENA_CONTYPE, ARENA_CONAFFINITY
        g.group = ARENA_GEOM_GROUP
        if s.kind == "floor":  # the plane collides; two coplanar contacts per foot would waste solver time
            g.contype = g.conaffinity = 0
            g.group = HIDDEN_GEOM_GROUP
        elif s.kind == "ceiling":
            g.group = HIDDEN_GEOM_GROUP
            g.rgba = [*g.rgba[:3], 0.15]

    for k, (x, y) in enumerate(((0.25 * fx, 0.5 * fy), (0.75 * fx, 0.5 * fy))):
        light = wb.add_light()
        light.name = f"garage_light_{k}"
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.pos = [x, y, h + 10.0]
        light.dir = [0.0, 0.0, -1.0]
        light.diffuse = [0.3, 0.3, 0.3]
        light.specular = [0.05, 0.05, 0.05]
        light.castshadow = False

    cam = wb.add_camera()
    cam.name = C.TOPDOWN_CAMERA
    # Orthographic, so the image is a true map (no tall-wall perspective); for an orthographic
    # camera fovy is the visible height [m]. It fits the footprint in any frame of aspect >= 4:3.
    cam.proj = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    cam.fovy = max(fy, fx / (4 / 3)) * 1.05
    cam.pos = [fx / 2, fy / 2, h + 20.0]
    cam.quat = [1.0, 0.0, 0.0, 0.0]  # looks down -z with image x along world x
    return spec


# ---- world = arena + robot -------------------------------------------------------------------


@dataclass
class World:
    """A compiled garage with the robot: physics, the robot's controller and geom bookkeeping."""

    physics: Any  # sim.physics.SpotPhysics
    controller: Any  # sim.robot.BaseController
    layout: Layout
    robot_config: Any  # sim.robot.RobotConfig
    start_pose: tuple[float, float, float]  # (x [m], y [m], yaw [rad])
    robot_root_body_id: int
    solid_geom_ids: dict[str, int] = field(default_factory=dict)  # solid name -> geom id
    robot_geom_mask: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # [ngeom]
    obstacle_geom_mask: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # [ngeom]


def robot_radius_m(robot_config: Any) -> float:
    """Clearance radius of the robot for start-pose checks: the config's own figure if it has one."""
    for name in ("clearance_radius_m", "radius_m", "footprint_radius_m"):
        r = getattr(robot_config, name, None)
        if isinstance(r, int | float) and r > 0:
            return float(r)
    return DEFAULT_ROBOT_RADIUS_M


def check_start_pose(layout: Layout, start_pose, radius_m: float) -> tuple[float, float, float]:
    """Validate ``start_pose`` (x [m], y [m], yaw [rad]); raises ``StartPoseError`` naming it."""
    try:
        pose = tuple(float(v) for v in start_pose)
    except (TypeError, ValueError):
        raise StartPoseError(f"start_pose must be (x_m, y_m, yaw_rad), got {start_pose!r}") from None
    if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
        raise StartPoseError(f"start_pose must be three finite numbers (x_m, y_m, yaw_rad), got {start_pose!r}")
    x, y, _ = pose
    x0, y0, x1, y1 = layout.bounds_m
    if not (x0 <= x <= x1 and y0 <= y <= y1):
        raise StartPoseError(
            f"start_pose {pose} lies outside the footprint [{x0}, {x1}] x [{y0}, {y1}] m"
        )
    if not layout.is_free(x, y, radius_m):
        raise StartPoseError(
            f"start_pose {pose}: a disc of radius {radius_m} m there overlaps a wall or an obstacle"
        )
    return pose


def build_world(
    layout: Layout,
    robot_config: Any = None,
    start_pose=(2.0, 2.0, 0.0),
    timestep_s: float | None = None,
    clearance_radius_m: float | None = None,
) -> World:
    """Compile the garage with the robot attached at ``start_pose``.

    ``robot_config`` defaults to ``sim.robot.RobotConfig()``; ``timestep_s`` [s] to its
    ``default_timestep_s`` (legged 0.002 s, planar 0.005 s). Raises ``StartPoseError`` when the
    pose is outside the footprint or a disc of the robot's clearance radius there is not free.
    """
    from sim import robot as robot_mod
    from sim.physics import SpotPhysics

    if robot_config is None:
        robot_config = robot_mod.RobotConfig()
    radius = robot_radius_m(robot_config) if clearance_radius_m is None else float(clearance_radius_m)
    pose = check_start_pose(layout, start_pose, radius)
    if timestep_s is None:
        timestep_s = robot_config.default_timestep_s
    spec = robot_mod.attach_robot(arena_spec(layout, timestep_s), robot_config, pose)
    with warnings.catch_warnings():
        # attach_robot attaches with an empty prefix on purpose (names match sim.constants).
        warnings.filterwarnings("ignore", message="Attaching a spec with an empty prefix")
        model = spec.compile()
    physics = SpotPhysics.from_model(model)
    physics.reset_home()
    controller = robot_mod.make_controller(robot_config)
    return _finish_world(physics, controller, layout, robot_config, pose)


def _finish_world(physics, controller, layout: Layout, robot_config, pose) -> World:
    model = physics.model.ptr if hasattr(physics.model, "ptr") else physics.model
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, C.ROOT_BODY)
    if root < 0:
        raise ValueError(f"the compiled world has no robot root body named {C.ROOT_BODY!r}")
    solid_ids: dict[str, int] = {}
    obstacle = np.zeros(model.ngeom, dtype=bool)
    kinds = {s.name: s for s in layout.solids()}
    for name, s in kinds.items():
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, C.ARENA_PREFIX + name)
        solid_ids[name] = gid
        # Collisions that count: the robot touching anything it should not walk on.
        obstacle[gid] = s.blocks_motion or s.kind == "ceiling"
    robot_mask = model.body_rootid[model.geom_bodyid] == root  # [ngeom]
    return World(
        physics=physics,
        controller=controller,
        layout=layout,
        robot_config=robot_config,
        start_pose=pose,
        robot_root_body_id=int(root),
        solid_geom_ids=solid_ids,
        robot_geom_mask=robot_mask,
        obstacle_geom_mask=obstacle,
    )
