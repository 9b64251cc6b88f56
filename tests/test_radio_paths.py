"""Radio paths beyond the direct ray: diffraction edges of touching solids, multi-bounce reflections
against closed forms (image series, corner reflector), reciprocity and monotonicity in the order."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sim.layout import Layout, Solid, Wall
from sim.radio import (
    PathSolver,
    RadioScene,
    ReceiverConfig,
    TransmitterConfig,
    free_space_path_loss_db,
    fresnel_reflection_loss_db,
)
from sim.radio.bench import bench_layout
from sim.radio.bounce import bounce_gain_grid

F = 2.4e9

# A 10 m x 8 m room of metal walls that meet at their centre lines (as layouts draw them).
_ROOM = [((10.0, 10.0), (20.0, 10.0)), ((20.0, 10.0), (20.0, 18.0)), ((20.0, 18.0), (10.0, 18.0)), ((10.0, 18.0), (10.0, 10.0))]
_INSIDE = np.array([[x, y, 0.8] for x in np.linspace(11.0, 19.0, 9) for y in np.linspace(11.0, 17.0, 7)])  # [63, 3]
_TX = TransmitterConfig(position_m=(5.0, 25.0, 1.0), frequency_hz=F)


def _room_layout(order) -> Layout:
    walls = [Wall(start_m=_ROOM[i][0], end_m=_ROOM[i][1], thickness_m=0.25, material="metal") for i in order]
    return Layout(name="metal_room", footprint={"size_x_m": 30.0, "size_y_m": 30.0}, walls=walls)


def _butted_room_solids(order) -> list[Solid]:
    """The same room from walls that end flush on the next wall's face (no overlap, no notch)."""
    t, h = 0.25, 1.3
    boxes = [
        ("south", (15.0, 10.0, h), (5.0 + t / 2, t / 2, h)),
        ("north", (15.0, 18.0, h), (5.0 + t / 2, t / 2, h)),
        ("west", (10.0, 14.0, h), (t / 2, 4.0 - t / 2, h)),
        ("east", (20.0, 14.0, h), (t / 2, 4.0 - t / 2, h)),
    ]
    walls = [Solid(n, "wall", c, hs, "metal", t) for n, c, hs in boxes]
    slabs = [
        Solid("floor", "floor", (15.0, 15.0, -0.15), (15.0, 15.0, 0.15), "concrete", 0.3),
        Solid("ceiling", "ceiling", (15.0, 15.0, 2.75), (15.0, 15.0, 0.15), "concrete", 0.3),
    ]
    return slabs + [walls[i] for i in order]


@pytest.mark.parametrize("build", ["layout", "butted"])
def test_sealed_metal_room_stays_dark_whatever_the_wall_order(build):
    friis = -free_space_path_loss_db(np.linalg.norm(_INSIDE - _TX.position_m, axis=1), F)
    reference = None
    for order in itertools.permutations(range(4)):
        if build == "layout":
            scene = RadioScene.from_layout(_room_layout(order), F)
        else:
            scene = RadioScene.from_solids(_butted_room_solids(order), F)
        kw = {"max_order": 6, "n_rays": 100_000} if order == (0, 1, 2, 3) else {}
        on = PathSolver()(scene, _TX, ReceiverConfig(), _INSIDE, diffraction=True, **kw).path_gain_db
        off = PathSolver()(scene, _TX, ReceiverConfig(), _INSIDE, diffraction=False, **kw).path_gain_db
        # No edge of the closed outline lets power in: diffraction adds nothing measurable, and
        # every point inside lies at least 60 dB below free space.
        assert np.max(on - off) < 0.1, (order, np.max(on - off))
        assert np.all(on < friis - 60.0), (order, np.max(on - friis))
        if kw:  # no shot ray finds a way in either
            continue
        if reference is None:
            reference = on
        np.testing.assert_allclose(on, reference, atol=1e-6)


# ---- multi-bounce reflections against closed forms ----------------------------------------------

H_M = 2.6  # plate spacing (floor to ceiling) [m]


def _plates(material: str) -> RadioScene:
    """Two parallel plates (floor z = 0, ceiling z = H), 300 m wide: infinite for the ranges used."""
    return RadioScene.from_solids([
        Solid("floor", "floor", (0.0, 0.0, -0.15), (150.0, 150.0, 0.15), material, 0.3),
        Solid("ceiling", "ceiling", (0.0, 0.0, H_M + 0.15), (150.0, 150.0, 0.15), material, 0.3),
    ], F)


def _image_series(rho_m, z_tx, z_rx, orders, eta=None):
    """Incoherent image series of two parallel plates: for every order k and both first plates, the
    image of the Tx after k alternate mirrorings, its Friis gain times prod |R|^2 (TE/TM averaged;
    the incidence angle is the same at every bounce of one image path); |R| = 1 for metal."""
    lam = 299_792_458.0 / F
    total = np.zeros_like(rho_m)
    for k in orders:
        for first in (0, 1):
            z, plate = z_tx, first
            for _ in range(k):
                z = -z if plate == 0 else 2 * H_M - z
                plate = 1 - plate
            d = np.hypot(rho_m, z_rx - z)
            if eta is None:
                refl = 1.0
            else:
                refl = 0.5 * sum((10 ** (-fresnel_reflection_loss_db(eta, abs(z_rx - z) / d, pol) / 10)) ** k for pol in ("te", "tm"))
            total += (lam / (4 * np.pi * d)) ** 2 * refl
    return total


@pytest.mark.parametrize("material", ["metal", "concrete"])
def test_parallel_plates_match_the_image_series(material):
    scene = _plates(material)
    res, n = 0.25, 121
    origin = (-15.0, -15.0)
    tx = np.array([0.0, 0.0, 1.0])
    grid = bounce_gain_grid(scene, tx, 0.8, origin, (n, n), res, min_order=2, max_order=5, n_rays=400_000)
    xs = origin[0] + np.arange(n) * res
    rho = np.hypot(*np.meshgrid(xs, xs))
    eta = None if material == "metal" else scene.eta[0]
    for r0 in (3.0, 6.0, 10.0, 14.0):
        ring = (rho > r0 - 0.5) & (rho < r0 + 0.5)
        ref = np.mean(_image_series(rho[ring], 1.0, 0.8, range(2, 6), eta))
        assert 10 * np.log10(grid[ring].mean()) == pytest.approx(10 * np.log10(ref), abs=0.2), r0
        # Node by node the ray estimate stays close too (a few hundred rays per node).
        np.testing.assert_allclose(10 * np.log10(grid[ring]), 10 * np.log10(_image_series(rho[ring], 1.0, 0.8, range(2, 6), eta)), atol=1.5)


def test_corner_reflector_double_bounce_is_the_diagonal_image():
    # Two tall metal walls meeting at a right angle along the z axis (x = 0 and y = 0), no floor:
    # the only second-order path comes from the image (-x_t, -y_t), and there is no third order.
    walls = [
        Solid("wx", "wall", (-0.05, 30.0, 0.0), (0.05, 30.0, 40.0), "metal", 0.1),
        Solid("wy", "wall", (30.0, -0.05, 0.0), (30.0, 0.05, 40.0), "metal", 0.1),
    ]
    scene = RadioScene.from_solids(walls, F)
    tx = np.array([3.0, 2.0, 3.0])  # 2.5 m above the receiver plane: no grazing crossings
    res, n = 0.25, 81
    origin = (0.5, 0.5)
    grid = bounce_gain_grid(scene, tx, 0.5, origin, (n, n), res, min_order=2, max_order=4, n_rays=600_000)
    xs = origin[0] + np.arange(n) * res
    gx, gy = np.meshgrid(xs, xs)
    lam = 299_792_458.0 / F
    ref = (lam / (4 * np.pi * np.linalg.norm(np.stack([gx + tx[0], gy + tx[1], np.full_like(gx, 2.5)]), axis=0))) ** 2
    block = (slice(20, 60), slice(20, 60))  # 5.5 .. 15.25 m: away from the walls' own ray caustics
    assert 10 * np.log10(grid[block].mean()) == pytest.approx(10 * np.log10(ref[block].mean()), abs=0.2)
    # Node by node: ray-count noise only (some 100 rays per node).
    assert np.percentile(np.abs(10 * np.log10(grid[block] / ref[block])), 95) < 1.0
    # Order 1 by the solver's image method by the solver: the first-order images (-x, y), (x, -y) are exact.
    pts = np.array([[8.0, 6.0, 0.5], [12.0, 4.0, 0.5]])
    paths = PathSolver()(scene, TransmitterConfig(position_m=tuple(tx), frequency_hz=F), ReceiverConfig(), pts, max_order=1)
    first = sum((lam / (4 * np.pi * np.linalg.norm(pts - img, axis=1))) ** 2 for img in ([-3.0, 2.0, 3.0], [3.0, -2.0, 3.0]))
    np.testing.assert_allclose(paths.gain_db_by_type["reflection"], 10 * np.log10(first), atol=1e-6)


def _corridor(length_m: float = 40.0, north: str = "metal") -> list[Solid]:
    """A 4 m wide corridor: concrete floor, ceiling and south wall, a ``north`` wall, one parked car."""
    c = length_m / 2
    return [
        Solid("floor", "floor", (c, 0.0, -0.15), (c + 5, 3.0, 0.15), "concrete", 0.3),
        Solid("ceiling", "ceiling", (c, 0.0, 2.75), (c + 5, 3.0, 0.15), "concrete", 0.3),
        Solid("south", "wall", (c, -2.1, 1.3), (c + 5, 0.1, 1.3), "concrete", 0.2),
        Solid("north", "wall", (c, 2.1, 1.3), (c + 5, 0.1, 1.3), north, 0.2),
        Solid("car", "car", (12.0, 0.8, 0.75), (2.25, 0.9, 0.75), "metal", 1.8),
    ]


@pytest.mark.parametrize("max_order", [2, 6])
def test_shot_reflections_are_reciprocal(max_order):
    scene = RadioScene.from_solids(_corridor(), F)
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.uniform(2, 8, 4), rng.uniform(-1.5, 1.5, 4), np.full(4, 1.5)])
    b = np.column_stack([rng.uniform(16, 36, 4), rng.uniform(-1.5, 1.5, 4), np.full(4, 0.8)])

    def gain(tx, rx):
        paths = PathSolver()(scene, TransmitterConfig(position_m=tuple(tx), frequency_hz=F), ReceiverConfig(), rx[None],
                             max_order=max_order, n_rays=250_000)
        return paths.gain_db_by_type["bounce"][0]

    diff = np.array([gain(p, q) - gain(q, p) for p, q in zip(a, b, strict=True)])
    # Each estimate carries ray-count noise (a few rays per node at order 2); a one-way bias would
    # show in the mean.
    assert abs(diff.mean()) < 0.75, diff
    assert np.abs(diff).max() < (3.5 if max_order == 2 else 1.5), diff


def test_power_never_drops_as_the_order_grows():
    layout = bench_layout((30.0, 22.0))
    scene = RadioScene.from_layout(layout, F)
    xs, ys = np.meshgrid(np.arange(1.0, 29.0, 0.5), np.arange(1.0, 21.0, 0.5))
    pts = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.8)])
    tx = TransmitterConfig(position_m=(16.0, 7.5, 1.0), frequency_hz=F)
    prev = None
    for order in range(7):
        g = PathSolver()(scene, tx, ReceiverConfig(), pts, reflection=order > 0, max_order=max(order, 1), n_rays=200_000,
                         grid_resolution_m=0.5).path_gain_db
        if prev is not None:
            ok = np.isfinite(g)
            assert np.all(g[ok] >= prev[ok] - 1e-9), order
            assert np.mean(g[ok] - prev[ok]) > 0.0, order  # each order adds paths somewhere
        prev = g


def _alternate_images(coord, lo, hi, k):
    """Images of ``coord`` after k alternate mirrorings in the planes ``lo`` and ``hi`` (both first planes)."""
    if k == 0:
        return [coord]
    out = []
    for first in (lo, hi):
        c, plane = coord, first
        for _ in range(k):
            c = 2 * plane - c
            plane = hi if plane == lo else lo
        out.append(c)
    return out


def _corridor_series(tx, pts, eta, max_order):
    """Incoherent image series of a rectangular corridor (walls y = +-2, floor z = 0, ceiling z = 2.6,
    all of permittivity ``eta``): every image with ky wall and kz slab bounces, ky + kz <= max_order,
    Friis times prod |R|^2 at its (fixed) incidence angles, TE and TM averaged."""
    lam = 299_792_458.0 / F
    total = np.zeros(len(pts))
    for ky in range(max_order + 1):
        for kz in range(max_order + 1 - ky):
            for y in _alternate_images(tx[1], -2.0, 2.0, ky):
                for z in _alternate_images(tx[2], 0.0, 2.6, kz):
                    v = pts - [tx[0], y, z]
                    d = np.linalg.norm(v, axis=1)
                    refl = 0.0
                    for pol in ("te", "tm"):
                        ry = 10 ** (-fresnel_reflection_loss_db(eta, np.abs(v[:, 1]) / d, pol) / 10)
                        rz = 10 ** (-fresnel_reflection_loss_db(eta, np.abs(v[:, 2]) / d, pol) / 10)
                        refl = refl + 0.5 * ry**ky * rz**kz
                    total += (lam / (4 * np.pi * d)) ** 2 * refl
    return 10 * np.log10(total)


def test_corridor_matches_its_image_series_and_its_exponent_drops_with_the_order():
    scene = RadioScene.from_solids(_corridor(80.0, north="concrete")[:4], F)
    d = np.geomspace(3.0, 70.0, 25)
    pts = np.column_stack([1.0 + d, np.full_like(d, 0.4), np.full_like(d, 0.8)])
    tx = np.array([1.0, -0.5, 1.5])
    dist = np.linalg.norm(pts - tx, axis=1)
    slopes = {}
    for order in (1, 3, 6):
        g = PathSolver()(scene, TransmitterConfig(position_m=tuple(tx), frequency_hz=F), ReceiverConfig(), pts,
                         max_order=order, n_rays=400_000).path_gain_db
        ref = _corridor_series(tx, pts, scene.eta[0], order)
        np.testing.assert_allclose(g, ref, atol=1.0 if order > 1 else 0.05)
        slopes[order] = np.polyfit(10 * np.log10(dist), -g, 1)[0]
        assert slopes[order] == pytest.approx(np.polyfit(10 * np.log10(dist), -ref, 1)[0], abs=0.05)
    # The corridor guides the wave: every extra order makes the exponent shallower than free space.
    assert slopes[6] < slopes[3] < slopes[1] < 2.0, slopes
