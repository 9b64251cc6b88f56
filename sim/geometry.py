"""Views of a layout built from its solids: the radio mesh (trimesh) and the ground-truth occupancy grid.

The MuJoCo view is built by ``sim.garage`` from the same ``Layout.solids()``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from sim.layout import Layout, Solid
from sim.materials import get_material


@dataclass(frozen=True)
class OccupancyGrid:
    """A boolean 2-D grid: ``occupied[iy, ix]`` covers the cell whose centre is
    ``origin_m + (ix + 0.5, iy + 0.5) * resolution_m``."""

    origin_m: tuple[float, float]
    resolution_m: float
    occupied: np.ndarray  # [ny, nx] bool

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    def cell_centers(self) -> np.ndarray:
        """Cell centre coordinates # [ny, nx, 2]."""
        ny, nx = self.occupied.shape
        xs = self.origin_m[0] + (np.arange(nx) + 0.5) * self.resolution_m
        ys = self.origin_m[1] + (np.arange(ny) + 0.5) * self.resolution_m
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx, gy], axis=-1)

    def index(self, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices (iy, ix) of points # [N, 2]; out-of-grid points give indices out of range."""
        xy = np.atleast_2d(np.asarray(xy_m, dtype=float))
        ix = np.floor((xy[:, 0] - self.origin_m[0]) / self.resolution_m).astype(int)
        iy = np.floor((xy[:, 1] - self.origin_m[1]) / self.resolution_m).astype(int)
        return iy, ix

    def is_occupied(self, xy_m: np.ndarray) -> np.ndarray:
        """Occupancy at points # [N, 2] -> [N] bool; points outside the grid count as occupied."""
        iy, ix = self.index(xy_m)
        ny, nx = self.occupied.shape
        ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        out = np.ones(len(ix), dtype=bool)
        out[ok] = self.occupied[iy[ok], ix[ok]]
        return out


def solid_mesh(solid: Solid) -> trimesh.Trimesh:
    """The solid as a closed box mesh in world coordinates."""
    tf = np.eye(4)
    tf[:3, :3] = solid.rotation()
    tf[:3, 3] = solid.center_m
    return trimesh.creation.box(extents=2 * np.asarray(solid.half_size_m), transform=tf)


def radio_mesh(layout: Layout) -> trimesh.Scene:
    """A trimesh scene with one geometry per solid, named ``solid.name``; each geometry's
    ``metadata`` holds ``material``, ``thickness_m`` and ``kind``."""
    scene = trimesh.Scene()
    for s in layout.solids():
        m = solid_mesh(s)
        m.metadata.update({"name": s.name, "material": s.material, "thickness_m": s.thickness_m, "kind": s.kind})
        rgba = (np.array(get_material(s.material).rgba) * 255).astype(np.uint8)
        m.visual.face_colors = np.tile(rgba, (len(m.faces), 1))
        scene.add_geometry(m, geom_name=s.name, node_name=s.name)
    return scene


def export_radio_mesh(layout: Layout, path: str | Path) -> Path:
    """Write the radio scene to PLY, OBJ or GLB (by suffix).

    GLB and OBJ keep one named object per solid; the object name is ``{solid}__{material}`` so
    tools that drop metadata still see the material. PLY (a single mesh) carries a per-face
    ``material`` index and a ``materials.json`` sidecar naming them.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".ply", ".obj", ".glb"):
        raise ValueError(f"unsupported mesh format {path.suffix!r} for {path}; use .ply, .obj or .glb")
    path.parent.mkdir(parents=True, exist_ok=True)
    solids = layout.solids()
    if suffix == ".ply":
        import json

        names = sorted({s.material for s in solids})
        meshes = [solid_mesh(s) for s in solids]
        face_mat = np.concatenate([np.full(len(m.faces), names.index(s.material)) for s, m in zip(solids, meshes, strict=True)])
        merged = trimesh.util.concatenate(meshes)
        merged.metadata["_ply_raw"] = None
        data = trimesh.exchange.ply.export_ply(merged, encoding="ascii")
        # Append the material index as a face property by rewriting the ascii PLY.
        text = data.decode("ascii")
        header, body = text.split("end_header\n", 1)
        lines = body.splitlines()
        nv = len(merged.vertices)
        face_lines = [f"{ln} {face_mat[i]}" for i, ln in enumerate(lines[nv : nv + len(merged.faces)])]
        header = header.replace("property list uchar int vertex_indices\n", "property list uchar int vertex_indices\nproperty uchar material\n")
        header = header + "comment materials " + " ".join(names) + "\n"
        path.write_text(header + "end_header\n" + "\n".join(lines[:nv] + face_lines) + "\n")
        path.with_name(path.stem + ".materials.json").write_text(json.dumps({"materials": names}))
        return path
    scene = trimesh.Scene()
    for s in solids:
        scene.add_geometry(solid_mesh(s), geom_name=f"{s.name}__{s.material}", node_name=f"{s.name}__{s.material}")
    scene.export(path)
    return path


def occupancy_grid(layout: Layout, resolution_m: float = 0.1, z_range_m: tuple[float, float] = (0.05, 1.0)) -> OccupancyGrid:
    """Ground-truth occupancy: a cell is occupied when it overlaps any solid that blocks motion and
    overlaps the height band ``z_range_m`` (the robot's body height). Thin walls are never lost
    between cell centres: each box is grown by half a cell (exact for axis-aligned boxes,
    slightly conservative for rotated ones)."""
    if not resolution_m > 0:
        raise ValueError(f"resolution_m must be positive, got {resolution_m!r}")
    x0, y0, x1, y1 = layout.bounds_m
    nx, ny = int(np.ceil((x1 - x0) / resolution_m)), int(np.ceil((y1 - y0) / resolution_m))
    grid = OccupancyGrid((x0, y0), resolution_m, np.zeros((ny, nx), dtype=bool))
    centers = grid.cell_centers().reshape(-1, 2)
    occ = np.zeros(len(centers), dtype=bool)
    for s in layout.solids():
        if not s.blocks_motion:
            continue
        zmin, zmax = s.center_m[2] - s.half_size_m[2], s.center_m[2] + s.half_size_m[2]
        if zmax < z_range_m[0] or zmin > z_range_m[1]:
            continue
        # Point-in-oriented-rectangle test in the box frame.
        c, si = np.cos(s.yaw_rad), np.sin(s.yaw_rad)
        d = centers - np.asarray(s.center_m[:2])
        u = d[:, 0] * c + d[:, 1] * si
        v = -d[:, 0] * si + d[:, 1] * c
        grow = 0.5 * resolution_m * (abs(c) + abs(si))
        occ |= (np.abs(u) < s.half_size_m[0] + grow) & (np.abs(v) < s.half_size_m[1] + grow)
    return OccupancyGrid((x0, y0), resolution_m, occ.reshape(ny, nx))
