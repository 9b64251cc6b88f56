"""Sweeps: a grid of runs (scenario x model x planner x seed x override set) on a local process
pool or on Ray, each run written atomically into its own folder under ``<out>/runs/``.

The sweep folder holds ``sweep.yaml`` (a copy of the sweep file), ``sweep.json`` (its hash and the
run list) and ``runs/<run_id>/``. A failing run leaves ``error.json`` and a summary with status
"error" and does not stop the sweep; ``resume`` skips finished runs and refuses a folder written
by another sweep file. The sweep folder is locked for the whole sweep (a second writer is refused);
Ctrl-C, SIGTERM or SIGHUP stop it within a few seconds: running runs are marked "interrupted",
pending ones are not started, ``sweep_result.json`` is written and ``SweepInterrupted`` raised; a
second Ctrl-C kills the workers at once. The runs execute in ``scenarios.sweep_exec``.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import time
from collections.abc import Callable, Sequence
from enum import StrEnum
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from scenarios.interrupts import stop_signals_interrupt
from scenarios.loader import SWEEP_DIR, ScenarioError, format_validation_error, read_yaml
from scenarios.run_folder import folder_lock, run_status
from scenarios.run_spec import RunSpec
from scenarios.summary import DONE_STATUSES, RunStatus
from scenarios.sweep_exec import execute_run, run_local, run_ray
from seeker.belief.config import ModelName
from seeker.planner.planners import PlannerName
from sim.walker.config import Base

__all__ = ["execute_run", "run_status"]  # re-exported: one place to find a sweep's parts

RUNS_DIR = "runs"
RESULT_FILE = "sweep_result.json"


class Executor(StrEnum):
    """Where a sweep's runs execute."""

    local = "local"  # a process pool on this machine
    ray = "ray"  # Ray tasks (a local Ray instance or a cluster)


class SweepError(ValueError):
    """A sweep that cannot start (bad file, foreign or non-empty folder, unreachable cluster)."""


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C, SIGTERM or SIGHUP after writing ``sweep_result.json``; ``result`` is its dict."""

    def __init__(self, result: dict):
        super().__init__("sweep interrupted")
        self.result = result


class SweepConfig(BaseModel):
    """A sweep file: the grid axes, shared overrides and what each run writes."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field("sweep", description="sweep name (default output folder name)")
    description: str = Field("", description="what the sweep reproduces")
    scenarios: list[str] = Field(min_length=1, description="scenario names or YAML paths (relative to the sweep file)")
    models: list[ModelName | None] = Field([None], description="belief models (seeker.model); null = the scenario's")
    planners: list[PlannerName | None] = Field([None], description="planners (seeker.planner); null = the scenario's")
    seeds: list[int] = Field([0], min_length=1, description="run seeds (the scenario's top-level seed); an int N means 0..N-1")
    base: Base | None = Field(None, description="robot base for every run; null = the scenario's")
    overrides: list[list[str]] = Field([[]], min_length=1, description="override sets, one grid axis (each a list of key=value)")
    set: list[str] = Field([], description="overrides applied to every run (key=value)")
    video: bool = Field(False, description="write video.mp4 in every run folder")
    rerun: bool = Field(False, description="write recording.rrd in every run folder")
    workers: int | None = Field(None, ge=1, description="default number of parallel runs (CLI --workers wins)")
    executor: Executor | None = Field(None, description="default executor (CLI --executor wins); null = local")

    @field_validator("seeds", mode="before")
    @classmethod
    def _seed_count(cls, v):
        if isinstance(v, int) and not isinstance(v, bool):
            if v < 1:
                raise ValueError(f"seeds: a count must be >= 1, got {v}")
            return list(range(v))
        return v


def load_sweep(path: str | Path) -> tuple[SweepConfig, Path]:
    """A validated sweep file (path or packaged name under ``scenarios/sweeps``); raises ``SweepError``."""
    p = Path(path)
    if not p.is_file():
        cand = SWEEP_DIR / f"{path}.yaml"
        if p.suffix in (".yaml", ".yml") or not cand.is_file():
            known = ", ".join(sorted(q.stem for q in SWEEP_DIR.glob("*.yaml")))
            raise SweepError(f"{path}: no such sweep file (packaged sweeps: {known})")
        p = cand
    try:
        raw = read_yaml(p)
    except ScenarioError as e:
        raise SweepError(str(e)) from None
    if not isinstance(raw, dict):
        raise SweepError(f"{p}: a sweep must be a mapping, got {type(raw).__name__}")
    try:
        return SweepConfig.model_validate(raw), p
    except ValidationError as e:
        raise SweepError(format_validation_error(e, str(p))) from None


def sweep_hash(path: Path) -> str:
    """SHA-256 of the sweep file's bytes: a folder belongs to exactly one sweep file."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def expand_runs(sweep: SweepConfig, sweep_path: Path, out_dir: Path) -> list[RunSpec]:
    """The grid, in a stable order; run ids are unique, readable folder names."""
    runs = []
    multi_ov = len(sweep.overrides) > 1
    for sc in sweep.scenarios:
        ref = sc
        rel = (sweep_path.parent / sc)
        if sc.endswith((".yaml", ".yml")) and rel.is_file():
            ref = str(rel.resolve())
        for model in sweep.models:
            for planner in sweep.planners:
                for k, ov in enumerate(sweep.overrides):
                    for seed in sweep.seeds:
                        parts = [Path(sc).stem, model or "default", planner or "default"]
                        if multi_ov:
                            parts.append(f"o{k}")
                        parts.append(f"s{seed}")
                        rid = "__".join(parts)
                        runs.append(
                            RunSpec(
                                run_id=rid, scenario=ref, model=model, planner=planner, seed=seed,
                                base=sweep.base, overrides=list(sweep.set) + list(ov),
                                out_dir=str(out_dir / RUNS_DIR / rid), video=sweep.video, rerun=sweep.rerun,
                            )
                        )
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise SweepError(f"sweep {sweep_path}: duplicate runs {dup[:3]} (repeated scenario, model, planner or seed)")
    return runs


def prepare_sweep_dir(sweep: SweepConfig, sweep_path: Path, out_dir: Path, resume: bool) -> list[RunSpec]:
    """Create or check the sweep folder; returns the runs still to do (all of them when fresh)."""
    digest = sweep_hash(sweep_path)
    meta_path = out_dir / "sweep.json"
    runs = expand_runs(sweep, sweep_path, out_dir)
    if out_dir.exists() and any(out_dir.iterdir()):
        if not meta_path.is_file():
            raise SweepError(f"{out_dir}: exists and is not a sweep folder (no sweep.json); choose another --out")
        meta = json.loads(meta_path.read_text())
        if meta.get("sweep_hash") != digest:
            raise SweepError(
                f"{out_dir}: written by another sweep file ({meta.get('sweep_file')}, hash "
                f"{str(meta.get('sweep_hash'))[:12]}) than {sweep_path} (hash {digest[:12]}); refusing to mix them"
            )
        if not resume:
            raise SweepError(f"{out_dir}: already holds this sweep; pass --resume to finish it or choose another --out")
        return _seed_major([r for r in runs if run_status(Path(r.out_dir)) not in DONE_STATUSES])
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "sweep.yaml").write_bytes(sweep_path.read_bytes())
    meta = {
        "name": sweep.name, "sweep_file": str(sweep_path), "sweep_hash": digest,
        "created_unix_s": time.time(), "runs": [r.run_id for r in runs],
    }
    tmp = meta_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(meta, indent=2))
    os.replace(tmp, meta_path)
    return _seed_major(runs)


def _seed_major(runs: list[RunSpec]) -> list[RunSpec]:
    """Execution order: every scenario, model and override of a seed before the next seed, so a
    sweep stopped part-way (and resumed days later) holds complete paired sets of seeds."""
    return sorted(runs, key=lambda r: r.seed)  # stable: the grid order within a seed


def check_ray_address(address: str, timeout_s: float = 3.0) -> None:
    """Fail fast when a Ray head is not reachable (a TCP connect with a short timeout)."""
    if address in ("auto", "local"):
        return
    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        raise SweepError(f"--address {address!r}: expected HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise SweepError(f"Ray cluster at {address!r} is not reachable within {timeout_s:g} s: {e.strerror or e}") from None


def run_sweep(
    sweep_path: str | Path,
    out_dir: str | Path | None = None,
    executor: Executor | str | None = None,
    workers: int | None = None,
    address: str | None = None,
    resume: bool = False,
    progress: Callable[[dict, int, int], None] | None = None,
) -> dict:
    """Run a sweep; returns {"out_dir", "n_runs", "n_done", "n_error", "skipped", "results"}.

    ``progress(result, n_finished, n_total)`` is called after every run. Raises ``SweepError``
    before any run starts when the file, the folder or the cluster is wrong.
    """
    sweep, path = load_sweep(sweep_path)
    # absolute: Ray workers (maybe on other nodes, on a shared filesystem) write the run folders
    out = (Path(out_dir) if out_dir is not None else Path("runs") / sweep.name).resolve()
    chosen = executor or sweep.executor or Executor.local
    if chosen not in tuple(Executor):
        raise SweepError(f"--executor {chosen!r}: use {' or '.join(Executor)}")
    executor = Executor(chosen)
    if executor == Executor.ray:
        try:
            import ray  # noqa: F401 - only whether it is installed
        except ImportError:
            raise SweepError("--executor ray needs ray: pip install 'radio-seeker[ray]'") from None
        if address:
            check_ray_address(address)  # before touching the folder, so a typo costs nothing
    total = len(expand_runs(sweep, path, out))
    n_workers = workers or sweep.workers or max(1, os.cpu_count() or 1)
    with folder_lock(out, "sweep"), stop_signals_interrupt():
        todo = prepare_sweep_dir(sweep, path, out, resume)
        results: list[dict] = []

        def _done(res: dict) -> None:
            results.append(res)
            if progress is not None:
                progress(res, len(results), len(todo))

        interrupted = False
        try:
            if len(todo) > 1 and n_workers > 1:
                warm_maps(todo)
            if executor == Executor.local:
                run_local(todo, n_workers, _done)
            else:
                run_ray(todo, n_workers, address, _done)
        except KeyboardInterrupt:
            interrupted = True
        finished = {r["run_id"] for r in results}
        n_err = sum(r["status"] == RunStatus.error for r in results)
        summary = {
            "out_dir": str(out), "executor": executor, "workers": n_workers, "n_runs": total,
            "n_done": sum(r["status"] in DONE_STATUSES for r in results), "n_error": n_err,
            "n_interrupted": sum(r["status"] == RunStatus.interrupted for r in results),
            "skipped": total - len(todo), "interrupted": interrupted,
            "not_started": [r.run_id for r in todo if r.run_id not in finished], "results": results,
        }
        tmp = out / f"{RESULT_FILE}.part"
        tmp.write_text(json.dumps(summary, indent=2, default=str))
        os.replace(tmp, out / RESULT_FILE)
    if interrupted:
        raise SweepInterrupted(summary)
    return summary


def warm_maps(todo: Sequence[RunSpec]) -> int:
    """Compute each distinct ground-truth SNR map once, here, before the workers start, so
    parallel runs of one scenario do not all ray-trace it. Returns how many maps were distinct;
    a run whose scenario or map fails is left to fail (and be recorded) in its worker."""
    from scenarios.loader import load_scenario
    from sim.radio import ground_truth_map, map_cache_key

    seen = set()
    for spec in todo:
        try:
            sc = load_scenario(spec.scenario, spec.all_overrides())
            layout = sc.resolved_layout()
            key = map_cache_key(layout, sc.radio)
            if key not in seen:
                seen.add(key)
                ground_truth_map(layout, sc.radio)
        except Exception:  # noqa: BLE001 - recorded by the run itself
            continue
    return len(seen)
