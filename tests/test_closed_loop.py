"""Closed loop: the Seeker finds a transmitter (kinematic robot; then the real simulator), and the
path follower drives the real simulator's bases to waypoints."""

from __future__ import annotations

import numpy as np
import pytest
from _standin import TinyGP, make_obs, step_kinematic

from seeker.agent import Seeker, SeekerConfig
from seeker.planner import FollowerConfig, PathFollower, VelocityLimits
from sim.geometry import occupancy_grid
from sim.layout import Layout


def test_kinematic_closed_loop_finds_the_transmitter_behind_a_wall():
    lay = Layout(
        footprint=dict(size_x_m=20.0, size_y_m=12.0),
        walls=[dict(start_m=(10.0, 0.3), end_m=(10.0, 8.0))],
        pillars=[dict(origin_m=(5.0, 4.0), spacing_m=(1.0, 1.0), count=(1, 1))],
    )
    truth = occupancy_grid(lay, 0.05)
    tx = np.array([16.0, 3.0])

    def snr(p):  # free-space-like decay, 10 dB extra loss west of the wall
        return 35.0 - 20.0 * np.log10(max(np.linalg.norm(p - tx), 0.5)) - (10.0 if p[0] < 10.0 else 0.0)

    ag = Seeker(SeekerConfig(planner_params=dict(latency="zero", time_budget_s=150.0)),
                VelocityLimits(forward_m_s=1.0, backward_m_s=0.5, lateral_m_s=0.4, yaw_rad_s=0.8), seed=0, model=TinyGP())
    pose, dt = np.array([2.0, 2.0, 0.0]), 0.1
    ag.reset(make_obs(pose, 0.0, truth, snr))
    bumps, t_found = 0, None
    for k in range(1, 1500):
        cmd = ag.act(make_obs(pose, k * dt, truth, snr))
        pose, bump = step_kinematic(pose, cmd, dt, truth)
        bumps += bump
        if np.linalg.norm(pose[:2] - tx) < 2.0:
            t_found = k * dt
            break
    assert t_found is not None, f"not found; ended at {pose}"
    assert bumps < 20  # refused moves (into obstacles): a few steps at most


def _real_follow(base: str, waypoints, t_max_s: float):
    from sim.env import EnvConfig, make_env
    from sim.sensors import ConstantSnr
    from sim.walker.config import RobotConfig

    lay = Layout(footprint=dict(size_x_m=12.0, size_y_m=10.0))
    rc = RobotConfig(base=base)
    env = make_env(lay, rc, EnvConfig(time_limit_s=t_max_s + 5), start_pose=(2.0, 2.0, 0.0), seed=0, snr_sensor=ConstantSnr())
    lim = VelocityLimits(**rc.limits.model_dump())
    f = PathFollower(FollowerConfig(), lim)
    f.set_path(np.asarray(waypoints, dtype=float))
    ts = env.reset()
    visited = np.zeros(len(waypoints), dtype=bool)
    while float(ts.observation["time_s"]) < t_max_s and not ts.last():
        pose = ts.observation["pose"]
        visited |= np.linalg.norm(np.asarray(waypoints) - pose[:2], axis=1) < 0.6
        cmd, reached = f.command(pose)
        if reached:
            return True, visited, ts.observation["pose_true"]
        ts = env.step(cmd)
    return False, visited, ts.observation["pose_true"]


def test_follower_drives_the_planar_base_to_waypoints():
    wps = [[2.0, 2.0], [6.0, 2.0], [6.0, 6.0], [3.0, 7.0]]
    reached, visited, pose = _real_follow("planar", wps, 40.0)
    assert reached and visited.all()
    assert np.linalg.norm(pose[:2] - wps[-1]) < 0.6


def test_follower_drives_the_legged_base_to_waypoints():
    wps = [[2.0, 2.0], [5.0, 2.0], [5.0, 4.5]]
    reached, visited, pose = _real_follow("legged", wps, 30.0)
    assert reached and visited.all()
    assert np.linalg.norm(pose[:2] - wps[-1]) < 0.7


def test_planar_closed_loop_finds_the_transmitter_in_the_open_room(tmp_path):
    from scenarios.loader import load_scenario
    from scenarios.runner import run_scenario

    # Zero latency: the outcome must not depend on how loaded the test machine is.
    sc = load_scenario("scenarios/open_room.yaml", ["mission.time_budget_s=45", "mission.stop_at_source=true",
                                                     "seeker.planner_params.latency=zero"])
    summary = run_scenario(sc, tmp_path / "run")
    assert summary.status == "reached", summary
    assert summary.time_to_source_s < 45.0
    assert summary.collisions == 0 and summary.collisions_by_obstacle == {}


def test_robot_leaves_a_small_room_through_a_narrow_door():
    """A 5.7 x 5.7 m room with a 1.2 m door (the paper garage's stair cores): the body (1.06 x
    0.44 m bumper) must line up with the door; the robot must get out, not push the jamb."""
    lay = Layout(
        footprint=dict(size_x_m=14.0, size_y_m=40.0),
        walls=[
            dict(start_m=(0.3, 34.0), end_m=(6.0, 34.0), thickness_m=0.25),
            dict(start_m=(6.0, 34.0), end_m=(6.0, 39.7), thickness_m=0.25, openings=[dict(center_m=2.8, width_m=1.2)]),
        ],
    )
    truth = occupancy_grid(lay, 0.05)
    ag = Seeker(SeekerConfig(planner="frontier", planner_params=dict(latency="zero")),
                VelocityLimits(forward_m_s=1.0, backward_m_s=0.5, lateral_m_s=0.4, yaw_rad_s=0.8), seed=0, model=TinyGP())
    pose, dt = np.array([3.0, 37.0, 0.0]), 0.1
    ag.reset(make_obs(pose, 0.0, truth, lambda p: 20.0, max_range_m=30.0))
    t_out = None
    for k in range(1, 600):
        cmd = ag.act(make_obs(pose, k * dt, truth, lambda p: 20.0, max_range_m=30.0))
        pose, _ = step_kinematic(pose, cmd, dt, truth, radius_m=0.3)
        if pose[0] > 6.6:
            t_out = k * dt
            break
    assert t_out is not None and t_out < 45.0, pose


def test_transmitter_in_a_sealed_room_ends_not_reached_with_full_metrics(tmp_path, monkeypatch):
    """A transmitter that cannot be reached (a room with no door): the run explores, ends at the
    budget with status "not reached" and a complete run folder, and never crashes."""
    import json

    import pandas as pd
    import yaml

    from scenarios.loader import load_scenario
    from scenarios.runner import run_scenario

    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(tmp_path / "cache"))
    raw = yaml.safe_load(open("scenarios/open_room.yaml"))
    # Seal the east part of the room: a full-height wall from the south to the north outer wall.
    raw["layout"]["walls"] = [{"start_m": [8.0, 0.2], "end_m": [8.0, 9.8], "thickness_m": 0.2}]
    raw["radio"]["transmitter"]["position_m"] = [10.5, 5.0, 1.0]
    raw["mission"] = {"time_budget_s": 40.0, "goal_radius_m": 2.0, "stop_at_source": True}
    raw["seeker"]["planner_params"] = {"latency": "zero"}
    path = tmp_path / "sealed.yaml"
    path.write_text(yaml.safe_dump(raw))
    summary = run_scenario(load_scenario(path), tmp_path / "run")
    assert summary.status == "not reached" and summary.time_to_source_s is None
    assert summary.sim_time_s == pytest.approx(40.0, abs=0.1)
    assert summary.min_distance_m > 2.0  # the wall at x = 8 keeps it 2.5 m minus its half length away
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert saved["status"] == "not reached" and saved["n_measurements"] > 0
    df = pd.read_parquet(tmp_path / "run" / "metrics.parquet")
    assert df["time_s"].iloc[-1] == pytest.approx(40.0, abs=0.1)
    assert df[["x_m", "y_m", "distance_m"]].notna().all().all()
    # it explored: it did not stand still at the start
    assert df["x_m"].max() - df["x_m"].min() > 2.0 or df["y_m"].max() - df["y_m"].min() > 2.0
