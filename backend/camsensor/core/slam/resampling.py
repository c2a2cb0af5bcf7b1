"""Particle weights: normalisation in log form, effective sample size, stratified resampling."""

from __future__ import annotations

import numpy as np

__all__ = ["effective_sample_size", "normalize_log_weights", "stratified_resample"]


def normalize_log_weights(log_w: np.ndarray) -> np.ndarray:
    """Shift-and-normalise so that sum(exp(log_w)) == 1 (no under/overflow)."""
    m = np.max(log_w)
    shifted = log_w - m          # subtract first: m + log(sum) would round away bits at large |m|
    return shifted - np.log(np.sum(np.exp(shifted)))


def effective_sample_size(log_w: np.ndarray) -> float:
    """Neff = 1 / sum(w^2) of the normalised weights."""
    w = np.exp(normalize_log_weights(log_w))
    return float(1.0 / np.sum(w * w))


def stratified_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices (M,) drawn with one uniform per stratum [(i + u_i) / M]: low variance, unbiased."""
    M = len(weights)
    cdf = np.cumsum(weights)
    cdf /= cdf[-1]
    u = (np.arange(M) + rng.random(M)) / M
    return np.minimum(np.searchsorted(cdf, u, side="right"), M - 1)
