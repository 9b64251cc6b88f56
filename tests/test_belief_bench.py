"""The inference benchmark runs end to end and reports what it promises (no timing asserts)."""

from __future__ import annotations

import json

from seeker.bench_inference import run_inference_bench


def test_bench_tiny_run_reports_all_models(tmp_path):
    png = tmp_path / "inference.png"
    res = run_inference_bench(n_values=(60, 200), seed=1, max_gp_n=60, n_queries=3, n_queries_gp=2, out_png=str(png))
    json.dumps(res)  # JSON-able
    keys = {(r["model"], r["n_measurements"]) for r in res["records"]}
    assert keys == {("fg", 60), ("fg", 200), ("fg_gtsam", 60), ("fg_gtsam", 200), ("gp", 60), ("gp_limited", 60), ("gp_limited", 200)}
    assert res["gp_cap"] == 60 and "full GP run only up to 60" in res["notes"]
    for k in ("cache_hit_us", "local_build_ms", "global_update_p95_ms", "fg_gtsam_local_build_ms", "fg_gtsam_global_update_p95_ms"):
        assert res[k] > 0
    assert all(r["median_ms"] > 0 and r["p95_ms"] >= r["median_ms"] for r in res["records"])
    assert png.stat().st_size > 10_000
