"""``seeker bench KIND``: the four benchmarks behind one signature, their figures, JSON output.

Every benchmark is a ``Benchmark``: called with ``quick`` only, it returns its figures as a
JSON-able dict. A benchmark that draws a figure registers a ``Figure`` that draws it from that
dict (``--png``); ``--compare sionna`` adds the radio maps' agreement with Sionna RT.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Protocol

import typer
from rich.table import Table

from scenarios.cli_common import fail, fmt, guarded, out_console


class Benchmark(Protocol):
    """A ``seeker bench`` entry: runs and returns its figures as a JSON-able dict (``quick``: a short version)."""

    def __call__(self, *, quick: bool) -> dict: ...


Figure = Callable[[dict, str], None]  # (a benchmark's result, PNG path) -> the figure drawn there


class BenchKind(StrEnum):
    sim = "sim"
    radio = "radio"
    inference = "inference"
    mission = "mission"


@dataclass(frozen=True)
class _Entry:
    load: Callable[[], Benchmark]  # imported when chosen: the modules pull in mujoco, gtsam, embree
    load_figure: Callable[[], Figure] | None = None


def _sim() -> Benchmark:
    from sim.bench import run_sim_bench

    return run_sim_bench


def _radio() -> Benchmark:
    from sim.radio.bench import run_radio_bench

    return run_radio_bench


def _inference() -> Benchmark:
    from seeker.bench_inference import run_inference_bench

    return run_inference_bench


def _inference_figure() -> Figure:
    from seeker.bench_inference import plot_inference_bench

    return plot_inference_bench


def _mission() -> Benchmark:
    from scenarios.bench_mission import run_mission_bench

    return run_mission_bench


BENCHMARKS: dict[BenchKind, _Entry] = {
    BenchKind.sim: _Entry(_sim),
    BenchKind.radio: _Entry(_radio),
    BenchKind.inference: _Entry(_inference, _inference_figure),
    BenchKind.mission: _Entry(_mission),
}
COMPARE_REFERENCES = ("sionna",)  # --compare: reference tracers of `seeker bench radio`


def run_bench(kind: BenchKind, quick: bool, png: Path | None = None) -> dict:
    """Run benchmark ``kind`` and draw its figure at ``png`` (the caller checked it has one)."""
    entry = BENCHMARKS[kind]
    result = entry.load()(quick=quick)
    if png is not None and entry.load_figure is not None:
        png.parent.mkdir(parents=True, exist_ok=True)
        entry.load_figure()(result, str(png))
    return result


def _compare_radio(quick: bool, png: Path | None) -> dict:
    """``sim.radio.bench.compare_with_sionna`` on garage_a and garage_b (``--quick``: 1e6 Sionna rays)."""
    from scenarios.loader import load_scenario
    from sim.radio.bench import compare_with_sionna
    from sim.radio.sionna_rt import sionna_available

    if not sionna_available():
        raise fail("--compare sionna needs the [sionna] extra: pip install -e '.[sionna]'")
    overrides = ["radio.sionna.samples_per_tx=1000000"] if quick else []
    cases = {n: (sc.resolved_layout(), sc.radio) for n in ("garage_a", "garage_b") for sc in [load_scenario(n, overrides)]}
    if png is not None:
        png.parent.mkdir(parents=True, exist_ok=True)
    return compare_with_sionna(cases, None if png is None else str(png))


@guarded
def bench(
    kind: Annotated[BenchKind, typer.Argument(help="sim (physics + gait), radio (ray tracing), inference (belief models), mission (the whole closed loop)")],
    json_file: Annotated[Path | None, typer.Option("--json", help="write the result as JSON here")] = None,
    quick: Annotated[bool, typer.Option("--quick", help="a short version (smaller sizes, fewer repeats)")] = False,
    png: Annotated[Path | None, typer.Option("--png", help="inference: write the paper's scaling figure here; radio --compare: the maps side by side")] = None,
    compare: Annotated[str | None, typer.Option("--compare", help="radio: also compare the garage_a and garage_b maps with this reference tracer ('sionna', needs the [sionna] extra)")] = None,
) -> None:
    """Run a benchmark and print its figures (JSON with --json)."""
    if compare is not None and (kind != BenchKind.radio or compare not in COMPARE_REFERENCES):
        raise fail(f"--compare {compare!r} with bench {kind.value}: only 'seeker bench radio --compare sionna' exists")
    if png is not None and compare is None and BENCHMARKS[kind].load_figure is None:
        raise fail(f"--png is not supported by the {kind.value} benchmark")
    t0 = time.perf_counter()
    if compare is not None:
        res = run_bench(kind, quick) | _compare_radio(quick, png)
    else:
        res = run_bench(kind, quick, png)
    res = {"bench": kind.value, "quick": quick, "bench_wall_s": time.perf_counter() - t0, **res}
    _print_result(res, f"bench {kind.value}{' (quick)' if quick else ''}")
    if json_file is not None:
        from scenarios.summary import plain

        json_file.parent.mkdir(parents=True, exist_ok=True)
        json_file.write_text(json.dumps(plain(res), indent=2))
        out_console.print(f"wrote {json_file}")


def _print_result(res: dict, title: str) -> None:
    """The scalar figures as one table, each list of records (one row per model and size, ...) as its own."""
    table = Table(title=title, show_header=False)
    for k, v in _flatten({k: v for k, v in res.items() if not _is_records(v)}).items():
        table.add_row(k, fmt(v))
    out_console.print(table)
    for k, v in res.items():
        if _is_records(v):
            cols = list(dict.fromkeys(c for row in v for c in row if not isinstance(row[c], dict | list)))
            sub = Table(title=k)
            for c in cols:
                sub.add_column(c)
            for row in v:
                sub.add_row(*(fmt(row.get(c)) for c in cols))
            out_console.print(sub)


def _is_records(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(r, dict) for r in v)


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
