"""Getting up after a fall: a scripted self-righting routine for the legged walker.

No learned weights. The routine drives the 12 leg position actuators through short joint-space
moves chosen from the torso's tilt, one maneuver at a time, until the robot stands:

- on its back (tilt > ``back_tilt_rad``): a fast whip of all four legs to one side rolls it
  onto a side (reaction torque of 18 kg of legs against the torso);
- on a side: the lower legs push and the upper legs swing over, rolling it onto its belly;
- on its belly or collapsed: tuck the legs under the body, then extend them to the home pose.

After each maneuver the robot is left to settle and the tilt is read again. The sequences were
found by a random search over joint targets and checked against dropped-and-settled falls from
random orientations (``tests/test_recovery.py`` repeats that check). ``SelfRighting`` is stepped
at the controller rate in place of the gait and reports ``running``, ``done`` or ``failed``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sim import constants as C

RUNNING, DONE, FAILED = "running", "done", "failed"

# Joint targets per leg (hx, hy, kn) [rad]. Left legs as written; right legs mirror hx.
_HOME = (0.0, 0.853, -1.642)
_TUCK = (0.0, 1.6, -2.7)  # feet folded under the hips
# Side roll, two moves: (lower-side legs, upper-side legs) each.
_SIDE_ROLL = (((-0.6, 0.252, -2.554), (0.156, -0.067, -2.119)),
              ((-0.332, -0.586, -0.904), (0.237, 1.039, -2.706)))
# Back whip: three fast moves of all legs together (the same hx for left and right: one side).
_BACK_WHIP = ((0.641, -0.035, -0.971), (-0.412, -0.655, -0.893), (-0.719, 1.336, -2.07))
_JOINT_LO = np.array([-0.785, -0.898, -2.793])  # the MJCF joint ranges (models/spot.xml)
_JOINT_HI = np.array([0.785, 2.295, -0.244])


class RecoveryConfig(BaseModel):
    """Whether and how the legged walker gets up after a fall (``sim.env.EnvConfig.recovery``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(False, description="get up after a fall instead of ending the episode (legged base)")
    max_maneuvers: int = Field(6, ge=1, le=50, description="maneuvers per fall before it counts as unrecovered")
    max_recoveries: int = Field(5, ge=0, description="falls per episode the robot may get up from; the next ends it")
    settle_s: float = Field(0.8, gt=0, le=5.0, description="wait after each maneuver before reading the tilt [s]")
    upright_tilt_rad: float = Field(0.3, gt=0, lt=math.pi / 2, description="standing again: tilt below this ...")
    standing_height_fraction: float = Field(
        0.85, gt=0, le=1.0, description="... and the torso above this fraction of the gait's standing height"
    )
    back_tilt_rad: float = Field(math.radians(135), gt=math.pi / 2, lt=math.pi, description="tilt above which it lies on its back")
    side_tilt_rad: float = Field(math.radians(45), gt=0, lt=math.pi / 2, description="tilt above which it lies on a side")


def _side_targets(lower: tuple, upper: tuple, lower_is_left: bool) -> np.ndarray:
    """12 targets: ``lower`` on the legs of the side the robot lies on, ``upper`` on the others;
    written for left legs, hx mirrored on the right ones."""
    out = np.empty((4, 3))
    for i, name in enumerate(C.LEGS):
        left = name[1] == "l"
        q = np.array(lower if left == lower_is_left else upper, dtype=float)
        if not left:
            q[0] = -q[0]
        out[i] = np.clip(q, _JOINT_LO, _JOINT_HI)
    return out.reshape(12)


class SelfRighting:
    """The self-righting routine on a ``SpotPhysics`` in legged mode (see the module docstring)."""

    def __init__(self, config: RecoveryConfig, standing_height_m: float, control_period_s: float):
        self.config = config
        self._standing_h = standing_height_m
        self._dt = control_period_s
        self._moves: list[tuple[np.ndarray, float]] = []
        self.status = DONE
        self.maneuvers = 0
        self.last_maneuver = ""

    def start(self, physics) -> None:
        """Begin a recovery from the current (fallen) state: first let the robot come to rest."""
        if physics.base_mode != "legged":
            raise ValueError("SelfRighting needs the legged base")
        self._act = physics.leg_actuator_ids
        self._from = physics.data.ptr.ctrl[self._act].copy()
        self._moves = [(np.tile(_HOME, 4), 2.0 * self.config.settle_s)]  # relax into the home posture, come to rest
        self._t = 0.0
        self.status = RUNNING
        self.maneuvers = 0
        self.last_maneuver = "settle"

    def upright(self, physics) -> bool:
        """Standing again: small tilt and the torso near standing height."""
        c = self.config
        return physics.torso_tilt_rad() < c.upright_tilt_rad and physics.torso_height() > c.standing_height_fraction * self._standing_h

    def step(self, physics) -> str:
        """Advance one control period: write the leg targets; returns ``running``, ``done`` or ``failed``."""
        if self.status != RUNNING:
            return self.status
        if not self._moves:
            if self.upright(physics):
                self.status = DONE
                return DONE
            if self.maneuvers >= self.config.max_maneuvers:
                self.status = FAILED
                return FAILED
            self._plan(physics)
        target, duration = self._moves[0]
        self._t += self._dt
        # Ramp to the target over the first half of the move, then hold it.
        a = min(1.0, self._t / (0.5 * duration))
        physics.data.ptr.ctrl[self._act] = self._from + a * (target - self._from)
        if self._t >= duration - 1e-9:
            self._from = target.copy()
            self._moves.pop(0)
            self._t = 0.0
        return RUNNING

    def _plan(self, physics) -> None:
        c = self.config
        tilt = physics.torso_tilt_rad()
        home, tuck, rest = np.tile(_HOME, 4), np.tile(_TUCK, 4), c.settle_s
        if tilt > c.back_tilt_rad:
            self.last_maneuver = "back_whip"
            # the same targets on all four legs (hx not mirrored): they all swing to one side
            self._moves = [(np.tile(q, 4), 0.15) for q in _BACK_WHIP] + [(home, 0.5), (home, rest)]
        elif tilt > c.side_tilt_rad:
            self.last_maneuver = "side_roll"
            # roll > 0: the left side is up, so the right legs are the lower ones
            lower_is_left = bool(physics.roll_pitch()[0] < 0)
            self._moves = [(_side_targets(lo, up, lower_is_left), 0.8) for lo, up in _SIDE_ROLL]
            self._moves += [(tuck, 0.6), (tuck, rest / 2)]
        else:
            self.last_maneuver = "stand_up"
            self._moves = [(tuck, 0.6), (home, 1.5), (home, rest / 2)]
        self.maneuvers += 1


def drop(physics, roll_rad: float, pitch_rad: float = 0.0, height_m: float = 0.4, settle_s: float = 2.0) -> None:
    """Make a fall to recover from (tests, benchmarks): reset to home, lift the walker to ``height_m``
    at (``roll_rad``, ``pitch_rad``) and let it drop and come to rest for ``settle_s`` [s]."""
    if physics.base_mode != "legged":
        raise ValueError("drop needs the legged base")
    m, d = physics.model.ptr, physics.data.ptr
    x, y, _ = physics.base_position()
    physics.reset_home(x, y)
    q = np.empty(4)
    mujoco.mju_euler2Quat(q, np.array([roll_rad, pitch_rad, 0.0]), "xyz")
    physics.place_base([x, y, height_m], q)
    mujoco.mj_forward(m, d)
    mujoco.mj_step(m, d, int(round(settle_s / m.opt.timestep)))
