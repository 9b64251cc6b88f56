"""Acquisition functions: UCB (local), expected improvement and front-loading (global)."""

from __future__ import annotations

import math

import numpy as np
from scipy.special import erf

_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def ucb(mean: np.ndarray, var: np.ndarray, beta: float) -> np.ndarray:
    """UCB reward of the paper: ``mu + beta * sigma^2`` (variance, not standard deviation)."""
    return np.asarray(mean, dtype=float) + beta * np.asarray(var, dtype=float)


def expected_improvement(mean: np.ndarray, var: np.ndarray, incumbent: float, xi: float) -> np.ndarray:
    """EI(x) = I Phi(Z) + sigma phi(Z), I = mu - incumbent - xi, Z = I / sigma.

    The paper writes Z = I / sigma^2; we use the standard Z = I / sigma (Jones et al. 1998), which
    is what makes EI the expectation of max(f - incumbent - xi, 0) under N(mu, sigma^2).
    Where sigma = 0, EI = max(I, 0)."""
    mu = np.asarray(mean, dtype=float)
    sigma = np.sqrt(np.maximum(np.asarray(var, dtype=float), 0.0))
    imp = mu - incumbent - xi
    safe = sigma > 1e-12
    z = np.where(safe, imp / np.where(safe, sigma, 1.0), 0.0)
    cdf = 0.5 * (1.0 + erf(z / _SQRT2))
    pdf = _INV_SQRT_2PI * np.exp(-0.5 * z * z)
    return np.where(safe, imp * cdf + sigma * pdf, np.maximum(imp, 0.0))


def front_loading(t_s: np.ndarray, tau_s: float) -> np.ndarray:
    """Front-loading weight F(t) = exp(-t / tau): decreasing in arrival time (after FIG-OP)."""
    return np.exp(-np.asarray(t_s, dtype=float) / tau_s)
