"""Getting up after a fall: the self-righting routine from dropped-and-settled falls, and the env's
fall -> recovering -> recovered events (the episode goes on), or fallen when recovery is off."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from sim import constants as C
from sim.env import EnvConfig, EpisodeStatus, make_env
from sim.layout import Footprint, Layout
from sim.walker.config import RobotConfig
from sim.walker.controllers import make_controller
from sim.walker.recovery import DONE, FAILED, RUNNING, RecoveryConfig, SelfRighting, drop
from sim.world import build_physics

LEGGED = RobotConfig()
ENABLED = RecoveryConfig(enabled=True)
ROOM = Layout(footprint=Footprint(size_x_m=12.0, size_y_m=10.0))


def _run_righting(ph, config=ENABLED, limit_s=30.0) -> tuple[str, SelfRighting]:
    ctl_dt = LEGGED.control_period_s
    n_sub = int(round(ctl_dt / ph.model.opt.timestep))
    r = SelfRighting(config, LEGGED.gait.standing_height_m, ctl_dt)
    r.start(ph)
    status = RUNNING
    for _ in range(int(limit_s / ctl_dt)):
        status = r.step(ph)
        if status != RUNNING:
            break
        ph.step(n_sub)
    return status, r


@pytest.mark.parametrize("roll_deg", [95.0, -100.0, 175.0, -150.0, 30.0])
def test_gets_up_from_side_back_and_belly(roll_deg):
    ph = build_physics(None, LEGGED)
    drop(ph, math.radians(roll_deg), pitch_rad=0.2)
    assert ph.fallen(LEGGED.fall_min_height_m, LEGGED.fall_max_tilt_rad) or roll_deg == 30.0  # 30 deg: it lands on its feet or belly
    status, r = _run_righting(ph)
    assert status == DONE, f"not up after {r.maneuvers} maneuvers (last {r.last_maneuver})"
    # independent of the routine's own test: upright and at standing height
    assert ph.torso_tilt_rad() < 0.3 and ph.torso_height() > 0.4
    # ... and the trot walks off from there
    ctl = make_controller(LEGGED)
    ctl.reset(ph)
    x0 = ph.base_position().copy()
    for _ in range(int(3.0 / LEGGED.control_period_s)):
        ctl.apply(ph, [0.5, 0.0, 0.0])
        ph.step(10)
    assert not ph.fallen(LEGGED.fall_min_height_m, LEGGED.fall_max_tilt_rad)
    assert np.linalg.norm(ph.base_position()[:2] - x0[:2]) > 0.8


def test_random_falls_recovered():
    """Twelve random orientations (seeded): every settled fall is righted."""
    rng = np.random.default_rng(11)
    ph = build_physics(None, LEGGED)
    failures = []
    for roll, pitch in zip(rng.uniform(-math.pi, math.pi, 12), rng.uniform(-0.4, 0.4, 12), strict=True):
        drop(ph, roll, pitch)
        status, _ = _run_righting(ph)
        if status != DONE:
            failures.append((round(math.degrees(roll)), round(math.degrees(pitch))))
    assert not failures


def test_gives_up_after_max_maneuvers():
    ph = build_physics(None, LEGGED)
    drop(ph, math.pi)  # on its back: one whip only gets it onto a side
    status, r = _run_righting(ph, RecoveryConfig(enabled=True, max_maneuvers=1))
    assert status == FAILED and r.maneuvers == 1 and r.last_maneuver == "back_whip"


def test_recovery_config_is_validated():
    with pytest.raises(ValidationError, match="max_maneuvers"):
        RecoveryConfig(max_maneuvers=0)
    with pytest.raises(ValidationError, match="side_tilt_rad"):
        RecoveryConfig(side_tilt_rad=2.0)
    with pytest.raises(ValueError, match="legged"):
        SelfRighting(RecoveryConfig(), 0.48, 0.02).start(build_physics(None, RobotConfig(base="planar")))
    with pytest.raises(ValueError, match="legged"):
        drop(build_physics(None, RobotConfig(base="planar")), 1.0)


def _knock_over(env, roll=1.5):
    x, y, _ = env.physics.base_position()
    env.physics.place_base([x, y, 0.35], [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    env.physics.forward()


def test_env_fall_then_recovered_episode_goes_on():
    env = make_env(ROOM, LEGGED, EnvConfig(recovery=RecoveryConfig(enabled=True)), start_pose=(6.0, 5.0, 0.0))
    ts = env.reset()
    assert not ts.observation[C.OBS_RECOVERING]
    _knock_over(env)
    recovering = []
    for _ in range(int(30.0 * 20)):
        ts = env.step([0.8, 0.0, 0.0])  # ignored while it gets up
        recovering.append(bool(ts.observation[C.OBS_RECOVERING]))
        assert not ts.last()
        if env.stats["recoveries"]:
            break
    kinds = [e[1] for e in env.events]
    assert kinds.count("fall") == 1 and kinds.count("recovered") == 1
    assert env.stats["falls"] == 1 and env.stats["recoveries"] == 1 and env.status == EpisodeStatus.RUNNING
    assert any(recovering) and not recovering[-1]
    assert 0.0 < env.stats["recovery_time_s"] < 30.0
    # commands act again: it walks
    x0 = ts.observation[C.OBS_POSE_TRUE][:2].copy()
    for _ in range(60):
        ts = env.step([0.5, 0.0, 0.0])
    assert not ts.last() and np.linalg.norm(ts.observation[C.OBS_POSE_TRUE][:2] - x0) > 0.8


@pytest.mark.parametrize("recovery", [RecoveryConfig(), RecoveryConfig(enabled=True, max_recoveries=0)])
def test_env_fall_ends_episode_without_recovery(recovery):
    env = make_env(ROOM, LEGGED, EnvConfig(recovery=recovery), start_pose=(6.0, 5.0, 0.0))
    env.reset()
    _knock_over(env)
    ts = env.step([0.0, 0.0, 0.0])
    assert ts.last() and env.status == EpisodeStatus.FALLEN and env.stats["falls"] == 1
    assert "fall" not in [e[1] for e in env.events]
