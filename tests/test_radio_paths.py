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
)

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
        on = PathSolver()(scene, _TX, ReceiverConfig(), _INSIDE, diffraction=True).path_gain_db
        off = PathSolver()(scene, _TX, ReceiverConfig(), _INSIDE, diffraction=False).path_gain_db
        # No edge of the closed outline lets power in: diffraction adds nothing measurable, and
        # every point inside lies at least 60 dB below free space.
        assert np.max(on - off) < 0.1, (order, np.max(on - off))
        assert np.all(on < friis - 60.0), (order, np.max(on - friis))
        if reference is None:
            reference = on
        np.testing.assert_allclose(on, reference, atol=1e-6)
