"""Inference-time scaling benchmark (the paper's inference-time figure).

A trajectory-like measurement stream (a noisy lawnmower through a 60 x 40 m garage, one sample
every ~0.3 m, a smooth synthetic SNR field) is fed to each model. At each checkpoint
``n_measurements`` a 30 x 30 local roadmap (1 m spacing, random obstacles) is built around the
robot and timed planner queries are run: a planner query = ``predict_local`` with a fresh
hypothetical set of 10 points inside the roadmap (the factor graph keeps the covariance columns it
has solved for the current local graph, so later fresh sets on the same graph get cheaper; the
first query on each new graph is reported as ``fg_first_query_ms``). The factor graph runs twice
in the same process: series ``fg`` (backend native) and ``fg_gtsam`` (backend gtsam: ISAM2 and
gtsam elimination answer, so the figure shows what gtsam costs; its figures carry the
``fg_gtsam_`` prefix). The full GP is O(n^3) / O(n^2) memory, so it is only run up to
``max_gp_n`` measurements (recorded in the JSON as ``gp_cap``).

``python -m seeker.bench_inference [--quick] [--png out.png]`` prints the JSON.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from threadpoolctl import threadpool_limits

from seeker.belief import LocalRoadmap, SnrScale, make_model

AREA_M = (60.0, 40.0)
SOURCE_M = np.array([47.0, 31.0])


def _stream(n: int, rng: np.random.Generator):
    """Positions [n, 2] along a noisy lawnmower (lanes 2.5 m apart, ~0.3 m steps, repeated
    sweeps so the robot revisits old ground) and values [n] in model units."""
    lanes = np.arange(1.0, AREA_M[1] - 1.0, 2.5)
    way = []
    for k, y in enumerate(lanes):
        xs = (1.0, AREA_M[0] - 1.0) if k % 2 == 0 else (AREA_M[0] - 1.0, 1.0)
        way += [(xs[0], y), (xs[1], y)]
    way = np.array(way)
    seg = np.diff(way, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    step = 0.3
    s = np.arange(n) * step
    total = seg_len.sum()
    s = np.mod(s, total)
    # back and forth over the sweep so the path is continuous between repetitions
    lap = (np.arange(n) * step // total).astype(int)
    s = np.where(lap % 2 == 0, s, total - s)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    pos = way[k] + seg[k] * ((s - cum[k]) / seg_len[k])[:, None]
    pos = pos + np.cumsum(rng.normal(0, 0.02, (n, 2)), axis=0).clip(-0.6, 0.6)
    pos = np.clip(pos, 0.0, np.array(AREA_M))
    d = np.linalg.norm(pos - SOURCE_M, axis=1)
    snr_db = 35.0 - 20.0 * np.log10(1.0 + d) + 3.0 * np.sin(pos[:, 0] / 4.0) * np.cos(pos[:, 1] / 5.0)
    snr_db = snr_db + rng.normal(0.0, 1.0, n)
    return pos, SnrScale().to_model(snr_db)


def _roadmap(center: np.ndarray, rng: np.random.Generator, size: int = 30, spacing_m: float = 1.0):
    ys, xs = np.mgrid[0:size, 0:size]
    pos = np.stack([xs.ravel(), ys.ravel()], 1) * spacing_m + center - spacing_m * (size - 1) / 2
    idx = np.arange(size * size).reshape(size, size)
    edges = np.concatenate(
        [np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1), np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1)]
    )
    p_occ = np.where(rng.uniform(size=size * size) < 0.1, rng.uniform(0.5, 1.0, size * size), 0.0)
    return LocalRoadmap(pos, p_occ, edges, center_m=np.asarray(center, float), shape=(size, size))


def _hyp_sets(rm: LocalRoadmap, k: int, rng: np.random.Generator, h: int = 10):
    lo, hi = rm.positions_m.min(0), rm.positions_m.max(0)
    return [(rng.uniform(lo, hi, (h, 2)), rng.uniform(0, 1, h)) for _ in range(k)]


def _time_queries(model, sets) -> np.ndarray:
    out = []
    for hyp, val in sets:
        t0 = time.perf_counter()
        model.predict_local(hyp, val)
        out.append(time.perf_counter() - t0)
    return np.array(out) * 1e3


def _record(name: str, n: int, ms: np.ndarray) -> dict:
    return {
        "model": name,
        "n_measurements": int(n),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "mean_ms": float(np.mean(ms)),
        "std_ms": float(np.std(ms)),
        "n_queries": len(ms),
        "raw_ms": [float(x) for x in ms],
    }


FG_SERIES = {"fg": "native", "fg_gtsam": "gtsam"}  # series name -> FactorGraphConfig.backend
TARGET_KEYS = ("global_update_p95_ms", "global_update_median_ms", "global_update_max_ms", "local_build_ms",
               "local_build_ms_at_max_n", "local_build_ms_per_n", "cache_hit_us")


def _fg_series(name: str, n_values, pos, vals, rng, n_queries: int, records: list) -> tuple[dict, tuple]:
    """Feed the stream into a factor graph with backend ``FG_SERIES[name]``, timing every update,
    the local builds after the last 5 measurements before each checkpoint and the planner queries
    at it (appended to ``records``). Returns (summary figures, (model, last roadmap))."""
    fg = make_model("fg", backend=FG_SERIES[name])
    upd = np.zeros(max(n_values))
    done = 0
    builds, hits = [], []  # per checkpoint
    hit_raw: dict[str, list[float]] = {}
    own = []
    for n in n_values:
        # The last few measurements before each checkpoint are each followed by a new local
        # roadmap (as in operation: a measurement, then a replan), and those builds are timed.
        n_build = min(5, n - done)
        b_ms = []
        for i in range(done, n):
            t0 = time.perf_counter()
            fg.add_measurement(pos[i], vals[i], float(i))
            upd[i] = time.perf_counter() - t0
            if i >= n - n_build:
                rm = _roadmap(pos[i], rng)
                t0 = time.perf_counter()
                fg.set_local_roadmap(rm)
                b_ms.append((time.perf_counter() - t0) * 1e3)
        done = n
        builds.append(float(np.median(b_ms)))
        sets = _hyp_sets(rm, n_queries, rng)
        rec = _record(name, n, _time_queries(fg, sets))
        # the very first query on the new graph solves all its covariance columns
        rec["first_query_ms"] = rec["raw_ms"][0]
        own.append(rec)
        hit = _time_queries(fg, sets)  # the same sets again: cache lookups
        hits.append(float(np.median(hit)) * 1e3)
        hit_raw[str(n)] = [float(x) for x in hit]
    records.extend(own)
    last = upd[max(0, max(n_values) - 1000) : max(n_values)] * 1e3
    summary = {
        "global_update_p95_ms": float(np.percentile(last, 95)),
        "global_update_median_ms": float(np.median(last)),
        "global_update_max_ms": float(np.max(last)),
        "local_build_ms": float(np.median(builds)),  # median over checkpoints of medians of 5
        "local_build_ms_at_max_n": builds[-1],
        "first_query_ms": float(np.median([r["first_query_ms"] for r in own])),
        "local_build_ms_per_n": dict(zip(map(str, n_values), builds, strict=True)),
        "cache_hit_us": float(np.median(hits)),
        "cache_hit_raw_ms": hit_raw,
        "n_nodes": fg.stats.n_nodes,
    }
    return summary, (fg, rm)


def run_inference_bench(
    n_values=(100, 500, 1000, 2000, 5000, 10000, 20000),
    models=("fg", "fg_gtsam", "gp", "gp_limited"),
    seed: int = 0,
    max_gp_n: int = 5000,
    n_queries: int = 60,
    n_queries_gp: int = 5,
    n_queries_gtsam: int = 5,
    quick: bool = False,
    out_png: str | None = None,
) -> dict:
    """Time planner queries against the number of measurements for each model.

    Returns a JSON-able dict: ``records`` (one per model and n: median_ms, p95_ms, ...),
    ``cache_hit_us``, ``local_build_ms``, ``global_update_p95_ms`` (FG, over the last 1000
    updates before the largest n; the same figures prefixed ``fg_gtsam_`` for the gtsam backend,
    timed with ``n_queries_gtsam`` queries), ``fg_flatness`` (median at max n / median at 1000; also
    ``fg_flatness_interleaved``, the same with the two sizes' queries interleaved in time),
    ``fg_vs_gp_speedup_at_5000`` and ``gp_cap``. ``quick`` shrinks everything for CI.
    """
    # Single-threaded BLAS: on a shared 2-core machine OpenBLAS threads contend and small
    # factorizations get ~40x slower; one thread is also what a robot's planner thread gets.
    with threadpool_limits(limits=1):
        return _run(n_values, models, seed, max_gp_n, n_queries, n_queries_gp, n_queries_gtsam, quick, out_png)


def _run(n_values, models, seed, max_gp_n, n_queries, n_queries_gp, n_queries_gtsam, quick, out_png) -> dict:
    if quick:
        n_values = tuple(n for n in n_values if n <= 2000) or (100, 500)
        max_gp_n = min(max_gp_n, 1000)
        n_queries, n_queries_gp, n_queries_gtsam = 10, 3, 3
    n_values = tuple(sorted(int(n) for n in n_values))
    rng = np.random.default_rng(seed)
    pos, vals = _stream(max(n_values), rng)
    records: list[dict] = []
    out: dict = {"n_values": list(n_values), "models": list(models), "seed": seed, "gp_cap": max_gp_n,
                 "notes": (f"full GP run only up to {max_gp_n} measurements (O(n^3) time, O(n^2) memory; "
                           "20k points need a 3.2 GB kernel matrix); timings on a shared, loaded machine")}
    fg_models = {}
    for name in FG_SERIES:
        if name in models:
            q = n_queries if name == "fg" else n_queries_gtsam
            summary, fg_models[name] = _fg_series(name, n_values, pos, vals, rng, q, records)
            # the scaling study's targets keep their plain names for fg; everything else is prefixed
            out.update({k if name == "fg" and k in TARGET_KEYS else f"{name}_{k}": v for k, v in summary.items()})
    if "fg" in fg_models:
        fg, rm = fg_models["fg"]
        by_n = {r["n_measurements"]: r["median_ms"] for r in records if r["model"] == "fg"}
        if 1000 in by_n and max(by_n) > 1000:
            out["fg_flatness"] = by_n[max(by_n)] / by_n[1000]
            # The same ratio with the two models' queries interleaved in time, so that load
            # drift on a shared machine does not masquerade as scaling.
            small = make_model("fg")
            small.add_measurements(pos[:1000], vals[:1000])
            rm_small = _roadmap(pos[999], rng)
            small.set_local_roadmap(rm_small)
            a, b = [], []
            for _ in range(10):
                a.append(_time_queries(small, _hyp_sets(rm_small, 6, rng)))
                b.append(_time_queries(fg, _hyp_sets(rm, 6, rng)))
            out["fg_flatness_interleaved"] = float(np.median(np.concatenate(b)) / np.median(np.concatenate(a)))
    for name in ("gp", "gp_limited"):
        if name not in models:
            continue
        for n in n_values:
            if name == "gp" and n > max_gp_n:
                continue
            gp = make_model(name)
            gp.add_measurements(pos[:n], vals[:n])
            rm = _roadmap(pos[n - 1], rng)
            gp.set_local_roadmap(rm)
            k = n_queries_gp if name == "gp" else n_queries
            rec = _record(name, n, _time_queries(gp, _hyp_sets(rm, k, rng)))
            if name == "gp":
                t0 = time.perf_counter()
                gp.add_measurement(pos[n - 1] + 1.0, 0.5, 0.0)  # one incremental row extension
                rec["update_ms"] = (time.perf_counter() - t0) * 1e3
            records.append(rec)
    out["records"] = records
    med = {(r["model"], r["n_measurements"]): r["median_ms"] for r in records}
    if ("fg", 5000) in med and ("gp", 5000) in med:
        out["fg_vs_gp_speedup_at_5000"] = med[("gp", 5000)] / med[("fg", 5000)]
    if out_png:
        _plot(records, out.get("fg_cache_hit_raw_ms", {}), out_png)
    return out


def plot_inference_bench(result: dict, png_path: str) -> None:
    """The paper's scaling figure (query time against measurements per model) of a
    ``run_inference_bench`` result, written to ``png_path``."""
    _plot(result["records"], result.get("fg_cache_hit_raw_ms", {}), png_path)


def _plot(records: list[dict], hit_raw: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {"fg": "Factor graph", "fg_gtsam": "Factor graph (gtsam)", "gp": "Gaussian process", "gp_limited": "GP (limited)"}
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for name in labels:
        rs = [r for r in records if r["model"] == name]
        if not rs:
            continue
        n = np.array([r["n_measurements"] for r in rs])
        mean = np.array([r["mean_ms"] for r in rs])
        std = np.array([r["std_ms"] for r in rs])
        # log axis: clip the lower bar above zero
        ax1.errorbar(n, mean, yerr=[np.minimum(std, 0.9 * mean), std], marker="o", capsize=3, label=labels[name])
        xs = np.concatenate([[r["n_measurements"]] * len(r["raw_ms"]) for r in rs])
        ys = np.concatenate([r["raw_ms"] for r in rs])
        ax2.scatter(xs, ys, s=6, alpha=0.5, label=labels[name])
    if hit_raw:
        xs = np.concatenate([[int(k)] * len(v) for k, v in hit_raw.items()])
        ax2.scatter(xs, np.concatenate(list(hit_raw.values())), s=6, alpha=0.5, marker="x", label="Factor graph (cache hit)")
    for ax, title in ((ax1, "binned mean +- std"), (ax2, "raw planner queries")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("number of measurements")
        ax.set_ylabel("inference time per planner query [ms]")
        ax.set_title(title)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--png", default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--raw", action="store_true", help="keep raw per-query times in the JSON")
    args = ap.parse_args(argv)
    res = run_inference_bench(seed=args.seed, quick=args.quick, out_png=args.png)
    if not args.raw:
        for r in res["records"]:
            r.pop("raw_ms")
        res.pop("fg_cache_hit_raw_ms", None)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
