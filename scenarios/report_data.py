"""Run folders -> one table row per run: the per-run CSV of ``seeker report --csv``.

A row holds the run's identity (scenario, model, planner, base, seed, the sweep's ablation
parameter and value), its summary figures, max and cumulative SNR until each horizon of
``HORIZONS_S`` and its planning-time scaling, so every statistic of the report recomputes from
the CSV alone (``scenarios.report_stats``). Unreadable runs are skipped with a reason, never fatal.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import theilslopes

from scenarios.run_folder import LEFTOVER_SUFFIXES, METRICS_FILE
from scenarios.summary import DONE_STATUSES, SUMMARY_FILE, RunSummary, SummaryError, read_summary

HORIZONS_S = (60.0, 120.0, 300.0, 600.0)  # the paper's "until t" read-outs [s]
NO_ABLATION = ""  # ablation parameter/value of a run outside an ablation sweep
DEFAULT_LEVEL = "default"  # ablation value of a key an override set leaves at the scenario's value


def max_col(t_s: float) -> str:
    """CSV column of max SNR until ``t_s`` [dB]."""
    return f"max_snr_db_at_{t_s:g}s"


def cum_col(t_s: float) -> str:
    """CSV column of cumulative SNR until ``t_s`` [dB summed over measurements]."""
    return f"cumulative_snr_at_{t_s:g}s"


CSV_COLUMNS = [
    "run_id", "scenario", "model", "planner", "base", "seed", "ablation_parameter", "ablation_value", "ablation_reference",
    "status", "max_snr_db", "cumulative_snr", "time_to_source_s", "min_distance_m", "falls", "collisions", "n_measurements",
    "wall_time_s", "time_budget_s", "reached",
    *[c for t in HORIZONS_S for c in (max_col(t), cum_col(t))],
    "n_plans", "mean_plan_wall_ms", "plan_ms_per_1k_measurements", "mean_plan_cpu_ms", "plan_cpu_ms_per_1k_measurements",
]
_TEXT_COLUMNS = ("run_id", "scenario", "model", "planner", "base", "ablation_parameter", "ablation_value", "ablation_reference",
                 "status")
_SUMMARY_KEYS = ("scenario", "model", "planner", "base", "seed", "status", "max_snr_db", "cumulative_snr", "time_to_source_s",
                 "min_distance_m", "falls", "collisions", "n_measurements", "wall_time_s", "time_budget_s", "reached")


class ReportError(ValueError):
    """A folder that holds no readable runs, or a CSV that is not a run table."""


def is_complete_run_dir(path: Path, root: Path) -> bool:
    """False for a folder (or one above it, below ``root``) being written or replaced: a name with
    one of ``scenarios.run_folder.LEFTOVER_SUFFIXES`` (``.tmp``, ``.old``, ``.part``, ``.lock``)."""
    return not any(part.endswith(LEFTOVER_SUFFIXES) for part in path.relative_to(root).parts)


def snr_series(metrics: pd.DataFrame) -> pd.DataFrame:
    """Measurement series of one run's metrics table: time_s, snr_db (fresh, finite samples only),
    max_snr_db (maximum until t), cum_snr_db (sum until t). Raises ``ReportError`` without columns."""
    if "time_s" not in metrics.columns or "snr_db" not in metrics.columns:
        raise ReportError(f"metrics table has no time_s/snr_db columns (columns: {list(metrics.columns)})")
    m = metrics[metrics["snr_fresh"].astype(bool)] if "snr_fresh" in metrics.columns else metrics
    t = m["time_s"].to_numpy(dtype=float)
    s = m["snr_db"].to_numpy(dtype=float)
    keep = np.isfinite(t) & np.isfinite(s)  # dropouts are NaN: not measurements
    t, s = t[keep], s[keep]
    return pd.DataFrame({"time_s": t, "snr_db": s, "max_snr_db": np.maximum.accumulate(s) if s.size else s, "cum_snr_db": np.cumsum(s)})


def trajectory(metrics: pd.DataFrame) -> np.ndarray:
    """Ground-truth 2-D trajectory of one run # [T, 2] (empty when the table has no positions)."""
    if "x_m" not in metrics.columns or "y_m" not in metrics.columns:
        return np.zeros((0, 2))
    xy = metrics[["x_m", "y_m"]].to_numpy(dtype=float)
    return xy[np.all(np.isfinite(xy), axis=1)]


def series_at(series: pd.DataFrame, t_s: np.ndarray, budget_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(max SNR, cumulative SNR) until each time of ``t_s`` [T] from ``snr_series`` output.

    Before the first measurement max is NaN and the sum 0; a run that ended early (it stopped at
    the source) keeps its last values up to its ``budget_s``; beyond the budget both are NaN."""
    t_s = np.asarray(t_s, dtype=float)
    k = np.searchsorted(series["time_s"].to_numpy(), t_s, side="right")  # measurements until t
    mx = np.concatenate([[np.nan], series["max_snr_db"].to_numpy()])[k]
    cs = np.concatenate([[0.0], series["cum_snr_db"].to_numpy()])[k]
    beyond = t_s > budget_s + 1e-9
    return np.where(beyond, np.nan, mx), np.where(beyond, np.nan, cs)


def plan_events(metrics: pd.DataFrame) -> pd.DataFrame:
    """One row per replan: ``n_measurements`` then, its wall time ``plan_wall_s`` (the step's
    increase of the cumulative ``planner_time_s``) and its CPU time ``plan_cpu_s`` (of
    ``planner_cpu_s``; NaN for runs recorded before that column existed)."""
    if "planner_time_s" not in metrics.columns or "n_measurements" not in metrics.columns:
        return pd.DataFrame(columns=["n_measurements", "plan_wall_s", "plan_cpu_s"])
    pt = metrics["planner_time_s"].to_numpy(dtype=float)
    n = metrics["n_measurements"].to_numpy(dtype=float)
    d = np.diff(pt, prepend=0.0)
    ev = np.isfinite(d) & (d > 0)
    cpu = np.full(len(pt), np.nan)
    if "planner_cpu_s" in metrics.columns:
        cpu = np.diff(metrics["planner_cpu_s"].to_numpy(dtype=float), prepend=0.0)
    return pd.DataFrame({"n_measurements": n[ev], "plan_wall_s": d[ev], "plan_cpu_s": cpu[ev]})


def update_events(metrics: pd.DataFrame) -> pd.DataFrame:
    """Model update cost per measurement between control steps that added measurements:
    ``n_measurements`` and ``update_s_per_measurement`` (from the cumulative ``model_time_s``)."""
    if "model_time_s" not in metrics.columns or "n_measurements" not in metrics.columns:
        return pd.DataFrame(columns=["n_measurements", "update_s_per_measurement"])
    mt = metrics["model_time_s"].to_numpy(dtype=float)
    n = metrics["n_measurements"].to_numpy(dtype=float)
    dn, dt = np.diff(n, prepend=0.0), np.diff(mt, prepend=0.0)
    ev = (dn > 0) & np.isfinite(dt)
    return pd.DataFrame({"n_measurements": n[ev], "update_s_per_measurement": dt[ev] / dn[ev]})


def _plan_scaling(metrics: pd.DataFrame) -> dict:
    ev = plan_events(metrics)
    out = {"n_plans": len(ev)}
    for col, mean_key, slope_key in (("plan_wall_s", "mean_plan_wall_ms", "plan_ms_per_1k_measurements"),
                                     ("plan_cpu_s", "mean_plan_cpu_ms", "plan_cpu_ms_per_1k_measurements")):
        out[mean_key] = out[slope_key] = math.nan
        t = ev[col].to_numpy(dtype=float)  # [n_plans] s
        if not len(t) or not np.isfinite(t).all():
            continue
        out[mean_key] = 1e3 * float(t.mean())
        if len(t) >= 3 and np.ptp(ev["n_measurements"]) > 0:
            # Theil-Sen, not least squares: a replan's wall time on a shared machine has rare
            # multi-second outliers (the process descheduled or paused) that would tilt a fitted line.
            out[slope_key] = 1e6 * float(theilslopes(t, ev["n_measurements"].to_numpy())[0])  # [s per measurement] -> ms per 1k
    return out


def sweep_ablation(root: Path) -> dict[str, tuple[str, str, str]]:
    """run folder name -> (ablation parameter, value, reference value) from the sweep folder's ``sweep.yaml``.

    The parameter names the dotted keys the sweep's override sets vary (comma-joined); a value
    lists a set's values in that order (``DEFAULT_LEVEL`` where the set leaves a key out); the
    reference is the first set's. Empty when ``root`` holds no sweep file or the sweep has one
    override set; raises ``SweepError`` for a sweep file that does not load."""
    from scenarios.loader import parse_override
    from scenarios.sweep import expand_runs, load_sweep

    path = root / "sweep.yaml"
    if not path.is_file():
        return {}
    sweep, spath = load_sweep(path)
    if len(sweep.overrides) < 2:
        return {}
    sets = [dict((".".join(parse_override(o)[0]), o.partition("=")[2].strip()) for o in ov) for ov in sweep.overrides]
    keys = sorted({k for s in sets for k in s})
    param = ",".join(keys)
    values = [",".join(level.get(k, DEFAULT_LEVEL) for k in keys) for level in sets]
    out = {}
    for spec in expand_runs(sweep, spath, root):
        out[spec.run_id] = (param, values[sweep.overrides.index(spec.overrides[len(sweep.set):])], values[0])
    return out


def _run_row(run_dir: Path, summary: RunSummary, metrics: pd.DataFrame | None, ablation: tuple[str, str, str]) -> dict:
    row = summary.model_dump(mode="json", include=set(_SUMMARY_KEYS))
    row["run_id"] = run_dir.name
    row["error"] = summary.error or ""  # why an error run failed (report.md lists it; not a CSV column)
    row["ablation_parameter"], row["ablation_value"], row["ablation_reference"] = ablation
    budget = summary.time_budget_s if summary.time_budget_s is not None else math.nan
    if metrics is not None:
        mx, cs = series_at(snr_series(metrics), np.asarray(HORIZONS_S), budget)
        for t, a, b in zip(HORIZONS_S, mx, cs, strict=True):
            row[max_col(t)], row[cum_col(t)] = float(a), float(b)
        row.update(_plan_scaling(metrics))
    return row


def collect_runs(root: str | Path) -> tuple[pd.DataFrame, list[tuple[str, str]]]:
    """(one row per run folder below ``root``, with ``CSV_COLUMNS`` and ``run_dir``; what was
    skipped as (path, reason)). A run whose summary.json, or a finished run whose metrics.parquet,
    cannot be read is skipped; a failed or interrupted run is kept with its status (no series); an
    unreadable sweep.yaml leaves the ablation columns empty. Raises ``ReportError`` when no run is left."""
    root = Path(root)
    if not root.is_dir():
        raise ReportError(f"{root}: no such folder")
    from scenarios.sweep import SweepError

    rows, skipped = [], []
    try:
        ablation = sweep_ablation(root)
    except SweepError as e:  # the runs are still there: report them without ablation labels
        ablation = {}
        skipped.append((str(root / "sweep.yaml"), f"unreadable, ablation columns left empty: {e}"))
    for sp in sorted(root.rglob(SUMMARY_FILE)):
        run_dir = sp.parent
        if run_dir == root or not is_complete_run_dir(run_dir, root):
            continue
        try:
            summary = read_summary(sp)
        except SummaryError as e:
            skipped.append((str(run_dir), str(e)))
            continue
        metrics = None
        mp = run_dir / METRICS_FILE
        if summary.status in DONE_STATUSES:  # a failed or interrupted run may have none
            try:
                metrics = pd.read_parquet(mp)
                snr_series(metrics)
            except Exception as e:  # noqa: BLE001 - pyarrow raises several types for a damaged file
                skipped.append((str(run_dir), f"metrics.parquet unreadable: {type(e).__name__}: {e}"))
                continue
        row = _run_row(run_dir, summary, metrics, ablation.get(run_dir.name, (NO_ABLATION,) * 3))
        row["run_dir"] = str(run_dir)
        rows.append(row)
    if not rows:
        raise ReportError(f"{root}: no readable run folders (no summary.json below it)" + (f"; skipped {len(skipped)}" if skipped else ""))
    return normalise(pd.DataFrame(rows)), skipped


def normalise(df: pd.DataFrame) -> pd.DataFrame:
    """``CSV_COLUMNS`` in order (missing ones empty, then any extra ones), text columns as strings
    with "?" for unknown (a worker that died before it knew must not drop out of a group)."""
    for col in CSV_COLUMNS:
        if col not in df.columns:
            df[col] = math.nan
    for col in _TEXT_COLUMNS:
        df[col] = df[col].map(lambda v: "?" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v))
    for col in ("ablation_parameter", "ablation_value", "ablation_reference"):
        df[col] = df[col].replace("?", NO_ABLATION)
    df["seed"] = pd.to_numeric(df["seed"], errors="coerce").fillna(-1).astype(int)
    df["reached"] = df["reached"].map(lambda v: bool(v) if isinstance(v, bool | np.bool_) else str(v).lower() == "true")
    for col in set(CSV_COLUMNS) - set(_TEXT_COLUMNS) - {"seed", "reached"}:
        df[col] = pd.to_numeric(df[col], errors="coerce").astype(float)
    extra = [c for c in df.columns if c not in CSV_COLUMNS]
    return df[CSV_COLUMNS + extra].reset_index(drop=True)


def write_csv(runs: pd.DataFrame, path: str | Path) -> Path:
    """The run table as CSV (``CSV_COLUMNS``, one row per run); the parent folder is created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    runs[CSV_COLUMNS].to_csv(path, index=False)
    return path


def read_csv(path: str | Path) -> pd.DataFrame:
    """A run table written by ``write_csv``; raises ``ReportError`` naming the file and the missing columns."""
    path = Path(path)
    try:
        df = pd.read_csv(path, dtype={c: str for c in _TEXT_COLUMNS}, keep_default_na=False, na_values=[""])
    except (OSError, ValueError) as e:
        raise ReportError(f"{path}: cannot read the run table: {e}") from None
    missing = [c for c in CSV_COLUMNS if c not in df.columns]
    if missing:
        raise ReportError(f"{path}: not a run table of `seeker report --csv` (missing columns: {', '.join(missing)})")
    return normalise(df)
