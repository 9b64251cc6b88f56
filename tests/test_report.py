"""Reports from synthetic sweep folders: the per-run CSV, bootstrap statistics, claims, figures,
robustness to damaged runs, and the CLI."""

from __future__ import annotations

import errno
import json
import math

import numpy as np
import pandas as pd
import pytest
import yaml
from rich.console import Console
from typer.testing import CliRunner

from scenarios import cli, cli_sweep, report_data
from scenarios.loader import load_scenario, scenario_to_yaml
from scenarios.report import make_report
from scenarios.report_data import (
    ReportError,
    collect_runs,
    cum_col,
    max_col,
    read_csv,
    snr_series,
    write_csv,
)
from scenarios.report_stats import (
    FAILS,
    HOLDS,
    INCONCLUSIVE,
    bootstrap_ci,
    claims,
    model_table,
    paired_differences,
    statistics,
    statistics_from_csv,
    verdict,
)

PNG = b"\x89PNG\r\n\x1a\n"
BUDGET_S = 600.0
DT_S = 0.5  # synthetic control step [s]; SNR fresh every other step


@pytest.fixture(autouse=True)
def _radio_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(tmp_path / "radio_cache"))


def _metrics(rng, level_db: float, plan_ms_per_meas: float, budget_s: float = BUDGET_S) -> pd.DataFrame:
    t = np.arange(0.0, budget_s + 1e-9, DT_S)
    n = len(t)
    fresh = np.arange(n) % 2 == 0
    snr = np.where(fresh, level_db + rng.normal(0, 3, n) + 0.02 * t, np.nan)
    snr[10] = np.nan  # a dropout on a fresh step: not a measurement
    n_meas = np.cumsum(fresh & np.isfinite(snr))
    replan = np.arange(n) % 4 == 0
    plan_s = np.where(replan, 0.01 + 1e-3 * plan_ms_per_meas * n_meas, 0.0)  # wall time per replan [s]
    return pd.DataFrame({
        "time_s": t, "x_m": 2 + 0.01 * t, "y_m": 2 + 0.005 * t, "yaw_rad": 0.0, "snr_db": snr, "snr_fresh": fresh,
        "model_time_s": np.cumsum(fresh) * 1e-4, "planner_time_s": np.cumsum(plan_s), "n_measurements": n_meas,
    })


def _write_run(root, run_id, summary, metrics=None, cfg=None):
    d = root / "runs" / run_id
    d.mkdir(parents=True)
    if metrics is not None:
        metrics.to_parquet(d / "metrics.parquet")
    if cfg is not None:
        (d / "config.yaml").write_text(cfg)
    (d / "summary.json").write_text(json.dumps(summary))
    return d


def _sweep_folder(tmp_path, levels: dict[str, list[float]], gp_offset_db=-3.0, overrides=None, slope=None):
    """A sweep folder like ``seeker sweep`` writes: sweep.yaml and runs/<id>/ with synthetic metrics.
    ``levels``: ablation value index -> base SNR level per seed; models fg and gp (gp offset)."""
    rng = np.random.default_rng(0)
    root = tmp_path / "sweep"
    root.mkdir()
    overrides = overrides or [[]]
    sweep = {"name": "t", "scenarios": ["open_room"], "models": ["fg", "gp"], "planners": ["hierarchical"],
             "seeds": len(next(iter(levels.values()))), "base": "planar", "overrides": overrides}
    (root / "sweep.yaml").write_text(yaml.safe_dump(sweep))
    cfg = scenario_to_yaml(load_scenario("open_room"))
    slope = slope or {"fg": 0.0, "gp": 2.0}
    for k, seeds in levels.items():
        for model in ("fg", "gp"):
            for seed, level in enumerate(seeds):
                rid = "__".join(["open_room", model, "hierarchical", *([f"o{k}"] if len(overrides) > 1 else []), f"s{seed}"])
                m = _metrics(rng, level + (gp_offset_db if model == "gp" else 0.0), slope[model])
                reached = seed % 3 == 0
                ser = snr_series(m)
                _write_run(root, rid, {
                    "scenario": "open_room", "model": model, "planner": "hierarchical", "base": "planar", "seed": seed,
                    "status": "reached" if reached else "not reached", "reached": reached,
                    "time_to_source_s": 100.0 + 10 * seed if reached else None, "time_budget_s": BUDGET_S,
                    "max_snr_db": float(ser["max_snr_db"].iloc[-1]), "cumulative_snr": float(ser["cum_snr_db"].iloc[-1]),
                    "min_distance_m": 1.0, "falls": 0, "collisions": seed, "n_measurements": len(ser), "wall_time_s": 5.0,
                }, m, cfg)
    return root


# ---- statistics against independent references ------------------------------------------------


def test_snr_series_and_horizons_against_numpy():
    m = _metrics(np.random.default_rng(1), 10.0, 0.0)
    ser = snr_series(m)
    keep = m["snr_fresh"].to_numpy() & np.isfinite(m["snr_db"].to_numpy())
    vals, times = m["snr_db"].to_numpy()[keep], m["time_s"].to_numpy()[keep]
    np.testing.assert_allclose(ser["max_snr_db"], np.maximum.accumulate(vals))
    np.testing.assert_allclose(ser["cum_snr_db"], np.cumsum(vals))
    mx, cs = report_data.series_at(ser, np.array([60.0, 300.0, 700.0]), BUDGET_S)
    for t, a, b in zip((60.0, 300.0), mx, cs, strict=False):
        assert a == pytest.approx(vals[times <= t].max()) and b == pytest.approx(vals[times <= t].sum())
    assert math.isnan(mx[2]) and math.isnan(cs[2])  # past the budget: no value


def test_bootstrap_ci_covers_the_true_mean():
    """Coverage of the 95 % interval over 300 normal samples of 20 (the paper sweep's size): near 0.95."""
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(300):
        x = rng.normal(5.0, 2.0, 20)
        _, lo, hi, n = bootstrap_ci(x.tolist(), rng, n_resamples=2000)
        hits += lo <= 5.0 <= hi
        assert n == 20
    assert 0.88 <= hits / 300 <= 0.98  # the percentile bootstrap undercovers slightly at n = 20


def test_bootstrap_ci_width_matches_normal_theory_and_is_seeded():
    x = np.random.default_rng(3).normal(0.0, 1.0, 400)
    mean, lo, hi, _ = bootstrap_ci(x.tolist(), np.random.default_rng(0))
    half = 1.959964 * x.std(ddof=1) / math.sqrt(len(x))  # large-n normal interval of the mean
    assert mean == pytest.approx(x.mean())
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.08)
    assert bootstrap_ci(x.tolist(), np.random.default_rng(0)) == (mean, lo, hi, 400)
    assert bootstrap_ci([2.0, 2.0], np.random.default_rng(0)) == (2.0, 2.0, 2.0, 2)
    one = bootstrap_ci([5.0, float("nan"), None], np.random.default_rng(0))
    assert one[0] == 5.0 and math.isnan(one[1]) and one[3] == 1
    assert bootstrap_ci([], np.random.default_rng(0))[3] == 0
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci([1.0, 2.0], np.random.default_rng(0), confidence=1.5)


@pytest.mark.parametrize(("lo", "hi", "claim", "margin", "expected"), [
    (0.5, 2.0, "greater", 0, HOLDS), (-2.0, -0.1, "greater", 0, FAILS), (-1.0, 1.0, "greater", 0, INCONCLUSIVE),
    (-2.0, -0.1, "less", 0, HOLDS), (0.1, 1.0, "less", 0, FAILS), (-1.0, 1.5, "equivalent", 2.0, HOLDS),
    (2.5, 4.0, "equivalent", 2.0, FAILS), (1.0, 3.0, "equivalent", 2.0, INCONCLUSIVE), (math.nan, math.nan, "greater", 0, INCONCLUSIVE),
])
def test_verdict(lo, hi, claim, margin, expected):
    assert verdict(lo, hi, claim, margin) == expected


def test_verdict_rejects_bad_claims():
    with pytest.raises(ValueError, match="claim"):
        verdict(0.0, 1.0, "bigger")
    with pytest.raises(ValueError, match="margin"):
        verdict(0.0, 1.0, "equivalent", 0.0)


def test_paired_differences_pair_on_seed():
    # fg = gp + 2 dB exactly per seed, while the seeds spread by 10 dB: pairing removes the spread.
    base = np.arange(10) * 10.0
    rows = [{"scenario": "s", "model": m, "planner": "h", "base": "planar", "ablation_value": "", "seed": k, "status": "not reached",
             "max_snr_db": v + (2.0 if m == "fg" else 0.0), "time_to_source_s": math.nan, "time_budget_s": 60.0, "reached": False}
            for m in ("fg", "gp") for k, v in enumerate(base)]
    runs = pd.DataFrame(rows)
    d = paired_differences(runs, "model", [("fg", "gp")], ["max_snr_db"])
    assert len(d) == 1 and d.iloc[0]["n_pairs"] == 10
    assert d.iloc[0]["mean"] == pytest.approx(2.0) and d.iloc[0]["ci_low"] == pytest.approx(2.0) and d.iloc[0]["ci_high"] == pytest.approx(2.0)
    table = model_table(runs.assign(cumulative_snr=0.0, **{max_col(t): 0.0 for t in (60, 120, 300, 600)},
                                    **{cum_col(t): 0.0 for t in (60, 120, 300, 600)}))
    fg = table[(table["model"] == "fg") & (table["metric"] == "max_snr_db")].iloc[0]
    assert fg["mean"] == pytest.approx(base.mean() + 2.0) and fg["ci_low"] < fg["mean"] < fg["ci_high"]


def test_planning_time_slope_ignores_a_paused_replan():
    """A replan that took 5 s of wall time (the process paused) leaves the per-run slope of
    planning time against measurements at its true 2 ms per measurement; least squares would not."""
    n = np.arange(1, 201, dtype=float) * 10.0  # measurements at each replan
    plan_s = 1e-3 + 2e-3 * n  # [s]: 2 ms per measurement
    plan_s[-3] += 5.0
    m = pd.DataFrame({"n_measurements": n, "planner_time_s": np.cumsum(plan_s)})
    r = report_data._plan_scaling(m)
    assert r["plan_ms_per_1k_measurements"] == pytest.approx(2000.0, rel=1e-6)
    assert abs(1e6 * np.polyfit(n, plan_s, 1)[0] - 2000.0) > 50.0  # the outlier does tilt least squares


def test_planning_cpu_time_has_its_own_columns():
    """The cumulative ``planner_cpu_s`` gives the CPU columns their own mean and slope (here 0.5 ms
    per measurement against 2 ms of wall time: a loaded machine); runs recorded without it leave
    them NaN and the wall-time columns as they were."""
    n = np.arange(1, 101, dtype=float) * 10.0
    wall_s, cpu_s = 1e-3 + 2e-3 * n, 1e-3 + 5e-4 * n  # [s] per replan
    m = pd.DataFrame({"n_measurements": n, "planner_time_s": np.cumsum(wall_s), "planner_cpu_s": np.cumsum(cpu_s)})
    r = report_data._plan_scaling(m)
    assert r["plan_cpu_ms_per_1k_measurements"] == pytest.approx(500.0, rel=1e-6)
    assert r["mean_plan_cpu_ms"] == pytest.approx(1e3 * cpu_s.mean(), rel=1e-9)
    assert r["plan_ms_per_1k_measurements"] == pytest.approx(2000.0, rel=1e-6)
    old = report_data._plan_scaling(m.drop(columns="planner_cpu_s"))
    assert math.isnan(old["mean_plan_cpu_ms"]) and math.isnan(old["plan_cpu_ms_per_1k_measurements"])
    assert old["plan_ms_per_1k_measurements"] == r["plan_ms_per_1k_measurements"] and old["n_plans"] == 100


# ---- the report from a sweep folder ------------------------------------------------------------


def test_csv_rows_and_statistics_recompute_from_csv(tmp_path):
    overrides = [["seeker.planner_params.beta=3"], ["seeker.planner_params.beta=1"]]
    root = _sweep_folder(tmp_path, {0: [20.0, 22.0, 21.0, 23.0], 1: [21.0, 23.0, 22.0, 25.0]}, overrides=overrides)
    runs, skipped = collect_runs(root)
    assert skipped == [] and len(runs) == 16
    assert set(runs["ablation_parameter"]) == {"seeker.planner_params.beta"}
    assert set(runs["ablation_value"]) == {"3", "1"} and set(runs["ablation_reference"]) == {"3"}
    r = runs[runs["run_id"] == "open_room__gp__hierarchical__o1__s2"].iloc[0]
    assert r["ablation_value"] == "1" and r["model"] == "gp" and r["seed"] == 2
    m = pd.read_parquet(root / "runs" / r["run_id"] / "metrics.parquet")
    v = m.loc[m["snr_fresh"] & m["snr_db"].notna()]
    assert r[max_col(120)] == pytest.approx(v.loc[v["time_s"] <= 120, "snr_db"].max())
    assert r[cum_col(300)] == pytest.approx(v.loc[v["time_s"] <= 300, "snr_db"].sum())
    assert r["n_plans"] == (np.arange(len(m)) % 4 == 0).sum()
    ev = report_data.plan_events(m)
    assert r["plan_ms_per_1k_measurements"] == pytest.approx(1e6 * np.polyfit(ev["n_measurements"], ev["plan_wall_s"], 1)[0])  # exact line: any fit
    assert r["plan_ms_per_1k_measurements"] == pytest.approx(2000.0, rel=1e-6)  # gp: 2 ms per measurement, by construction

    res = make_report(root, csv=tmp_path / "out" / "t.csv", maps=False)
    direct = statistics(runs)
    from_csv = statistics_from_csv(tmp_path / "out" / "t.csv")
    assert set(direct) == set(from_csv) == {"models", "model_differences", "claims", "ablation_effects"}
    for name in direct:
        pd.testing.assert_frame_equal(direct[name], from_csv[name], check_dtype=False)
        pd.testing.assert_frame_equal(direct[name], res["tables"][name], check_dtype=False)
    eff = direct["ablation_effects"]
    assert set(eff["comparison"]) == {"1 - 3"}
    one = eff[(eff["model"] == "fg") & (eff["metric"] == "max_snr_db") & (eff["scenario"] == "open_room")].iloc[0]
    a = runs[(runs["model"] == "fg") & (runs["ablation_value"] == "1")].sort_values("seed")["max_snr_db"].to_numpy()
    b = runs[(runs["model"] == "fg") & (runs["ablation_value"] == "3")].sort_values("seed")["max_snr_db"].to_numpy()
    assert one["mean"] == pytest.approx(np.mean(a - b)) and one["n_pairs"] == 4
    out = root / "report"
    for name in ("sim_results.png", "time_to_source.png", "inference_scaling.png", "ablation_effects.png"):
        assert (out / name).read_bytes()[:8] == PNG, name
    md = (out / "report.md").read_text()
    assert "## Ablation: seeker.planner_params.beta against 3" in md and "| 1 - 3 | open_room | fg |" in md


def test_claims_from_known_effects(tmp_path):
    # fg 6 dB above gp in every seed, and gp's planning time grows 2 ms per measurement while fg's is flat
    root = _sweep_folder(tmp_path, {0: [18.0, 20.0, 22.0, 19.0, 21.0, 20.0]}, gp_offset_db=-6.0)
    runs, _ = collect_runs(root)
    c = claims(runs)
    by = {(r.claim, r.comparison): r for r in c.itertuples()}
    assert by[("1", "fg - gp")].verdict == HOLDS and by[("2", "fg - gp")].verdict == HOLDS
    assert by[("4", "gp - fg")].verdict == HOLDS
    assert by[("4", "gp - fg")].estimate == pytest.approx(2000.0, rel=1e-6)
    assert ("3", "gp_limited - gp") not in by  # no gp_limited runs: no claim 3 row
    flipped = claims(runs.assign(model=runs["model"].map({"fg": "gp", "gp": "fg"})))
    assert flipped[(flipped["claim"] == "1") & (flipped["comparison"] == "fg - gp")]["verdict"].iloc[0] == FAILS


def test_damaged_and_partial_runs_are_skipped(tmp_path):
    root = _sweep_folder(tmp_path, {0: [20.0, 21.0, 22.0]})
    runs_dir = root / "runs"
    (runs_dir / "open_room__fg__hierarchical__s1" / "metrics.parquet").write_bytes(b"PAR1 not a parquet file")
    (runs_dir / "open_room__gp__hierarchical__s2" / "summary.json").write_text("{ truncated")
    for suffix in (".tmp", ".old", ".part"):  # left by a run being written or replaced: never counted
        src = runs_dir / "open_room__fg__hierarchical__s0"
        dst = runs_dir / f"open_room__fg__hierarchical__s0{suffix}"
        dst.mkdir()
        for f in src.iterdir():
            dst.joinpath(f.name).write_bytes(f.read_bytes())
    _write_run(root, "open_room__gp__hierarchical__s9", {"scenario": "open_room", "model": "gp", "planner": "hierarchical",
                                                           "seed": 9, "status": "error", "error": "ValueError: boom"})
    src = runs_dir / "open_room__gp__hierarchical__s0"
    summary = {**json.loads((src / "summary.json").read_text()), "seed": 7, "status": "interrupted"}
    _write_run(root, "open_room__gp__hierarchical__s7", summary, pd.read_parquet(src / "metrics.parquet"))
    res = make_report(root, maps=False)
    skipped = dict(res["skipped"])
    assert set(skipped) == {str(runs_dir / "open_room__fg__hierarchical__s1"), str(runs_dir / "open_room__gp__hierarchical__s2")}
    assert "metrics.parquet" in skipped[str(runs_dir / "open_room__fg__hierarchical__s1")]
    assert "summary.json" in skipped[str(runs_dir / "open_room__gp__hierarchical__s2")]
    table = read_csv(res["csv"][0])
    assert len(table) == 6 and not table["run_id"].str.contains(r"\.").any()
    models = res["tables"]["models"]
    n_runs = models[models["metric"] == "max_snr_db"].set_index("model")["n_runs"]
    assert n_runs.to_dict() == {"fg": 2, "gp": 2}  # the damaged, error and interrupted runs are left out
    assert table.loc[table["run_id"] == "open_room__gp__hierarchical__s9", "status"].iloc[0] == "error"
    md = (root / "report" / "report.md").read_text()
    assert "open_room__fg__hierarchical__s1" in md and "boom" in md and "open_room__gp__hierarchical__s7`: interrupted" in md


def test_unreached_runs_get_a_trajectory_figure(tmp_path):
    root = _sweep_folder(tmp_path, {0: [20.0, 21.0]})
    res = make_report(root)
    unreached = sorted(k for k in res["figures"] if k.startswith("unreached_"))
    assert unreached == ["unreached_open_room__fg__hierarchical__s1", "unreached_open_room__gp__hierarchical__s1"]
    for k in (*unreached, "snr_map_open_room"):
        assert (root / "report" / f"{k}.png").read_bytes()[:8] == PNG


def test_unreadable_sweep_file_leaves_ablation_columns_empty(tmp_path):
    root = _sweep_folder(tmp_path, {0: [20.0], 1: [21.0]}, overrides=[["seeker.planner_params.beta=3"], ["seeker.planner_params.beta=1"]])
    (root / "sweep.yaml").write_text("seeds: [oops")
    runs, skipped = collect_runs(root)
    assert len(runs) == 4 and set(runs["ablation_value"]) == {""}
    assert skipped[0][0] == str(root / "sweep.yaml") and "ablation columns left empty" in skipped[0][1]


def test_read_csv_names_the_file_and_missing_columns(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("scenario,model\nopen_room,fg\n")
    with pytest.raises(ReportError, match=r"bad\.csv.*missing columns: run_id"):
        read_csv(bad)
    with pytest.raises(ReportError, match="no readable run folders"):
        (tmp_path / "empty").mkdir()
        collect_runs(tmp_path / "empty")
    with pytest.raises(ReportError, match="no such folder"):
        collect_runs(tmp_path / "missing")


def test_report_cli(tmp_path, monkeypatch):
    root = _sweep_folder(tmp_path, {0: [20.0, 21.0]})
    (root / "runs" / "open_room__fg__hierarchical__s0" / "summary.json").write_text("[1, 2")
    monkeypatch.setattr(cli_sweep, "out_console", Console(width=250))
    monkeypatch.setattr(cli_sweep, "err_console", Console(width=250, stderr=True))
    res = CliRunner().invoke(cli.app, ["report", str(root), "--out", str(tmp_path / "rep"), "--no-maps", "--csv", str(tmp_path / "r.csv")])
    assert res.exit_code == 0, res.output
    assert "warning: skipped" in res.output and "open_room__fg__hierarchical__s0" in res.output
    assert "max SNR at the end [dB]" in res.output and "claim 1" in res.output
    assert len(read_csv(tmp_path / "r.csv")) == 3
    assert (tmp_path / "rep" / "report.md").is_file()


def test_report_cli_write_failure_is_one_line(tmp_path, monkeypatch):
    root = _sweep_folder(tmp_path, {0: [20.0, 21.0]})
    target = tmp_path / "full" / "runs.csv"

    def disk_full(runs, path):
        raise OSError(errno.ENOSPC, "No space left on device", str(target))

    monkeypatch.setattr("scenarios.report.write_csv", disk_full)
    monkeypatch.setattr(cli_sweep, "err_console", Console(width=250, stderr=True))
    res = CliRunner().invoke(cli.app, ["report", str(root), "--no-maps", "-q"])
    assert res.exit_code == 1
    assert "Traceback" not in res.output
    assert f"error: cannot write the report: {target}: No space left on device" in res.output


def test_write_csv_round_trip(tmp_path):
    root = _sweep_folder(tmp_path, {0: [20.0, 21.0]})
    runs, _ = collect_runs(root)
    back = read_csv(write_csv(runs, tmp_path / "a" / "b.csv"))
    pd.testing.assert_frame_equal(runs[back.columns.tolist()], back, check_dtype=False)


def test_planner_differences_against_the_hierarchical_planner(tmp_path):
    runs, _ = collect_runs(_sweep_folder(tmp_path, {0: [20.0, 21.0, 19.0]}))
    baseline = runs.assign(planner="lawnmower", max_snr_db=runs["max_snr_db"] - 4.0)
    d = statistics(pd.concat([runs, baseline], ignore_index=True))["planner_differences"]
    row = d[(d["metric"] == "max_snr_db") & (d["model"] == "fg")].iloc[0]
    assert row["comparison"] == "hierarchical - lawnmower" and row["n_pairs"] == 3
    assert row["mean"] == pytest.approx(4.0) and row["ci_low"] == pytest.approx(4.0)
    assert "planner_differences" not in statistics(runs)
