"""``seeker bench mission``: the whole closed loop (simulator + seeker) at the speed it runs.

garage_a with the factor-graph belief and the hierarchical planner, ``latency=zero`` (so the
decisions, hence the work, do not depend on the machine), for the legged and the planar base.
Every mission runs its whole budget (reaching the source does not stop it, so every run times the
same span). Per base it reports the loop's real-time factor, the replan wall times, the mean wall
time per 20 Hz control step of each stage (``env`` = ``env.step``; the seeker's stages from its own
timing record, ``Seeker.timer``), and the physics-only real-time factor of the same scene: the
same commands replayed into a fresh environment, measured in the same run, so the ratio of the
two holds on a loaded machine. The replans' process CPU time is reported next to their wall time:
other jobs on the machine inflate the wall time, much less the CPU time. A short untimed mission
per base runs first, so that compiling the numba kernels is not timed. The full bench runs
``RUNS`` missions per base, interleaved by base (a drift of the machine's speed hits both), and
reports each figure's median over them, with every run's figures under ``runs``.
"""

from __future__ import annotations

import time

import numpy as np

from scenarios.loader import load_scenario
from scenarios.metrics import MetricsRecorder
from scenarios.runner import build
from scenarios.summary import EndReason
from seeker.planner.base import STAGES
from sim.env import EpisodeStatus

SCENARIO = "garage_a"
BASES = ("legged", "planar")
OVERRIDES = ("seeker.model=fg", "seeker.planner=hierarchical", "seeker.planner_params.latency=zero")
BUDGET_S = 600.0
QUICK_BUDGET_S = 60.0
RUNS = 3  # the full bench's missions per base: its figures are their medians
WARMUP_S = 30.0  # an untimed mission per base first: the seeker's and the trot's numba kernels
# compile on their first call in a process (from the on-disk cache after a machine's first run)


def _percentiles_ms(samples_s: list[float]) -> dict:
    """{median, p95, n} of time samples, in ms (None when there are none)."""
    if not samples_s:
        return {"median": None, "p95": None, "n": 0}
    a = np.asarray(samples_s) * 1e3
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "n": len(a)}


def _closed_loop(base: str, budget_s: float) -> tuple[dict, list[np.ndarray]]:
    """One mission: (figures, the commands sent at each step)."""
    sc = load_scenario(SCENARIO, [*OVERRIDES, f"robot.base={base}", f"mission.time_budget_s={budget_s}"])
    env, agent, _, tx = build(sc)
    recorder = MetricsRecorder(transmitter_m=tx, goal_radius_m=sc.mission.goal_radius_m)
    ts = env.reset()
    agent.reset(ts.observation)
    t_start = float(ts.observation["time_s"])
    commands, replans_s, replans_cpu_s = [], [], []
    env_s, plans = 0.0, agent.counters["plans"]
    t0 = time.perf_counter()
    while True:
        cmd = agent.act(ts.observation)
        if agent.counters["plans"] != plans:
            plans = agent.counters["plans"]
            replans_s.append(agent.last_plan_wall_s)
            replans_cpu_s.append(agent.last_plan_cpu_s)
        commands.append(cmd)
        te = time.perf_counter()
        ts = env.step(cmd)
        env_s += time.perf_counter() - te
        obs = ts.observation
        recorder.record(float(obs["time_s"]), obs["pose_true"])
        if ts.last() or float(obs["time_s"]) >= budget_s - 1e-9:
            break
    wall_s = time.perf_counter() - t0
    sim_s = float(ts.observation["time_s"]) - t_start
    n = len(commands)
    stage_s = agent.timer.totals_s()
    status = (EndReason.fallen if env.status == EpisodeStatus.FALLEN else EndReason.budget).status(recorder.reached)
    out = {
        "sim_time_s": sim_s,
        "wall_s": wall_s,
        "n_steps": n,
        "real_time_factor": sim_s / wall_s,
        "replan_ms": _percentiles_ms(replans_s),
        "replan_cpu_ms": _percentiles_ms(replans_cpu_s),
        "roadmap_update_ms": _percentiles_ms(agent.timer.samples_s["roadmap"]),
        "occupancy_ms_per_scan": _percentiles_ms(agent.timer.samples_s["occupancy"]),
        "per_step_ms": {"env": env_s / n * 1e3, **{k: stage_s[k] / n * 1e3 for k in STAGES}},
        "status": status,
        "time_to_source_s": recorder.summary().time_to_source_s,
    }
    return out, commands


def _physics_only(base: str, budget_s: float, commands: list[np.ndarray]) -> float:
    """Real-time factor of the same scene stepped with the recorded commands, no seeker."""
    sc = load_scenario(SCENARIO, [*OVERRIDES, f"robot.base={base}", f"mission.time_budget_s={budget_s}"])
    env, _, _, _ = build(sc)
    ts = env.reset()
    t_start = float(ts.observation["time_s"])
    t0 = time.perf_counter()
    for cmd in commands:
        ts = env.step(cmd)
        if ts.last():
            break
    return (float(ts.observation["time_s"]) - t_start) / (time.perf_counter() - t0)


def _medians(runs: list[dict]) -> dict:
    """Per figure of the runs' dicts (nested alike): the median of the numbers, the value where
    every run has the same one, else every run's value in a list."""
    out = {}
    for key, first in runs[0].items():
        vals = [r[key] for r in runs]
        if isinstance(first, dict):
            out[key] = _medians(vals)
        elif all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
            out[key] = float(np.median(vals))
        else:
            out[key] = first if all(v == first for v in vals) else vals
    return out


def run_mission_bench(quick: bool = False, bases: tuple[str, ...] = BASES, budget_s: float | None = None,
                      runs: int | None = None) -> dict:
    """Figures per base (see the module docstring); ``quick``: one 60 s mission per base instead of
    ``RUNS`` of 600 s; ``budget_s`` and ``runs`` (>= 1) override either."""
    budget = budget_s if budget_s is not None else (QUICK_BUDGET_S if quick else BUDGET_S)
    n_runs = runs if runs is not None else (1 if quick else RUNS)
    if n_runs < 1:
        raise ValueError(f"runs must be >= 1, got {n_runs}")
    out: dict = {"scenario": SCENARIO, "budget_s": budget, "overrides": list(OVERRIDES), "runs": n_runs}
    for base in bases:
        _closed_loop(base, min(WARMUP_S, budget))
    per_base: dict[str, list[dict]] = {base: [] for base in bases}
    for _ in range(n_runs):
        for base in bases:
            res, commands = _closed_loop(base, budget)
            res["physics_real_time_factor"] = _physics_only(base, budget, commands)
            res["loop_to_physics_ratio"] = res["real_time_factor"] / res["physics_real_time_factor"]
            per_base[base].append(res)
    for base, results in per_base.items():
        out[base] = results[0] if n_runs == 1 else {**_medians(results), "runs": results}
    return out
