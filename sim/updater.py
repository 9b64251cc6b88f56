"""composer's observation ``Updater`` with a direct path for plain observables (``SeekingEnv`` uses it).

composer's ``Updater`` keeps a schedule per observable and, each control step, plans which of
its upcoming updates will be read (``Buffer.drop_unobserved_upcoming_items``), then tests every
schedule at every substep. For an observable read once per control step with no delay, a buffer
of one and a whole-number update interval ``k`` (every one of ours), that planning has a closed
form: of the updates at multiples of ``k`` inside a control step's substeps ``(t, t + n]``, only
the last can be read, so the observable is computed once, at the largest multiple of ``k`` not
after ``t + n``, or not at all when there is none. ``ControlStepUpdater`` computes exactly those
updates (the same observables at the same substeps, in the same order, so corruptors draw the
same random numbers) and keeps the latest values instead of composer's buffers; with any other
observable (a delay, a buffer, a random interval, an aggregator, nested dicts) it is composer's
``Updater`` unchanged.
"""

from __future__ import annotations

import math

import numpy as np
from dm_control.composer.observation import updater


def _is_plain(enabled) -> bool:
    """True for an enabled observable read as its latest value: int interval, no delay, buffer 1."""
    k = enabled.update_interval
    return (isinstance(k, int) and k >= 1 and enabled.delay == 0 and enabled.buffer_size == 1
            and enabled.observable.aggregator is None)


class ControlStepUpdater(updater.Updater):
    """``composer.observation.Updater`` that computes each plain observable only at the substep whose
    value the control step returns (see the module docstring); the observations are composer's."""

    def reset(self, physics, random_state) -> None:
        super().reset(physics, random_state)
        enabled = {} if self._is_nested else self._enabled_structure
        self._plain = (not self._is_nested and self._strip_singleton_buffer_dim
                       and all(_is_plain(e) for e in enabled.values()))
        if not self._plain:
            return
        self._names = list(enabled)
        self._callables = [e.observation_callable for e in enabled.values()]
        self._intervals = [int(e.update_interval) for e in enabled.values()]
        self._values = [e.buffer.read(0) for e in enabled.values()]  # the reset observations
        n = self._physics_steps_per_control_step
        # The due substeps repeat with the control steps' phase against the intervals.
        self._period = math.lcm(n, *self._intervals)
        self._plans: dict[int, dict[int, list[int]]] = {}
        self._due: dict[int, list[int]] = {}
        self._substep = 0

    def _plan(self, start: int) -> dict[int, list[int]]:
        """Substep within the control step (1..n) -> observables due there, for a step from ``start``."""
        end = start + self._physics_steps_per_control_step
        plan: dict[int, list[int]] = {}
        for i, k in enumerate(self._intervals):
            last = end - end % k  # the last multiple of k not after the read
            if last > start:
                plan.setdefault(last - start, []).append(i)
        return plan

    def prepare_for_next_control_step(self) -> None:
        if not self._plain:
            super().prepare_for_next_control_step()
            return
        phase = self._step_counter % self._period
        plan = self._plans.get(phase)
        if plan is None:
            plan = self._plans[phase] = self._plan(phase)
        self._due = plan
        self._substep = 0

    def update(self) -> None:
        if not self._plain:
            super().update()
            return
        self._step_counter += 1
        self._substep += 1
        due = self._due.get(self._substep)
        if due:
            callables, values = self._callables, self._values
            for i in due:
                values[i] = np.array(callables[i]())  # a copy, as composer's buffer keeps

    def get_observation(self):
        if not self._plain:
            return super().get_observation()
        out = type(self._enabled_structure)()
        for name, value in zip(self._names, self._values, strict=True):
            out[name] = value.copy()
        return out
