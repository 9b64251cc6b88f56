"""Planner algorithms against independent references: scipy EI, brute-force orienteering, and a
two-branch corridor where the non-myopic local policy must choose the unexplored branch."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from _lidar import cast_scan
from _standin import TinyGP
from scipy.stats import norm

from seeker.planner import (
    PlanContext,
    PlannerConfig,
    expected_improvement,
    make_planner,
    orienteer,
    plan_global,
    plan_local,
    select_plan,
)
from seeker.planner.base import Plan
from seeker.world import WorldBelief, WorldConfig
from sim.geometry import occupancy_grid
from sim.layout import Layout


def test_expected_improvement_matches_scipy():
    rng = np.random.default_rng(0)
    mu, var = rng.normal(0.5, 0.3, 200), rng.uniform(1e-4, 1.0, 200)
    inc, xi = 0.6, 0.05
    sd = np.sqrt(var)
    z = (mu - inc - xi) / sd
    ref = (mu - inc - xi) * norm.cdf(z) + sd * norm.pdf(z)
    np.testing.assert_allclose(expected_improvement(mu, var, inc, xi), ref, rtol=1e-10, atol=1e-14)
    # and EI is E[max(f - inc - xi, 0)] by Monte Carlo for one point
    f = rng.normal(0.7, 0.2, 400_000)
    mc = np.mean(np.maximum(f - inc - xi, 0))
    assert abs(expected_improvement(np.array([0.7]), np.array([0.04]), inc, xi)[0] - mc) < 2e-3
    # zero variance: max(I, 0)
    np.testing.assert_allclose(expected_improvement(np.array([1.0, 0.0]), np.zeros(2), 0.5, 0.0), [0.5, 0.0])


def _brute_force(t0, tt, reward, budget, tau):
    best = 0.0
    c = len(reward)
    for r in range(1, c + 1):
        for perm in itertools.permutations(range(c), r):
            t, v = 0.0, 0.0
            prev = None
            for j in perm:
                t += t0[j] if prev is None else tt[prev, j]
                v += np.exp(-t / tau) * reward[j]
                prev = j
            if t <= budget:
                best = max(best, v)
    return best


@pytest.mark.parametrize("seed", range(6))
def test_orienteering_respects_budget_and_is_near_optimal(seed):
    rng = np.random.default_rng(seed)
    c = 6
    pts = rng.uniform(0, 40, (c, 2))
    start = np.array([20.0, 20.0])
    t0 = np.linalg.norm(pts - start, axis=1) / 0.8
    tt = np.linalg.norm(pts[:, None] - pts[None], axis=-1) / 0.8
    reward = rng.uniform(0.05, 1.0, c)
    budget, tau = 60.0, 40.0
    seq, val = orienteer(t0, tt, reward, budget, tau)
    # budget: arrival at the last frontier within the remaining time
    arrival = t0[seq[0]] + sum(tt[a, b] for a, b in zip(seq[:-1], seq[1:], strict=True)) if seq else 0.0
    assert arrival <= budget + 1e-9
    assert len(set(seq)) == len(seq)
    opt = _brute_force(t0, tt, reward, budget, tau)
    assert val <= opt + 1e-9
    assert val >= 0.95 * opt


def _corridor_world():
    """A T-junction: the robot at the stem's top, branches west and east (each 1.2 m wide)."""
    lay = Layout(
        footprint=dict(size_x_m=24.0, size_y_m=10.0),
        walls=[
            dict(start_m=(0.3, 4.0), end_m=(10.5, 4.0)), dict(start_m=(13.5, 4.0), end_m=(23.7, 4.0)),
            dict(start_m=(0.3, 6.5), end_m=(23.7, 6.5)),
            dict(start_m=(10.5, 0.3), end_m=(10.5, 4.0)), dict(start_m=(13.5, 0.3), end_m=(13.5, 4.0)),
        ],
    )
    truth = occupancy_grid(lay, 0.05)
    w = WorldBelief(WorldConfig(), np.array([12.0, 5.2]))
    # a short-range lidar leaves both branch ends unexplored (frontiers there)
    for p in [(12.0, 5.2, 0.0), (12.0, 2.0, 0.0), (8.0, 5.2, 0.0), (16.0, 5.2, 0.0)]:
        r, h, d = cast_scan(truth, np.array(p), n_rays=360, max_range_m=6.0)
        w.integrate(np.array(p), r, h, d)
    return w, truth


def _ctx(w, model, pose, **kw):
    local = w.local_roadmap(pose[:2])
    model.set_local_roadmap(local)
    return PlanContext(time_s=0.0, pose=pose, world=w, model=model, local=local, incumbent=kw.get("incumbent", 0.3),
                       time_remaining_s=kw.get("remaining", 600.0), rng=np.random.default_rng(0))


@pytest.mark.parametrize("measured_side", ["west", "east"])
def test_local_policy_prefers_the_unmeasured_branch(measured_side):
    w, truth = _corridor_world()
    gp = TinyGP()
    sign = -1 if measured_side == "west" else 1
    # the robot came along the measured branch: equal values there, nothing on the other side
    for x in np.arange(0.0, 7.01, 0.25):
        gp.add_measurement(np.array([12.0 + sign * x, 5.2]), 0.4, 0.0)
    pose = np.array([12.0, 5.2, 0.0])
    plan = plan_local(_ctx(w, gp, pose), PlannerConfig(horizon_steps=6, beam_width=8))
    assert plan is not None and plan.policy == "local"
    end = plan.waypoints_m[-1]
    assert np.sign(end[0] - 12.0) == -sign, plan.waypoints_m
    # the path never touches a true obstacle
    wp = plan.waypoints_m
    for a, b in zip(wp[:-1], wp[1:], strict=True):
        seg = a + (b - a) * np.linspace(0, 1, 60)[:, None]
        assert not np.any(truth.is_occupied(seg)), (a, b)


def test_non_myopic_path_does_not_collect_reward_twice():
    """Conditioning on the path's own hypothetical measurements: the best 2-step path must not be
    'stay in place' even when one node is far more uncertain, i.e. the UCB of a visited node
    drops after the hypothetical measurement there."""
    w, truth = _corridor_world()
    gp = TinyGP()
    pose = np.array([12.0, 5.2, 0.0])
    ctx = _ctx(w, gp, pose)
    p0 = gp.predict_local()
    i = int(np.argmin(np.linalg.norm(ctx.local.positions_m - [13.0, 5.0], axis=1)))
    p1 = gp.predict_local(ctx.local.positions_m[[i]], p0.mean[[i]])
    assert p1.var[i] < 0.05 * p0.var[i]  # the reference model itself conditions
    plan = plan_local(ctx, PlannerConfig(horizon_steps=5, beam_width=6))
    nodes = plan.info["nodes"]
    assert len(nodes) == len(set(nodes)) == 6


def test_global_policy_respects_budget_and_prefers_high_ei():
    w, truth = _corridor_world()
    gp = TinyGP()
    for x in np.arange(7.0, 17.01, 0.5):
        gp.add_measurement(np.array([x, 5.2]), 0.3, 0.0)
    pose = np.array([12.0, 5.2, 0.0])
    plan = plan_global(_ctx(w, gp, pose), PlannerConfig())
    assert plan is not None
    assert len(plan.targets_m) >= 1
    # with a tiny budget only frontiers within reach may be planned
    ctx = _ctx(w, gp, pose, remaining=5.0)
    tiny = plan_global(ctx, PlannerConfig())
    if tiny is not None:
        from seeker.planner.global_policy import frontier_graph

        _, pos, _, s, d, _ = frontier_graph(ctx)
        for t in tiny.targets_m:
            j = int(np.argmin(np.linalg.norm(pos - t, axis=1)))
            assert d[j] <= 5.0
    # a strong measurement near the east end raises the EI of the east frontiers
    gp.add_measurement(np.array([17.0, 5.2]), 0.9, 0.0)
    east = plan_global(_ctx(w, gp, pose, incumbent=0.3), PlannerConfig())
    assert east.targets_m[0][0] > 12.0


def test_selection_is_argmax_of_success_times_utility_with_hysteresis():
    a = Plan("local", np.zeros((2, 2)), utility=1.0, p_success=0.5)
    b = Plan("global", np.zeros((2, 2)), utility=0.6, p_success=1.0)
    assert select_plan([a, b], None, 0.0) is b
    assert select_plan([a, b], "local", 0.3) is a  # b beats a by 20 % only
    assert select_plan([a, b], "local", 0.1) is b
    assert select_plan([None, None], None, 0.0) is None


def test_registry_and_baselines_produce_plans():
    w, truth = _corridor_world()
    gp = TinyGP()
    gp.add_measurement(np.array([12.0, 5.2]), 0.3, 0.0)
    pose = np.array([12.0, 5.2, 0.0])
    for name in ("hierarchical", "greedy", "frontier", "lawnmower"):
        plan = make_planner(name, PlannerConfig()).plan(_ctx(w, gp, pose))
        assert plan is not None, name
        assert plan.waypoints_m.shape[1] == 2 and np.all(np.isfinite(plan.waypoints_m))
    with pytest.raises(ValueError, match="unknown planner 'nope'"):
        make_planner("nope")
    with pytest.raises(ValueError):
        PlannerConfig(beta=-1)
    with pytest.raises(ValueError):
        PlannerConfig(bogus=1)


def _hall_with_a_door(size_m, wall_x_m, door_center_m, start_xy, scan_poses) -> WorldBelief:
    """A hall of ``size_m`` (x, y) closed in the east by a wall at x = ``wall_x_m`` with one 1.2 m
    door centred at y = ``door_center_m``, mapped by 720-ray scans from ``scan_poses`` [(x, y, yaw)]."""
    sx, sy = size_m
    lay = Layout(
        footprint=dict(size_x_m=sx, size_y_m=sy),
        outer_walls=dict(thickness_m=0.3),
        walls=[dict(start_m=(wall_x_m, 0.3), end_m=(wall_x_m, sy - 0.3), thickness_m=0.25,
                    openings=[dict(center_m=door_center_m, width_m=1.2)])],
    )
    truth = occupancy_grid(lay, 0.05)
    w = WorldBelief(WorldConfig(), np.array(start_xy))
    for p in scan_poses:
        r, h, d = cast_scan(truth, np.array(p), n_rays=720)
        w.integrate(np.array(p), r, h, d)
    return w


def _room_behind_door():
    """A 20 x 12 m hall; a wall at x = 12 with one 1.2 m door (y 5.4-6.6) closes a room in the
    east. Long-range scans from both sides leave no frontier inside the hall and room."""
    poses = [(3.0, 3.0, 0.0), (3.0, 9.0, 0.0), (8.0, 6.0, 0.0), (10.5, 6.0, 0.0), (13.5, 6.0, 0.0), (16.0, 3.0, 0.0), (16.0, 9.0, 0.0)]
    return _hall_with_a_door((20.0, 12.0), 12.0, 5.7, (6.0, 6.0), poses)


def test_exploitation_targets_the_unmeasured_room_behind_a_strong_door():
    w = _room_behind_door()
    gp = TinyGP()
    # the west hall is measured all over (every 1.5 m), the values rising towards the door; the
    # room is not
    for x in np.arange(1.0, 11.01, 1.5):
        for y in np.arange(1.0, 11.01, 1.5):
            gp.add_measurement(np.array([x, y]), 0.2 + 0.09 * x - 0.05 * abs(y - 6.0), 0.0)
    gp.add_measurement(np.array([11.0, 6.0]), 1.6, 0.0)
    pose = np.array([10.5, 6.0, 0.0])
    meas = np.array([p for p, _ in gp._pts.values()])
    inc = float(np.max(gp.predict(meas).mean))
    assert inc > PlannerConfig().exploit_threshold  # strong signal at the door: the exploitation phase
    ctx = _ctx(w, gp, pose, incumbent=inc)
    ctx.measured_xy, ctx.best_xy = meas, meas[int(np.argmax(gp.predict(meas).mean))]
    fr = w.roadmap.frontier_positions()
    inside_fr = fr[(fr[:, 0] > 0.5) & (fr[:, 0] < 19.5) & (fr[:, 1] > 0.5) & (fr[:, 1] < 11.5)] if len(fr) else fr
    assert len(inside_fr) == 0, inside_fr  # the room was seen: no frontier left in it
    plan = plan_global(ctx, PlannerConfig())
    assert plan is not None
    # the first target lies in the room (east of the wall), away from every measurement
    first = plan.targets_m[0]
    assert first[0] > 12.3, plan.targets_m
    assert np.min(np.linalg.norm(meas - first, axis=1)) >= 2.0
    # the path to it goes through the door
    wp = plan.waypoints_m
    crossing = [a[1] + (b[1] - a[1]) * (12 - a[0]) / (b[0] - a[0]) for a, b in zip(wp[:-1], wp[1:], strict=True) if (a[0] - 12) * (b[0] - 12) < 0]
    assert crossing and all(5.4 < y < 6.6 for y in crossing), wp
    # below the exploitation threshold the unmeasured room is not a global target (frontiers only)
    off = plan_global(ctx, PlannerConfig(exploit_threshold=10.0))
    assert off is None or all(np.min(np.linalg.norm(fr - t, axis=1)) < 1e-6 for t in off.targets_m)


def _long_hall_with_a_door():
    """A 40 x 8 m hall; a wall at x = 34 with a 1.2 m door near its south end (y 1.0-2.2) closes
    a room in the east. The robot starts at the west end; scans along the hall map it all."""
    poses = [(x, y, 0.0) for x in np.arange(2.0, 33.1, 3.0) for y in (2.0, 6.0)]
    return _hall_with_a_door((40.0, 8.0), 34.0, 1.3, (2.0, 6.0), poses)


def _dense_points(wps: np.ndarray, step_m: float) -> np.ndarray:
    pts = [wps[0]]
    for a, b in zip(wps[:-1], wps[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step_m)), 1)
        pts.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.asarray(pts)


def test_far_door_does_not_zero_the_global_plan():
    # the global plan's path is clear end to end, so its success probability is not zeroed by a
    # straight node-to-node segment far ahead (a door seen from 30 m away)
    w = _long_hall_with_a_door()
    gp = TinyGP()
    for x in np.arange(1.0, 33.1, 1.0):  # the hall is measured all over: the room's frontiers win
        for y in (2.0, 4.0, 6.0):
            gp.add_measurement(np.array([x, y]), 0.2, 0.0)
    pose = np.array([2.0, 6.0, 0.0])
    plan = plan_global(_ctx(w, gp, pose, incumbent=0.2), PlannerConfig())
    assert plan is not None
    assert plan.targets_m[0][0] > 34.0, plan.targets_m  # the room behind the door
    # independent check on the grid: every point of the path (after the robot's own radius) lies
    # in a cell that is not within the robot radius of an obstacle
    g = w.grid
    pts = _dense_points(plan.waypoints_m, 0.5 * g.resolution_m)
    pts = pts[np.linalg.norm(pts - pose[:2], axis=1) > g.config.robot_radius_m]
    iy, ix = g.index(pts)
    assert not g.inflated[iy, ix].any(), pts[g.inflated[iy, ix]][:3]
    assert plan.p_success > 0.0


@pytest.mark.parametrize("policies", ["local", "global"])
def test_hierarchical_policy_ablation_uses_only_the_named_policy(policies):
    w, truth = _corridor_world()
    gp = TinyGP()
    gp.add_measurement(np.array([12.0, 5.2]), 0.3, 0.0)
    pose = np.array([12.0, 5.2, 0.0])
    both = make_planner("hierarchical", PlannerConfig()).plan(_ctx(w, gp, pose))
    plan = make_planner("hierarchical", PlannerConfig(policies=policies)).plan(_ctx(w, gp, pose))
    assert both is not None and set(both.info["values"]) == {"local", "global"}
    assert plan is not None and plan.policy == policies
    assert set(plan.info["values"]) == {policies}
    with pytest.raises(ValueError):
        PlannerConfig(policies="neither")
