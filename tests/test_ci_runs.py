"""Headless runs of every paper scenario, shortened, through the `seeker` command line (as CI runs them).

Each run must finish with a valid status, no fall, real measurements and real motion: a seeker
that stands still, falls or crashes fails these tests.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from scenarios import cli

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
