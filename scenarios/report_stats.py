"""Statistics of a run table (``scenarios.report_data``; a folder's or a CSV's, the same numbers):
means per model with percentile-bootstrap 95 % intervals, paired differences (same scenario and
seed), and a verdict per claim of the paper read from the paired intervals.

Every interval is drawn from one ``numpy.random.Generator`` seeded by the caller, consumed in the
sorted order of the groups, so a table recomputes exactly from the same rows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats

from scenarios.report_data import HORIZONS_S, NO_ABLATION, cum_col, max_col, read_csv
from scenarios.summary import DONE_STATUSES

CONFIDENCE = 0.95
N_RESAMPLES = 10_000
REFERENCE_MODEL = "fg"
REFERENCE_PLANNER = "hierarchical"  # the paper's planner, against the baselines of the acceptance sweep
TIME_COL = "time_to_source_budget_s"  # time to source, a run that never reached counted as its budget
REACHED_COL = "reached_fraction"
# metric column -> label: the run's final values, the paper's read-outs at each horizon (NaN past a
# run's budget), time to source and reach.
METRICS = {
    "max_snr_db": "max SNR at the end [dB]",
    "cumulative_snr": "cumulative SNR at the end [dB]",
    **{max_col(t): f"max SNR until {t:g} s [dB]" for t in HORIZONS_S},
    **{cum_col(t): f"cumulative SNR until {t:g} s [dB]" for t in HORIZONS_S},
    TIME_COL: "time to source [s] (unreached = budget)",
    REACHED_COL: "fraction reached",
}
EFFECT_METRICS = {k: METRICS[k] for k in ("max_snr_db", "cumulative_snr", TIME_COL)}
# The model comparisons of the paper: the factor graph against each GP baseline.
COMPARISONS = (("fg", "gp"), ("fg", "gp_limited"))
EQUIVALENCE_MARGIN_DB = 2.0  # claim 3: "barely changes" = the paired max-SNR difference within +-2 dB
HOLDS, FAILS, INCONCLUSIVE = "holds", "does not hold", "inconclusive"
_GROUP = ["scenario", "planner", "base", "ablation_value"]


def bootstrap_ci(values: Sequence[float], rng: np.random.Generator, confidence: float = CONFIDENCE,
                 n_resamples: int = N_RESAMPLES) -> tuple[float, float, float, int]:
    """(mean, low, high, n) of the finite ``values``: percentile-bootstrap interval of the mean
    (scipy.stats.bootstrap). The interval is NaN for fewer than two values."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return (math.nan, math.nan, math.nan, 0)
    if x.size < 2:
        return (float(x[0]), math.nan, math.nan, 1)
    if np.ptp(x) == 0:
        return (float(x[0]), float(x[0]), float(x[0]), int(x.size))  # no spread: every resample agrees
    res = stats.bootstrap((x,), np.mean, confidence_level=confidence, n_resamples=n_resamples, method="percentile", rng=rng)
    return (float(x.mean()), float(res.confidence_interval.low), float(res.confidence_interval.high), int(x.size))


def with_derived(runs: pd.DataFrame) -> pd.DataFrame:
    """The finished runs (``scenarios.summary.DONE_STATUSES``: not "error" or "interrupted")
    with ``TIME_COL`` and ``REACHED_COL`` added."""
    df = runs[runs["status"].isin(DONE_STATUSES)].copy()
    df[TIME_COL] = df["time_to_source_s"].where(df["time_to_source_s"].notna(), df["time_budget_s"])
    df[REACHED_COL] = df["reached"].astype(float)
    return df


def model_table(runs: pd.DataFrame, seed: int = 0, confidence: float = CONFIDENCE) -> pd.DataFrame:
    """Long table, one row per (scenario, planner, base, ablation value, model, metric of ``METRICS``):
    n_runs (finished runs in the group), n (runs with a value), mean, ci_low, ci_high."""
    rng = np.random.default_rng(seed)
    df = with_derived(runs)
    rows = []
    for key, g in df.groupby([*_GROUP, "model"], sort=True):
        for metric in METRICS:
            mean, lo, hi, n = bootstrap_ci(g[metric].tolist(), rng, confidence)
            rows.append({**dict(zip([*_GROUP, "model"], key, strict=True)), "metric": metric, "n_runs": len(g), "n": n,
                         "mean": mean, "ci_low": lo, "ci_high": hi})
    return pd.DataFrame(rows, columns=[*_GROUP, "model", "metric", "n_runs", "n", "mean", "ci_low", "ci_high"])


def _pairs(df: pd.DataFrame, axis: str, a: str, b: str, metric: str, keys: list[str]) -> pd.DataFrame:
    """Rows paired on ``keys`` + seed: columns ``a`` and ``b`` hold the metric of either level."""
    idx = [*keys, "seed"]
    wide = df[df[axis].isin([a, b])].pivot_table(index=idx, columns=axis, values=metric, aggfunc="first", dropna=False)
    if a not in wide.columns or b not in wide.columns:
        return pd.DataFrame(columns=[*idx, a, b])
    return wide[[a, b]].dropna().reset_index()


def paired_differences(runs: pd.DataFrame, axis: str, comparisons: Sequence[tuple[str, str]], metrics: Sequence[str],
                       seed: int = 0, confidence: float = CONFIDENCE) -> pd.DataFrame:
    """Mean paired difference ``a - b`` along ``axis`` ("model", "planner" or "ablation_value") for
    each (a, b) of ``comparisons``, runs paired on every other factor and the seed; per scenario and
    pooled over scenarios ("all"). Columns: the factors, comparison, metric, n_pairs, mean, ci_low, ci_high."""
    rng = np.random.default_rng(seed)
    df = with_derived(runs)
    keys = [k for k in ["scenario", "model", "planner", "base", "ablation_value"] if k != axis]
    rows = []
    for a, b in comparisons:
        for metric in metrics:
            pairs = _pairs(df, axis, a, b, metric, keys)
            if pairs.empty:
                continue
            pooled = pairs.assign(scenario="all").groupby(keys, sort=True) if pairs["scenario"].nunique() > 1 else []
            for key, g in [*pairs.groupby(keys, sort=True), *pooled]:
                mean, lo, hi, n = bootstrap_ci((g[a] - g[b]).tolist(), rng, confidence)
                rows.append({**dict(zip(keys, key, strict=True)), "axis": axis, "comparison": f"{a} - {b}", "metric": metric,
                             "n_pairs": n, "mean": mean, "ci_low": lo, "ci_high": hi})
    return pd.DataFrame(rows, columns=[*keys, "axis", "comparison", "metric", "n_pairs", "mean", "ci_low", "ci_high"])


def verdict(ci_low: float, ci_high: float, claim: str, margin: float = 0.0) -> str:
    """A claim's verdict from the interval of a difference: ``claim`` "greater" (difference > 0),
    "less" (< 0) or "equivalent" (within +-``margin``). Holds when the whole interval says so, does
    not hold when the whole interval says the opposite, else inconclusive (also for a NaN interval)."""
    if not (math.isfinite(ci_low) and math.isfinite(ci_high)):
        return INCONCLUSIVE
    if claim == "greater":
        return HOLDS if ci_low > 0 else FAILS if ci_high < 0 else INCONCLUSIVE
    if claim == "less":
        return HOLDS if ci_high < 0 else FAILS if ci_low > 0 else INCONCLUSIVE
    if claim == "equivalent":
        if not margin > 0:
            raise ValueError(f"an equivalence claim needs a positive margin, got {margin!r}")
        return HOLDS if -margin < ci_low and ci_high < margin else FAILS if ci_low >= margin or ci_high <= -margin else INCONCLUSIVE
    raise ValueError(f"claim must be 'greater', 'less' or 'equivalent', got {claim!r}")


def _spread_difference(df: pd.DataFrame, rng: np.random.Generator, confidence: float) -> tuple[float, float, float, int]:
    """std(gp-like) - std(fg) of paired runs: a positive value = the factor graph is more consistent."""
    x, y = df.iloc[:, 0].to_numpy(float), df.iloc[:, 1].to_numpy(float)
    n = len(x)
    point = float(np.std(y, ddof=1) - np.std(x, ddof=1)) if n >= 2 else math.nan
    if n < 3:
        return (point, math.nan, math.nan, n)
    res = stats.bootstrap((x, y), lambda a, b, axis: np.std(b, ddof=1, axis=axis) - np.std(a, ddof=1, axis=axis), paired=True,
                          confidence_level=confidence, n_resamples=N_RESAMPLES, method="percentile", rng=rng)
    return (point, float(res.confidence_interval.low), float(res.confidence_interval.high), n)


def claims(runs: pd.DataFrame, seed: int = 0, confidence: float = CONFIDENCE) -> pd.DataFrame:
    """The paper's claims, per scenario and pooled ("all"), each with its paired interval and verdict:
    (1) fg finds a higher max SNR, and is more consistent (smaller spread over seeds); (2) fg has a
    higher cumulative SNR; (3) gp_limited's max SNR is within +-``EQUIVALENCE_MARGIN_DB`` of gp's;
    (4) the planning time per replan grows faster with the number of measurements for gp than for fg
    (slopes per run from the mission telemetry). Columns: claim, scenario, comparison, metric, n, estimate, ci_low, ci_high, verdict."""
    rng = np.random.default_rng(seed)
    df = with_derived(runs)
    rows = []

    def add(claim_id, text, scope, comp, metric, est, kind, margin=0.0):
        mean, lo, hi, n = est
        if n == 0:  # the sweep has no runs for this comparison
            return
        rows.append({"claim": claim_id, "statement": text, "scenario": scope, "comparison": comp, "metric": metric, "n": n,
                     "estimate": mean, "ci_low": lo, "ci_high": hi, "verdict": verdict(lo, hi, kind, margin)})

    keys = ["scenario", "planner", "base", "ablation_value"]
    scopes = [(sc, df[df["scenario"] == sc]) for sc in sorted(df["scenario"].unique())]
    if len(scopes) > 1:
        scopes.append(("all", df))
    for scope, sub in scopes:
        for a, b in COMPARISONS:
            p = _pairs(sub, "model", a, b, "max_snr_db", keys)
            add("1", "the factor graph finds a higher max SNR", scope, f"{a} - {b}", "max_snr_db",
                bootstrap_ci((p[a] - p[b]).tolist(), rng, confidence), "greater")
            add("1", "the factor graph is more consistent (smaller spread of max SNR over seeds)", scope, f"std({b}) - std({a})",
                "max_snr_db", _spread_difference(p[[a, b]], rng, confidence) if len(p) else (math.nan, math.nan, math.nan, 0), "greater")
            p = _pairs(sub, "model", a, b, "cumulative_snr", keys)
            add("2", "the factor graph has a higher cumulative SNR", scope, f"{a} - {b}", "cumulative_snr",
                bootstrap_ci((p[a] - p[b]).tolist(), rng, confidence), "greater")
        p = _pairs(sub, "model", "gp_limited", "gp", "max_snr_db", keys)
        add("3", f"limiting the GP to k_g measurements barely changes its max SNR (within +-{EQUIVALENCE_MARGIN_DB:g} dB)", scope,
            "gp_limited - gp", "max_snr_db", bootstrap_ci((p["gp_limited"] - p["gp"]).tolist(), rng, confidence), "equivalent",
            EQUIVALENCE_MARGIN_DB)
        p = _pairs(sub, "model", "gp", "fg", "plan_ms_per_1k_measurements", keys)
        add("4", "GP planning time grows faster with the number of measurements than the factor graph's", scope, "gp - fg",
            "plan_ms_per_1k_measurements", bootstrap_ci((p["gp"] - p["fg"]).tolist(), rng, confidence), "greater")
    return pd.DataFrame(rows, columns=["claim", "statement", "scenario", "comparison", "metric", "n", "estimate", "ci_low", "ci_high", "verdict"])


def statistics(runs: pd.DataFrame, seed: int = 0) -> dict[str, pd.DataFrame]:
    """Every table of the report from a run table: ``models`` (``model_table``), ``model_differences``
    (fg against each other model, ``METRICS``), ``claims``, with several planners
    ``planner_differences`` (hierarchical against each other, ``EFFECT_METRICS``), and for an ablation sweep (an
    ``ablation_reference`` value) ``ablation_effects`` (each other value minus the reference, ``EFFECT_METRICS``)."""
    models = sorted(runs["model"].unique())
    comps = [(REFERENCE_MODEL, m) for m in models if m != REFERENCE_MODEL] if REFERENCE_MODEL in models else []
    out = {"models": model_table(runs, seed), "model_differences": paired_differences(runs, "model", comps, list(METRICS), seed),
           "claims": claims(runs, seed)}
    planners = sorted(runs["planner"].unique())
    if REFERENCE_PLANNER in planners and len(planners) > 1:
        out["planner_differences"] = paired_differences(runs, "planner", [(REFERENCE_PLANNER, p) for p in planners if p != REFERENCE_PLANNER],
                                                        list(EFFECT_METRICS), seed)
    refs = sorted(set(runs["ablation_reference"]) - {NO_ABLATION})
    if refs:  # one sweep folder, one reference
        reference = refs[0]
        levels = sorted(v for v in runs["ablation_value"].unique() if v != reference)
        out["ablation_effects"] = paired_differences(runs, "ablation_value", [(v, reference) for v in levels], list(EFFECT_METRICS), seed)
    return out


def statistics_from_csv(path, seed: int = 0) -> dict[str, pd.DataFrame]:
    """``statistics`` of a CSV written by ``seeker report --csv`` (the same tables as from the folder)."""
    return statistics(read_csv(path), seed)
