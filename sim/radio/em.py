"""Closed-form propagation pieces: free-space loss, thermal noise, Fresnel reflection, slab transmission.

Permittivities are complex relative permittivities ``eps' - j sigma / (omega eps0)`` (ITU-R P.2040
sign convention, as ``sim.materials.Material.relative_permittivity`` returns them).
"""

from __future__ import annotations

import numpy as np

C_M_PER_S = 299_792_458.0  # speed of light [m/s]
NO_PATH_DB = -250.0  # path gain reported where no path reaches the point (all blocked) [dB]
_FSPL_CONST_DB = 20.0 * np.log10(4.0 * np.pi / C_M_PER_S)  # -147.55 dB


def free_space_path_loss_db(distance_m, frequency_hz: float) -> np.ndarray:
    """Friis free-space loss 20 log10(4 pi d f / c) [dB] for distances [m] (any shape)."""
    d = np.asarray(distance_m, dtype=float)
    return 20.0 * np.log10(d) + 20.0 * np.log10(frequency_hz) + _FSPL_CONST_DB


def db_sum(*gains_db: np.ndarray) -> np.ndarray:
    """Incoherent sum of path gains [dB]; NO_PATH_DB entries are absent paths, not powers."""
    lin = sum(np.where(g > NO_PATH_DB, 10.0 ** (g / 10.0), 0.0) for g in gains_db)
    with np.errstate(divide="ignore"):
        return np.maximum(10.0 * np.log10(lin), NO_PATH_DB)


def noise_floor_dbm(bandwidth_hz: float, noise_figure_db: float) -> float:
    """Receiver noise power -174 dBm/Hz + 10 log10(B) + NF [dBm]; raises ``ValueError`` for B <= 0."""
    if not (np.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise ValueError(f"bandwidth_hz must be positive, got {bandwidth_hz!r}")
    return -174.0 + 10.0 * np.log10(bandwidth_hz) + noise_figure_db


def _interface(eta, cos_theta, polarization: str):
    """Air-to-medium Fresnel amplitude coefficients (TE, TM) and the normalised wave number term."""
    cos_theta = np.clip(np.asarray(cos_theta, dtype=float), 1e-9, 1.0)  # exact grazing is singular
    sin2 = 1.0 - cos_theta**2
    root = np.sqrt(np.asarray(eta, dtype=complex) - sin2)
    r_te = (cos_theta - root) / (cos_theta + root)
    r_tm = (eta * cos_theta - root) / (eta * cos_theta + root)
    return r_te, r_tm, root


def _combine_power(p_te, p_tm, polarization: str):
    if polarization == "te":
        return p_te
    if polarization == "tm":
        return p_tm
    if polarization == "average":
        return 0.5 * (p_te + p_tm)
    raise ValueError(f"polarization must be 'average', 'te' or 'tm', got {polarization!r}")


def fresnel_reflection_loss_db(eta, cos_theta, polarization: str = "average") -> np.ndarray:
    """Specular reflection loss -10 log10 |R|^2 [dB] off a half-space of permittivity ``eta``;
    ``cos_theta`` is the cosine of the incidence angle from the surface normal. 'average' averages
    the TE and TM powers."""
    r_te, r_tm, _ = _interface(eta, cos_theta, polarization)
    p = _combine_power(np.abs(r_te) ** 2, np.abs(r_tm) ** 2, polarization)
    return -10.0 * np.log10(np.maximum(p, 1e-30))


def slab_transmission_loss_db(eta, thickness_m, frequency_hz: float, cos_theta=1.0, polarization: str = "average") -> np.ndarray:
    """Power loss -10 log10 |T|^2 [dB] through a homogeneous slab (ITU-R P.2040 single-layer formula,
    multiple internal reflections included): T = (1 - R'^2) e^{-jq} / (1 - R'^2 e^{-j2q}),
    q = 2 pi d / lambda * sqrt(eta - sin^2 theta)."""
    r_te, r_tm, root = _interface(eta, cos_theta, polarization)
    q = 2.0 * np.pi * np.asarray(thickness_m, dtype=float) * frequency_hz / C_M_PER_S * root
    e1 = np.exp(-1j * q)
    e2 = e1 * e1
    t_te = (1.0 - r_te**2) * e1 / (1.0 - r_te**2 * e2)
    t_tm = (1.0 - r_tm**2) * e1 / (1.0 - r_tm**2 * e2)
    p = _combine_power(np.abs(t_te) ** 2, np.abs(t_tm) ** 2, polarization)
    return -10.0 * np.log10(np.maximum(p, 1e-30))
