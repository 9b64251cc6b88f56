"""Spatially correlated log-normal shadowing: a Gaussian field in dB with Gudmundson covariance
sigma^2 exp(-d / d_corr), sampled exactly on a regular grid by circulant embedding (FFT)."""

from __future__ import annotations

import numpy as np

from sim.radio.config import RadioConfigError, ShadowingConfig


def shadowing_grid(
    config: ShadowingConfig, shape: tuple[int, int], resolution_m: float, seed: int | np.random.Generator | None = None
) -> np.ndarray:
    """A shadowing field [dB] on a grid of ``shape`` (ny, nx) nodes spaced ``resolution_m`` # [ny, nx].

    Seeded by ``config.seed`` unless ``seed`` is given, so the same scenario gets the same field.
    Zero when ``config.sigma_db`` is 0. The torus used for the embedding is padded by at least
    5 decorrelation distances; negative eigenvalues (rare, tiny) are clipped to zero."""
    ny, nx = int(shape[0]), int(shape[1])
    if ny < 1 or nx < 1:
        raise RadioConfigError(f"shadowing grid shape must be positive, got {shape}")
    if not (np.isfinite(resolution_m) and resolution_m > 0):
        raise RadioConfigError(f"resolution_m must be positive, got {resolution_m!r}")
    if config.sigma_db == 0:
        return np.zeros((ny, nx))
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(config.seed if seed is None else seed)
    pad = int(np.ceil(5.0 * config.decorrelation_m / resolution_m))
    my, mx = _fft_size(2 * (ny + pad)), _fft_size(2 * (nx + pad))
    # Torus distances from node (0, 0).
    iy = np.minimum(np.arange(my), my - np.arange(my)) * resolution_m
    ix = np.minimum(np.arange(mx), mx - np.arange(mx)) * resolution_m
    dist = np.hypot(iy[:, None], ix[None, :])
    cov = config.sigma_db**2 * np.exp(-dist / config.decorrelation_m)
    lam = np.fft.fft2(cov).real
    lam = np.maximum(lam, 0.0)
    z = rng.standard_normal((my, mx)) + 1j * rng.standard_normal((my, mx))
    field = np.fft.fft2(np.sqrt(lam / (my * mx)) * z)
    return field.real[:ny, :nx].copy()


def _fft_size(n: int) -> int:
    """Smallest 2^a 3^b 5^c >= n (fast FFT length)."""
    m = n
    while True:
        k = m
        for p in (2, 3, 5):
            while k % p == 0:
                k //= p
        if k == 1:
            return m
        m += 1
