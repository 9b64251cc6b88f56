"""Sionna RT backend (``radio.kind: sionna``): scene construction from the solids, agreement with the
project's solver where both are exact (line of sight), and the cached map the sensor reads.
Marked ``sionna``; skipped without the ``[sionna]`` extra (and Dr.Jit's LLVM on a CPU)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.layout import Layout, Wall
from sim.radio import RadioConfig, SnrSensor, TransmitterConfig, compute_snr_map, ground_truth_map
from sim.radio.bench import compare_with_sionna
from sim.radio.sionna_rt import build_scene, solid_surfaces

pytestmark = pytest.mark.sionna

try:
    import mitsuba  # noqa: F401
    import sionna.rt  # noqa: F401
except (ImportError, RuntimeError, OSError) as e:  # not installed, or Dr.Jit found no LLVM
    pytest.skip(f"sionna-rt unavailable: {e}", allow_module_level=True)


def _layout() -> Layout:
    # A 16 m x 10 m garage bay with one concrete wall (a door in it) across the middle.
    return Layout(
        name="sionna_small", footprint={"size_x_m": 16.0, "size_y_m": 10.0},
        walls=[Wall(start_m=(8.0, 0.3), end_m=(8.0, 9.7), thickness_m=0.25, openings=[{"center_m": 2.0, "width_m": 1.2}])],
    )


def _config(tmp_path, **sionna) -> RadioConfig:
    return RadioConfig(
        kind="sionna", transmitter=TransmitterConfig(position_m=(4.0, 6.0, 1.2), tx_power_dbm=20.0),
        map_resolution_m=0.5, bounce_rays=100_000, sionna={"samples_per_tx": 400_000, "max_depth": 3, **sionna},
        cache_dir=str(tmp_path / "cache"),
    )


def test_walls_are_single_surfaces_with_their_thickness_and_boxes_carry_half():
    layout = _layout()
    solids = {s.kind: s for s in layout.solids()}
    verts, faces, thickness = solid_surfaces(solids["wall"])
    assert faces.shape == (2, 3) and thickness == pytest.approx(0.25)
    # The surface is the wall's mid-plane: its vertices all lie on the wall's centre line x = 8.
    np.testing.assert_allclose(verts[:, 0], 8.0, atol=1e-9)
    car = Layout(cars=[{"center_m": (5.0, 5.0)}]).solids()[-1]
    verts, faces, thickness = solid_surfaces(car)
    assert car.kind == "car" and faces.shape == (12, 3) and thickness == pytest.approx(car.thickness_m / 2)
    scene = build_scene(layout, 2.4e9)
    assert set(scene.objects) == {s.name for s in layout.solids()}


def test_line_of_sight_agrees_with_the_project_solver(tmp_path):
    layout, cfg = _layout(), _config(tmp_path)
    ref = compute_snr_map(layout, cfg)
    ours = compute_snr_map(layout, cfg.model_copy(update={"kind": "raytrace"}))
    assert ref.info["backend"] == "sionna" and ref.shape == ours.shape
    xs, ys = ours.node_coordinates()
    gx, gy = np.meshgrid(xs, ys)
    # West of the wall, more than 1 m from the walls: the transmitter's own bay, all line of sight.
    near = (gx > 1.5) & (gx < 6.5) & (gy > 1.5) & (gy < 8.5)
    diff = (ours.snr_db - ref.snr_db)[near]
    assert np.median(np.abs(diff)) < 1.5, np.median(np.abs(diff))
    # Behind the wall both see the shadow: well below the transmitter's bay.
    behind = (gx > 10.0) & (gy > 5.0)
    assert np.nanmedian(ref.snr_db[behind]) < np.nanmedian(ref.snr_db[near]) - 10.0


def test_kind_sionna_is_cached_and_read_by_the_sensor(tmp_path):
    layout, cfg = _layout(), _config(tmp_path)
    m1 = ground_truth_map(layout, cfg)
    m2 = ground_truth_map(layout, cfg)
    np.testing.assert_array_equal(m1.snr_db, m2.snr_db)
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 1
    cfg = cfg.model_copy(update={"shadowing": cfg.shadowing.model_copy(update={"enabled": False}),
                                 "fading": cfg.fading.model_copy(update={"kind": "none"})})
    sensor = SnrSensor.from_layout(layout, cfg, seed=0)
    x, y = m1.node_coordinates()[0][4], m1.node_coordinates()[1][10]
    assert sensor.sample(np.array([x, y, 0.8]), 0.0) == pytest.approx(max(m1.snr_db[10, 4], cfg.receiver.snr_floor_db), abs=1e-6)


def test_comparison_figures(tmp_path):
    layout, cfg = _layout(), _config(tmp_path)
    res = compare_with_sionna({"small": (layout, cfg)}, str(tmp_path / "cmp.png"))
    for k in ("median_abs_db", "spearman", "nlos_median_abs_db", "los_median_abs_db", "sionna_map_s"):
        assert np.isfinite(res[f"sionna.small.{k}"]), k
    assert res["sionna.small.los_median_abs_db"] < 1.5
    assert res["sionna.small.spearman"] > 0.8
    assert (tmp_path / "cmp.png").stat().st_size > 10_000
