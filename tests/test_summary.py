"""summary.json: the typed model writes strict JSON, reads back what it wrote and what earlier
releases wrote, and names the file when it cannot."""

from __future__ import annotations

import json

import pytest

from scenarios.summary import (
    DONE_STATUSES,
    MISSION_STATUSES,
    EndReason,
    RunStatus,
    RunSummary,
    SummaryError,
    read_summary,
    write_summary,
)

# A finished run's summary.json as the first release wrote it (a garage_a sweep run, lists trimmed).
OLD_FINISHED = {
    "status": "reached", "max_snr_db": 72.63246211669785, "cumulative_snr": 106851.94858458347,
    "time_to_source_s": 302.45000000071605, "min_distance_m": 1.989944621305735, "final_distance_m": 1.989944621305735,
    "duration_s": 302.45000000071605, "n_steps": 6050, "n_measurements": 3026, "falls": 0, "collisions": 2,
    "goal_radius_m": 2.0, "recoveries": 0, "end_reason": "stop_at_source", "reached": True, "scenario": "garage_a",
    "model": "fg", "planner": "hierarchical", "seed": 7, "base": "legged", "time_budget_s": 600.0,
    "sim_time_s": 302.45000000071605, "wall_time_s": 19.07230834999973, "loop_wall_time_s": 18.8222958260003,
    "real_time_factor": 16.06870930074985,
    "env_stats": {"steps": 6049, "clipped_actions": 0, "collisions": 2, "distance_travelled_m": 212.4776708757756},
    "env_status": "running",
    "events": [{"time_s": 0.0, "kind": "reset", "episode": 1, "start_pose": [6.0, 8.5, 0.0]}],
    "collisions_by_obstacle": {"pillar_0_1_0": 1, "wall_3_1": 1},
    "agent": {"model_time_s": 0.17, "planner_time_s": 9.21, "counters": {"snr_used": 3026, "plans": 378},
              "model_stats": {"n_measurements": 3026, "predict_time_s": 3.11}},
}
# A sweep's error run as the first release wrote it: the run spec's out_dir, video and rerun included.
OLD_ERROR = {
    "status": "error", "error": "ValueError: boom", "run_id": "open_room__gp__default__s1", "scenario": "open_room",
    "model": "gp", "planner": None, "seed": 1, "base": None, "overrides": ["mission.time_budget_s=5"],
    "out_dir": "/tmp/x/runs/open_room__gp__default__s1", "video": False, "rerun": False,
}


def _strict(text: str):
    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("old", [OLD_FINISHED, OLD_ERROR])
def test_summaries_of_earlier_releases_load(tmp_path, old):
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(old, indent=2))
    s = read_summary(path)
    assert s.status == old["status"] and s.scenario == old["scenario"] and s.seed == old["seed"]
    rewritten = _strict(s.model_dump_json())
    for key, value in old.items():
        if key not in ("out_dir", "video", "rerun"):  # the run spec an error run once carried
            assert rewritten[key] == value, key


def test_written_summary_is_strict_json_and_reads_back(tmp_path):
    s = RunSummary(status=RunStatus.not_reached, end_reason=EndReason.budget, max_snr_db=float("nan"),
                   real_time_factor=float("inf"), cumulative_snr=12.5, env_stats={"steps": 3}, notes=["video not written"])
    path = write_summary(tmp_path, s)
    data = _strict(path.read_text())
    assert data["max_snr_db"] is None and data["real_time_factor"] is None and data["status"] == "not reached"
    assert data["env_stats"] == {"steps": 3} and not (tmp_path / "summary.json.part").exists()
    back = read_summary(path)
    assert back.cumulative_snr == 12.5 and back.status is RunStatus.not_reached and back.notes == ["video not written"]
    assert back.max_snr_db is None


@pytest.mark.parametrize(("text", "why"), [
    ('{"status": "lost"}', "status"),
    ('{"max_snr_db": 3.0}', "status"),
    ('{"status": "reached", "speed": 1}', "speed"),
    ('[1, 2]', "not a mapping"),
    ('{"status": ', "unreadable"),
])
def test_a_bad_summary_names_the_file_and_the_field(tmp_path, text, why):
    path = tmp_path / "run" / "summary.json"
    path.parent.mkdir()
    path.write_text(text)
    with pytest.raises(SummaryError) as err:
        read_summary(path)
    assert str(path) in str(err.value) and why in str(err.value)


def test_end_reasons_map_onto_run_statuses():
    assert EndReason.budget.status(reached=True) is RunStatus.reached
    assert EndReason.stop_at_source.status(reached=True) is RunStatus.reached
    assert EndReason.budget.status(reached=False) is RunStatus.not_reached
    for end in (EndReason.fallen, EndReason.physics_error, EndReason.interrupted, EndReason.error):
        assert end.status(reached=True).value == end.value  # a fall counts even next to the source
    assert set(MISSION_STATUSES) < set(DONE_STATUSES) and RunStatus.error not in DONE_STATUSES


def test_every_summary_field_is_documented():
    undocumented = [name for name, f in RunSummary.model_fields.items() if not f.description]
    assert undocumented == []
