"""The Spot-like walker as dm_control composer entities: ``LeggedSpot`` and ``PlanarSpot``.

Both load ``models/spot.xml`` into PyMJCF (names as in ``sim.constants``; attached to an arena
they read ``constants.walker_name(name)``), drop its keyframe in favour of the numerics
``constants.HOME_LEG_ANGLES_NUMERIC`` / ``HOME_HEIGHT_NUMERIC`` (an attached model has no
keyframes of its own) and leave the physics step to the arena. A walker takes body-frame
velocity commands ``[vx m/s, vy m/s, yaw_rate rad/s]`` through ``apply_action`` every
``control_period_s``; its base controller (``sim.walker.controllers``) writes the actuators.

- ``LeggedSpot``: the torso on a free joint (added on the attachment frame, as composer's
  ``Arena.add_free_entity`` does), 12 position-controlled leg joints, the trot gait.
- ``PlanarSpot``: slide x, slide y, hinge yaw joints on the torso (``constants.PLANAR_JOINTS``)
  with velocity actuators (``constants.PLANAR_ACTUATORS``) at standing height; the legs welded at
  their home angles (no leg dofs: a sweep pays only for the body's collisions) and the feet not
  colliding (the torso and the bumper still do).
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import composer, mjcf

from models import SPOT_XML
from sim import constants as C
from sim.walker.config import RobotConfig
from sim.walker.controllers import LeggedController, PlanarController
from sim.walker.physics import SpotPhysics


def _home_from_keyframe(root: mjcf.RootElement) -> tuple[float, np.ndarray]:
    """(torso height [m], leg angles [12]) of the ``home`` keyframe, which is then removed."""
    key = root.find("key", C.HOME_KEYFRAME)
    qpos = np.asarray(key.qpos, dtype=float)  # [19]: free joint (7), legs (12)
    key.remove()
    return float(qpos[2]), qpos[7:].copy()


class SpotWalker(composer.Entity):
    """Common part of the two walkers: the MJCF, the home posture, the controller hook."""

    def _build(self, config: RobotConfig | None = None):
        self._config = config or RobotConfig()
        root = mjcf.from_path(str(SPOT_XML))
        root.model = C.WALKER_MODEL
        root.option.timestep = None  # the arena's step and integrator win
        root.option.integrator = None
        height_m, legs = _home_from_keyframe(root)
        root.find("joint", C.FREE_JOINT).remove()
        self._mjcf_root = root
        self._shape(root, height_m, legs)
        root.custom.add("numeric", name=C.HOME_LEG_ANGLES_NUMERIC, data=legs.tolist(), size=len(legs))
        root.custom.add("numeric", name=C.HOME_HEIGHT_NUMERIC, data=[self._home_height_m(height_m)], size=1)
        self._controller = self._make_controller(self._config)

    def _shape(self, root: mjcf.RootElement, height_m: float, legs: np.ndarray) -> None:
        """Base-specific edits of the loaded MJCF."""
        raise NotImplementedError

    def _home_height_m(self, keyframe_height_m: float) -> float:
        raise NotImplementedError

    def _make_controller(self, config: RobotConfig):
        raise NotImplementedError

    def attach_to(self, arena: composer.Arena) -> mjcf.Element:
        """Attach this walker to ``arena``; returns the attachment frame."""
        raise NotImplementedError

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

    @property
    def config(self) -> RobotConfig:
        return self._config

    @property
    def control_period_s(self) -> float:
        """Period of ``apply_action`` [s] (the base controller's rate)."""
        return self._controller.control_period_s

    @property
    def clipped_count(self) -> int:
        """``apply_action`` calls since the last ``reset_controller`` whose command was clipped."""
        return self._controller.clipped_count

    def reset_controller(self, physics: SpotPhysics) -> None:
        """Forget ramps and gait state; the robot is standing at home."""
        self._controller.reset(physics)

    def apply_action(self, physics: SpotPhysics, command_body) -> np.ndarray:
        """Clip ``command_body`` [3] to the limits and write the actuators; returns the clipped command [3].

        Raises ValueError for a non-finite or malformed command (controls unchanged).
        """
        return self._controller.apply(physics, command_body)


class LeggedSpot(SpotWalker):
    """The walker on its legs: free torso, trot gait on 12 position actuators."""

    def _shape(self, root, height_m, legs):
        # The free joint sits on the attachment frame: the torso coincides with it.
        root.find("body", C.ROOT_BODY).pos = [0.0, 0.0, 0.0]

    def _home_height_m(self, keyframe_height_m):
        return keyframe_height_m

    def _make_controller(self, config):
        return LeggedController(config)

    def attach_to(self, arena):
        frame = arena.attach(self)
        frame.add("freejoint", name=C.FREE_JOINT)
        return frame


class PlanarSpot(SpotWalker):
    """The walker carried by x/y/yaw velocity actuators, its legs welded at home."""

    def _shape(self, root, height_m, legs):
        torso = root.find("body", C.ROOT_BODY)
        torso.pos = [0.0, 0.0, self._config.gait.standing_height_m]
        _weld_home_legs(root)
        # The torso has no other joint, so these are the whole of qpos (x, y, yaw).
        for name, axis, kind in zip(C.PLANAR_JOINTS, ([1, 0, 0], [0, 1, 0], [0, 0, 1]),
                                    ("slide", "slide", "hinge"), strict=True):
            torso.add("joint", name=name, type=kind, axis=axis)
        pc = self._config.planar
        gains = ((pc.linear_kv, pc.linear_force_n), (pc.linear_kv, pc.linear_force_n), (pc.yaw_kv, pc.yaw_torque_n_m))
        for aname, jname, (kv, fmax) in zip(C.PLANAR_ACTUATORS, C.PLANAR_JOINTS, gains, strict=True):
            root.actuator.add("velocity", name=aname, joint=jname, kv=kv, forcelimited=True, forcerange=[-fmax, fmax])
        for g in C.FOOT_GEOMS:
            foot = root.find("geom", g)
            foot.contype, foot.conaffinity = 0, 0

    def _home_height_m(self, keyframe_height_m):
        return self._config.gait.standing_height_m

    def _make_controller(self, config):
        return PlanarController(config)

    def attach_to(self, arena):
        return arena.attach(self)


def _weld_home_legs(root: mjcf.RootElement) -> None:
    """Give each leg body of ``root`` its ``home`` pose relative to its parent, and delete the 12
    leg joints and their actuators."""
    m = mujoco.MjModel.from_xml_path(str(SPOT_XML))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, C.HOME_KEYFRAME))
    mujoco.mj_kinematics(m, d)
    for name in (*C.HIP_BODIES, *C.THIGH_BODIES, *C.SHANK_BODIES):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        p = int(m.body_parentid[b])
        rot_p = d.xmat[p].reshape(3, 3)
        q_inv, q_rel = np.empty(4), np.empty(4)
        mujoco.mju_negQuat(q_inv, d.xquat[p])
        mujoco.mju_mulQuat(q_rel, q_inv, d.xquat[b])
        body = root.find("body", name)
        body.pos = (rot_p.T @ (d.xpos[b] - d.xpos[p])).tolist()
        body.quat = q_rel.tolist()
    for name in C.ACTUATORS:
        root.find("actuator", name).remove()
    for name in C.JOINTS:
        root.find("joint", name).remove()


def make_walker(config: RobotConfig | None = None) -> SpotWalker:
    """The walker for ``config.base``: ``LeggedSpot`` or ``PlanarSpot``."""
    config = config or RobotConfig()
    return LeggedSpot(config) if config.base == "legged" else PlanarSpot(config)
