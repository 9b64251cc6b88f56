"""The trot's compiled loops (numba): leg IK and Jacobian, and one gait tick (``TrotGait.update``).

Why compiled: a tick is a few hundred scalar operations over four legs; as Python floats it cost
about 0.04 ms of the legged loop's 0.7 ms per 20 Hz step (2.5 ticks), compiled a few microseconds.
The arithmetic is the Python formulation's, operation for operation and in the same order (no
fast-math: no reassociation or fused multiply-adds), so the joint targets, and the walk, are the
same bit for bit. Compiled once per machine (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Indices into the parameter vector ``par`` of trot_update (see sim.walker.gait.TrotGait).
(P_TAU, P_MAX_ERR, P_STOP, P_PERIOD, P_VI_GAIN, P_VI_MAX, P_WI_MAX, P_WI_GAIN, P_DUTY, P_REACH, P_KR, P_KRY,
 P_MAX_OFF, P_CLEAR, P_ATT, P_L1, P_L2, P_MASS, P_GRAVITY, P_GRAVITY_FF) = range(20)
N_PAR = 20
# Indices into the scalar state ``s``.
S_W_FILT, S_W_INT, S_PHASE, S_RUNNING, S_FILTER_INIT = range(5)
N_STATE = 5


@numba.njit(cache=True, nogil=True)
def ik_leg(l1, l2, hx, hy, hz, d, fx, fy, fz):  # pragma: no cover - compiled
    """(hx, hy, kn) [rad] placing one foot at (fx, fy, fz) for a hip at (hx, hy, hz), torso frame,
    and whether the target was clamped to the workspace."""
    px, py, pz = fx - hx, fy - hy, fz - hz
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


@numba.njit(cache=True, nogil=True)
def jacobian_leg(l1, l2, d, q1, q2, q3, out):  # pragma: no cover - compiled
    """d(foot position)/d(hx, hy, kn) of one leg into ``out`` [3 (xyz), 3 (joints)]."""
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
    out[0, 0], out[0, 1], out[0, 2] = 0.0, zp, a3
    out[1, 0], out[1, 1], out[1, 2] = -pz, xp * s1, -b3 * s1
    out[2, 0], out[2, 1], out[2, 2] = py, -xp * c1, b3 * c1


@numba.njit(cache=True, nogil=True)
def trot_update(par, accel, nominal, hip, lateral, kp, phase_offset, cmd, v_filt, v_int, s, feet, lift, stance,
                dt, command, velocity, roll, pitch, up, targets):  # pragma: no cover - compiled
    """One tick of ``TrotGait.update`` (see there): updates the state (``cmd`` [3], ``v_filt`` [2],
    ``v_int`` [2], ``s`` [N_STATE], ``feet`` / ``lift`` [4, 3], ``stance`` [4]) and writes the 12
    joint targets into ``targets``."""
    # Command ramps: bounded accelerations keep the body from pitching on steps.
    for k in range(3):
        a = accel[k] * dt
        cmd[k] += min(max(command[k] - cmd[k], -a), a)
    # Measured velocity, low-passed: the trot's own oscillation would otherwise drive placement.
    if s[S_FILTER_INIT] == 0.0:
        v_filt[0], v_filt[1] = velocity[0], velocity[1]
        s[S_W_FILT] = velocity[2]
        s[S_FILTER_INIT] = 1.0
    alpha = dt / (par[P_TAU] + dt)
    for k in range(2):
        v_filt[k] += alpha * (velocity[k] - v_filt[k])
    s[S_W_FILT] += alpha * (velocity[2] - s[S_W_FILT])
    w_filt = s[S_W_FILT]
    # Stall guard: the ramped command stays within max_err of the measured velocity, toward zero.
    e = par[P_MAX_ERR]
    for k in range(2):
        cmd[k] = min(max(cmd[k], min(v_filt[k] - e, 0.0)), max(v_filt[k] + e, 0.0))
    vx, vy, wz = cmd[0], cmd[1], cmd[2]

    eps = par[P_STOP]
    moving = max(abs(vx), abs(vy), abs(wz), abs(command[0]), abs(command[1]), abs(command[2])) > eps
    running = s[S_RUNNING] != 0.0 or moving
    phase = s[S_PHASE]
    if running:
        new_phase = phase + dt / par[P_PERIOD]
        # Stop only at a half-cycle boundary, where one pair has just landed.
        if not moving and math.floor(new_phase * 2.0) != math.floor(phase * 2.0):
            phase = math.floor(new_phase * 2.0) / 2.0 % 1.0
            running = False
        else:
            phase = new_phase % 1.0
    s[S_PHASE], s[S_RUNNING] = phase, 1.0 if running else 0.0
    if running and par[P_VI_GAIN] > 0.0:
        # Cancels the small steady speed bias of the trot; clamped so it cannot wind up.
        vm = par[P_VI_MAX]
        for k in range(2):
            v_int[k] += par[P_VI_GAIN] * dt * (cmd[k] - v_filt[k])
            v_int[k] = min(max(v_int[k], -vm), vm)
        w_max = par[P_WI_MAX]
        s[S_W_INT] = min(w_max, max(-w_max, s[S_W_INT] + par[P_WI_GAIN] * dt * (wz - w_filt)))
    elif not running:
        v_int[0] = v_int[1] = 0.0
        s[S_W_INT] = 0.0
    wz_st = wz + s[S_W_INT]  # stance-foot rotation rate
    vsx, vsy = cmd[0] + v_int[0], cmd[1] + v_int[1]  # stance-foot speed

    duty = par[P_DUTY]
    half_t = 0.5 * duty * par[P_PERIOD]
    swing_len, reach = 1.0 - duty, par[P_REACH]
    kr, max_off, clear, att = par[P_KR], par[P_MAX_OFF], par[P_CLEAR], par[P_ATT]
    l1, l2 = par[P_L1], par[P_L2]
    vfx, vfy = v_filt[0], v_filt[1]
    w_dt, w_half = wz_st * dt, wz * half_t
    w_err = par[P_KRY] * (w_filt - wz)
    q = np.empty((4, 3))
    jac = np.empty((4, 3, 3))
    for i in range(4):
        fx, fy, fz = feet[i, 0], feet[i, 1], feet[i, 2]
        nx, ny, nz = nominal[i, 0], nominal[i, 1], nominal[i, 2]
        # Stance feet slide backward in the torso frame at v + omega x r.
        sx, sy = fx - (vsx * dt + -fy * w_dt), fy - (vsy * dt + fx * w_dt)
        st = True
        if running:
            lp = (phase + phase_offset[i]) % 1.0
            st = lp < duty
            if stance[i] and not st:
                lift[i, 0], lift[i, 1], lift[i, 2] = fx, fy, fz
            # Raibert landing point: nominal + (v + omega x r) T_stance / 2 + k (v_meas - v_cmd),
            # the velocity error taken at each hip, so yaw-rate errors move the feet too.
            px, py = -ny, nx  # omega x r at the nominal foot, per unit rate
            ox = vsx * half_t + px * w_half + kr * (vfx - vx) + px * w_err
            oy = vsy * half_t + py * w_half + kr * (vfy - vy) + py * w_err
            k = min(1.0, max_off / max(math.sqrt(ox * ox + oy * oy), 1e-9))
            lx, ly = nx + ox * k, ny + oy * k
            sw = (lp - duty) / swing_len  # swing progress (negative in stance)
            if st:
                fx, fy, fz = sx, sy, nz
            else:
                w = 0.5 - 0.5 * math.cos(math.pi * min(max(sw / reach, 0.0), 1.0))
                x0, y0 = lift[i, 0], lift[i, 1]
                fx, fy = x0 + (lx - x0) * w, y0 + (ly - y0) * w
                fz = nz + clear * (0.5 - 0.5 * math.cos(2.0 * math.pi * sw))
        else:
            fx, fy, fz = sx, sy, nz
        stance[i] = st
        feet[i, 0], feet[i, 1], feet[i, 2] = fx, fy, fz
        # Leg-length correction for roll and pitch (body frame, keeps the restoring stiffness).
        q1, q2, q3, _ = ik_leg(l1, l2, hip[i, 0], hip[i, 1], hip[i, 2], lateral[i],
                               fx, fy, fz + att * (roll * fy - pitch * fx))
        q[i, 0], q[i, 1], q[i, 2] = q1, q2, q3
        jacobian_leg(l1, l2, lateral[i], q1, q2, q3, jac[i])
    if par[P_GRAVITY_FF] != 0.0:
        # Shared by the scheduled stance legs (gating it on measured contact fell within seconds).
        n_stance = 0
        for i in range(4):
            n_stance += 1 if stance[i] else 0
        if n_stance:
            f = par[P_MASS] * par[P_GRAVITY] / n_stance
            gx, gy, gz = up[0] * f, up[1] * f, up[2] * f
            for i in range(4):
                if stance[i]:
                    for j in range(3):
                        q[i, j] += -(gx * jac[i, 0, j] + gy * jac[i, 1, j] + gz * jac[i, 2, j]) / kp[i, j]  # -J^T f / kp
    for i in range(4):
        for j in range(3):
            targets[3 * i + j] = q[i, j]
