"""Cross-validation by image: does R(range) predict the noise of images it was not fitted to?

Images (the unit of replication: corners of one image share a pose) are split into k folds,
each session spread over the folds (seeded). Per fold, the intrinsics (and the board warp, when
it is estimated) and R(range) are fitted on the other k-1 folds with the pipeline's own
functions; each held-out image then gets only its pose fitted with the training intrinsics, and
is judged by held_out.py against R(range) and the fold calibration's own covariance:

* per corner, NIS_i = r_i^T R(range_i)^-1 r_i (r_i corrected for what the pose fit absorbs),
  and coverage95 = share with NIS_i <= 5.991. Beside each, its expected value: not 2 and 0.95,
  since the fold calibration's own error adds to every held-out residual (pure noise, an 8x6
  board and 10 images: ~2.09);
* per image, the chi2 of all its residuals and the chi2 of their smooth part (held_out.py),
  each over its degrees of freedom: 1 if right. Errors correlated within an image (a lens,
  focus or board pattern) raise the smooth ratio even when R was fitted to include them,
  where a per-corner statistic cannot see them.

The fold estimates of each intrinsic also give a grouped-jackknife standard deviation,
sqrt((k-1)/k * sum_i (theta_i - mean)^2), an independent check of the reported std.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from .held_out import CHI2_2_95, HeldOut, chi2_sf, chi2_sf_each, coverage_expected, judge_images

if TYPE_CHECKING:
    from .calibration import CalibrationResult, View
    from .groups import Group
    from .range_model import RangeModel

__all__ = [
    "CHI2_2_95", "CHI2_P", "IMAGE_CHI2_RATIO", "METHOD", "SMOOTH_CHI2_RATIO", "assign_folds",
    "cross_validate", "held_out_summary",
]

DEFAULT_K = 5
METHOD = "k-fold by image"
# Bands outside which the checks warn (quality_warnings.validation_warnings), and why:
COVERAGE_BAND_MIN = 0.02     # +-0.02 around the expected coverage at least (the 0.93-0.97 of a right R)
BAND_SE = 3.0                # ... or 3 image-level standard errors when wider (few images)
CHI2_P = 0.001               # a pooled chi2 beyond its 0.1% point ...
IMAGE_CHI2_RATIO = 1.2       # ... that is also 20% above its dof (sigma 10% too small) for the image chi2
SMOOTH_CHI2_RATIO = 1.5      # ... or 50% above its dof for the smooth part (~10% of the variance a field)


def assign_folds(session_of_view: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """(V,) fold index per image: each session's images shuffled and dealt round the folds,
    starting at a random fold, so every session is spread over the folds as evenly as it can be."""
    session_of_view = np.asarray(session_of_view)
    fold = np.empty(session_of_view.size, dtype=int)
    for s in np.unique(session_of_view):
        members = rng.permutation(np.flatnonzero(session_of_view == s))
        fold[members] = (int(rng.integers(k)) + np.arange(members.size)) % k
    return fold


def cross_validate(views: list[View], session_of_view: np.ndarray, full_calibration: CalibrationResult,
                   calibrate_fn: Callable[[list[View]], CalibrationResult],
                   noise_fn: Callable[[CalibrationResult, list[View], np.ndarray], RangeModel],
                   range_kind: str = "euclidean", groups: Iterable[Group] = (), k: int = DEFAULT_K,
                   seed: int = 0) -> dict[str, Any]:
    """k-fold cross-validation by image (see the module docstring).

    views: calibration.View list with the flat board's points (the analysis' used images, in corner
    order); session_of_view (V,); full_calibration: the all-images CalibrationResult (its poses
    start the held-out pose fits); calibrate_fn(train_views) -> CalibrationResult (with a warp, its
    board_points_m bends the held-out boards too); noise_fn(calibration, train_views,
    train_view_index) -> RangeModel; groups: objects with label, source and index (into the corner
    arrays of all views). Returns the JSON-safe `validation` document.
    """
    n_views = len(views)
    k = int(min(k, n_views))
    out: dict[str, Any] = {"method": METHOD, "k": k, "seed": int(seed), "chi2_2_95": CHI2_2_95}
    if k < 2 or n_views - math.ceil(n_views / k) < 3:
        return {**out, "skipped": f"needs at least 4 images for 2 folds (have {n_views})"}
    fold = assign_folds(session_of_view, k, np.random.default_rng(seed))
    sizes = np.array([len(v.ids) for v in views])
    starts = np.concatenate([[0], np.cumsum(sizes)])
    judged: list[tuple[np.ndarray, HeldOut]] = []
    estimates: list[dict[str, Any]] = []
    failed: list[dict[str, Any]] = []
    for f in range(k):
        train = np.flatnonzero(fold != f)
        test = np.flatnonzero(fold == f)
        train_views = [views[i] for i in train]
        try:
            calibration = calibrate_fn(train_views)
            range_model = noise_fn(calibration, train_views, train)
        except ValueError as exc:
            failed.append({"fold": f, "reason": str(exc)})
            continue
        estimates.append(dict(zip(calibration.camera.param_names, calibration.camera.params.tolist())))
        if test.size == 0:
            continue
        held = judge_images(calibration.camera, calibration.params_cov,
                            [calibration.board_points_m(views[i].object_points_m) for i in test],
                            [views[i].image_points_px for i in test],
                            [full_calibration.T_cam_board[i] for i in test], range_model, range_kind)
        judged.append((test, held))
    out["folds_failed"] = failed
    if not judged:
        return {**out, "skipped": "no fold could be calibrated"}
    views_judged, held = _in_view_order(judged)
    out.update(held_out_summary(held))
    # rows of `held` by the views' own numbering: corner rows and image rows
    corner_rows = np.concatenate([np.arange(starts[i], starts[i + 1]) for i in views_judged])
    row_of_corner = np.full(int(sizes.sum()), -1)
    row_of_corner[corner_rows] = np.arange(corner_rows.size)
    row_of_view = np.full(n_views, -1)
    row_of_view[views_judged] = np.arange(views_judged.size)
    view_of_corner = np.repeat(np.arange(n_views), sizes)
    out["groups"] = []
    for g in groups:
        index = np.asarray(g.index)
        rows = row_of_corner[index]
        rows = rows[rows >= 0]
        images = row_of_view[_images_of(index, view_of_corner, sizes)]
        if rows.size:
            out["groups"].append({"label": g.label, "source": g.source,
                                  **held_out_summary(held, corners=rows, images=images[images >= 0])})
    out["intrinsics"] = _intrinsics_spread(estimates, full_calibration)
    out["images_judged"] = [{"name": views[i].name, "fold": int(fold[i]),
                             "chi2": float(held.image_chi2[j]), "dof": float(held.image_dof[j]),
                             "smooth_chi2": float(held.smooth_chi2[j]), "smooth_dof": float(held.smooth_dof[j])}
                            for j, i in enumerate(views_judged)]
    return out


def _in_view_order(judged: list[tuple[np.ndarray, HeldOut]]) -> tuple[np.ndarray, HeldOut]:
    """The folds' judgements stacked in the order of the views -> (the views judged, sorted; their
    HeldOut). Views of failed folds are left out."""
    order = np.concatenate([test for test, _ in judged])
    parts = [h for _, h in judged]
    offset = np.cumsum([0] + [len(h.image_chi2) for h in parts])
    stacked = HeldOut(
        fits=None, nis=np.concatenate([h.nis for h in parts]),
        nis_expected=np.concatenate([h.nis_expected for h in parts]),
        image_chi2=np.concatenate([h.image_chi2 for h in parts]),
        image_dof=np.concatenate([h.image_dof for h in parts]),
        smooth_chi2=np.concatenate([h.smooth_chi2 for h in parts]),
        smooth_dof=np.concatenate([h.smooth_dof for h in parts]),
        image_of_corner=np.concatenate([h.image_of_corner + o for h, o in zip(parts, offset)]))
    sort = np.argsort(order, kind="stable")
    return order[sort], stacked.select(sort)


def _images_of(index: np.ndarray, view_of_corner: np.ndarray, sizes: np.ndarray) -> list[int]:
    """The images at least half of whose corners are in the group (its images, for a measured bin)."""
    counts = np.bincount(view_of_corner[index], minlength=len(sizes))
    return [int(i) for i in np.flatnonzero(counts * 2 >= sizes) if counts[i] > 0]


def held_out_summary(held: HeldOut, corners: np.ndarray | None = None, images: np.ndarray | None = None) -> dict[str, Any]:
    """The JSON-safe figures of judged images (all, or some corners and images): per corner the
    coverage and mean NIS with their expected values and bands, per image the pooled chi2 ratios
    with their p-values."""
    nis = held.nis if corners is None else held.nis[corners]
    expected = held.nis_expected if corners is None else held.nis_expected[corners]
    img = np.arange(len(held.image_chi2)) if images is None else images
    corner_image = held.image_of_corner if corners is None else held.image_of_corner[corners]
    inside = nis <= CHI2_2_95
    cov_exp = coverage_expected(expected)
    out: dict[str, Any] = {
        "n": int(nis.size), "coverage95": float(np.mean(inside)), "coverage95_expected": float(np.mean(cov_exp)),
        "mean_nis": float(np.mean(nis)), "mean_nis_expected": float(np.mean(expected))}
    # bands: the image is the unit of replication, so the standard errors come from per-image means
    # (one bincount per figure over the images present, not one mask over all corners per image)
    present, image_row = np.unique(corner_image, return_inverse=True)
    m = present.size
    count = np.bincount(image_row, minlength=m)
    cov_mean = np.bincount(image_row, weights=inside - cov_exp, minlength=m) / np.maximum(count, 1)
    nis_mean = np.bincount(image_row, weights=nis / np.maximum(expected, 1e-12), minlength=m) / np.maximum(count, 1)
    se_cov = float(np.std(cov_mean, ddof=1) / math.sqrt(m)) if m >= 2 else float("inf")
    se_nis = float(np.std(nis_mean, ddof=1) / math.sqrt(m)) if m >= 2 else float("inf")
    half = max(COVERAGE_BAND_MIN, BAND_SE * se_cov)
    out["coverage95_band"] = [max(0.0, out["coverage95_expected"] - half), min(1.0, out["coverage95_expected"] + half)]
    half_nis = max(0.05, BAND_SE * se_nis) * out["mean_nis_expected"]
    out["mean_nis_band"] = [out["mean_nis_expected"] - half_nis, out["mean_nis_expected"] + half_nis]
    chi2, dof = float(np.sum(held.image_chi2[img])), float(np.sum(held.image_dof[img]))
    s_chi2, s_dof = float(np.sum(held.smooth_chi2[img])), float(np.sum(held.smooth_dof[img]))
    out["images"] = {
        "n": int(len(img)),
        "chi2_ratio": chi2 / dof if dof > 0 else None, "dof": dof, "p_value": chi2_sf(chi2, dof),
        "share_beyond_95": float(np.mean(chi2_sf_each(held.image_chi2[img], held.image_dof[img]) < 0.05))
        if len(img) else None,
        "smooth_chi2_ratio": s_chi2 / s_dof if s_dof > 0 else None, "smooth_dof": s_dof,
        "smooth_p_value": chi2_sf(s_chi2, s_dof),
    }
    return out


def _intrinsics_spread(estimates: list[dict[str, Any]], full_calibration: CalibrationResult) -> dict[str, Any]:
    """Grouped-jackknife std of each intrinsic over the fold fits, beside the reported std."""
    m = len(estimates)
    out: dict[str, dict[str, float | None]] = {}
    for name, reported in full_calibration.params_std.items():
        values = np.array([e[name] for e in estimates if name in e])
        spread = float(math.sqrt((m - 1) / m * np.sum((values - values.mean()) ** 2))) if m >= 2 else None
        out[name] = {"fold_spread": spread, "reported_std": float(reported)}
    return out
