"""The ``seeker`` command line: run scenarios, sweeps and benchmarks, make reports and maps.

User mistakes (unknown scenario, bad override, foreign sweep folder, an --out that is not a run
folder or is being written, unreachable cluster or transmitter) print one line to stderr and exit
with status 2; a failed run, a full disk or an unwritable output path exits 1 with one line naming
the path; Ctrl-C, SIGTERM and SIGHUP exit 130 after writing the run folder marked "interrupted".
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape
from rich.table import Table

from scenarios.cli_bench import bench
from scenarios.cli_common import EXIT_RUN_FAILED, err_console, fail, fmt, guarded, out_console
from scenarios.cli_sweep import report, sweep

if TYPE_CHECKING:
    from scenarios.summary import RunSummary

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Active radio source seeking in a simulated parking garage: scenarios, sweeps, reports, benchmarks.",
)
app.command()(sweep)
app.command()(report)
app.command()(bench)


def _quiet_libraries() -> None:
    # Worker processes (spawned pool, Ray) import mujoco while unpickling their task, before any
    # code of ours runs there: the environment variable reaches them, a filter set here would not.
    if "PYTHONWARNINGS" not in os.environ:
        os.environ["PYTHONWARNINGS"] = "ignore::Warning:glfw"
    from scenarios._quiet import quiet_libraries

    quiet_libraries()


# ---- run -------------------------------------------------------------------------------------


@app.command()
@guarded
def run(
    scenario: Annotated[str, typer.Argument(help="scenario name (see `seeker scenarios`) or YAML path")],
    model: Annotated[str | None, typer.Option(help="belief model, seeker.model (default: the scenario's)")] = None,
    planner: Annotated[str | None, typer.Option(help="planner, seeker.planner (default: the scenario's)")] = None,
    seed: Annotated[int | None, typer.Option(help="run seed (default: the scenario's)")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="dotted override KEY=VALUE, repeatable (e.g. radio.shadowing.sigma_db=6)")] = None,
    base: Annotated[str | None, typer.Option(help="robot base, robot.base: legged or planar (default: the scenario's)")] = None,
    out: Annotated[Path | None, typer.Option(help="run folder (default: runs/<scenario>-<model>-s<seed>-<time>)")] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="replace an earlier run folder at --out")] = False,
    video: Annotated[bool, typer.Option("--video", help="write video.mp4 (offscreen GL)")] = False,
    rerun: Annotated[bool, typer.Option("--rerun", help="write recording.rrd (Rerun)")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress bar or table")] = False,
) -> None:
    """Run one scenario and write its run folder (config, metrics, summary, optional video/recording)."""
    from scenarios.check import check_scenario
    from scenarios.loader import load_scenario
    from scenarios.run_spec import run_overrides
    from scenarios.summary import MISSION_STATUSES

    overrides = run_overrides(model=model, planner=planner, seed=seed, base=base)
    sc = load_scenario(scenario, overrides + list(set_ or []))
    check_scenario(sc)
    if video:
        from sim.render import select_gl_backend

        backend = select_gl_backend()
        if not quiet:
            err_console.print(f"GL backend: {backend}")
    if out is None:
        out = Path("runs") / f"{sc.name}-{sc.seeker.model}-s{sc.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    summary = _run_with_progress(sc, out, video, rerun, quiet, overwrite)
    if not quiet:
        _print_summary(summary, out)
    else:
        out_console.print(str(out))
    if summary.status not in MISSION_STATUSES:  # fallen, diverged, failed
        raise typer.Exit(EXIT_RUN_FAILED)


def _run_with_progress(sc, out: Path, video: bool, rerun: bool, quiet: bool, overwrite: bool) -> RunSummary:
    from scenarios.runner import run_scenario

    if quiet:
        return run_scenario(sc, out, video=video, rerun=rerun, overwrite=overwrite)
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

        return run_scenario(sc, out, video=video, rerun=rerun, progress=progress, overwrite=overwrite)


_SHOWN = ("status", "end_reason", "scenario", "model", "planner", "base", "seed", "sim_time_s", "wall_time_s",
          "real_time_factor", "n_measurements", "max_snr_db", "cumulative_snr", "min_distance_m", "time_to_source_s",
          "collisions", "error")


def _print_summary(summary: RunSummary, out: Path) -> None:
    table = Table(title=f"run {out}", show_header=False)
    values = summary.model_dump(include=set(_SHOWN))
    for k in _SHOWN:
        if k != "error" or summary.error is not None:
            table.add_row(k, fmt(values[k]))
    out_console.print(table)


# ---- map -------------------------------------------------------------------------------------


@app.command("map")
@guarded
def map_(
    scenario: Annotated[str, typer.Argument(help="scenario name or YAML path")],
    out: Annotated[Path | None, typer.Option(help="PNG path (default: <scenario>_snr_map.png)")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="dotted override KEY=VALUE, repeatable")] = None,
) -> None:
    """Compute (or read from the cache) a scenario's ground-truth SNR map and draw it."""
    from scenarios.check import check_scenario
    from scenarios.loader import load_scenario
    from scenarios.maps import write_snr_map_png

    sc = load_scenario(scenario, list(set_ or []))
    check_scenario(sc)
    path = out or Path(f"{sc.name}_snr_map.png")
    t0 = time.perf_counter()
    write_snr_map_png(sc, path)
    out_console.print(f"{path} ({time.perf_counter() - t0:.1f} s)")


# ---- check -------------------------------------------------------------------------------------


@app.command()
@guarded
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


# ---- view ------------------------------------------------------------------------------------


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in ("darwin", "win32")


@app.command()
@guarded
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
        raise fail(f"{run_dir} has neither recording.rrd nor config.yaml")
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
@guarded
def scenarios_() -> None:
    """List the packaged scenarios."""
    from scenarios.loader import list_scenarios, load_scenario

    table = Table(title="scenarios")
    for col in ("name", "base", "model", "budget [s]", "description"):
        table.add_column(escape(col))
    for name in list_scenarios():
        sc = load_scenario(name)
        table.add_row(name, fmt(sc.robot.base), fmt(sc.seeker.model), fmt(sc.mission.time_budget_s), fmt(sc.description))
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
