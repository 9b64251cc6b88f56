"""The robot's SNR sensor: cached noise-free map + fixed shadowing + per-sample fading, floor, dropouts.

``SnrSensor.sample`` is a plain-Python bilinear lookup on precomputed nested lists (no per-call
numpy), so one sample costs a few microseconds; random numbers are drawn in seeded blocks.
"""

from __future__ import annotations

import math

import numpy as np

from sim.layout import Layout
from sim.radio.config import RadioConfig, RadioConfigError
from sim.radio.field import SnrMap, ground_truth_map
from sim.radio.shadowing import shadowing_grid

_BLOCK = 4096  # random numbers drawn per refill


class InsideSolidError(RadioConfigError):
    """The sensor was asked to sample at a position inside a solid (``inside_policy='raise'``)."""


class SnrSensor:
    """Samples SNR [dB] at the robot's antenna: map (bilinear) + shadowing + fading, then the floor.

    ``inside_policy``: 'raise' (``InsideSolidError``) or 'nan' when the position is inside a solid
    (its nearest map node is); ``last_inside_solid`` tells which happened on the last call.
    Dropouts (``receiver.dropout_probability``) return NaN. ``seed`` drives fading and dropouts only;
    shadowing is seeded by ``config.shadowing.seed`` (fixed per scenario)."""

    def __init__(self, snr_map: SnrMap, config: RadioConfig, seed: int | np.random.Generator | None = 0, inside_policy: str = "raise"):
        if inside_policy not in ("raise", "nan"):
            raise RadioConfigError(f"inside_policy must be 'raise' or 'nan', got {inside_policy!r}")
        self.snr_map, self.config, self.inside_policy = snr_map, config, inside_policy
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        grid = snr_map.snr_db
        sh = config.shadowing
        if sh.enabled and sh.sigma_db > 0:
            self.shadowing_db = shadowing_grid(sh, grid.shape, snr_map.resolution_m)  # [ny, nx]
            grid = grid + self.shadowing_db
        else:
            self.shadowing_db = np.zeros(grid.shape)
        self._rows = grid.tolist()  # NaN inside solids
        self._inside = snr_map.inside_solid.tolist()
        self._ny, self._nx = grid.shape
        self._x0, self._y0 = snr_map.origin_m
        self._inv_res = 1.0 / snr_map.resolution_m
        rx, fd = config.receiver, config.fading
        self._floor = rx.snr_floor_db
        self._p_drop = rx.dropout_probability
        self._kind = fd.kind
        self._sigma = fd.sigma_db
        k = 10.0 ** (fd.k_factor_db / 10.0)
        self._los_amp = math.sqrt(k / (k + 1.0))  # Rician: unit mean power gain
        self._scat = math.sqrt(1.0 / (2.0 * (k + 1.0)))
        self._normals: list[float] = []
        self._uniforms: list[float] = []
        self.last_inside_solid = False
        self.n_samples = 0

    @classmethod
    def from_layout(cls, layout: Layout, config: RadioConfig, seed: int | np.random.Generator | None = 0, **kw) -> SnrSensor:
        """Build on the scenario's cached ground-truth map (computed once per layout and config)."""
        return cls(ground_truth_map(layout, config), config, seed, **kw)

    def reset(self, seed: int | np.random.Generator | None = None) -> None:
        """New episode: reseed fading and dropouts (the shadowing field stays: it belongs to the place)."""
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._normals, self._uniforms = [], []
        self.last_inside_solid = False
        self.n_samples = 0

    def _normal(self) -> float:
        if not self._normals:
            self._normals = self._rng.standard_normal(_BLOCK).tolist()
        return self._normals.pop()

    def _uniform(self) -> float:
        if not self._uniforms:
            self._uniforms = self._rng.random(_BLOCK).tolist()
        return self._uniforms.pop()

    def expected_snr_db(self, position_m) -> float:
        """Map + shadowing at ``position_m`` (x, y[, z]) without fading, floor or dropout [dB];
        NaN (with ``last_inside_solid``) or ``InsideSolidError`` inside a solid."""
        x, y = float(position_m[0]), float(position_m[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            raise RadioConfigError(f"position_m must be finite, got {list(position_m)}")
        fx = (x - self._x0) * self._inv_res
        fy = (y - self._y0) * self._inv_res
        nx1, ny1 = self._nx - 1, self._ny - 1
        fx = 0.0 if fx < 0.0 else (nx1 if fx > nx1 else fx)
        fy = 0.0 if fy < 0.0 else (ny1 if fy > ny1 else fy)
        ix, iy = int(fx), int(fy)
        if ix >= nx1:
            ix = nx1 - 1
        if iy >= ny1:
            iy = ny1 - 1
        if self._inside[int(fy + 0.5)][int(fx + 0.5)]:
            self.last_inside_solid = True
            if self.inside_policy == "raise":
                raise InsideSolidError(f"position_m=({x:.3f}, {y:.3f}) is inside a solid")
            return math.nan
        self.last_inside_solid = False
        wx, wy = fx - ix, fy - iy
        r0, r1 = self._rows[iy], self._rows[iy + 1]
        v00, v10, v01, v11 = r0[ix], r0[ix + 1], r1[ix], r1[ix + 1]
        w00, w10, w01, w11 = (1 - wx) * (1 - wy), wx * (1 - wy), (1 - wx) * wy, wx * wy
        if v00 == v00 and v10 == v10 and v01 == v01 and v11 == v11:  # no NaN corner: the fast path
            return w00 * v00 + w10 * v10 + w01 * v01 + w11 * v11
        num = wsum = 0.0
        for v, w in ((v00, w00), (v10, w10), (v01, w01), (v11, w11)):
            if v == v:
                num += w * v
                wsum += w
        return num / wsum if wsum > 0 else math.nan

    def sample(self, position_m, time_s: float) -> float:
        """One SNR reading [dB] at the antenna position ``position_m`` [3] (z is the map's height,
        not re-evaluated) at ``time_s``: NaN on a dropout, ``snr_floor_db`` below sensitivity."""
        if not math.isfinite(time_s):
            raise RadioConfigError(f"time_s must be finite, got {time_s!r}")
        mean = self.expected_snr_db(position_m)
        self.n_samples += 1
        if mean != mean:
            return math.nan
        if self._p_drop > 0.0 and self._uniform() < self._p_drop:
            return math.nan
        kind = self._kind
        if kind == "gaussian":
            mean += self._sigma * self._normal()
        elif kind == "rician":
            re = self._los_amp + self._scat * self._normal()
            im = self._scat * self._normal()
            mean += 10.0 * math.log10(max(re * re + im * im, 1e-30))
        return mean if mean > self._floor else self._floor
