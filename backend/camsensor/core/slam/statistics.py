"""Across-seed summaries; every interval respects the range of its quantity.

* real-valued metrics: mean with a Student-t interval;
* positive metrics (errors in m or deg, NEES, NIS): Cox's interval for a log-normal mean
  (Zhou & Gao 1997, "Confidence intervals for the log-normal mean", Stat. Med. 16: 783),
  exp(ybar + s^2/2 +/- t_(n-1) sqrt(s^2/n + s^4 / (2(n - 1)))) on y = ln x: never below 0;
* counts (>= 0): the t interval intersected with [0, inf) (coverage cannot drop);
* per-seed fractions in [0, 1] (nees_in_95_fraction): a Wilson score interval at the
  design-effect sample size n_eff = p(1 - p) / (sd^2 / n) (at least n), with t_(n-1) for z;
* 0/1 outcomes (diverged): Wilson; paired differences of 0/1 outcomes: Newcombe's hybrid
  score interval for paired proportions (Newcombe 1998, Stat. Med. 17: 2635, method 10);
* paired differences of per-seed fractions: the same hybrid score construction (MOVER, Zou &
  Donner 2008, Stat. Med. 27: 1693) on each fraction's Wilson interval at its design-effect n_eff,
  with the seeds' Pearson correlation for phi: inside [-1, 1] like the fractions' own range;
* paired differences of the other metrics under common random numbers: t interval.
Each summary names its method in `ci95_method`."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import stats

__all__ = [
    "chi2_band_95", "fraction_mean_ci95", "mean_ci95", "metric_kind", "nonnegative_mean_ci95",
    "paired_difference", "paired_fraction_difference", "paired_metric_difference",
    "paired_proportion_difference", "positive_mean_ci95", "proportion_ci95", "summarize_metric",
]


def mean_ci95(values: Iterable[float | None]) -> dict[str, Any]:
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


Z95 = 1.959963984540054
# metrics that are counts (>= 0, may be 0) and never positive-only
NONNEGATIVE_METRICS = {"n_resamples", "landmarks_mapped", "landmarks_spurious"}


def metric_kind(name: str) -> str:
    """"proportion" (0/1), "fraction" (in [0, 1]), "positive" (> 0), "nonnegative", or "real"."""
    if name in ("diverged", "diverged_fraction"):
        return "proportion"
    if name.endswith("_fraction"):
        return "fraction"
    if name in NONNEGATIVE_METRICS:
        return "nonnegative"
    if "log" in name:
        return "real"
    if name.endswith(("_m", "_deg")) or name.startswith(("nees", "nis")):
        return "positive"
    return "real"


def _finite(values: Iterable[float | None]) -> np.ndarray:
    return np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)


def positive_mean_ci95(values: Iterable[float | None]) -> dict[str, Any]:
    """Mean of a positive quantity with Cox's log-normal interval (module doc): the
    interval is > 0. Falls back to the t interval cut at 0 when a value is <= 0."""
    x = _finite(values)
    out = mean_ci95(x)
    if out["n"] < 2:
        out["ci95_method"] = "none: fewer than 2 seeds"
        return out
    if np.any(x <= 0):
        out["ci95"] = [max(0.0, out["ci95"][0]), out["ci95"][1]]
        out["ci95_method"] = "t interval cut at 0 (a value was <= 0)"
        return out
    n, y = len(x), np.log(x)
    s2 = float(y.var(ddof=1))
    centre = float(y.mean()) + 0.5 * s2
    half = float(stats.t.ppf(0.975, n - 1)) * math.sqrt(s2 / n + s2 * s2 / (2.0 * (n - 1)))
    out["ci95"] = [math.exp(centre - half), math.exp(centre + half)]
    out["ci95_method"] = "Cox interval for a log-normal mean (t quantile)"
    return out


def nonnegative_mean_ci95(values: Iterable[float | None]) -> dict[str, Any]:
    out = mean_ci95(values)
    if out["ci95"][0] is not None:
        out["ci95"] = [max(0.0, out["ci95"][0]), out["ci95"][1]]
    out["ci95_method"] = "t interval intersected with [0, inf)"
    return out


def _wilson(p: float, n: float, z: float) -> list[float]:
    denom = 1 + z * z / n
    center = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(max(p * (1 - p), 0.0) / n + z * z / (4 * n * n)) / denom
    # at p = 0 (p = 1) the bound is exactly 0 (1): centre - half is that only up to rounding
    return [0.0 if p <= 0 else max(0.0, center - half), 1.0 if p >= 1 else min(1.0, center + half)]


def _hybrid_score(p1: float, l1: float, u1: float, p2: float, l2: float, u2: float, phi: float) -> list[float]:
    """Newcombe's hybrid score interval of p1 - p2 from each one's interval and their correlation
    (method 10; MOVER in general): inside [-1, 1] whenever both intervals are inside [0, 1]."""
    d = p1 - p2
    lo = d - math.sqrt(max((p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2, 0.0))
    hi = d + math.sqrt(max((u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2, 0.0))
    return [max(-1.0, lo), min(1.0, hi)]


def fraction_mean_ci95(values: Iterable[float | None]) -> dict[str, Any]:
    """Mean over seeds of a per-seed fraction in [0, 1], interval inside [0, 1] (module doc)."""
    x = _finite(values)
    if np.any((x < 0) | (x > 1)):
        raise ValueError("a fraction must lie in [0, 1]")
    out = mean_ci95(x)
    n = out["n"]
    if n < 2:
        out["ci95_method"] = "none: fewer than 2 seeds"
        return out
    p, var = out["mean"], out["sd"] ** 2
    n_eff = n if var <= 0 or p * (1 - p) <= 0 else max(float(n), p * (1 - p) / (var / n))
    out["ci95"] = _wilson(p, n_eff, float(stats.t.ppf(0.975, n - 1)))
    out["n_eff"] = n_eff
    out["ci95_method"] = "Wilson score at the design-effect n_eff, t quantile"
    return out


def proportion_ci95(successes: int, n: int) -> dict[str, Any]:
    """Wilson score interval (better than the t interval for 0/1 outcomes at small n)."""
    if n == 0:
        return {"mean": None, "ci95": [None, None], "n": 0}
    p = successes / n
    return {"mean": p, "ci95": _wilson(p, n, Z95), "n": n, "ci95_method": "Wilson score"}


def paired_proportion_difference(a: npt.ArrayLike, b: npt.ArrayLike) -> dict[str, Any]:
    """Paired 0/1 outcomes a, b (one pair per seed): the difference of proportions
    p_a - p_b with Newcombe's hybrid score interval (method 10), inside [-1, 1]."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok].round(), b[ok].round()
    n = int(len(a))
    if n == 0:
        return {"mean": None, "ci95": [None, None], "n": 0, "fraction_positive": None,
                "ci95_method": "Newcombe paired (method 10)"}
    if not (np.isin(a, (0, 1)).all() and np.isin(b, (0, 1)).all()):
        raise ValueError("paired proportions need 0/1 outcomes")
    e = int(np.sum((a == 1) & (b == 1)))    # both 1
    f = int(np.sum((a == 1) & (b == 0)))
    g = int(np.sum((a == 0) & (b == 1)))
    h = n - e - f - g
    p1, p2 = (e + f) / n, (e + g) / n
    denom = (e + f) * (g + h) * (e + g) * (f + h)
    phi = (e * h - f * g) / math.sqrt(denom) if denom > 0 else 0.0
    (l1, u1), (l2, u2) = _wilson(p1, n, Z95), _wilson(p2, n, Z95)
    ci = _hybrid_score(p1, l1, u1, p2, l2, u2, phi)
    return {"mean": p1 - p2, "ci95": ci, "n": n, "fraction_positive": f / n,
            "discordant": [f, g], "ci95_method": "Newcombe paired (method 10)"}


def paired_fraction_difference(a: npt.ArrayLike, b: npt.ArrayLike) -> dict[str, Any]:
    """Paired per-seed fractions a, b in [0, 1]: the mean difference with the hybrid score interval
    (module doc) on each mean's Wilson interval at its design-effect n_eff, inside [-1, 1]."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    out = paired_difference(a, b)
    method = "hybrid score (Newcombe method 10 / MOVER) on the fractions' Wilson intervals"
    if len(a) < 2:
        return {**out, "ci95_method": "none: fewer than 2 seeds"}
    fa, fb = fraction_mean_ci95(a), fraction_mean_ci95(b)
    sa, sb = float(a.std()), float(b.std())
    phi = float(np.corrcoef(a, b)[0, 1]) if sa > 0 and sb > 0 else 0.0
    (la, ua), (lb, ub) = fa["ci95"], fb["ci95"]
    out["ci95"] = _hybrid_score(fa["mean"], la, ua, fb["mean"], lb, ub, phi)
    out["ci95_method"] = method
    return out


def paired_difference(a: npt.ArrayLike, b: npt.ArrayLike) -> dict[str, Any]:
    """Per-seed differences a - b summarised with a t interval, plus the share of seeds with a > b."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    out = mean_ci95(d)
    out["fraction_positive"] = float(np.mean(d > 0)) if len(d) else None
    out["ci95_method"] = "t interval of the paired differences"
    return out


def paired_metric_difference(name: str, a: npt.ArrayLike, b: npt.ArrayLike) -> dict[str, Any]:
    """Paired difference a - b of one metric: Newcombe for 0/1 outcomes, the hybrid score for
    per-seed fractions (both inside [-1, 1]), else the t interval."""
    kind = metric_kind(name)
    if kind == "proportion":
        return paired_proportion_difference(a, b)
    if kind == "fraction":
        return paired_fraction_difference(a, b)
    return paired_difference(a, b)


def summarize_metric(name: str, values: Iterable[float | None]) -> dict[str, Any]:
    """The JSON summary of one metric over seeds, its interval by metric_kind(name)."""
    kind = metric_kind(name)
    if kind == "proportion":
        x = _finite(values)
        return proportion_ci95(int(round(float(x.sum()))), len(x))
    if kind == "fraction":
        return fraction_mean_ci95(values)
    if kind == "positive":
        return positive_mean_ci95(values)
    if kind == "nonnegative":
        return nonnegative_mean_ci95(values)
    out = mean_ci95(values)
    out["ci95_method"] = "t interval"
    return out


def chi2_band_95(dof: int, n_runs: int) -> list[float]:
    """95% band of the average NEES over n_runs independent runs of a consistent filter."""
    return [float(stats.chi2.ppf(0.025, dof * n_runs) / n_runs), float(stats.chi2.ppf(0.975, dof * n_runs) / n_runs)]
