"""Seeker agent: observation contract, skipped inputs, compute latency, stuck recovery, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from _standin import TinyGP, make_obs, step_kinematic

from seeker.agent import Seeker, SeekerConfig, top_k_desc
from seeker.planner import VelocityLimits
from seeker.readings import OBSERVATION_KEYS, Readings, ReadingsError
from sim import constants as C
from sim.geometry import occupancy_grid
from sim.layout import Layout

LAYOUT = Layout(footprint=dict(size_x_m=14.0, size_y_m=10.0), walls=[dict(start_m=(7.0, 0.3), end_m=(7.0, 6.0))])
TRUTH = occupancy_grid(LAYOUT, 0.05)
TX = np.array([11.0, 2.0])
LIMITS = VelocityLimits(forward_m_s=1.0, backward_m_s=0.5, lateral_m_s=0.4, yaw_rad_s=0.8)


def _snr(p):
    return 30.0 - 20.0 * np.log10(max(np.linalg.norm(p - TX), 0.5))


def _cfg(**planner):
    return SeekerConfig(planner_params=dict(latency="zero", **planner))


def test_observation_keys_match_sim_constants():
    expected = {
        "time_s": C.OBS_TIME, "pose": C.OBS_POSE, "lidar_ranges_m": C.OBS_LIDAR_RANGES, "lidar_hit": C.OBS_LIDAR_HIT,
        "lidar_directions": C.OBS_LIDAR_DIRECTIONS, "lidar_fresh": C.OBS_LIDAR_FRESH, "snr_db": C.OBS_SNR,
        "snr_fresh": C.OBS_SNR_FRESH, "antenna_height_m": C.OBS_ANTENNA_HEIGHT,
    }
    assert OBSERVATION_KEYS == expected
    assert C.OBS_POSE_TRUE not in OBSERVATION_KEYS.values()


def test_readings_validation():
    obs = make_obs(np.array([2.0, 2.0, 0.0]), 0.0, TRUTH, _snr)
    r = Readings.from_observation(obs)
    assert r.has_snr and r.has_scan and r.pose.shape == (3,)
    bad = dict(obs)
    del bad["pose"]
    with pytest.raises(ReadingsError, match="'pose'"):
        Readings.from_observation(bad)
    bad = dict(obs, lidar_hit=np.zeros(3, dtype=bool))
    with pytest.raises(ReadingsError, match="lidar"):
        Readings.from_observation(bad)
    nolidar = {k: v for k, v in obs.items() if not k.startswith("lidar")}
    assert not Readings.from_observation(nolidar).has_scan


def test_nan_snr_and_missing_lidar_are_skipped_and_counted():
    ag = Seeker(_cfg(), LIMITS, seed=0, model=TinyGP())
    pose = np.array([2.0, 2.0, 0.0])
    ag.reset(make_obs(pose, 0.0, TRUTH, _snr))
    n0 = ag.model.stats.n_measurements
    ag.act(make_obs(pose, 0.1, TRUTH, _snr, snr=False))  # fresh but NaN
    empty = make_obs(pose, 0.2, TRUTH, _snr)
    empty.update(lidar_ranges=np.full(180, np.nan))
    cmd = ag.act(empty)
    assert np.all(np.isfinite(cmd))
    c = ag.telemetry()["counters"]
    assert c["snr_skipped"] == 1 and c["lidar_dropouts"] == 1
    assert ag.model.stats.n_measurements == n0 + 1  # only the finite sample of the last step


def test_measured_latency_delays_plan_activation():
    cfg = SeekerConfig(planner_params=dict(latency="measured", cpu_factor=1000.0))
    ag = Seeker(cfg, LIMITS, seed=0, model=TinyGP())
    pose = np.array([2.0, 2.0, 0.0])
    ag.reset(make_obs(pose, 0.0, TRUTH, _snr))
    ag.act(make_obs(pose, 0.1, TRUTH, _snr))
    assert ag.pending is not None and ag.active is None
    delay = ag.pending_at_s - 0.1
    # The delay is the replan's process CPU time (not its wall time) times cpu_factor.
    assert delay == pytest.approx(1000.0 * ag.last_plan_cpu_s)
    assert 0.0 < ag.last_plan_cpu_s <= ag.last_plan_wall_s * 1.05 + 1e-3
    ag.act(make_obs(pose, 0.1 + 0.5 * delay, TRUTH, _snr))
    assert ag.active is None  # still thinking
    ag.act(make_obs(pose, 0.1 + delay + 1e-6, TRUTH, _snr))
    assert ag.active is not None
    zero = Seeker(_cfg(), LIMITS, seed=0, model=TinyGP())
    zero.reset(make_obs(pose, 0.0, TRUTH, _snr))
    zero.act(make_obs(pose, 0.1, TRUTH, _snr))
    assert zero.active is not None and zero.pending is None


def test_stuck_robot_backs_off_within_a_few_seconds():
    ag = Seeker(_cfg(), LIMITS, seed=0, model=TinyGP())
    pose = np.array([2.0, 2.0, 0.0])
    ag.reset(make_obs(pose, 0.0, TRUTH, _snr))
    dt, t = 0.1, 0.0
    pushing = 0.0
    for _ in range(100):  # the robot is held in place (e.g. caught on an unseen obstacle)
        t += dt
        cmd = ag.act(make_obs(pose, t, TRUTH, _snr))
        if ag.counters["stuck"] == 0 and np.linalg.norm(cmd[:2]) > 0.1:
            pushing += dt
    assert ag.counters["stuck"] >= 1
    assert pushing <= ag.config.stuck_time_s + 1.0


def _run(seed, steps=150):
    ag = Seeker(_cfg(), LIMITS, seed=seed, model=TinyGP())
    pose = np.array([2.0, 2.0, 0.0])
    ag.reset(make_obs(pose, 0.0, TRUTH, _snr))
    cmds = []
    for k in range(1, steps):
        cmd = ag.act(make_obs(pose, 0.1 * k, TRUTH, _snr))
        pose, _ = step_kinematic(pose, cmd, 0.1, TRUTH)
        cmds.append(cmd)
    return np.array(cmds), ag.telemetry()


def test_zero_latency_runs_are_deterministic_and_telemetry_is_complete():
    a, tel = _run(0)
    b, _ = _run(0)
    np.testing.assert_array_equal(a, b)
    for k in ("policy", "plan_waypoints_m", "frontiers_m", "local_nodes_m", "local_mean", "local_var",
              "model_time_s", "planner_time_s", "planner_cpu_s", "n_measurements", "counters"):
        assert k in tel
    assert 0.0 < tel["planner_cpu_s"] and tel["counters"]["plans"] > 0
    assert tel["plan_waypoints_m"].ndim == 2 and tel["plan_waypoints_m"].shape[1] == 2
    assert len(tel["local_nodes_m"]) == len(tel["local_mean"]) == len(tel["local_var"])
    assert tel["n_measurements"] == 150


def test_config_validation():
    with pytest.raises(ValueError):
        SeekerConfig(planner="nope_extra_field", bogus=1)
    with pytest.raises(ValueError, match="hierarchical"):  # the message lists the planners
        SeekerConfig(planner="nope")
    ag = Seeker(SeekerConfig(), limits=VelocityLimits(lateral_m_s=0.3))
    assert ag.limits.lateral_m_s == 0.3 and Seeker(SeekerConfig()).limits == VelocityLimits()
    assert not ag.started
    with pytest.raises(RuntimeError, match="reset"):
        ag.act(make_obs(np.zeros(3), 0.0, TRUTH, _snr))


def test_metrics_recorder_against_hand_computed_series():
    from scenarios.metrics import MetricsRecorder

    rec = MetricsRecorder(transmitter_m=(10.0, 0.0, 1.0), goal_radius_m=2.0)
    xs = [0.0, 4.0, 8.5, 9.0, 3.0]
    snr = [1.0, float("nan"), 5.0, 3.0, 2.0]
    fresh = [True, True, True, False, True]  # the NaN sample and the stale one do not count
    for k, (x, s, f) in enumerate(zip(xs, snr, fresh, strict=True)):
        rec.record(0.5 * k, (x, 0.0, 0.0), s, f, {"policy": "local", "n_measurements": k})
    df = rec.frame()
    np.testing.assert_allclose(df["distance_m"], [10.0, 6.0, 1.5, 1.0, 7.0])
    np.testing.assert_allclose(df["cumulative_snr"], [1.0, 1.0, 6.0, 6.0, 8.0])
    np.testing.assert_allclose(df["max_snr_db"], [1.0, 1.0, 5.0, 5.0, 5.0])
    s = rec.summary(falls=0, collisions=2)
    assert rec.reached and s.time_to_source_s == 1.0
    assert s.min_distance_m == 1.0 and s.max_snr_db == 5.0 and s.cumulative_snr == 8.0
    assert s.collisions == 2
    with pytest.raises(ValueError, match="pose_true"):
        rec.record(3.0, (np.nan, 0.0), 1.0, True)
    assert len(rec.frame()) == 5  # the bad row was not added
    never = MetricsRecorder((100.0, 100.0))
    never.record(0.0, (0.0, 0.0), float("nan"), False)
    assert not never.reached and never.summary().time_to_source_s is None
    assert never.summary().max_snr_db is None


@pytest.mark.parametrize("m, k", [(0, 5), (3, 5), (5, 5), (40, 1), (40, 7), (300, 20)])
def test_top_k_desc_equals_a_stable_sort_with_ties(m, k):
    """The incumbent's top k (a partition) equals a full stable descending sort, ties included:
    values drawn from a few levels, so the k-th value is tied across the cut."""
    rng = np.random.default_rng(m + k)
    for _ in range(20):
        v = rng.integers(0, 4, m).astype(float) - 0.5 * rng.integers(0, 2, m)  # [m] heavy ties
        np.testing.assert_array_equal(top_k_desc(v, k), np.argsort(-v, kind="stable")[:k])
    v = rng.normal(size=m)
    np.testing.assert_array_equal(top_k_desc(v, k), np.argsort(-v)[:k])
