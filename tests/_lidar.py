"""Test helper: a numpy ray caster on a ground-truth boolean grid (independent of seeker.world)."""

from __future__ import annotations

import numpy as np


def cast_scan(truth, pose, n_rays=180, max_range_m=20.0, step_m=0.02):
    """Ranges, hit flags and body-frame directions of a planar scan on ``truth``
    (sim.geometry.OccupancyGrid) from ``pose`` [3], marching at ``step_m``."""
    ang = np.linspace(-np.pi, np.pi, n_rays, endpoint=False)
    dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)  # [n, 3] body frame
    wa = ang + pose[2]
    t = np.arange(0.0, max_range_m, step_m)
    pts = pose[None, None, :2] + np.stack([np.cos(wa), np.sin(wa)], 1)[:, None, :] * t[None, :, None]
    occ = truth.is_occupied(pts.reshape(-1, 2)).reshape(n_rays, len(t))
    hit = occ.any(axis=1)
    first = np.where(hit, occ.argmax(axis=1), len(t) - 1)
    ranges = np.where(hit, t[first], max_range_m)
    return ranges, hit, dirs
