"""Shadowing statistics, SNR maps (cache, files, bilinear), the SNR sensor and the map figure."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator
from scipy.stats import binomtest

from sim.layout import Layout, PillarGrid
from sim.radio import (
    FadingConfig,
    InsideSolidError,
    PathSolver,
    RadioConfig,
    RadioConfigError,
    RadioScene,
    ReceiverConfig,
    ShadowingConfig,
    SnrField,
    SnrMap,
    SnrSensor,
    TransmitterConfig,
    compute_snr_map,
    ground_truth_map,
    load_snr_map_file,
    map_cache_key,
    plot_snr_map,
    shadowing_grid,
)
from sim.radio.bench import run_radio_bench


def _layout():
    return Layout(
        footprint={"size_x_m": 16.0, "size_y_m": 10.0},
        pillars=[PillarGrid(origin_m=(8.0, 5.0), spacing_m=(5.0, 5.0), count=(1, 1), size_m=1.0)],
    )


def _config(tmp_path, **kw):
    base = {"transmitter": TransmitterConfig(position_m=(3.0, 5.0, 1.0)), "map_resolution_m": 0.5, "cache_dir": str(tmp_path / "cache")}
    base.update(kw)
    return RadioConfig(**base)


# ---- shadowing -----------------------------------------------------------------------------


def test_shadowing_std_and_correlation_match_config():
    cfg = ShadowingConfig(sigma_db=6.0, decorrelation_m=2.0)
    res, lag = 0.25, 8  # lag * res = decorrelation distance
    fields = [shadowing_grid(cfg, (160, 160), res, seed=s) for s in range(12)]
    f = np.stack(fields)  # [12, 160, 160]
    std = math.sqrt(np.mean(f**2))  # the mean is known (0): no bias from removing it
    assert std == pytest.approx(6.0, rel=0.06)
    cx = np.mean(f[:, :, :-lag] * f[:, :, lag:]) / std**2
    cy = np.mean(f[:, :-lag, :] * f[:, lag:, :]) / std**2
    cd = np.mean(f[:, :-lag, :-lag] * f[:, lag:, lag:]) / std**2  # diagonal lag: d = 8 sqrt(2) cells
    assert cx == pytest.approx(math.exp(-1), abs=0.06)
    assert cy == pytest.approx(math.exp(-1), abs=0.06)
    assert cd == pytest.approx(math.exp(-math.sqrt(2)), abs=0.06)
    # Same seed, same field; another seed, another field.
    np.testing.assert_array_equal(shadowing_grid(cfg, (20, 30), res), shadowing_grid(cfg, (20, 30), res))
    assert not np.allclose(shadowing_grid(cfg, (20, 30), res, seed=1), shadowing_grid(cfg, (20, 30), res, seed=2))


# ---- maps ------------------------------------------------------------------------------------


def test_ground_truth_map_matches_point_solver_and_flags_solids(tmp_path):
    layout, cfg = _layout(), _config(tmp_path)
    m = compute_snr_map(layout, cfg)
    xs, ys = m.node_coordinates()
    assert m.shape == (20, 32) and xs[0] == 0.25 and ys[0] == 0.25
    # Nodes inside the pillar (7.5..8.5, 4.5..5.5) and the outer walls are flagged and NaN.
    ix, iy = int(np.argmin(abs(xs - 8.25))), int(np.argmin(abs(ys - 4.75)))
    assert m.inside_solid[iy, ix] and np.isnan(m.snr_db[iy, ix])
    assert m.inside_solid[0].all() and np.isnan(m.snr_db[0]).all()  # y = 0.25 is inside the 0.3 m south wall
    assert np.isfinite(m.snr_db[~m.inside_solid]).all()
    # Independent evaluation of a few nodes with the point solver at the antenna height.
    scene = RadioScene.from_layout(layout, cfg.transmitter.frequency_hz)
    pts = np.array([[xs[3], ys[5], 0.8], [xs[25], ys[10], 0.8], [xs[17], ys[12], 0.8]])
    p = PathSolver()(scene, cfg.transmitter, cfg.receiver, pts, diffraction=cfg.diffraction, reflected_diffraction=cfg.reflected_diffraction,
                     max_order=cfg.max_reflection_order, n_rays=cfg.bounce_rays, grid_resolution_m=cfg.map_resolution_m)
    np.testing.assert_allclose([m.snr_db[5, 3], m.snr_db[10, 25], m.snr_db[12, 17]], p.snr_db, atol=1e-6)


def test_map_is_cached_and_keyed_by_geometry_and_config(tmp_path):
    layout, cfg = _layout(), _config(tmp_path)
    m1 = ground_truth_map(layout, cfg)
    files = list((tmp_path / "cache").glob("*.npz"))
    assert len(files) == 1
    m2 = ground_truth_map(layout, cfg)
    np.testing.assert_array_equal(m1.snr_db, m2.snr_db)
    np.testing.assert_array_equal(m1.inside_solid, m2.inside_solid)
    # Sensor-only settings do not change the key; geometry and propagation settings do.
    assert map_cache_key(layout, cfg) == map_cache_key(layout, cfg.model_copy(update={"fading": FadingConfig(sigma_db=3.0)}))
    other = Layout(footprint={"size_x_m": 16.0, "size_y_m": 10.0})
    assert map_cache_key(other, cfg) != map_cache_key(layout, cfg)
    assert map_cache_key(layout, cfg.model_copy(update={"reflection": False})) != map_cache_key(layout, cfg)
    moved = cfg.model_copy(update={"transmitter": TransmitterConfig(position_m=(4.0, 5.0, 1.0))})
    assert map_cache_key(layout, moved) != map_cache_key(layout, cfg)


def test_bilinear_matches_scipy_regular_grid_interpolator(tmp_path):
    rng = np.random.default_rng(1)
    snr = rng.normal(10.0, 8.0, (13, 21))
    m = SnrMap(snr, np.zeros_like(snr, dtype=bool), (2.0, -1.0), 0.4)
    xs, ys = m.node_coordinates()
    ref = RegularGridInterpolator((ys, xs), snr, method="linear")
    q = np.column_stack([rng.uniform(xs[0], xs[-1], 500), rng.uniform(ys[0], ys[-1], 500)])
    got, inside = m.interpolate(q)
    assert not inside.any()
    np.testing.assert_allclose(got, ref(q[:, ::-1]), atol=1e-12)
    # The NPZ and CSV file sources give the same interpolant; the sensor (no noise) too.
    np.savez(tmp_path / "survey.npz", snr_db=snr, origin_m=np.array([2.0, -1.0]), resolution_m=0.4)
    gx, gy = np.meshgrid(xs, ys)
    rows = np.column_stack([gx.ravel(), gy.ravel(), snr.ravel()])
    rng.shuffle(rows)
    np.savetxt(tmp_path / "survey.csv", rows, delimiter=",", header="x_m,y_m,snr_db", comments="", fmt="%.17g")
    for name in ("survey.npz", "survey.csv"):
        f = load_snr_map_file(tmp_path / name)
        np.testing.assert_allclose(f.interpolate(q)[0], ref(q[:, ::-1]), atol=1e-9)
    quiet = RadioConfig(kind="map_file", map_file=str(tmp_path / "survey.csv"), shadowing=ShadowingConfig(enabled=False),
                        fading=FadingConfig(kind="none"), receiver=ReceiverConfig(snr_floor_db=-100.0))
    sensor = SnrSensor(ground_truth_map(_layout(), quiet), quiet)
    np.testing.assert_allclose([sensor.sample(p, 0.0) for p in q[:50]], ref(q[:50, ::-1]), atol=1e-9)


def test_map_file_errors(tmp_path):
    with pytest.raises(RadioConfigError, match="does not exist"):
        load_snr_map_file(tmp_path / "nope.npz")
    (tmp_path / "bad.csv").write_text("x,y,snr\n0,0,1\n")
    with pytest.raises(RadioConfigError, match="header"):
        load_snr_map_file(tmp_path / "bad.csv")
    (tmp_path / "holes.csv").write_text("x_m,y_m,snr_db\n0,0,1\n1,0,2\n0,1,3\n")
    with pytest.raises(RadioConfigError, match="3 rows"):
        load_snr_map_file(tmp_path / "holes.csv")
    np.savez(tmp_path / "partial.npz", snr_db=np.zeros((3, 3)))
    with pytest.raises(RadioConfigError, match="origin_m"):
        load_snr_map_file(tmp_path / "partial.npz")
    with pytest.raises(RadioConfigError, match="map_file is not set"):
        ground_truth_map(_layout(), RadioConfig(kind="map_file"))


def test_snr_field_point_api(tmp_path):
    layout, cfg = _layout(), _config(tmp_path)
    exact = SnrField.from_raytrace(layout, cfg)
    pts = np.array([[5.0, 2.0, 0.8], [8.0, 5.0, 0.8]])
    v, inside = exact.snr_db(pts)
    assert inside.tolist() == [False, True] and np.isfinite(v[0]) and np.isnan(v[1])
    fm = SnrField.from_map(compute_snr_map(layout, cfg))
    vm, im = fm.snr_db(pts)
    assert im.tolist() == [False, True] and np.isnan(vm[1])


# ---- sensor ------------------------------------------------------------------------------------


def _map_const(value=20.0):
    snr = np.full((5, 6), value)
    inside = np.zeros_like(snr, dtype=bool)
    inside[2, 3] = True
    return SnrMap(snr, inside, (0.0, 0.0), 1.0)


def test_sensor_gaussian_noise_statistics_and_seeding():
    cfg = RadioConfig(shadowing=ShadowingConfig(enabled=False), fading=FadingConfig(kind="gaussian", sigma_db=2.0))
    s = SnrSensor(_map_const(), cfg, seed=5)
    x = np.array([s.sample((0.5, 0.5, 0.8), 0.1 * i) for i in range(20000)])
    assert x.mean() == pytest.approx(20.0, abs=0.05) and x.std() == pytest.approx(2.0, rel=0.03)
    s2 = SnrSensor(_map_const(), cfg, seed=5)
    assert [s2.sample((0.5, 0.5, 0.8), 0.0) for _ in range(5)] == x[:5].tolist()
    s2.reset(np.random.default_rng(5))  # an episode reset with the same seed replays the samples
    assert [s2.sample((0.5, 0.5, 0.8), 0.0) for _ in range(5)] == x[:5].tolist()
    s2.reset(6)
    assert [s2.sample((0.5, 0.5, 0.8), 0.0) for _ in range(5)] != x[:5].tolist()


def test_sensor_rician_power_statistics():
    k_db = 6.0
    cfg = RadioConfig(shadowing=ShadowingConfig(enabled=False), fading=FadingConfig(kind="rician", k_factor_db=k_db),
                      receiver=ReceiverConfig(snr_floor_db=-100.0))
    s = SnrSensor(_map_const(0.0), cfg, seed=2)
    p = 10 ** (np.array([s.sample((4.5, 0.5, 0.8), 0.0) for _ in range(40000)]) / 10)
    k = 10 ** (k_db / 10)
    # Rician power with unit mean: E = 1, Var = (1 + 2K) / (1 + K)^2 (non-central chi-square, 2 dof).
    assert p.mean() == pytest.approx(1.0, abs=0.02)
    assert p.var() == pytest.approx((1 + 2 * k) / (1 + k) ** 2, rel=0.05)


def test_sensor_floor_dropouts_and_inside():
    cfg = RadioConfig(shadowing=ShadowingConfig(enabled=False), fading=FadingConfig(kind="none"),
                      receiver=ReceiverConfig(snr_floor_db=-5.0, dropout_probability=0.2))
    low = SnrSensor(_map_const(-30.0), cfg, seed=0)
    x = np.array([low.sample((1.0, 1.0, 0.8), 0.0) for _ in range(2000)])
    drops = int(np.isnan(x).sum())
    assert binomtest(drops, 2000, 0.2).pvalue > 1e-4
    assert np.all(x[~np.isnan(x)] == -5.0)  # below sensitivity: the floor value
    s = SnrSensor(_map_const(), cfg.model_copy(update={"receiver": ReceiverConfig()}), seed=0)
    with pytest.raises(InsideSolidError, match="inside a solid"):
        s.sample((3.1, 2.1, 0.8), 0.0)
    n = s.n_samples
    with pytest.raises(RadioConfigError, match="finite"):
        s.sample((np.nan, 1.0, 0.8), 0.0)
    with pytest.raises(RadioConfigError, match="time_s"):
        s.sample((1.0, 1.0, 0.8), math.inf)
    assert s.n_samples == n  # bad input leaves the sensor unchanged
    s_nan = SnrSensor(_map_const(), cfg.model_copy(update={"receiver": ReceiverConfig()}), seed=0, inside_policy="nan")
    assert math.isnan(s_nan.sample((3.1, 2.1, 0.8), 0.0)) and s_nan.last_inside_solid
    assert s_nan.sample((0.4, 0.4, 0.8), 0.0) == pytest.approx(20.0) and not s_nan.last_inside_solid
    # Next to a solid node the NaN corner is left out (no NaN leaks, value stays the true 20 dB).
    assert s_nan.sample((2.4, 2.4, 0.8), 0.0) == pytest.approx(20.0)


def test_sensor_adds_the_fixed_shadowing_field(tmp_path):
    layout = _layout()
    cfg = _config(tmp_path, fading=FadingConfig(kind="none"), shadowing=ShadowingConfig(sigma_db=5.0, decorrelation_m=2.0, seed=7),
                  receiver=ReceiverConfig(snr_floor_db=-200.0))
    m = ground_truth_map(layout, cfg)
    s1, s2 = SnrSensor(m, cfg, seed=0), SnrSensor(m, cfg, seed=99)
    ref = shadowing_grid(cfg.shadowing, m.shape, m.resolution_m)
    xs, ys = m.node_coordinates()
    p = (xs[20], ys[12], 0.8)
    assert s1.sample(p, 0.0) == pytest.approx(m.snr_db[12, 20] + ref[12, 20], abs=1e-9)
    assert s2.sample(p, 5.0) == s1.sample(p, 1.0)  # same scenario, same place: same shadowing


def test_sensor_from_layout_and_plot(tmp_path):
    layout, cfg = _layout(), _config(tmp_path)
    sensor = SnrSensor.from_layout(layout, cfg, seed=1)
    v = sensor.sample(np.array([5.0, 3.0, 0.8]), 0.0)
    assert math.isfinite(v) and v >= cfg.receiver.snr_floor_db
    out = plot_snr_map(sensor.snr_map, layout, tmp_path / "fig" / "snr.png", transmitter_m=cfg.transmitter.position_m)
    import imageio.v3 as iio

    img = iio.imread(out)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100


def test_bench_smoke():
    r = run_radio_bench(size_m=(20.0, 14.0), resolution_m=0.5, seed=0)
    for k in ("map_s", "sample_us", "los_s", "reflection_s", "inside_s"):
        assert math.isfinite(r[k]) and r[k] >= 0
    assert r["grid_nodes"] == 40 * 28 and r["n_reflection_paths"] > 0
