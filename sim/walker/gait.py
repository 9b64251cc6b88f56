"""Trot gait for the Spot-like walker: leg kinematics (analytic IK/FK/Jacobian) and a Raibert trot.

No learned weights. The gait works in the torso frame (x forward, y left, z up) and produces
12 joint position targets (order ``constants.JOINTS``) for the model's position actuators.
Gait state is kept per leg (order ``constants.LEGS``) and updated, with the IK and Jacobian,
in scalar math on Python floats, which for four legs beats numpy's
per-call overhead (the controller costs ~0.05 ms per 50 Hz tick here).

Leg model (per leg, in the hip frame: origin at the hx joint, axes of the torso):
``p = Rx(q_hx) @ (x', d, z')`` with ``x' = -l1 sin(q_hy) - l2 sin(q_hy + q_kn)``,
``z' = -l1 cos(q_hy) - l2 cos(q_hy + q_kn)``; ``d`` is the signed lateral offset of the hy
joint (+ for left legs). ``q_hy > 0`` swings the thigh back, ``q_kn < 0`` bends the knee back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sim import constants as C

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
    rows = [_ik_leg(l1, l2, h, d, f)
            for h, d, f in zip(geom.hip_offset_m.tolist(), geom.lateral_m.tolist(), np.asarray(foot_m).tolist(), strict=True)]
    return np.array([r[:3] for r in rows]), np.array([r[3] for r in rows], dtype=bool)


def _ik_leg(l1: float, l2: float, hip, d: float, foot) -> tuple[float, float, float, bool]:
    # Scalar math on Python floats: for 4 legs, numpy's per-call overhead costs more than the arithmetic.
    px, py, pz = foot[0] - hip[0], foot[1] - hip[1], foot[2] - hip[2]
    zp2 = py * py + pz * pz - d * d
    clamped = zp2 < 1e-6
    zp = -math.sqrt(max(zp2, 1e-6))
    q1 = math.atan2(pz, py) - math.atan2(zp, d)
    q1 = (q1 + math.pi) % (2 * math.pi) - math.pi
    c3 = (px * px + zp * zp - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if c3 < -1.0 or c3 > 1.0:
        clamped = True
        c3 = min(1.0, max(-1.0, c3))
    q3 = -math.acos(c3)
    q2 = math.atan2(-px, -zp) - math.atan2(l2 * math.sin(q3), l1 + l2 * math.cos(q3))
    return q1, q2, q3, clamped


def leg_jacobian(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """d(foot position, torso frame)/d(hx, hy, kn): [4, 3 (xyz), 3 (joints)]."""
    l1, l2 = geom.thigh_m, geom.shank_m
    return np.array([_jacobian_leg(l1, l2, d, *qq)
                     for d, qq in zip(geom.lateral_m.tolist(), np.asarray(q).tolist(), strict=True)])


def _jacobian_leg(l1: float, l2: float, d: float, q1: float, q2: float, q3: float) -> list[list[float]]:
    s2, c2 = math.sin(q2), math.cos(q2)
    s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
    xp = -l1 * s2 - l2 * s23
    zp = -l1 * c2 - l2 * c23
    c1, s1 = math.cos(q1), math.sin(q1)
    py = d * c1 - zp * s1
    pz = d * s1 + zp * c1
    a3, b3 = -l2 * c23, l2 * s23
    # d/dq1 = (0, -pz, py); d/dq2 of (x', z') = (z', -x') and d/dq3 = (a3, b3), each rotated by
    # Rx(q1): (a, 0, b) -> (a, -b s1, b c1). Rows x, y, z; columns hx, hy, kn.
    return [[0.0, zp, a3], [-pz, xp * s1, -b3 * s1], [py, -xp * c1, b3 * c1]]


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
        self._nominal_list = [tuple(r) for r in self._nominal.tolist()]
        self._hip_list = g.hip_offset_m.tolist()
        self._lateral_list = g.lateral_m.tolist()
        self._kp_list = g.kp.reshape(4, 3).tolist()
        self._phase_offset = _LEG_PHASE_OFFSET.tolist()
        self.reset()

    @property
    def nominal_feet_m(self) -> np.ndarray:
        """Nominal foot centres in the torso frame [4, 3] (standing pose)."""
        return self._nominal.copy()

    def reset(self) -> None:
        """Stand: all feet at the nominal pose, gait stopped, ramps and filters at zero."""
        self._feet_list = list(self._nominal_list)  # current foot targets [4] of (x, y, z), torso frame
        self._lift_list = list(self._nominal_list)  # foot target at lift-off, per leg
        self._stance_list = [True] * 4
        self._phase = 0.0
        self._running = False
        self._cmd = np.zeros(3)  # ramped command (vx, vy, yaw rate)
        self._v_filt = np.zeros(2)
        self._filter_init = False
        self._w_filt = 0.0
        self._w_int = 0.0  # integral yaw-rate correction [rad/s]
        self._v_int = np.zeros(2)  # integral velocity correction [m/s]

    @property
    def running(self) -> bool:
        """True while the legs are stepping."""
        return self._running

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
        """Advance the gait by ``dt_s`` and return the 12 joint targets [rad] (internal buffer)."""
        cfg = self.config
        # Command ramps: bounded accelerations keep the body from pitching on steps.
        a = self._accel * dt_s
        # np.minimum/np.maximum: the same values as np.clip at a third of its call overhead.
        self._cmd += np.minimum(np.maximum(command - self._cmd, -a), a)
        # Measured velocity, low-passed: the trot's own oscillation would otherwise drive placement.
        if not self._filter_init:
            self._v_filt[:] = velocity_m_s[:2]
            self._w_filt = float(velocity_m_s[2])
            self._filter_init = True
        alpha = dt_s / (cfg.velocity_filter_tau_s + dt_s)
        self._v_filt += alpha * (velocity_m_s[:2] - self._v_filt)
        self._w_filt += alpha * (float(velocity_m_s[2]) - self._w_filt)
        v_filt = self._v_filt
        # Stall guard: a body held back (a wall) must not make the gait push ever harder. It only
        # shrinks the command toward zero (never past it, never above the operator's command).
        e = cfg.max_velocity_error_m_s
        c2 = self._cmd[:2]
        np.minimum(np.maximum(c2, np.minimum(v_filt - e, 0.0), out=c2), np.maximum(v_filt + e, 0.0), out=c2)
        vx, vy, wz = self._cmd.tolist()

        eps = cfg.stop_speed_m_s
        cx, cy, cw = command.tolist()
        moving = max(abs(vx), abs(vy), abs(wz), abs(cx), abs(cy), abs(cw)) > eps
        if moving:
            self._running = True
        if self._running:
            new_phase = self._phase + dt_s / cfg.period_s
            # Stop only at a half-cycle boundary, where one pair has just landed.
            if not moving and math.floor(new_phase * 2.0) != math.floor(self._phase * 2.0):
                self._phase = math.floor(new_phase * 2.0) / 2.0 % 1.0
                self._running = False
            else:
                self._phase = new_phase % 1.0
        if self._running and cfg.velocity_integral_gain > 0.0:
            # Cancels the small steady speed bias of the trot; clamped so it cannot wind up.
            self._v_int += cfg.velocity_integral_gain * dt_s * (self._cmd[:2] - v_filt)
            vm = cfg.velocity_integral_max_m_s
            np.minimum(np.maximum(self._v_int, -vm, out=self._v_int), vm, out=self._v_int)
            w_max = cfg.yaw_integral_max_rad_s
            self._w_int = min(w_max, max(-w_max, self._w_int + cfg.yaw_integral_gain * dt_s * (wz - self._w_filt)))
        elif not self._running:
            self._v_int[:] = 0.0
            self._w_int = 0.0
        wz_st = wz + self._w_int  # stance-foot rotation rate
        v_st = self._cmd[:2] + self._v_int  # [2] stance-foot speed

        # Per leg in scalar math (four legs: numpy's per-call overhead would cost more than the arithmetic).
        half_t = 0.5 * cfg.duty * cfg.period_s
        duty, swing_len, reach = cfg.duty, 1.0 - cfg.duty, cfg.swing_reach_fraction
        kr, kry, max_off, clear = cfg.raibert_gain_s, cfg.raibert_yaw_gain_s, cfg.max_step_offset_m, cfg.clearance_m
        vsx, vsy = v_st.tolist()
        vfx, vfy = v_filt.tolist()
        cmx, cmy = self._cmd[:2].tolist()
        w_dt, w_half = wz_st * dt_s, wz * half_t
        w_err = kry * (self._w_filt - wz)
        running = self._running
        phase = self._phase
        roll, pitch = float(roll_pitch_rad[0]), float(roll_pitch_rad[1])
        att = cfg.attitude_gain
        l1, l2 = self.geom.thigh_m, self.geom.shank_m
        feet = self._feet_list
        lift = self._lift_list
        prev_stance = self._stance_list
        stance = [True] * 4
        qs, js = [], []
        for i in range(4):
            fx, fy, fz = feet[i]
            nx, ny, nz = self._nominal_list[i]
            # Stance feet slide backward in the torso frame at v + omega x r.
            sx, sy = fx - (vsx * dt_s + -fy * w_dt), fy - (vsy * dt_s + fx * w_dt)
            if running:
                lp = (phase + self._phase_offset[i]) % 1.0
                st = lp < duty
                if prev_stance[i] and not st:
                    lift[i] = (fx, fy, fz)
                # Raibert landing point: nominal + (v + omega x r) T_stance / 2 + k (v_meas - v_cmd).
                # The velocity error is taken at each hip, so yaw-rate errors move the feet too.
                px, py = -ny, nx  # omega x r at the nominal foot, per unit rate
                ox = vsx * half_t + px * w_half + kr * (vfx - cmx) + px * w_err
                oy = vsy * half_t + py * w_half + kr * (vfy - cmy) + py * w_err
                k = min(1.0, max_off / max(math.sqrt(ox * ox + oy * oy), 1e-9))
                lx, ly = nx + ox * k, ny + oy * k
                sw = (lp - duty) / swing_len  # swing progress (negative in stance)
                if st:
                    fx, fy, fz = sx, sy, nz
                else:
                    w = 0.5 - 0.5 * math.cos(math.pi * min(max(sw / reach, 0.0), 1.0))
                    x0, y0, _ = lift[i]
                    fx, fy = x0 + (lx - x0) * w, y0 + (ly - y0) * w
                    fz = nz + clear * (0.5 - 0.5 * math.cos(2.0 * math.pi * sw))
                stance[i] = st
            else:
                fx, fy, fz = sx, sy, nz
            feet[i] = (fx, fy, fz)
            # Leg-length correction for roll and pitch (body frame, keeps the restoring stiffness).
            target = (fx, fy, fz + att * (roll * fy - pitch * fx))
            q1, q2, q3, _ = _ik_leg(l1, l2, self._hip_list[i], self._lateral_list[i], target)
            qs.append([q1, q2, q3])
            js.append(_jacobian_leg(l1, l2, self._lateral_list[i], q1, q2, q3))
        self._stance_list = stance
        if cfg.gravity_feedforward:
            # Shared by the scheduled stance legs (gating it on measured contact fell within seconds).
            n_stance = sum(stance)
            if n_stance:
                gx, gy, gz = (gravity_body * (self.geom.total_mass_kg * GRAVITY_M_S2 / n_stance)).tolist()
                for i in range(4):
                    if stance[i]:
                        jx, jy, jz = js[i]
                        kp = self._kp_list[i]
                        for j in range(3):
                            qs[i][j] += -(gx * jx[j] + gy * jy[j] + gz * jz[j]) / kp[j]  # -J^T f / kp
        self._targets[:] = [v for row in qs for v in row]
        return self._targets
