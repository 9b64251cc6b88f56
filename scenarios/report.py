"""``seeker report DIR``: for a sweep folder (or any folder of run folders), the per-run CSV, the
statistics (``scenarios.report_stats``), the figures (``scenarios.report_figures``) and
``report.md`` tying them together.

A run whose summary.json or metrics.parquet cannot be read is skipped and named in the report
and the returned ``skipped``; folders left half-written (``.tmp``, ``.old``, ``.part``) are never counted.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from scenarios.report_data import NO_ABLATION, ReportError, collect_runs, write_csv
from scenarios.report_stats import EFFECT_METRICS, METRICS, REACHED_COL, TIME_COL, statistics
from scenarios.summary import DONE_STATUSES, RunStatus

__all__ = ["ReportError", "make_report", "summary_rows"]

# The metrics shown in the console table and the report's headline table (final horizon).
_HEADLINE = ("max_snr_db", "cumulative_snr", TIME_COL, REACHED_COL)
_KEYS = ["scenario", "model", "planner", "base", "ablation_value"]


def fmt_ci(mean: float, lo: float, hi: float, digits: int = 1) -> str:
    """``mean [lo, hi]``; "n/a" without a value, the bare mean without an interval."""
    if mean is None or not math.isfinite(mean):
        return "n/a"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _digits(metric: str) -> int:
    return 2 if metric == REACHED_COL else 0 if metric.startswith("cumulative") or metric == TIME_COL else 1


def _group_cells(r) -> list[str]:
    """scenario, model, planner, base and the ablation value (or "-") of a table row."""
    return [r.scenario, r.model, r.planner, r.base, r.ablation_value if r.ablation_value != NO_ABLATION else "-"]


def _model_rows(models: pd.DataFrame, metrics) -> list[list[str]]:
    rows = []
    for _, g in models.groupby(_KEYS, sort=True):
        by = {r.metric: r for r in g.itertuples()}
        first = next(iter(by.values()))
        rows.append([*_group_cells(first), str(first.n_runs), *(fmt_ci(by[m].mean, by[m].ci_low, by[m].ci_high, _digits(m)) for m in metrics)])
    return rows


_GROUP_HEADER = ["scenario", "model", "planner", "base", "ablation value", "runs"]


def _models_markdown(models: pd.DataFrame, metrics) -> str:
    head = "| " + " | ".join([*_GROUP_HEADER, *(METRICS[m] for m in metrics)]) + " |\n"
    head += "|" + "---|" * (len(_GROUP_HEADER) + len(metrics)) + "\n"
    return head + "".join("| " + " | ".join(row) + " |\n" for row in _model_rows(models, metrics))


def _differences_markdown(diffs: pd.DataFrame, metric_labels: dict[str, str]) -> str:
    if diffs.empty:
        return "(no paired runs)\n"
    head = "| comparison | scenario | model or ablation value | metric | pairs | mean [95 % CI] |\n|---|---|---|---|---|---|\n"
    level_col = "model" if "model" in diffs.columns else "ablation_value"
    body = "".join(
        f"| {r.comparison} | {r.scenario} | {level} | {metric_labels[r.metric]} | {r.n_pairs} "
        f"| {fmt_ci(r.mean, r.ci_low, r.ci_high, _digits(r.metric))} |\n"
        for r, level in zip(diffs.itertuples(), diffs[level_col], strict=True)
    )
    return head + body


def _claims_markdown(claims: pd.DataFrame) -> str:
    head = "| claim | statement | scenario | comparison | n | estimate [95 % CI] | verdict |\n|---|---|---|---|---|---|---|\n"
    return head + "".join(
        f"| {r.claim} | {r.statement} | {r.scenario} | {r.comparison} | {r.n} | {fmt_ci(r.estimate, r.ci_low, r.ci_high, 2)} "
        f"| **{r.verdict}** |\n"
        for r in claims.itertuples()
    )


def summary_rows(models: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the console table: per group n and the headline metrics, mean [95 % CI]."""
    return [*_GROUP_HEADER, *(METRICS[m] for m in _HEADLINE)], _model_rows(models, _HEADLINE)


def _figures(runs: pd.DataFrame, tables: dict, out: Path, maps: bool, seed: int) -> tuple[dict[str, Path], dict[str, str]]:
    from scenarios import report_figures as F

    figs = {"sim_results": F.plot_sim_results(runs, out / "sim_results.png", seed),
            "time_to_source": F.plot_time_to_source(runs, out / "time_to_source.png"),
            "inference_scaling": F.plot_inference_scaling(runs, out / "inference_scaling.png")}
    effects = tables.get("ablation_effects")
    if effects is not None and not effects.empty:
        figs["ablation_effects"] = F.plot_forest(effects, out / "ablation_effects.png", runs["ablation_parameter"].iloc[0])
    errors: dict[str, str] = {}
    if not maps:
        return figs, errors
    from scenarios.loader import load_scenario
    from scenarios.maps import write_snr_map_png

    finished = runs[runs["status"].isin(DONE_STATUSES)]
    for sc, g in finished.groupby("scenario"):
        try:  # a run folder without a loadable config.yaml costs its map, not the report
            scenario = load_scenario(Path(g.iloc[0]["run_dir"]) / "config.yaml")
        except (ValueError, FileNotFoundError) as e:
            errors[sc] = f"{type(e).__name__}: {e}"
            continue
        figs[f"snr_map_{sc}"] = write_snr_map_png(scenario, out / f"snr_map_{sc}.png")
    for _, r in finished[finished["status"] != RunStatus.reached].iterrows():
        if r["scenario"] in errors:
            continue
        figs[f"unreached_{r['run_id']}"] = F.plot_run_on_map(r, out / f"unreached_{r['run_id']}.png")
    return figs, errors


def make_report(root: str | Path, out_dir: str | Path | None = None, csv: str | Path | None = None, maps: bool = True,
                seed: int = 0) -> dict:
    """Write the report of the runs below ``root`` into ``out_dir`` (default ``<root>/report``):
    ``runs.csv`` (and a copy at ``csv``), the figures and ``report.md``. ``seed`` seeds every
    bootstrap. Returns {"out_dir", "report", "csv", "figures", "tables", "skipped", "map_errors"}.
    Raises ``ReportError`` when no run is readable, ``OSError`` when a file cannot be written."""
    root = Path(root)
    runs, skipped = collect_runs(root)
    out = Path(out_dir) if out_dir is not None else root / "report"
    out.mkdir(parents=True, exist_ok=True)
    csv_paths = [write_csv(runs, out / "runs.csv")] + ([write_csv(runs, csv)] if csv is not None else [])
    tables = statistics(runs, seed)
    for name, table in tables.items():
        table.to_csv(out / f"{name}.csv", index=False)
    figs, map_errors = _figures(runs, tables, out, maps, seed)
    n_err = int((~runs["status"].isin(DONE_STATUSES)).sum())
    md = [
        f"# Report: {root}\n",
        f"{len(runs)} runs ({n_err} failed or interrupted, {len(skipped)} unreadable and skipped) in {runs['scenario'].nunique()} scenarios; "
        f"models: {', '.join(sorted(runs['model'].unique()))}. One row per run: `{csv_paths[0].name}`. "
        f"Wall time of the runs: {runs['wall_time_s'].sum() / 3600:.2f} h summed over runs.\n",
        "Intervals are 95 % percentile-bootstrap intervals of the mean (seeded); differences are paired "
        "on scenario, planner, base, ablation value and seed. Time to source counts a run that never reached it as its budget.\n",
        "## Per model\n", _models_markdown(tables["models"], list(METRICS)),
        "\n## The paper's claims\n", _claims_markdown(tables["claims"]),
        "\n## Paired differences between models\n", _differences_markdown(tables["model_differences"], METRICS),
    ]
    if "planner_differences" in tables:
        md += ["\n## Paired differences between planners\n", _differences_markdown(tables["planner_differences"], EFFECT_METRICS)]
    if "ablation_effects" in tables:
        md += [f"\n## Ablation: {runs['ablation_parameter'].iloc[0]} against {runs['ablation_reference'].iloc[0]}\n",
               _differences_markdown(tables["ablation_effects"], EFFECT_METRICS)]
    titles = {"sim_results": "Maximal and cumulative SNR until t", "time_to_source": "Time to source",
              "inference_scaling": "Inference time against the number of measurements", "ablation_effects": "Ablation effects"}
    for key, path in figs.items():
        title = titles.get(key) or (f"{key[8:]}: ground-truth SNR map" if key.startswith("snr_map_") else f"{key[10:]}: did not reach the source")
        md += [f"\n## {title}\n", f"![{key}]({path.name})\n"]
    md += [f"\n(no map for {sc}: {err})\n" for sc, err in map_errors.items()]
    if n_err:
        md.append("\n## Failed and interrupted runs (left out of the statistics)\n")
        md += [f"- `{r.run_id}`: {r.status} {r.error}\n" for r in runs[~runs["status"].isin(DONE_STATUSES)].itertuples()]
    if skipped:
        md.append("\n## Skipped (unreadable) runs\n")
        md += [f"- `{d}`: {why}\n" for d, why in skipped]
    (out / "report.md").write_text("\n".join(md))
    return {"out_dir": str(out), "report": str(out / "report.md"), "csv": [str(p) for p in csv_paths], "figures": {k: str(v) for k, v in figs.items()},
            "tables": tables, "skipped": skipped, "map_errors": map_errors}
