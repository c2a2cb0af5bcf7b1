"""Can the noise model be trusted? The checks run after the main pipeline, in one place.

Systematic vs random residuals (systematic.py), cross-validation by image (validation.py),
projection uncertainty (projection_uncertainty.py) and the warnings (quality_warnings.py),
assembled into the keys run_analysis adds to its result and to the sensor-model file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .projection_uncertainty import projection_uncertainty
from .quality_warnings import (
    convergence_warnings,
    distortion_warnings,
    rms_warnings,
    systematic_warnings,
    tag_mismatch_warnings,
)
from .systematic import DEFAULT_DEGREE, SYSTEMATIC_THRESHOLD, systematic_split


@dataclass
class TrustResult:
    warnings: list[str] = field(default_factory=list)
    result_keys: dict = field(default_factory=dict)   # top-level keys of the analysis result
    model_keys: dict = field(default_factory=dict)    # build_sensor_model(trust=...)


def trust_analysis(*, calibration, views, corners, groups, stats, image_rows, used_names, sessions,
                   session_of_view, fit_groups, image_size_px, validation: Callable[[], dict],
                   range_kind="euclidean",
                   degree: int = DEFAULT_DEGREE, field_at_corners: bool = True) -> TrustResult:
    """Adds systematic_fraction / random_sigma_px to `image_rows` (used rows) and `stats` (in place),
    and returns the warnings and the result / model keys.

    groups: the Group objects behind `stats` (same order); fit_groups: the GroupSigma list R(range)
    was fitted to (their ranges are where the projection uncertainty is evaluated); validation:
    returns cross_validate's document, called once the rest is computed (a validation running
    beside this, on an executor, is waited for last); field_at_corners: False
    leaves out the per-corner smooth field (the dashboard's; ~0.1 s of rounding at 70k corners).
    """
    split = systematic_split(calibration.camera, views, calibration.T_cam_board, corners.residual_px,
                             calibration.leverage, degree,
                             pose_jacobian=None if calibration.jacobians is None else calibration.jacobians[2])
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

    summary, full_map = projection_uncertainty(calibration.camera, calibration.params_cov,
                                               [g.range_m for g in fit_groups], range_kind=range_kind)

    warnings = (convergence_warnings(calibration)
                + rms_warnings(calibration.rms_px, image_size_px)
                + distortion_warnings(calibration.camera, calibration.params_std, summary["max_px"])
                + tag_mismatch_warnings(sessions, session_of_view, list(used_names), image_range_m)
                + systematic_warnings(fraction))
    systematic = {"fraction": fraction, "threshold": SYSTEMATIC_THRESHOLD, "degree": int(degree),
                  "random_sigma_px": split.random_sigma_px(),
                  "definition": "share of the residual variance explained by a smooth per-image field "
                                "(polynomial in board coordinates, u and v separately) beyond what it "
                                "explains on pure noise after the pose fit; ~0 for pure noise"}
    validation_doc = validation()
    result_keys = {"systematic": systematic, "validation": validation_doc, "projection_uncertainty": full_map}
    if field_at_corners:
        # the fitted field at each corner, in the order of the result's "corners" columns (the
        # dashboard draws it over the image beside the residual arrows)
        r4 = lambda a: [round(float(x), 4) for x in a]  # noqa: E731  -- 0.1 mpx: far below any residual
        result_keys["systematic_field"] = {"du_px": r4(split.field_px[:, 0]), "dv_px": r4(split.field_px[:, 1])}
    return TrustResult(
        warnings=warnings,
        result_keys=result_keys,
        model_keys={"systematic_fraction": fraction, "validation": validation_doc, "projection_uncertainty": summary},
    )
