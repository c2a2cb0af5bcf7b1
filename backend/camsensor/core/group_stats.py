"""Statistics of one range group's residuals: mean, covariance R (eq. 9), normality tests, plot data."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .groups import Group
from .normality import bivariate_normality, normality_tests, pooled_kurtosis_expected, qq_data
from .residuals import CornerResiduals, robust_sigma_px

__all__ = ["covariance_px2", "group_statistics"]

HIST_BINS_MAX = 60
SCATTER_MAX_POINTS = 4000   # the u-v scatter is thinned for the browser; statistics use every corner


def covariance_px2(residual_px: np.ndarray) -> np.ndarray:
    """The paper's eq. 9: R = 1/N sum (x - mean)(x - mean)^T over the group's (N, 2) residuals."""
    centred = residual_px - residual_px.mean(axis=0)
    cov: np.ndarray = centred.T @ centred / len(residual_px)
    return cov


def group_statistics(group: Group, corners: CornerResiduals, outlier: np.ndarray, alpha: float = 0.05,
                     noise_px: np.ndarray | None = None, plot_data: bool = True,
                     henze_zirkler: bool = True) -> dict[str, Any]:
    """Everything the sensor model and the plots need about one group (JSON-safe).

    noise_px: (N, 2) leverage-corrected residuals (CornerResiduals.standardized_px) for
    `noise_sigma_px`, the estimate of the corner noise itself; plot_data: False leaves out
    "qq", "hist" and "scatter" (only the plots read them); henze_zirkler: False leaves the
    bivariate test of that name out (normality.henze_zirkler_test computes it apart).
    """
    noise_px = corners.standardized_px() if noise_px is None else noise_px
    res = corners.residual_px[group.index]
    ranges = corners.range_m[group.index]
    n = len(res)
    R = covariance_px2(res)
    sigma = np.sqrt(np.diag(R))
    corr = float(R[0, 1] / (sigma[0] * sigma[1])) if sigma.all() else 0.0
    by_view = _per_view_sigma(corners.view_index[group.index], res)
    # Pooling corners whose sigma differs (per image, per range) makes the pool heavy-tailed
    # even when each corner is Gaussian: this is the excess kurtosis that alone would cause.
    pooling_kurtosis = float(pooled_kurtosis_expected(list(by_view.values()))) if by_view else 0.0
    out = {
        "label": group.label,
        "source": group.source,
        "range_m": list(group.range_m) if group.range_m else None,
        "mean_range_m": float(ranges.mean()),
        "min_range_m": float(ranges.min()),
        "max_range_m": float(ranges.max()),
        "n": int(n),
        "n_images": int(len(by_view)),
        "n_outliers": int(np.count_nonzero(outlier[group.index])),
        "mean_px": res.mean(axis=0).tolist(),
        "R_px2": R.tolist(),
        "sigma_px": sigma.tolist(),
        "robust_sigma_px": robust_sigma_px(res).tolist(),
        # the corner noise itself: residuals corrected for what the fitted poses absorbed
        "noise_sigma_px": np.std(noise_px[group.index], axis=0).tolist(),
        "correlation": corr,
        "tests": {
            "u": normality_tests(res[:, 0], alpha, expected_excess_kurtosis=pooling_kurtosis),
            "v": normality_tests(res[:, 1], alpha, expected_excess_kurtosis=pooling_kurtosis),
            "bivariate": bivariate_normality(res, alpha, henze_zirkler) if n >= 8 else {"skipped": "needs n >= 8"},
        },
        "pooling_excess_kurtosis": pooling_kurtosis,
    }
    if plot_data:
        out["qq"] = {"u": qq_data(res[:, 0]), "v": qq_data(res[:, 1])}
        out["hist"] = {"u": _histogram(res[:, 0]), "v": _histogram(res[:, 1])}
        out["scatter"] = _thinned_scatter(res)
    return out


def _per_view_sigma(view_index: np.ndarray, res: np.ndarray) -> dict[int, float]:
    """{view: sqrt(mean over u, v of the view's variance (ddof 0))} for views with >= 4 corners;
    all views in one pass (bincount), two-pass as np.var: mean first, then squared deviations."""
    view_index = np.asarray(view_index, dtype=int)
    if view_index.size == 0:
        return {}
    m = int(view_index.max()) + 1
    n = np.bincount(view_index, minlength=m)
    safe = np.maximum(n, 1)
    var = np.zeros(m)
    for ax in range(2):
        mean = np.bincount(view_index, weights=res[:, ax], minlength=m) / safe
        d = res[:, ax] - mean[view_index]
        var += np.bincount(view_index, weights=d * d, minlength=m) / safe
    sigma = np.sqrt(var / 2)
    return {int(v): float(sigma[v]) for v in np.flatnonzero(n >= 4)}


def _histogram(x: np.ndarray) -> dict[str, Any]:
    bins = int(np.clip(math.ceil(2 * len(x) ** (1 / 3)), 5, HIST_BINS_MAX))   # Rice rule
    counts, edges = np.histogram(x, bins=bins)
    return {"edges": edges.tolist(), "counts": counts.tolist(),
            "mean": float(x.mean()), "sigma": float(x.std())}


def _thinned_scatter(res: np.ndarray) -> dict[str, Any]:
    step = max(1, math.ceil(len(res) / SCATTER_MAX_POINTS))
    sub = res[::step]
    return {"du_px": np.round(sub[:, 0], 5).tolist(), "dv_px": np.round(sub[:, 1], 5).tolist(), "step": step}
