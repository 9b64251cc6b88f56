"""Base controllers: a body-frame velocity command ``[vx m/s, vy m/s, yaw_rate rad/s]`` -> actuator controls.

``LeggedController`` (trot, ``sim.walker.gait``) and ``PlanarController`` (velocity actuators)
clip commands to the limits and write ``physics.data.ctrl``; the caller steps the physics between
``apply`` calls, every ``control_period_s``. ``make_controller(config)`` picks one by base.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from models import SPOT_XML
from sim.walker.config import RobotConfig
from sim.walker.gait import LegGeometry, TrotGait
from sim.walker.physics import SpotPhysics


@runtime_checkable
class BaseController(Protocol):
    """Turns a body-frame velocity command into actuator controls, once per ``control_period_s``."""

    control_period_s: float
    clipped_count: int  # number of apply() calls whose command was clipped to the limits

    def reset(self, physics: SpotPhysics) -> None:
        """Forget ramps and gait state; the robot is standing at home."""

    def apply(self, physics: SpotPhysics, command_body) -> np.ndarray:
        """Clip ``command_body`` [3], write ``physics.data.ctrl``; returns the clipped command [3].

        Raises ValueError for a non-finite or malformed command (ctrl unchanged).
        """


class LeggedController:
    """Trot gait (``sim.gait.TrotGait``) on the legged base."""

    def __init__(self, config: RobotConfig):
        if config.base != "legged":
            raise ValueError(f"LeggedController needs config.base == 'legged', got {config.base!r}")
        self.config = config
        self.control_period_s = config.control_period_s
        self.clipped_count = 0
        self._gait: TrotGait | None = None
        self._act: np.ndarray | None = None

    @property
    def gait(self) -> TrotGait:
        if self._gait is None:
            raise RuntimeError("LeggedController: call reset(physics) first")
        return self._gait

    def reset(self, physics: SpotPhysics) -> None:
        if physics.base_mode != "legged":
            raise ValueError("LeggedController.reset: physics is in planar mode")
        if self._gait is None:
            # The leg kinematics of the walker's own MJCF (bare names, its home keyframe).
            geometry = LegGeometry.from_model(mujoco.MjModel.from_xml_path(str(SPOT_XML)))
            self._gait = TrotGait(self.config.gait, geometry)
        self._act = physics.leg_actuator_ids
        self._gait.reset()
        self.clipped_count = 0

    def apply(self, physics: SpotPhysics, command_body) -> np.ndarray:
        cmd, clipped = self.config.limits.clip(command_body)
        gait = self.gait
        self.clipped_count += int(clipped)
        v, roll_pitch, up = physics.gait_state()
        targets = gait.update(self.control_period_s, self._envelope(cmd), v, roll_pitch, up)
        physics.data.ptr.ctrl[self._act] = targets
        return cmd

    def _envelope(self, cmd: np.ndarray) -> np.ndarray:
        """Scale a within-limits command into the gait's combined envelope (single axes untouched)."""
        k = self.config.gait.combined_command_limit
        if k <= 0.0:
            return cmd
        lim = self.config.limits
        vx_max = lim.forward_m_s if cmd[0] >= 0 else lim.backward_m_s
        n = math.sqrt((cmd[0] / vx_max) ** 2 + (cmd[1] / lim.lateral_m_s) ** 2 + (cmd[2] / lim.yaw_rad_s) ** 2)
        return cmd * (k / n) if n > k else cmd


class PlanarController:
    """World-frame velocity actuators from the ramped body-frame command (the legs are welded)."""

    def __init__(self, config: RobotConfig):
        if config.base != "planar":
            raise ValueError(f"PlanarController needs config.base == 'planar', got {config.base!r}")
        self.config = config
        self.control_period_s = config.control_period_s
        self.clipped_count = 0
        self._cmd = [0.0, 0.0, 0.0]  # ramped command (vx, vy, yaw rate); scalar math beats numpy for 3 values
        pc, dt = config.planar, self.control_period_s
        self._ramp = (pc.linear_accel_m_s2 * dt, pc.linear_accel_m_s2 * dt, pc.yaw_accel_rad_s2 * dt)
        self._act = None

    def reset(self, physics: SpotPhysics) -> None:
        if physics.base_mode != "planar":
            raise ValueError("PlanarController.reset: physics is in legged mode")
        self._act = physics.planar_actuator_ids
        m = physics.model.ptr
        self._cmd = [0.0, 0.0, 0.0]
        self.clipped_count = 0
        # Heading lead: the world-frame velocity is held for a control period and the actuator
        # lags by mass / kv, so rotate the command by the yaw expected over that delay.
        mass = float(m.body_subtreemass[physics.root_body_id])
        self._lead_s = self.control_period_s / 2 + mass / self.config.planar.linear_kv

    def apply(self, physics: SpotPhysics, command_body) -> np.ndarray:
        cmd, clipped = self.config.limits.clip(command_body)
        if self._act is None:
            raise RuntimeError("PlanarController: call reset(physics) first")
        self.clipped_count += int(clipped)
        self._cmd = [v + min(max(c - v, -a), a) for c, v, a in zip(cmd.tolist(), self._cmd, self._ramp, strict=True)]
        vx, vy, wz = self._cmd
        yaw = physics.base_yaw() + wz * self._lead_s
        c, s = math.cos(yaw), math.sin(yaw)
        ctrl = physics.data.ptr.ctrl
        ctrl[self._act] = (c * vx - s * vy, s * vx + c * vy, wz)
        return cmd


def make_controller(config: RobotConfig | None = None) -> LeggedController | PlanarController:
    """The controller for ``config.base``; call its ``reset(physics)`` before ``apply``."""
    config = config or RobotConfig()
    return LeggedController(config) if config.base == "legged" else PlanarController(config)
