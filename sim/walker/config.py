"""The walker's configuration: base mode, velocity limits, gait, planar gains, fall thresholds."""

from __future__ import annotations

import math
from enum import StrEnum

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from sim.walker.gait import GaitConfig

SPOT_MAX_SPEED_M_S = 1.6  # Boston Dynamics spec sheet
LEGGED_TIMESTEP_S = 0.002  # physics step the trot's foot contacts are stable at [s]


class Base(StrEnum):
    """The walker's base (``robot.base``)."""

    legged = "legged"  # free joint and trot gait
    planar = "planar"  # x/y/yaw joints on velocity actuators


def check_velocity_command(command, name: str = "command") -> tuple[np.ndarray, tuple[float, float, float]]:
    """``command`` (vx, vy, yaw rate) as (float array [3], its three floats); raises ValueError
    naming ``name`` for a wrong shape or a non-finite value."""
    a = np.asarray(command, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,) [vx, vy, yaw_rate], got shape {a.shape}: {command!r}")
    vx, vy, wz = a.tolist()
    # math.isfinite on three floats: a third of np.isfinite(...).all()'s overhead on this hot path
    if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(wz)):
        raise ValueError(f"{name} must be finite, got {command!r}")
    return a, (vx, vy, wz)


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class VelocityLimits(_Frozen):
    """Body-frame command limits; ``clip`` maps a command into them."""

    forward_m_s: float = Field(1.0, gt=0.0, le=SPOT_MAX_SPEED_M_S, description="max forward speed [m/s]")
    backward_m_s: float = Field(0.5, gt=0.0, le=SPOT_MAX_SPEED_M_S, description="max backward speed [m/s]")
    lateral_m_s: float = Field(0.4, gt=0.0, le=SPOT_MAX_SPEED_M_S, description="max sideways speed [m/s]")
    yaw_rad_s: float = Field(0.8, gt=0.0, le=2.0, description="max yaw rate [rad/s]")

    def clip(self, command) -> tuple[np.ndarray, bool]:
        """Clip ``command`` [3] (vx, vy, yaw rate) to the limits: (clipped [3], was_clipped).

        Raises ValueError for a wrong shape or a non-finite value.
        """
        _, (vx, vy, wz) = check_velocity_command(command)
        out = (min(max(vx, -self.backward_m_s), self.forward_m_s), min(max(vy, -self.lateral_m_s), self.lateral_m_s),
               min(max(wz, -self.yaw_rad_s), self.yaw_rad_s))
        return np.array(out), out != (vx, vy, wz)


class PlanarConfig(_Frozen):
    """Gains of the planar base's velocity actuators (world-frame x, y and yaw)."""

    linear_kv: float = Field(1000.0, gt=0.0, description="velocity gain of the x/y actuators [N s/m]")
    linear_force_n: float = Field(1500.0, gt=0.0, description="force limit of the x/y actuators [N]")
    yaw_kv: float = Field(200.0, gt=0.0, description="velocity gain of the yaw actuator [N m s/rad]")
    yaw_torque_n_m: float = Field(300.0, gt=0.0, description="torque limit of the yaw actuator [N m]")
    linear_accel_m_s2: float = Field(1.5, gt=0.0, description="command ramp for vx and vy [m/s^2]")
    yaw_accel_rad_s2: float = Field(3.0, gt=0.0, description="command ramp for the yaw rate [rad/s^2]")
    # Without leg contacts the stiff part is the implicit velocity actuator and the box contacts
    # (solref time constant 0.02 s), stable up to 0.01 s; 0.005 s keeps wall contacts crisp.
    timestep_s: float = Field(0.005, gt=0.0, le=0.01, description="default physics step of the planar base [s]")


class RobotConfig(_Frozen):
    """Everything about the walker a scenario can set."""

    base: Base = Field(Base.legged, description="legged: free joint and trot gait; planar: x/y/yaw joints on velocity actuators")
    limits: VelocityLimits = Field(default_factory=VelocityLimits, description="body-frame command limits")
    gait: GaitConfig = Field(default_factory=GaitConfig, description="trot gait parameters (legged base)")
    planar: PlanarConfig = Field(default_factory=PlanarConfig, description="planar base actuator gains")
    control_rate_hz: float = Field(50.0, ge=10.0, le=500.0, description="base controller rate [Hz]")
    fall_min_height_m: float = Field(0.25, gt=0.0, description="the robot has fallen when the torso is lower [m]")
    fall_max_tilt_rad: float = Field(0.8, gt=0.0, le=math.pi, description="... or tilted more than this [rad]")
    clearance_radius_m: float = Field(0.6, gt=0.0, description="disc that must be free at the start pose [m]")

    @model_validator(mode="after")
    def _check_height(self) -> RobotConfig:
        if self.fall_min_height_m >= self.gait.standing_height_m:
            raise ValueError(
                f"fall_min_height_m ({self.fall_min_height_m}) must be below gait.standing_height_m "
                f"({self.gait.standing_height_m})"
            )
        return self

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def default_timestep_s(self) -> float:
        """Physics step for this base when the environment does not set one [s]."""
        return LEGGED_TIMESTEP_S if self.base == "legged" else self.planar.timestep_s
