"""Leg kinematics against MuJoCo's own kinematics, and the closed-loop trot on flat ground."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from models import SPOT_XML
from sim import constants as C
from sim.walker.config import RobotConfig
from sim.walker.controllers import make_controller
from sim.walker.gait import GaitConfig, LegGeometry, TrotGait, leg_fk, leg_ik, leg_jacobian
from sim.world import build_physics


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(SPOT_XML))


def _mujoco_feet_torso_frame(model, data, q):  # q [4, 3] -> foot site positions [4, 3], torso frame
    mujoco.mj_resetDataKeyframe(model, data, 0)
    for leg in range(4):
        for k in range(3):
            jid = model.joint(C.JOINTS[3 * leg + k]).id
            data.qpos[model.jnt_qposadr[jid]] = q[leg, k]
    mujoco.mj_kinematics(model, data)
    root = model.body(C.ROOT_BODY).id
    R = data.xmat[root].reshape(3, 3)
    sites = np.array([data.site_xpos[model.site(n).id] for n in C.FOOT_SITES])
    return (sites - data.xpos[root]) @ R  # rows: R^T (p - x)


def _random_leg_angles(model, rng, n):
    lo = np.array([model.jnt_range[model.joint(C.JOINTS[k]).id, 0] for k in range(3)])
    hi = np.array([model.jnt_range[model.joint(C.JOINTS[k]).id, 1] for k in range(3)])
    return rng.uniform(lo, hi, size=(n, 4, 3))


def test_fk_matches_mujoco_kinematics(model):
    geom = LegGeometry.from_model(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for q in _random_leg_angles(model, rng, 50):
        np.testing.assert_allclose(leg_fk(geom, q), _mujoco_feet_torso_frame(model, data, q), atol=1e-9)


def test_ik_reaches_targets_in_mujoco(model):
    """IK angles, applied to the MJCF model, put the foot sites on the targets (knee-back branch)."""
    geom = LegGeometry.from_model(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    checked = 0
    for q_true in _random_leg_angles(model, rng, 200):
        feet = _mujoco_feet_torso_frame(model, data, q_true)
        # The IK's branch: foot below the hip in the abducted leg plane.
        rel = feet - geom.hip_offset_m
        if np.any(rel[:, 1] ** 2 + rel[:, 2] ** 2 - geom.lateral_m**2 < 0.05**2) or np.any(rel[:, 2] > -0.05):
            continue
        q, clamped = leg_ik(geom, feet)
        assert not clamped.any()
        np.testing.assert_allclose(_mujoco_feet_torso_frame(model, data, q), feet, atol=1e-8)
        checked += 1
    assert checked > 40


def test_ik_flags_unreachable_without_nan(model):
    geom = LegGeometry.from_model(model)
    far = geom.hip_offset_m + np.array([0.0, 0.0, -2.0])  # beyond l1 + l2
    q, clamped = leg_ik(geom, far)
    assert clamped.all() and np.all(np.isfinite(q))


def test_jacobian_matches_mujoco_jacsite(model):
    geom = LegGeometry.from_model(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    jacp = np.zeros((3, model.nv))
    for q in _random_leg_angles(model, rng, 10):
        _mujoco_feet_torso_frame(model, data, q)
        mujoco.mj_comPos(model, data)
        J = leg_jacobian(geom, q)
        for leg in range(4):
            mujoco.mj_jacSite(model, data, jacp, None, model.site(C.FOOT_SITES[leg]).id)
            cols = [model.jnt_dofadr[model.joint(C.JOINTS[3 * leg + k]).id] for k in range(3)]
            np.testing.assert_allclose(J[leg], jacp[:, cols], atol=1e-9)  # torso frame = world here


def test_home_keyframe_is_the_gait_nominal_pose(model):
    """The gait's nominal feet at standing height solve to the home joint angles."""
    geom = LegGeometry.from_model(model)
    gait = TrotGait(GaitConfig(com_centering=0.0), geom)
    q, _ = leg_ik(geom, gait.nominal_feet_m)
    np.testing.assert_allclose(q.reshape(12), model.key_qpos[0, 7:], atol=2e-3)


# --- closed loop -----------------------------------------------------------------------------------


def _run(cmd, duration_s, config=None, physics=None):
    config = config or RobotConfig()
    ph = physics or build_physics(None, config)
    ctl = make_controller(config)
    ctl.reset(ph)
    n = int(round(ctl.control_period_s / ph.model.opt.timestep))
    vel, pos = [], []
    for _ in range(int(round(duration_s / ctl.control_period_s))):
        ctl.apply(ph, cmd)
        ph.step(n)
        assert not ph.fallen(config.fall_min_height_m, config.fall_max_tilt_rad), f"fell at t={ph.data.time:.2f} s"
        vel.append(ph.base_velocity())
        pos.append(ph.base_pose())
    return ph, ctl, np.array(vel), np.array(pos)


def _mean_over_cycles(samples, config, cycles=4):  # average over whole gait periods
    n = int(round(cycles * config.gait.period_s * config.control_rate_hz))
    return samples[-n:].mean(axis=0)


def test_stands_still_at_zero_command():
    cfg = RobotConfig()
    ph, ctl, vel, pos = _run([0.0, 0.0, 0.0], 10.0, cfg)
    drift = np.hypot(*(pos[-1, :2] - pos[0, :2]))
    assert drift < 0.03
    assert abs(pos[-1, 2] - pos[0, 2]) < 0.02
    assert abs(ph.torso_height() - cfg.gait.standing_height_m) < 0.02
    assert np.abs(vel[-250:]).max() < 0.03  # no sustained oscillation over the last 5 s
    assert ph.foot_contacts().all()
    assert not ctl.gait.running


@pytest.mark.parametrize(
    ("cmd", "axis"),
    [([0.8, 0.0, 0.0], 0), ([0.0, 0.4, 0.0], 1), ([0.0, 0.0, 0.8], 2)],
    ids=["forward", "lateral", "yaw"],
)
def test_tracks_velocity_commands(cmd, axis):
    cfg = RobotConfig()
    _, _, vel, _ = _run(cmd, 5.0, cfg)
    mean = _mean_over_cycles(vel, cfg)
    assert abs(mean[axis] - cmd[axis]) <= 0.15 * abs(cmd[axis])
    off = [i for i in range(2) if i != axis]  # the other linear axis stays near zero
    assert np.all(np.abs(mean[off]) < 0.12)


def test_position_follows_commanded_speed():
    """Distance walked (from positions, not the velocity getter) matches 1.0 m/s within 15 %."""
    cfg = RobotConfig()
    _, _, _, pos = _run([1.0, 0.0, 0.0], 6.0, cfg)
    n = int(2.0 * cfg.control_rate_hz)  # last 2 s, after the ramp
    dist = np.hypot(*(pos[-1, :2] - pos[-1 - n, :2]))
    assert abs(dist / 2.0 - 1.0) < 0.15
    heading = np.unwrap(pos[:, 2])
    assert abs(heading[-1] - heading[-1 - n]) < 0.1  # walks straight: no yaw wander at zero yaw command


def test_stops_stepping_after_the_command_returns_to_zero():
    cfg = RobotConfig()
    ph, ctl, _, _ = _run([0.6, 0.0, 0.3], 3.0, cfg)
    n = int(round(ctl.control_period_s / ph.model.opt.timestep))
    for _ in range(100):  # 2 s at zero
        ctl.apply(ph, [0.0, 0.0, 0.0])
        ph.step(n)
    assert not ctl.gait.running
    p0 = ph.base_position()
    for _ in range(150):
        ctl.apply(ph, [0.0, 0.0, 0.0])
        ph.step(n)
    assert np.hypot(*(ph.base_position() - p0)[:2]) < 0.02
    assert not ph.fallen(cfg.fall_min_height_m, cfg.fall_max_tilt_rad)


def test_same_commands_give_identical_trajectories():
    rng_cmds = np.random.default_rng(7).uniform([-0.3, -0.3, -0.5], [0.8, 0.3, 0.5], size=(3, 3))
    runs = []
    for _ in range(2):
        cfg = RobotConfig()
        ph = build_physics(None, cfg)
        ctl = make_controller(cfg)
        ctl.reset(ph)
        traj = []
        for cmd in rng_cmds:
            for _ in range(40):
                ctl.apply(ph, cmd)
                ph.step(10)
                traj.append(ph.data.qpos.copy())
        runs.append(np.array(traj))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_combined_commands_are_scaled_into_the_envelope():
    cfg = RobotConfig()
    ph = build_physics(None, cfg)
    ctl = make_controller(cfg)
    ctl.reset(ph)
    # normalised norm sqrt(0.7^2 * 3) = 1.212 -> scaled to 1; a single axis at its limit is not scaled
    np.testing.assert_allclose(ctl._envelope(np.array([0.7, 0.28, 0.56])), np.array([0.7, 0.28, 0.56]) / 1.2124, rtol=1e-4)
    np.testing.assert_array_equal(ctl._envelope(np.array([1.0, 0.0, 0.0])), [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(ctl._envelope(np.array([-0.5, 0.0, 0.0])), [-0.5, 0.0, 0.0])


def test_stall_guard_never_raises_the_command():
    """Measured velocity far above the command (e.g. a push) must not drag the ramped command up."""
    cfg = RobotConfig()
    ph = build_physics(None, cfg)
    ctl = make_controller(cfg)
    ctl.reset(ph)
    gait = ctl.gait
    for _ in range(100):
        gait.update(0.02, np.array([0.2, 0.1, 0.0]), np.array([1.5, 1.2, 0.0]), np.zeros(2), np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(gait.ramped_command, [0.2, 0.1, 0.0])
    for _ in range(100):  # held back by a wall: the command shrinks to the guard margin
        gait.update(0.02, np.array([1.0, 0.0, 0.0]), np.zeros(3), np.zeros(2), np.array([0.0, 0.0, 1.0]))
    assert gait.ramped_command[0] == pytest.approx(cfg.gait.max_velocity_error_m_s)


@pytest.mark.slow
def test_random_commands_no_fall():
    """30 s of random piecewise-constant commands within the limits, two seeds (the bench runs longer)."""
    cfg = RobotConfig()
    for seed in range(2):
        rng = np.random.default_rng(seed)
        ph = build_physics(None, cfg)
        ctl = make_controller(cfg)
        ctl.reset(ph)
        for k in range(int(30.0 * cfg.control_rate_hz)):
            if k % int(3.0 * cfg.control_rate_hz) == 0:
                cmd = rng.uniform([-0.5, -0.4, -0.8], [1.0, 0.4, 0.8])
            ctl.apply(ph, cmd)
            ph.step(10)
            assert not ph.fallen(cfg.fall_min_height_m, cfg.fall_max_tilt_rad), f"seed {seed} fell at {ph.data.time:.1f} s"


def test_compiled_tick_is_the_python_tick(model, monkeypatch):
    """The numba tick against the same source run by Python (``py_func``), bit for bit over
    random commands, stops and body states: compiling changes no arithmetic."""
    import sim.walker.gait as gait_module
    from sim.walker import trot_kernel

    geom = LegGeometry.from_model(model)
    compiled, python = TrotGait(GaitConfig(), geom), TrotGait(GaitConfig(), geom)
    rng = np.random.default_rng(4)
    for k in range(400):
        if k % 25 == 0:
            cmd = np.zeros(3) if k % 100 == 75 else rng.uniform([-0.5, -0.4, -0.8], [1.0, 0.4, 0.8])
        v = cmd + rng.normal(0.0, 0.05, 3)
        rp = tuple(rng.normal(0.0, 0.05, 2))
        up = np.array([-rp[1], rp[0], 1.0]) / np.linalg.norm([-rp[1], rp[0], 1.0])
        a = compiled.update(0.02, cmd, v, rp, up).copy()
        with monkeypatch.context() as mp:
            mp.setattr(gait_module, "trot_update", trot_kernel.trot_update.py_func)
            b = python.update(0.02, cmd, v, rp, up).copy()
        np.testing.assert_array_equal(a, b)
        assert compiled.running == python.running
        np.testing.assert_array_equal(compiled.ramped_command, python.ramped_command)
    feet = rng.uniform([-0.3, -0.4, -0.6], [0.5, 0.4, -0.2], size=(200, 3))
    for f in feet:
        args = (geom.thigh_m, geom.shank_m, *geom.hip_offset_m[0], geom.lateral_m[0], *f)
        assert trot_kernel.ik_leg(*args) == trot_kernel.ik_leg.py_func(*args)
