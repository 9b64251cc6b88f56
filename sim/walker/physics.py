"""``SpotPhysics``: dm_control's ``mjcf.Physics`` with named getters for the walker, in both base modes.

Controllers, sensors and tasks read the robot through these getters and never index ``qpos``.
Build it from an arena with the walker attached (``SpotPhysics.from_mjcf_model(arena.mjcf_model)``,
as ``sim.env.SeekingEnv`` and ``sim.world.build_physics`` do); names are the walker's scoped
ones (``constants.walker_name``).

Frames: world (x east, y north, z up); torso (x forward, y left, z up); heading (the torso's yaw
only, used for base velocities and commands).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np
from dm_control import mjcf

from sim import constants as C

FOOT_CONTACT_THRESHOLD_N = 1.0  # touch-sensor normal force above which a foot counts as in contact


def _need(model, kind: mujoco.mjtObj, name: str) -> int:
    """Id of the walker's element ``name`` (scoped: ``constants.walker_name``); ValueError if missing."""
    name = C.walker_name(name)
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"model has no {kind.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    return i


class SpotPhysics(mjcf.Physics):
    """Physics of a world holding one Spot-like walker (legged: free joint; planar: x/y/yaw joints)."""

    def _reload_from_data(self, data):
        super()._reload_from_data(data)
        self._index_robot()
        self._steps_per_call = 1
        self._hook: Callable[[SpotPhysics], None] | None = None
        self._hook_period = self._hook_phase = 0  # MuJoCo steps between calls / since the last one

    def batch_steps(self, n: int) -> None:
        """Make each ``step(nstep)`` advance ``n * nstep`` MuJoCo steps, under one invalid-state check
        (``sim.env.SeekingEnv``: one composer substep is ``n`` MuJoCo steps). Raises ValueError for n < 1."""
        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f"batch_steps: n must be an int >= 1, got {n!r}")
        self._steps_per_call = n

    def run_every(self, period_steps: int, hook: Callable[[SpotPhysics], None]) -> None:
        """Call ``hook(self)`` every ``period_steps`` MuJoCo steps inside ``step``, the first time
        before the next step (a base controller's loop); counting starts now. Raises ValueError for
        period_steps < 1 or a legacy-step physics."""
        if not (isinstance(period_steps, int) and period_steps >= 1):
            raise ValueError(f"run_every: period_steps must be an int >= 1, got {period_steps!r}")
        if self.legacy_step:
            raise ValueError("run_every: needs legacy_step=False (plain mj_step calls)")
        self._hook, self._hook_period, self._hook_phase = hook, period_steps, 0

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` calls' worth of MuJoCo steps (see ``batch_steps``), calling the
        ``run_every`` hook on its period; raises ``PhysicsError`` when MuJoCo flags a bad state meanwhile."""
        n = nstep * self._steps_per_call
        if self._hook is None:
            super().step(n)
            return
        m, d, period = self.model.ptr, self._d, self._hook_period
        with self.check_invalid_state():
            while n > 0:
                if self._hook_phase == 0:
                    self._hook(self)
                k = min(n, period - self._hook_phase)
                mujoco.mj_step(m, d, k)
                self._hook_phase = (self._hook_phase + k) % period
                n -= k

    def _index_robot(self) -> None:
        m = self.model.ptr
        # Raw mujoco.MjData: its arrays are cheaper to reach than through dm_control's wrapper.
        self._d = self.data.ptr
        J, B, S, A = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_ACTUATOR
        self._root = _need(m, B, C.ROOT_BODY)
        # The legged walker's free joint sits on its attachment frame, the torso's parent.
        frame = int(m.body_parentid[self._root])
        free = int(m.body_jntadr[frame]) if m.body_jntnum[frame] == 1 else -1
        if free >= 0 and m.jnt_type[free] == mujoco.mjtJoint.mjJNT_FREE:
            self._mode = "legged"
            self._free_qadr = int(m.jnt_qposadr[free])
            self._free_vadr = int(m.jnt_dofadr[free])
        else:
            self._mode = "planar"
            pj = [_need(m, J, n) for n in C.PLANAR_JOINTS]
            self._planar_qadr = np.array([m.jnt_qposadr[j] for j in pj])
            self._planar_vadr = np.array([m.jnt_dofadr[j] for j in pj])
            self._planar_act = np.array([_need(m, A, n) for n in C.PLANAR_ACTUATORS])
        if self._mode == "legged":
            joints = [_need(m, J, n) for n in C.JOINTS]
            self._joint_qadr = np.array([m.jnt_qposadr[j] for j in joints])  # [12]
            self._joint_vadr = np.array([m.jnt_dofadr[j] for j in joints])  # [12]
            self._leg_act = np.array([_need(m, A, n) for n in C.ACTUATORS])  # [12]
        else:  # planar: the legs are welded at home (sim.walker.spot.PlanarSpot)
            self._leg_act = np.zeros(0, dtype=int)
        self._home_legs = self._numeric(C.HOME_LEG_ANGLES_NUMERIC, len(C.JOINTS))  # [12]
        self._home_height_m = float(self._numeric(C.HOME_HEIGHT_NUMERIC, 1)[0])
        self._foot_site = np.array([_need(m, S, n) for n in C.FOOT_SITES])  # [4]
        self._lidar = _need(m, S, C.LIDAR_SITE)
        self._antenna = _need(m, S, C.ANTENNA_SITE)

        def sensor_slice(name):
            i = _need(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
            a = int(m.sensor_adr[i])
            return slice(a, a + int(m.sensor_dim[i]))

        self._gyro = sensor_slice(C.GYRO_SENSOR)
        self._accel = sensor_slice(C.ACCEL_SENSOR)
        self._quat_sensor = sensor_slice(C.ORIENTATION_SENSOR)
        self._touch = np.array([sensor_slice(n).start for n in C.FOOT_TOUCH_SENSORS])  # [4]

    def _numeric(self, name: str, size: int) -> np.ndarray:
        m = self.model.ptr
        k = _need(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
        a, n = int(m.numeric_adr[k]), int(m.numeric_size[k])
        if n != size:
            raise ValueError(f"numeric {name!r} has {n} values, need {size}")
        return np.array(m.numeric_data[a:a + n], dtype=float)

    # --- identification -----------------------------------------------------------------------
    @property
    def base_mode(self) -> str:
        """``"legged"`` (free joint) or ``"planar"`` (slide x, slide y, hinge yaw)."""
        return self._mode

    @property
    def leg_actuator_ids(self) -> np.ndarray:
        """Actuator ids of the 12 leg position actuators [12], order ``constants.ACTUATORS``; [0] in planar mode."""
        return self._leg_act.copy()

    @property
    def planar_actuator_ids(self) -> np.ndarray:
        """Actuator ids of (vel_x, vel_y, vel_yaw) [3]; raises ValueError in legged mode."""
        if self._mode != "planar":
            raise ValueError("planar_actuator_ids: the model is in legged mode")
        return self._planar_act.copy()

    # --- base state -----------------------------------------------------------------------------
    def base_position(self) -> np.ndarray:
        """Torso origin in the world [3] m."""
        d = self._d
        if self._mode == "legged":
            return d.qpos[self._free_qadr:self._free_qadr + 3].copy()
        return d.xpos[self._root].copy()

    def base_rotation(self) -> np.ndarray:
        """Torso-to-world rotation matrix [3, 3]."""
        if self._mode == "legged":
            r = np.empty(9)
            mujoco.mju_quat2Mat(r, self._d.qpos[self._free_qadr + 3:self._free_qadr + 7])
            return r.reshape(3, 3)
        return self._d.xmat[self._root].reshape(3, 3).copy()

    def base_quat(self) -> np.ndarray:
        """Torso orientation, unit quaternion wxyz [4]."""
        if self._mode == "legged":
            q = self._d.qpos[self._free_qadr + 3:self._free_qadr + 7].copy()
            return q / np.linalg.norm(q)
        return self._d.xquat[self._root].copy()

    def base_yaw(self) -> float:
        """Heading [rad] in (-pi, pi]: the torso x axis projected on the floor."""
        if self._mode == "planar":
            yaw = float(self._d.qpos[self._planar_qadr[2]])
            return math.atan2(math.sin(yaw), math.cos(yaw))
        w, x, y, z = self._d.qpos[self._free_qadr + 3:self._free_qadr + 7]
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    def base_pose(self) -> np.ndarray:
        """(x [m], y [m], yaw [rad]) in the world [3]."""
        p = self.base_position()
        return np.array([p[0], p[1], self.base_yaw()])

    def roll_pitch(self) -> np.ndarray:
        """(roll, pitch) [2] rad, ZYX Euler angles of the torso."""
        R = self.base_rotation()
        pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
        roll = math.atan2(R[2, 1], R[2, 2])
        return np.array([roll, pitch])

    def base_velocity(self) -> np.ndarray:
        """Heading-frame (vx [m/s], vy [m/s], yaw rate [rad/s]) [3] of the torso origin."""
        d = self._d
        if self._mode == "legged":
            a = self._free_vadr
            vw = d.qvel[a:a + 3]  # world-frame linear velocity of the free joint
            w_world = self.base_rotation() @ d.qvel[a + 3:a + 6]  # angular velocity is local
            yaw_rate = w_world[2]
        else:
            vw = d.qvel[self._planar_vadr[:2]]
            yaw_rate = d.qvel[self._planar_vadr[2]]
        c, s = math.cos(self.base_yaw()), math.sin(self.base_yaw())
        return np.array([c * vw[0] + s * vw[1], -s * vw[0] + c * vw[1], float(yaw_rate)])

    def gait_state(self) -> tuple[np.ndarray, tuple[float, float], np.ndarray]:
        """What the trot reads each tick, with one rotation: (base_velocity [3], (roll, pitch), up_in_body [3])."""
        R = self.base_rotation()
        d = self._d
        if self._mode == "legged":
            a = self._free_vadr
            vw = d.qvel[a:a + 3]
            yaw_rate = float(R[2] @ d.qvel[a + 3:a + 6])
        else:
            vw = d.qvel[self._planar_vadr[:2]]
            yaw_rate = float(d.qvel[self._planar_vadr[2]])
        yaw = math.atan2(R[1, 0], R[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        v = np.array([c * vw[0] + s * vw[1], -s * vw[0] + c * vw[1], yaw_rate])
        r20 = max(-1.0, min(1.0, float(R[2, 0])))
        return v, (math.atan2(R[2, 1], R[2, 2]), -math.asin(r20)), R[2].copy()

    def torso_height(self) -> float:
        """Torso origin height above z = 0 [m]."""
        return float(self.base_position()[2])

    def torso_tilt_rad(self) -> float:
        """Angle between the torso z axis and the world vertical [rad]."""
        R = self.base_rotation()
        return math.acos(max(-1.0, min(1.0, R[2, 2])))

    def up_in_body(self) -> np.ndarray:
        """World "up" unit vector expressed in the torso frame [3]."""
        return self.base_rotation()[2].copy()

    # --- legs ------------------------------------------------------------------------------------
    def joint_angles(self) -> np.ndarray:
        """Leg joint angles [12] rad, order ``constants.JOINTS`` (planar: the welded home angles)."""
        if self._mode == "planar":
            return self._home_legs.copy()
        return self._d.qpos[self._joint_qadr].copy()

    def joint_velocities(self) -> np.ndarray:
        """Leg joint velocities [12] rad/s, order ``constants.JOINTS`` (planar: zeros)."""
        if self._mode == "planar":
            return np.zeros(len(C.JOINTS))
        return self._d.qvel[self._joint_vadr].copy()

    def foot_positions(self) -> np.ndarray:
        """Foot centres in the world [4, 3] m (as of the last kinematics pass)."""
        return self._d.site_xpos[self._foot_site].copy()

    def foot_contacts(self) -> np.ndarray:
        """Per-foot contact flags [4] bool (touch force above ``FOOT_CONTACT_THRESHOLD_N``); all False in planar mode."""
        return self._d.sensordata[self._touch] > FOOT_CONTACT_THRESHOLD_N

    # --- sensors and sites -------------------------------------------------------------------------
    def imu_gyro(self) -> np.ndarray:
        """Gyro reading, torso frame [3] rad/s."""
        return self._d.sensordata[self._gyro].copy()

    def imu_accel(self) -> np.ndarray:
        """Accelerometer reading (specific force), torso frame [3] m/s^2."""
        return self._d.sensordata[self._accel].copy()

    def imu_quat(self) -> np.ndarray:
        """IMU orientation sensor, wxyz [4]."""
        return self._d.sensordata[self._quat_sensor].copy()

    def antenna_position(self) -> np.ndarray:
        """Radio antenna site in the world [3] m."""
        return self._d.site_xpos[self._antenna].copy()

    def lidar_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Lidar site (position [3] m, rotation [3, 3] site-to-world)."""
        return self._d.site_xpos[self._lidar].copy(), self._d.site_xmat[self._lidar].reshape(3, 3).copy()

    @property
    def root_body_id(self) -> int:
        """MuJoCo id of the torso body."""
        return int(self._root)

    # --- state helpers ---------------------------------------------------------------------------
    def fallen(self, min_height_m: float, max_tilt_rad: float) -> bool:
        """True when the torso is below ``min_height_m`` [m] or tilted beyond ``max_tilt_rad`` [rad]."""
        return self.torso_height() < min_height_m or self.torso_tilt_rad() > max_tilt_rad

    def reset_home(self, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0) -> None:
        """Reset the state and stand at home at (x [m], y [m], yaw [rad]), still; runs mj_forward.

        Raises ValueError for a non-finite pose value (state unchanged).
        """
        for name, v in (("x_m", x_m), ("y_m", y_m), ("yaw_rad", yaw_rad)):
            if not math.isfinite(v):
                raise ValueError(f"reset_home: {name} must be finite, got {v!r}")
        m, d = self.model.ptr, self.data.ptr
        mujoco.mj_resetData(m, d)
        if self._mode == "legged":
            self.place_base([x_m, y_m, self._home_height_m], [math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])
            d.qpos[self._joint_qadr] = self._home_legs
            d.ctrl[self._leg_act] = self._home_legs
        else:
            d.qpos[self._planar_qadr] = (x_m, y_m, yaw_rad)
        mujoco.mj_forward(m, d)

    def place_base(self, position_m, quat_wxyz) -> None:
        """Set the legged torso's position [3] m and orientation (wxyz [4]); no kinematics pass.

        Raises ValueError in planar mode.
        """
        if self._mode != "legged":
            raise ValueError("place_base: the model is in planar mode")
        a = self._free_qadr
        self._d.qpos[a:a + 3] = position_m
        self._d.qpos[a + 3:a + 7] = quat_wxyz
