"""A world without a task: an arena with a walker attached, compiled into ``SpotPhysics``
(controllers, gait and recovery tests, benchmarks). ``sim.env.make_env`` builds the full house."""

from __future__ import annotations

from dm_control import composer

from sim.arena.garage import FlatArena
from sim.walker.config import RobotConfig
from sim.walker.physics import SpotPhysics
from sim.walker.spot import SpotWalker, make_walker


def compile_world(arena: composer.Arena, walker: SpotWalker) -> SpotPhysics:
    """Attach ``walker`` to ``arena`` and compile them; the state is MuJoCo's reset state."""
    walker.attach_to(arena)
    return SpotPhysics.from_mjcf_model(arena.mjcf_model)


def build_physics(arena: composer.Arena | None = None, config: RobotConfig | None = None,
                  start_pose_xy_yaw=(0.0, 0.0, 0.0)) -> SpotPhysics:
    """``arena`` (default: a ``FlatArena`` at ``config.default_timestep_s``) with the walker of
    ``config`` standing at home at (x [m], y [m], yaw [rad]). Raises ValueError for a non-finite pose."""
    config = config or RobotConfig()
    arena = arena or FlatArena(timestep_s=config.default_timestep_s)
    physics = compile_world(arena, make_walker(config))
    physics.reset_home(*(float(v) for v in start_pose_xy_yaw))
    return physics
