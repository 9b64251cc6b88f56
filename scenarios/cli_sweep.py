"""``seeker sweep`` and ``seeker report``: a grid of runs with its progress, and the report of a
folder of run folders."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from scenarios.cli_common import (
    EXIT_INTERRUPTED,
    EXIT_RUN_FAILED,
    err_console,
    guarded,
    out_console,
)


@guarded
def sweep(
    sweep_file: Annotated[str, typer.Argument(help="sweep YAML (path, or a name under scenarios/sweeps)")],
    executor: Annotated[str | None, typer.Option(help="local (a process pool) or ray (Ray tasks) (default: the sweep's, else local)")] = None,
    address: Annotated[str | None, typer.Option(help="Ray cluster address HOST:PORT (default: a local Ray instance)")] = None,
    workers: Annotated[int | None, typer.Option(min=1, help="parallel runs (default: the sweep's, else the CPU count)")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="finish a sweep folder: skip completed runs")] = False,
    out: Annotated[Path | None, typer.Option(help="sweep folder (default: runs/<sweep name>)")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress bar")] = False,
) -> None:
    """Run a grid of runs (scenario x model x planner x seed x overrides); failed runs are recorded."""
    from scenarios.sweep import SweepInterrupted, run_sweep

    try:
        res = _sweep_with_progress(sweep_file, executor, address, workers, resume, out, quiet, run_sweep)
    except SweepInterrupted as stop:
        res = stop.result
        err_console.print(f"interrupted: {res['n_interrupted']} runs marked interrupted, {len(res['not_started'])} not "
                          f"started; {res['out_dir']}/sweep_result.json; finish with --resume", style="yellow", highlight=False)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    _print_sweep(res, quiet)


def _sweep_with_progress(sweep_file, executor, address, workers, resume, out, quiet, run_sweep) -> dict:
    from scenarios.summary import RunStatus

    if quiet:
        res = run_sweep(sweep_file, out, executor, workers, address, resume)
    else:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        with Progress(TextColumn("[bold]sweep"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
                      TimeElapsedColumn(), console=err_console) as bar:
            task = bar.add_task("starting", total=None)

            def progress(result: dict, done: int, total: int) -> None:
                colour = "red" if result["status"] == RunStatus.error else "green"
                bar.update(task, completed=done, total=total, description=f"[{colour}]{result['run_id']}: {result['status']}")

            res = run_sweep(sweep_file, out, executor, workers, address, resume, progress=progress)
    return res


def _print_sweep(res: dict, quiet: bool) -> None:
    from scenarios.summary import RunStatus

    if not quiet:
        out_console.print(f"sweep folder {res['out_dir']}: {res['n_runs']} runs, {res['skipped']} skipped (done before), "
                          f"{res['n_done']} finished, {res['n_error']} failed")
        for r in res["results"]:
            if r["status"] == RunStatus.error:
                out_console.print(f"  [red]{r['run_id']}[/red]: {r.get('error', '')}", highlight=False)
    else:
        out_console.print(res["out_dir"])
    if res["n_error"]:
        raise typer.Exit(EXIT_RUN_FAILED)


@guarded
def report(
    directory: Annotated[Path, typer.Argument(help="a sweep folder (or any folder of run folders)")],
    out: Annotated[Path | None, typer.Option(help="report folder (default: DIR/report)")] = None,
    maps: Annotated[bool, typer.Option(help="draw ground-truth SNR maps and the unreached runs' trajectories")] = True,
    csv: Annotated[Path | None, typer.Option(help="also write the per-run table (one row per run) here")] = None,
    seed: Annotated[int, typer.Option(help="seed of the bootstrap intervals")] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """The paper's figures, per-model statistics with 95 % bootstrap intervals, the claims' verdicts,
    a per-run CSV and report.md. Unreadable runs are skipped with a warning; a file that cannot be
    written exits 1 naming it."""
    from scenarios.report import make_report, summary_rows

    try:
        res = make_report(directory, out, csv=csv, maps=maps, seed=seed)
    except OSError as e:  # disk full, permission denied (reading problems are ReportErrors or skipped runs)
        err_console.print(f"error: cannot write the report: {e.filename or out or directory}: {e.strerror or e}",
                          style="red", highlight=False, soft_wrap=True)
        raise typer.Exit(EXIT_RUN_FAILED) from None
    for run_dir, why in res["skipped"]:
        err_console.print(f"warning: skipped {run_dir}: {why}", style="yellow", highlight=False, soft_wrap=True)
    if quiet:
        out_console.print(res["report"])
        return
    header, rows = summary_rows(res["tables"]["models"])
    table = Table(title="per model: mean [95 % bootstrap interval]")
    for col in header:
        table.add_column(escape(col))  # "[dB]" is not markup
    for row in rows:
        table.add_row(*(escape(c) for c in row))
    out_console.print(table)
    for r in res["tables"]["claims"].itertuples():
        out_console.print(escape(f"claim {r.claim} ({r.scenario}, {r.comparison}): {r.verdict}"), highlight=False)
    for k, p in res["figures"].items():
        out_console.print(f"{k}: {p}")
    for sc, e in res["map_errors"].items():
        err_console.print(f"no map for {sc}: {e}", style="yellow")
    out_console.print(f"csv: {', '.join(res['csv'])}")
    out_console.print(f"report: {res['report']}")
