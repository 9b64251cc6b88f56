"""The ``seeker`` command line: run scenarios, sweeps and benchmarks, make reports and maps.

User mistakes (unknown scenario, bad override, foreign sweep folder, an --out that is not a run
folder or is being written, unreachable cluster or transmitter) print one line to stderr and exit
with status 2; a failed run, a full disk or an unwritable output path exits 1 with one line naming
the path; Ctrl-C, SIGTERM and SIGHUP exit 130 after writing the run folder marked "interrupted".
"""

from __future__ import annotations

import errno
import functools
import json
import math
import os
import sys
import time
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Active radio source seeking in a simulated parking garage: scenarios, sweeps, reports, benchmarks.",
)
out_console = Console()
err_console = Console(stderr=True)

EXIT_RUN_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
# Output failures the user fixes outside the program (free space, permissions): one line, exit 1.
OUTPUT_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EEXIST, errno.EISDIR)


class Model(StrEnum):
    fg = "fg"
    gp = "gp"
    gp_limited = "gp_limited"


class Base(StrEnum):
    legged = "legged"
    planar = "planar"


class Executor(StrEnum):
    local = "local"
    ray = "ray"


class BenchKind(StrEnum):
    sim = "sim"
    radio = "radio"
    inference = "inference"
    mission = "mission"


def _user_errors() -> tuple[type[BaseException], ...]:
    from scenarios.check import UnreachableError
    from scenarios.loader import ScenarioError
    from scenarios.report import ReportError
    from scenarios.run_folder import RunFolderError
    from scenarios.sweep import SweepError
    from sim.layout import LayoutError

    errs: list[type[BaseException]] = [ScenarioError, SweepError, ReportError, LayoutError, RunFolderError,
                                       UnreachableError, FileNotFoundError]
    try:
        from sim.garage import StartPoseError

        errs.append(StartPoseError)
    except ImportError:  # pragma: no cover
        pass
    try:
        from sim.render import RenderUnavailable

        errs.append(RenderUnavailable)
    except ImportError:  # pragma: no cover
        pass
    return tuple(errs)


def _guarded(fn):
    """Turn user mistakes into a one-line message and exit status 2 (no traceback)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except KeyboardInterrupt:
            err_console.print("interrupted", style="yellow")
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except _user_errors() as e:
            msg = str(e).strip() or type(e).__name__
            lines = msg.splitlines()
            err_console.print(f"error: {lines[0]}", style="red", highlight=False, soft_wrap=True)
            for extra in lines[1:]:
                err_console.print(f"       {extra}", style="red", highlight=False, soft_wrap=True)
            raise typer.Exit(EXIT_USAGE) from None
        except OSError as e:
            if e.errno not in OUTPUT_ERRNOS:
                raise
            err_console.print(f"error: cannot write {e.filename or 'the output'}: {e.strerror}", style="red",
                              highlight=False, soft_wrap=True)
            raise typer.Exit(EXIT_RUN_FAILED) from None

    return wrapper


def _quiet_libraries() -> None:
    # Worker processes (spawned pool, Ray) import mujoco while unpickling their task, before any
    # code of ours runs there: the environment variable reaches them, a filter set here would not.
    if "PYTHONWARNINGS" not in os.environ:
        os.environ["PYTHONWARNINGS"] = "ignore::Warning:glfw"
    from scenarios._quiet import quiet_libraries

    quiet_libraries()


def _fmt(v) -> str:
    """A table cell: floats to 4 significant digits, text escaped (a "[s]" in it is not rich markup)."""
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4g}"
    return "n/a" if v is None else escape(str(v))


# ---- run -------------------------------------------------------------------------------------


@app.command()
@_guarded
def run(
    scenario: Annotated[str, typer.Argument(help="scenario name (see `seeker scenarios`) or YAML path")],
    model: Annotated[Model | None, typer.Option(help="belief model (default: the scenario's)")] = None,
    planner: Annotated[str | None, typer.Option(help="planner name: hierarchical, greedy, frontier, lawnmower")] = None,
    seed: Annotated[int | None, typer.Option(help="run seed (default: the scenario's)")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="dotted override KEY=VALUE, repeatable (e.g. radio.shadowing.sigma_db=6)")] = None,
    base: Annotated[Base | None, typer.Option(help="robot base (default: the scenario's)")] = None,
    out: Annotated[Path | None, typer.Option(help="run folder (default: runs/<scenario>-<model>-s<seed>-<time>)")] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="replace an earlier run folder at --out")] = False,
    video: Annotated[bool, typer.Option("--video", help="write video.mp4 (offscreen GL)")] = False,
    rerun: Annotated[bool, typer.Option("--rerun", help="write recording.rrd (Rerun)")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress bar or table")] = False,
) -> None:
    """Run one scenario and write its run folder (config, metrics, summary, optional video/recording)."""
    from scenarios.check import check_scenario
    from scenarios.loader import load_scenario
    from scenarios.runner import DONE_STATUSES, run_scenario
    from scenarios.sweep import run_overrides

    overrides = run_overrides(model=model.value if model else None, planner=planner, seed=seed, base=base.value if base else None)
    sc = load_scenario(scenario, overrides + list(set_ or []))
    check_scenario(sc)
    if video:
        from sim.render import select_gl_backend

        backend = select_gl_backend()
        if not quiet:
            err_console.print(f"GL backend: {backend}")
    if out is None:
        out = Path("runs") / f"{sc.name}-{sc.seeker.model}-s{sc.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    summary = _run_with_progress(sc, out, video, rerun, quiet, functools.partial(run_scenario, overwrite=overwrite))
    if not quiet:
        _print_summary(summary, out)
    else:
        out_console.print(str(out))
    if summary.get("status") not in DONE_STATUSES or summary.get("status") in ("fallen", "physics_error"):
        raise typer.Exit(EXIT_RUN_FAILED)


def _run_with_progress(sc, out: Path, video: bool, rerun: bool, quiet: bool, run_scenario) -> dict:
    if quiet:
        return run_scenario(sc, out, video=video, rerun=rerun, quiet=True)
    from rich.progress import (
        BarColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f} s sim"),
        TimeElapsedColumn(), TimeRemainingColumn(), console=err_console, transient=True,
    ) as bar:
        task = bar.add_task(f"{sc.name} ({sc.seeker.model}, {sc.robot.base})", total=sc.mission.time_budget_s)
        last = [0.0]

        def progress(t: float, budget: float) -> None:
            if t - last[0] >= 0.5 or t >= budget:
                last[0] = t
                bar.update(task, completed=min(t, budget))

        return run_scenario(sc, out, video=video, rerun=rerun, quiet=False, progress=progress)


def _print_summary(summary: dict, out: Path) -> None:
    table = Table(title=f"run {out}", show_header=False)
    for k in ("status", "end_reason", "scenario", "model", "planner", "base", "seed", "sim_time_s", "wall_time_s",
              "real_time_factor", "n_measurements", "max_snr_db", "cumulative_snr", "min_distance_m",
              "time_to_source_s", "collisions", "error"):
        if k in summary:
            table.add_row(k, _fmt(summary[k]))
    out_console.print(table)


# ---- sweep -----------------------------------------------------------------------------------


@app.command()
@_guarded
def sweep(
    sweep_file: Annotated[str, typer.Argument(help="sweep YAML (path, or a name under scenarios/sweeps)")],
    executor: Annotated[Executor | None, typer.Option(help="local process pool or Ray tasks (default: the sweep's, else local)")] = None,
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
    if quiet:
        res = run_sweep(sweep_file, out, executor.value if executor else None, workers, address, resume)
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
                colour = "red" if result["status"] == "error" else "green"
                bar.update(task, completed=done, total=total, description=f"[{colour}]{result['run_id']}: {result['status']}")

            res = run_sweep(sweep_file, out, executor.value if executor else None, workers, address, resume, progress=progress)
    return res


def _print_sweep(res: dict, quiet: bool) -> None:
    if not quiet:
        out_console.print(f"sweep folder {res['out_dir']}: {res['n_runs']} runs, {res['skipped']} skipped (done before), "
                          f"{res['n_done']} finished, {res['n_error']} failed")
        for r in res["results"]:
            if r["status"] == "error":
                out_console.print(f"  [red]{r['run_id']}[/red]: {r.get('error', '')}", highlight=False)
    else:
        out_console.print(res["out_dir"])
    if res["n_error"]:
        raise typer.Exit(EXIT_RUN_FAILED)


# ---- report ----------------------------------------------------------------------------------


@app.command()
@_guarded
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


# ---- map -------------------------------------------------------------------------------------


@app.command("map")
@_guarded
def map_(
    scenario: Annotated[str, typer.Argument(help="scenario name or YAML path")],
    out: Annotated[Path | None, typer.Option(help="PNG path (default: <scenario>_snr_map.png)")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="dotted override KEY=VALUE, repeatable")] = None,
) -> None:
    """Compute (or read from the cache) a scenario's ground-truth SNR map and draw it."""
    from scenarios.check import check_scenario
    from scenarios.loader import load_scenario
    from scenarios.runner import write_snr_map_png

    sc = load_scenario(scenario, list(set_ or []))
    check_scenario(sc)
    path = out or Path(f"{sc.name}_snr_map.png")
    t0 = time.perf_counter()
    write_snr_map_png(sc, path)
    out_console.print(f"{path} ({time.perf_counter() - t0:.1f} s)")


# ---- check -------------------------------------------------------------------------------------


@app.command()
@_guarded
def check(
    scenario: Annotated[str, typer.Argument(help="scenario name or YAML path")],
    set_: Annotated[list[str] | None, typer.Option("--set", help="dotted override KEY=VALUE, repeatable")] = None,
) -> None:
    """Validate a scenario without running it: schema, geometry, start pose, transmitter, reachability."""
    from scenarios.check import check_scenario
    from scenarios.loader import load_scenario

    sc = load_scenario(scenario, list(set_ or []))
    res = check_scenario(sc)
    x, y = res.start_m
    length = "a path shorter than the search grid resolves" if math.isnan(res.path_length_m) else f"a {res.path_length_m:.1f} m path"
    for line in (
        f"{sc.name}: ok",
        f"  schema and geometry: {res.n_solids} solids inside the footprint, none overlapping",
        f"  start: ({x:g}, {y:g}) m, free",
        f"  transmitter: {tuple(round(v, 2) for v in res.transmitter_m)} m, between floor and ceiling, outside every solid",
        f"  reachable: {length} to within {sc.mission.goal_radius_m:g} m of the transmitter "
        f"(robot radius {res.robot_radius_m:g} m)",
    ):
        out_console.print(line, highlight=False, soft_wrap=True)


# ---- bench -----------------------------------------------------------------------------------


def _call_bench(kind: str, quick: bool, png: Path | None = None) -> dict:
    import importlib
    import inspect

    module, name = {"sim": ("sim.bench", "run_sim_bench"), "radio": ("sim.radio.bench", "run_radio_bench"),
                    "inference": ("seeker.bench_inference", "run_inference_bench"),
                    "mission": ("scenarios.bench_mission", "run_mission_bench")}[kind]
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as e:
        err_console.print(f"error: the {kind} benchmark is not available ({module}.{name}: {e})", style="red")
        raise typer.Exit(EXIT_RUN_FAILED) from None
    params = inspect.signature(fn).parameters
    kwargs = {}
    if "quick" in params:
        kwargs["quick"] = quick
    elif quick and kind == "radio":
        kwargs = {"size_m": (30.0, 20.0), "resolution_m": 0.5}
    if png is not None:
        if "out_png" not in params:
            err_console.print(f"error: --png is not supported by the {kind} benchmark", style="red")
            raise typer.Exit(EXIT_USAGE)
        png.parent.mkdir(parents=True, exist_ok=True)
        kwargs["out_png"] = str(png)
    return fn(**kwargs)


def _compare_radio(kind: str, reference: str, quick: bool, png: Path | None) -> dict:
    """``sim.radio.bench.compare_with_sionna`` on garage_a and garage_b (``--quick``: 1e6 Sionna rays)."""
    from scenarios.loader import load_scenario
    from sim.radio.bench import compare_with_sionna
    from sim.radio.sionna_rt import sionna_available

    if kind != "radio" or reference != "sionna":
        err_console.print(f"error: --compare {reference!r} with bench {kind}: only 'seeker bench radio --compare sionna' exists", style="red")
        raise typer.Exit(EXIT_USAGE)
    if not sionna_available():
        err_console.print("error: --compare sionna needs the [sionna] extra: pip install -e '.[sionna]'", style="red")
        raise typer.Exit(EXIT_USAGE)
    overrides = ["radio.sionna.samples_per_tx=1000000"] if quick else []
    cases = {n: (sc.resolved_layout(), sc.radio) for n in ("garage_a", "garage_b") for sc in [load_scenario(n, overrides)]}
    if png is not None:
        png.parent.mkdir(parents=True, exist_ok=True)
    return compare_with_sionna(cases, None if png is None else str(png))


@app.command()
@_guarded
def bench(
    kind: Annotated[BenchKind, typer.Argument(help="sim (physics + gait), radio (ray tracing), inference (belief models), mission (the whole closed loop)")],
    json_file: Annotated[Path | None, typer.Option("--json", help="write the result as JSON here")] = None,
    quick: Annotated[bool, typer.Option("--quick", help="a short version (smaller sizes, fewer repeats)")] = False,
    png: Annotated[Path | None, typer.Option("--png", help="inference: write the paper's scaling figure here; radio --compare: the maps side by side")] = None,
    compare: Annotated[str | None, typer.Option("--compare", help="radio: also compare the garage_a and garage_b maps with this reference tracer ('sionna', needs the [sionna] extra)")] = None,
) -> None:
    """Run a benchmark and print its figures (JSON with --json)."""
    t0 = time.perf_counter()
    if compare is not None:
        res = _call_bench(kind.value, quick) | _compare_radio(kind.value, compare, quick, png)
    else:
        res = _call_bench(kind.value, quick, png)
    res = {"bench": kind.value, "quick": quick, "bench_wall_s": time.perf_counter() - t0, **res}
    table = Table(title=f"bench {kind.value}{' (quick)' if quick else ''}", show_header=False)
    for k, v in _flatten({k: v for k, v in res.items() if not _is_records(v)}).items():
        table.add_row(k, _fmt(v))
    out_console.print(table)
    for k, v in res.items():
        if _is_records(v):  # e.g. one row per model and size
            cols = list(dict.fromkeys(c for row in v for c in row if not isinstance(row[c], dict | list)))
            sub = Table(title=k)
            for c in cols:
                sub.add_column(c)
            for row in v:
                sub.add_row(*(_fmt(row.get(c)) for c in cols))
            out_console.print(sub)
    if json_file is not None:
        json_file.parent.mkdir(parents=True, exist_ok=True)
        json_file.write_text(json.dumps(res, indent=2, default=_json_default))
        out_console.print(f"wrote {json_file}")


def _is_records(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(r, dict) for r in v)


def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    return repr(o)


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        elif isinstance(v, list) and len(v) > 8:
            out[key] = f"[{len(v)} values]"
        else:
            out[key] = v
    return out


# ---- view ------------------------------------------------------------------------------------


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in ("darwin", "win32")


@app.command()
@_guarded
def view(
    run_dir: Annotated[Path, typer.Argument(help="a run folder (with recording.rrd) or a scenario name")],
) -> None:
    """Open a run's recording.rrd in the Rerun viewer, or a scenario in MuJoCo's viewer (needs a display)."""
    import shutil
    import subprocess

    rrd = run_dir / "recording.rrd" if run_dir.is_dir() else run_dir
    if not _has_display():
        where = f"{rrd}" if rrd.is_file() else f"{run_dir}"
        err_console.print(
            f"no display (DISPLAY/WAYLAND_DISPLAY unset): copy {where} to a machine with one and run "
            f"`rerun {rrd.name if rrd.is_file() else 'recording.rrd'}` there, or use `seeker run ... --video` for an mp4",
            highlight=False, soft_wrap=True,
        )
        raise typer.Exit(EXIT_RUN_FAILED)
    if rrd.is_file() and rrd.suffix == ".rrd":
        exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
        raise typer.Exit(subprocess.call([exe, str(rrd)]))
    if run_dir.is_dir() and (run_dir / "config.yaml").is_file():
        target = str(run_dir / "config.yaml")
    elif run_dir.is_dir():
        err_console.print(f"error: {run_dir} has neither recording.rrd nor config.yaml", style="red")
        raise typer.Exit(EXIT_USAGE)
    else:
        target = str(run_dir)
    from scenarios.loader import load_scenario
    from scenarios.runner import build

    sc = load_scenario(target)
    env, _agent, _layout, _tx = build(sc)
    env.reset()
    import mujoco.viewer

    mujoco.viewer.launch(env.physics.model.ptr, env.physics.data.ptr)


# ---- scenarios -------------------------------------------------------------------------------


@app.command("scenarios")
@_guarded
def scenarios_() -> None:
    """List the packaged scenarios."""
    from scenarios.loader import list_scenarios, load_raw

    table = Table(title="scenarios")
    for col in ("name", "base", "model", "budget [s]", "description"):
        table.add_column(escape(col))
    for name in list_scenarios():
        raw, _ = load_raw(name)
        table.add_row(name, str(raw.get("robot", {}).get("base", "legged")), str(raw.get("seeker", {}).get("model", "fg")),
                      _fmt(raw.get("mission", {}).get("time_budget_s")), _fmt(raw.get("description", "")))
    out_console.print(table)


def main() -> None:
    """Console-script entry point (``seeker``)."""
    # The models factor small matrices (a 30 x 30 local grid, GP Choleskys): a multithreaded BLAS
    # only adds synchronisation there (measured ~40x slower on 2 cores), and sweep workers run in
    # parallel anyway. Set before numpy is imported; spawned workers inherit it. A user's own
    # setting wins.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    _quiet_libraries()
    app()


if __name__ == "__main__":
    main()
