"""Trot gait for the Spot-like walker: leg kinematics (analytic IK/FK/Jacobian) and a Raibert trot.

No learned weights. The gait works in the torso frame (x forward, y left, z up) and produces
12 joint position targets (order ``constants.JOINTS``) for the model's position actuators.
Gait state is kept per leg (order ``constants.LEGS``) and updated, with the IK and Jacobian,
by the compiled tick of ``sim.walker.trot_kernel``.

Leg model (per leg, in the hip frame: origin at the hx joint, axes of the torso):
``p = Rx(q_hx) @ (x', d, z')`` with ``x' = -l1 sin(q_hy) - l2 sin(q_hy + q_kn)``,
``z' = -l1 cos(q_hy) - l2 cos(q_hy + q_kn)``; ``d`` is the signed lateral offset of the hy
joint (+ for left legs). ``q_hy > 0`` swings the thigh back, ``q_kn < 0`` bends the knee back.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sim import constants as C
from sim.walker import trot_kernel as K
from sim.walker.trot_kernel import ik_leg, jacobian_leg, trot_update

GRAVITY_M_S2 = 9.81


class GaitConfig(BaseModel):
    """Trot gait parameters. Defaults: a trot setting measured on a similar Spot-like MJCF (period 0.5 s, duty 0.5, kp 400, kv about 5, gravity feed-forward, Raibert landing gain about sqrt(h/g)) retuned on this model
    for random-command robustness (duty 0.6, attitude gain 1, step clip 0.3 m, reach 0.78, yaw-rate
    landing term, small clamped velocity and yaw-rate integrals, combined-command envelope, ramps
    1 m/s^2 and 2 rad/s^2); the
    model's hip actuators allow 60 N m."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    period_s: float = Field(0.5, gt=0.1, le=2.0, description="full gait cycle period [s]")
    duty: float = Field(0.6, ge=0.4, lt=0.9, description="fraction of the cycle a foot is in stance")
    clearance_m: float = Field(0.10, ge=0.0, le=0.25, description="swing foot lift height [m]")
    swing_reach_fraction: float = Field(
        0.78, gt=0.3, le=1.0, description="fraction of swing at which the foot reaches its horizontal target"
    )
    standing_height_m: float = Field(0.48, ge=0.35, le=0.6, description="commanded torso height above the floor [m]")
    raibert_gain_s: float = Field(
        0.25, ge=0.0, le=0.6, description="landing-point velocity-error gain k in k (v_meas - v_cmd) [s]"
    )
    raibert_yaw_gain_s: float = Field(
        0.15, ge=0.0, le=0.6, description="landing-point gain on the yaw-rate error, times the hip lever [s]"
    )
    max_step_offset_m: float = Field(
        0.30, gt=0.0, le=0.4, description="clip of the landing point's offset from the nominal foot [m]"
    )
    velocity_filter_tau_s: float = Field(0.05, ge=0.0, le=0.5, description="low-pass time constant of measured velocity [s]")
    linear_accel_m_s2: float = Field(1.0, gt=0.0, description="command ramp for vx and vy [m/s^2]")
    yaw_accel_rad_s2: float = Field(2.0, gt=0.0, description="command ramp for the yaw rate [rad/s^2]")
    attitude_gain: float = Field(
        1.0, ge=0.0, le=2.0, description="leg-length correction per rad of roll/pitch, times the foot's lever [-]"
    )
    gravity_feedforward: bool = Field(True, description="add -J^T F / kp to stance legs (F = m g shared by the stance legs)")
    com_centering: float = Field(
        1.0, ge=0.0, le=2.0, description="fraction of the centre of mass's x offset by which the nominal feet shift [-]"
    )
    velocity_integral_gain: float = Field(
        0.5, ge=0.0, le=5.0, description="integral gain on the (ramped command - measured) velocity, added to the stance feet speed [1/s]"
    )
    velocity_integral_max_m_s: float = Field(0.1, ge=0.0, le=0.5, description="clamp of the integral correction [m/s]")
    yaw_integral_gain: float = Field(
        1.0, ge=0.0, le=5.0, description="integral gain on the yaw-rate error, added to the stance feet rotation [1/s]"
    )
    yaw_integral_max_rad_s: float = Field(0.2, ge=0.0, le=0.5, description="clamp of the yaw integral correction [rad/s]")
    max_velocity_error_m_s: float = Field(
        0.4, gt=0.0, description="the ramped command is kept within this of the measured velocity (stall guard) [m/s]"
    )
    combined_command_limit: float = Field(
        1.0, ge=0.0, le=3.0,
        description="scale commands whose normalised norm sqrt((vx/vx_max)^2 + (vy/vy_max)^2 + (w/w_max)^2) "
        "exceeds this (0 disables): fast crab-and-turn combinations are where the trot falls [-]",
    )
    stop_speed_m_s: float = Field(
        0.02, ge=0.0, description="below this ramped command (and |yaw| below this in rad/s) the trot stops at the next stance switch"
    )


@dataclass(frozen=True)
class LegGeometry:
    """Kinematic constants of the four legs, read from a compiled model (so IK matches the MJCF)."""

    hip_offset_m: np.ndarray  # [4, 3] hx joint origin in the torso frame
    lateral_m: np.ndarray  # [4] signed offset d of the hy joint along y (+ left)
    thigh_m: float  # l1
    shank_m: float  # l2 (hy-to-foot-centre along the shank)
    foot_radius_m: float
    kp: np.ndarray  # [12] position gains of the leg actuators
    total_mass_kg: float
    com_offset_m: np.ndarray  # [3] whole-robot centre of mass in the torso frame, home pose

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> LegGeometry:
        """Read hip offsets, link lengths, foot radius and gains; raises ValueError if a name is missing."""

        def _id(kind, name):
            i = mujoco.mj_name2id(model, kind, name)
            if i < 0:
                raise ValueError(f"model has no {kind.name} named {name!r}")
            return i

        B = mujoco.mjtObj.mjOBJ_BODY
        hip = np.array([model.body_pos[_id(B, n)] for n in C.HIP_BODIES])  # [4, 3]
        thigh = np.array([model.body_pos[_id(B, n)] for n in C.THIGH_BODIES])  # [4, 3]
        shank = np.array([model.body_pos[_id(B, n)] for n in C.SHANK_BODIES])  # [4, 3]
        foot_site = np.array([model.site_pos[_id(mujoco.mjtObj.mjOBJ_SITE, n)] for n in C.FOOT_SITES])
        foot_geom = _id(mujoco.mjtObj.mjOBJ_GEOM, C.FOOT_GEOMS[0])
        act = [_id(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in C.ACTUATORS]
        root = _id(B, C.ROOT_BODY)
        # The legs put the centre of mass behind the torso origin; the gait centres the feet on it.
        data = mujoco.MjData(model)
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, C.HOME_KEYFRAME)
        if key >= 0:
            mujoco.mj_resetDataKeyframe(model, data, key)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        com_body = data.xmat[root].reshape(3, 3).T @ (data.subtree_com[root] - data.xpos[root])
        return cls(
            hip_offset_m=hip,
            lateral_m=thigh[:, 1].copy(),
            thigh_m=float(-shank[0, 2]),
            shank_m=float(-foot_site[0, 2]),
            foot_radius_m=float(model.geom_size[foot_geom, 0]),
            kp=np.array([model.actuator_gainprm[a, 0] for a in act]),
            total_mass_kg=float(model.body_subtreemass[root]),
            com_offset_m=com_body,
        )


def leg_fk(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Foot centres in the torso frame [4, 3] from joint angles ``q`` [4, 3] (hx, hy, kn) [rad]."""
    l1, l2 = geom.thigh_m, geom.shank_m
    q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2]
    xp = -l1 * np.sin(q2) - l2 * np.sin(q2 + q3)
    zp = -l1 * np.cos(q2) - l2 * np.cos(q2 + q3)
    d = geom.lateral_m
    c1, s1 = np.cos(q1), np.sin(q1)
    return geom.hip_offset_m + np.stack([xp, d * c1 - zp * s1, d * s1 + zp * c1], axis=1)


def leg_ik(geom: LegGeometry, foot_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles [4, 3] placing the foot centres at ``foot_m`` [4, 3] (torso frame).

    Knee-backward branch. Unreachable targets are clamped to the workspace boundary (the
    second return value [4] bool flags them) rather than producing NaN.
    """
    l1, l2 = geom.thigh_m, geom.shank_m
    rows = [ik_leg(l1, l2, *h, d, *f)
            for h, d, f in zip(geom.hip_offset_m.tolist(), geom.lateral_m.tolist(), np.asarray(foot_m).tolist(), strict=True)]
    return np.array([r[:3] for r in rows]), np.array([r[3] for r in rows], dtype=bool)


def leg_jacobian(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """d(foot position, torso frame)/d(hx, hy, kn): [4, 3 (xyz), 3 (joints)]."""
    out = np.empty((4, 3, 3))
    for i, (d, qq) in enumerate(zip(geom.lateral_m.tolist(), np.asarray(q, dtype=float).tolist(), strict=True)):
        jacobian_leg(geom.thigh_m, geom.shank_m, d, *qq, out[i])
    return out


# Diagonal pairs (fl, hr) and (fr, hl) half a cycle apart.
_LEG_PHASE_OFFSET = np.array([0.0, 0.5, 0.5, 0.0])  # [4], order constants.LEGS


class TrotGait:
    """Diagonal trot with Raibert foot placement, 1-cos swing lift and gravity feed-forward.

    ``update`` takes the body state in the heading frame and the body-frame command and returns
    the 12 joint targets (a view of an internal buffer: copy it to keep it). When the ramped
    command is zero the trot finishes its swing and stops with all four feet in stance.
    """

    def __init__(self, config: GaitConfig, geometry: LegGeometry):
        self.config = config
        self.geom = geometry
        g = geometry
        self._nominal = g.hip_offset_m.copy()  # [4, 3] nominal foot centres, under the hy joints
        self._nominal[:, 1] += g.lateral_m
        self._nominal[:, 0] += g.com_offset_m[0] * config.com_centering
        self._nominal[:, 2] = g.foot_radius_m - config.standing_height_m
        self._targets = np.zeros(12)
        self._accel = np.array([config.linear_accel_m_s2, config.linear_accel_m_s2, config.yaw_accel_rad_s2])
        self._hip = np.ascontiguousarray(g.hip_offset_m, dtype=float)  # [4, 3]
        self._lateral = np.ascontiguousarray(g.lateral_m, dtype=float)  # [4]
        self._kp = np.ascontiguousarray(g.kp.reshape(4, 3), dtype=float)  # [4, 3]
        par = np.zeros(K.N_PAR)
        for i, v in ((K.P_TAU, config.velocity_filter_tau_s), (K.P_MAX_ERR, config.max_velocity_error_m_s),
                     (K.P_STOP, config.stop_speed_m_s), (K.P_PERIOD, config.period_s),
                     (K.P_VI_GAIN, config.velocity_integral_gain), (K.P_VI_MAX, config.velocity_integral_max_m_s),
                     (K.P_WI_MAX, config.yaw_integral_max_rad_s), (K.P_WI_GAIN, config.yaw_integral_gain),
                     (K.P_DUTY, config.duty), (K.P_REACH, config.swing_reach_fraction), (K.P_KR, config.raibert_gain_s),
                     (K.P_KRY, config.raibert_yaw_gain_s), (K.P_MAX_OFF, config.max_step_offset_m),
                     (K.P_CLEAR, config.clearance_m), (K.P_ATT, config.attitude_gain), (K.P_L1, g.thigh_m),
                     (K.P_L2, g.shank_m), (K.P_MASS, g.total_mass_kg), (K.P_GRAVITY, GRAVITY_M_S2),
                     (K.P_GRAVITY_FF, float(config.gravity_feedforward))):
            par[i] = v
        self._par = par
        self.reset()

    @property
    def nominal_feet_m(self) -> np.ndarray:
        """Nominal foot centres in the torso frame [4, 3] (standing pose)."""
        return self._nominal.copy()

    def reset(self) -> None:
        """Stand: all feet at the nominal pose, gait stopped, ramps and filters at zero."""
        self._feet = self._nominal.copy()  # [4, 3] current foot targets, torso frame
        self._lift = self._nominal.copy()  # [4, 3] foot target at lift-off, per leg
        self._stance = np.ones(4, dtype=np.bool_)
        self._cmd = np.zeros(3)  # ramped command (vx, vy, yaw rate)
        self._v_filt = np.zeros(2)
        self._v_int = np.zeros(2)  # integral velocity correction [m/s]
        self._s = np.zeros(K.N_STATE)  # yaw-rate filter and integral, phase, running, filter started

    @property
    def running(self) -> bool:
        """True while the legs are stepping."""
        return bool(self._s[K.S_RUNNING])

    @property
    def ramped_command(self) -> np.ndarray:
        """The command after the acceleration ramps [3] (vx m/s, vy m/s, yaw rad/s)."""
        return self._cmd.copy()

    def update(
        self,
        dt_s: float,
        command: np.ndarray,  # [3] body-frame (vx, vy, yaw rate), already within limits
        velocity_m_s: np.ndarray,  # [3] measured heading-frame (vx, vy, yaw rate)
        roll_pitch_rad: np.ndarray,  # [2]
        gravity_body: np.ndarray,  # [3] unit "up" vector in the torso frame
    ) -> np.ndarray:
        """Advance the gait by ``dt_s`` and return the 12 joint targets [rad] (internal buffer).

        Per tick: command ramps (bounded accelerations keep the body from pitching on steps), a
        low-pass of the measured velocity, a stall guard (the ramped command stays near the
        measured velocity, toward zero), the phase (stopping only at a half-cycle boundary),
        clamped velocity and yaw-rate integrals, stance feet sliding at v + omega x r, Raibert
        landing points with 1-cos swings, IK with a roll/pitch leg-length correction and gravity
        feed-forward -J^T f / kp on the stance legs (``sim.walker.trot_kernel.trot_update``).
        """
        trot_update(self._par, self._accel, self._nominal, self._hip, self._lateral, self._kp, _LEG_PHASE_OFFSET,
                    self._cmd, self._v_filt, self._v_int, self._s, self._feet, self._lift, self._stance,
                    float(dt_s), command, velocity_m_s, float(roll_pitch_rad[0]), float(roll_pitch_rad[1]),
                    gravity_body, self._targets)
        return self._targets
