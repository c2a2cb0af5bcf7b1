"""The image bootstrap: the image, not the corner, is the unit of replication.

Residuals of the corners of one image share that image's blur, focus, light and pose
error, so they are correlated; when sigma varies from image to image, intervals that
treat corners as independent are several times too narrow. Here images are resampled
(with replacement, within each stratum, i.e. each session) and every statistic is
recomputed from the resampled images.

Per image and group, n, sum r, sum r^2 per axis and sum range are sufficient for a
group's sigma: a resample is a count vector w over images and every group sum is
w @ (per-image sums), so 999 resamples of 100 images cost one small matrix product.

ImageSums holds those sums (JSON-safe via to_dict, so a stored result can be
resampled again, e.g. to compare two analyses); `resample_counts` draws the count
vectors; `group_sigma_px` turns weights into group sigmas.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .special import ndtr, stdtrit   # scipy.special's functions (not scipy.stats: its import costs seconds)

__all__ = [
    "CI95_KIND", "DEFAULT_N_RESAMPLES", "DEFAULT_SEED", "GROUP_CI95_KIND", "ImageSums", "STUDENTIZED_MIN_IMAGES",
    "expanded_levels", "expanded_percentile_ci95", "group_moments", "group_sigma_px", "resample_counts",
    "studentized_group_ci95",
]

DEFAULT_N_RESAMPLES = 999
DEFAULT_SEED = 0           # analyses are reproducible: the same inputs give the same intervals
_FIELDS = ("n", "s_u", "s_v", "ss_u", "ss_v", "s_r")


@dataclass
class ImageSums:
    """Per-image sufficient statistics of the groups' residuals.

    image: (M,) image names; stratum: (M,) stratum label of each image (its session);
    groups: (G,) group labels; n: (M, G) corners of image m in group g; s_u, s_v: sums of
    the residuals (px); ss_u, ss_v: sums of their squares (px^2); s_r: sum of the
    corners' ranges (m).
    """
    image: list[str]
    stratum: list[str]
    groups: list[str]
    n: np.ndarray
    s_u: np.ndarray
    s_v: np.ndarray
    ss_u: np.ndarray
    ss_v: np.ndarray
    s_r: np.ndarray

    def __post_init__(self) -> None:
        for f in _FIELDS:
            setattr(self, f, np.asarray(getattr(self, f), dtype=float).reshape(len(self.image), len(self.groups)))
        if len(self.stratum) != len(self.image):
            raise ValueError("ImageSums needs one stratum per image")

    @classmethod
    def from_residuals(cls, residual_px: npt.ArrayLike, range_m: npt.ArrayLike, image_index: npt.ArrayLike,
                       group_index: Sequence[npt.ArrayLike], group_labels: list[str],
                       image_names: list[str], image_stratum: list[str]) -> ImageSums:
        """residual_px (N, 2), range_m (N,), image_index (N,) in 0..M-1; group_index: G
        arrays of corner indices (a corner may be in several groups, e.g. tag and bin)."""
        res = np.asarray(residual_px, dtype=float)
        rng_m = np.asarray(range_m, dtype=float).ravel()
        img = np.asarray(image_index, dtype=int).ravel()
        M, G = len(image_names), len(group_index)
        if res.shape != (rng_m.size, 2) or img.size != rng_m.size:
            raise ValueError("ImageSums.from_residuals needs (N, 2) residuals, (N,) ranges and (N,) image indices")
        if len(group_labels) != G:
            raise ValueError("one label per group")
        out = {f: np.zeros((M, G)) for f in _FIELDS}
        cols = {"n": np.ones_like(rng_m), "s_u": res[:, 0], "s_v": res[:, 1], "ss_u": res[:, 0] ** 2,
                "ss_v": res[:, 1] ** 2, "s_r": rng_m}
        for g, members in enumerate(group_index):
            members = np.asarray(members, dtype=int)
            for f in _FIELDS:
                out[f][:, g] = np.bincount(img[members], weights=cols[f][members], minlength=M)
        return cls(list(image_names), [str(s) for s in image_stratum], list(group_labels), **out)

    def select(self, keys: list[str], labels: list[str] | None = None) -> ImageSums:
        """The same images, only the groups named by keys (in that order), renamed to labels."""
        idx = [self.groups.index(key) for key in keys]
        return ImageSums(self.image, self.stratum, list(labels) if labels is not None else [self.groups[i] for i in idx],
                         **{f: getattr(self, f)[:, idx] for f in _FIELDS})

    def images_per_group(self) -> np.ndarray:
        count: np.ndarray = np.count_nonzero(self.n > 0, axis=0)
        return count

    def to_dict(self) -> dict[str, Any]:
        return {"image": list(self.image), "stratum": list(self.stratum), "groups": list(self.groups),
                **{f: getattr(self, f).tolist() for f in _FIELDS}}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ImageSums:
        return cls(d["image"], d["stratum"], d["groups"], **{f: d[f] for f in _FIELDS})


def resample_counts(stratum: npt.ArrayLike, n_resamples: int, rng: np.random.Generator) -> np.ndarray:
    """(B, M) counts: in each resample, each stratum's m images are drawn m times with replacement
    (m uniform draws counted with one bincount per stratum: the multinomial(m, 1/m) counts, ~7x
    faster than numpy's per-row multinomial)."""
    stratum = np.asarray(stratum)
    if n_resamples < 1:
        raise ValueError("n_resamples must be at least 1")
    counts = np.zeros((n_resamples, stratum.size))
    row_offset = np.arange(n_resamples)[:, None]
    for s in dict.fromkeys(stratum.tolist()):
        members = np.flatnonzero(stratum == s)
        m = members.size
        draws = rng.integers(0, m, size=(n_resamples, m)) + row_offset * m
        counts[:, members] = np.bincount(draws.ravel(), minlength=n_resamples * m).reshape(n_resamples, m)
    return counts


def group_moments(sums: ImageSums, weights: np.ndarray, ddof: int = 1) -> dict[str, Any]:
    """Group statistics under image weights (..., M): n, mean range, variance per axis
    (about the group mean, with ddof). Empty or single-corner groups give NaN."""
    n, s_r, s_u, ss_u, s_v, ss_v = _weighted(weights, sums.n, sums.s_r, sums.s_u, sums.ss_u, sums.s_v, sums.ss_v)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = {"n": n, "range_m": s_r / n}
        for ax, s1, s2 in (("u", s_u, ss_u), ("v", s_v, ss_v)):
            var = (s2 - s1 * s1 / n) / (n - ddof)
            out[f"var_{ax}"] = np.where(n > max(ddof, 1), np.maximum(var, 0.0), np.nan)
    return out


def _weighted(weights: npt.ArrayLike, *columns: np.ndarray) -> list[np.ndarray]:
    """[weights @ c for c in columns] as one matrix product: (..., M) @ (M, k G) reads the (B, M)
    weights once (5 ms instead of 27 for six (1281, 9) sums under 999 resamples)."""
    w = np.asarray(weights, dtype=float)
    g = columns[0].shape[1]
    out = w @ np.hstack(columns)
    return [out[..., i * g:(i + 1) * g] for i in range(len(columns))]


def group_sigma_px(sums: ImageSums, weights: np.ndarray, axis: str = "", ddof: int = 1) -> np.ndarray:
    """(..., G) group sigma under image weights (..., M). axis "" -> sqrt((var_u + var_v) / 2)
    (as GroupSigma.sigma_px), "_u" / "_v" -> that axis."""
    m = group_moments(sums, weights, ddof)
    sigma: np.ndarray = np.sqrt(0.5 * (m["var_u"] + m["var_v"])) if axis == "" else np.sqrt(m["var" + axis])
    return sigma


CI95_KIND = "expanded percentile"
GROUP_CI95_KIND = "studentized on the log scale (expanded percentile below 8 images)"
STUDENTIZED_MIN_IMAGES = 8


def _log_sigma_se(sums: ImageSums, weights: np.ndarray, axis: str) -> np.ndarray:
    """(..., G) delta-method standard error of log(group sigma) under image weights (..., M): the
    group variance is a ratio V = sum(ss) / sum(n) over images, so var(V) ~ sum w (ss - V n)^2 /
    (sum w n)^2, times m / (m - 1) for m images; se(log sigma) = se(V) / (2 V). Corner means are
    taken as 0 here (residuals are), which only the spread of this error needs."""
    ss, k = ((sums.ss_u + sums.ss_v), 2.0) if axis == "" else (getattr(sums, "ss" + axis), 1.0)
    n = k * sums.n
    # sum w (ss - V n)^2 expanded, so no (B, M, G) array is formed
    sw, nw, w_ss2, w_ssn, w_n2 = _weighted(weights, ss, n, ss * ss, ss * n, n * n)
    with np.errstate(invalid="ignore", divide="ignore"):
        V = sw / nw
        resid2 = w_ss2 - 2.0 * V * w_ssn + V * V * w_n2
        m = np.count_nonzero(sums.n > 0, axis=0).astype(float)
        var_V = np.maximum(resid2, 0.0) / (nw * nw) * m / np.maximum(m - 1.0, 1.0)
        se: np.ndarray = 0.5 * np.sqrt(var_V) / V
        return se


def studentized_group_ci95(sums: ImageSums, weights: np.ndarray, axis: str = "", ddof: int = 1,
                           estimate: npt.ArrayLike | None = None) -> np.ndarray:
    """(2, G) 95% intervals of each group's sigma (axis "", "_u" or "_v" as group_sigma_px): a
    bootstrap-t on log(sigma) (Efron & Tibshirani 1993, ch. 12), its quantiles widened by
    sqrt(m / (m - 1)) for m images as in expanded_levels. A group sigma's sampling distribution is
    skewed (images' sigmas differ), and a low estimate comes with a narrow resample spread, so
    percentile intervals miss low; studentizing each resample by its own error corrects that
    (coverage 0.935 / 0.94 against 0.91 for percentiles, bench/bench_coverage.py). Centred on
    `estimate` (the reported sigma) when given; NaN for one-image groups."""
    M = len(sums.image)
    one = np.ones((1, M))
    s_hat = group_sigma_px(sums, one, axis, ddof)[0]
    se_hat = _log_sigma_se(sums, one, axis)[0]
    s_b = group_sigma_px(sums, weights, axis, ddof)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (np.log(s_b) - np.log(s_hat)) / _log_sigma_se(sums, weights, axis)
    t[~np.isfinite(t)] = np.nan
    m = sums.images_per_group().astype(float)
    widen = np.sqrt(m / np.maximum(m - 1.0, 1.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN columns: one-image groups
        q_lo, q_hi = np.nanpercentile(t, [2.5, 97.5], axis=0)
    centre = s_hat if estimate is None else np.asarray(estimate, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.stack([centre * np.exp(-widen * q_hi * se_hat), centre * np.exp(-widen * q_lo * se_hat)])
    # Few images make the resamples' own errors unreliable (two distinct images give a near-zero
    # spread and a huge t): below STUDENTIZED_MIN_IMAGES the expanded percentile interval is used.
    few = (m < STUDENTIZED_MIN_IMAGES) | ~np.all(np.isfinite(out), axis=0)
    if few.any():
        shift = centre / s_hat   # centred like the others
        out[:, few] = expanded_percentile_ci95(s_b[:, few], m[few]) * shift[few]
    out[:, m < 2] = np.nan
    return out


def expanded_levels(n_clusters: npt.ArrayLike, dof: npt.ArrayLike | None = None) -> np.ndarray:
    """Percentile levels (in %) of the expanded percentile interval (Hesterberg 2015, "What
    teachers should know about the bootstrap", sec. 4.3): the plain 2.5/97.5 percentiles
    of a bootstrap over n clusters are too narrow for small n (the bootstrap variance is
    (n - 1)/n of the true one and z ignores that the spread is estimated), so the levels are
    Phi(-/+ z') with z' = sqrt(n / (n - 1)) t_(0.975, dof), dof = n - 1 unless given (a
    bootstrap stratified into S strata of n images each has dof = S (n - 1)).
    n = 10 -> 0.86 / 99.14 %. Returns (2,) or (2, k) for an array of n."""
    n = np.maximum(np.asarray(n_clusters, dtype=float), 2.0)
    dof = n - 1.0 if dof is None else np.maximum(np.asarray(dof, dtype=float), 1.0)
    z = np.sqrt(n / (n - 1.0)) * stdtrit(dof, 0.975)
    levels: np.ndarray = 100.0 * np.stack([ndtr(-z), ndtr(z)])
    return levels


def expanded_percentile_ci95(samples: np.ndarray, n_clusters: npt.ArrayLike,
                             dof: npt.ArrayLike | None = None) -> np.ndarray:
    """(2, k) interval of each column of samples (B, k) (NaN rows ignored), the expanded
    percentile interval with n_clusters (scalar or (k,)) resampled units per stratum behind
    each column (and dof, see expanded_levels)."""
    x = np.asarray(samples, dtype=float)
    x = x.reshape(x.shape[0], -1)
    lv = np.broadcast_to(expanded_levels(n_clusters, dof).reshape(2, -1), (2, x.shape[1]))
    return np.stack([[np.nanpercentile(x[:, j], lv[i, j]) for j in range(x.shape[1])] for i in range(2)])
