"""The Spot-like walker: configuration, MjSpec construction (legged or planar base), controllers.

- ``RobotConfig``: base mode, velocity limits, gait, planar gains, fall thresholds.
- ``robot_spec(config)``: the walker as an ``mujoco.MjSpec`` (no floor);
  ``attach_robot(arena_spec, config, start_pose)`` puts it into an arena spec;
  ``flat_ground_spec()`` is a floor-only arena for tests and benchmarks.
- ``BaseController`` protocol with ``LeggedController`` (trot, ``sim.gait``) and
  ``PlanarController`` (velocity actuators); ``make_controller(config)``.

Controllers take body-frame commands ``[vx m/s, vy m/s, yaw_rate rad/s]``, clip them to the
limits and write ``physics.data.ctrl``; the caller steps physics between ``apply`` calls, every
``control_period_s``.
"""

from __future__ import annotations

import math
import warnings
from typing import Literal, Protocol, runtime_checkable

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from models import SPOT_XML
from sim import constants as C
from sim.gait import GaitConfig, LegGeometry, TrotGait
from sim.physics import SpotPhysics

SPOT_MAX_SPEED_M_S = 1.6  # Boston Dynamics spec sheet
LEGGED_TIMESTEP_S = 0.002  # physics step the trot's foot contacts are stable at [s]


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class VelocityLimits(_Frozen):
    """Body-frame command limits; ``clip`` maps a command into them."""

    forward_m_s: float = Field(1.0, gt=0.0, le=SPOT_MAX_SPEED_M_S, description="max forward speed [m/s]")
    backward_m_s: float = Field(0.5, gt=0.0, le=SPOT_MAX_SPEED_M_S, description="max backward speed [m/s]")
    lateral_m_s: float = Field(0.4, gt=0.0, le=SPOT_MAX_SPEED_M_S, description="max sideways speed [m/s]")
    yaw_rad_s: float = Field(0.8, gt=0.0, le=2.0, description="max yaw rate [rad/s]")

    def clip(self, command) -> tuple[np.ndarray, bool]:
        """Clip ``command`` [3] (vx, vy, yaw rate) to the limits: (clipped [3], was_clipped).

        Raises ValueError for a wrong shape or a non-finite value.
        """
        cmd = np.asarray(command, dtype=float)
        if cmd.shape != (3,):
            raise ValueError(f"command must have shape (3,) (vx, vy, yaw_rate), got shape {cmd.shape}")
        vx, vy, wz = cmd.tolist()
        if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(wz)):
            raise ValueError(f"command must be finite, got {[vx, vy, wz]}")
        out = (min(max(vx, -self.backward_m_s), self.forward_m_s), min(max(vy, -self.lateral_m_s), self.lateral_m_s),
               min(max(wz, -self.yaw_rad_s), self.yaw_rad_s))
        return np.array(out), out != (vx, vy, wz)


class PlanarConfig(_Frozen):
    """Gains of the planar base's velocity actuators (world-frame x, y and yaw)."""

    linear_kv: float = Field(1000.0, gt=0.0, description="velocity gain of the x/y actuators [N s/m]")
    linear_force_n: float = Field(1500.0, gt=0.0, description="force limit of the x/y actuators [N]")
    yaw_kv: float = Field(200.0, gt=0.0, description="velocity gain of the yaw actuator [N m s/rad]")
    yaw_torque_n_m: float = Field(300.0, gt=0.0, description="torque limit of the yaw actuator [N m]")
    linear_accel_m_s2: float = Field(1.5, gt=0.0, description="command ramp for vx and vy [m/s^2]")
    yaw_accel_rad_s2: float = Field(3.0, gt=0.0, description="command ramp for the yaw rate [rad/s^2]")
    # Without leg contacts the stiff part is the implicit velocity actuator and the box contacts
    # (solref time constant 0.02 s), stable up to 0.01 s; 0.005 s keeps wall contacts crisp.
    timestep_s: float = Field(0.005, gt=0.0, le=0.01, description="default physics step of the planar base [s]")


class RobotConfig(_Frozen):
    """Everything about the walker a scenario can set."""

    base: Literal["legged", "planar"] = Field(
        "legged", description="legged: free joint and trot gait; planar: x/y/yaw joints on velocity actuators"
    )
    limits: VelocityLimits = Field(default_factory=VelocityLimits, description="body-frame command limits")
    gait: GaitConfig = Field(default_factory=GaitConfig, description="trot gait parameters (legged base)")
    planar: PlanarConfig = Field(default_factory=PlanarConfig, description="planar base actuator gains")
    control_rate_hz: float = Field(50.0, ge=10.0, le=500.0, description="base controller rate [Hz]")
    fall_min_height_m: float = Field(0.25, gt=0.0, description="the robot has fallen when the torso is lower [m]")
    fall_max_tilt_rad: float = Field(0.8, gt=0.0, le=math.pi, description="... or tilted more than this [rad]")
    clearance_radius_m: float = Field(0.6, gt=0.0, description="disc that must be free at the start pose [m]")

    @model_validator(mode="after")
    def _check_height(self) -> RobotConfig:
        if self.fall_min_height_m >= self.gait.standing_height_m:
            raise ValueError(
                f"fall_min_height_m ({self.fall_min_height_m}) must be below gait.standing_height_m "
                f"({self.gait.standing_height_m})"
            )
        return self

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def default_timestep_s(self) -> float:
        """Physics step for this base when the environment does not set one [s]."""
        return LEGGED_TIMESTEP_S if self.base == "legged" else self.planar.timestep_s


# --- model construction ----------------------------------------------------------------------------


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def robot_spec(config: RobotConfig | None = None, start_pose_xy_yaw=(0.0, 0.0, 0.0)) -> mujoco.MjSpec:
    """The walker alone as an ``MjSpec`` (no floor), its ``home`` keyframe at ``start_pose_xy_yaw``.

    Legged: free joint ``constants.FREE_JOINT``. Planar: slide x, slide y, hinge yaw joints
    (``constants.PLANAR_JOINTS``) with velocity actuators (``constants.PLANAR_ACTUATORS``), the
    torso at standing height, the legs welded at their home angles (no leg joints or actuators;
    the angles are kept in the numeric ``constants.PLANAR_LEG_ANGLES_NUMERIC``) and the feet not
    colliding (the torso and the bumper still do). Raises ValueError for a non-finite pose.
    """
    config = config or RobotConfig()
    x, y, yaw = _check_pose(start_pose_xy_yaw)
    spec = mujoco.MjSpec.from_file(str(SPOT_XML))
    body = spec.body(C.ROOT_BODY)
    key = spec.key(C.HOME_KEYFRAME)
    key_qpos = [float(v) for v in key.qpos]
    legs_q = key_qpos[7:]
    legs_ctrl = [float(v) for v in key.ctrl]
    h = key_qpos[2]
    if config.base == "legged":
        body.pos = [x, y, h]
        body.quat = _yaw_quat(yaw)
        key.qpos = [x, y, h, *_yaw_quat(yaw), *legs_q]
        key.ctrl = legs_ctrl
        return spec
    _bake_home_legs(spec)
    spec.delete(spec.joint(C.FREE_JOINT))
    body.pos = [0.0, 0.0, config.gait.standing_height_m]
    body.quat = [1.0, 0.0, 0.0, 0.0]
    axes = ([1, 0, 0], [0, 1, 0], [0, 0, 1])
    types = (mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE)
    # The torso has no other joint, so these are the whole of qpos (x, y, yaw).
    for name, ax, jt in zip(C.PLANAR_JOINTS, axes, types, strict=True):
        body.add_joint(name=name, type=jt, axis=ax)
    pc = config.planar
    gains = ((pc.linear_kv, pc.linear_force_n), (pc.linear_kv, pc.linear_force_n), (pc.yaw_kv, pc.yaw_torque_n_m))
    for aname, jname, (kv, fmax) in zip(C.PLANAR_ACTUATORS, C.PLANAR_JOINTS, gains, strict=True):
        a = spec.add_actuator(name=aname, target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_velocity(kv=kv)
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-fmax, fmax]
    for g in C.FOOT_GEOMS:
        spec.geom(g).contype = 0
        spec.geom(g).conaffinity = 0
    spec.add_numeric(name=C.PLANAR_LEG_ANGLES_NUMERIC, data=legs_q, size=len(legs_q))
    key.qpos = [x, y, yaw]
    key.ctrl = [0.0, 0.0, 0.0]
    return spec


def _bake_home_legs(spec: mujoco.MjSpec) -> None:
    """Weld the legs of ``spec`` (the walker as loaded) at their ``home`` angles: each leg body
    gets its home pose relative to its parent, the 12 leg joints and actuators are deleted.

    The planar base carries the body, so leg dofs only cost simulation time.
    """
    m = mujoco.MjModel.from_xml_path(str(SPOT_XML))  # compiling ``spec`` itself would spoil its attach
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
        spec.body(name).pos = (rot_p.T @ (d.xpos[b] - d.xpos[p])).tolist()
        spec.body(name).quat = q_rel.tolist()
    for j in C.JOINTS:
        spec.delete(spec.joint(j))
    for a in C.ACTUATORS:
        spec.delete(spec.actuator(a))


def _check_pose(pose) -> tuple[float, float, float]:
    try:
        x, y, yaw = (float(v) for v in pose)
    except (TypeError, ValueError):
        raise ValueError(f"start_pose_xy_yaw must be (x_m, y_m, yaw_rad), got {pose!r}") from None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise ValueError(f"start_pose_xy_yaw must be finite, got {pose!r}")
    return x, y, yaw


def attach_robot(arena_spec: mujoco.MjSpec, config: RobotConfig | None, start_pose_xy_yaw) -> mujoco.MjSpec:
    """Attach the walker to ``arena_spec``'s world body at (x [m], y [m], yaw [rad]); returns the arena spec.

    The ``home`` keyframe of the result holds the robot at the start pose, standing.
    """
    config = config or RobotConfig()
    robot = robot_spec(config, start_pose_xy_yaw)
    robot.option.timestep = arena_spec.option.timestep  # the arena's step wins; say so without a warning
    frame = arena_spec.worldbody.add_frame()
    arena_spec.attach(robot, frame=frame, prefix="")
    return arena_spec


def flat_ground_spec(size_m: float = 50.0, timestep_s: float = LEGGED_TIMESTEP_S) -> mujoco.MjSpec:
    """A floor-only arena (plane ``constants.FLOOR_GEOM`` at z = 0, friction 1), for tests and benchmarks."""
    spec = mujoco.MjSpec()
    spec.option.timestep = timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_light(pos=[0, 0, 5], dir=[0, 0, -1])
    g = spec.worldbody.add_geom(name=C.FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[size_m, size_m, 0.1])
    g.contype, g.conaffinity = C.ARENA_CONTYPE, C.ARENA_CONAFFINITY
    g.friction = [1.0, 0.005, 0.0001]
    return spec


def build_physics(arena_spec: mujoco.MjSpec | None, config: RobotConfig | None = None,
                  start_pose_xy_yaw=(0.0, 0.0, 0.0)) -> SpotPhysics:
    """Compile ``arena_spec`` (default: ``flat_ground_spec`` at ``config.default_timestep_s``) with the
    walker and reset it to home."""
    config = config or RobotConfig()
    if arena_spec is None:
        arena_spec = flat_ground_spec(timestep_s=config.default_timestep_s)
    spec = attach_robot(arena_spec, config, start_pose_xy_yaw)
    with warnings.catch_warnings():  # the robot is attached without a name prefix on purpose
        warnings.filterwarnings("ignore", message=".*empty prefix.*")
        physics = SpotPhysics.from_model(spec.compile())
    physics.reset_home()
    return physics


# --- controllers -------------------------------------------------------------------------------------


@runtime_checkable
class BaseController(Protocol):
    """Turns a body-frame velocity command into actuator controls, once per ``control_period_s``."""

    control_period_s: float
    clipped_count: int  # number of apply() calls whose command was clipped to the limits

    def reset(self, physics: SpotPhysics) -> None:
        """Forget ramps and gait state; the robot is standing at home."""

    def apply(self, physics: SpotPhysics, command_body) -> np.ndarray:
        """Clip ``command_body`` [3], write ``physics.data.ctrl``; returns the clipped command [3].

        Raises ValueError for a non-finite or malformed command (ctrl unchanged).
        """


class LeggedController:
    """Trot gait (``sim.gait.TrotGait``) on the legged base."""

    def __init__(self, config: RobotConfig):
        if config.base != "legged":
            raise ValueError(f"LeggedController needs config.base == 'legged', got {config.base!r}")
        self.config = config
        self.control_period_s = config.control_period_s
        self.clipped_count = 0
        self._gait: TrotGait | None = None
        self._model_ptr = None

    @property
    def gait(self) -> TrotGait:
        if self._gait is None:
            raise RuntimeError("LeggedController: call reset(physics) first")
        return self._gait

    def reset(self, physics: SpotPhysics) -> None:
        if physics.base_mode != "legged":
            raise ValueError("LeggedController.reset: physics is in planar mode")
        model = physics.model.ptr
        if self._gait is None or self._model_ptr is not model:
            self._gait = TrotGait(self.config.gait, LegGeometry.from_model(model))
            self._act = physics.leg_actuator_ids
            self._model_ptr = model
        self._gait.reset()
        self.clipped_count = 0

    def apply(self, physics: SpotPhysics, command_body) -> np.ndarray:
        cmd, clipped = self.config.limits.clip(command_body)
        gait = self.gait
        self.clipped_count += int(clipped)
        v, roll_pitch, up = physics.gait_state()
        targets = gait.update(self.control_period_s, self._envelope(cmd), v, roll_pitch, up)
        physics.data.ptr.ctrl[self._act] = targets
        return cmd


    def _envelope(self, cmd: np.ndarray) -> np.ndarray:
        """Scale a within-limits command into the gait's combined envelope (single axes untouched)."""
        k = self.config.gait.combined_command_limit
        if k <= 0.0:
            return cmd
        lim = self.config.limits
        vx_max = lim.forward_m_s if cmd[0] >= 0 else lim.backward_m_s
        n = math.sqrt((cmd[0] / vx_max) ** 2 + (cmd[1] / lim.lateral_m_s) ** 2 + (cmd[2] / lim.yaw_rad_s) ** 2)
        return cmd * (k / n) if n > k else cmd


class PlanarController:
    """World-frame velocity actuators from the ramped body-frame command (the legs are welded)."""

    def __init__(self, config: RobotConfig):
        if config.base != "planar":
            raise ValueError(f"PlanarController needs config.base == 'planar', got {config.base!r}")
        self.config = config
        self.control_period_s = config.control_period_s
        self.clipped_count = 0
        self._cmd = np.zeros(3)
        self._act = None

    def reset(self, physics: SpotPhysics) -> None:
        if physics.base_mode != "planar":
            raise ValueError("PlanarController.reset: physics is in legged mode")
        self._act = physics.planar_actuator_ids
        m = physics.model.ptr
        self._cmd[:] = 0.0
        self.clipped_count = 0
        # Heading lead: the world-frame velocity is held for a control period and the actuator
        # lags by mass / kv, so rotate the command by the yaw expected over that delay.
        mass = float(m.body_subtreemass[physics.root_body_id])
        self._lead_s = self.control_period_s / 2 + mass / self.config.planar.linear_kv

    def apply(self, physics: SpotPhysics, command_body) -> np.ndarray:
        cmd, clipped = self.config.limits.clip(command_body)
        if self._act is None:
            raise RuntimeError("PlanarController: call reset(physics) first")
        self.clipped_count += int(clipped)
        pc = self.config.planar
        dt = self.control_period_s
        a = np.array([pc.linear_accel_m_s2, pc.linear_accel_m_s2, pc.yaw_accel_rad_s2]) * dt
        self._cmd += np.clip(cmd - self._cmd, -a, a)
        vx, vy, wz = self._cmd
        yaw = physics.base_yaw() + wz * self._lead_s
        c, s = math.cos(yaw), math.sin(yaw)
        ctrl = physics.data.ptr.ctrl
        ctrl[self._act] = (c * vx - s * vy, s * vx + c * vy, wz)
        return cmd


def make_controller(config: RobotConfig | None = None) -> LeggedController | PlanarController:
    """The controller for ``config.base``; call its ``reset(physics)`` before ``apply``."""
    config = config or RobotConfig()
    return LeggedController(config) if config.base == "legged" else PlanarController(config)
