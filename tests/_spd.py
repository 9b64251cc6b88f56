"""Test helper: a random symmetric positive definite block-tridiagonal matrix, banded and dense."""

from __future__ import annotations

import numpy as np


def block_tridiagonal(rng: np.random.Generator, m: int, b: int):
    """(diag [m, b, b], lower [m-1, b, b], the dense [m*b, m*b] SPD matrix they make); the diagonal
    blocks are made diagonally dominant so the matrix is well conditioned."""
    lower = rng.normal(size=(m - 1, b, b))
    diag = rng.normal(size=(m, b, b))
    diag = diag @ diag.transpose(0, 2, 1) + 4.0 * b * np.eye(b)
    dense = np.zeros((m * b, m * b))
    for k in range(m):
        dense[k * b : (k + 1) * b, k * b : (k + 1) * b] = diag[k]
        if k + 1 < m:
            dense[(k + 1) * b : (k + 2) * b, k * b : (k + 1) * b] = lower[k]
            dense[k * b : (k + 1) * b, (k + 1) * b : (k + 2) * b] = lower[k].T
    return diag, lower, dense
