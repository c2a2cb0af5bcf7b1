"""Across-seed summaries: mean with a 95% t-interval, Wilson interval for proportions,
paired differences under common random numbers."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def mean_ci95(values) -> dict:
    """{"mean", "ci95": [lo, hi], "sd", "n"}: Student-t interval of the mean (None when undefined)."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = len(x)
    if n == 0:
        return {"mean": None, "ci95": [None, None], "sd": None, "n": 0}
    mean = float(x.mean())
    if n < 2:
        return {"mean": mean, "ci95": [None, None], "sd": None, "n": 1}
    sd = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    return {"mean": mean, "ci95": [mean - half, mean + half], "sd": sd, "n": n}


def proportion_ci95(successes: int, n: int) -> dict:
    """Wilson score interval (better than the t interval for 0/1 outcomes at small n)."""
    if n == 0:
        return {"mean": None, "ci95": [None, None], "n": 0}
    z = 1.959963984540054
    p = successes / n
    denom = 1 + z * z / n
    center = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return {"mean": p, "ci95": [max(0.0, center - half), min(1.0, center + half)], "n": n}


def paired_difference(a, b) -> dict:
    """Per-seed differences a - b summarised with a t interval, plus the share of seeds with a > b."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    out = mean_ci95(d)
    out["fraction_positive"] = float(np.mean(d > 0)) if len(d) else None
    return out


def summarize_metric(name: str, values) -> dict:
    """The JSON summary of one metric over seeds; 0/1 metrics get a Wilson interval."""
    if name == "diverged":
        x = [v for v in values if v is not None and math.isfinite(v)]
        return proportion_ci95(int(round(sum(x))), len(x))
    return mean_ci95(values)


def chi2_band_95(dof: int, n_runs: int) -> list[float]:
    """95% band of the average NEES over n_runs independent runs of a consistent filter."""
    return [float(stats.chi2.ppf(0.025, dof * n_runs) / n_runs), float(stats.chi2.ppf(0.975, dof * n_runs) / n_runs)]
