"""SNR maps: the ray-traced ground truth on a grid (cached on disk), surveyed maps read from files,
bilinear sampling, and ``SnrField`` (noise-free SNR at points, exact or from a map).

Grid convention: ``snr_db[iy, ix]`` is the value at node ``origin_m + (ix, iy) * resolution_m``;
values between nodes are bilinear; points beyond the outermost nodes take the edge value (clamped).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.layout import Layout
from sim.radio.config import RadioConfig, RadioConfigError
from sim.radio.scene import RadioScene
from sim.radio.solver import NO_PATH_DB, PathSolver, check_points, check_transmitter

_CACHE_VERSION = "radio-map-v5"  # bump when the propagation model changes, to invalidate caches


@dataclass(frozen=True, eq=False)
class SnrMap:
    """A noise-free SNR grid [dB]: NaN exactly where ``inside_solid`` (or where a survey has no data).

    ``gain_db_by_type`` holds per-path-type path gains on the same grid (ray-traced maps only);
    ``info`` is JSON-able metadata (cache key, timings)."""

    snr_db: np.ndarray  # [ny, nx]
    inside_solid: np.ndarray  # [ny, nx] bool
    origin_m: tuple[float, float]
    resolution_m: float
    height_m: float | None = None
    transmitter_m: tuple[float, float, float] | None = None
    gain_db_by_type: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        snr = np.asarray(self.snr_db, dtype=float)
        if snr.ndim != 2 or min(snr.shape) < 2:
            raise RadioConfigError(f"snr_db must be a 2-D grid of at least 2 x 2 nodes, got shape {snr.shape}")
        inside = np.asarray(self.inside_solid, dtype=bool)
        if inside.shape != snr.shape:
            raise RadioConfigError(f"inside_solid shape {inside.shape} differs from snr_db shape {snr.shape}")
        if not (np.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise RadioConfigError(f"resolution_m must be positive, got {self.resolution_m!r}")
        if len(self.origin_m) != 2 or not all(np.isfinite(self.origin_m)):
            raise RadioConfigError(f"origin_m must be 2 finite numbers, got {self.origin_m!r}")
        if np.isinf(snr).any():
            raise RadioConfigError("snr_db contains infinite values")
        inside = inside | np.isnan(snr)  # no value means no sample there
        if inside.all():
            raise RadioConfigError("snr_db has no finite value")
        snr = np.where(inside, np.nan, snr)
        object.__setattr__(self, "snr_db", snr)
        object.__setattr__(self, "inside_solid", inside)
        object.__setattr__(self, "origin_m", (float(self.origin_m[0]), float(self.origin_m[1])))
        object.__setattr__(self, "resolution_m", float(self.resolution_m))

    @property
    def shape(self) -> tuple[int, int]:
        return self.snr_db.shape

    def node_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """Node x coordinates [nx] and y coordinates [ny] [m]."""
        ny, nx = self.shape
        return (self.origin_m[0] + np.arange(nx) * self.resolution_m, self.origin_m[1] + np.arange(ny) * self.resolution_m)

    def interpolate(self, points_m) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear SNR at points # [N, 2] or [N, 3] (z ignored) -> (snr_db [N], inside_solid [N]).

        A point is inside a solid when its nearest node is; its value is then NaN. Elsewhere corners
        inside solids are left out and the remaining weights renormalised (no NaN leaks across walls)."""
        p = np.asarray(points_m, dtype=float)
        if p.ndim == 1:
            p = p[None]
        if p.ndim != 2 or p.shape[1] not in (2, 3) or not np.all(np.isfinite(p)):
            raise RadioConfigError(f"points_m must be finite with shape [N, 2] or [N, 3], got shape {p.shape}")
        ny, nx = self.shape
        fx = np.clip((p[:, 0] - self.origin_m[0]) / self.resolution_m, 0.0, nx - 1.0)
        fy = np.clip((p[:, 1] - self.origin_m[1]) / self.resolution_m, 0.0, ny - 1.0)
        ix = np.minimum(fx.astype(int), nx - 2)
        iy = np.minimum(fy.astype(int), ny - 2)
        wx, wy = fx - ix, fy - iy
        vals = np.stack([self.snr_db[iy, ix], self.snr_db[iy, ix + 1], self.snr_db[iy + 1, ix], self.snr_db[iy + 1, ix + 1]])
        w = np.stack([(1 - wx) * (1 - wy), wx * (1 - wy), (1 - wx) * wy, wx * wy])
        ok = np.isfinite(vals)
        wsum = np.where(ok, w, 0.0).sum(axis=0)
        num = np.where(ok, w * np.where(ok, vals, 0.0), 0.0).sum(axis=0)
        inside = self.inside_solid[np.floor(fy + 0.5).astype(int), np.floor(fx + 0.5).astype(int)] | (wsum <= 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.where(inside, np.nan, num / np.where(wsum > 0, wsum, 1.0))
        return out, inside

    # ---- persistence -----------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the map as NPZ (the same format ``load_snr_map_file`` reads)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        extra = {f"gain_db_{k}": v for k, v in self.gain_db_by_type.items()}
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
        np.savez_compressed(
            tmp, snr_db=self.snr_db, inside_solid=self.inside_solid, origin_m=np.asarray(self.origin_m),
            resolution_m=self.resolution_m, height_m=np.nan if self.height_m is None else self.height_m,
            transmitter_m=np.full(3, np.nan) if self.transmitter_m is None else np.asarray(self.transmitter_m),
            info=json.dumps(self.info), **extra,
        )
        os.replace(tmp, path)  # atomic: a concurrent reader never sees half a file
        return path


def load_snr_map_file(path: str | Path) -> SnrMap:
    """Read a surveyed SNR map.

    NPZ: arrays ``snr_db`` [ny, nx] (NaN = no data / obstacle), ``origin_m`` [2] (node (0, 0)),
    ``resolution_m`` (scalar), optional ``inside_solid`` [ny, nx] bool.
    CSV: header ``x_m,y_m,snr_db``, one row per node of a regular grid with equal x and y spacing,
    any order; ``nan`` or an empty field marks no data. Raises ``RadioConfigError`` naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise RadioConfigError(f"map_file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("snr_db", "origin_m", "resolution_m") if k not in z.files]
            if missing:
                raise RadioConfigError(f"map_file {str(path)!r} lacks arrays {missing}; has {z.files}")
            snr = z["snr_db"].astype(float)
            inside = z["inside_solid"].astype(bool) if "inside_solid" in z.files else np.isnan(snr)
            gains = {k[len("gain_db_"):]: z[k] for k in z.files if k.startswith("gain_db_")}
            height = float(z["height_m"]) if "height_m" in z.files else np.nan
            tx = z["transmitter_m"] if "transmitter_m" in z.files else np.full(3, np.nan)
            info = json.loads(str(z["info"])) if "info" in z.files else {}
            return SnrMap(
                snr, inside, tuple(z["origin_m"].astype(float).tolist()), float(z["resolution_m"]),
                None if np.isnan(height) else height, None if np.isnan(tx).any() else tuple(tx.tolist()), gains, info,
            )
    if suffix == ".csv":
        return _load_csv(path)
    raise RadioConfigError(f"map_file {str(path)!r}: unsupported suffix {path.suffix!r}; use .npz or .csv")


def _load_csv(path: Path) -> SnrMap:
    with open(path) as fh:
        header = [h.strip() for h in fh.readline().strip().split(",")]
    if header != ["x_m", "y_m", "snr_db"]:
        raise RadioConfigError(f"map_file {str(path)!r}: header must be 'x_m,y_m,snr_db', got {','.join(header)!r}")
    data = np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float, missing_values="", filling_values=np.nan)
    data = np.atleast_2d(data)
    if data.shape[1] != 3 or not np.all(np.isfinite(data[:, :2])):
        raise RadioConfigError(f"map_file {str(path)!r}: every row needs finite x_m, y_m")
    xs, ys = np.unique(data[:, 0]), np.unique(data[:, 1])
    if len(xs) < 2 or len(ys) < 2:
        raise RadioConfigError(f"map_file {str(path)!r}: needs at least 2 distinct x and y values")
    res = xs[1] - xs[0]
    if not (np.allclose(np.diff(xs), res, rtol=1e-6, atol=1e-9) and np.allclose(np.diff(ys), res, rtol=1e-6, atol=1e-9)):
        raise RadioConfigError(f"map_file {str(path)!r}: x and y must lie on one regular grid spacing {res} m")
    if len(data) != len(xs) * len(ys):
        raise RadioConfigError(f"map_file {str(path)!r}: {len(data)} rows for a {len(ys)} x {len(xs)} grid")
    ix = np.rint((data[:, 0] - xs[0]) / res).astype(int)
    iy = np.rint((data[:, 1] - ys[0]) / res).astype(int)
    snr = np.full((len(ys), len(xs)), np.nan)
    snr[iy, ix] = data[:, 2]
    return SnrMap(snr, np.isnan(snr), (float(xs[0]), float(ys[0])), float(res))


# ---- the ray-traced ground truth --------------------------------------------------------------


def map_grid(layout: Layout, resolution_m: float) -> tuple[tuple[float, float], tuple[int, int]]:
    """Map nodes over the footprint at cell centres: (origin_m, (ny, nx))."""
    if not (np.isfinite(resolution_m) and resolution_m > 0):
        raise RadioConfigError(f"map_resolution_m must be positive, got {resolution_m!r}")
    x0, y0, x1, y1 = layout.bounds_m
    nx = max(2, int(np.ceil((x1 - x0) / resolution_m - 1e-9)))
    ny = max(2, int(np.ceil((y1 - y0) / resolution_m - 1e-9)))
    return (x0 + resolution_m / 2, y0 + resolution_m / 2), (ny, nx)


def map_cache_key(layout: Layout, config: RadioConfig, height_m: float | None = None) -> str:
    """SHA-256 over the solids and the fields of ``config`` that change the noise-free map."""
    h = config.receiver.antenna_height_m if height_m is None else float(height_m)
    payload = {
        "version": _CACHE_VERSION,
        "solids": [dataclasses.astuple(s) for s in layout.solids()],
        "bounds": layout.bounds_m,
        "transmitter": config.transmitter.model_dump(mode="json"),
        "receiver": config.receiver.model_dump(mode="json", include={"antenna_gain_dbi", "bandwidth_hz", "noise_figure_db"}),
        "model": config.model_dump(mode="json", include={"los", "reflection", "penetration", "diffraction", "reflected_diffraction", "max_reflection_order", "bounce_rays", "polarization", "penetration_cap_db", "map_resolution_m"}),
        "height_m": h,
        "backend": config.model_dump(mode="json", include={"kind", "sionna"} if config.kind == "sionna" else {"kind"}),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=repr).encode()).hexdigest()


def compute_snr_map(layout: Layout, config: RadioConfig, height_m: float | None = None) -> SnrMap:
    """Ray-trace the noise-free SNR on the map grid at ``height_m`` (default: the receiver antenna
    height), with the project's solver or, for ``config.kind == 'sionna'``, with Sionna RT."""
    h = config.receiver.antenna_height_m if height_m is None else float(height_m)
    if not (np.isfinite(h) and h > 0):
        raise RadioConfigError(f"height_m must be positive, got {height_m!r}")
    t0 = time.perf_counter()
    scene = RadioScene.from_layout(layout, config.transmitter.frequency_hz)
    origin, (ny, nx) = map_grid(layout, config.map_resolution_m)
    if config.kind == "sionna":
        return _sionna_snr_map(layout, config, scene, h, origin, (ny, nx), t0)
    xs = origin[0] + np.arange(nx) * config.map_resolution_m
    ys = origin[1] + np.arange(ny) * config.map_resolution_m
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, h)])  # [ny * nx, 3]
    solver = PathSolver(config.polarization, config.penetration_cap_db)
    paths = solver(
        scene, config.transmitter, config.receiver, pts, los=config.los,
        reflection=config.reflection and config.max_reflection_order >= 1, penetration=config.penetration,
        diffraction=config.diffraction, reflected_diffraction=config.reflected_diffraction, max_order=config.max_reflection_order, n_rays=config.bounce_rays,
        grid_resolution_m=config.map_resolution_m,
    )
    timings = dict(paths.timings_s)
    timings["total_s"] = time.perf_counter() - t0
    return SnrMap(
        paths.snr_db.reshape(ny, nx), paths.inside_solid.reshape(ny, nx), origin, config.map_resolution_m, h,
        tuple(config.transmitter.position_m), {k: v.reshape(ny, nx) for k, v in paths.gain_db_by_type.items()},
        {"timings_s": timings, "n_reflection_paths": paths.n_reflection_paths,
         "n_diffraction_paths": paths.n_diffraction_paths, "key": map_cache_key(layout, config, h)},
    )


def ground_truth_map(layout: Layout, config: RadioConfig, height_m: float | None = None, use_cache: bool = True) -> SnrMap:
    """The scenario's noise-free SNR map: from the cache (``config.resolved_cache_dir()``, keyed by
    ``map_cache_key``) when present, else computed and stored there. A cache file carries a
    SHA-256 of its content; a damaged one is logged (naming it), recomputed and rewritten; an
    unwritable cache directory is logged once and the map kept in memory."""
    if config.kind == "map_file":
        if not config.map_file:
            raise RadioConfigError("radio.kind is 'map_file' but radio.map_file is not set")
        return load_snr_map_file(config.map_file)
    key = map_cache_key(layout, config, height_m)
    path = config.resolved_cache_dir() / f"snr_{key[:32]}.npz"
    if use_cache:
        cached = _read_cached_map(path, key)
        if cached is not None:
            return cached
    m = compute_snr_map(layout, config, height_m)
    if use_cache:
        _write_cached_map(m, path)
    return m


_log = logging.getLogger(__name__)
_UNWRITABLE_CACHE_DIRS: set[Path] = set()  # warned about once per process


def _content_sha256(m: SnrMap) -> str:
    """SHA-256 of a map's arrays and grid, the checksum a cache file carries in its info."""
    h = hashlib.sha256()
    for arr in (m.snr_db, m.inside_solid, np.asarray(m.origin_m, float), np.asarray([m.resolution_m], float)):
        h.update(np.ascontiguousarray(arr).tobytes())
    for k in sorted(m.gain_db_by_type):
        h.update(k.encode())
        h.update(np.ascontiguousarray(m.gain_db_by_type[k]).tobytes())
    return h.hexdigest()


def _read_cached_map(path: Path, key: str) -> SnrMap | None:
    """The cached map at ``path`` when it is intact and for ``key``; None (and a log line for a
    damaged file) otherwise."""
    if not path.is_file():
        return None
    try:
        m = load_snr_map_file(path)
    except Exception as e:  # noqa: BLE001 - any damage (BadZipFile, zlib.error, EOFError) means recompute
        _log.warning("radio map cache %s is damaged (%s: %s); recomputing it", path, type(e).__name__, e)
        return None
    if m.info.get("key") != key or "content_sha256" not in m.info:
        return None  # another map under a colliding name, or a file from before checksums
    if m.info["content_sha256"] != _content_sha256(m):
        _log.warning("radio map cache %s is damaged (checksum mismatch); recomputing it", path)
        return None
    return m


def _write_cached_map(m: SnrMap, path: Path) -> None:
    m.info["content_sha256"] = _content_sha256(m)
    try:
        m.save(path)
    except OSError as e:
        if path.parent not in _UNWRITABLE_CACHE_DIRS:
            _UNWRITABLE_CACHE_DIRS.add(path.parent)
            _log.warning("radio map cache %s is not writable (%s); maps are computed in memory", path.parent, e.strerror or e)


def _sionna_snr_map(layout: Layout, config: RadioConfig, scene: RadioScene, h: float, origin, shape, t0: float) -> SnrMap:
    """Sionna RT's map on the project's grid, as the same ``SnrMap`` (see ``sim.radio.sionna_rt``)."""
    from sim.radio.sionna_rt import sionna_path_gain_grid

    check_transmitter(scene, config.transmitter)
    ny, nx = shape
    gain, solve_s = sionna_path_gain_grid(layout, config, h, origin, shape, config.map_resolution_m)
    xs = origin[0] + np.arange(nx) * config.map_resolution_m
    ys = origin[1] + np.arange(ny) * config.map_resolution_m
    gx, gy = np.meshgrid(xs, ys)
    inside = scene.inside_solid(np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, h)])).reshape(shape)
    with np.errstate(divide="ignore"):
        gain_db = np.maximum(10.0 * np.log10(gain), NO_PATH_DB)
    t, r = config.transmitter, config.receiver
    snr = t.tx_power_dbm + t.antenna_gain_dbi + r.antenna_gain_dbi + gain_db - r.noise_floor_dbm
    return SnrMap(
        np.where(inside, np.nan, snr), inside, origin, config.map_resolution_m, h, tuple(t.position_m),
        {"sionna": np.where(inside, np.nan, gain_db)},
        {"timings_s": {"sionna_s": solve_s, "total_s": time.perf_counter() - t0}, "backend": "sionna",
         "key": map_cache_key(layout, config, h)},
    )


class SnrField:
    """Noise-free SNR [dB] at points: exact ray tracing (``from_raytrace``) or bilinear on a map
    (``from_map``). ``snr_db(points_m # [N, 3]) -> (snr_db [N], inside_solid [N])``; NaN only where inside."""

    def __init__(self, snr_map: SnrMap | None = None, scene: RadioScene | None = None, config: RadioConfig | None = None):
        if (snr_map is None) == (scene is None):
            raise RadioConfigError("SnrField needs exactly one of snr_map or scene")
        self.snr_map, self._scene, self._config = snr_map, scene, config

    @classmethod
    def from_map(cls, snr_map: SnrMap) -> SnrField:
        return cls(snr_map=snr_map)

    @classmethod
    def from_raytrace(cls, layout: Layout, config: RadioConfig) -> SnrField:
        return cls(scene=RadioScene.from_layout(layout, config.transmitter.frequency_hz), config=config)

    def snr_db(self, points_m) -> tuple[np.ndarray, np.ndarray]:
        if self.snr_map is not None:
            return self.snr_map.interpolate(points_m)
        c = self._config
        paths = PathSolver(c.polarization, c.penetration_cap_db)(
            self._scene, c.transmitter, c.receiver, check_points(points_m), los=c.los,
            reflection=c.reflection and c.max_reflection_order >= 1, penetration=c.penetration,
            diffraction=c.diffraction, reflected_diffraction=c.reflected_diffraction, max_order=c.max_reflection_order, n_rays=c.bounce_rays,
            grid_resolution_m=c.map_resolution_m,
        )
        return paths.snr_db, paths.inside_solid
