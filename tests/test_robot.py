"""The walker model, its MJCF in both base modes, the getters, limits and collisions."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pydantic
import pytest

from models import SPOT_XML
from sim import constants as C
from sim.arena.garage import FlatArena
from sim.walker.config import RobotConfig, VelocityLimits
from sim.walker.controllers import (
    BaseController,
    LeggedController,
    PlanarController,
    make_controller,
)
from sim.walker.spot import LeggedSpot, PlanarSpot, make_walker
from sim.world import build_physics, compile_world

HOME_LEGS = mujoco.MjModel.from_xml_path(str(SPOT_XML)).key(C.HOME_KEYFRAME).qpos[7:]  # [12] the MJCF's home


def test_model_compiles_with_spot_proportions():
    m = mujoco.MjModel.from_xml_path(str(SPOT_XML))
    hinge = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert len(hinge) == 12 and m.nu == 12
    assert {m.joint(j).name for j in hinge} == set(C.JOINTS)
    assert [m.actuator(i).name for i in range(m.nu)] == list(C.ACTUATORS)
    assert m.body(C.ROOT_BODY).mass[0] == pytest.approx(32.5)
    torso = m.geom(C.TORSO_GEOM)
    assert 2 * torso.size[0] == pytest.approx(0.9, abs=0.25) and 2 * torso.size[1] <= 0.5
    for name in (C.GYRO_SENSOR, C.ACCEL_SENSOR, C.ORIENTATION_SENSOR, *C.FOOT_TOUCH_SENSORS):
        assert m.sensor(name).id >= 0
    for name in (C.IMU_SITE, C.LIDAR_SITE, C.ANTENNA_SITE, *C.FOOT_SITES):
        assert m.site(name).id >= 0
    assert m.camera(C.FOLLOW_CAMERA).id >= 0
    # knees bend backward: the home knee angle is negative (foot ahead of the knee)
    assert np.all(m.key(C.HOME_KEYFRAME).qpos[7:][2::3] < 0)


def test_contact_bits_exclude_self_and_include_arena():
    m = mujoco.MjModel.from_xml_path(str(SPOT_XML))
    colliding = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    names = {m.geom(g).name for g in colliding}
    assert names == {*C.BODY_COLLISION_GEOMS, *C.FOOT_GEOMS}
    for a in colliding:
        assert (m.geom_contype[a], m.geom_conaffinity[a]) == (C.ROBOT_CONTYPE, C.ROBOT_CONAFFINITY)
        # robot-arena: MuJoCo's filter rule with the arena's bits
        assert (m.geom_contype[a] & C.ARENA_CONAFFINITY) or (C.ARENA_CONTYPE & m.geom_conaffinity[a])
        for b in colliding:
            assert not ((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))


@pytest.mark.parametrize("base", ["legged", "planar"])
def test_home_pose_and_getters(base):
    cfg = RobotConfig(base=base)
    ph = build_physics(None, cfg, start_pose_xy_yaw=(1.5, -2.0, 0.7))
    assert ph.base_mode == base
    np.testing.assert_allclose(ph.base_pose(), [1.5, -2.0, 0.7], atol=1e-9)
    assert ph.torso_height() == pytest.approx(0.48, abs=0.01)
    assert ph.torso_tilt_rad() == pytest.approx(0.0, abs=1e-9)
    assert ph.joint_angles().shape == (12,) and ph.foot_positions().shape == (4, 3)
    # feet: centre one radius above the floor, under the hips
    np.testing.assert_allclose(ph.foot_positions()[:, 2], 0.03, atol=2e-3)
    # antenna above the torso top, lidar on the body
    assert ph.antenna_position()[2] > ph.torso_height() + 0.1
    pos, R = ph.lidar_pose()
    assert pos.shape == (3,) and np.allclose(R @ R.T, np.eye(3))
    q = ph.base_quat()
    assert q == pytest.approx([math.cos(0.35), 0, 0, math.sin(0.35)], abs=1e-9)
    if base == "legged":
        assert ph.foot_contacts().shape == (4,)


def test_base_velocity_matches_finite_differences():
    """Heading-frame velocity getter vs positions differenced over one step (independent of qvel)."""
    cfg = RobotConfig()
    ph = build_physics(None, cfg, start_pose_xy_yaw=(0.0, 0.0, 1.0))
    ctl = make_controller(cfg)
    ctl.reset(ph)
    for _ in range(60):
        ctl.apply(ph, [0.6, 0.2, 0.4])
        ph.step(_n_sub(ph, ctl))
    dt = ph.model.opt.timestep
    p0, yaw0 = ph.base_position(), ph.base_yaw()
    v = ph.base_velocity()
    ph.step(1)
    p1, yaw1 = ph.base_position(), ph.base_yaw()
    c, s = math.cos(yaw0), math.sin(yaw0)
    dx, dy = (p1 - p0)[:2] / dt
    np.testing.assert_allclose([c * dx + s * dy, -s * dx + c * dy], v[:2], atol=0.02)
    assert (yaw1 - yaw0) / dt == pytest.approx(v[2], abs=0.05)


@pytest.mark.parametrize("base", ["legged", "planar"])
def test_gait_state_agrees_with_the_single_getters(base):
    cfg = RobotConfig(base=base)
    ph = build_physics(None, cfg, start_pose_xy_yaw=(0.0, 0.0, 2.5))
    ctl = make_controller(cfg)
    ctl.reset(ph)
    for _ in range(40):
        ctl.apply(ph, [0.5, -0.2, 0.6])
        ph.step(_n_sub(ph, ctl))
    v, rp, up = ph.gait_state()
    np.testing.assert_allclose(v, ph.base_velocity(), atol=1e-12)
    np.testing.assert_allclose(rp, ph.roll_pitch(), atol=1e-12)
    np.testing.assert_allclose(up, ph.up_in_body(), atol=1e-12)


def test_fallen_by_tilt_and_height():
    cfg = RobotConfig()
    ph = build_physics(None, cfg)
    assert not ph.fallen(cfg.fall_min_height_m, cfg.fall_max_tilt_rad)
    ph.data.qpos[3:7] = [math.cos(0.5), math.sin(0.5), 0, 0]  # 1 rad roll
    mujoco.mj_forward(ph.model.ptr, ph.data.ptr)
    assert ph.torso_tilt_rad() == pytest.approx(1.0)
    assert ph.fallen(cfg.fall_min_height_m, cfg.fall_max_tilt_rad)
    ph.reset_home()
    ph.data.qpos[2] = 0.2
    assert ph.fallen(cfg.fall_min_height_m, cfg.fall_max_tilt_rad)


def test_velocity_limits_clip():
    lim = VelocityLimits()
    out, clipped = lim.clip([2.0, -1.0, 0.1])
    np.testing.assert_allclose(out, [1.0, -0.4, 0.1])
    assert clipped
    out, clipped = lim.clip([-0.3, 0.1, -0.8])
    assert not clipped and np.allclose(out, [-0.3, 0.1, -0.8])
    assert lim.clip([-3.0, 0.0, 0.0])[0][0] == -0.5
    for bad in ([np.nan, 0, 0], [0, np.inf, 0], [0, 0]):
        with pytest.raises(ValueError, match="command"):
            lim.clip(bad)
    with pytest.raises(pydantic.ValidationError):
        VelocityLimits(forward_m_s=2.0)  # beyond Spot's 1.6 m/s


def test_config_is_frozen_and_strict():
    cfg = RobotConfig()
    with pytest.raises(pydantic.ValidationError):
        RobotConfig(bogus=1)
    with pytest.raises(pydantic.ValidationError):
        cfg.base = "planar"
    with pytest.raises(pydantic.ValidationError, match="fall_min_height_m"):
        RobotConfig(fall_min_height_m=0.5)
    with pytest.raises(ValueError, match="y_m must be finite"):
        build_physics(None, cfg, (0.0, float("nan"), 0.0))


@pytest.mark.parametrize("base", ["legged", "planar"])
def test_controller_rejects_bad_commands_and_counts_clipping(base):
    cfg = RobotConfig(base=base)
    ph = build_physics(None, cfg)
    ctl = make_controller(cfg)
    assert isinstance(ctl, BaseController)
    assert isinstance(ctl, LeggedController if base == "legged" else PlanarController)
    ctl.reset(ph)
    ctl.apply(ph, [0.2, 0.0, 0.0])
    before = ph.data.ctrl.copy()
    with pytest.raises(ValueError, match="finite"):
        ctl.apply(ph, [np.nan, 0.0, 0.0])
    np.testing.assert_array_equal(ph.data.ctrl, before)
    assert ctl.clipped_count == 0
    used = ctl.apply(ph, [5.0, 0.0, -5.0])
    np.testing.assert_allclose(used, [1.0, 0.0, -0.8])
    ctl.apply(ph, [0.1, 0.0, 0.0])
    assert ctl.clipped_count == 1
    with pytest.raises(ValueError):
        make_controller(RobotConfig(base="planar" if base == "legged" else "legged")).reset(ph)


@pytest.mark.parametrize(("cmd", "axis"), [([1.0, 0.0, 0.0], 0), ([0.0, 0.4, 0.0], 1), ([0.3, 0.0, 0.8], 2)])
def test_planar_tracks_commands(cmd, axis):
    cfg = RobotConfig(base="planar")
    ph = build_physics(None, cfg, start_pose_xy_yaw=(0.0, 0.0, 0.5))
    ctl = make_controller(cfg)
    ctl.reset(ph)
    poses = []
    for _ in range(150):
        ctl.apply(ph, cmd)
        ph.step(_n_sub(ph, ctl))
        poses.append(ph.base_pose())
    poses = np.array(poses)
    v = ph.base_velocity()
    assert v[axis] == pytest.approx(cmd[axis], rel=0.05)
    # legs hold the home pose, the body keeps its height
    np.testing.assert_allclose(ph.joint_angles(), HOME_LEGS, atol=1e-12)
    assert ph.torso_height() == pytest.approx(0.48, abs=1e-9)
    if axis == 2:  # heading integrates the yaw rate
        dyaw = np.unwrap(poses[:, 2])
        assert (dyaw[-1] - dyaw[-51]) / 1.0 == pytest.approx(0.8, rel=0.05)


def _n_sub(ph, ctl) -> int:
    """Physics steps per controller period (the bases run at different physics steps)."""
    return int(round(ctl.control_period_s / ph.model.opt.timestep))


def _walled_arena(wall_x_m: float, timestep_s: float) -> FlatArena:
    arena = FlatArena(timestep_s=timestep_s)
    arena.mjcf_model.worldbody.add("geom", name="wall", type="box", size=[0.1, 3.0, 1.0], pos=[wall_x_m + 0.1, 0.0, 1.0],
                                   contype=C.ARENA_CONTYPE, conaffinity=C.ARENA_CONAFFINITY)
    return arena


@pytest.mark.parametrize("base", ["legged", "planar"])
def test_wall_stops_the_robot(base):
    """Walking at 1 m/s into a 0.2 m box wall: the torso front stays at the wall face (no tunnelling)."""
    wall_x = 1.5
    cfg = RobotConfig(base=base)
    ph = build_physics(_walled_arena(wall_x, cfg.default_timestep_s), cfg)
    ctl = make_controller(cfg)
    ctl.reset(ph)
    xs, touching = [], set()
    for _ in range(250):  # 5 s: 1.5 m would be crossed after ~2 s
        ctl.apply(ph, [1.0, 0.0, 0.0])
        ph.step(_n_sub(ph, ctl))
        xs.append(ph.base_position()[0])
        touching |= {ph.model.geom(c.geom[i]).name for c in ph.data.contact[: ph.data.ncon] for i in (0, 1)}
    bumper_half_x = ph.model.geom(C.walker_name(C.BUMPER_GEOM)).size[0]
    assert max(xs) + bumper_half_x < wall_x + 0.05
    assert not ph.fallen(cfg.fall_min_height_m, cfg.fall_max_tilt_rad)  # the legged stall guard stops it pushing ever harder
    assert xs[-1] > wall_x - bumper_half_x - 0.4  # it did reach the wall
    assert "wall" in touching


@pytest.mark.parametrize("base", ["legged", "planar"])
def test_walker_attached_to_an_arena_scopes_its_names(base):
    walker = make_walker(RobotConfig(base=base))
    assert isinstance(walker, LeggedSpot if base == "legged" else PlanarSpot)
    ph = compile_world(FlatArena(), walker)
    ph.reset_home(4.0, 5.0, -1.2)
    np.testing.assert_allclose(ph.base_pose(), [4.0, 5.0, -1.2], atol=1e-9)
    assert ph.base_mode == base
    assert ph.model.geom(C.FLOOR_GEOM).id >= 0  # the arena's names stay unscoped
    assert ph.model.geom(C.walker_name(C.TORSO_GEOM)).id >= 0 and ph.model.camera(C.walker_name(C.FOLLOW_CAMERA)).id >= 0
    assert ph.model.nkey == 0  # the home posture lives in numerics


def test_planar_legs_are_welded_at_the_legged_home_pose():
    """The planar walker has no leg dofs, and its feet, sites and geoms sit where the legged
    walker's are at its home keyframe (same start pose)."""
    pose = (0.7, -1.2, 2.1)
    legged = build_physics(None, RobotConfig(), pose)
    planar = build_physics(None, RobotConfig(base="planar"), pose)
    assert planar.model.nv == 3 and planar.model.nu == 3 and planar.leg_actuator_ids.size == 0
    rel = [ph.foot_positions() - ph.base_position() for ph in (legged, planar)]
    # the legged torso rests a little below the nominal standing height (stance settles in the keyframe)
    np.testing.assert_allclose(rel[1][:, :2], rel[0][:, :2], atol=1e-9)
    np.testing.assert_allclose(planar.foot_positions()[:, 2], legged.foot_positions()[:, 2], atol=2e-3)
    np.testing.assert_allclose(planar.joint_angles(), legged.joint_angles(), atol=1e-12)
    assert np.all(planar.joint_velocities() == 0.0)
    for name in C.SHANK_BODIES:
        b_legged, b_planar = (mujoco.mj_name2id(ph.model.ptr, mujoco.mjtObj.mjOBJ_BODY, C.walker_name(name))
                              for ph in (legged, planar))
        np.testing.assert_allclose(planar.data.ptr.xquat[b_planar], legged.data.ptr.xquat[b_legged], atol=1e-9)
