"""StaticRayCaster against MuJoCo's mj_multiRay: the same distances and geoms, bit for bit, for
rays from random points of two garages (horizontal, tilted and steep rays, three cutoffs)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim import constants as C
from sim.env import make_env
from sim.layout import Ramp
from sim.random_garage import find_free_pose, random_layout
from sim.raycast import StaticRayCaster
from sim.walker.config import RobotConfig

N_RAYS = 240


def _world(layout, base="planar"):
    pose = find_free_pose(layout, np.random.default_rng(0), radius_m=1.0)
    env = make_env(layout, RobotConfig(base=base), start_pose=pose, seed=0)
    env.reset()
    return env


def _rays(rng, kind):
    v = rng.normal(size=(N_RAYS, 3))
    if kind == "horizontal":
        v[:, 2] = 0.0
    elif kind == "tilted":
        v[:, 2] = rng.uniform(-0.4, 0.4, N_RAYS)
    elif kind == "steep":
        v[:, :2] *= 1e-7  # near vertical: no azimuth to cull by
    return np.ascontiguousarray(v / np.linalg.norm(v, axis=1, keepdims=True))


def _with_ramp(layout):
    """``layout`` with a yawed ramp (a pitched and yawed box) in its middle."""
    x0, y0, x1, y1 = layout.bounds_m
    ramp = Ramp(center_m=((x0 + x1) / 2, (y0 + y1) / 2), length_m=8.0, width_m=3.0, rise_m=1.2, yaw_deg=30.0)
    return layout.model_copy(update={"ramps": [*layout.ramps, ramp]})


@pytest.mark.parametrize("layout", [random_layout(3), _with_ramp(random_layout(5))], ids=["random_3", "random_5_ramp"])
def test_same_hits_as_mj_multiray(layout):
    env = _world(layout)
    m, d = env.physics.model.ptr, env.physics.data.ptr
    groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
    groups[[0, 3]] = 1
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, C.walker_name(C.ROOT_BODY))
    caster = StaticRayCaster.for_model(m, groups, root)
    assert caster is not None and len(caster.geom_ids) > 10
    rng = np.random.default_rng(1)
    x0, y0, x1, y1 = layout.bounds_m
    gid_ref, dist_ref = np.zeros(N_RAYS, np.int32), np.zeros(N_RAYS)
    gid, dist = np.zeros(N_RAYS, np.int32), np.zeros(N_RAYS)
    hits = 0
    for trial in range(90):
        pnt = np.array([rng.uniform(x0 - 2, x1 + 2), rng.uniform(y0 - 2, y1 + 2), rng.uniform(0.05, 3.5)])
        dirs = _rays(rng, ("horizontal", "tilted", "steep", "any")[trial % 4])
        cutoff = (30.0, 4.0, 1e9)[trial % 3]
        mujoco.mj_multiRay(m, d, pnt, dirs.reshape(-1), groups, 1, root, gid_ref, dist_ref, None, N_RAYS, cutoff)
        caster.cast(pnt, dirs, cutoff, gid, dist)
        # MuJoCo may report a hit beyond the cutoff; the caster reports none there
        ref_in = (gid_ref >= 0) & (dist_ref <= cutoff)
        np.testing.assert_array_equal(gid >= 0, ref_in)
        np.testing.assert_array_equal(gid[ref_in], gid_ref[ref_in])
        np.testing.assert_array_equal(dist[ref_in], dist_ref[ref_in])  # bit for bit
        hits += int(ref_in.sum())
    assert hits > 0.5 * 90 * N_RAYS


def test_lidar_scans_equal_mj_multiray():
    """The env's lidar (the caster) against mj_multiRay from the same site along the same rays."""
    env = _world(random_layout(1), base="legged")
    lidar = env.lidar
    cfg = lidar.config
    m, d = env.physics.model.ptr, env.physics.data.ptr
    for _ in range(10):
        env.step([0.4, 0.0, 0.5])
        origin, rot = lidar.site_frame(d)
        dirs = np.ascontiguousarray(lidar.directions @ rot.T)
        gid, dist = np.zeros(lidar.n_rays, np.int32), np.zeros(lidar.n_rays)
        groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
        groups[list(cfg.geom_groups)] = 1
        root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, C.walker_name(C.ROOT_BODY))
        mujoco.mj_multiRay(m, d, origin, dirs.reshape(-1), groups, 1, root, gid, dist, None, lidar.n_rays,
                           cfg.max_range_m)
        ref = np.where((gid >= 0) & (dist <= cfg.max_range_m), dist, np.inf)
        np.testing.assert_array_equal(lidar.true_ranges(d), ref)


def test_moving_geoms_keep_mj_multiray():
    """With every geom group the rays meet the legs, which move: no caster."""
    env = _world(random_layout(0), base="legged")
    m = env.physics.model.ptr
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, C.walker_name(C.ROOT_BODY))
    assert StaticRayCaster.for_model(m, None, root) is None
