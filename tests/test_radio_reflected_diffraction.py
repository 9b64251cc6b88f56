"""Diffraction of reflected paths (reflection-diffraction, diffraction-reflection by image sources)
against image-source knife-edge sums computed here, independently of the solver, and reciprocity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.layout import Solid
from sim.materials import MATERIALS
from sim.radio import PathSolver, RadioScene, ReceiverConfig, TransmitterConfig
from sim.radio.bench import bench_layout

C = 299_792_458.0
F = 2.4e9
LAM = C / F


def _j_db(nu: float) -> float:
    """ITU-R P.526 eq. (31) knife-edge loss, 0 without obstruction (nu <= -0.78)."""
    return 6.9 + 20 * math.log10(math.sqrt((nu - 0.1) ** 2 + 1) + nu - 0.1) if nu > -0.78 else 0.0


def _friis_db(d: float) -> float:
    return -20 * math.log10(4 * math.pi * d / LAM)


def _r2(eta: complex, cos_theta: float) -> float:
    """|Gamma|^2 of a dielectric half-space, TE and TM powers averaged (grazing-angle textbook form)."""
    s = cos_theta  # sine of the grazing angle
    root = np.sqrt(eta - (1 - s * s))
    te = (s - root) / (s + root)
    tm = (eta * s - root) / (eta * s + root)
    return 0.5 * (abs(te) ** 2 + abs(tm) ** 2)


def _tx(p):
    return TransmitterConfig(position_m=tuple(p), frequency_hz=F)


def _vertical_edge_db(a, b, edge_xy, eta) -> float:
    """Knife edge along the vertical line through ``edge_xy`` from ``a`` to ``b`` (either may be an
    image below the plane z = 0): the edge point on the shortest a-edge-b path, its clearance from
    the line a-b, J(nu), and |Gamma|^2 of the floor where a leg crosses z = 0."""
    a, b, e = np.asarray(a, float), np.asarray(b, float), np.asarray(edge_xy, float)
    h1, h2 = np.hypot(*(e - a[:2])), np.hypot(*(b[:2] - e))
    p = np.array([e[0], e[1], a[2] + (b[2] - a[2]) * h1 / (h1 + h2)])
    d1, d2, d = np.linalg.norm(p - a), np.linalg.norm(b - p), np.linalg.norm(b - a)
    clearance = np.linalg.norm(np.cross(p - a, b - a)) / d
    g = _friis_db(d) - _j_db(clearance * math.sqrt(2 / LAM * (1 / d1 + 1 / d2)))
    for end in (a, b):
        if end[2] < 0:
            g += 10 * math.log10(_r2(eta, abs(p[2] - end[2]) / np.linalg.norm(p - end)))
    return g


@pytest.mark.parametrize("swap", [False, True])
def test_knife_edge_over_a_ground_plane_is_the_image_source_sum(swap):
    # A tall metal screen in the plane x = 8 covering y <= 0 on a concrete floor; the edge is the
    # vertical line (8, 0). Tx 8 m before the screen, Rx 2 m behind it: the floor-reflected path
    # meets the floor before the edge (reflection-diffraction from the Tx's image); its shortest
    # diffraction-reflection twin would touch the edge below the floor, so it does not exist.
    # Swapping Tx and Rx swaps the two kinds (reciprocity).
    floor = Solid("floor", "floor", (0.0, 0.0, -0.15), (60.0, 60.0, 0.15), "concrete", 0.3)
    screen = Solid("screen", "wall", (8.0, -30.0, 10.0), (30.0, 0.01, 10.0), "metal", 0.02, math.pi / 2)
    scene = RadioScene.from_solids([floor, screen], F)
    eta = MATERIALS["concrete"].relative_permittivity(F)
    a, b = np.array([0.0, -1.0, 1.0]), np.array([10.0, -0.6, 1.5])
    if swap:
        a, b = b, a
    paths = PathSolver()(scene, _tx(a), ReceiverConfig(), b[None], reflection=False, diffraction=True, reflected_diffraction=True)
    tx_img, rx_img = a * [1, 1, -1], b * [1, 1, -1]
    direct = _vertical_edge_db(a, b, (8.0, 0.0), eta)
    reflected = _vertical_edge_db(a, rx_img, (8.0, 0.0), eta) if swap else _vertical_edge_db(tx_img, b, (8.0, 0.0), eta)
    assert paths.gain_db_by_type["diffraction"][0] == pytest.approx(direct, abs=0.1)
    assert paths.gain_db_by_type["reflected_diffraction"][0] == pytest.approx(reflected, abs=0.1)
    total = 10 * math.log10(10 ** (direct / 10) + 10 ** (reflected / 10))
    assert paths.path_gain_db[0] == pytest.approx(total, abs=0.1)
    # Off by default in the solver, and the flag adds nothing where no ray is blocked.
    assert "reflected_diffraction" not in PathSolver()(scene, _tx(a), ReceiverConfig(), b[None], diffraction=True).gain_db_by_type
    clear = PathSolver()(scene, _tx((0.0, 3.0, 1.0)), ReceiverConfig(), np.array([[10.0, 3.0, 1.5]]), reflected_diffraction=True)
    assert clear.gain_db_by_type["reflected_diffraction"][0] <= -249.0


def test_ceiling_reflection_over_a_low_metal_barrier_is_its_image_knife_edge():
    # A long, thin metal barrier (top 1.5 m) at x = 5 between concrete floor and ceiling (2.6 m),
    # the Rx 1 m behind it: besides the direct knife edge over the top, the Tx's images in the
    # ceiling (z = 4.2) and in the floor (z = -1) see the top as a knife edge (the Rx's images see
    # no blocked ray: their rays clear the barrier in the real half-space).
    h_m = 2.6
    solids = [
        Solid("floor", "floor", (5.0, 0.0, -0.15), (40.0, 40.0, 0.15), "concrete", 0.3),
        Solid("ceiling", "ceiling", (5.0, 0.0, h_m + 0.15), (40.0, 40.0, 0.15), "concrete", 0.3),
        Solid("barrier", "car", (5.0, 0.0, 0.75), (0.01, 30.0, 0.75), "metal", 0.02),
    ]
    scene = RadioScene.from_solids(solids, F)
    eta = MATERIALS["concrete"].relative_permittivity(F)
    tx, rx, top = np.array([0.0, 0.0, 1.0]), np.array([6.0, 0.0, 0.8]), 1.5
    paths = PathSolver()(scene, _tx(tx), ReceiverConfig(), rx[None], reflection=False, diffraction=True, reflected_diffraction=True)

    def over_top_db(src):
        d = np.linalg.norm(rx - src)
        s = 5.0 / 6.0  # the barrier's place along the (unfolded) ray
        nu = (top - (src[2] + s * (rx[2] - src[2]))) * math.sqrt(2 / LAM * (1 / (s * d) + 1 / ((1 - s) * d)))
        g = _friis_db(d) - _j_db(nu)
        if src[2] != tx[2]:  # an image: the leg to the top reflects where it crosses the slab plane
            edge = np.array([5.0, 0.0, top])
            g += 10 * math.log10(_r2(eta, abs(edge[2] - src[2]) / np.linalg.norm(edge - src)))
        return g

    assert paths.gain_db_by_type["diffraction"][0] == pytest.approx(over_top_db(tx), abs=0.1)
    images = [over_top_db(np.array([0.0, 0.0, 2 * h_m - tx[2]])), over_top_db(np.array([0.0, 0.0, -tx[2]]))]
    ref = 10 * math.log10(sum(10 ** (g / 10) for g in images))
    assert paths.gain_db_by_type["reflected_diffraction"][0] == pytest.approx(ref, abs=0.1)
    # The ceiling path carries the power: clear of the barrier but for its last metre.
    assert images[0] > images[1] + 10.0


def test_reflected_diffraction_is_reciprocal_in_a_garage():
    scene = RadioScene.from_layout(bench_layout((30.0, 22.0)), F)
    rng = np.random.default_rng(5)
    pts = []
    while len(pts) < 24:
        p = np.array([rng.uniform(1, 29), rng.uniform(1, 21), rng.uniform(0.4, 2.0)])
        if not scene.inside_solid(p[None])[0]:
            pts.append(p)
    a, b = np.array(pts[:12]), np.array(pts[12:])

    def gain(p, q):
        paths = PathSolver()(scene, _tx(p), ReceiverConfig(), q[None], reflection=False, los=False, reflected_diffraction=True)
        return paths.gain_db_by_type["reflected_diffraction"][0]

    fwd = np.array([gain(p, q) for p, q in zip(a, b, strict=True)])
    rev = np.array([gain(q, p) for p, q in zip(a, b, strict=True)])
    assert np.sum(fwd > -200.0) >= 4  # blocked pairs with such paths exist
    np.testing.assert_allclose(fwd, rev, atol=0.01)
