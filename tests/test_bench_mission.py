"""The mission benchmark's figures (a few seconds of planar mission) and the seeker's stage timer."""

from __future__ import annotations

import pytest

from scenarios.bench_mission import run_mission_bench
from seeker.planner import base as planner_base
from seeker.planner.base import STAGES, StageTimes


def test_stage_times_are_exclusive_when_nested(monkeypatch):
    clock = iter([0.0, 1.0, 3.0, 6.0, 10.0, 11.0])  # outer in, inner in, inner out, outer out, ...
    monkeypatch.setattr(planner_base.time, "perf_counter", lambda: next(clock))
    t = StageTimes()
    with t.stage("local_plan"):
        with t.stage("belief"):
            pass
    with t.stage("follower"):
        pass
    assert t.samples_s["belief"] == [2.0]
    assert t.samples_s["local_plan"] == [1.0 + 3.0]  # 0 -> 1 and 3 -> 6, not the inner 1 -> 3
    assert t.totals_s()["follower"] == 1.0
    with pytest.raises(KeyError):
        with t.stage("no such stage"):
            pass


@pytest.mark.slow
def test_mission_bench_reports_every_figure():
    res = run_mission_bench(bases=("planar",), budget_s=4.0, runs=1)
    r = res["planar"]
    assert r["sim_time_s"] == pytest.approx(4.0, abs=0.06)
    assert r["n_steps"] == 80  # 20 Hz
    assert set(r["per_step_ms"]) == {"env", *STAGES}
    assert all(v >= 0 for v in r["per_step_ms"].values()) and r["per_step_ms"]["occupancy"] > 0
    assert r["replan_ms"]["n"] >= 1 and r["replan_ms"]["p95"] >= r["replan_ms"]["median"] > 0
    assert r["replan_cpu_ms"]["n"] == r["replan_ms"]["n"] and r["replan_cpu_ms"]["median"] > 0
    assert r["occupancy_ms_per_scan"]["n"] == 41  # lidar at 10 Hz, and the scan at reset
    assert r["status"] in ("reached", "not reached", "fallen")
    assert r["real_time_factor"] > 0 and r["physics_real_time_factor"] > 0
    assert r["loop_to_physics_ratio"] == pytest.approx(r["real_time_factor"] / r["physics_real_time_factor"])


@pytest.mark.slow
def test_mission_bench_medians_over_runs():
    """With several runs every figure is the median over them (numbers), or the common value."""
    res = run_mission_bench(bases=("planar",), budget_s=3.0, runs=3)
    r = res["planar"]
    assert res["runs"] == 3 and len(r["runs"]) == 3
    for key in ("real_time_factor", "physics_real_time_factor", "loop_to_physics_ratio"):
        assert r[key] == sorted(x[key] for x in r["runs"])[1]
    assert r["replan_ms"]["p95"] == sorted(x["replan_ms"]["p95"] for x in r["runs"])[1]
    assert r["per_step_ms"]["env"] == sorted(x["per_step_ms"]["env"] for x in r["runs"])[1]
    assert r["n_steps"] == 60 and r["status"] == r["runs"][0]["status"]  # the same in every run
    with pytest.raises(ValueError, match="runs must be >= 1"):
        run_mission_bench(bases=("planar",), budget_s=1.0, runs=0)
