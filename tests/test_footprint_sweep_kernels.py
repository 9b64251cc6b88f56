"""The footprint sweep's compiled passes against the numpy-scalar loop (``test_step_speed_refs``)
on polylines whose heading changes sit where math.remainder's branches meet: reversals (+-pi),
turns across the +-pi cut, changes at the 1e-6 rad threshold, repeated waypoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_step_speed_refs import assert_sweep_equals_reference

from seeker.world.footprint import Footprint, FootprintConfig, _overlaps, _sweep_bounds


def _polyline(headings_rad) -> np.ndarray:
    """Waypoints # [k + 1, 2] from (1.5, -2) along 1.7 m segments at the headings # [k]."""
    steps = 1.7 * np.column_stack([np.cos(headings_rad), np.sin(headings_rad)])
    return np.vstack([[1.5, -2.0], [1.5, -2.0] + np.cumsum(steps, axis=0)])


CASES = [
    [0.0, math.pi, 0.0],  # reversals: |change| = pi exactly
    [math.pi - 1e-3, -math.pi + 1e-3, math.pi - 1e-3],  # across the cut: a small turn, not ~2 pi
    [math.pi, -math.pi, math.pi / 2, -math.pi / 2],
    [0.3, 0.3 + 1e-6, 0.3 + 2e-6, 0.3 + 2e-6 + 1.1e-6, 0.3 + 5e-6],  # at the threshold
    [-math.pi + 1e-7, math.pi - 1e-7, 0.5, 0.5 - math.pi, 0.5 + math.pi - 1e-12],
    [1.0, 2.5, -2.9, 2.9, -0.1, 3.1, -3.1],
]


@pytest.mark.parametrize("headings", CASES)
@pytest.mark.parametrize("skip_m", [0.0, 0.53, 4.0])
def test_sweep_turns_at_remainders_branches(headings, skip_m):
    fp = Footprint(FootprintConfig(plan_check_length_m=30.0))
    w = _polyline(np.array(headings))
    w = np.insert(w, 2, w[2], axis=0)  # a repeated waypoint (a zero-length segment)
    assert_sweep_equals_reference(fp, w, skip_m)


def test_sweep_cases_exercise_both_branches():
    """The cases hold heading changes on both sides of pi and of the threshold (so the test above
    can tell a wrong branch)."""
    changes = []
    for h in CASES:
        seg = np.diff(_polyline(np.array(h)), axis=0)
        changes.extend(np.abs(np.diff(np.arctan2(seg[:, 1], seg[:, 0]))).tolist())
    changes = np.array(changes)
    assert np.any(changes > math.pi) and np.any((changes > 1e-6) & (changes < 1e-3)) and np.any(changes < 1e-6)


def test_sweep_bounds_and_overlaps_equal_the_numpy_formulation():
    """Bounds of boxes then pieces (numpy's column_stack / min / max), and the pieces' strict
    overlaps with rectangles (numpy's [P, Q] comparison matrix, row by row), edges touching
    exactly included."""
    rng = np.random.default_rng(9)
    for _ in range(50):
        nb, npc, nq = int(rng.integers(0, 6)), int(rng.integers(0, 9)), int(rng.integers(0, 40))
        b = rng.integers(-20, 20, (nb, 5)) * 0.25
        ex, ey = rng.integers(1, 8, nb) * 0.25, rng.integers(1, 8, nb) * 0.25
        t = rng.integers(-40, 40, (npc, 8, 2)) * 0.25
        got = _sweep_bounds(b, ex, ey, t)
        ref = np.vstack([np.column_stack([b[:, 0] - ex, b[:, 1] - ey, b[:, 0] + ex, b[:, 1] + ey]).reshape(-1, 4),
                         np.hstack([t.min(axis=1), t.max(axis=1)]).reshape(-1, 4)])
        np.testing.assert_array_equal(got, ref)
        lo = rng.integers(-40, 40, (nq, 2)) * 0.25  # quarter-metre grid: many exactly touching edges
        rects = np.hstack([lo, lo + rng.integers(1, 6, (nq, 2)) * 0.25])
        ptr, near = _overlaps(got, rects)
        dense = ((got[:, None, 0] < rects[None, :, 2]) & (rects[None, :, 0] < got[:, None, 2])
                 & (got[:, None, 1] < rects[None, :, 3]) & (rects[None, :, 1] < got[:, None, 3]))
        for p in range(len(got)):
            np.testing.assert_array_equal(near[ptr[p] : ptr[p + 1]], np.flatnonzero(dense[p]))
