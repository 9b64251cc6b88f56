"""Headless runs of every paper scenario, shortened, through the `seeker` command line (as CI runs
them), and a tiny version of every sweep file and of the report, so the pipeline cannot rot.

Each run must finish with a valid status, no fall, real measurements and real motion: a seeker
that stands still, falls or crashes fails these tests.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from scenarios import cli
from scenarios.loader import SWEEP_DIR, load_scenario
from scenarios.report import make_report
from scenarios.report_data import collect_runs, read_csv
from scenarios.report_stats import statistics, statistics_from_csv
from scenarios.sweep import expand_runs, load_sweep, run_sweep

PAPER_SCENARIOS = ["garage_a", "garage_b", "garage_corridor", "garage_outside", "garage_large", "random_garage"]


@pytest.fixture(scope="module")
def radio_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("radio_cache")


def _run(tmp_path, radio_cache, monkeypatch, *args):
    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(radio_cache))
    out = tmp_path / "run"
    res = CliRunner().invoke(cli.app, ["run", *args, "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output + res.stderr
    summary = json.loads((out / "summary.json").read_text())
    df = pd.read_parquet(out / "metrics.parquet")
    return summary, df


def _path_length_m(df: pd.DataFrame) -> float:
    xy = df[["x_m", "y_m"]].to_numpy()
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


@pytest.mark.slow
@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_scenario_runs_headless_planar(name, tmp_path, radio_cache, monkeypatch):
    summary, df = _run(tmp_path, radio_cache, monkeypatch, name, "--base", "planar", "--set", "mission.time_budget_s=60")
    assert summary["status"] in ("reached", "not reached"), summary
    assert summary["falls"] == 0
    assert sum(summary["collisions_by_obstacle"].values()) == summary["collisions"]
    assert summary["sim_time_s"] == pytest.approx(60.0, abs=0.1) or summary["status"] == "reached"
    assert summary["n_measurements"] > 100
    assert np.isfinite(summary["max_snr_db"]) and np.isfinite(summary["min_distance_m"])
    assert _path_length_m(df) > 10.0, "the seeker barely moved in 60 s"


@pytest.mark.slow
def test_one_legged_run(tmp_path, radio_cache, monkeypatch):
    summary, df = _run(tmp_path, radio_cache, monkeypatch, "garage_b", "--base", "legged", "--set", "mission.time_budget_s=30",
                       "--set", "env.recovery.enabled=true")
    assert summary["base"] == "legged"
    assert summary["status"] in ("reached", "not reached"), summary
    assert summary["falls"] == 0 and summary["recoveries"] == 0
    kinds = [e["kind"] for e in summary["events"]]
    assert kinds[0] == "reset" and "fall" not in kinds
    assert _path_length_m(df) > 5.0, "the legged seeker barely moved in 30 s"


# ---- the sweep files and the report pipeline ---------------------------------------------------

SWEEP_FILES = sorted(p.stem for p in SWEEP_DIR.glob("*.yaml"))
TINY_SET = ["mission.time_budget_s=3", "seeker.planner_params.latency=zero"]


@pytest.mark.parametrize("name", SWEEP_FILES)
def test_sweep_file_expands_through_the_schema(name):
    """Every run of every packaged sweep validates as a scenario: a dotted key that does not exist
    (or a value the schema rejects) fails here, not hours into a sweep."""
    sweep, path = load_sweep(name)
    runs = expand_runs(sweep, path, Path("/tmp/unused"))
    assert len({r.run_id for r in runs}) == len(runs)
    seen = set()
    for r in runs:
        key = (r.scenario, r.model, r.planner, r.base, tuple(r.overrides))  # the seed changes nothing the schema checks
        if key in seen:
            continue
        seen.add(key)
        sc = load_scenario(r.scenario, r.all_overrides())
        assert (sc.seeker.model, sc.seeker.planner) == (r.model or sc.seeker.model, r.planner or sc.seeker.planner)


def test_paper_sweeps_are_the_issue_s_design():
    paper, _ = load_sweep("paper_sim")
    legged, _ = load_sweep("paper_sim_legged")
    for sw, n_seeds, base in ((paper, 20, "planar"), (legged, 5, "legged")):
        assert set(sw.scenarios) == {"garage_a", "garage_b"} and sw.models == ["fg", "gp", "gp_limited"]
        assert sw.planners == ["hierarchical"] and len(sw.seeds) == n_seeds and sw.base == base
        assert "seeker.planner_params.latency=measured" in sw.set
    sc = load_scenario("garage_a", ["seeker.model=gp_limited"])
    from seeker.belief import make_model

    assert make_model(sc.seeker.model, **sc.seeker.model_params).config.limit_k == 200  # the paper's k_g
    for name in [n for n in SWEEP_FILES if n.startswith("ablation_")]:
        sw, _ = load_sweep(name)
        assert set(sw.scenarios) == {"garage_a", "garage_b"} and len(sw.seeds) == 10 and sw.base == "planar", name
        assert len(sw.overrides) >= 2, name


def _world_trace(scenario, n_steps: int = 30) -> dict:
    """What the world does with a fixed command sequence: true poses, SNR samples, lidar ranges."""
    from scenarios.runner import build

    env, _agent, _layout, _tx = build(scenario)
    ts = env.reset()
    trace = {"pose": [], "snr": [], "lidar": []}
    cmds = np.random.default_rng(0).uniform([-0.2, -0.2, -0.5], [0.8, 0.2, 0.5], (n_steps, 3))
    for cmd in cmds:
        obs = ts.observation
        trace["pose"].append(np.asarray(obs["pose_true"], float).copy())
        trace["snr"].append(float(obs["snr_db"]))
        trace["lidar"].append(np.asarray(obs["lidar_ranges"], float).copy())
        ts = env.step(cmd)
    return {k: np.asarray(v) for k, v in trace.items()}


def test_paired_seeds_fix_the_world_whatever_the_model(radio_cache, monkeypatch):
    """A run's seed fixes its start, sensor noise and fading: the world's streams derive from the
    scenario seed alone (scenarios.runner.derive_seeds), so the models see the same world."""
    from scenarios.runner import derive_seeds

    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(radio_cache))
    assert derive_seeds(3) == derive_seeds(3) and derive_seeds(3) != derive_seeds(4)
    assert len(set(derive_seeds(3).values())) == 3  # env, sensor and agent streams are distinct
    traces = {m: _world_trace(load_scenario("open_room", [f"seeker.model={m}", "seed=3"])) for m in ("fg", "gp", "gp_limited")}
    for m in ("gp", "gp_limited"):
        for k in ("pose", "snr", "lidar"):
            np.testing.assert_array_equal(traces[m][k], traces["fg"][k], err_msg=f"{m}: {k}")
    assert np.isfinite(traces["fg"]["snr"]).sum() >= 10  # real samples were compared
    other = _world_trace(load_scenario("open_room", ["seeker.model=fg", "seed=4"]))
    ok = np.isfinite(other["snr"]) & np.isfinite(traces["fg"]["snr"])
    assert not np.array_equal(other["snr"][ok], traces["fg"]["snr"][ok])  # another seed: other noise and fading


def _tiny_sweep(name: str, tmp_path: Path) -> Path:
    """The sweep file ``name`` shrunk for CI: the open room, one seed (two for the paper sweeps, so
    pairs exist), the first two override sets, a 3 s budget, planar base, zero latency."""
    sweep, _ = load_sweep(name)
    body = sweep.model_dump(mode="json", exclude={"workers", "executor", "video", "rerun"})
    body.update(name=f"tiny_{name}", scenarios=["open_room"], seeds=[0, 1] if name.startswith("paper") else [0], base="planar",
                overrides=sweep.overrides[:2], set=list(sweep.set) + TINY_SET)
    path = tmp_path / f"tiny_{name}.yaml"
    path.write_text(yaml.safe_dump(body))
    return path


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in SWEEP_FILES if n != "ci_tiny"])
def test_tiny_sweep_and_report(name, tmp_path, radio_cache, monkeypatch):
    """Each sweep, shrunk, runs end to end and `seeker report` writes its CSV, tables and figures."""
    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(radio_cache))
    res = run_sweep(_tiny_sweep(name, tmp_path), tmp_path / "sw", executor="local", workers=1)
    assert res["n_error"] == 0, res["results"]
    rep = make_report(tmp_path / "sw", maps=False)
    runs = read_csv(rep["csv"][0])
    assert len(runs) == res["n_runs"] and set(runs["status"]) <= {"reached", "not reached"}
    assert (runs["n_measurements"] > 10).all() and runs["max_snr_db"].notna().all()
    for fig in ("sim_results", "time_to_source", "inference_scaling"):
        assert Path(rep["figures"][fig]).stat().st_size > 1000
    sweep, _ = load_sweep(name)
    if len(sweep.overrides) > 1:
        assert "ablation_effects" in rep["figures"] and not rep["tables"]["ablation_effects"].empty


@pytest.mark.slow
def test_ci_tiny_through_the_cli(tmp_path, radio_cache, monkeypatch):
    """The CI sweep as a user runs it: `seeker sweep ci_tiny` then `seeker report --csv`; every run
    is in the CSV and the statistics recompute from it."""
    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(radio_cache))
    out, csv = tmp_path / "ci", tmp_path / "ci.csv"
    res = CliRunner().invoke(cli.app, ["sweep", "ci_tiny", "--executor", "local", "--workers", "1", "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(cli.app, ["report", str(out), "--csv", str(csv), "--quiet"])
    assert res.exit_code == 0, res.output
    runs = read_csv(csv)
    sweep, path = load_sweep("ci_tiny")
    assert sorted(runs["run_id"]) == sorted(r.run_id for r in expand_runs(sweep, path, out))
    assert set(runs["ablation_value"]) == {"3", "1"} and set(runs["ablation_reference"]) == {"3"}
    from_csv = statistics_from_csv(csv)
    assert set(from_csv["claims"]["claim"]) == {"1", "2", "3", "4"}
    for name, table in statistics(collect_runs(out)[0]).items():
        pd.testing.assert_frame_equal(table, from_csv[name], check_dtype=False)
