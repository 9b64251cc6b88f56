"""Reports from a folder of runs: the paper's figures (max and cumulative SNR until t per model
and trial, ground-truth SNR maps with trajectory overlays) and a Markdown summary table with
means and 95 % confidence intervals (Student t) per scenario and model.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

MODEL_COLORS = {"fg": "tab:blue", "gp": "tab:orange", "gp_limited": "tab:green"}
MODEL_LABELS = {"fg": "Factor graph", "gp": "Gaussian process", "gp_limited": "GP (limited)"}
# Metric-table columns of metrics.parquet the report reads; alternatives in order of preference.
_TIME_COLS = ("time_s", "sim_time_s", "t_s")
_SNR_COLS = ("snr_db", "measured_snr_db")
_X_COLS = ("x_m", "pose_true_x_m", "true_x_m", "pose_x_m")
_Y_COLS = ("y_m", "pose_true_y_m", "true_y_m", "pose_y_m")


class ReportError(ValueError):
    """A folder that holds no runs, or a run folder the report cannot read."""


def mean_ci(values: Sequence[float], confidence: float = 0.95) -> tuple[float, float, int]:
    """(mean, half width of the two-sided Student-t confidence interval, n) of finite values.

    The half width is t_{(1+c)/2, n-1} * s / sqrt(n) with the sample standard deviation s; it is
    NaN for fewer than two values (no spread to estimate).
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = int(x.size)
    if n == 0:
        return (math.nan, math.nan, 0)
    mean = float(x.mean())
    if n < 2:
        return (mean, math.nan, n)
    s = float(x.std(ddof=1))
    return (mean, float(stats.t.ppf(0.5 + confidence / 2.0, n - 1) * s / math.sqrt(n)), n)


def _pick(df: pd.DataFrame, names: Sequence[str]) -> str | None:
    return next((c for c in names if c in df.columns), None)


def snr_series(metrics: pd.DataFrame) -> pd.DataFrame:
    """Measurement time series of one run: time_s, snr_db (fresh samples only), max_snr_db
    (maximum measured until t), cum_snr_db (sum of measurements until t)."""
    tcol, scol = _pick(metrics, _TIME_COLS), _pick(metrics, _SNR_COLS)
    if tcol is None or scol is None:
        raise ReportError(f"metrics table has no time/SNR columns (columns: {list(metrics.columns)})")
    m = metrics
    if "snr_fresh" in m.columns:
        m = m[m["snr_fresh"].astype(bool)]
    t = m[tcol].to_numpy(dtype=float)
    s = m[scol].to_numpy(dtype=float)
    keep = np.isfinite(t) & np.isfinite(s)  # dropouts are NaN: not measurements
    t, s = t[keep], s[keep]
    return pd.DataFrame({"time_s": t, "snr_db": s, "max_snr_db": np.maximum.accumulate(s) if s.size else s, "cum_snr_db": np.cumsum(s)})


def trajectory(metrics: pd.DataFrame) -> np.ndarray:
    """Ground-truth 2-D trajectory of one run # [T, 2] (empty when the table has no positions)."""
    xc, yc = _pick(metrics, _X_COLS), _pick(metrics, _Y_COLS)
    if xc is None or yc is None:
        return np.zeros((0, 2))
    xy = metrics[[xc, yc]].to_numpy(dtype=float)
    return xy[np.all(np.isfinite(xy), axis=1)]


def collect_runs(root: str | Path) -> pd.DataFrame:
    """One row per run folder under ``root`` (any depth): its summary plus ``run_dir``."""
    root = Path(root)
    if not root.is_dir():
        raise ReportError(f"{root}: no such folder")
    rows = []
    for sp in sorted(root.rglob("summary.json")):
        if sp.parent.name.endswith(".tmp"):
            continue  # a run still being written
        try:
            s = json.loads(sp.read_text())
        except ValueError as e:
            raise ReportError(f"{sp}: unreadable summary: {e}") from None
        flat = {k: v for k, v in s.items() if not isinstance(v, dict | list)}
        flat["run_dir"] = str(sp.parent)
        rows.append(flat)
    if not rows:
        raise ReportError(f"{root}: no run folders (no summary.json below it)")
    df = pd.DataFrame(rows)
    for col, default in (("scenario", "?"), ("model", "?"), ("planner", "?"), ("seed", -1), ("status", "?")):
        # A missing key (or null: a worker that died before it knew) must not drop the run from a group.
        df[col] = df[col].fillna(default) if col in df.columns else default
    return df


def _final_metrics(runs: pd.DataFrame) -> pd.DataFrame:
    out = []
    for _, r in runs.iterrows():
        mp = Path(r["run_dir"]) / "metrics.parquet"
        fin = {"final_max_snr_db": math.nan, "final_cum_snr_db": math.nan, "final_n_measurements": 0}
        if mp.is_file():
            ser = snr_series(pd.read_parquet(mp))
            if len(ser):
                fin = {"final_max_snr_db": float(ser["max_snr_db"].iloc[-1]), "final_cum_snr_db": float(ser["cum_snr_db"].iloc[-1]),
                       "final_n_measurements": len(ser)}
        out.append(fin)
    return pd.concat([runs.reset_index(drop=True), pd.DataFrame(out, columns=list(out[0]) if out else None)], axis=1)


def summary_table(runs: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Per (scenario, model, planner): n, final max SNR and cumulative SNR (mean and CI half width),
    fraction of runs that reached the source, time to source over the runs that reached it and over
    all runs (a run that never reached, or fell, counts as its time budget), falls, mean real-time
    factor. Error runs are counted apart."""
    df = _final_metrics(runs)
    rows = []
    for (sc, model, planner), g in df.groupby(["scenario", "model", "planner"], sort=True):
        good = g[g["status"] != "error"]
        mx, mx_ci, n = mean_ci(good["final_max_snr_db"].tolist(), confidence)
        cs, cs_ci, _ = mean_ci(good["final_cum_snr_db"].tolist(), confidence)
        reached = good["reached"].astype(float).mean() if "reached" in good.columns and len(good) else math.nan
        rtf = good["real_time_factor"].astype(float).mean() if "real_time_factor" in good.columns and len(good) else math.nan
        tts = good["time_to_source_s"].dropna().astype(float).tolist() if "time_to_source_s" in good.columns else []
        tt, tt_ci, n_tt = mean_ci(tts, confidence)
        tb, tb_ci = math.nan, math.nan
        if "time_budget_s" in good.columns and len(good):
            reached_t = good["time_to_source_s"] if "time_to_source_s" in good.columns else pd.Series(math.nan, index=good.index)
            budget_counted = reached_t.astype(float).where(reached_t.notna(), good["time_budget_s"].astype(float))
            tb, tb_ci, _ = mean_ci(budget_counted.tolist(), confidence)
        falls = int(good["falls"].fillna(0).sum()) if "falls" in good.columns else 0
        rows.append({
            "scenario": sc, "model": model, "planner": planner, "n": n, "n_error": int((g["status"] == "error").sum()),
            "max_snr_db": mx, "max_snr_ci_db": mx_ci, "cum_snr_db": cs, "cum_snr_ci_db": cs_ci,
            "reached_fraction": reached, "time_to_source_s": tt, "time_to_source_ci_s": tt_ci, "n_reached": n_tt,
            "time_to_source_budget_s": tb, "time_to_source_budget_ci_s": tb_ci, "falls": falls,
            "real_time_factor": rtf,
        })
    return pd.DataFrame(rows)


def _fmt(v: float, ci: float | None = None, digits: int = 1) -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    if ci is None:
        return f"{v:.{digits}f}"
    return f"{v:.{digits}f} ± {ci:.{digits}f}" if math.isfinite(ci) else f"{v:.{digits}f} (n=1)"


def markdown_table(table: pd.DataFrame, confidence: float = 0.95) -> str:
    pct = f"{confidence * 100:g} %"
    head = (
        f"| scenario | model | planner | n | errors | max SNR [dB] (mean ± {pct} CI) | cumulative SNR [dB] (mean ± {pct} CI) "
        "| reached | time to source [s] (runs that reached it) | time to source [s] (unreached = budget) | falls "
        "| real-time factor |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {r.scenario} | {MODEL_LABELS.get(r.model, r.model)} | {r.planner} | {r.n} | {r.n_error} "
        f"| {_fmt(r.max_snr_db, r.max_snr_ci_db)} "
        f"| {_fmt(r.cum_snr_db, r.cum_snr_ci_db, 0)} | {_fmt(r.reached_fraction, None, 2)} "
        f"| {_fmt(r.time_to_source_s, r.time_to_source_ci_s, 0)} "
        f"| {_fmt(r.time_to_source_budget_s, r.time_to_source_budget_ci_s, 0)} | {r.falls} "
        f"| {_fmt(r.real_time_factor, None, 2)} |\n"
        for r in table.itertuples()
    )
    return head + body


def plot_sim_results(runs: pd.DataFrame, path: Path) -> Path:
    """The paper's simulation-results figure: one row per scenario, max SNR until t (left) and
    cumulative SNR until t (right), one line per trial, coloured by model."""
    import matplotlib.pyplot as plt

    scenarios = sorted(runs["scenario"].unique())
    fig, axes = plt.subplots(len(scenarios), 2, figsize=(11, 3.6 * len(scenarios)), squeeze=False)
    for i, sc in enumerate(scenarios):
        seen = set()
        for _, r in runs[(runs["scenario"] == sc) & (runs["status"] != "error")].sort_values(["model", "seed"]).iterrows():
            mp = Path(r["run_dir"]) / "metrics.parquet"
            if not mp.is_file():
                continue
            ser = snr_series(pd.read_parquet(mp))
            color = MODEL_COLORS.get(r["model"], None)
            label = None if r["model"] in seen else MODEL_LABELS.get(r["model"], r["model"])
            seen.add(r["model"])
            axes[i, 0].step(ser["time_s"], ser["max_snr_db"], where="post", color=color, alpha=0.8, lw=1.2, label=label)
            axes[i, 1].plot(ser["time_s"], ser["cum_snr_db"], color=color, alpha=0.8, lw=1.2, label=label)
        axes[i, 0].set(title=f"{sc}: maximal SNR until t", xlabel="time [s]", ylabel="max SNR [dB]")
        axes[i, 1].set(title=f"{sc}: cumulative SNR until t", xlabel="time [s]", ylabel="sum of SNR [dB]")
        for ax in axes[i]:
            ax.grid(True, alpha=0.3)
            if seen:
                ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _draw_layout(ax, layout) -> None:
    from matplotlib.patches import Polygon

    for s in layout.solids():
        if s.blocks_motion:
            ax.add_patch(Polygon(s.footprint_polygon(), closed=True, facecolor="0.15" if "wall" in s.kind else "0.45", edgecolor="none", alpha=0.9))


def plot_map_with_trajectories(scenario_name: str, runs: pd.DataFrame, path: Path) -> Path:
    """Ground-truth SNR map of a scenario (sim.radio's map and plot) with every run's trajectory."""
    import matplotlib.pyplot as plt

    from scenarios.runner import scenario_snr_map_figure

    cfg_path = Path(runs.iloc[0]["run_dir"]) / "config.yaml"
    fig, ax = scenario_snr_map_figure(cfg_path)
    seen = set()
    for _, r in runs.iterrows():
        mp = Path(r["run_dir"]) / "metrics.parquet"
        if not mp.is_file():
            continue
        xy = trajectory(pd.read_parquet(mp))
        if len(xy) == 0:
            continue
        label = None if r["model"] in seen else MODEL_LABELS.get(r["model"], r["model"])
        seen.add(r["model"])
        ax.plot(xy[:, 0], xy[:, 1], color=MODEL_COLORS.get(r["model"], "w"), lw=1.0, alpha=0.9, label=label)
        ax.plot(xy[0, 0], xy[0, 1], "o", color="w", ms=4)
    if seen:
        ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"{scenario_name}: ground-truth SNR and trajectories")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def make_report(root: str | Path, out_dir: str | Path | None = None, confidence: float = 0.95, maps: bool = True) -> dict:
    """Write ``sim_results.png``, ``snr_map_<scenario>.png`` and ``map_<scenario>.png`` (ground truth,
    and with trajectories, when ``maps``), ``summary.csv`` and
    ``report.md`` into ``out_dir`` (default ``<root>/report``); returns their paths and the table."""
    root = Path(root)
    runs = collect_runs(root)
    out = Path(out_dir) if out_dir is not None else root / "report"
    out.mkdir(parents=True, exist_ok=True)
    table = summary_table(runs, confidence)
    table.to_csv(out / "summary.csv", index=False)
    figs = {"sim_results": plot_sim_results(runs, out / "sim_results.png")}
    map_errors = {}
    if maps:
        from scenarios.loader import load_scenario
        from scenarios.runner import write_snr_map_png

        for sc, g in runs[runs["status"] != "error"].groupby("scenario"):
            try:
                scenario = load_scenario(Path(g.iloc[0]["run_dir"]) / "config.yaml")
                figs[f"snr_map_{sc}"] = write_snr_map_png(scenario, out / f"snr_map_{sc}.png")
                figs[f"map_{sc}"] = plot_map_with_trajectories(sc, g, out / f"map_{sc}.png")
            except Exception as e:  # noqa: BLE001 - a missing map must not sink the whole report
                map_errors[sc] = f"{type(e).__name__}: {e}"
    n_err = int((runs["status"] == "error").sum())
    md = [
        f"# Report: {root}\n",
        f"{len(runs)} runs ({n_err} failed) in {runs['scenario'].nunique()} scenarios; models: "
        f"{', '.join(sorted(map(str, runs['model'].unique())))}.\n",
        "## Summary\n",
        f"Final values at the end of each run; ± is the half width of the {confidence * 100:g} % "
        "confidence interval of the mean (Student t, n - 1 degrees of freedom).\n",
        markdown_table(table, confidence),
        "\n## Maximal and cumulative SNR until t\n",
        "![sim results](sim_results.png)\n",
    ]
    for k, p in figs.items():
        if k.startswith("snr_map_"):
            md += [f"\n## {k[8:]}: ground-truth SNR map\n", f"![{k}]({p.name})\n"]
        elif k.startswith("map_"):
            md += [f"\n## {k[4:]}: trajectories on the ground-truth SNR map\n", f"![{k}]({p.name})\n"]
    for sc, err in map_errors.items():
        md.append(f"\n(no map for {sc}: {err})\n")
    if n_err:
        md.append("\n## Failed runs\n")
        for _, r in runs[runs["status"] == "error"].iterrows():
            md.append(f"- `{Path(r['run_dir']).name}`: {r.get('error', 'see error.json')}\n")
    (out / "report.md").write_text("\n".join(md))
    return {"out_dir": str(out), "report": str(out / "report.md"), "figures": {k: str(v) for k, v in figs.items()}, "table": table, "map_errors": map_errors}
