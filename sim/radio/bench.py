"""Radio benchmark: ground-truth map time (split by path type), one sensor sample time, and the
agreement of the project's maps with Sionna RT's (``compare_with_sionna``)."""

from __future__ import annotations

import math
import time

import numpy as np

from sim.layout import CarRow, Layout, Opening, OuterWalls, PillarGrid, Wall
from sim.radio.config import (
    DEFAULT_REFLECTION_ORDER,
    RadioConfig,
    ShadowingConfig,
    TransmitterConfig,
)
from sim.radio.field import compute_snr_map
from sim.radio.scene import RadioScene
from sim.radio.sensor import SnrSensor
from sim.radio.solver import NO_PATH_DB


def bench_layout(size_m: tuple[float, float] = (60.0, 40.0)) -> Layout:
    """A representative garage: pillar grid, two car rows along the long walls, a middle car row,
    an interior wall with a door and a ramp-side wall; scaled to ``size_m``."""
    sx, sy = float(size_m[0]), float(size_m[1])
    nx = max(1, int((sx - 6.0) // 8.0))
    ny = int((sy - 14.55) // 8.0) + 1 if sy >= 14.55 else 0  # pillar rows clear of the north car row
    n_cars = max(0, int((sx - 10.0) // 2.6))
    y_mid = 9.0 + 8.0 * ((ny - 1) // 2) + 4.0  # middle car row between two pillar rows
    mid_fits = ny >= 1 and y_mid + 2.25 < sy - 5.75
    walls = []
    if not mid_fits:
        y_mid = sy / 2
    if sy - 6.5 - (y_mid + 2.6) > 2.0:
        length = sy - 6.5 - (y_mid + 2.6)
        walls.append(Wall(start_m=(sx / 3, y_mid + 2.6), end_m=(sx / 3, sy - 6.5), openings=[Opening(center_m=0.4 * length, width_m=1.2)]))
    if y_mid - 2.6 - 6.0 > 1.0:
        walls.append(Wall(start_m=(sx * 0.75, 6.0), end_m=(sx * 0.75, y_mid - 2.6), thickness_m=0.3))
    return Layout(
        name="bench_garage",
        outer_walls=OuterWalls(openings={"south": [Opening(center_m=sx - 6.0, width_m=5.0)]}),
        footprint={"size_x_m": sx, "size_y_m": sy},
        pillars=[PillarGrid(origin_m=(7.0, 9.0), spacing_m=(8.0, 8.0), count=(nx, ny))] if ny else [],
        car_rows=[
            CarRow(start_m=(5.0, 3.0), count=n_cars, spacing_m=2.6, yaw_deg=90.0, skip=[3, 9]),
            CarRow(start_m=(5.0, sy - 3.0), count=n_cars, spacing_m=2.6, yaw_deg=90.0, skip=[5]),
            CarRow(start_m=(9.5, y_mid), count=max(0, n_cars - 4) if mid_fits else 0, spacing_m=2.6, yaw_deg=90.0, skip=[7, 8]),
        ],
        walls=walls,
    )


def run_radio_bench(size_m: tuple[float, float] = (60.0, 40.0), resolution_m: float = 0.25, seed: int = 0,
                    max_reflection_order: int = DEFAULT_REFLECTION_ORDER, quick: bool = False) -> dict:
    """Time the ground-truth map (no cache) with reflections up to ``max_reflection_order`` and a
    sensor sample (median, us); ``quick``: a 30 x 20 m garage at 0.5 m instead of ``size_m`` and
    ``resolution_m``.

    Returns ``map_s`` (wall), ``map_cpu_s`` (this process's CPU time), ``sample_us`` and the
    per-path-type split (``los_s``, ``reflection_s``, ``bounce_s``, ``diffraction_s``,
    ``reflected_diffraction_s``, ``inside_s``), with the grid size, number of solids and
    reflection paths."""
    if quick:
        size_m, resolution_m = (30.0, 20.0), 0.5
    layout = bench_layout(size_m)
    sx, sy = layout.footprint.size_x_m, layout.footprint.size_y_m
    config = RadioConfig(
        transmitter=TransmitterConfig(position_m=_free_point(layout, (sx * 0.55, sy * 0.3), 1.0)),
        map_resolution_m=resolution_m,
        shadowing=ShadowingConfig(seed=seed),
        max_reflection_order=max_reflection_order,
    )
    t0, c0 = time.perf_counter(), time.process_time()
    snr_map = compute_snr_map(layout, config)
    map_s, map_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    sensor = SnrSensor(snr_map, config, seed=seed, inside_policy="nan")
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(1.0, sx - 1.0, 5000), rng.uniform(1.0, sy - 1.0, 5000), np.full(5000, 0.8)])
    pts_list = [p for p in pts]  # numpy rows, as the environment passes them
    times = []
    clock = time.perf_counter_ns
    for i, p in enumerate(pts_list):
        t = clock()
        sensor.sample(p, 0.1 * i)
        times.append(clock() - t)
    tim = snr_map.info["timings_s"]
    finite = snr_map.snr_db[np.isfinite(snr_map.snr_db)]
    return {
        "map_s": map_s,
        "map_cpu_s": map_cpu_s,
        "max_reflection_order": config.max_reflection_order,
        "bounce_rays": config.bounce_rays,
        "bounce_s": tim["bounce_s"],
        "sample_us": float(np.median(times)) / 1e3,
        "sample_p99_us": float(np.percentile(times, 99)) / 1e3,
        "los_s": tim["los_s"],
        "reflection_s": tim["reflection_s"],
        "diffraction_s": tim["diffraction_s"],
        "reflected_diffraction_s": tim["reflected_diffraction_s"],
        "n_diffraction_paths": int(snr_map.info["n_diffraction_paths"]),
        "inside_s": tim["inside_s"],
        "grid_nodes": int(snr_map.snr_db.size),
        "grid_shape": list(snr_map.shape),
        "n_solids": len(layout.solids()),
        "n_reflection_paths": int(snr_map.info["n_reflection_paths"]),
        "snr_db_range": [float(finite.min()), float(finite.max())] if finite.size else [math.nan, math.nan],
        "size_m": [sx, sy],
        "resolution_m": resolution_m,
    }


def _free_point(layout: Layout, xy_m: tuple[float, float], z_m: float) -> tuple[float, float, float]:
    """The grid point nearest ``xy_m`` (0.5 m steps) that lies 0.5 m clear of every obstacle."""
    xs = np.arange(1.0, layout.footprint.size_x_m - 1.0, 0.5)
    ys = np.arange(1.0, layout.footprint.size_y_m - 1.0, 0.5)
    cand = sorted(((x, y) for x in xs for y in ys), key=lambda p: math.dist(p, xy_m))
    for x, y in cand:
        if layout.is_free(float(x), float(y), radius_m=0.5):
            return (float(x), float(y), z_m)
    raise ValueError(f"no free transmitter position in layout {layout.name!r}")


def compare_with_sionna(cases: dict[str, tuple[Layout, RadioConfig]], png_path: str | None = None) -> dict:
    """The project's map against Sionna RT's on each named (layout, config): median and 90th
    percentile |dB difference| and Spearman correlation over open nodes, split by line of sight of
    the transmitter, with both map times. Keys ``sionna.<name>.<figure>``; ``png_path``: the maps
    side by side with their difference. Raises ``RadioConfigError`` without the ``[sionna]`` extra."""
    from scipy.stats import spearmanr

    out: dict = {}
    rows = []
    for name, (layout, config) in cases.items():
        ours = compute_snr_map(layout, config.model_copy(update={"kind": "raytrace"}))
        ref = compute_snr_map(layout, config.model_copy(update={"kind": "sionna"}))
        los = _line_of_sight(layout, config, ours)
        # Nodes no Sionna ray reached carry no comparison (a sampling hole, not a value).
        reached = ref.gain_db_by_type["sionna"] > NO_PATH_DB
        open_ = ~ours.inside_solid & reached
        diff = ours.snr_db - ref.snr_db
        key = f"sionna.{name}"
        for part, mask in (("", open_), ("los_", open_ & los), ("nlos_", open_ & ~los)):
            a = np.abs(diff[mask])
            out[f"{key}.{part}median_abs_db"] = float(np.median(a)) if a.size else math.nan
            out[f"{key}.{part}p90_abs_db"] = float(np.percentile(a, 90)) if a.size else math.nan
            out[f"{key}.{part}median_db"] = float(np.median(diff[mask])) if a.size else math.nan
            out[f"{key}.{part}n_nodes"] = int(mask.sum())
        out[f"{key}.spearman"] = float(spearmanr(ours.snr_db[open_], ref.snr_db[open_])[0])
        out[f"{key}.nlos_spearman"] = float(spearmanr(ours.snr_db[open_ & ~los], ref.snr_db[open_ & ~los])[0])
        out[f"{key}.unreached_nodes"] = int((~ours.inside_solid & ~reached).sum())
        out[f"{key}.map_s"] = float(ours.info["timings_s"]["total_s"])
        out[f"{key}.sionna_map_s"] = float(ref.info["timings_s"]["total_s"])
        out[f"{key}.max_reflection_order"] = config.max_reflection_order
        out[f"{key}.sionna_max_depth"] = config.sionna.max_depth
        out[f"{key}.sionna_samples_per_tx"] = config.sionna.samples_per_tx
        rows.append((name, config, ours, ref, np.where(open_, diff, np.nan)))
    if png_path:
        _comparison_png(rows, png_path)
    return out


def _line_of_sight(layout: Layout, config: RadioConfig, snr_map) -> np.ndarray:
    """Nodes whose straight segment to the transmitter crosses no solid # [ny, nx] bool."""
    scene = RadioScene.from_layout(layout, config.transmitter.frequency_hz)
    xs, ys = snr_map.node_coordinates()
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, snr_map.height_m)])
    tx = np.broadcast_to(np.asarray(config.transmitter.position_m, dtype=float), pts.shape)
    _, crossed = scene.penetration_loss_db(tx, pts)
    return ~crossed.reshape(snr_map.shape)


def _comparison_png(rows, png_path: str) -> None:
    """One row per scenario: the project's SNR map, Sionna's, and their difference [dB]."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(18, 4.2 * len(rows)))
    FigureCanvasAgg(fig)
    for i, (name, config, ours, ref, diff) in enumerate(rows):
        xs, ys = ours.node_coordinates()
        extent = (xs[0], xs[-1], ys[0], ys[-1])
        floor = config.receiver.snr_floor_db
        vmax = float(np.nanmax(ours.snr_db))
        panels = ((ours.snr_db, f"{name}: project (order {config.max_reflection_order}) SNR [dB]", "viridis", (floor, vmax)),
                  (ref.snr_db, f"{name}: Sionna RT (depth {config.sionna.max_depth}) SNR [dB]", "viridis", (floor, vmax)),
                  (diff, f"{name}: project - Sionna [dB]", "RdBu_r", (-20.0, 20.0)))
        for j, (img, title, cmap, (lo, hi)) in enumerate(panels):
            ax = fig.add_subplot(len(rows), 3, 3 * i + j + 1)
            shown = np.maximum(img, floor) if j < 2 else img
            im = ax.imshow(np.ma.masked_invalid(shown), origin="lower", extent=extent, cmap=cmap, vmin=lo, vmax=hi, interpolation="nearest")
            tx = config.transmitter.position_m
            ax.plot([tx[0]], [tx[1]], marker="*", color="red", markersize=10, markeredgecolor="k")
            ax.set_title(title, fontsize=9)
            ax.set_aspect("equal")
            fig.colorbar(im, ax=ax, shrink=0.7)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
