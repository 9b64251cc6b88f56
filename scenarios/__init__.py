"""The front door: YAML scenarios and their schema, the runner, sweeps, reports, the ``seeker`` CLI.

Public API (imported lazily so ``seeker --help`` stays fast)::

    load_scenario(name_or_path, overrides=()) -> Scenario      # scenarios.loader
    list_scenarios() -> list[str]
    run_scenario(scenario, out_dir, video=False, rerun=False, progress=None, overwrite=False) -> RunSummary
    read_summary(path) -> RunSummary                           # scenarios.summary
    run_sweep(sweep_file, out_dir=None, executor=None, workers=None, address=None, resume=False) -> dict
    make_report(run_folder_root, out_dir=None, csv=None, maps=True, seed=0) -> dict
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Scenario": "scenarios.schema",
    "ScenarioError": "scenarios.loader",
    "load_scenario": "scenarios.loader",
    "list_scenarios": "scenarios.loader",
    "run_scenario": "scenarios.runner",
    "RunSummary": "scenarios.summary",
    "read_summary": "scenarios.summary",
    "run_sweep": "scenarios.sweep",
    "SweepError": "scenarios.sweep",
    "make_report": "scenarios.report",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'scenarios' has no attribute {name!r}")
