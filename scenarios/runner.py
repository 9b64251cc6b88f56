"""Run one scenario: build the environment and the seeker, step until the budget, a fall or (when
asked) the source, and write a run folder.

A run folder holds ``config.yaml`` (the resolved scenario), ``metrics.parquet`` (the time series of
``scenarios.metrics.MetricsRecorder``), ``summary.json``, and on request ``video.mp4`` and
``recording.rrd``. It is written into ``<out>.tmp`` under a lock and swapped into place at the end
(``scenarios.run_folder``), so a folder without the suffix is always complete; Ctrl-C, SIGTERM and
SIGHUP still produce one, with status "interrupted". The metrics are flushed every few seconds of
sim time, so even a killed run leaves its series so far in ``<out>.tmp``.

``summary.json`` ``status``: "reached" / "not reached" (the run ended normally and the robot did or
did not come within ``mission.goal_radius_m`` of the transmitter), "fallen", "physics_error",
"interrupted", "error"; ``end_reason`` says why it ended: "budget", "stop_at_source", "fallen",
"physics_error", "interrupted", "error".
"""

from __future__ import annotations

import json
import math
import os
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.interrupts import signals_deferred, stop_signals_interrupt
from scenarios.loader import scenario_to_yaml
from scenarios.run_folder import (
    DONE_STATUSES,  # noqa: F401 - re-exported: the CLI's exit status
    STATUS_ERROR,
    STATUS_INTERRUPTED,
    MetricsStream,
    check_out_dir,
    folder_lock,
    fresh_tmp,
    swap_into_place,
)
from scenarios.schema import Scenario

END_BUDGET = "budget"
END_SOURCE = "stop_at_source"

_FLUSH_PERIOD_S = 5.0  # metrics written to disk this often [s sim time]: a kill loses at most this


def derive_seeds(seed: int) -> dict[str, int]:
    """Independent child seeds of the scenario seed for the env, the SNR sensor and the agent."""
    children = np.random.SeedSequence(int(seed)).spawn(3)
    return {k: int(c.generate_state(1)[0]) for k, c in zip(("env", "sensor", "agent"), children, strict=True)}


def build(scenario: Scenario):
    """(env, agent, layout, transmitter_m) for a scenario: ``sim.env.make_env`` with the radio
    sensor of ``sim.radio`` and a ``seeker.agent.Seeker``; nothing is stepped."""
    from seeker.agent import Seeker
    from sim.env import EnvConfig, make_env
    from sim.radio import SnrSensor

    seeds = derive_seeds(scenario.seed)
    layout = scenario.resolved_layout()
    sensor = SnrSensor.from_layout(layout, scenario.radio, seed=seeds["sensor"], inside_policy="nan")
    tx = np.asarray(scenario.radio.transmitter.position_m, dtype=float)  # [3]
    # The mission budget is the episode length (one place to set it); the rest is the scenario's.
    env_cfg = EnvConfig.model_validate({**scenario.env.model_dump(), "time_limit_s": scenario.mission.time_budget_s})
    robot_cfg = scenario.robot.robot_config()
    env = make_env(layout, robot_cfg, env_cfg, scenario.start_pose(), seeds["env"], snr_sensor=sensor, transmitter_m=tx)
    # ... and the planner plans within the same budget (frontiers beyond the time left are not planned)
    seeker_cfg = scenario.seeker.model_copy(update={"planner_params": scenario.seeker.planner_params.model_copy(
        update={"time_budget_s": float(scenario.mission.time_budget_s)})})
    agent = Seeker(seeker_cfg, limits=robot_cfg.limits, seed=seeds["agent"])
    return env, agent, layout, tx


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)


def _json_default(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return repr(o)


def _clean_json(obj: Any) -> Any:
    """NaN and infinities become None so summary.json is strict JSON."""
    if isinstance(obj, dict):
        return {str(k): _clean_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean_json(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_error_run(out_dir: str | Path, error: BaseException, tb: str = "", extra: dict | None = None) -> Path:
    """A run folder for a run that failed: ``error.json`` and a summary with status "error".
    Replaces an earlier run there (a sweep's own folder); raises ``RunFolderError`` when the folder
    is locked by another writer or holds something that is not a run."""
    out = Path(out_dir)
    with folder_lock(out, "run"):
        check_out_dir(out, overwrite=True)
        tmp = fresh_tmp(out)
        err = {"type": type(error).__name__, "message": str(error), "traceback": tb}
        (tmp / "error.json").write_text(json.dumps(_clean_json(err), indent=2, default=_json_default))
        summary = {"status": STATUS_ERROR, "error": f"{type(error).__name__}: {error}", **(extra or {})}
        for k in ("scenario", "model", "planner", "seed", "base"):
            summary.setdefault(k, None)
        _atomic_write(tmp / "summary.json", json.dumps(_clean_json(summary), indent=2, default=_json_default))
        swap_into_place(tmp, out)
    return out


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    video: bool = False,
    rerun: bool = False,
    quiet: bool = False,
    progress: Callable[[float, float], None] | None = None,
    overwrite: bool = False,
) -> dict:
    """Run ``scenario`` and write its run folder at ``out_dir``; returns the summary dict.

    ``out_dir`` must not exist, be empty, or (with ``overwrite``) hold an earlier run; anything
    else, or another writer holding its lock, raises ``RunFolderError`` before anything is written.
    ``progress(sim_time_s, budget_s)`` is called every control step (a progress bar, or a test
    hook: raising ``KeyboardInterrupt`` there behaves as Ctrl-C, SIGTERM or SIGHUP: the folder is
    written with status "interrupted" and the interrupt re-raised). Other exceptions propagate
    after the partial folder is written with status "error" and ``error.json``.
    """
    out = Path(out_dir)
    with folder_lock(out, "run"), stop_signals_interrupt():
        check_out_dir(out, overwrite)
        return _run_locked(scenario, out, fresh_tmp(out), video, rerun, progress)


def _run_locked(scenario: Scenario, out: Path, tmp: Path, video: bool, rerun: bool,
                progress: Callable[[float, float], None] | None) -> dict:
    from scenarios.metrics import MetricsRecorder

    _atomic_write(tmp / "config.yaml", scenario_to_yaml(scenario))
    wall0 = loop0 = time.perf_counter()
    status, error, interrupted = STATUS_ERROR, None, False
    env = agent = recorder = stream = video_rec = rr_log = None
    try:
        env, agent, layout, tx = build(scenario)
        mission = scenario.mission
        recorder = MetricsRecorder(transmitter_m=tx, goal_radius_m=mission.goal_radius_m)
        stream = MetricsStream(tmp, period_s=_FLUSH_PERIOD_S)
        if video:
            from scenarios.video import RunVideo

            video_rec = RunVideo(env, tmp / "video.mp4", (scenario.seeker.snr_min_db, scenario.seeker.snr_max_db))
        if rerun:
            from scenarios.video import RerunLog

            rr_log = RerunLog(tmp / "recording.rrd", layout, tx, scenario.name)
        ts = env.reset()
        agent.reset(ts.observation)
        loop0 = time.perf_counter()
        _record(recorder, ts.observation, _light_telemetry(agent))
        budget = mission.time_budget_s
        status = END_BUDGET
        while True:
            obs = ts.observation
            action = agent.act(obs)
            ts = env.step(action)
            obs = ts.observation
            t = float(obs["time_s"])
            need_tel = rr_log is not None and rr_log.due(t) or video_rec is not None and video_rec.due(t)
            tel = agent.telemetry() if need_tel else None
            _record(recorder, obs, tel if tel is not None else _light_telemetry(agent))
            stream.maybe_flush(recorder, t)
            if rr_log is not None:
                rr_log.step(obs, tel)
            if video_rec is not None:
                video_rec.step(obs, tel)
            if progress is not None:
                progress(t, budget)
            if ts.last():
                status = END_BUDGET if env.status == "time_limit" else str(env.status)
                break
            if mission.stop_at_source and recorder.reached:
                status = END_SOURCE
                break
            if t >= budget - 1e-9:
                break
    except KeyboardInterrupt:
        status, interrupted = STATUS_INTERRUPTED, True
    except Exception as e:  # noqa: BLE001 - recorded in the run folder, then re-raised
        status, error = STATUS_ERROR, (e, traceback.format_exc())
    wall = (time.perf_counter() - wall0, time.perf_counter() - loop0)
    try:
        with signals_deferred():  # the folder is written whole; a signal meanwhile acts right after
            summary = _finish(scenario, tmp, status, wall, env, agent, (recorder, stream), video_rec, rr_log, error)
    except KeyboardInterrupt:  # a Ctrl-C or SIGTERM that came while writing: the folder is complete, stop
        interrupted = True
    swap_into_place(tmp, out)
    if interrupted:
        raise KeyboardInterrupt
    if error is not None:
        raise error[0]
    return summary


def _light_telemetry(agent) -> dict:
    """The per-step numbers the metrics table needs, without the agent's belief queries."""
    active = getattr(agent, "active", None)
    return {
        "model_time_s": getattr(agent, "model_time_s", float("nan")),
        "planner_time_s": getattr(agent, "planner_time_s", float("nan")),
        "n_measurements": getattr(agent, "counters", {}).get("snr_used", 0),
        "policy": active.policy if active is not None else "none",
    }


def _record(recorder, obs: dict, tel: dict) -> None:
    recorder.record(float(obs["time_s"]), obs["pose_true"], float(obs["snr_db"]), bool(obs["snr_fresh"]), tel)


def _finish(scenario, tmp: Path, end, wall, env, agent, metrics, video_rec, rr_log, error) -> dict:
    recorder, stream = metrics
    summary: dict[str, Any] = {}
    notes = []
    stats = dict(env.stats) if env is not None else {}
    reached = bool(recorder is not None and recorder.reached)
    if end in (END_BUDGET, END_SOURCE):
        status = "reached" if reached else "not reached"
    else:
        status = end  # fallen, physics_error, interrupted, error
    if recorder is not None:
        try:
            stream.close(recorder)
            # every fall counts, the ones the robot got up from too (env.recovery)
            falls = max(int(stats.get("falls", 0)), int(end == "fallen"))
            summary.update(recorder.summary(status if status in ("reached", "not reached", "fallen", "interrupted", "error") else None,
                                            falls=falls, collisions=int(stats.get("collisions", 0))))
            summary["recoveries"] = int(stats.get("recoveries", 0))
        except Exception as e:  # noqa: BLE001 - a partial run still gets its summary
            notes.append(f"metrics not written: {type(e).__name__}: {e}")
    for name, sink in (("video", video_rec), ("recording", rr_log)):
        if sink is not None:
            try:
                sink.close()
            except Exception as e:  # noqa: BLE001
                notes.append(f"{name} not written: {type(e).__name__}: {e}")
    sim_time = float(env.time_s) if env is not None else 0.0
    n_meas = summary.get("n_measurements")
    if n_meas is None and env is not None:
        n_meas = int(env.stats.get("snr_samples", 0))
    summary.update({
        "status": status,
        "end_reason": end,
        "reached": reached,
        "scenario": scenario.name,
        "model": scenario.seeker.model,
        "planner": scenario.seeker.planner,
        "seed": scenario.seed,
        "base": scenario.robot.base,
        "time_budget_s": scenario.mission.time_budget_s,
        "sim_time_s": sim_time,
        "wall_time_s": wall[0],
        "loop_wall_time_s": wall[1],
        # sim seconds per wall second of the control loop (setup, map and imports excluded)
        "real_time_factor": sim_time / wall[1] if wall[1] > 0 else None,
        "n_measurements": n_meas,
    })
    if env is not None:
        # the env's 3-D closest approach duplicates min_distance_m (2-D, scenarios.metrics): one definition
        summary["env_stats"] = {k: v for k, v in stats.items() if k != "min_distance_to_transmitter_m"}
        summary["env_status"] = env.status
        # resets, falls, recoveries and the end (collisions are counted in env_stats)
        summary["events"] = [{"time_s": t, "kind": kind, **info} for t, kind, info in env.events if kind != "collision"]
        hits: dict[str, int] = {}
        for _, kind, info in env.events:
            if kind == "collision":
                hits[info["obstacle"]] = hits.get(info["obstacle"], 0) + 1
        summary["collisions_by_obstacle"] = dict(sorted(hits.items(), key=lambda kv: -kv[1]))
    if agent is not None and getattr(agent, "world", None) is not None:
        try:
            tel = agent.telemetry()
            summary["agent"] = {k: tel[k] for k in ("model_time_s", "planner_time_s", "counters", "model_stats") if k in tel}
        except Exception as e:  # noqa: BLE001
            notes.append(f"agent telemetry failed: {type(e).__name__}: {e}")
    if error is not None:
        exc, tb = error
        summary["error"] = f"{type(exc).__name__}: {exc}"
        (tmp / "error.json").write_text(json.dumps({"type": type(exc).__name__, "message": str(exc), "traceback": tb}, indent=2))
    if notes:
        summary["notes"] = notes
    _atomic_write(tmp / "summary.json", json.dumps(_clean_json(summary), indent=2, default=_json_default))
    return summary


# ---- maps ------------------------------------------------------------------------------------


def scenario_snr_map(scenario: Scenario):
    """The scenario's ground-truth (noise-free) SNR map, from sim.radio's cache."""
    from sim.radio import ground_truth_map

    return ground_truth_map(scenario.resolved_layout(), scenario.radio)


def write_snr_map_png(scenario: Scenario, path: str | Path) -> Path:
    """``sim.radio.plot_snr_map`` of a scenario's ground-truth map (transmitter marked)."""
    from sim.radio import plot_snr_map

    m = scenario_snr_map(scenario)
    return plot_snr_map(m, scenario.resolved_layout(), path, scenario.radio.transmitter.position_m,
                        title=f"{scenario.name}: ground-truth SNR [dB]", floor_db=scenario.radio.receiver.snr_floor_db)


def scenario_snr_map_figure(config_yaml: str | Path):
    """(fig, ax) with a run's ground-truth SNR map and obstacles drawn, for trajectory overlays."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from scenarios.loader import load_scenario

    scenario = load_scenario(config_yaml)
    m = scenario_snr_map(scenario)
    floor = scenario.radio.receiver.snr_floor_db
    snr = np.maximum(m.snr_db, floor)
    xs, ys = m.node_coordinates()
    r = m.resolution_m
    extent = (xs[0] - r / 2, xs[-1] + r / 2, ys[0] - r / 2, ys[-1] + r / 2)
    fig, ax = plt.subplots(figsize=(10, max(3.0, 10 * (extent[3] - extent[2]) / (extent[1] - extent[0])) + 0.6))
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    im = ax.imshow(np.ma.masked_invalid(snr), origin="lower", extent=extent, cmap=cmap, interpolation="nearest")
    for s in scenario.resolved_layout().solids():
        if s.blocks_motion:
            ax.add_patch(Polygon(s.footprint_polygon(), closed=True, facecolor="white", edgecolor="0.7", linewidth=0.3))
    tx = scenario.radio.transmitter.position_m
    ax.plot([tx[0]], [tx[1]], marker="*", color="red", markersize=14, markeredgecolor="k")
    ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal")
    fig.colorbar(im, ax=ax, label="SNR [dB]", shrink=0.8)
    return fig, ax
