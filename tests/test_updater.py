"""ControlStepUpdater against composer's own Updater: the same observables computed at the same
substeps in the same order (so corruptors draw the same numbers), the same observations."""

from __future__ import annotations

import collections
import contextlib

import numpy as np
import pytest
from dm_control.composer.observation import observable, updater

from sim.updater import ControlStepUpdater


class _Clock:
    """The physics the observables see: a substep counter (and composer's error guard)."""

    def __init__(self):
        self.substep = 0

    @contextlib.contextmanager
    def suppress_physics_errors(self):
        yield


def _observables(intervals, log, delays=None):
    """Observables that log (name, substep) when computed; odd ones have a random corruptor."""
    delays = delays or [None] * len(intervals)
    obs = collections.OrderedDict()
    for j, k in enumerate(intervals):
        name = f"o{j}"

        def raw(physics, name=name, j=j):
            log.append((name, physics.substep))
            return np.array([physics.substep, j], dtype=float)

        corruptor = (lambda v, random_state: v + random_state.normal(size=v.shape)) if j % 2 else None
        obs[name] = observable.Generic(raw, update_interval=k, delay=delays[j], corruptor=corruptor)
        obs[name].enabled = True
    return obs


def _run(cls, intervals, n_sub, control_steps, seed):
    log: list[tuple[str, int]] = []
    physics = _Clock()
    u = cls(_observables(intervals, log), n_sub, strip_singleton_buffer_dim=True)
    rng = np.random.RandomState(seed)
    u.reset(physics, rng)
    out = [u.get_observation()]
    for _ in range(control_steps):
        u.prepare_for_next_control_step()
        for _ in range(n_sub):
            physics.substep += 1
            u.update()
        out.append(u.get_observation())
    return log, out


@pytest.mark.parametrize("seed", range(12))
def test_same_updates_and_observations_as_composer(seed):
    rng = np.random.default_rng(seed)
    intervals = [int(k) for k in rng.integers(1, 13, size=6)] + [1]
    n_sub = int(rng.integers(1, 8))
    log_ref, obs_ref = _run(updater.Updater, intervals, n_sub, 40, seed)
    log, obs = _run(ControlStepUpdater, intervals, n_sub, 40, seed)
    assert log == log_ref
    for a, b in zip(obs, obs_ref, strict=True):
        assert list(a) == list(b)
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])


def test_observations_are_copies():
    log: list = []
    physics = _Clock()
    u = ControlStepUpdater(_observables([5], log), 2, strip_singleton_buffer_dim=True)
    u.reset(physics, np.random.RandomState(0))
    first = u.get_observation()
    first["o0"][:] = -1.0
    np.testing.assert_array_equal(u.get_observation()["o0"], [0.0, 0.0])


def test_delayed_observable_falls_back_to_composer():
    log_ref, log = [], []
    physics = _Clock()
    # a delay: composer's buffers and planning are needed
    ref = updater.Updater(_observables([1, 3], log_ref, [None, 2]), 4, strip_singleton_buffer_dim=True)
    u = ControlStepUpdater(_observables([1, 3], log, [None, 2]), 4, strip_singleton_buffer_dim=True)
    for o in (ref, u):
        o.reset(physics, np.random.RandomState(0))
    for _ in range(10):
        for o in (ref, u):
            o.prepare_for_next_control_step()
        for _ in range(4):
            physics.substep += 1
            ref.update()
            u.update()
        a, b = u.get_observation(), ref.get_observation()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    assert log == log_ref
