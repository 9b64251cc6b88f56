"""Sionna RT as an optional radio backend (``radio.kind: sionna``, extra ``[sionna]``).

The Sionna scene is built from ``Layout.solids()``: walls, outer walls, floor, ceiling and ramps
as single mid-plane surfaces carrying their full thickness (Sionna charges a surface's thickness at
every crossing, so a closed box wall would be counted twice), pillars and cars as closed boxes whose
faces carry half the thickness each; one ``ITURadioMaterial`` per (material, thickness). The map
comes from ``RadioMapSolver`` on the project's map grid, averaged over a vertically and a
horizontally polarised isotropic antenna pair, and is returned as the same ``SnrMap`` the sensor
reads. Dr.Jit runs on the CPU through LLVM: set ``DRJIT_LIBLLVM_PATH`` to a ``libLLVM.so`` when
it is not found by itself (Debian: ``libllvm19``, ``/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1``).
"""

from __future__ import annotations

import importlib.util
import time

import numpy as np

from sim.layout import Layout, Solid
from sim.radio.config import RadioConfig, RadioConfigError

_SURFACE_KINDS = ("wall", "outer_wall", "floor", "ceiling", "ramp")  # thin: one mid-plane surface
_ITU_NAMES = {"concrete": "concrete", "brick": "brick", "plasterboard": "plasterboard", "drywall": "plasterboard",
              "wood": "wood", "glass": "glass", "metal": "metal"}  # project material -> ITU-R P.2040 name in sionna-rt
_CUBE = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)  # [8, 3]
_CUBE_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.uint32)  # [12, 3]


def sionna_available() -> bool:
    """True when the ``[sionna]`` extra (sionna-rt) is installed."""
    return importlib.util.find_spec("sionna.rt") is not None


def _import_sionna():
    if not sionna_available():
        raise RadioConfigError("radio.kind is 'sionna' but sionna-rt is not installed: pip install 'radio-seeker[sionna]'")
    try:
        import mitsuba as mi
        import sionna.rt as rt
    except (ImportError, RuntimeError, OSError) as e:  # Dr.Jit without an LLVM library
        raise RadioConfigError(
            f"radio.kind is 'sionna' but sionna-rt failed to load ({e}); on a CPU set DRJIT_LIBLLVM_PATH to a libLLVM.so"
        ) from None
    return mi, rt


def solid_surfaces(solid: Solid) -> tuple[np.ndarray, np.ndarray, float]:
    """The triangles Sionna sees for ``solid``: (vertices [V, 3], faces [F, 3], thickness per crossing [m]).

    Thin solids (walls, slabs, ramps) are their mid-plane, normal to their thinnest box axis, with
    the full thickness; pillars and cars are closed boxes with half the thickness on each face."""
    rot, c, h = solid.rotation(), np.asarray(solid.center_m), np.asarray(solid.half_size_m)
    if solid.kind in _SURFACE_KINDS:
        thin = int(np.argmin(h))
        a, b = [k for k in range(3) if k != thin]
        quad = np.zeros((4, 3))
        quad[:, a] = [-h[a], h[a], h[a], -h[a]]
        quad[:, b] = [-h[b], -h[b], h[b], h[b]]
        return c + quad @ rot.T, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32), float(solid.thickness_m)
    return c + (_CUBE * h) @ rot.T, _CUBE_FACES, 0.5 * float(solid.thickness_m)


def build_scene(layout: Layout, frequency_hz: float):
    """A ``sionna.rt.Scene`` of the layout's solids at ``frequency_hz`` (no transmitter yet)."""
    mi, rt = _import_sionna()
    scene = rt.load_scene(None)
    scene.frequency = float(frequency_hz)
    materials: dict[tuple[str, float], object] = {}
    objects = []
    for s in layout.solids():
        verts, faces, thickness = solid_surfaces(s)
        key = (s.material, round(thickness, 6))
        if key not in materials:
            materials[key] = rt.ITURadioMaterial(f"{s.material}_{len(materials)}", _ITU_NAMES[s.material], thickness=thickness)
        mesh = mi.Mesh(s.name, len(verts), len(faces), has_vertex_normals=False, has_vertex_texcoords=False)
        params = mi.traverse(mesh)
        params["vertex_positions"] = mi.Float(verts.astype(np.float32).ravel())
        params["faces"] = mi.UInt32(faces.ravel())
        params.update()
        objects.append(rt.SceneObject(mi_mesh=mesh, name=s.name, radio_material=materials[key]))
    scene.edit(add=objects)
    return scene


def sionna_path_gain_grid(layout: Layout, config: RadioConfig, height_m: float, origin_m: tuple[float, float],
                          shape: tuple[int, int], resolution_m: float) -> tuple[np.ndarray, float]:
    """Sionna's path gain [linear] on the map grid (nodes ``origin_m + (ix, iy) * resolution_m`` at
    z = ``height_m``) # [ny, nx], averaged over V and H polarisation, and the solver time [s]."""
    mi, rt = _import_sionna()
    sc = config.sionna
    scene = build_scene(layout, config.transmitter.frequency_hz)
    scene.rx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.add(rt.Transmitter(name="tx", position=mi.Point3f(*map(float, config.transmitter.position_m))))
    ny, nx = shape
    center = mi.Point3f(origin_m[0] + (nx - 1) * resolution_m / 2, origin_m[1] + (ny - 1) * resolution_m / 2, float(height_m))
    solver = rt.RadioMapSolver()
    total = np.zeros(shape)
    t0 = time.perf_counter()
    for pol in ("V", "H"):
        scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization=pol)
        rm = solver(scene, center=center, orientation=mi.Point3f(0, 0, 0), size=mi.Point2f(nx * resolution_m, ny * resolution_m),
                    cell_size=mi.Point2f(resolution_m, resolution_m), samples_per_tx=sc.samples_per_tx, max_depth=sc.max_depth,
                    los=True, specular_reflection=True, refraction=True, diffraction=sc.diffraction, seed=sc.seed)
        pg = np.asarray(rm.path_gain.numpy())[0]  # [ny', nx'] cells, y up
        if pg.shape != shape:
            raise RadioConfigError(f"Sionna returned a {pg.shape} radio map for a {shape} grid")
        total += 0.5 * pg
    return total, time.perf_counter() - t0
