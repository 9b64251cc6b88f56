"""Layout schema, its expansion into solids and the mesh/occupancy views (independent checks)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from pydantic import ValidationError

from sim.geometry import export_radio_mesh, occupancy_grid, radio_mesh
from sim.layout import Car, CarRow, Layout, Opening, PillarGrid, Ramp, Wall


def _layout(**kw) -> Layout:
    base = dict(footprint={"size_x_m": 20.0, "size_y_m": 12.0})
    base.update(kw)
    return Layout(**base)


def test_outer_walls_enclose_the_footprint_with_openings():
    lay = _layout(outer_walls={"thickness_m": 0.3, "openings": {"south": [Opening(center_m=10.0, width_m=2.0)]}})
    walls = [s for s in lay.solids() if s.kind == "outer_wall"]
    grid = occupancy_grid(lay, 0.1)
    # The opening at x in [9, 11] on the south side is free; the rest of the south wall is not.
    assert not grid.is_occupied(np.array([[10.0, 0.15]]))[0]
    assert grid.is_occupied(np.array([[5.0, 0.15], [15.0, 0.15], [0.15, 6.0], [19.85, 6.0], [10.0, 11.85]])).all()
    # Two south segments (split by the opening) plus north, west, east.
    assert len(walls) == 5


def test_wall_opening_splits_the_wall_and_leaves_a_gap():
    lay = _layout(walls=[Wall(start_m=(10, 1), end_m=(10, 11), thickness_m=0.2, openings=[Opening(center_m=5.0, width_m=1.0)])])
    segs = [s for s in lay.solids() if s.kind == "wall"]
    assert len(segs) == 2
    lengths = sorted(2 * s.half_size_m[0] for s in segs)
    assert lengths == pytest.approx([4.5, 4.5])
    grid = occupancy_grid(lay, 0.05)
    assert grid.is_occupied(np.array([[10.0, 3.0], [10.0, 9.0]])).all()
    assert not grid.is_occupied(np.array([[10.0, 6.0]]))[0]


def test_rotated_car_occupies_its_rectangle():
    lay = _layout(cars=[Car(center_m=(8, 6), yaw_deg=30.0, size_m=(4.0, 2.0, 1.5))])
    grid = occupancy_grid(lay, 0.05)
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    along = np.array([8 + 1.8 * c, 6 + 1.8 * s])  # inside, near the front
    across = np.array([8 - 1.3 * s, 6 + 1.3 * c])  # outside, beside it
    assert grid.is_occupied(along[None])[0]
    assert not grid.is_occupied(across[None])[0]


def test_car_row_expands_with_spacing_and_skips():
    lay = _layout(car_rows=[CarRow(start_m=(3, 4), count=4, spacing_m=3.0, skip=[1], size_m=(4.0, 1.8, 1.5))])
    cars = [s for s in lay.solids() if s.kind == "car"]
    assert [round(c.center_m[0], 6) for c in cars] == [3.0, 9.0, 12.0]


def test_radio_mesh_ray_hits_pillar_where_the_grid_says():
    lay = _layout(pillars=[PillarGrid(origin_m=(6, 6), spacing_m=(8, 8), count=(1, 1), size_m=0.6)])
    scene = radio_mesh(lay)
    mesh = scene.geometry["pillar_0_0_0"]
    assert mesh.metadata["material"] == "concrete"
    locs, _, _ = mesh.ray.intersects_location([[2.0, 6.0, 1.0]], [[1.0, 0.0, 0.0]])
    assert min(locs[:, 0]) == pytest.approx(5.7, abs=1e-9)
    grid = occupancy_grid(lay, 0.1)
    assert grid.is_occupied(np.array([[6.0, 6.0], [5.75, 6.25]])).all()
    assert not grid.is_occupied(np.array([[5.5, 6.0], [6.5, 6.0]])).any()


def test_ramp_top_surface_rises_from_floor_to_rise():
    lay = _layout(ramps=[Ramp(center_m=(10, 6), length_m=6.0, width_m=3.0, rise_m=1.0, thickness_m=0.2)])
    mesh = radio_mesh(lay).geometry["ramp_0"]
    hits = []
    for x in (7.5, 10.0, 12.5):
        locs, _, _ = mesh.ray.intersects_location([[x, 6.0, 5.0]], [[0.0, 0.0, -1.0]])
        hits.append(locs[:, 2].max())
    expected = [1.0 / 6.0 * (x - 7.0) for x in (7.5, 10.0, 12.5)]
    assert hits == pytest.approx(expected, abs=1e-6)
    # Ramps are drivable: not obstacles in the occupancy grid.
    assert not occupancy_grid(lay, 0.2).is_occupied(np.array([[10.0, 6.0]]))[0]


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        (dict(walls=[Wall(start_m=(6, 1), end_m=(6, 11))], pillars=[PillarGrid(origin_m=(6, 6), spacing_m=(4, 4), count=(1, 1))]), "pillars[0]"),
        (dict(pillars=[PillarGrid(origin_m=(30, 6), spacing_m=(4, 4), count=(1, 1))]), "outside the footprint"),
        (dict(cars=[Car(center_m=(10, 6))], walls=[Wall(start_m=(10, 1), end_m=(10, 11))]), "car"),
        (dict(walls=[Wall(start_m=(5, 5), end_m=(5, 5))]), "zero-length"),
        (dict(walls=[Wall(start_m=(2, 2), end_m=(8, 2), openings=[Opening(center_m=7.0, width_m=3.0)])]), "walls[0].openings[0]"),
    ],
)
def test_bad_layouts_name_the_field(kwargs, needle):
    with pytest.raises(ValidationError) as err:
        _layout(**kwargs)
    assert needle in str(err.value)


def test_negative_size_and_unknown_material_are_rejected():
    with pytest.raises(ValidationError, match="size_x_m"):
        Layout(footprint={"size_x_m": -5.0})
    with pytest.raises(ValidationError, match="unknown material 'cheese'"):
        Wall(start_m=(0, 0), end_m=(1, 0), material="cheese")
    with pytest.raises(ValidationError, match="extra"):
        Layout(pilars=[])


def test_is_free_respects_radius_and_walls():
    lay = _layout(pillars=[PillarGrid(origin_m=(6, 6), spacing_m=(4, 4), count=(1, 1), size_m=0.6)])
    assert lay.is_free(3.0, 3.0, 0.4)
    assert not lay.is_free(6.0, 6.0, 0.0)
    assert not lay.is_free(6.6, 6.0, 0.4)  # disc touches the pillar
    assert not lay.is_free(0.2, 6.0, 0.0)  # inside the outer wall
    assert not lay.is_free(-1.0, 6.0, 0.0)


@pytest.mark.parametrize("suffix", [".glb", ".obj", ".ply"])
def test_mesh_export_keeps_materials(tmp_path, suffix):
    lay = _layout(cars=[Car(center_m=(8, 6))], pillars=[PillarGrid(origin_m=(14, 6), spacing_m=(4, 4), count=(1, 1))])
    path = export_radio_mesh(lay, tmp_path / f"garage{suffix}")
    assert path.exists()
    if suffix == ".ply":
        text = path.read_text()
        assert "property uchar material" in text and "comment materials concrete metal" in text
        loaded = trimesh.load(path, process=False)
        assert len(loaded.faces) == 12 * len(lay.solids())
    elif suffix == ".obj":
        names = [ln[2:].strip() for ln in path.read_text().splitlines() if ln.startswith("o ")]
        assert len(names) == len(lay.solids())
    else:
        names = list(trimesh.load(path).geometry)
    if suffix != ".ply":
        assert "car_0__metal" in names and "pillar_0_0_0__concrete" in names
    with pytest.raises(ValueError, match="unsupported mesh format"):
        export_radio_mesh(lay, tmp_path / "garage.stl")
