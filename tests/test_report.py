"""Reports from a synthetic sweep folder: figures, Markdown table, confidence intervals."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from rich.console import Console
from scipy import stats
from typer.testing import CliRunner

from scenarios import cli
from scenarios.loader import load_scenario, scenario_to_yaml
from scenarios.report import ReportError, collect_runs, make_report, mean_ci, snr_series

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True)
def _radio_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(tmp_path / "radio_cache"))


def _metrics(rng, n_steps: int, level_db: float) -> pd.DataFrame:
    t = np.arange(n_steps) * 0.05
    fresh = np.arange(n_steps) % 2 == 0  # 10 Hz SNR at a 20 Hz loop
    snr = np.where(fresh, level_db + rng.normal(0, 3, n_steps) + 0.05 * t, np.nan)
    snr[10] = np.nan  # a dropout on a fresh step: not a measurement
    return pd.DataFrame({
        "time_s": t, "x_m": 2 + 0.1 * t, "y_m": 2 + 0.05 * t, "yaw_rad": 0.0, "snr_db": snr, "snr_fresh": fresh,
    })


def _synthetic_sweep(tmp_path, finals: dict[tuple[str, str], list[float]]):
    rng = np.random.default_rng(0)
    cfg = scenario_to_yaml(load_scenario("open_room"))
    root = tmp_path / "sweep"
    for (scenario, model), levels in finals.items():
        for seed, level in enumerate(levels):
            d = root / "runs" / f"{scenario}__{model}__s{seed}"
            d.mkdir(parents=True)
            _metrics(rng, 200, level).to_parquet(d / "metrics.parquet")
            (d / "config.yaml").write_text(cfg)
            (d / "summary.json").write_text(json.dumps({
                "scenario": scenario, "model": model, "planner": "hierarchical", "seed": seed, "status": "not reached",
                "reached": seed <= 1, "time_to_source_s": [12.5, 30.0][seed] if seed <= 1 else None,
                "time_budget_s": 60.0, "falls": int(seed == 2), "real_time_factor": 2.0,
            }))
    bad = root / "runs" / "open_room__gp__s9"
    bad.mkdir()
    (bad / "summary.json").write_text(json.dumps({"scenario": "open_room", "model": "gp", "planner": "hierarchical", "seed": 9, "status": "error",
                                                  "error": "ValueError: boom"}))
    return root


def test_snr_series_against_numpy():
    rng = np.random.default_rng(1)
    df = _metrics(rng, 100, 10.0)
    ser = snr_series(df)
    keep = df["snr_fresh"].to_numpy() & np.isfinite(df["snr_db"].to_numpy())
    vals = df["snr_db"].to_numpy()[keep]
    assert len(ser) == keep.sum() == 49
    np.testing.assert_allclose(ser["max_snr_db"], [vals[: i + 1].max() for i in range(len(vals))])
    np.testing.assert_allclose(ser["cum_snr_db"], [vals[: i + 1].sum() for i in range(len(vals))])
    np.testing.assert_allclose(ser["time_s"], df["time_s"].to_numpy()[keep])


@pytest.mark.parametrize("values", [[1.0, 2.0, 4.0], [10.0, 12.5, 9.0, 11.0, 13.0], [3.0, 3.5]])
def test_mean_ci_matches_scipy(values):
    mean, half, n = mean_ci(values)
    lo, hi = stats.t.interval(0.95, len(values) - 1, loc=np.mean(values), scale=stats.sem(values))
    assert n == len(values) and mean == pytest.approx(np.mean(values))
    assert half == pytest.approx((hi - lo) / 2)
    _, half90, _ = mean_ci(values, 0.9)
    lo, hi = stats.t.interval(0.9, len(values) - 1, loc=np.mean(values), scale=stats.sem(values))
    assert half90 == pytest.approx((hi - lo) / 2)


def test_mean_ci_degenerate():
    assert math.isnan(mean_ci([5.0])[1]) and mean_ci([5.0])[0] == 5.0
    assert mean_ci([])[2] == 0
    assert mean_ci([3.0, 3.0, 3.0])[1] == 0.0  # no spread, no interval
    assert mean_ci([1.0, float("nan"), 3.0])[2] == 2
    with pytest.raises(ValueError, match="confidence"):
        mean_ci([1.0, 2.0], 1.5)


def test_report_from_synthetic_sweep(tmp_path):
    finals = {("open_room", "fg"): [20.0, 25.0, 22.0], ("open_room", "gp"): [15.0, 18.0], ("other_room", "fg"): [5.0]}
    root = _synthetic_sweep(tmp_path, finals)
    res = make_report(root)
    out = root / "report"
    for name in ("sim_results.png", "snr_map_open_room.png", "map_open_room.png"):
        assert (out / name).read_bytes()[:8] == PNG, name
    md = (out / "report.md").read_text()
    table = pd.read_csv(out / "summary.csv")
    # independent reference: final max / cumulative SNR of each run straight from its table
    runs = collect_runs(root)
    for (scenario, model), _levels in finals.items():
        dirs = runs[(runs["scenario"] == scenario) & (runs["model"] == model) & (runs["status"] != "error")]["run_dir"]
        finals_max, finals_cum = [], []
        for d in dirs:
            m = pd.read_parquet(f"{d}/metrics.parquet")
            v = m.loc[m["snr_fresh"] & m["snr_db"].notna(), "snr_db"].to_numpy()
            finals_max.append(v.max())
            finals_cum.append(v.sum())
        row = table[(table["scenario"] == scenario) & (table["model"] == model)].iloc[0]
        assert row["n"] == len(finals_max)
        assert row["max_snr_db"] == pytest.approx(np.mean(finals_max))
        assert row["cum_snr_db"] == pytest.approx(np.mean(finals_cum))
        if len(finals_max) > 1:
            lo, hi = stats.t.interval(0.95, len(finals_max) - 1, loc=np.mean(finals_max), scale=stats.sem(finals_max))
            assert row["max_snr_ci_db"] == pytest.approx((hi - lo) / 2)
            assert f"{np.mean(finals_max):.1f} ± {(hi - lo) / 2:.1f}" in md
        else:
            assert math.isnan(row["max_snr_ci_db"])
    gp = table[(table["scenario"] == "open_room") & (table["model"] == "gp")].iloc[0]
    assert gp["n_error"] == 1 and gp["n"] == 2
    fg = table[(table["scenario"] == "open_room") & (table["model"] == "fg")].iloc[0]
    assert fg["reached_fraction"] == pytest.approx(2 / 3)
    lo, hi = stats.t.interval(0.95, 1, loc=21.25, scale=stats.sem([12.5, 30.0]))
    assert fg["time_to_source_s"] == pytest.approx(21.25) and fg["time_to_source_ci_s"] == pytest.approx((hi - lo) / 2)
    # a run that never reached counts as its budget: fg seeds reached at 12.5 s and 30 s, seed 2 never
    lo, hi = stats.t.interval(0.95, 2, loc=np.mean([12.5, 30.0, 60.0]), scale=stats.sem([12.5, 30.0, 60.0]))
    assert fg["time_to_source_budget_s"] == pytest.approx(np.mean([12.5, 30.0, 60.0]))
    assert fg["time_to_source_budget_ci_s"] == pytest.approx((hi - lo) / 2)
    assert fg["falls"] == 1 and fg["planner"] == "hierarchical"
    assert "| open_room | Factor graph | hierarchical | 3 | 0 |" in md
    assert "open_room__gp__s9" in md and "boom" in md  # failed runs are listed
    assert "other_room" in res["map_errors"] or "map_other_room" in res["figures"]


def test_report_separates_planners(tmp_path):
    root = _synthetic_sweep(tmp_path, {("open_room", "fg"): [20.0, 21.0]})
    other = root / "runs" / "open_room__fg__lawnmower__s0"
    src = root / "runs" / "open_room__fg__s0"
    other.mkdir()
    (other / "config.yaml").write_text((src / "config.yaml").read_text())
    (other / "metrics.parquet").write_bytes((src / "metrics.parquet").read_bytes())
    summary = json.loads((src / "summary.json").read_text())
    (other / "summary.json").write_text(json.dumps({**summary, "planner": "lawnmower", "reached": False, "time_to_source_s": None}))
    table = make_report(root, maps=False)["table"]
    lm = table[table["planner"] == "lawnmower"].iloc[0]
    hi = table[table["planner"] == "hierarchical"].iloc[0]
    assert lm["n"] == 1 and hi["n"] == 2
    assert lm["time_to_source_budget_s"] == 60.0 and hi["time_to_source_budget_s"] == pytest.approx(21.25)


def test_report_cli_and_empty_folder(tmp_path, monkeypatch):
    root = _synthetic_sweep(tmp_path, {("open_room", "fg"): [20.0, 21.0]})
    monkeypatch.setattr(cli, "out_console", Console(width=250))  # wide enough that no header wraps
    res = CliRunner().invoke(cli.app, ["report", str(root), "--out", str(tmp_path / "rep"), "--no-maps"])
    assert res.exit_code == 0, res.output
    # the printed table names the planner, and units in brackets survive (they are not rich markup)
    assert "planner" in res.output and "hierarchical" in res.output and "max SNR [dB]" in res.output
    assert (tmp_path / "rep" / "report.md").is_file() and (tmp_path / "rep" / "sim_results.png").is_file()
    assert not (tmp_path / "rep" / "map_open_room.png").exists()
    (tmp_path / "empty").mkdir()
    with pytest.raises(ReportError, match="no run folders"):
        make_report(tmp_path / "empty")
