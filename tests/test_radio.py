"""Radio propagation physics against independent references (Friis, ABCD slab, two-ray, reciprocity)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from sim.layout import Layout, PillarGrid, Solid
from sim.materials import MATERIALS
from sim.radio import (
    PathSolver,
    RadioConfigError,
    RadioScene,
    ReceiverConfig,
    TransmitterConfig,
    slab_transmission_loss_db,
)
from sim.radio.bench import bench_layout

C = 299_792_458.0
F = 2.4e9


def friis_db(d_m, f_hz):
    """Reference FSPL from reference.md: 20 log10 d + 20 log10 f - 147.55."""
    return 20 * np.log10(d_m) + 20 * np.log10(f_hz) - 147.55


def _box(name, center, half, material="concrete", thickness=None, kind="wall", yaw=0.0):
    return Solid(name, kind, tuple(center), tuple(half), material, thickness if thickness is not None else 2 * half[1], yaw)


def abcd_slab_loss_db(eta, d_m, f_hz, theta_rad=0.0, pol="te"):
    """Textbook transmission-line (ABCD) slab between two air half-spaces, oblique incidence.

    The slab is a line section with k_z = k0 sqrt(eta - sin^2 theta) and wave impedance Z_TE =
    Z0 / sqrt(eta - sin^2) (TM: Z0 sqrt(eta - sin^2) / eta), terminated by air impedances
    Z0 / cos theta (TM: Z0 cos theta). |S21|^2 is the power transmission."""
    z0 = 376.730313668
    k0 = 2 * math.pi * f_hz / C
    s2 = math.sin(theta_rad) ** 2
    root = np.sqrt(complex(eta) - s2)
    kz = k0 * root
    if pol == "te":
        zs, za = z0 / root, z0 / math.cos(theta_rad)
    else:
        zs, za = z0 * root / eta, z0 * math.cos(theta_rad)
    a = np.cos(kz * d_m)
    b = 1j * zs * np.sin(kz * d_m)
    c = 1j * np.sin(kz * d_m) / zs
    s21 = 2.0 / (a + b / za + c * za + a)
    return -20 * math.log10(abs(s21))


def _tx(pos, f=F, p=0.0, g=0.0):
    return TransmitterConfig(position_m=pos, frequency_hz=f, tx_power_dbm=p, antenna_gain_dbi=g)


# ---- free space ------------------------------------------------------------------------------


@pytest.mark.parametrize("f_hz", [2.4e9, 5.2e9, 900e6])
def test_empty_scene_is_friis_to_1e9_db(f_hz):
    scene = RadioScene.from_solids([], f_hz)
    tx = _tx((0.0, 0.0, 1.0), f=f_hz, p=17.0, g=2.5)
    rx = ReceiverConfig(antenna_gain_dbi=1.5, bandwidth_hz=10e6, noise_figure_db=5.0)
    d = np.array([0.5, 1.0, 3.7, 10.0, 42.0, 300.0])
    pts = np.column_stack([d, np.zeros_like(d), np.ones_like(d)])
    paths = PathSolver()(scene, tx, rx, pts)
    expect_pr = 17.0 + 2.5 + 1.5 - friis_db(d, f_hz)
    # 147.55 is a rounded constant: the exact 20 log10(4 pi / c) differs by < 5e-4 dB.
    exact_const = 20 * math.log10(4 * math.pi / C)
    np.testing.assert_allclose(paths.received_power_dbm, expect_pr + (-147.55 - exact_const), atol=1e-9)
    np.testing.assert_allclose(paths.received_power_dbm, expect_pr, atol=5e-3)
    noise = -174 + 10 * math.log10(10e6) + 5.0
    np.testing.assert_allclose(paths.snr_db, paths.received_power_dbm - noise, atol=1e-12)


def test_far_solids_and_no_reflections_leave_friis():
    far = [_box("far", (50.0, 50.0, 1.0), (1.0, 1.0, 1.0))]
    scene = RadioScene.from_solids(far, F)
    pts = np.array([[5.0, 0.0, 1.0], [20.0, 3.0, 1.0]])
    paths = PathSolver()(scene, _tx((0.0, 0.0, 1.0)), ReceiverConfig(), pts, reflection=False)
    d = np.linalg.norm(pts - [0, 0, 1.0], axis=1)
    exact_const = 20 * math.log10(4 * math.pi / C)
    np.testing.assert_allclose(paths.path_gain_db, -(20 * np.log10(d) + 20 * np.log10(F) + exact_const), atol=1e-9)


# ---- slabs -----------------------------------------------------------------------------------


@pytest.mark.parametrize("material", ["concrete", "brick", "plasterboard", "wood", "glass"])
@pytest.mark.parametrize("f_hz", [2.4e9, 5.2e9])
@pytest.mark.parametrize("theta_deg", [0.0, 30.0, 60.0])
@pytest.mark.parametrize("pol", ["te", "tm"])
def test_slab_formula_matches_abcd_transfer_matrix(material, f_hz, theta_deg, pol):
    eta = MATERIALS[material].relative_permittivity(f_hz)
    for d in (0.006, 0.0125, 0.1, 0.2, 0.3):
        ref = abcd_slab_loss_db(eta, d, f_hz, math.radians(theta_deg), pol)
        got = float(slab_transmission_loss_db(eta, d, f_hz, math.cos(math.radians(theta_deg)), pol))
        assert got == pytest.approx(ref, abs=1e-6), (material, d)


@pytest.mark.parametrize(
    "material,d_m,f_hz,ref_db",
    [
        ("concrete", 0.1, 2.4e9, 8.0), ("concrete", 0.2, 2.4e9, 15.0), ("concrete", 0.3, 2.4e9, 21.0),
        ("brick", 0.1, 2.4e9, 3.0), ("plasterboard", 0.0125, 2.4e9, 1.0), ("glass", 0.006, 2.4e9, 2.0),
        ("concrete", 0.1, 5.2e9, 13.0), ("concrete", 0.2, 5.2e9, 25.0), ("concrete", 0.3, 5.2e9, 37.0),
    ],
)
def test_slab_loss_matches_reference_figures(material, d_m, f_hz, ref_db):
    eta = MATERIALS[material].relative_permittivity(f_hz)
    # Polarisation does not matter at normal incidence.
    assert float(slab_transmission_loss_db(eta, d_m, f_hz, 1.0, "average")) == pytest.approx(ref_db, abs=1.0)


@pytest.mark.parametrize("thickness", [0.1, 0.2, 0.3])
def test_one_slab_between_tx_and_rx_costs_its_penetration_loss(thickness):
    # A wall across the x axis at x = 5; Tx at x = 0, Rx at x = 10 on the same normal line.
    wall = Solid("w", "wall", (5.0, 0.0, 1.5), (4.0, thickness / 2, 1.5), "concrete", thickness, math.pi / 2)
    scene = RadioScene.from_solids([wall], F)
    empty = RadioScene.from_solids([], F)
    tx, rx = _tx((0.0, 0.0, 1.0)), ReceiverConfig()
    pts = np.array([[10.0, 0.0, 1.0]])
    with_wall = PathSolver()(scene, tx, rx, pts, reflection=False).path_gain_db[0]
    free = PathSolver()(empty, tx, rx, pts, reflection=False).path_gain_db[0]
    eta = MATERIALS["concrete"].relative_permittivity(F)
    assert free - with_wall == pytest.approx(abcd_slab_loss_db(eta, thickness, F), abs=1e-3)
    # The same wall moved out of the path (shifted 6 m along y) costs nothing.
    moved = Solid("w", "wall", (5.0, 6.0, 1.5), (4.0, thickness / 2, 1.5), "concrete", thickness, math.pi / 2)
    aside = PathSolver()(RadioScene.from_solids([moved], F), tx, rx, pts, reflection=False).path_gain_db[0]
    assert aside == pytest.approx(free, abs=1e-9)


def test_oblique_slab_crossing_uses_incidence_angle():
    # Rx 30 degrees off the wall normal: loss equals the oblique ABCD slab (average of TE/TM powers).
    t = 0.2
    wall = Solid("w", "wall", (5.0, 0.0, 1.5), (20.0, t / 2, 1.5), "concrete", t, math.pi / 2)
    scene = RadioScene.from_solids([wall], F)
    th = math.radians(30.0)
    pts = np.array([[10.0, 10.0 * math.tan(th), 1.0]])
    tx, rx = _tx((0.0, 0.0, 1.0)), ReceiverConfig()
    g = PathSolver()(scene, tx, rx, pts, reflection=False).path_gain_db[0]
    free = PathSolver()(RadioScene.from_solids([], F), tx, rx, pts, reflection=False).path_gain_db[0]
    eta = MATERIALS["concrete"].relative_permittivity(F)
    p = 0.5 * (10 ** (-abcd_slab_loss_db(eta, t, F, th, "te") / 10) + 10 ** (-abcd_slab_loss_db(eta, t, F, th, "tm") / 10))
    assert free - g == pytest.approx(-10 * math.log10(p), abs=1e-3)


def test_metal_is_opaque_at_the_cap():
    car = Solid("car", "car", (5.0, 0.0, 0.75), (2.25, 0.9, 0.75), "metal", 1.8)
    scene = RadioScene.from_solids([car], F)
    tx, rx = _tx((0.0, 0.0, 0.5)), ReceiverConfig()
    pts = np.array([[10.0, 0.0, 0.5]])
    free = PathSolver()(RadioScene.from_solids([], F), tx, rx, pts, reflection=False).path_gain_db[0]
    for cap in (60.0, 100.0):
        g = PathSolver(penetration_cap_db=cap)(scene, tx, rx, pts, reflection=False).path_gain_db[0]
        assert free - g == pytest.approx(cap, abs=1e-9)
    # penetration=False drops the blocked path entirely.
    g = PathSolver()(scene, tx, rx, pts, reflection=False, penetration=False).gain_db_by_type["los"][0]
    assert g <= -249.0


# ---- reflections -----------------------------------------------------------------------------


def _gamma_grazing(eps, psi, pol):
    """Rappaport's ground reflection coefficient in the grazing angle psi (independent parametrisation)."""
    s, c2 = math.sin(psi), math.cos(psi) ** 2
    root = np.sqrt(eps - c2)
    if pol == "tm":  # vertical (parallel) polarisation
        return (eps * s - root) / (eps * s + root)
    return (s - root) / (s + root)


@pytest.mark.parametrize("pol", ["te", "tm", "average"])
def test_floor_reflection_matches_incoherent_two_ray(pol):
    floor = Solid("floor", "floor", (50.0, 0.0, -0.15), (100.0, 50.0, 0.15), "concrete", 0.3)
    scene = RadioScene.from_solids([floor], F)
    h1, h2 = 1.5, 0.8
    d = np.array([2.0, 5.0, 11.0, 27.0, 60.0])
    pts = np.column_stack([d, np.zeros_like(d), np.full_like(d, h2)])
    paths = PathSolver(polarization=pol)(scene, _tx((0.0, 0.0, h1)), ReceiverConfig(), pts)
    eta = MATERIALS["concrete"].relative_permittivity(F)
    lam = C / F
    d1 = np.hypot(d, h1 - h2)
    d2 = np.hypot(d, h1 + h2)
    psi = np.arctan2(h1 + h2, d)
    g2 = []
    for p in psi:
        te, tm = abs(_gamma_grazing(eta, p, "te")) ** 2, abs(_gamma_grazing(eta, p, "tm")) ** 2
        g2.append({"te": te, "tm": tm, "average": 0.5 * (te + tm)}[pol])
    p_lin = (lam / (4 * np.pi)) ** 2 * (1 / d1**2 + np.array(g2) / d2**2)
    np.testing.assert_allclose(paths.path_gain_db, 10 * np.log10(p_lin), atol=0.5)
    # Each type on its own too.
    np.testing.assert_allclose(paths.gain_db_by_type["reflection"], 10 * np.log10((lam / (4 * np.pi)) ** 2 * np.array(g2) / d2**2), atol=0.05)


def test_metal_plate_reflects_losslessly():
    # A metal wall at y = 3 (face at y = 2.9): reflected path gain is Friis over the unfolded length.
    plate = Solid("plate", "car", (0.0, 3.0, 1.0), (50.0, 0.1, 5.0), "metal", 0.2)
    scene = RadioScene.from_solids([plate], F)
    pts = np.array([[8.0, 0.0, 1.0]])
    paths = PathSolver()(scene, _tx((0.0, 0.0, 1.0)), ReceiverConfig(), pts)
    unfolded = math.hypot(8.0, 2 * 2.9)
    exact_const = 20 * math.log10(4 * math.pi / C)
    ref = -(20 * math.log10(unfolded) + 20 * math.log10(F) + exact_const)
    assert paths.gain_db_by_type["reflection"][0] == pytest.approx(ref, abs=1e-6)


def test_reflection_point_must_lie_on_the_face():
    # A small metal plate whose specular point for this geometry is off the plate: no reflection.
    plate = Solid("plate", "car", (20.0, 3.0, 1.0), (0.5, 0.1, 0.5), "metal", 0.2)
    scene = RadioScene.from_solids([plate], F)
    paths = PathSolver()(scene, _tx((0.0, 0.0, 1.0)), ReceiverConfig(), np.array([[8.0, 0.0, 1.0], [40.0, 0.0, 1.0]]))
    assert paths.gain_db_by_type["reflection"][0] <= -249.0  # specular point at x = 4: off the plate
    assert paths.gain_db_by_type["reflection"][1] > -120.0  # specular point at x = 20: on it


def test_reciprocity_in_a_garage():
    layout = bench_layout((30.0, 22.0))
    scene = RadioScene.from_layout(layout, F)
    rng = np.random.default_rng(3)
    pts = []
    while len(pts) < 24:
        p = np.array([rng.uniform(1, 29), rng.uniform(1, 21), rng.uniform(0.4, 2.0)])
        if not scene.inside_solid(p[None])[0]:
            pts.append(p)
    pts = np.array(pts)
    solver = PathSolver()
    rx = ReceiverConfig()
    a, b = pts[:12], pts[12:]
    kw = {"diffraction": True, "reflected_diffraction": True}
    fwd = np.array([solver(scene, _tx(tuple(a[i])), rx, b[i : i + 1], **kw).path_gain_db[0] for i in range(12)])
    rev = np.array([solver(scene, _tx(tuple(b[i])), rx, a[i : i + 1], **kw).path_gain_db[0] for i in range(12)])
    np.testing.assert_allclose(fwd, rev, atol=0.01)


def test_corridor_distance_exponent():
    # Two parallel concrete walls 4 m apart, floor and ceiling: a long LoS corridor.
    L = 80.0
    solids = [
        Solid("floor", "floor", (L / 2, 0.0, -0.15), (L / 2 + 5, 3.0, 0.15), "concrete", 0.3),
        Solid("ceiling", "ceiling", (L / 2, 0.0, 2.75), (L / 2 + 5, 3.0, 0.15), "concrete", 0.3),
        Solid("south", "wall", (L / 2, -2.1, 1.3), (L / 2 + 5, 0.1, 1.3), "concrete", 0.2),
        Solid("north", "wall", (L / 2, 2.1, 1.3), (L / 2 + 5, 0.1, 1.3), "concrete", 0.2),
    ]
    scene = RadioScene.from_solids(solids, F)
    d = np.geomspace(3.0, 70.0, 25)
    pts = np.column_stack([1.0 + d, np.full_like(d, 0.4), np.full_like(d, 0.8)])
    g = PathSolver()(scene, _tx((1.0, -0.5, 1.5)), ReceiverConfig(), pts).path_gain_db
    dist = np.linalg.norm(pts - [1.0, -0.5, 1.5], axis=1)
    slope = np.polyfit(10 * np.log10(dist), -g, 1)[0]
    assert 1.4 <= slope <= 2.2, slope
    # Reflections add power: the corridor beats free space everywhere.
    free = PathSolver()(RadioScene.from_solids([], F), _tx((1.0, -0.5, 1.5)), ReceiverConfig(), pts).path_gain_db
    assert np.all(g > free)


# ---- backends --------------------------------------------------------------------------------


def test_embree_and_numpy_crossings_agree():
    layout = bench_layout((40.0, 30.0))
    scene = RadioScene.from_layout(layout, F)
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.uniform(0.5, 39.5, 4000), rng.uniform(0.5, 29.5, 4000), rng.uniform(0.2, 2.4, 4000)])
    b = np.column_stack([rng.uniform(0.5, 39.5, 4000), rng.uniform(0.5, 29.5, 4000), rng.uniform(0.2, 2.4, 4000)])
    ok = ~scene.inside_solid(a) & ~scene.inside_solid(b)
    a, b = a[ok], b[ok]
    le, ce = scene.penetration_loss_db(a, b, method="embree")
    ln, cn = scene.penetration_loss_db(a, b, method="numpy")
    assert ce.sum() > 0.3 * len(a)  # most segments cross something: the comparison has teeth
    np.testing.assert_array_equal(ce, cn)
    np.testing.assert_allclose(le, ln, atol=0.02)
    # The full solver agrees too (direct + reflections) on a handful of receivers.
    tx = _tx((20.0, 8.5, 1.0))
    pe = PathSolver(method="embree")(scene, tx, ReceiverConfig(), b[:300], diffraction=True)
    pn = PathSolver(method="numpy")(scene, tx, ReceiverConfig(), b[:300], diffraction=True)
    np.testing.assert_allclose(pe.path_gain_db, pn.path_gain_db, atol=0.02)


# ---- bad input and inside points ---------------------------------------------------------------


def _small_layout():
    return Layout(footprint={"size_x_m": 20.0, "size_y_m": 12.0}, pillars=[PillarGrid(origin_m=(10.0, 6.0), spacing_m=(5.0, 5.0), count=(1, 1))])


def test_bad_inputs_raise_naming_the_value():
    layout = _small_layout()
    scene = RadioScene.from_layout(layout, F)
    solver = PathSolver()
    pts = np.array([[3.0, 3.0, 0.8]])
    with pytest.raises(RadioConfigError, match="inside solid 'pillar_0_0_0'"):
        solver(scene, _tx((10.0, 6.0, 1.0)), ReceiverConfig(), pts)
    with pytest.raises(RadioConfigError, match="outside the footprint"):
        solver(scene, _tx((25.0, 6.0, 1.0)), ReceiverConfig(), pts)
    with pytest.raises(RadioConfigError, match="inside solid 'floor'"):
        solver(scene, _tx((5.0, 6.0, -0.1)), ReceiverConfig(), pts)
    with pytest.raises(ValidationError, match="frequency_hz"):
        TransmitterConfig(frequency_hz=0.0)
    with pytest.raises(ValidationError, match="bandwidth_hz"):
        ReceiverConfig(bandwidth_hz=-1.0)
    with pytest.raises(RadioConfigError, match="frequency_hz"):
        RadioScene.from_layout(layout, -2.4e9)
    with pytest.raises(RadioConfigError, match="unobtainium"):
        RadioScene.from_solids([Solid("x", "wall", (1, 1, 1), (1, 1, 1), "unobtainium", 0.2)], F)
    with pytest.raises(RadioConfigError, match=r"points_m\[1\]"):
        solver(scene, _tx((5.0, 6.0, 1.0)), ReceiverConfig(), np.array([[3.0, 3.0, 0.8], [np.nan, 1.0, 0.8]]))
    with pytest.raises(RadioConfigError, match="shape"):
        solver(scene, _tx((5.0, 6.0, 1.0)), ReceiverConfig(), np.zeros((4, 2)))


def test_points_inside_solids_are_flagged_and_nan():
    layout = _small_layout()
    scene = RadioScene.from_layout(layout, F)
    pts = np.array([[3.0, 3.0, 0.8], [10.0, 6.0, 0.8], [0.1, 6.0, 0.8], [15.0, 9.0, 0.8]])
    paths = PathSolver()(scene, _tx((5.0, 6.0, 1.0)), ReceiverConfig(), pts)
    np.testing.assert_array_equal(paths.inside_solid, [False, True, True, False])
    assert np.all(np.isnan(paths.snr_db[paths.inside_solid]))
    assert np.all(np.isfinite(paths.snr_db[~paths.inside_solid]))
    for g in paths.gain_db_by_type.values():
        assert np.all(np.isnan(g[paths.inside_solid])) and np.all(np.isfinite(g[~paths.inside_solid]))


def _knife_edge_j_db(nu):
    """ITU-R P.526 eq. (31) single knife-edge loss, evaluated independently of the solver."""
    return 6.9 + 20 * math.log10(math.sqrt((nu - 0.1) ** 2 + 1) + nu - 0.1)


@pytest.mark.parametrize("offset_m", [0.3, 1.0, 2.5])
def test_knife_edge_diffraction_behind_a_metal_screen(offset_m):
    # A tall metal screen in the plane x = 5 covering y <= 0; Tx and Rx at y = -offset, 5 m either side.
    screen = Solid("screen", "wall", (5.0, -30.0, 2.0), (30.0, 0.01, 5.0), "metal", 0.02, math.pi / 2)
    # A ceiling on the screen's top: no path over it.
    ceiling = Solid("ceiling", "ceiling", (5.0, -30.0, 7.15), (40.0, 40.0, 0.15), "concrete", 0.3)
    scene = RadioScene.from_solids([screen, ceiling], F)
    pts = np.array([[10.0, -offset_m, 1.0]])
    paths = PathSolver()(scene, _tx((0.0, -offset_m, 1.0)), ReceiverConfig(), pts, reflection=False, diffraction=True)
    lam = C / F
    d1 = d2 = math.hypot(5.0, offset_m)
    nu = offset_m * math.sqrt(2 / lam * (1 / d1 + 1 / d2))
    exact_const = 20 * math.log10(4 * math.pi / C)
    ref = -(20 * math.log10(10.0) + 20 * math.log10(F) + exact_const) - _knife_edge_j_db(nu)
    # The far edges (30 m away) add nothing measurable; the blocked direct path is 80 dB down.
    assert paths.gain_db_by_type["diffraction"][0] == pytest.approx(ref, abs=0.1)
    assert paths.path_gain_db[0] == pytest.approx(ref, abs=0.1)
    # Without an obstruction there is no diffracted path.
    clear = PathSolver()(scene, _tx((0.0, 3.0, 1.0)), ReceiverConfig(), np.array([[10.0, 3.0, 1.0]]), reflection=False, diffraction=True)
    assert clear.gain_db_by_type["diffraction"][0] <= -249.0


def _deygout_db(tx, rx, edges, lam):
    """Independent Deygout construction over knife edges [(x, top)] in the x-z plane (Tx, Rx (x, z))."""
    def nu(a, b, e):
        (xa, za), (xb, zb), (xe, ze) = a, b, e
        d1, d2 = xe - xa, xb - xe
        h = ze - (za + (zb - za) * d1 / (xb - xa))
        return h * math.sqrt(2 / lam * (1 / d1 + 1 / d2))

    inside = [e for e in edges if tx[0] < e[0] < rx[0]]
    if not inside:
        return 0.0
    main = max(inside, key=lambda e: nu(tx, rx, e))
    total = _knife_edge_j_db(nu(tx, rx, main)) if nu(tx, rx, main) > -0.78 else 0.0
    for a, b in ((tx, main), (main, rx)):
        sub = [e for e in edges if a[0] < e[0] < b[0]]
        if sub:
            v = max(nu(a, b, e) for e in sub)
            total += _knife_edge_j_db(v) if v > -0.78 else 0.0
    return total


@pytest.mark.parametrize("barriers", [[(5.0, 1.5)], [(3.0, 1.5), (7.0, 1.3)], [(2.0, 1.2), (5.0, 1.6), (8.5, 1.4)]])
def test_diffraction_over_low_metal_barriers_is_deygout(barriers):
    # Thin, long metal barriers (x = const, top z) between Tx (x = 0) and Rx (x = 10); no ceiling.
    solids = [Solid(f"b{i}", "car", (x, 0.0, top / 2), (0.01, 40.0, top / 2), "metal", 0.02) for i, (x, top) in enumerate(barriers)]
    scene = RadioScene.from_solids(solids, F)
    tx_z, rx_z = 1.0, 0.8
    paths = PathSolver()(scene, _tx((0.0, 0.0, tx_z)), ReceiverConfig(), np.array([[10.0, 0.0, rx_z]]), reflection=False, diffraction=True)
    lam = C / F
    exact_const = 20 * math.log10(4 * math.pi / C)
    d = math.hypot(10.0, tx_z - rx_z)
    ref = -(20 * math.log10(d) + 20 * math.log10(F) + exact_const) - _deygout_db((0.0, tx_z), (10.0, rx_z), barriers, lam)
    assert paths.gain_db_by_type["diffraction"][0] == pytest.approx(ref, abs=0.1)
