"""The garage as a dm_control composer arena: one static box geom per ``Layout.solids()`` entry.

``GarageArena(layout, timestep_s)`` builds the arena alone (no walker); a walker attaches to it
(``SpotWalker.attach_to``); ``check_start_pose`` validates where it may stand.

Geom conventions (tests and the lidar rely on them):
- every solid is a box named ``constants.ARENA_PREFIX + solid.name`` (the solids live in the
  attached sub-model ``garage``) with the solid's centre, half sizes and yaw/pitch, coloured by
  its material's ``rgba``;
- a collision plane ``constants.FLOOR_GEOM`` at z = 0; the floor slab box under it is kept for
  ray casts and the radio view but does not collide (the plane does) and renders hidden;
- the ceiling slab collides but sits in ``HIDDEN_GEOM_GROUP``, which MuJoCo's default visual
  options do not draw, so cameras above the garage see in;
- arena geoms use ``constants.ARENA_CONTYPE`` / ``ARENA_CONAFFINITY`` (bit 0), so any robot geom
  with bit 0 in its contype or conaffinity collides with every solid.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from dm_control import composer, mjcf

from sim import constants as C
from sim.layout import Layout, Solid
from sim.materials import get_material

PHYSICS_TIMESTEP_S = 0.002  # default step of a bare arena [s]; worlds use the base's default (RobotConfig)
ARENA_GEOM_GROUP = 0  # visible solids
HIDDEN_GEOM_GROUP = 3  # ceiling and floor slab: not drawn by default visual options
_SOLIDS_MODEL = C.ARENA_PREFIX.removesuffix("/")  # sub-model whose namescope prefixes every solid


class StartPoseError(ValueError):
    """The requested start pose is outside the footprint or too close to an obstacle."""


def _solid_quat(solid: Solid) -> np.ndarray:
    """wxyz quaternion of the solid's box-to-world rotation # [4]."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, solid.rotation().reshape(-1))
    return quat


def _check_timestep(timestep_s: float) -> float:
    if not (isinstance(timestep_s, int | float) and math.isfinite(timestep_s) and timestep_s > 0):
        raise ValueError(f"timestep_s must be a positive number, got {timestep_s!r}")
    return float(timestep_s)


def new_arena_root(model: str, timestep_s: float) -> mjcf.RootElement:
    """An empty world with the project's physics options (implicitfast at ``timestep_s`` [s]).

    composer's default arena MJCF sets elliptic cones and noslip iterations, which the gait was
    not tuned with; arenas here start from MuJoCo's defaults instead.
    """
    root = mjcf.RootElement(model=model)
    root.option.timestep = _check_timestep(timestep_s)
    root.option.integrator = "implicitfast"
    return root


class GarageArena(composer.Arena):
    """The garage of ``layout``: solids, floor plane, lights, top-down camera."""

    def _build(self, layout: Layout, timestep_s: float = PHYSICS_TIMESTEP_S):
        self._layout = layout
        fp = layout.footprint
        fx, fy, h = fp.size_x_m, fp.size_y_m, fp.ceiling_height_m
        root = self._mjcf_root = new_arena_root(f"garage_{layout.name}", timestep_s)
        # Offscreen buffers large enough for 1280x720 videos (the default is 640x480).
        vis_global = getattr(root.visual, "global")  # a Python keyword: PyMJCF has no attribute syntax for it
        vis_global.offwidth, vis_global.offheight = 1920, 1080
        root.visual.headlight.set_attributes(ambient=[0.3] * 3, diffuse=[0.35] * 3, specular=[0.05] * 3)
        root.visual.map.zfar = 200.0
        root.statistic.center = [fx / 2, fy / 2, h / 2]
        root.statistic.extent = float(math.hypot(fx, fy) / 2)
        tex = root.asset.add("texture", name="garage_grid", type="2d", builtin="checker", width=256, height=256,
                             rgb1=[0.42, 0.42, 0.44], rgb2=[0.36, 0.36, 0.38])
        mat = root.asset.add("material", name="garage_floor", texture=tex, texrepeat=[fx / 2.0, fy / 2.0])  # 2 m squares
        root.worldbody.add("geom", name=C.FLOOR_GEOM, type="plane", pos=[fx / 2, fy / 2, 0.0], size=[fx / 2, fy / 2, 0.1],
                           material=mat, contype=C.ARENA_CONTYPE, conaffinity=C.ARENA_CONAFFINITY, group=ARENA_GEOM_GROUP)
        solids = mjcf.RootElement(model=_SOLIDS_MODEL)
        for s in layout.solids():
            g = solids.worldbody.add(
                "geom", name=s.name, type="box", pos=list(s.center_m), size=list(s.half_size_m),
                quat=_solid_quat(s), rgba=list(get_material(s.material).rgba),
                contype=C.ARENA_CONTYPE, conaffinity=C.ARENA_CONAFFINITY, group=ARENA_GEOM_GROUP,
            )
            if s.kind == "floor":  # the plane collides; two coplanar contacts per foot would waste solver time
                g.contype = g.conaffinity = 0
                g.group = HIDDEN_GEOM_GROUP
            elif s.kind == "ceiling":
                g.group = HIDDEN_GEOM_GROUP
                g.rgba = [*g.rgba[:3], 0.15]
        root.attach(solids)
        for k, (x, y) in enumerate(((0.25 * fx, 0.5 * fy), (0.75 * fx, 0.5 * fy))):
            root.worldbody.add("light", name=f"garage_light_{k}", type="directional", pos=[x, y, h + 10.0],
                               dir=[0.0, 0.0, -1.0], diffuse=[0.3] * 3, specular=[0.05] * 3, castshadow=False)
        # Orthographic, so the image is a true map (no tall-wall perspective); for an orthographic
        # camera fovy is the visible height [m]. It fits the footprint in any frame of aspect >= 4:3.
        # quat identity: looks down -z with image x along world x.
        root.worldbody.add("camera", name=C.TOPDOWN_CAMERA, projection="orthographic",
                           fovy=max(fy, fx / (4 / 3)) * 1.05, pos=[fx / 2, fy / 2, h + 20.0], quat=[1.0, 0.0, 0.0, 0.0])

    @property
    def layout(self) -> Layout:
        return self._layout


class FlatArena(composer.Arena):
    """A floor-only arena (plane ``constants.FLOOR_GEOM`` at z = 0, friction 1), for tests and benchmarks."""

    def _build(self, size_m: float = 50.0, timestep_s: float = PHYSICS_TIMESTEP_S):
        root = self._mjcf_root = new_arena_root("flat", timestep_s)
        root.worldbody.add("light", pos=[0, 0, 5], dir=[0, 0, -1])
        root.worldbody.add("geom", name=C.FLOOR_GEOM, type="plane", size=[size_m, size_m, 0.1],
                           contype=C.ARENA_CONTYPE, conaffinity=C.ARENA_CONAFFINITY, friction=[1.0, 0.005, 0.0001])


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


def obstacle_geom_mask(model: mujoco.MjModel, layout: Layout) -> np.ndarray:
    """Geoms the robot should not touch # [ngeom] bool: solids that block motion, and the ceiling."""
    obstacle = np.zeros(model.ngeom, dtype=bool)
    for s in layout.solids():
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, C.ARENA_PREFIX + s.name)
        if gid < 0:
            raise ValueError(f"the compiled world has no geom for solid {s.name!r}")
        obstacle[gid] = s.blocks_motion or s.kind == "ceiling"
    return obstacle
