"""The report's figures (matplotlib, Agg): the paper's simulation-results figure, time to source,
the ablation forest plot, inference time against the number of measurements, and the trajectory of
a run over the ground-truth map. Each function takes run-table rows (``scenarios.report_data``)
and writes one PNG."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402 - after the backend choice
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib import ticker  # noqa: E402
from scipy import stats  # noqa: E402

from scenarios.report_data import plan_events, series_at, snr_series, trajectory, update_events  # noqa: E402
from scenarios.report_stats import CONFIDENCE, EFFECT_METRICS  # noqa: E402
from scenarios.summary import DONE_STATUSES  # noqa: E402

MODEL_COLORS = {"fg": "tab:blue", "gp": "tab:orange", "gp_limited": "tab:green"}
MODEL_LABELS = {"fg": "Factor graph", "gp": "Gaussian process", "gp_limited": "GP (limited)"}
_GRID_DT_S = 1.0  # resolution of the time axis of the "until t" curves [s]
_BAND_RESAMPLES = 1000  # bootstrap resamples of the mean band (per time, vectorised)
_DPI = 110


def label(model: str) -> str:
    """The paper's name of a model (the key itself when unknown)."""
    return MODEL_LABELS.get(model, model)


def _color(model: str):
    return MODEL_COLORS.get(model)


def _finished(runs: pd.DataFrame) -> pd.DataFrame:
    return runs[runs["status"].isin(DONE_STATUSES)]


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=_DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _curves(rows: pd.DataFrame, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(max SNR, cumulative SNR) until each time of ``grid`` # [runs, T] each."""
    mx, cs = [], []
    for r in rows.itertuples():
        ser = snr_series(pd.read_parquet(Path(r.run_dir) / "metrics.parquet"))
        a, b = series_at(ser, grid, float(r.time_budget_s))
        mx.append(a)
        cs.append(b)
    return np.asarray(mx), np.asarray(cs)


def _mean_band(y: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs and its percentile-bootstrap band per time # [T] each (NaN where < 2 runs)."""
    mean = np.nanmean(y, axis=0) if len(y) else np.full(y.shape[1], np.nan)
    lo = np.full(y.shape[1], np.nan)
    hi = lo.copy()
    ok = np.sum(np.isfinite(y), axis=0) == len(y)
    spread = ok & (np.ptp(np.where(ok, y, 0.0), axis=0) > 0) if len(y) >= 2 else np.zeros_like(ok)
    if spread.any():
        res = stats.bootstrap((y[:, spread],), np.mean, axis=0, confidence_level=CONFIDENCE, n_resamples=_BAND_RESAMPLES,
                              method="percentile", rng=rng)
        lo[spread], hi[spread] = res.confidence_interval.low, res.confidence_interval.high
    flat = ok & ~spread & (len(y) >= 2)
    lo[flat] = hi[flat] = mean[flat]
    return mean, lo, hi


def plot_sim_results(runs: pd.DataFrame, path: Path, seed: int = 0) -> Path:
    """The paper's figure: per scenario, max SNR until t (left) and cumulative SNR until t (right);
    per model the mean with its 95 % bootstrap band, the individual trials faint."""
    rng = np.random.default_rng(seed)
    runs = _finished(runs)
    scenarios = sorted(runs["scenario"].unique())
    fig, axes = plt.subplots(max(len(scenarios), 1), 2, figsize=(11, 3.6 * max(len(scenarios), 1)), squeeze=False)
    for i, sc in enumerate(scenarios):
        sub = runs[runs["scenario"] == sc]
        budget = float(sub["time_budget_s"].max())
        grid = np.arange(0.0, budget + 1e-9, _GRID_DT_S)  # [T]
        for model, g in sub.groupby("model", sort=True):
            mx, cs = _curves(g, grid)
            for ax, y in ((axes[i, 0], mx), (axes[i, 1], cs)):
                for trial in y:
                    ax.plot(grid, trial, color=_color(model), alpha=0.3, lw=0.8)
                mean, lo, hi = _mean_band(y, rng)
                ax.plot(grid, mean, color=_color(model), lw=2.0, label=f"{label(model)} (n={len(y)})")
                ax.fill_between(grid, lo, hi, color=_color(model), alpha=0.25, lw=0)
        axes[i, 0].set(title=f"{sc}: maximal SNR until t", xlabel="time [s]", ylabel="max SNR [dB]")
        axes[i, 1].set(title=f"{sc}: cumulative SNR until t", xlabel="time [s]", ylabel="sum of SNR [dB]")
        for ax in axes[i]:
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"mean and {CONFIDENCE * 100:g} % bootstrap band; faint: individual trials", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_time_to_source(runs: pd.DataFrame, path: Path) -> Path:
    """Per scenario, the fraction of runs that reached the source by time t, per model (an
    empirical CDF whose plateau is the fraction reached)."""
    runs = _finished(runs)
    scenarios = sorted(runs["scenario"].unique())
    fig, axes = plt.subplots(1, max(len(scenarios), 1), figsize=(5.5 * max(len(scenarios), 1), 3.6), squeeze=False)
    for ax, sc in zip(axes[0], scenarios, strict=False):
        sub = runs[runs["scenario"] == sc]
        budget = float(sub["time_budget_s"].max())
        for model, g in sub.groupby("model", sort=True):
            t = np.sort(g["time_to_source_s"].dropna().to_numpy(float))
            x = np.concatenate([[0.0], np.repeat(t, 2), [budget]])
            y = np.concatenate([[0.0, 0.0], np.repeat(np.arange(1, len(t) + 1) / len(g), 2)])[: len(x)]
            ax.plot(x, y, color=_color(model), lw=1.8, label=f"{label(model)}: {len(t)}/{len(g)} reached")
        ax.set(title=f"{sc}: time to source", xlabel="time [s]", ylabel="fraction of runs at the source", ylim=(0, 1.02),
               xlim=(0, budget))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _kilo(value: float, _pos: int) -> str:
    """Tick label: ``value`` as is below 1000 in magnitude, else in thousands ("-20k")."""
    return f"{value / 1000:g}k" if abs(value) >= 1000 else f"{value:g}"


def plot_forest(effects: pd.DataFrame, path: Path, title: str) -> Path:
    """Forest plot of paired differences (``report_stats.paired_differences`` rows): one column per
    metric of ``EFFECT_METRICS``, one row per (comparison, model, scenario), mean and 95 % interval."""
    metrics = [m for m in EFFECT_METRICS if m in set(effects["metric"])]
    first = effects[effects["metric"] == metrics[0]] if metrics else effects
    rows = list(first[["comparison", "model", "scenario"]].itertuples(index=False, name=None))
    fig, axes = plt.subplots(1, max(len(metrics), 1), figsize=(4.2 * max(len(metrics), 1), 0.45 * len(rows) + 1.6),
                             squeeze=False, sharey=True)
    ypos = {r: len(rows) - 1 - k for k, r in enumerate(rows)}
    for ax, metric in zip(axes[0], metrics, strict=False):
        for r in effects[effects["metric"] == metric].itertuples():
            y = ypos.get((r.comparison, r.model, r.scenario))
            if y is None:
                continue
            pooled = r.scenario == "all"
            ax.errorbar([r.mean], [y], xerr=[[r.mean - r.ci_low], [r.ci_high - r.mean]] if math.isfinite(r.ci_low) else None,
                        fmt="D" if pooled else "o", color="k" if pooled else _color(r.model) or "tab:blue", capsize=3)
        ax.axvline(0.0, color="0.5", lw=1, ls="--")
        ax.set(title=EFFECT_METRICS[metric], xlabel="paired difference")
        # cumulative SNR differences run to tens of thousands: thousands as "k" keep the ticks apart
        ax.xaxis.set_major_locator(ticker.MaxNLocator(nbins=6))
        ax.xaxis.set_major_formatter(ticker.FuncFormatter(_kilo))
        ax.grid(True, axis="x", alpha=0.3)
    axes[0, 0].set_yticks(list(ypos.values()), [f"{c} ({m}, {s})" for c, m, s in ypos])
    fig.suptitle(f"{title}: paired differences (same scenario and seed), mean and {CONFIDENCE * 100:g} % bootstrap interval", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _binned(x: np.ndarray, y: np.ndarray, n_bins: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(bin centres, 25th, 50th, 75th percentile of ``y``) in equal-width bins of ``x`` (empty bins left out)."""
    if len(x) == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0)
    edges = np.linspace(x.min(), x.max() + 1e-9, n_bins + 1)
    k = np.clip(np.digitize(x, edges) - 1, 0, n_bins - 1)
    keep = [b for b in range(n_bins) if np.any(k == b)]
    q = np.array([np.percentile(y[k == b], [25, 50, 75]) for b in keep]).reshape(-1, 3)  # [n_kept, 3]
    return np.array([(edges[b] + edges[b + 1]) / 2 for b in keep]), q[:, 0], q[:, 1], q[:, 2]


def plot_inference_scaling(runs: pd.DataFrame, path: Path) -> Path:
    """The paper's scaling figure from the missions' telemetry: per model, the wall time per replan
    (belief queries and search, left) and the model update time per measurement (right) against
    the number of measurements so far, binned median with the interquartile range over all runs
    (not mean +- std: wall times on a shared machine have rare outliers of seconds, which would
    swamp the bins' means)."""
    runs = _finished(runs)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), squeeze=False)
    for model, g in runs.groupby("model", sort=True):
        plans, updates = [], []
        for d in g["run_dir"]:
            m = pd.read_parquet(Path(d) / "metrics.parquet")
            plans.append(plan_events(m))
            updates.append(update_events(m))
        p, u = pd.concat(plans), pd.concat(updates)
        for ax, x, y in ((axes[0, 0], p["n_measurements"], 1e3 * p["plan_wall_s"]),
                         (axes[0, 1], u["n_measurements"], 1e3 * u["update_s_per_measurement"])):
            c, lo, med, hi = _binned(np.asarray(x, float), np.asarray(y, float))
            ax.errorbar(c, med, yerr=[med - lo, hi - med], color=_color(model), marker="o", ms=3, capsize=2, label=label(model))
    axes[0, 0].set(title="planning wall time per replan", xlabel="measurements so far", ylabel="time [ms]")
    axes[0, 1].set(title="model update time per measurement", xlabel="measurements so far", ylabel="time [ms]")
    for ax in axes[0]:
        ax.grid(True, alpha=0.3)
        ax.set_ylim(bottom=0.0)
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle("from the missions' telemetry (metrics.parquet): binned median and interquartile range over all runs", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_run_on_map(run: pd.Series, path: Path) -> Path:
    """One run's trajectory (start dot, end cross) over its scenario's ground-truth SNR map."""
    from scenarios.maps import scenario_snr_map_figure

    fig, ax = scenario_snr_map_figure(Path(run["run_dir"]) / "config.yaml")
    xy = trajectory(pd.read_parquet(Path(run["run_dir"]) / "metrics.parquet"))  # [T, 2]
    if len(xy):
        ax.plot(xy[:, 0], xy[:, 1], color="w", lw=1.2)
        ax.plot(xy[0, 0], xy[0, 1], "o", color="w", ms=5)
        ax.plot(xy[-1, 0], xy[-1, 1], "x", color="r", ms=7, mew=2)
    ax.set_title(f"{run['run_id']}: {run['status']}, max SNR {run['max_snr_db']:.1f} dB, closest {run['min_distance_m']:.1f} m")
    return _save(fig, path)
