"""Run one scenario: build the environment and the seeker, step until the budget, a fall or (when
asked) the source, and write a run folder.

A run folder holds ``config.yaml`` (the resolved scenario), ``metrics.parquet`` (the time series of
``scenarios.metrics.MetricsRecorder``), ``summary.json`` (``scenarios.summary.RunSummary``: its
``status`` a ``RunStatus``, its ``end_reason`` an ``EndReason``), and on request ``video.mp4`` and
``recording.rrd``. It is written into ``<out>.tmp`` under a lock and swapped into place at the end
(``scenarios.run_folder``), so a folder without the suffix is always complete; Ctrl-C, SIGTERM and
SIGHUP still produce one, with status "interrupted". The metrics are flushed every few seconds of
sim time, so even a killed run leaves its series so far in ``<out>.tmp``.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from pathlib import Path

import numpy as np

from scenarios.interrupts import caused_by_interrupt, signals_deferred, stop_signals_interrupt
from scenarios.loader import scenario_to_yaml
from scenarios.metrics import MetricsRecorder
from scenarios.run_folder import (
    MetricsStream,
    atomic_write,
    check_out_dir,
    folder_lock,
    fresh_tmp,
    swap_into_place,
    write_error_json,
)
from scenarios.schema import Scenario
from scenarios.summary import (
    AgentSummary,
    EndReason,
    MetricsSummary,
    RunSummary,
    plain,
    write_summary,
)
from seeker.agent import Seeker
from seeker.planner import VelocityLimits
from sim.env import EpisodeStatus, SeekingEnv
from sim.layout import Layout

# The env's episode ends as run end reasons (sim knows nothing of scenarios).
_ENV_ENDS = {EpisodeStatus.TIME_LIMIT: EndReason.budget, EpisodeStatus.FALLEN: EndReason.fallen,
             EpisodeStatus.PHYSICS_ERROR: EndReason.physics_error}

_FLUSH_PERIOD_S = 5.0  # metrics written to disk this often [s sim time]: a kill loses at most this


def derive_seeds(seed: int) -> dict[str, int]:
    """Independent child seeds of the scenario seed for the env, the SNR sensor and the agent."""
    children = np.random.SeedSequence(int(seed)).spawn(3)
    return {k: int(c.generate_state(1)[0]) for k, c in zip(("env", "sensor", "agent"), children, strict=True)}


def build(scenario: Scenario) -> tuple[SeekingEnv, Seeker, Layout, np.ndarray]:
    """(env, agent, layout, transmitter_m) for a scenario: ``sim.env.make_env`` with the radio
    sensor of ``sim.radio`` and a ``seeker.agent.Seeker``; nothing is stepped."""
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
    agent = Seeker(seeker_cfg, limits=VelocityLimits(**robot_cfg.limits.model_dump()), seed=seeds["agent"])
    return env, agent, layout, tx


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    video: bool = False,
    rerun: bool = False,
    progress: Callable[[float, float], None] | None = None,
    overwrite: bool = False,
) -> RunSummary:
    """Run ``scenario`` and write its run folder at ``out_dir``; returns its summary.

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
                progress: Callable[[float, float], None] | None) -> RunSummary:
    atomic_write(tmp / "config.yaml", scenario_to_yaml(scenario))
    wall0 = loop0 = time.perf_counter()
    end, error, interrupted = EndReason.error, None, False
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
            from scenarios.rerun_log import RerunLog

            rr_log = RerunLog(tmp / "recording.rrd", layout, tx, scenario.name)
        ts = env.reset()
        agent.reset(ts.observation)
        loop0 = time.perf_counter()
        _record(recorder, ts.observation, _step_numbers(agent))
        budget = mission.time_budget_s
        end = EndReason.budget
        while True:
            ts = env.step(agent.act(ts.observation))
            obs = ts.observation
            t = float(obs["time_s"])
            need_tel = rr_log is not None and rr_log.due(t) or video_rec is not None and video_rec.due(t)
            tel = agent.telemetry() if need_tel else None
            _record(recorder, obs, tel if tel is not None else _step_numbers(agent))
            stream.maybe_flush(recorder, t)
            if rr_log is not None:
                rr_log.step(obs, tel)
            if video_rec is not None:
                video_rec.step(obs, tel)
            if progress is not None:
                progress(t, budget)
            if ts.last():
                end = _ENV_ENDS[env.status]
                break
            if mission.stop_at_source and recorder.reached:
                end = EndReason.stop_at_source
                break
            if t >= budget - 1e-9:
                break
    except KeyboardInterrupt:
        end, interrupted = EndReason.interrupted, True
    except Exception as e:  # noqa: BLE001 - recorded in the run folder, then re-raised
        if caused_by_interrupt(e):
            end, interrupted = EndReason.interrupted, True
        else:
            end, error = EndReason.error, (e, traceback.format_exc())
    wall = (time.perf_counter() - wall0, time.perf_counter() - loop0)
    summary = None
    try:
        with signals_deferred():  # the folder is written whole; a signal meanwhile acts right after
            summary = _finish(scenario, tmp, end, wall, env, agent, (recorder, stream), (video_rec, rr_log), error)
    except KeyboardInterrupt:  # a Ctrl-C or SIGTERM that came while writing: the folder is complete, stop
        interrupted = True
    swap_into_place(tmp, out)
    if interrupted:
        raise KeyboardInterrupt
    if error is not None:
        raise error[0]
    return summary


def _step_numbers(agent: Seeker) -> dict:
    """The per-step numbers the metrics table needs, without the agent's belief queries."""
    return {"model_time_s": agent.model_time_s, "planner_time_s": agent.planner_time_s,
            "n_measurements": agent.n_measurements, "policy": agent.policy}


def _record(recorder: MetricsRecorder, obs: dict, tel: dict) -> None:
    recorder.record(float(obs["time_s"]), obs["pose_true"], float(obs["snr_db"]), bool(obs["snr_fresh"]), tel)


def _env_part(env: SeekingEnv) -> dict:
    """The ``RunSummary`` fields the environment fills: counters, status, events, contacts per obstacle."""
    stats = plain(env.stats)
    hits: dict[str, int] = {}
    for _, kind, info in env.events:
        if kind == "collision":
            hits[info["obstacle"]] = hits.get(info["obstacle"], 0) + 1
    return {
        # the env's 3-D closest approach duplicates min_distance_m (2-D, scenarios.metrics): one definition
        "env_stats": {k: v for k, v in stats.items() if k != "min_distance_to_transmitter_m"},
        "env_status": env.status,
        "recoveries": int(stats.get("recoveries", 0)),
        # resets, falls, recoveries and the end (collisions are counted in env_stats)
        "events": [{"time_s": t, "kind": kind, **plain(info)} for t, kind, info in env.events if kind != "collision"],
        "collisions_by_obstacle": dict(sorted(hits.items(), key=lambda kv: -kv[1])),
    }


def _finish(scenario: Scenario, tmp: Path, end: EndReason, wall: tuple[float, float], env: SeekingEnv | None, agent: Seeker | None,
            metrics, sinks, error) -> RunSummary:
    """Close the metrics stream and the sinks, write ``summary.json`` (and ``error.json``); a part
    that fails is named in ``notes``, the rest is still written."""
    recorder, stream = metrics
    notes = []
    stats = env.stats if env is not None else {}
    reached = bool(recorder is not None and recorder.reached)
    measured = MetricsSummary()
    if recorder is not None:
        try:
            stream.close(recorder)
            # every fall counts, the ones the robot got up from too (env.recovery)
            falls = max(int(stats.get("falls", 0)), int(end == EndReason.fallen))
            measured = recorder.summary(falls=falls, collisions=int(stats.get("collisions", 0)))
        except Exception as e:  # noqa: BLE001 - a partial run still gets its summary
            notes.append(f"metrics not written: {type(e).__name__}: {e}")
    for name, sink in zip(("video", "recording"), sinks, strict=True):
        if sink is not None:
            try:
                sink.close()
            except Exception as e:  # noqa: BLE001
                notes.append(f"{name} not written: {type(e).__name__}: {e}")
    n_meas = measured.n_measurements
    if n_meas is None and env is not None:
        n_meas = int(stats.get("snr_samples", 0))
    agent_part = None
    if agent is not None and agent.started:
        try:
            tel = agent.telemetry()
            agent_part = AgentSummary(model_time_s=tel["model_time_s"], planner_time_s=tel["planner_time_s"],
                                      counters=tel["counters"], model_stats=plain(tel["model_stats"]))
        except Exception as e:  # noqa: BLE001
            notes.append(f"agent telemetry failed: {type(e).__name__}: {e}")
    err_text = None
    if error is not None:
        exc, tb = error
        err_text = f"{type(exc).__name__}: {exc}"
        write_error_json(tmp, exc, tb)
    sim_time = float(env.time_s) if env is not None else 0.0
    summary = RunSummary(
        **(measured.model_dump() | {"n_measurements": n_meas}),
        status=end.status(reached),
        end_reason=end,
        reached=reached,
        scenario=scenario.name,
        model=scenario.seeker.model,
        planner=scenario.seeker.planner,
        seed=scenario.seed,
        base=scenario.robot.base,
        time_budget_s=scenario.mission.time_budget_s,
        sim_time_s=sim_time,
        wall_time_s=wall[0],
        loop_wall_time_s=wall[1],
        # sim seconds per wall second of the control loop (setup, map and imports excluded)
        real_time_factor=sim_time / wall[1] if wall[1] > 0 else None,
        agent=agent_part,
        error=err_text,
        notes=notes,
        **(_env_part(env) if env is not None else {}),
    )
    write_summary(tmp, summary)
    return summary
