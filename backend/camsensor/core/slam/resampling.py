"""Particle weights: normalisation in log form, effective sample size, stratified resampling."""

from __future__ import annotations

import numpy as np

from ..typing_aliases import FloatArray, IntArray

__all__ = ["effective_sample_size", "normalize_log_weights", "stratified_resample"]


def normalize_log_weights(log_w: FloatArray) -> FloatArray:
    """Shift-and-normalise so that sum(exp(log_w)) == 1 (no under/overflow)."""
    m = np.max(log_w)
    shifted = log_w - m          # subtract first: m + log(sum) would round away bits at large |m|
    normalized: FloatArray = shifted - np.log(np.sum(np.exp(shifted)))
    return normalized


def effective_sample_size(log_w: FloatArray) -> float:
    """Neff = 1 / sum(w^2) of the normalised weights."""
    w = np.exp(normalize_log_weights(log_w))
    return float(1.0 / np.sum(w * w))


def stratified_resample(weights: FloatArray, rng: np.random.Generator) -> IntArray:
    """Indices (M,) drawn with one uniform per stratum [(i + u_i) / M]: low variance, unbiased."""
    M = len(weights)
    cdf = np.cumsum(weights)
    cdf /= cdf[-1]
    u = (np.arange(M) + rng.random(M)) / M
    return np.minimum(np.searchsorted(cdf, u, side="right"), M - 1)
