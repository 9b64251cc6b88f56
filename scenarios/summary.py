"""A run's ``summary.json``: one typed model that the runner writes and the report reads back.

``MetricsSummary`` holds what ``scenarios.metrics.MetricsRecorder`` measures; ``RunSummary`` adds
the run's identity, how it ended, its timings, the environment's counters and events and the
seeker's telemetry. Non-finite numbers are written as null, so the file is strict JSON.
``read_summary`` loads every summary.json written since the first release (the error runs of early
sweeps also carried their run spec: those keys are dropped) and raises ``SummaryError`` naming the
file for anything else.
"""

from __future__ import annotations

import json
import os
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from seeker.belief.config import ModelName
from seeker.planner.planners import PlannerName

SUMMARY_FILE = "summary.json"


class RunStatus(StrEnum):
    """How a run ended (``summary.json`` ``status``)."""

    reached = "reached"  # ran out its budget (or stopped at the source) and came within the goal radius
    not_reached = "not reached"  # ran out its budget without coming within the goal radius
    fallen = "fallen"  # the robot fell (and did not get up)
    physics_error = "physics_error"  # MuJoCo found a diverged state
    interrupted = "interrupted"  # Ctrl-C, SIGTERM or SIGHUP, or a sweep stopped it
    error = "error"  # an exception: the folder holds error.json


# Finished runs: a resumed sweep skips them, the report's statistics count them.
DONE_STATUSES = (RunStatus.reached, RunStatus.not_reached, RunStatus.fallen, RunStatus.physics_error)
# Runs whose robot carried out the mission to its end (``seeker run`` exits 0 only for these).
MISSION_STATUSES = (RunStatus.reached, RunStatus.not_reached)


class EndReason(StrEnum):
    """Why a run's loop stopped (``summary.json`` ``end_reason``)."""

    budget = "budget"  # mission.time_budget_s of sim time
    stop_at_source = "stop_at_source"  # mission.stop_at_source and the source was reached
    fallen = "fallen"
    physics_error = "physics_error"
    interrupted = "interrupted"
    error = "error"

    def status(self, reached: bool) -> RunStatus:
        """The run status of a run that ended this way; ``reached``: it came within the goal radius."""
        if self in (EndReason.budget, EndReason.stop_at_source):
            return RunStatus.reached if reached else RunStatus.not_reached
        return RunStatus(self.value)


class SummaryError(ValueError):
    """A summary.json that cannot be read as a ``RunSummary``; the message names the file."""


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MetricsSummary(_Frozen):
    """What ``MetricsRecorder.summary`` measures over a run's control steps (null for a run that
    recorded no step, e.g. one that failed before it started)."""

    max_snr_db: float | None = Field(None, description="highest fresh measured SNR [dB]; null without a measurement")
    cumulative_snr: float | None = Field(None, description="sum of the fresh measured SNR samples [dB summed] (the paper's cumulative reward)")
    time_to_source_s: float | None = Field(None, description="sim time of the first step within goal_radius_m (2-D) of the transmitter [s]; null when never")
    min_distance_m: float | None = Field(None, description="closest 2-D distance of the robot base to the transmitter [m]")
    final_distance_m: float | None = Field(None, description="2-D distance at the last step [m]")
    duration_s: float | None = Field(None, description="sim time from the first to the last recorded step [s]")
    n_steps: int | None = Field(None, description="recorded control steps")
    n_measurements: int | None = Field(None, description="SNR measurements the seeker used (else the env's SNR samples)")
    falls: int | None = Field(None, description="falls, the ones the robot got up from included")
    collisions: int | None = Field(None, description="body contacts with obstacles counted by the env")
    goal_radius_m: float | None = Field(None, description="mission.goal_radius_m [m]")


class AgentSummary(_Frozen):
    """The seeker's totals at the end of a run (``seeker.agent.Seeker.telemetry``)."""

    model_time_s: float = Field(description="wall time in belief updates [s]")
    planner_time_s: float = Field(description="wall time in replans [s]")
    counters: dict[str, int] = Field(description="event counters: measurements used / skipped, scans, plans, stuck, ...")
    model_stats: dict[str, int | float] | None = Field(None, description="the belief model's own counters and times")


class RunSummary(MetricsSummary):
    """``summary.json`` of a run folder: the metrics and the runner's additions."""

    status: RunStatus = Field(description="how the run ended (RunStatus)")
    end_reason: EndReason | None = Field(None, description="why the loop stopped; null for a run that failed before it started")
    reached: bool = Field(False, description="the robot came within goal_radius_m of the transmitter")
    scenario: str | None = Field(None, description="scenario name")
    model: ModelName | None = Field(None, description="belief model (seeker.model)")
    planner: PlannerName | None = Field(None, description="planner (seeker.planner)")
    seed: int | None = Field(None, description="scenario seed")
    base: str | None = Field(None, description="robot base (robot.base)")
    run_id: str | None = Field(None, description="the sweep's run id (an error run written by a sweep)")
    overrides: list[str] | None = Field(None, description="the sweep's dotted overrides of a run that failed before it started")
    time_budget_s: float | None = Field(None, description="mission.time_budget_s [s]")
    sim_time_s: float | None = Field(None, description="sim time at the end [s]")
    wall_time_s: float | None = Field(None, description="wall time of the whole run, setup included [s]")
    loop_wall_time_s: float | None = Field(None, description="wall time of the control loop [s]")
    real_time_factor: float | None = Field(None, description="sim seconds per wall second of the control loop")
    recoveries: int | None = Field(None, description="falls the robot got up from (env.recovery)")
    env_status: str | None = Field(None, description="the environment's episode status at the end (sim.env)")
    env_stats: dict[str, int | float] = Field(default_factory=dict, description="the environment's counters (steps, scans, distance, ...)")
    events: list[dict[str, Any]] = Field(default_factory=list, description="resets, falls, recoveries and the episode end: {time_s, kind, ...}")
    collisions_by_obstacle: dict[str, int] = Field(default_factory=dict, description="contacts per obstacle name, most first")
    agent: AgentSummary | None = Field(None, description="the seeker's totals")
    error: str | None = Field(None, description="'Type: message' of the exception of an error run (details in error.json)")
    notes: list[str] = Field(default_factory=list, description="parts of the folder that could not be written, and why")


def plain(obj: Any) -> Any:
    """``obj`` with numpy scalars and arrays (and tuples), inside dicts and lists too, as plain
    JSON values: what ``json.dumps`` and the summary's ``dict[str, int | float]`` fields take."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | np.ndarray):
        return [plain(v) for v in obj]
    return obj.item() if isinstance(obj, np.generic) else obj


# Keys that early sweeps wrote into their error runs' summaries (the run spec); dropped on reading.
_LEGACY_KEYS = ("out_dir", "video", "rerun")


def write_summary(folder: Path, summary: RunSummary) -> Path:
    """Write ``folder/summary.json`` (through a ``.part`` file and a rename); returns its path."""
    path = folder / SUMMARY_FILE
    part = path.with_name(path.name + ".part")
    part.write_text(summary.model_dump_json(indent=2))
    os.replace(part, path)
    return path


def read_summary(path: str | Path) -> RunSummary:
    """The ``RunSummary`` in ``path`` (a summary.json); raises ``SummaryError`` naming the file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise SummaryError(f"{path}: unreadable: {e}") from None
    if not isinstance(data, dict):
        raise SummaryError(f"{path}: a {type(data).__name__}, not a mapping")
    for key in _LEGACY_KEYS:
        data.pop(key, None)
    try:
        return RunSummary.model_validate(data)
    except ValidationError as e:
        bad = "; ".join(f"{'.'.join(map(str, err['loc']))}: {err['msg']}" for err in e.errors(include_url=False)[:3])
        raise SummaryError(f"{path}: not a run summary: {bad}") from None
