"""The faults users hit, each refused or survived: run folders that are never lost or mixed,
sweeps that stop, damaged caches, inputs that would hang or crash a run, and `seeker check`.

Subprocess tests send real signals; disk-full and permission failures are simulated (the suite may
run as root, where chmod does not stop writes, and without the rights to mount a tiny tmpfs)."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from scenarios import cli
from scenarios.loader import ScenarioError, load_raw, load_scenario
from scenarios.run_folder import (
    CHUNKS_DIR,
    RunFolderError,
    folder_lock,
    is_run_folder,
    read_partial_metrics,
    swap_into_place,
)
from sim.layout import MAX_SOLIDS, Car, CarRow, Layout, Wall

runner = CliRunner()
EXE = shutil.which("seeker") or str(Path(sys.executable).with_name("seeker"))
# A fast scenario: open_room with a coarse, first-order radio map, planar base, reproducible latency.
TINY_SET = {"radio.map_resolution_m": 1.0, "radio.max_reflection_order": 1, "seeker.planner_params.latency": "zero"}


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("radio_cache")


@pytest.fixture(autouse=True)
def _cache(cache_dir, monkeypatch):
    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(cache_dir))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    """open_room made fast, as a YAML file (budget 20 s)."""
    raw, _ = load_raw("open_room")
    raw["radio"].update(map_resolution_m=1.0, max_reflection_order=1)
    raw["seeker"]["planner_params"] = {"latency": "zero"}
    raw["mission"]["time_budget_s"] = 20.0
    path = tmp_path_factory.mktemp("scenario") / "tiny.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _invoke(*args):
    return runner.invoke(cli.app, [str(a) for a in args])


def _one_line_error(res, code: int, needle: str) -> None:
    assert res.exit_code == code, (res.output, res.stderr)
    assert needle in res.stderr, res.stderr
    assert "Traceback" not in res.output + res.stderr


def _spawn(*args, cache: Path) -> subprocess.Popen:
    env = dict(os.environ, RADIO_SEEKER_CACHE=str(cache))
    # pytest-xdist workers ignore SIGINT and children inherit that: give the child a terminal's default
    return subprocess.Popen([EXE, *map(str, args)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_for(pred, timeout_s: float = 120.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.2)


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.exists() and stat.read_text().split()[2] == "Z")


# ---- 1. --out onto an existing folder ----------------------------------------------------------


def test_out_onto_a_users_folder_is_refused_and_nothing_is_deleted(tmp_path, tiny):
    mine = tmp_path / "runs"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    _one_line_error(_invoke("run", tiny, "--out", mine, "-q"), 2, "is not a run folder")
    assert (mine / "thesis.tex").read_text() == "precious" and sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


def test_replacing_an_earlier_run_needs_overwrite(tmp_path, tiny):
    out = tmp_path / "run"
    assert _invoke("run", tiny, "--out", out, "-q", "--set", "mission.time_budget_s=2").exit_code == 0
    first = json.loads((out / "summary.json").read_text())
    _one_line_error(_invoke("run", tiny, "--out", out, "-q"), 2, "holds an earlier run; pass --overwrite")
    assert json.loads((out / "summary.json").read_text()) == first
    assert _invoke("run", tiny, "--out", out, "-q", "--overwrite", "--set", "mission.time_budget_s=3").exit_code == 0
    assert json.loads((out / "summary.json").read_text())["time_budget_s"] == 3.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no .tmp, .old or .lock left


def test_an_empty_folder_is_a_fine_out(tmp_path, tiny):
    out = tmp_path / "empty"
    out.mkdir()
    assert _invoke("run", tiny, "--out", out, "-q", "--set", "mission.time_budget_s=1").exit_code == 0
    assert is_run_folder(out)


# ---- 2 + 5. one writer per folder; signals; the metrics stream -----------------------------------


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_second_writer_refused_and_stop_signals_behave_like_ctrl_c(tmp_path, tiny, cache_dir, sig):
    out = tmp_path / "run"
    proc = _spawn("run", tiny, "--out", out, "-q", "--set", "mission.time_budget_s=3600", cache=cache_dir)
    tmp = out.with_name("run.tmp")
    _wait_for(lambda: any((tmp / CHUNKS_DIR).glob("chunk-*.parquet")) or proc.poll() is not None, what="the first chunk")
    second = _invoke("run", tiny, "--out", out, "-q", "--overwrite", "--set", "mission.time_budget_s=1")
    _one_line_error(second, 2, "another run is writing it")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    summary = json.loads((out / "summary.json").read_text())
    config = yaml.safe_load((out / "config.yaml").read_text())
    assert summary["status"] == "interrupted" and config["mission"]["time_budget_s"] == 3600.0  # the first run's, whole
    metrics = pd.read_parquet(out / "metrics.parquet")
    assert len(metrics) == summary["n_steps"] > 100 and metrics["time_s"].is_monotonic_increasing
    assert not tmp.exists()


def _chain(outer: type[BaseException], inner: BaseException, cause: bool) -> BaseException:
    try:
        try:
            raise inner
        except BaseException as e:
            if cause:
                raise outer("wrapped") from e
            raise outer("while handling")  # noqa: B904 - the implicit context is what is tested
    except BaseException as e:  # noqa: BLE001
        return e


def test_a_stop_signal_inside_a_compiled_librarys_callback_counts_as_an_interrupt():
    """A signal that lands while numba loads a cached kernel comes back as a SystemError raised
    from the KeyboardInterrupt; the run loop treats any exception with an interrupt in its chain
    as the interrupt (and a plain error as an error)."""
    from scenarios.interrupts import caused_by_interrupt

    assert caused_by_interrupt(_chain(SystemError, KeyboardInterrupt("SIGHUP"), cause=True))
    assert caused_by_interrupt(_chain(SystemError, _chain(SystemError, KeyboardInterrupt(), cause=True), cause=True))
    assert caused_by_interrupt(_chain(RuntimeError, KeyboardInterrupt(), cause=False))
    assert not caused_by_interrupt(_chain(SystemError, ValueError("bad"), cause=True))
    assert not caused_by_interrupt(ValueError("plain"))


def test_kill_9_leaves_a_readable_partial_series(tmp_path, tiny, cache_dir):
    out = tmp_path / "run"
    proc = _spawn("run", tiny, "--out", out, "-q", "--set", "mission.time_budget_s=3600", cache=cache_dir)
    tmp = out.with_name("run.tmp")
    _wait_for(lambda: len(list((tmp / CHUNKS_DIR).glob("chunk-*.parquet"))) >= 2 or proc.poll() is not None, what="two chunks")
    proc.kill()
    proc.wait(timeout=30)
    part = read_partial_metrics(tmp)
    assert len(part) >= 200 and part["time_s"].iloc[-1] >= 10.0 - 1e-9  # two 5 s chunks at 20 Hz
    assert np.all(np.diff(part["time_s"]) > 0)
    assert not out.exists() and not is_run_folder(tmp)
    # the lock died with the writer: a new run takes the folder at once (and clears the leftover)
    assert _invoke("run", tiny, "--out", out, "-q", "--set", "mission.time_budget_s=1").exit_code == 0
    assert is_run_folder(out) and not tmp.exists()


def test_a_held_lock_refuses_at_once_and_the_swap_is_one_exchange(tmp_path):
    target = tmp_path / "r"
    with folder_lock(target, "run"):
        with pytest.raises(RunFolderError, match="another sweep is writing it"):
            with folder_lock(target, "sweep"):
                pass
    with folder_lock(target, "run"):  # released on exit
        pass
    old, new = tmp_path / "r", tmp_path / "r.tmp"
    for d, text in ((old, "old"), (new, "new")):
        d.mkdir()
        (d / "summary.json").write_text(json.dumps({"status": text}))
    swap_into_place(new, old)
    assert json.loads((old / "summary.json").read_text())["status"] == "new" and not new.exists()


@pytest.mark.parametrize("name", ["x.tmp", "x.old", "x.part", "x.lock"])
def test_leftovers_are_never_run_folders(tmp_path, name):
    d = tmp_path / name
    d.mkdir()
    (d / "summary.json").write_text(json.dumps({"status": "reached"}))
    assert not is_run_folder(d) and is_run_folder(shutil.copytree(d, tmp_path / "x"))


# ---- 3. sweeps: Ctrl-C, kill -9, --resume -------------------------------------------------------


def _sweep_file(tmp_path: Path, tiny: Path, seeds: int, budget_s: float) -> Path:
    p = tmp_path / "sweep.yaml"
    p.write_text(yaml.safe_dump({"name": "faults", "scenarios": [str(tiny)], "seeds": seeds,
                                 "set": [f"mission.time_budget_s={budget_s}"]}))
    return p


def _running_tmps(out: Path) -> list[Path]:
    return [p for p in (out / "runs").glob("*.tmp") if any((p / CHUNKS_DIR).glob("chunk-*.parquet"))]


def _sweep_with_two_running(tmp_path, tiny, cache_dir, seeds: int):
    """A 2-worker sweep of ``seeds`` hour-long runs, returned once two runs are writing:
    (sweep file, sweep folder, the sweep process, its worker pids)."""
    sweep = _sweep_file(tmp_path, tiny, seeds=seeds, budget_s=3600)
    out = tmp_path / "sw"
    proc = _spawn("sweep", sweep, "--out", out, "--workers", "2", "-q", cache=cache_dir)
    _wait_for(lambda: len(_running_tmps(out)) == 2 or proc.poll() is not None, what="two running runs")
    return sweep, out, proc, _children(proc.pid)


@pytest.mark.slow
def test_ctrl_c_stops_a_sweep_and_resume_redoes_exactly_the_unfinished(tmp_path, tiny, cache_dir):
    sweep, out, proc, workers = _sweep_with_two_running(tmp_path, tiny, cache_dir, seeds=3)
    assert len(workers) >= 2
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert time.monotonic() - t0 < 30.0  # within seconds, not after the remaining runs
    res = json.loads((out / "sweep_result.json").read_text())
    assert res["interrupted"] and res["n_interrupted"] == 2 and res["not_started"] == ["tiny__default__default__s2"]
    for r in res["results"]:
        assert json.loads((out / "runs" / r["run_id"] / "summary.json").read_text())["status"] == "interrupted"
    _wait_for(lambda: not any(_alive(p) for p in workers), timeout_s=10, what="the workers to exit")
    # --resume redoes the three unfinished runs, and only those
    from scenarios.sweep import load_sweep, prepare_sweep_dir

    cfg, path = load_sweep(sweep)
    todo = prepare_sweep_dir(cfg, path, out.resolve(), resume=True)
    assert sorted(r.run_id for r in todo) == [f"tiny__default__default__s{k}" for k in range(3)]


@pytest.mark.slow
def test_a_second_ctrl_c_exits_at_once_and_kill_9_takes_the_workers_along(tmp_path, tiny, cache_dir):
    sweep, out, proc, workers = _sweep_with_two_running(tmp_path, tiny, cache_dir, seeds=2)
    proc.kill()  # SIGKILL: no handler runs in the sweep
    proc.wait(timeout=30)
    _wait_for(lambda: not any(_alive(p) for p in workers), timeout_s=30, what="orphaned workers to exit")
    for k in range(2):  # they were told (SIGTERM from the kernel) and wrote their folders
        assert json.loads((out / "runs" / f"tiny__default__default__s{k}" / "summary.json").read_text())["status"] == "interrupted"
    # the same folder again, resumed, then two Ctrl-C in a row
    proc = _spawn("sweep", sweep, "--out", out, "--workers", "2", "-q", "--resume", cache=cache_dir)
    _wait_for(lambda: len(_running_tmps(out)) == 2 or proc.poll() is not None, what="two running runs")
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    proc.communicate(timeout=30)
    assert proc.returncode == 130 and time.monotonic() - t0 < 10.0
    assert json.loads((out / "sweep_result.json").read_text())["interrupted"]


@pytest.mark.slow
def test_ctrl_c_stops_a_ray_sweep(tmp_path, tiny, cache_dir):
    pytest.importorskip("ray")
    sweep = _sweep_file(tmp_path, tiny, seeds=2, budget_s=3600)
    out = tmp_path / "sw"
    proc = _spawn("sweep", sweep, "--out", out, "--workers", "2", "--executor", "ray", "-q", cache=cache_dir)
    _wait_for(lambda: len(_running_tmps(out)) == 2 or proc.poll() is not None, what="two running Ray tasks")
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and time.monotonic() - t0 < 30.0, err.decode()
    res = json.loads((out / "sweep_result.json").read_text())
    assert res["interrupted"] and res["n_interrupted"] == 2
    for k in range(2):
        assert json.loads((out / "runs" / f"tiny__default__default__s{k}" / "summary.json").read_text())["status"] == "interrupted"


def test_a_locked_sweep_folder_is_refused(tmp_path, tiny):
    sweep = _sweep_file(tmp_path, tiny, seeds=1, budget_s=1)
    out = tmp_path / "sw"
    with folder_lock(out, "sweep"):
        _one_line_error(_invoke("sweep", sweep, "--out", out, "-q"), 2, "another sweep is writing it")
    assert not out.exists()


def test_a_run_locked_by_another_writer_is_not_clobbered_by_the_sweep(tmp_path, tiny):
    from scenarios.sweep import load_sweep, prepare_sweep_dir, run_sweep

    sweep = _sweep_file(tmp_path, tiny, seeds=1, budget_s=1)
    out = tmp_path / "sw"
    prepare_sweep_dir(*load_sweep(sweep), out, resume=False)  # a sweep folder, its runs to do
    run_dir = out / "runs" / "tiny__default__default__s0"
    with folder_lock(run_dir, "run"):
        res = run_sweep(sweep, out, "local", workers=1, resume=True)
    assert res["n_error"] == 1 and "another run is writing it" in res["results"][0]["error"]
    assert not run_dir.exists()


# ---- 4. radio-map cache ------------------------------------------------------------------------


def _cache_case(tmp_path):
    from sim.radio import ground_truth_map

    sc = load_scenario("open_room", [f"{k}={v}" for k, v in TINY_SET.items()] + [f"radio.cache_dir={tmp_path / 'c'}"])
    ref = ground_truth_map(sc.resolved_layout(), sc.radio)
    (path,) = (tmp_path / "c").glob("snr_*.npz")
    return sc, ref, path, lambda: ground_truth_map(sc.resolved_layout(), sc.radio)


def _flip_content(path: Path) -> bytes:
    """A valid NPZ whose SNR differs from what its checksum was taken over (zip CRCs all fine)."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["snr_db"] = arrays["snr_db"] + 1.0
    np.savez_compressed(path, **arrays)
    return path.read_bytes()


@pytest.mark.parametrize("damage", ["truncated", "bit-flipped", "empty", "content"])
def test_a_damaged_cache_file_is_named_recomputed_and_rewritten(tmp_path, caplog, damage):
    sc, ref, path, get = _cache_case(tmp_path)
    data = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "bit-flipped":
        mid = len(data) // 2
        path.write_bytes(data[:mid] + bytes([data[mid] ^ 0x01]) + data[mid + 1:])
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        _flip_content(path)
    with caplog.at_level("WARNING", logger="sim.radio.field"):
        m = get()
    assert str(path) in caplog.text and "damaged" in caplog.text
    np.testing.assert_array_equal(m.snr_db, ref.snr_db)
    caplog.clear()
    with caplog.at_level("WARNING", logger="sim.radio.field"):
        np.testing.assert_array_equal(get().snr_db, ref.snr_db)  # rewritten: read back without a word
    assert caplog.text == ""


def test_an_unwritable_cache_directory_computes_in_memory_with_one_warning(tmp_path, caplog):
    from sim.radio import ground_truth_map

    blocker = tmp_path / "file"
    blocker.write_text("not a folder")  # a cache dir below a file cannot be created, even by root
    sc = load_scenario("open_room", [f"{k}={v}" for k, v in TINY_SET.items()] + [f"radio.cache_dir={blocker / 'cache'}"])
    with caplog.at_level("WARNING", logger="sim.radio.field"):
        a = ground_truth_map(sc.resolved_layout(), sc.radio)
        b = ground_truth_map(sc.resolved_layout(), sc.radio)
    assert caplog.text.count("is not writable") == 1 and str(blocker / "cache") in caplog.text
    np.testing.assert_array_equal(a.snr_db, b.snr_db)


def test_a_read_only_cache_still_serves_a_computed_map(tmp_path, monkeypatch):
    from sim.radio.field import SnrMap

    sc, ref, path, get = _cache_case(tmp_path)

    def refuse(self, p):
        raise PermissionError(errno.EACCES, "Permission denied", str(p))

    monkeypatch.setattr(SnrMap, "save", refuse)
    np.testing.assert_array_equal(get().snr_db, ref.snr_db)


# ---- 6 + 7. the schema refuses before anything runs ----------------------------------------------


@pytest.mark.parametrize(
    "overrides, needle",
    [
        (["mission.time_budget_s=.inf"], "finite number (from --set mission.time_budget_s=.inf)"),
        (["mission.time_budget_s=1e999"], "finite number (from --set mission.time_budget_s=1e999)"),
        (["mission.goal_radius_m=.inf"], "mission.goal_radius_m = inf"),
        (["radio.transmitter.frequency_hz=.inf"], "frequency_hz"),
        (["radio.shadowing.sigma_db=.nan"], "radio.shadowing.sigma_db"),
        (["layout.walls.0.end_m=[.nan, 4.0]"], "layout.walls[0].end_m[0] = nan"),
        (["radio.transmitter.frequency_hz=1"], "outside the supported band 100 MHz to 100 GHz"),
        (["radio.transmitter.position_m=[8.0, 2.0, 1.0]"], "lies inside wall wall_0_0 (walls[0])"),
        (["radio.transmitter.position_m=[6.0, 5.0, 1.0]"], "lies inside pillar pillar_0_0_0"),
        (["radio.transmitter.position_m=[3.0, 3.0, 2.7]"], "z = 2.7 m is not between the floor (0 m) and the ceiling (2.6 m)"),
        (["radio.transmitter.position_m=[3.0, 3.0, -0.5]"], "is not between the floor"),
    ],
)
def test_bad_numbers_and_placements_are_refused_naming_the_field(overrides, needle):
    args = ["run", "open_room", "-q"]
    for o in overrides:
        args += ["--set", o]
    _one_line_error(_invoke(*args), 2, needle)


def test_non_finite_yaml_values_are_refused(tmp_path):
    raw, _ = load_raw("open_room")
    raw["mission"]["time_budget_s"] = float("inf")
    p = tmp_path / "inf.yaml"
    p.write_text(yaml.safe_dump(raw))
    assert ".inf" in p.read_text()
    with pytest.raises(ScenarioError, match="mission.time_budget_s = inf"):
        load_scenario(p)


def test_an_alias_bomb_is_refused_fast_with_a_short_message(tmp_path):
    lines = ['a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for prev, cur in zip("abcdefgh", "bcdefghi", strict=True):
        lines.append(f"{cur}: &{cur} [{', '.join([f'*{prev}'] * 9)}]")
    lines.append("description: *i")
    p = tmp_path / "bomb.yaml"
    p.write_text("\n".join(lines) + "\n")
    proc = subprocess.run([EXE, "check", str(p)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "alias bomb" in proc.stderr and len(proc.stderr) < 400


def test_error_messages_cut_long_values(tmp_path):
    raw, _ = load_raw("open_room")
    raw["name"] = [list(range(1000))] * 1000  # a name that is not a string, huge when printed
    p = tmp_path / "long.yaml"
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ScenarioError) as err:
        load_scenario(p)
    assert len(str(err.value)) < 400 and "name" in str(err.value)


def test_layouts_beyond_the_limit_are_refused_before_they_are_built():
    walls = [{"start_m": [1.0, 1.0], "end_m": [2.0, 1.0]}] * 769_000
    with pytest.raises(ValueError, match=f"at most {MAX_SOLIDS} items"):
        Layout.model_validate({"footprint": {"size_x_m": 100.0, "size_y_m": 100.0}, "walls": walls})
    row = {"start_m": [5.0, 5.0], "count": 10**6}
    with pytest.raises(ValueError, match=f"exceed the limit of {MAX_SOLIDS}"):
        Layout.model_validate({"footprint": {"size_x_m": 100.0, "size_y_m": 100.0}, "car_rows": [row]})


def test_eight_thousand_walls_validate():
    # 80 x 100 short, separate walls: every pair is a candidate for the overlap check
    walls = [Wall(start_m=(2.0 + 2.0 * i, 2.0 + 1.5 * j), end_m=(3.0 + 2.0 * i, 2.0 + 1.5 * j), thickness_m=0.1)
             for i in range(80) for j in range(100)]
    lay = Layout(footprint={"size_x_m": 170.0, "size_y_m": 160.0}, walls=walls)
    assert sum(s.kind == "wall" for s in lay.solids()) == 8000


# ---- 8. disk full and permissions ---------------------------------------------------------------


def test_a_full_disk_during_a_run_is_one_line_and_exit_1(tmp_path, tiny, monkeypatch):
    def full(self, path, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full)
    res = _invoke("run", tiny, "--out", tmp_path / "run", "-q")
    _one_line_error(res, 1, "No space left on device")
    assert str(tmp_path / "run") in res.stderr


def test_an_unwritable_out_is_one_line_and_exit_1(tmp_path, tiny, monkeypatch):
    import scenarios.run_folder as rf

    real_open = os.open

    def denied(path, flags, *a):
        if str(path).startswith(str(tmp_path)):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, flags, *a)

    monkeypatch.setattr(rf.os, "open", denied)
    _one_line_error(_invoke("run", tiny, "--out", tmp_path / "ro" / "run", "-q"), 1, "Permission denied")
    sweep = _sweep_file(tmp_path, tiny, seeds=1, budget_s=1)
    _one_line_error(_invoke("sweep", sweep, "--out", tmp_path / "sw", "-q"), 1, "Permission denied")


def test_an_out_below_a_file_is_one_line(tmp_path, tiny):
    (tmp_path / "f").write_text("x")
    _one_line_error(_invoke("run", tiny, "--out", tmp_path / "f" / "run", "-q"), 1, "cannot write")


# ---- 9. seeker check, names, conventions ---------------------------------------------------------


def test_check_prints_the_path_length_of_a_clear_room(tmp_path):
    raw, _ = load_raw("open_room")
    raw["layout"].update(pillars=[], walls=[])
    raw["robot"]["start"] = {"x_m": 2.0, "y_m": 2.0, "yaw_rad": 0.0}
    raw["radio"]["transmitter"]["position_m"] = [10.0, 2.0, 1.0]
    raw["mission"]["goal_radius_m"] = 1.0
    p = tmp_path / "clear.yaml"
    p.write_text(yaml.safe_dump(raw))
    res = _invoke("check", p)
    assert res.exit_code == 0, res.output
    # straight along x: 8 m to the transmitter less the 1 m goal radius, to a cell and a half (0.1 m cells)
    from scenarios.check import check_scenario

    length = check_scenario(load_scenario(p)).path_length_m
    assert 7.0 - 0.15 <= length <= 7.0 + 0.15 and f"a {length:.1f} m path" in res.output


def test_check_names_the_walls_of_a_sealed_room(tmp_path):
    res = _invoke("check", "open_room", "--set", "layout.walls.0.end_m=[8.0, 9.8]")
    _one_line_error(res, 2, "is not reachable from the start")
    assert "sealed area" in res.stderr and "walls[0]" in res.stderr
    _one_line_error(_invoke("map", "open_room", "--set", "layout.walls.0.end_m=[8.0, 9.8]", "--out", tmp_path / "m.png"),
                    2, "sealed area")
    _one_line_error(_invoke("run", "open_room", "--set", "layout.walls.0.end_m=[8.0, 9.8]", "-q"), 2, "sealed area")


def test_a_transmitter_in_a_car_is_refused_by_check_and_map_naming_row_and_bay(tmp_path):
    row = "layout.car_rows=[{start_m: [3.0, 7.5], count: 3, size_m: [4.0, 1.8, 1.5]}]"  # bays at x = 3.0, 5.6, 8.2
    args = ["--set", row, "--set", "radio.transmitter.position_m=[5.6, 7.5, 0.5]"]
    for cmd in (["check", "open_room"], ["map", "open_room", "--out", tmp_path / "m.png"]):
        _one_line_error(_invoke(*cmd, *args), 2, "lies inside car car_row0_bay1 (car_rows[0] bay 1)")


@pytest.mark.parametrize(
    "layout, needle",
    [
        ({"cars": [Car(center_m=(11.0, 5.0))]}, "cars[0]: car car_0 at (11.0, 5.0) m intersects the outer wall"),
        ({"walls": [Wall(start_m=(2.0, 5.0), end_m=(8.0, 5.0)), Wall(start_m=(4.0, 5.0), end_m=(10.0, 5.0))]},
         "walls[0]: wall wall_0_0 at (5.0, 5.0) m overlaps wall wall_1_0"),
        ({"car_rows": [CarRow(start_m=(3.0, 3.0), count=4, spacing_m=1.0)]}, "car_rows[0] bay 0: car car_row0_bay0"),
    ],
)
def test_overlaps_are_refused_naming_row_and_bay(layout, needle):
    with pytest.raises(ValueError) as err:
        Layout(footprint={"size_x_m": 12.0, "size_y_m": 10.0}, **layout)
    assert needle in str(err.value)


def test_walls_meeting_at_corners_and_tees_are_fine():
    Layout(footprint={"size_x_m": 12.0, "size_y_m": 10.0}, walls=[
        Wall(start_m=(2.0, 2.0), end_m=(8.0, 2.0)), Wall(start_m=(8.0, 2.0), end_m=(8.0, 8.0)),  # L corner
        Wall(start_m=(5.0, 2.0), end_m=(5.0, 6.0)),  # T on the first
        Wall(start_m=(3.0, 4.0), end_m=(7.0, 4.0)),  # crosses the T's stem
        Wall(start_m=(10.0, 0.2), end_m=(10.0, 4.0)),  # onto the outer wall's inner face
    ])


def test_one_yaw_convention_for_cars_and_rows():
    single = Layout(footprint={"size_x_m": 12.0, "size_y_m": 10.0}, cars=[Car(center_m=(5.0, 5.0))])
    row = Layout(footprint={"size_x_m": 12.0, "size_y_m": 10.0}, car_rows=[CarRow(start_m=(5.0, 5.0), count=1)])
    (a,) = [s for s in single.solids() if s.kind == "car"]
    (b,) = [s for s in row.solids() if s.kind == "car"]
    np.testing.assert_allclose(a.footprint_polygon(), b.footprint_polygon())
    np.testing.assert_allclose(np.ptp(a.footprint_polygon(), axis=0), [1.8, 4.5])  # long axis along y at 90 deg


def test_the_summary_has_one_minimum_distance(tmp_path, tiny):
    out = tmp_path / "run"
    assert _invoke("run", tiny, "--out", out, "-q", "--set", "mission.time_budget_s=3").exit_code == 0
    summary = json.loads((out / "summary.json").read_text())
    metrics = pd.read_parquet(out / "metrics.parquet")
    tx = load_scenario(tiny).radio.transmitter.position_m
    planar = np.hypot(metrics["x_m"] - tx[0], metrics["y_m"] - tx[1]).min()  # 2-D, from the true poses
    assert summary["min_distance_m"] == pytest.approx(planar)
    assert "min_distance" not in json.dumps(summary["env_stats"])
