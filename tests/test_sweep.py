"""Sweeps: grid expansion, failing runs, --resume, foreign folders, Ray; interrupted runs."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from scenarios import cli
from scenarios.loader import load_scenario
from scenarios.runner import run_scenario
from scenarios.sweep import (
    SweepError,
    check_ray_address,
    expand_runs,
    load_sweep,
    prepare_sweep_dir,
    run_status,
    run_sweep,
)


@pytest.fixture(autouse=True)
def _radio_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(tmp_path / "radio_cache"))


def _write_sweep(path: Path, **fields) -> Path:
    body = {"name": "t", "scenarios": ["open_room"], "models": ["fg"], "seeds": [0], "base": "planar",
            "set": ["mission.time_budget_s=1"], **fields}
    path.write_text(yaml.safe_dump(body))
    return path


def test_grid_expansion(tmp_path):
    p = _write_sweep(tmp_path / "g.yaml", scenarios=["open_room", "garage_a"], models=["fg", "gp", "gp_limited"],
                     planners=["hierarchical", "greedy"], seeds=4, overrides=[[], ["radio.shadowing.sigma_db=6"]])
    sweep, path = load_sweep(p)
    runs = expand_runs(sweep, path, tmp_path / "out")
    assert len(runs) == 2 * 3 * 2 * 2 * 4
    assert len({r.run_id for r in runs}) == len(runs)
    assert len({r.out_dir for r in runs}) == len(runs)
    r = next(r for r in runs if r.run_id == "garage_a__gp__greedy__o1__s3")
    ov = r.all_overrides()
    assert {"seeker.model=gp", "seeker.planner=greedy", "seed=3", "robot.base=planar", "radio.shadowing.sigma_db=6",
            "mission.time_budget_s=1"} == set(ov)
    s = load_scenario(r.scenario, ov)
    assert (s.seeker.model, s.seeker.planner, s.seed, s.robot.base) == ("gp", "greedy", 3, "planar")


def test_runs_execute_seed_by_seed(tmp_path):
    # A sweep stopped part-way must hold complete paired sets: all models of seed 0 first.
    p = _write_sweep(tmp_path / "o.yaml", scenarios=["open_room", "garage_a"], models=["fg", "gp"], seeds=3)
    sweep, path = load_sweep(p)
    todo = prepare_sweep_dir(sweep, path, tmp_path / "out", resume=False)
    assert [r.seed for r in todo] == sorted(r.seed for r in todo)
    first = todo[:4]
    assert {(Path(r.scenario).stem, r.model) for r in first} == {(s, m) for s in ("open_room", "garage_a") for m in ("fg", "gp")}
    assert {r.seed for r in first} == {0}
    assert len(expand_runs(sweep, path, tmp_path / "out")) == len(todo) == 12


def test_bad_sweep_file_names_field(tmp_path):
    p = _write_sweep(tmp_path / "b.yaml", seeds="many")
    with pytest.raises(SweepError, match=r"b\.yaml: seeds"):
        load_sweep(p)
    p = _write_sweep(tmp_path / "c.yaml", executor="slurm")
    with pytest.raises(SweepError, match="executor"):
        load_sweep(p)


def test_failing_run_is_recorded_and_resume_semantics(tmp_path):
    """One good run and one whose override is invalid: the sweep finishes, the bad run has
    error.json; --resume skips the finished run only; a changed sweep file is refused."""
    p = _write_sweep(tmp_path / "s.yaml", overrides=[[], ["mission.time_budget_s=-1"]])
    out = tmp_path / "sw"
    res = run_sweep(p, out, "local", workers=1)
    assert (res["n_runs"], res["n_done"], res["n_error"], res["skipped"]) == (2, 1, 1, 0)
    good, bad = out / "runs" / "open_room__fg__default__o0__s0", out / "runs" / "open_room__fg__default__o1__s0"
    assert run_status(good) in ("reached", "not reached")
    assert run_status(bad) == "error"
    err = json.loads((bad / "error.json").read_text())
    assert err["type"] == "ScenarioError" and "mission.time_budget_s = -1" in err["message"]
    meta = json.loads((out / "sweep.json").read_text())
    assert len(meta["sweep_hash"]) == 64 and len(meta["runs"]) == 2
    # the same folder without --resume is refused
    with pytest.raises(SweepError, match="--resume"):
        run_sweep(p, out, "local", workers=1)
    # --resume redoes only the failed run
    mtime = (good / "summary.json").stat().st_mtime_ns
    res2 = run_sweep(p, out, "local", workers=1, resume=True)
    assert res2["skipped"] == 1 and [r["run_id"] for r in res2["results"]] == [bad.name]
    assert (good / "summary.json").stat().st_mtime_ns == mtime
    # a folder of another sweep file is refused, even with --resume
    p.write_text(p.read_text() + "\ndescription: changed\n")
    with pytest.raises(SweepError, match="another sweep file"):
        run_sweep(p, out, "local", workers=1, resume=True)


def test_cli_sweep_exit_code_and_non_sweep_folder(tmp_path):
    p = _write_sweep(tmp_path / "s.yaml", overrides=[["mission.time_budget_s=-1"]])
    res = CliRunner().invoke(cli.app, ["sweep", str(p), "--out", str(tmp_path / "o"), "--workers", "1", "--quiet"])
    assert res.exit_code == 1  # the sweep ran; one run failed
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("mine")
    res = CliRunner().invoke(cli.app, ["sweep", str(p), "--out", str(tmp_path / "other")])
    assert res.exit_code == 2 and "not a sweep folder" in res.stderr


def test_local_process_pool_runs_two(tmp_path):
    p = _write_sweep(tmp_path / "s.yaml", models=["fg", "gp"])
    res = run_sweep(p, tmp_path / "pool", "local", workers=2)
    assert res["n_done"] == 2 and res["n_error"] == 0
    for rid in ("open_room__fg__default__s0", "open_room__gp__default__s0"):
        s = json.loads((tmp_path / "pool" / "runs" / rid / "summary.json").read_text())
        assert s["model"] == rid.split("__")[1] and s["sim_time_s"] == pytest.approx(1.0)


def test_unreachable_ray_address_fails_before_anything_is_written(tmp_path):
    p = _write_sweep(tmp_path / "s.yaml")
    out = tmp_path / "never"
    with pytest.raises(SweepError, match="not reachable"):
        run_sweep(p, out, "ray", workers=1, address="127.0.0.1:9")
    assert not out.exists()
    with pytest.raises(SweepError, match="HOST:PORT"):
        check_ray_address("nonsense")
    res = CliRunner().invoke(cli.app, ["sweep", str(p), "--executor", "ray", "--address", "127.0.0.1:9", "--out", str(out)])
    assert res.exit_code == 2 and "not reachable" in res.stderr


@pytest.mark.slow
def test_ray_executor_two_tiny_runs(tmp_path):
    p = _write_sweep(tmp_path / "s.yaml", models=["fg", "gp"])
    res = run_sweep(p, tmp_path / "ray", "ray", workers=2)
    assert res["n_done"] == 2 and res["n_error"] == 0 and res["executor"] == "ray"
    for rid in ("open_room__fg__default__s0", "open_room__gp__default__s0"):
        assert run_status(tmp_path / "ray" / "runs" / rid) in ("reached", "not reached")


def test_interrupted_run_leaves_a_valid_marked_folder(tmp_path):
    s = load_scenario("open_room", ["mission.time_budget_s=5"])
    out = tmp_path / "int"

    def hook(t, budget):
        if t >= 1.0:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_scenario(s, out, progress=hook)
    assert not out.with_name("int.tmp").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["sim_time_s"] == pytest.approx(1.0)
    df = pd.read_parquet(out / "metrics.parquet")
    assert df["time_s"].iloc[-1] == pytest.approx(1.0)
    assert load_scenario(out / "config.yaml") == s
    # a resumed sweep would redo it
    from scenarios.summary import DONE_STATUSES, RunStatus

    assert run_status(out) == RunStatus.interrupted and run_status(out) not in DONE_STATUSES
