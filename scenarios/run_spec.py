"""One run of a sweep (``RunSpec``: what to load and where to write it) and the dotted overrides
that select a model, planner, seed and base (``run_overrides``, shared with ``seeker run``)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

from seeker.belief.config import ModelName
from seeker.planner.planners import PlannerName


class RunSpec(BaseModel):
    """One run of a sweep: what to load and where to write it."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    run_id: str
    scenario: str
    model: ModelName | None = None
    planner: PlannerName | None = None
    seed: int = 0
    base: str | None = None
    overrides: list[str] = []
    out_dir: str = ""
    video: bool = False
    rerun: bool = False

    def all_overrides(self) -> list[str]:
        """Dotted overrides for ``load_scenario``: model, planner, seed, base, then the sweep's ``set``, then the override set (later wins)."""
        return run_overrides(model=self.model, planner=self.planner, seed=self.seed, base=self.base) + list(self.overrides)

    def identity(self) -> dict:
        """The ``RunSummary`` fields an error run of this spec records (what was asked for)."""
        return {"scenario": self.scenario, "model": self.model, "planner": self.planner, "seed": self.seed,
                "base": self.base, "overrides": list(self.overrides)}


def run_overrides(model: str | None = None, planner: str | None = None, seed: int | None = None, base: str | None = None) -> list[str]:
    """The dotted overrides that select a model, planner, seed and base (shared with ``seeker run``)."""
    out = []
    if model is not None:
        out.append(f"seeker.model={model}")
    if planner is not None:
        out.append(f"seeker.planner={planner}")
    if seed is not None:
        out.append(f"seed={int(seed)}")
    if base is not None:
        out.append(f"robot.base={base}")
    return out
