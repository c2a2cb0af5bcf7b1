"""Batched Gaussian helpers for small covariances (particles x 2x2 / 3x3)."""

from __future__ import annotations

import numpy as np

from ..typing_aliases import FloatArray

__all__ = ["LOG_2PI", "log_density", "log_density_2d", "solve_2x2", "sqrt_psd", "symmetrize"]

LOG_2PI = float(np.log(2.0 * np.pi))


def symmetrize(P: FloatArray) -> FloatArray:
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def sqrt_psd(P: FloatArray) -> FloatArray:
    """A (..., n, n) with A A^T = P for positive semi-definite P (eigen form tolerates rank loss)."""
    lam, V = np.linalg.eigh(symmetrize(P))
    A: FloatArray = V * np.sqrt(np.clip(lam, 0.0, None))[..., None, :]
    return A


def log_density(d: FloatArray, P: FloatArray, floor: float = 1e-300) -> FloatArray:
    """log N(d; 0, P) for d (..., n), P (..., n, n); eigenvalues floored so near-singular P stays finite."""
    lam, V = np.linalg.eigh(symmetrize(P))
    lam = np.clip(lam, floor, None)
    proj = np.einsum("...ji,...j->...i", V, d)
    n = d.shape[-1]
    log_p: FloatArray = -0.5 * (np.sum(proj * proj / lam, axis=-1) + np.sum(np.log(lam), axis=-1) + n * LOG_2PI)
    return log_p


def solve_2x2(S: FloatArray) -> FloatArray:
    """Closed-form inverse of (..., 2, 2) matrices (innovation covariances)."""
    a, b, c, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
    det = a * d - b * c
    inv = np.empty_like(S)
    inv[..., 0, 0] = d / det
    inv[..., 0, 1] = -b / det
    inv[..., 1, 0] = -c / det
    inv[..., 1, 1] = a / det
    return inv


def log_density_2d(v: FloatArray, S: FloatArray) -> FloatArray:
    """log N(v; 0, S) for 2-vectors, closed form (the hot path of the weights)."""
    Si = solve_2x2(S)
    det = S[..., 0, 0] * S[..., 1, 1] - S[..., 0, 1] * S[..., 1, 0]
    m = np.einsum("...i,...ij,...j->...", v, Si, v)
    log_p: FloatArray = -0.5 * (m + np.log(det) + 2 * LOG_2PI)
    return log_p
