"""Garage layout: the single source of truth for the MuJoCo arena, the radio mesh and the occupancy grid.

A layout is data (a section of a scenario file). ``Layout.solids()`` expands it into oriented boxes
(``Solid``); every view of the garage is built from those boxes and nothing else:
``sim.garage`` (MJCF), ``sim.geometry.radio_mesh`` (trimesh), ``sim.geometry.occupancy_grid``.

World frame: origin at the footprint's minimum corner, x east, y north, z up, floor at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator, model_validator

from sim.materials import MATERIALS

Side = Literal["south", "north", "west", "east"]  # y = 0, y = size_y, x = 0, x = size_x


class LayoutError(ValueError):
    """A layout that does not fit; the message names the field and the value."""


# The largest layout accepted: solids after expansion (pillar grids and car rows counted one by
# one). Checks and builds are near-linear; the limit keeps a typo (a count of 10**6) from hanging.
MAX_SOLIDS = 20_000
# Car yaw convention, for ``cars[]`` and ``car_rows[]`` alike: the car's long axis, degrees
# counter-clockwise from +x (world frame); 90 = nose north, a bay across a row that runs along x.
CAR_YAW_DEG = 90.0


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _check_material(v: str) -> str:
    if v not in MATERIALS:
        raise ValueError(f"unknown material {v!r}; known: {', '.join(sorted(MATERIALS))}")
    return v


MaterialName = Annotated[str, AfterValidator(_check_material)]


class Opening(_Model):
    """A gap in a wall (door, passage): ``center_m`` along the wall from its start, ``width_m`` wide."""

    center_m: float = Field(description="position of the gap centre along the wall from its start [m]")
    width_m: float = Field(gt=0, description="gap width [m]")


class OuterWalls(_Model):
    thickness_m: float = Field(0.3, gt=0, description="outer wall thickness [m], built inside the footprint")
    material: MaterialName = Field("concrete", description="radio material of the outer walls")
    openings: dict[Side, list[Opening]] = Field(
        default_factory=dict, description="gaps per side; positions measured from the side's west/south end"
    )


class Footprint(_Model):
    size_x_m: float = Field(60.0, gt=0, description="garage extent along x [m]")
    size_y_m: float = Field(40.0, gt=0, description="garage extent along y [m]")
    ceiling_height_m: float = Field(2.6, gt=0.5, description="clear height floor to ceiling [m]")
    slab_thickness_m: float = Field(0.3, gt=0, description="floor and ceiling slab thickness [m]")
    floor_material: MaterialName = "concrete"
    ceiling_material: MaterialName = "concrete"
    ceiling: bool = Field(True, description="model the ceiling slab (radio reflections; not rendered opaque)")


class PillarGrid(_Model):
    """Square pillars on a regular grid; ``skip`` removes grid cells by (i, j) index."""

    origin_m: tuple[float, float] = Field(description="centre of pillar (0, 0) [m]")
    spacing_m: tuple[float, float] = Field(description="grid spacing along x and y [m]")
    count: tuple[int, int] = Field(description="number of pillars along x and y")
    size_m: float = Field(0.6, gt=0, description="pillar side length [m]")
    material: MaterialName = "concrete"
    skip: list[tuple[int, int]] = Field(default_factory=list)

    @field_validator("spacing_m")
    @classmethod
    def _pos_spacing(cls, v):
        if v[0] <= 0 or v[1] <= 0:
            raise ValueError(f"spacing must be positive, got {v}")
        return v

    @field_validator("count")
    @classmethod
    def _pos_count(cls, v):
        if v[0] < 0 or v[1] < 0:
            raise ValueError(f"count must be non-negative, got {v}")
        return v


class Wall(_Model):
    """A straight interior wall from ``start_m`` to ``end_m`` (centre line), with optional openings."""

    start_m: tuple[float, float]
    end_m: tuple[float, float]
    thickness_m: float = Field(0.2, gt=0)
    height_m: float | None = Field(None, gt=0, description="defaults to the ceiling height")
    material: MaterialName = "concrete"
    openings: list[Opening] = Field(default_factory=list)


class Car(_Model):
    """A parked car as a box: ``center_m`` on the floor, ``yaw_deg`` its long axis (``CAR_YAW_DEG``)."""

    center_m: tuple[float, float]
    yaw_deg: float = Field(CAR_YAW_DEG, description="car long axis, degrees counter-clockwise from +x")
    size_m: tuple[float, float, float] = Field((4.5, 1.8, 1.5), description="length, width, height [m]")
    material: MaterialName = "metal"


class CarRow(_Model):
    """``count`` cars side by side from ``start_m`` along ``direction_deg``, every ``spacing_m``."""

    start_m: tuple[float, float]
    direction_deg: float = 0.0
    count: int = Field(ge=0)
    spacing_m: float = Field(2.6, gt=0)
    yaw_deg: float = Field(CAR_YAW_DEG, description="every car's long axis, degrees counter-clockwise from +x (not from the row)")
    size_m: tuple[float, float, float] = (4.5, 1.8, 1.5)
    material: MaterialName = "metal"
    skip: list[int] = Field(default_factory=list, description="empty bays (indices)")


class Ramp(_Model):
    """An inclined slab rising ``rise_m`` along its length (direction ``yaw_deg``)."""

    center_m: tuple[float, float]
    length_m: float = Field(gt=0)
    width_m: float = Field(gt=0)
    rise_m: float = Field(gt=0)
    yaw_deg: float = 0.0
    thickness_m: float = Field(0.2, gt=0)
    material: MaterialName = "concrete"

    @property
    def slope_rad(self) -> float:
        return math.atan2(self.rise_m, self.length_m)


SolidKind = Literal["outer_wall", "wall", "pillar", "car", "ramp", "floor", "ceiling"]


@dataclass(frozen=True)
class Solid:
    """An oriented box with a radio material: the unit every view is built from.

    ``center_m`` [3] world position, ``half_size_m`` [3] half extents in the box frame,
    ``yaw_rad`` about z then ``pitch_rad`` about the box's own y axis.
    ``thickness_m`` is the radio thickness (the wall's thickness; a pillar's side).
    ``source`` names the layout field it came from (``car_rows[2] bay 5``), for messages.
    """

    name: str
    kind: SolidKind
    center_m: tuple[float, float, float]
    half_size_m: tuple[float, float, float]
    material: str
    thickness_m: float
    yaw_rad: float = 0.0
    pitch_rad: float = 0.0
    source: str = ""

    def rotation(self) -> np.ndarray:
        """Box-to-world rotation matrix # [3, 3]."""
        cy, sy = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        return rz @ ry

    def footprint_polygon(self) -> np.ndarray:
        """Corners of the box's horizontal projection # [4, 2] (pitch ignored: ramps are not walls)."""
        hx, hy = self.half_size_m[0] * math.cos(self.pitch_rad), self.half_size_m[1]
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center_m[:2])

    @property
    def blocks_motion(self) -> bool:
        """Obstacles for the robot: everything except floor, ceiling and (drivable) ramps."""
        return self.kind not in ("floor", "ceiling", "ramp")


class Layout(_Model):
    """A parking garage: footprint, outer walls, pillar grid, interior walls, cars and ramps."""

    name: str = "garage"
    footprint: Footprint = Field(default_factory=Footprint)
    outer_walls: OuterWalls = Field(default_factory=OuterWalls)
    pillars: list[PillarGrid] = Field(default_factory=list, max_length=MAX_SOLIDS)
    walls: list[Wall] = Field(default_factory=list, max_length=MAX_SOLIDS)
    cars: list[Car] = Field(default_factory=list, max_length=MAX_SOLIDS)
    car_rows: list[CarRow] = Field(default_factory=list, max_length=MAX_SOLIDS)
    ramps: list[Ramp] = Field(default_factory=list, max_length=MAX_SOLIDS)

    @model_validator(mode="after")
    def _check_fit(self) -> Layout:
        check_layout(self)
        return self

    # ---- expansion -----------------------------------------------------------------------
    def solids(self) -> list[Solid]:
        """All solids of the garage, floor and ceiling included, with unique names."""
        return _expand(self)

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the footprint [m]."""
        return (0.0, 0.0, self.footprint.size_x_m, self.footprint.size_y_m)

    def is_free(self, x_m: float, y_m: float, radius_m: float = 0.0) -> bool:
        """True when a disc of ``radius_m`` at (x, y) is inside the walls and clear of obstacles."""
        from shapely.geometry import Point, Polygon

        t = self.outer_walls.thickness_m
        fx, fy = self.footprint.size_x_m, self.footprint.size_y_m
        if not (t + radius_m <= x_m <= fx - t - radius_m and t + radius_m <= y_m <= fy - t - radius_m):
            return False
        disc = Point(x_m, y_m).buffer(radius_m) if radius_m > 0 else Point(x_m, y_m)
        return not any(
            Polygon(s.footprint_polygon()).intersects(disc)
            for s in self.solids()
            if s.blocks_motion and s.kind != "outer_wall"
        )


# ---- expansion into solids ----------------------------------------------------------------


def _wall_segments(start, end, openings: list[Opening], field: str) -> list[tuple[float, float]]:
    """Solid intervals [a, b] along a wall of given length after cutting the openings."""
    length = math.dist(start, end)
    cuts = sorted((o.center_m - o.width_m / 2, o.center_m + o.width_m / 2) for o in openings)
    for i, (a, b) in enumerate(cuts):
        if a < -1e-9 or b > length + 1e-9:
            raise LayoutError(
                f"{field}.openings[{i}]: opening [{a:.2f}, {b:.2f}] m lies outside the wall of length {length:.2f} m"
            )
    segments, pos = [], 0.0
    for a, b in cuts:
        if a > pos:
            segments.append((pos, a))
        pos = max(pos, b)
    if pos < length:
        segments.append((pos, length))
    return [(a, b) for a, b in segments if b - a > 1e-6]


def _expand(layout: Layout) -> list[Solid]:
    fp, ow = layout.footprint, layout.outer_walls
    fx, fy, h = fp.size_x_m, fp.size_y_m, fp.ceiling_height_m
    st = fp.slab_thickness_m
    out: list[Solid] = [
        Solid("floor", "floor", (fx / 2, fy / 2, -st / 2), (fx / 2, fy / 2, st / 2), fp.floor_material, st, source="footprint")
    ]
    if fp.ceiling:
        out.append(Solid("ceiling", "ceiling", (fx / 2, fy / 2, h + st / 2), (fx / 2, fy / 2, st / 2), fp.ceiling_material, st,
                         source="footprint"))
    t = ow.thickness_m
    # Outer walls, inside the footprint; south/north span the full width, west/east fit between.
    sides = {
        "south": ((0.0, t / 2), (fx, t / 2)),
        "north": ((0.0, fy - t / 2), (fx, fy - t / 2)),
        "west": ((t / 2, t), (t / 2, fy - t)),
        "east": ((fx - t / 2, t), (fx - t / 2, fy - t)),
    }
    for side, (a, b) in sides.items():
        openings = list(ow.openings.get(side, []))
        if side in ("west", "east"):  # positions are from the footprint corner; the wall starts at y = t
            openings = [Opening(center_m=o.center_m - t, width_m=o.width_m) for o in openings]
        for k, seg in enumerate(_wall_segments(a, b, openings, f"outer_walls.openings.{side}")):
            out.append(_wall_solid(f"outer_{side}_{k}", "outer_wall", a, b, seg, t, h, ow.material, f"outer_walls ({side})"))
    for i, g in enumerate(layout.pillars):
        skip = set(map(tuple, g.skip))
        for ix in range(g.count[0]):
            for iy in range(g.count[1]):
                if (ix, iy) in skip:
                    continue
                cx, cy = g.origin_m[0] + ix * g.spacing_m[0], g.origin_m[1] + iy * g.spacing_m[1]
                s = g.size_m / 2
                out.append(Solid(f"pillar_{i}_{ix}_{iy}", "pillar", (cx, cy, h / 2), (s, s, h / 2), g.material, g.size_m,
                                 source=f"pillars[{i}] pillar ({ix}, {iy})"))
    for i, w in enumerate(layout.walls):
        wh = w.height_m or h
        for k, seg in enumerate(_wall_segments(w.start_m, w.end_m, list(w.openings), f"walls[{i}]")):
            out.append(_wall_solid(f"wall_{i}_{k}", "wall", w.start_m, w.end_m, seg, w.thickness_m, wh, w.material, f"walls[{i}]"))
    cars = [(f"car_{i}", f"cars[{i}]", c) for i, c in enumerate(layout.cars)]
    for j, r in enumerate(layout.car_rows):
        d = math.radians(r.direction_deg)
        skip = set(r.skip)
        for k in range(r.count):
            if k in skip:
                continue
            center = (r.start_m[0] + k * r.spacing_m * math.cos(d), r.start_m[1] + k * r.spacing_m * math.sin(d))
            car = Car(center_m=center, yaw_deg=r.yaw_deg, size_m=r.size_m, material=r.material)
            cars.append((f"car_row{j}_bay{k}", f"car_rows[{j}] bay {k}", car))
    for name, source, c in cars:
        L, W, H = c.size_m
        out.append(Solid(name, "car", (c.center_m[0], c.center_m[1], H / 2), (L / 2, W / 2, H / 2), c.material, W,
                         math.radians(c.yaw_deg), source=source))
    for i, r in enumerate(layout.ramps):
        slope = r.slope_rad
        half_len = math.hypot(r.length_m, r.rise_m) / 2
        # The top surface passes through z = 0 at the low end and z = rise at the high end, so the
        # box centre sits half a thickness below it along the tilted normal.
        yaw = math.radians(r.yaw_deg)
        back = (r.thickness_m / 2) * math.sin(slope)
        cx, cy = r.center_m[0] + back * math.cos(yaw), r.center_m[1] + back * math.sin(yaw)
        cz = r.rise_m / 2 - (r.thickness_m / 2) * math.cos(slope)
        out.append(
            Solid(
                f"ramp_{i}", "ramp", (cx, cy, cz), (half_len, r.width_m / 2, r.thickness_m / 2),
                r.material, r.thickness_m, math.radians(r.yaw_deg), -slope, source=f"ramps[{i}]",
            )
        )
    return out


def _wall_solid(name, kind, start, end, seg, thickness, height, material, source) -> Solid:
    (x0, y0), (x1, y1) = start, end
    length = math.dist(start, end)
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    mid = (seg[0] + seg[1]) / 2
    return Solid(
        name, kind, (x0 + ux * mid, y0 + uy * mid, height / 2), ((seg[1] - seg[0]) / 2, thickness / 2, height / 2),
        material, thickness, math.atan2(uy, ux), source=source,
    )


# ---- validation ----------------------------------------------------------------------------

# Kinds checked against each other; ramps are drivable slabs and only have to fit the footprint.
_OBSTACLES = ("outer_wall", "wall", "pillar", "car")
_AREA_EPS_M2 = 1e-6  # touching solids share an edge (zero area); anything above overlaps


def count_solids(layout: Layout) -> int:
    """How many solids ``layout.solids()`` would make, counted without building them."""
    n = 2 + 4 * (1 + max((len(v) for v in layout.outer_walls.openings.values()), default=0))
    n += sum(g.count[0] * g.count[1] for g in layout.pillars)
    n += sum(1 + len(w.openings) for w in layout.walls)
    n += len(layout.cars) + sum(r.count for r in layout.car_rows) + len(layout.ramps)
    return n


def check_layout(layout: Layout) -> None:
    """Raise ``LayoutError`` naming the field and value when the layout does not fit together:
    every solid inside the footprint, no two obstacles overlapping (walls may meet or cross at a
    junction), at most ``MAX_SOLIDS`` solids. Near-linear in the number of solids (STRtree)."""
    from shapely import STRtree
    from shapely.geometry import Polygon, box

    fp = layout.footprint
    t = layout.outer_walls.thickness_m
    if 2 * t >= min(fp.size_x_m, fp.size_y_m):
        raise LayoutError(f"outer_walls.thickness_m={t} leaves no interior in a {fp.size_x_m} x {fp.size_y_m} m footprint")
    n = count_solids(layout)
    if n > MAX_SOLIDS:
        raise LayoutError(f"layout: {n} solids (pillars, walls, cars, ramps) exceed the limit of {MAX_SOLIDS}")
    for i, w in enumerate(layout.walls):
        if math.dist(w.start_m, w.end_m) < 1e-6:
            raise LayoutError(f"walls[{i}]: start_m == end_m == {w.start_m}: zero-length wall")
    inside = box(0.0, 0.0, fp.size_x_m, fp.size_y_m).buffer(1e-6)
    solids = [s for s in _expand(layout) if s.kind in _OBSTACLES or s.kind == "ramp"]
    polys = [Polygon(s.footprint_polygon()) for s in solids]
    for s, p in zip(solids, polys, strict=True):
        if not inside.contains(p):
            raise LayoutError(f"{s.source}: {s.name} at {_xy(s)} m lies outside the footprint {fp.size_x_m} x {fp.size_y_m} m")
    obstacles = [(s, p) for s, p in zip(solids, polys, strict=True) if s.kind in _OBSTACLES]
    tree = STRtree([p for _, p in obstacles])
    left, right = tree.query([p for _, p in obstacles], predicate="intersects")
    for i, j in sorted(zip(left.tolist(), right.tolist(), strict=True)):
        if i >= j:
            continue
        (a, pa), (b, pb) = obstacles[i], obstacles[j]
        if a.kind == "outer_wall" and b.kind == "outer_wall":
            continue  # the four sides meet at the corners by construction
        overlap = pa.intersection(pb)
        if overlap.area <= _AREA_EPS_M2 or _is_junction(a, b, overlap):
            continue
        if _KIND_ORDER[b.kind] < _KIND_ORDER[a.kind]:
            a, b = b, a  # name the solid the user placed (a car, not the wall it hits) first
        other = f"{b.kind} {b.name}" if a.kind == b.kind else b.name
        verb = "overlaps" if a.kind == b.kind else "intersects"
        where = "the outer wall" if b.kind == "outer_wall" else f"{other} ({b.source})"
        raise LayoutError(f"{a.source}: {a.kind} {a.name} at {_xy(a)} m {verb} {where} at {_xy(b)} m")


_KIND_ORDER = {"car": 0, "pillar": 1, "wall": 2, "outer_wall": 3}


def _is_junction(a: Solid, b: Solid, overlap) -> bool:
    """Walls meeting at a corner, a T or a cross share a patch about as long as they are thick;
    a longer shared stretch is two walls on top of each other."""
    if {a.kind, b.kind} - {"wall", "outer_wall"}:
        return False
    rect = overlap.minimum_rotated_rectangle
    xs, ys = rect.exterior.coords.xy
    longest = max(math.dist((xs[k], ys[k]), (xs[k + 1], ys[k + 1])) for k in range(len(xs) - 1))
    return longest <= 2.0 * max(a.thickness_m, b.thickness_m) + 1e-6


def _xy(s: Solid) -> tuple[float, float]:
    return (round(s.center_m[0], 2), round(s.center_m[1], 2))
