"""The ``seeker`` command line (typer's CliRunner, in-process) and the run folder it writes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from scenarios import cli
from scenarios.loader import list_scenarios, load_scenario

runner = CliRunner()


@pytest.fixture(autouse=True)
def _radio_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(tmp_path / "radio_cache"))


def _invoke(*args):
    return runner.invoke(cli.app, list(args))


def test_scenarios_lists_every_packaged_scenario():
    res = _invoke("scenarios")
    assert res.exit_code == 0
    assert "budget [s]" in res.output
    for name in list_scenarios():
        assert name in res.output


@pytest.mark.parametrize(
    "args, needle",
    [
        (("run", "no_such"), "available: garage_a"),
        (("run", "open_room", "--set", "seeker.beta=2"), "seeker.beta = 2: unknown field"),
        (("run", "open_room", "--set", "mission.time_budget_s"), "expected KEY=VALUE"),
        (("run", "open_room", "--set", "robot.start.x_m=6.0", "--set", "robot.start.y_m=5.0"), "robot.start: (6.0, 5.0) m is not free"),
        (("map", "no_such"), "unknown scenario"),
        (("sweep", "no_such_sweep.yaml"), "no such sweep file"),
        (("report", "/nonexistent/folder"), "no such folder"),
    ],
)
def test_user_mistakes_exit_2_with_one_line(args, needle):
    res = _invoke(*args)
    assert res.exit_code == 2, res.output
    assert needle in res.stderr
    assert "Traceback" not in res.output and "Traceback" not in res.stderr


def test_bad_option_value_is_a_usage_error():
    res = _invoke("run", "open_room", "--model", "svm")
    assert res.exit_code == 2


def test_run_writes_a_complete_run_folder(tmp_path):
    out = tmp_path / "run1"
    res = _invoke("run", "open_room", "--model", "gp", "--seed", "3", "--set", "mission.time_budget_s=2",
                  "--out", str(out), "--rerun", "--quiet")
    assert res.exit_code == 0, res.output + res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["config.yaml", "metrics.parquet", "recording.rrd", "summary.json"]
    assert not out.with_name("run1.tmp").exists()
    summary = json.loads((out / "summary.json").read_text())
    for key in ("scenario", "model", "planner", "seed", "base", "sim_time_s", "wall_time_s", "real_time_factor",
                "n_measurements", "status", "max_snr_db", "cumulative_snr"):
        assert key in summary, key
    assert summary["scenario"] == "open_room" and summary["model"] == "gp" and summary["seed"] == 3
    assert summary["base"] == "planar" and summary["status"] in ("reached", "not reached")
    assert summary["sim_time_s"] == pytest.approx(2.0, abs=1e-6)
    # the resolved scenario is stored and loads back with the CLI's choices applied
    s = load_scenario(out / "config.yaml")
    assert s.seeker.model == "gp" and s.seed == 3 and s.mission.time_budget_s == 2.0
    df = pd.read_parquet(out / "metrics.parquet")
    fresh = df[df["snr_fresh"]]
    # 10 Hz SNR over 2 s (plus the reset sample) and the summary agrees with the table
    assert 19 <= len(fresh) <= 22
    assert summary["max_snr_db"] == pytest.approx(float(np.max(fresh["snr_db"])))
    assert summary["cumulative_snr"] == pytest.approx(float(np.sum(fresh["snr_db"])))
    assert df["time_s"].iloc[-1] == pytest.approx(2.0)
    # the Rerun recording is a valid .rrd holding the garage, measurements and belief
    rerun_exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    ok = subprocess.run([rerun_exe, "rrd", "verify", str(out / "recording.rrd")], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    printed = subprocess.run([rerun_exe, "rrd", "print", str(out / "recording.rrd")], capture_output=True, text=True, timeout=120).stdout
    for entity in ("/world/garage", "/world/measurements", "/world/trajectory", "/world/belief/mean", "/world/belief/variance"):
        assert entity in printed, entity


def test_map_writes_png(tmp_path):
    out = tmp_path / "m.png"
    res = _invoke("map", "open_room", "--out", str(out))
    assert res.exit_code == 0, res.output + res.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_dispatches_and_writes_json(tmp_path, monkeypatch):
    from scenarios import cli_bench

    calls = []

    def fake(*, quick: bool) -> dict:
        calls.append(quick)
        return {"steps_per_s": np.float64(123.5), "nested": {"a": 1}, "series": np.arange(3)}

    monkeypatch.setitem(cli_bench.BENCHMARKS, cli_bench.BenchKind.radio, cli_bench._Entry(lambda: fake))
    out = tmp_path / "b.json"
    res = _invoke("bench", "radio", "--quick", "--json", str(out))
    assert res.exit_code == 0, res.output
    assert calls == [True]
    data = json.loads(out.read_text())
    assert data["bench"] == "radio" and data["quick"] is True and data["steps_per_s"] == 123.5 and data["nested"] == {"a": 1}
    assert data["series"] == [0, 1, 2]
    assert "nested.a" in res.output


def test_every_benchmark_takes_the_one_signature():
    import inspect

    from scenarios.cli_bench import BENCHMARKS, BenchKind

    assert set(BENCHMARKS) == set(BenchKind)
    for kind, entry in BENCHMARKS.items():
        params = inspect.signature(entry.load()).parameters
        assert "quick" in params and params["quick"].default is False, kind
        # everything else has a default: ``fn(quick=...)`` is a complete call
        assert all(p.default is not inspect.Parameter.empty for p in params.values()), kind


def test_bench_inference_writes_the_scaling_figure(tmp_path):
    png = tmp_path / "scaling.png"
    res = _invoke("bench", "inference", "--quick", "--png", str(png), "--json", str(tmp_path / "s.json"))
    assert res.exit_code == 0, res.output + res.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    records = json.loads((tmp_path / "s.json").read_text())["records"]
    assert {r["model"] for r in records} == {"fg", "fg_gtsam", "gp", "gp_limited"}
    # --png is refused by benchmarks that draw no figure, --compare by all but radio with a known
    # reference, before any work is done
    res = _invoke("bench", "radio", "--png", str(tmp_path / "r.png"))
    assert res.exit_code == 2 and not (tmp_path / "r.png").exists()
    for args in (("sim", "--compare", "sionna"), ("radio", "--compare", "raytracer-x")):
        res = _invoke("bench", *args)
        assert res.exit_code == 2 and "only 'seeker bench radio --compare sionna'" in res.stderr, res.stderr


def test_view_without_display_explains(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(cli.sys, "platform", "linux")
    (tmp_path / "recording.rrd").write_bytes(b"RRF2")
    res = _invoke("view", str(tmp_path))
    assert res.exit_code == 1
    assert "no display" in res.stderr and "recording.rrd" in res.stderr


def test_sweep_files_are_valid():
    from scenarios.sweep import expand_runs, load_sweep

    for name, n in (("paper_sim", 2 * 3 * 20), ("paper_sim_legged", 2 * 3 * 5), ("scaling", 3), ("ci_tiny", 3 * 2 * 2)):
        sweep, path = load_sweep(name)
        runs = expand_runs(sweep, path, Path("/tmp/x"))
        assert len(runs) == n
        for r in runs[:3]:
            load_scenario(r.scenario, r.all_overrides())
    paper, _ = load_sweep("paper_sim")
    assert set(paper.scenarios) == {"garage_a", "garage_b"} and set(paper.models) == {"fg", "gp", "gp_limited"}
    assert len(paper.seeds) == 20 and paper.base == "planar" and load_sweep("paper_sim_legged")[0].base == "legged"
    tiny, tiny_path = load_sweep("ci_tiny")
    assert tiny.executor == "ray" and tiny.workers == 2 and tiny.base == "planar"
    assert yaml.safe_load(tiny_path.read_text())["name"] == "ci_tiny"


def test_ctrl_c_leaves_an_interrupted_run_folder(tmp_path):
    """A real SIGINT to `seeker run`: exit status 130 and a complete folder marked interrupted."""
    import os
    import signal
    import time

    out = tmp_path / "sig"
    env = dict(os.environ, RADIO_SEEKER_CACHE=str(tmp_path / "cache"))
    exe = shutil.which("seeker") or str(Path(sys.executable).with_name("seeker"))
    # A budget far longer than the test waits, so the run is surely still going at the signal.
    proc = subprocess.Popen([exe, "run", "open_room", "--set", "mission.time_budget_s=3600",
                             "--set", "mission.stop_at_source=false", "--out", str(out), "--quiet"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            # pytest-xdist workers ignore SIGINT and children inherit that (Python then
                            # installs no KeyboardInterrupt handler): give the child a terminal's default.
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    tmp = out.with_name("sig.tmp")
    deadline = time.monotonic() + 120
    while not (tmp / "config.yaml").exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(4.0)  # let it build the env and take some steps
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err.decode()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert 0.0 <= summary["sim_time_s"] < 3600.0
    assert not tmp.exists()
    load_scenario(out / "config.yaml")
    if summary["sim_time_s"] > 0:
        assert len(pd.read_parquet(out / "metrics.parquet")) >= 1


@pytest.mark.render
def test_video_of_a_short_run(tmp_path):
    import imageio.v2 as imageio

    from sim.render import RenderUnavailable, select_gl_backend

    try:
        select_gl_backend()
    except RenderUnavailable as e:
        pytest.skip(f"no offscreen GL: {e}")
    from scenarios.runner import run_scenario

    out = tmp_path / "v"
    run_scenario(load_scenario("open_room", ["mission.time_budget_s=1"]), out, video=True)
    frames = [f for f in imageio.get_reader(str(out / "video.mp4"))]  # noqa: C416 - list() asks len(): inf
    assert len(frames) >= 4  # one frame per 0.25 s of sim time
    assert frames[0].ndim == 3 and frames[0].shape[2] == 3 and frames[-1].std() > 1.0  # not a blank frame


def test_help_imports_neither_the_simulator_nor_the_seeker():
    """``seeker --help`` stays fast: the command modules import sim/ and seeker/ only when a command runs."""
    code = "import sys, scenarios.cli; print(sorted(m for m in sys.modules if m.split('.')[0] in ('sim', 'seeker')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    assert out.strip() == "[]"
