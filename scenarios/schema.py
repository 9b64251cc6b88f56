"""The scenario schema: one frozen pydantic tree composing every part's configuration.

A scenario is ``layout`` (an inline ``sim.layout.Layout`` or ``{random: {seed, size_m}}``; the
loader inlines ``layout_file:`` references), ``radio`` (``sim.radio.RadioConfig``), ``robot``
(``sim.walker.config.RobotConfig`` plus the start pose), ``env`` (``sim.env.EnvConfig``), ``mission``
(time budget, goal radius, stop rules), ``seeker`` (``seeker.agent.SeekerConfig``) and a seed.
Validation checks the parts against each other: the start pose must be free, the transmitter inside
the footprint, between the floor and the ceiling and outside every solid, its carrier inside
``CARRIER_BAND_HZ``; errors name the field and the value. Every number is finite (the loader also
checks the whole tree after validation).
"""

from __future__ import annotations

import functools
from typing import Annotated, Any

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    model_validator,
)

from seeker.agent import SeekerConfig  # belief model, planner, parameters
from sim.env import EnvConfig, check_whole_steps  # rates, sensors
from sim.layout import Layout
from sim.radio.config import RadioConfig  # transmitter, receiver, shadowing, fading
from sim.walker.config import RobotConfig  # base, limits, gait

# Carriers the radio model is valid for: the ITU-R P.2040 material models (its Table 3) span at
# most 0.1 to 100 GHz.
CARRIER_BAND_HZ = (100e6, 100e9)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# ---- layout ---------------------------------------------------------------------------------


class RandomLayoutParams(_Model):
    """Parameters of the seeded garage generator ``sim.random_garage.random_layout``."""

    seed: int = Field(0, ge=0, description="generator seed (same seed, same garage)")
    size_m: tuple[float, float] = Field((40.0, 30.0), description="footprint size x, y [m]")

    @model_validator(mode="after")
    def _positive(self) -> RandomLayoutParams:
        if not (self.size_m[0] > 0 and self.size_m[1] > 0):
            raise ValueError(f"size_m must be positive, got {self.size_m}")
        return self


class RandomLayout(_Model):
    """``layout: {random: {seed, size_m}}``: a layout drawn by the seeded generator."""

    random: RandomLayoutParams = Field(default_factory=RandomLayoutParams, description="generator parameters")


def _layout_kind(v: Any) -> str:
    if isinstance(v, RandomLayout) or (isinstance(v, dict) and "random" in v):
        return "random"
    return "inline"


LayoutSpec = Annotated[
    Annotated[Layout, Tag("inline")] | Annotated[RandomLayout, Tag("random")],
    Discriminator(_layout_kind),
]
# Tags appear in validation error locations; the loader drops them from dotted field paths.
LAYOUT_TAGS = ("inline", "random")


@functools.lru_cache(maxsize=16)
def _random_layout_cached(seed: int, size_m: tuple[float, float]) -> Layout:
    from sim.random_garage import random_layout

    return random_layout(seed=seed, size_m=size_m)


def resolve_layout(spec: Layout | RandomLayout) -> Layout:
    """The concrete ``Layout`` of a layout section (draws the random one, cached per seed/size)."""
    if isinstance(spec, Layout):
        return spec
    return _random_layout_cached(spec.random.seed, tuple(spec.random.size_m))


# ---- robot ----------------------------------------------------------------------------------


class StartPose(_Model):
    """Where the robot starts: world position [m] and heading [rad] (0 = east, counter-clockwise)."""

    x_m: float = Field(description="start x [m], world frame")
    y_m: float = Field(description="start y [m], world frame")
    yaw_rad: float = Field(0.0, description="start heading [rad], 0 along +x")

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x_m, self.y_m, self.yaw_rad)


class RobotSection(RobotConfig):
    """``sim.walker.config.RobotConfig`` plus ``start``; ``robot_config()`` gives the plain config."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    start: StartPose | None = Field(
        None,
        description="start pose; required for fixed layouts, None = first free spot near the "
        "south-west corner for random ones",
    )

    def robot_config(self) -> RobotConfig:
        return RobotConfig(**{k: v for k, v in self if k != "start"})


# ---- mission --------------------------------------------------------------------------------


class MissionConfig(_Model):
    """When a run ends and what counts as reaching the source (a fall ends it too, unless
    ``env.terminate_on_fall`` is false)."""

    time_budget_s: float = Field(600.0, gt=0, description="simulated mission time budget [s]")
    goal_radius_m: float = Field(2.0, gt=0, description="the source counts as reached within this 2-D distance [m]")
    stop_at_source: bool = Field(
        False,
        description="end the run once the source is reached; off by default because the paper's "
        "metrics (max and cumulative SNR until t) run over the whole budget",
    )


# ---- scenario -------------------------------------------------------------------------------


class Scenario(_Model):
    """A complete, runnable experiment. Build it with ``scenarios.loader.load_scenario``."""

    name: str = Field("scenario", description="scenario name (run folders and reports use it)")
    description: str = Field("", description="one or two lines on what the scenario tests")
    seed: int = Field(0, ge=0, description="master seed: env, sensors and agent seeds derive from it")
    layout: LayoutSpec = Field(default_factory=Layout, description="inline layout or {random: {seed, size_m}}")
    radio: RadioConfig = Field(default_factory=RadioConfig, description="radio model and transmitter (sim.radio)")
    robot: RobotSection = Field(default_factory=RobotSection, description="robot config and start pose (sim.walker)")
    env: EnvConfig = Field(
        default_factory=EnvConfig,
        description="environment rates and sensors (sim.env); its time_limit_s is replaced by mission.time_budget_s",
    )
    mission: MissionConfig = Field(default_factory=MissionConfig, description="time budget and stop rules")
    seeker: SeekerConfig = Field(default_factory=SeekerConfig, description="belief model, planner, parameters")

    @model_validator(mode="after")
    def _check_against_layout(self) -> Scenario:
        layout = resolve_layout(self.layout)
        start = self.robot.start
        if start is None:
            if isinstance(self.layout, Layout):
                raise ValueError("robot.start: required for an inline layout (x_m, y_m, yaw_rad)")
        else:
            _check_start(layout, self.robot, start)
        _check_seeker(self.seeker)
        dt = self.env.physics_timestep_s or self.robot.robot_config().default_timestep_s
        try:
            check_whole_steps(self.env.control_rate_hz, dt)
        except ValueError as e:
            raise ValueError(f"env.control_rate_hz: {e} (env.physics_timestep_s or the robot base's default)") from None
        check_transmitter(layout, self.radio)
        return self

    # ---- derived views ----------------------------------------------------------------------
    def resolved_layout(self) -> Layout:
        """The concrete layout (inline or drawn by the generator)."""
        return resolve_layout(self.layout)

    def start_pose(self) -> tuple[float, float, float]:
        """(x [m], y [m], yaw [rad]): the configured start, or the automatic one for random layouts."""
        if self.robot.start is not None:
            return self.robot.start.as_tuple()
        return _auto_start(self.resolved_layout(), _clearance_m(self.robot))



def _check_seeker(seeker: SeekerConfig) -> None:
    """The model's parameters, checked at load time (not mid-run); its name and the planner's are
    checked by ``SeekerConfig`` itself."""
    from pydantic import ValidationError

    from seeker.belief.config import FactorGraphConfig, GPConfig, ModelName

    cfg = FactorGraphConfig if seeker.model == ModelName.fg else GPConfig
    try:
        cfg(**seeker.model_params)
    except ValidationError as e:
        bad = "; ".join(f"{'.'.join(map(str, err['loc']))} = {err.get('input')!r}: {err['msg']}" for err in e.errors(include_url=False))
        raise ValueError(f"seeker.model_params ({seeker.model}): {bad}") from None


def check_transmitter(layout: Layout, radio: RadioConfig) -> None:
    """Raise ``ValueError`` naming ``radio.transmitter`` when it lies outside the footprint, below
    the floor or above the ceiling, inside a solid, or its carrier is outside ``CARRIER_BAND_HZ``."""
    tx = radio.transmitter
    lo, hi = CARRIER_BAND_HZ
    if not lo <= tx.frequency_hz <= hi:
        raise ValueError(f"radio.transmitter.frequency_hz: {tx.frequency_hz:g} Hz is outside the supported band "
                         f"{lo / 1e6:g} MHz to {hi / 1e9:g} GHz (the ITU-R P.2040 material models)")
    x, y, z = tx.position_m
    fx, fy, h = layout.footprint.size_x_m, layout.footprint.size_y_m, layout.footprint.ceiling_height_m
    if not (0.0 <= x <= fx and 0.0 <= y <= fy):
        raise ValueError(f"radio.transmitter.position_m: ({x}, {y}) m lies outside the footprint {fx} x {fy} m")
    if not 0.0 < z < h:
        raise ValueError(f"radio.transmitter.position_m: z = {z} m is not between the floor (0 m) and the ceiling ({h} m)")
    hit = solid_containing(layout, (x, y, z))
    if hit is not None:
        raise ValueError(f"radio.transmitter.position_m: ({x}, {y}, {z}) m lies inside {hit.kind} {hit.name} ({hit.source})")


def solid_containing(layout: Layout, point_m: tuple[float, float, float]):
    """The first solid (floor and ceiling excluded) whose box holds ``point_m`` [3], or None."""
    solids = [s for s in layout.solids() if s.kind not in ("floor", "ceiling")]
    if not solids:
        return None
    centers = np.array([s.center_m for s in solids])  # [n, 3]
    half = np.array([s.half_size_m for s in solids])  # [n, 3]
    rot = np.stack([s.rotation() for s in solids])  # [n, 3, 3] box -> world
    local = np.einsum("nji,nj->ni", rot, np.asarray(point_m, dtype=float) - centers)  # [n, 3] world -> box
    inside = np.all(np.abs(local) < half, axis=1)
    return solids[int(np.argmax(inside))] if inside.any() else None


def _clearance_m(robot: RobotConfig) -> float:
    return float(robot.clearance_radius_m)


def _check_start(layout: Layout, robot: Any, start: StartPose) -> None:
    fx, fy = layout.footprint.size_x_m, layout.footprint.size_y_m
    x, y = start.x_m, start.y_m
    if not (0.0 < x < fx and 0.0 < y < fy):
        raise ValueError(f"robot.start: ({x}, {y}) m lies outside the footprint {fx} x {fy} m")
    r = _clearance_m(robot)
    if not layout.is_free(x, y, r):
        hit = _blocking_solid(layout, x, y, r)
        raise ValueError(
            f"robot.start: ({x}, {y}) m is not free: a disc of radius {r} m there overlaps {hit}"
        )


def _blocking_solid(layout: Layout, x: float, y: float, r: float) -> str:
    from shapely.geometry import Point, Polygon

    disc = Point(x, y).buffer(max(r, 1e-6))
    for s in layout.solids():
        if s.blocks_motion and Polygon(s.footprint_polygon()).intersects(disc):
            return f"{s.kind} {s.name} ({s.source})"
    return "the outer walls"


def _auto_start(layout: Layout, radius_m: float) -> tuple[float, float, float]:
    """First free point on a 0.5 m scan from the south-west corner (deterministic)."""
    fx, fy = layout.footprint.size_x_m, layout.footprint.size_y_m
    step = 0.5
    n = int(max(fx, fy) / step)
    for k in range(2, 2 * n):  # diagonals x + y = k * step, nearest the corner first
        for i in range(k + 1):
            x, y = (i + 0.5) * step, (k - i + 0.5) * step
            if x < fx and y < fy and layout.is_free(x, y, radius_m):
                return (x, y, 0.0)
    raise ValueError(f"layout {layout.name!r}: no free start pose for a robot of radius {radius_m} m")
