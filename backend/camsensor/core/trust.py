"""Can the noise model be trusted? The checks run after the main pipeline, in one place.

Systematic vs random residuals per image (systematic.py), the model error in parts
(model_error.py), the told precision of the intrinsics (the image-clustered covariance beside the
per-corner std, calibration_state.py), projection uncertainty (projection_uncertainty.py),
cross-validation by image (validation.py), and every finding (quality_warnings.py) reconciled
into one verdict with its reasons and next step (verdict.py), assembled into the keys
run_analysis adds to its result and to the sensor-model file.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .special import gammaincinv   # chi2.ppf(q, d) = 2 gammaincinv(d / 2, q), as scipy.stats

from .calibration_state import CalibrationState
from .model_error import PART_THRESHOLD, model_error
from .projection_uncertainty import projection_uncertainty
from .quality_warnings import (
    TaggedSession,
    convergence_warnings,
    distortion_warnings,
    few_images_warnings,
    image_rms_warnings,
    loose_distortion,
    model_error_warnings,
    noise_level,
    precision_warnings,
    projection_warnings,
    rms_limit_px,
    rms_warnings,
    tag_mismatch_warnings,
    validation_warnings,
)
from .systematic import DEFAULT_DEGREE, SYSTEMATIC_THRESHOLD, SystematicBasis
from .verdict import Finding, verdict

if TYPE_CHECKING:
    from .board import BoardSpec
    from .calibration import CalibrationResult, View
    from .groups import Group
    from .options import AnalysisOptions
    from .range_model import GroupSigma, RangeModel
    from .residuals import CornerResiduals

__all__ = ["TrustResult", "precision_std", "told_precision", "trust_analysis"]


@dataclass
class TrustResult:
    warnings: list[str] = field(default_factory=list)
    result_keys: dict[str, Any] = field(default_factory=dict)   # top-level keys of the analysis result
    model_keys: dict[str, Any] = field(default_factory=dict)    # build_sensor_model(trust=...)


def told_precision(calibration: CalibrationResult, state: CalibrationState) -> tuple[dict[str, Any], np.ndarray]:
    """The intrinsics' stds a user is told: the per-corner std (the least-squares covariance,
    mrcal's and OpenCV's, which takes corner errors as independent), or the image-clustered one
    (calibration_state.py: it rests on how much the images disagree) where that is significantly
    larger. With independent corner errors the clustered variance over V images scatters about the
    per-corner one like chi2(V - 1) / (V - 1), so it is taken beyond that distribution's 95% point
    (1.88x in variance at 10 images, 1.39x at 40).

    -> ({name: {"std", "std_per_corner", "std_image_clustered"}}, the told covariance: the
    per-corner one with each std scaled to the told one, so its correlations stay)."""
    per_corner = np.sqrt(np.clip(np.diag(calibration.params_cov), 0.0, None))
    try:
        clustered = np.sqrt(np.clip(np.diag(state.image_clustered_cov()), 0.0, None)) if state.n_views >= 4 else None
    except np.linalg.LinAlgError:
        clustered = None
    told = per_corner
    if clustered is not None:
        dof = state.n_views - 1
        beyond = clustered ** 2 > per_corner ** 2 * float(2.0 * gammaincinv(dof / 2.0, 0.95)) / dof
        told = np.where(beyond, clustered, per_corner)
    scale = np.where(per_corner > 0, told / np.where(per_corner > 0, per_corner, 1.0), 0.0)
    cov = np.asarray(calibration.params_cov) * np.outer(scale, scale)
    names = calibration.camera.param_names
    return ({n: {"std": float(told[i]), "std_per_corner": float(per_corner[i]),
                 "std_image_clustered": None if clustered is None else float(clustered[i])}
             for i, n in enumerate(names)}, cov)


def trust_analysis(*, calibration: CalibrationResult, views: Sequence[View], corners: CornerResiduals,
                   groups: Sequence[Group], stats: Sequence[dict[str, Any]], image_rows: Sequence[dict[str, Any]],
                   used_names: Sequence[str], sessions: Sequence[TaggedSession], session_of_view: np.ndarray,
                   fit_groups: Sequence[GroupSigma], range_model: RangeModel, board: BoardSpec,
                   image_size_px: tuple[int, int], validation: Callable[[], dict[str, Any]],
                   options: AnalysisOptions, degree: int = DEFAULT_DEGREE,
                   field_at_corners: bool = True) -> TrustResult:
    """Adds systematic_fraction / random_sigma_px to `image_rows` (used rows) and `stats` (in place),
    and returns the warnings and the result / model keys.

    views: as calibrated (bent by the warp when one was estimated); groups: the Group objects behind
    `stats` (same order); fit_groups: the GroupSigma list R(range) was fitted to (their ranges are
    where the projection uncertainty is evaluated); validation: returns cross_validate's document,
    called once the rest is computed (a validation running beside this, on an executor, is waited
    for last); field_at_corners: False leaves out the per-corner smooth field (the dashboard's;
    ~0.1 s of rounding at 70k corners).
    """
    state = CalibrationState(calibration)
    # the per-image field's geometry, once for the residuals here and model_error's remainder
    systematic = SystematicBasis(calibration.camera, views, calibration.T_cam_board, degree,
                                 pose_jacobian=None if calibration.jacobians is None else calibration.jacobians[2])
    split = systematic.split(corners.residual_px)
    by_name = {r["name"]: r for r in image_rows}
    image_range_m = np.zeros(len(views))
    # the corners of view v are one contiguous run (views in order): slices, not a mask per view
    bounds = np.searchsorted(corners.view_index, np.arange(len(views) + 1))
    for v, name in enumerate(used_names):
        index = slice(int(bounds[v]), int(bounds[v + 1]))
        by_name[name]["systematic_fraction"] = split.fraction(index)
        by_name[name]["random_sigma_px"] = split.random_sigma_px(index)
        image_range_m[v] = float(np.median(corners.range_m[index]))
    for group, s in zip(groups, stats):
        s["systematic_fraction"] = split.fraction(group.index)
        s["random_sigma_px"] = split.random_sigma_px(group.index)
    fraction = split.fraction()
    parts = model_error(calibration, views, corners, board.cols, image_size_px, degree, state=state,
                        systematic=systematic).to_dict()
    precision, told_cov = told_precision(calibration, state)
    fit_ranges = [g.range_m for g in fit_groups]
    summary, full_map = projection_uncertainty(calibration, fit_ranges, range_kind=options.range_kind, state=state)

    validation_doc = validation()
    for name, spread in (validation_doc.get("intrinsics") or {}).items():
        if name in precision:
            precision[name]["fold_spread"] = spread["fold_spread"]
    loose_terms = loose_distortion(calibration.camera, precision_std(precision))
    loose = bool(loose_terms)
    rms_high = calibration.rms_px > rms_limit_px(image_size_px)
    findings: list[Finding] = (
        convergence_warnings(calibration)
        + rms_warnings(calibration.rms_px, image_size_px,
                       richer_model_helps=parts["shares"]["image_field"] > PART_THRESHOLD and not loose)
        + distortion_warnings(calibration.camera, precision_std(precision), summary["max_px"], rms_ok=not rms_high,
                              loose=loose_terms)
        + tag_mismatch_warnings(sessions, session_of_view, list(used_names), image_range_m)
        + image_rms_warnings(image_rows)
        + model_error_warnings(parts, loose, PART_THRESHOLD)
        + validation_warnings(validation_doc, parts, loose)
        + projection_warnings(summary, range_model.sigma_px(np.asarray(summary["range_m"])))
        + precision_warnings(precision)
        + few_images_warnings(session_of_view, sessions, range_model)
        + [Finding("sigma_floor", "caution", w, "choose a form that stays positive there (e.g. inverse or constant)",
                   rank=5) for w in range_model.warnings])
    trust = verdict(findings)
    trust["noise_level"] = noise_level(float(np.mean([g.sigma_px for g in fit_groups])), image_size_px)
    systematic_doc = {"fraction": fraction, "threshold": SYSTEMATIC_THRESHOLD, "degree": int(degree),
                      "random_sigma_px": split.random_sigma_px(),
                      "definition": "share of the residual variance explained by a smooth per-image field "
                                    "(polynomial in board coordinates, u and v separately) beyond what it "
                                    "explains on pure noise after the pose fit; ~0 for pure noise"}
    result_keys: dict[str, Any] = {"systematic": systematic_doc, "validation": validation_doc,
                                   "projection_uncertainty": full_map,
                                   "model_error": parts, "precision": precision, "trust": trust}
    if field_at_corners:
        # the fitted field at each corner, in the order of the result's "corners" columns (the
        # dashboard draws it over the image beside the residual arrows)
        # rounded to 0.1 mpx: far below any residual
        r4: Callable[[np.ndarray], list[float]] = lambda a: [round(float(x), 4) for x in a]  # noqa: E731
        result_keys["systematic_field"] = {"du_px": r4(split.field_px[:, 0]), "dv_px": r4(split.field_px[:, 1])}
    model_trust = {k: trust[k] for k in ("verdict", "reasons", "next_step", "warnings", "notes")}
    return TrustResult(
        warnings=trust["warnings"],
        result_keys=result_keys,
        model_keys={"systematic_fraction": fraction, "validation": validation_doc, "projection_uncertainty": summary,
                    "model_error": parts, "precision": precision, "told_cov": told_cov, "trust": model_trust},
    )


def precision_std(precision: dict[str, Any]) -> dict[str, float]:
    """{name: told std} of told_precision's table."""
    return {n: p["std"] for n, p in precision.items()}
