"""The contract of the sensor-model file: JSON Schema (draft 2020-12) of "camsensor.sensor_model/1",
and the conventions and formulas every file carries as data.

`sensor_model_schema()` returns the schema as a dict (serve it, or write it with json.dumps);
`validate_sensor_model(doc)` checks a document against it with the `jsonschema` library (a dev
dependency, imported only there) and raises ValueError listing every violation.

How R(r) is evaluated (docs/sensor-model.md has the same in words and C++):

    r        = min(max(range_m, valid_range_m[0]), valid_range_m[1])     (range_m finite)
    sigma_px = max(expression(r; params), floor_px)
    R_px2    = [[sigma_px^2, 0], [0, sigma_px^2]]

No numpy here: the CLI's `schema` command and the web process load this module cheaply.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from typing import Any

# the camera models and OpenCV's distortion vector of each (camera_models.py: one table, no numpy)
from .camera_models import MODELS as CAMERA_DISTORTION, OPENCV_DISTORTION_ORDER
from .rig_schema import rig_schema

__all__ = [
    "CAMERA_DISTORTION", "CAMERA_FRAME", "OPENCV_DISTORTION_ORDER", "PIXEL_CONVENTION",
    "RANGE_FORM_EXPRESSIONS", "range_form_evaluation", "sensor_model_schema", "validate_sensor_model",
]

SCHEMA_ID = "camsensor.sensor_model/1"
SCHEMA_URI = "https://camsensor.invalid/schema/sensor_model/1"   # a name, not a download location

# Conventions written into every file, so that a reader needs nothing but the file and its schema.
PIXEL_CONVENTION = ("OpenCV: pixel centres at integer coordinates, (0, 0) is the centre of the top-left "
                    "pixel, u to the right, v down; image_size_px is [width, height]")
CAMERA_FRAME = "OpenCV: x right, y down, z forward along the optical axis, metres; points with z <= 0 do not project"

# sigma(r) of each range-model form (range_model.FORMS) as arithmetic on its parameter names and r
# (+ - * / only, so it reads the same in C, C++, Python and as mathematics), with the units of the
# parameters. tests/core/test_sensor_model_schema.py evaluates these against SensorModel.R.
RANGE_FORM_EXPRESSIONS: dict[str, tuple[str, dict[str, str]]] = {
    "constant": ("c0_px", {"c0_px": "px"}),
    "inverse": ("c0_px + c1_px_m / r", {"c0_px": "px", "c1_px_m": "px*m"}),
    "linear": ("a_px_per_m * r + b_px", {"a_px_per_m": "px/m", "b_px": "px"}),
    "quadratic": ("c0_px + c1_px_per_m * r + c2_px_per_m2 * r * r",
                  {"c0_px": "px", "c1_px_per_m": "px/m", "c2_px_per_m2": "px/m^2"}),
}
RANGE_CLAMPING = ("r = min(max(range_m, valid_range_m[0]), valid_range_m[1]): the range is clamped to "
                  "valid_range_m before evaluation, so outside the observed ranges the edge value holds; "
                  "a range that is not a finite number is an error")
SIGMA_FLOOR = "sigma_px = max(expression(r), floor_px), also inside valid_range_m"
R_FROM_SIGMA = "R_px2 = [[sigma_px^2, 0], [0, sigma_px^2]] (eq. 21): u and v independent, equal variance"

def range_form_evaluation(form: str) -> dict[str, Any]:
    """How to evaluate sigma(r) and R(r) of a range model of `form`, as data (the file's
    range_model.evaluation)."""
    if form not in RANGE_FORM_EXPRESSIONS:
        raise ValueError(f"unknown range-model form {form!r}; use one of {', '.join(RANGE_FORM_EXPRESSIONS)}")
    expression, units = RANGE_FORM_EXPRESSIONS[form]
    return {
        "expression": expression,
        "variables": {"r": "range in metres (as range_definition says), clamped to valid_range_m",
                      **{name: f"params.{name}" for name in units}},
        "units": {"r": "m", **units, "sigma": "px", "R": "px^2"},
        "clamping": RANGE_CLAMPING,
        "floor": SIGMA_FLOOR,
        "covariance": R_FROM_SIGMA,
    }


# ------------------------------------------------------------------------------------ the schema

def _t(types: str | list[str], description: str | None = None, **more: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"type": types}
    if description:
        d["description"] = description
    d.update(more)
    return d


NUM, INT, STR, BOOL = _t("number"), _t("integer"), _t("string"), _t("boolean")
NUM_OR_NULL, STR_OR_NULL, INT_OR_NULL = _t(["number", "null"]), _t(["string", "null"]), _t(["integer", "null"])


def _pair(item: dict[str, Any] | None = None, description: str | None = None, nullable: bool = False) -> dict[str, Any]:
    d = _t(["array", "null"] if nullable else "array", description, items=item or NUM, minItems=2, maxItems=2)
    return d


def _obj(properties: dict[str, Any], required: Iterable[str] = (), description: str | None = None,
         **more: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"type": "object", "properties": properties}
    if required:
        d["required"] = list(required)
    if description:
        d["description"] = description
    d.update(more)
    return d


SQUARE_MATRIX = _t("array", items=_t("array", items=NUM))


def _camera() -> dict[str, Any]:
    distortion_rules = [
        {"if": {"properties": {"model": {"const": model}}, "required": ["model"]},
         "then": {"properties": {"distortion": _obj(dict.fromkeys(names, NUM), required=names,
                                                    additionalProperties=False)}}}
        for model, names in CAMERA_DISTORTION.items()
    ]
    return _obj({
        "model": _t("string", "camera model; its distortion coefficients are exactly those listed in the "
                              "schema's if/then rules (paper: k1; opencv5: k1 k2 p1 p2 k3; radtan: k1 k2 p1 p2; "
                              "rational: k1 k2 p1 p2 k3 k4 k5 k6; fisheye: cv2.fisheye k1 k2 k3 k4)",
                    enum=list(CAMERA_DISTORTION)),
        "image_size_px": _pair(_t("integer", minimum=1), "[width, height] in pixels"),
        "fx": _t("number", "focal length along u, px", exclusiveMinimum=0),
        "fy": _t("number", "focal length along v, px", exclusiveMinimum=0),
        "cx": _t("number", "principal point u, px (pixel_convention)"),
        "cy": _t("number", "principal point v, px (pixel_convention)"),
        "distortion": _t("object", "coefficient name -> value (unitless), OpenCV's definitions",
                         additionalProperties=NUM),
        "std": _t("object", "1-sigma standard deviation of each intrinsic (same units as the value), as told: "
                            "the per-corner std, or the image-clustered one where that is significantly larger "
                            "(what holds on images the calibration was not fitted to)", additionalProperties=NUM),
        "std_per_corner": _t("object", "optional: the per-corner std (the least-squares covariance scaled by the "
                                       "residual variance, as mrcal and OpenCV report it; it takes corner errors as "
                                       "independent)", additionalProperties=NUM),
        "covariance": _obj({"names": _t("array", items=STR), "matrix": SQUARE_MATRIX},
                           required=("names", "matrix"),
                           description="covariance of the intrinsics in the order of names, as told: the "
                                       "per-corner one with each std scaled to `std`"),
        "covariance_per_corner": _obj({"names": _t("array", items=STR), "matrix": SQUARE_MATRIX},
                                      required=("names", "matrix"),
                                      description="optional: the per-corner covariance (mrcal's, OpenCV's)"),
        "precision": _t("object", "optional: per intrinsic {std, std_per_corner, std_image_clustered, "
                                  "fold_spread}", additionalProperties=_t("object")),
        "projection": _obj({
            "function": _t("string", "the OpenCV function that projects with these numbers",
                           enum=["cv::projectPoints", "cv::fisheye::projectPoints"]),
            "opencv_distortion_order": _t("array", "OpenCV's distortion vector: these names in this order; "
                                                   "a name absent from distortion is 0", items=STR),
        }, required=("function", "opencv_distortion_order")),
    }, required=("model", "image_size_px", "fx", "fy", "cx", "cy", "distortion"),
        description="h(x): the calibrated camera (pixel_convention, camera_frame)", allOf=distortion_rules)


def _calibration() -> dict[str, Any]:
    image = _obj({
        "name": STR, "session": STR_OR_NULL, "found": BOOL, "reason": STR_OR_NULL,
        "rms_px": NUM_OR_NULL, "range_m": NUM_OR_NULL, "used": BOOL,
        "systematic_fraction": _t(["number", "null"], "optional: share of this image's residual variance "
                                                      "that is systematic (0-1)"),
    }, required=("name", "found", "used"))
    return _obj({
        "rms_px": NUM, "sigma0_px": NUM_OR_NULL, "n_images_used": INT, "n_images_rejected": INT,
        "fix_aspect_ratio": BOOL,
        "images": _t("array", items=image),
        "converged": _t("boolean", "optional: the solver met its convergence test"),
        "iterations": _t("integer", "optional: solver iterations", minimum=0),
        "stop_reason": _t("string", "optional: why the solver stopped, in words"),
        "fixed": _t("array", "optional: parameters held at their initial value (OpenCV's CALIB_FIX_* by name)",
                    items=STR),
        "board_warp_mm": _obj({"x": NUM, "y": NUM, "x_std": NUM_OR_NULL, "y_std": NUM_OR_NULL},
                              description="optional: fitted board flatness deviation, mm"),
        "systematic_fraction": _t(["number", "null"], "optional: share of the residual variance that is "
                                                      "systematic (0-1)"),
        "colour_offset": _t("object", "optional: offset between the corners' two colour classes left in the "
                                      "residuals (offset_px, se_px, variance_share [u, v]) and removed by the "
                                      "detector (removed_px); see its definition"),
    }, required=("rms_px", "n_images_used", "n_images_rejected", "images"))


def _group() -> dict[str, Any]:
    pair_px = _pair(NUM, "[u, v] in px")
    return _obj({
        "label": STR,
        "source": _t("string", "tag: the session's range tag; measured: binned by measured corner range",
                     enum=["tag", "measured"]),
        "range_m": _pair(NUM, "[lo, hi] of the band in metres, or null", nullable=True),
        "mean_range_m": NUM_OR_NULL, "min_range_m": NUM_OR_NULL, "max_range_m": NUM_OR_NULL,
        "n": _t("integer", "number of corners", minimum=0), "n_images": INT, "n_outliers": INT,
        "mean_px": pair_px,
        "R_px2": _t("array", "2x2 covariance of (u, v) residuals, px^2 (eq. 9)",
                    items=_pair(NUM), minItems=2, maxItems=2),
        "sigma_px": pair_px, "noise_sigma_px": pair_px, "robust_sigma_px": pair_px,
        "correlation": NUM_OR_NULL, "pooling_excess_kurtosis": NUM_OR_NULL,
        "tests": _t("object", "normality tests per axis (u, v) and bivariate; see docs/statistics.md"),
        "random_sigma_px": _t(["array", "number", "null"], "optional: the random (non-systematic) part of sigma, "
                                                           "px ([u, v] or pooled)", items=NUM),
        "sigma_ci95_px": _t(["array", "null"], "optional: 95% interval [lo, hi] of sigma, px",
                            items={"anyOf": [NUM, _pair(NUM)]}, minItems=2, maxItems=2),
    }, required=("label", "source", "n", "sigma_px"))


def _range_model(nested: bool = True) -> dict[str, Any]:
    form_rules = [
        {"if": {"properties": {"form": {"const": form}}, "required": ["form"]},
         "then": {"properties": {"params": _obj(dict.fromkeys(units, NUM), required=tuple(units))}}}
        for form, (_, units) in RANGE_FORM_EXPRESSIONS.items()
    ]
    forms_text = "; ".join(f"{form}: sigma(r) = {expr}" for form, (expr, _) in RANGE_FORM_EXPRESSIONS.items())
    evaluation = _obj({
        "expression": _t("string", "sigma before the floor, arithmetic (+ - * /) on r and params names"),
        "variables": _t("object", additionalProperties=STR), "units": _t("object", additionalProperties=STR),
        "clamping": STR, "floor": STR, "covariance": STR,
    }, required=("expression", "variables", "units"),
        description="how to evaluate R(r), as data: " + RANGE_CLAMPING + "; " + SIGMA_FLOOR + "; " + R_FROM_SIGMA)
    props = {
        "form": _t("string", "the form sigma(r) evaluates. " + forms_text, enum=list(RANGE_FORM_EXPRESSIONS)),
        "params": _t("object", "parameters of form (names carry units: _px, _px_m = px*m, _px_per_m, "
                               "_px_per_m2)", additionalProperties=NUM),
        "valid_range_m": _pair(_t("number", exclusiveMinimum=0),
                               "[lo, hi] metres; r is clamped into it before evaluation"),
        "floor_px": _t("number", "smallest sigma returned: sigma = max(expression(r), floor_px)",
                       exclusiveMinimum=0),
        "formula": _t("string", "the fitted sigma(r) as human-readable text (4 decimals)"),
        "evaluation": evaluation,
        "a_px_per_m": NUM_OR_NULL, "b_px": NUM_OR_NULL, "a_stderr": NUM_OR_NULL, "b_stderr": NUM_OR_NULL,
        "ci95": _t("object", "95% intervals of the paper's linear a and b",
                   additionalProperties=_pair(NUM, nullable=True)),
        "r2": NUM_OR_NULL, "cov": _t(["array", "null"], "covariance of params (in the form's order)",
                                     items=_t("array", items=NUM)),
        "ci_quantile": NUM,
        "alternatives": _t("array", items=_obj({"form": STR, "params": _t("object", additionalProperties=NUM),
                                                "aic": NUM_OR_NULL, "delta_aic": NUM_OR_NULL,
                                                "formula": STR, "expression": STR, "skipped": STR},
                                               required=("form",))),
        "warnings": _t("array", items=STR), "notes": _t("array", items=STR),
        "fit": _t("object"), "groups": _t("array", items=_t("object")),
        "ci95_method": _t("string", "optional: how the 95% intervals were computed"),
        "selection": _t("string", "optional: the criterion that chose form (e.g. AIC)"),
    }
    if nested:
        props["terms"] = _terms()
        props["per_axis"] = _t(["object", "null"], "per-axis fits {u: range model, v: range model} "
                                                   "for R = diag(sigma_u^2, sigma_v^2)",
                               additionalProperties={"$ref": "#/$defs/range_model_axis"})
    return _obj(props, required=("form", "params", "valid_range_m"), allOf=form_rules,
                description="sigma(range) and R(range) (eq. 20-21)")


TERM_EVALUATION = ("m = 1 for a term with kept false (or whose variable is not known); else m = max(params.a * "
                   "min(max(x, valid_x[0]), valid_x[1]) + params.b, floor); sigma_px = max(sigma_c(r) * m_tilt * "
                   "m_radius, sigma_c's floor_px), sigma_c = terms.range_model evaluated as the range model is; "
                   "without tilt and radius, or no term kept: the range model alone")


def _terms() -> dict[str, Any]:
    """R per observation: the tilt and image-radius multipliers (observation_model.py)."""
    term = _obj({
        "variable": _t("string", "what x is: tilt: x = 1 / cos(tilt_rad); radius: x = 1 + (radius_px / f_px)^2, "
                                 "f_px = sqrt(fx * fy)"),
        "kept": _t("boolean", "true: QAIC prefers the term over range alone; false: m = 1"),
        "form": _t("string", "the multiplier's form", enum=["linear"]),
        "params": _obj({"a": NUM, "b": NUM}, required=("a", "b"), description="m(x) = a * x + b, unitless"),
        "ci95": _t("object", "95% intervals of a and b (image bootstrap)", additionalProperties=_pair(NUM, nullable=True)),
        "valid_x": _pair(NUM, "[lo, hi] of x over the calibration's corners; x is clamped into it"),
        "floor": _t("number", "smallest m"),
        "qaic_gain": _t("number", "QAIC(constant) - QAIC(linear); kept when above 4"),
        "c_hat": NUM, "criterion": STR, "reason": _t("string", "why it could not be fitted"),
    }, required=("variable", "kept"))
    return _obj({"tilt": term, "radius": term,
                 "range_model": {"$ref": "#/$defs/range_model_axis",
                                 "description": "sigma_c(r): the range law fitted jointly with the kept terms "
                                                "(present when a term is kept)"},
                 "evaluation": _t("string", "how to evaluate sigma per observation, as text")},
                description="optional: R per observation, sigma(r, tilt, radius) = sigma_c(r) * m_tilt * m_radius: "
                            + TERM_EVALUATION)


def _validation() -> dict[str, Any]:
    images = _obj({
        "n": INT, "chi2_ratio": NUM_OR_NULL, "dof": NUM, "p_value": NUM_OR_NULL, "share_beyond_95": NUM_OR_NULL,
        "smooth_chi2_ratio": NUM_OR_NULL, "smooth_dof": NUM, "smooth_p_value": NUM_OR_NULL,
    }, description="per held-out image: the chi2 of its residuals with R plus the fold calibration's own error "
                   "(ratio to its dof, 1 if right) and of their smooth part (errors correlated within the image)")
    figures = {"n": INT, "coverage95": NUM_OR_NULL, "coverage95_expected": NUM_OR_NULL,
               "coverage95_band": _pair(NUM, "[lo, hi]: outside it the check warns"),
               "mean_nis": NUM_OR_NULL, "mean_nis_expected": NUM_OR_NULL, "mean_nis_band": _pair(NUM),
               "images": images}
    group = _obj({"label": STR, "source": STR, **figures})
    return _obj({
        "method": STR, "k": INT, "seed": INT_OR_NULL, **figures, "skipped": STR,
        "groups": _t("array", items=group),
        "intrinsics": _t("object", "name -> {fold_spread, reported_std}",
                         additionalProperties=_obj({"fold_spread": NUM_OR_NULL, "reported_std": NUM_OR_NULL})),
    }, description="optional: cross-validation of R by image: per held-out corner the coverage of the predicted "
                   "95% ellipse and the mean NIS, each beside its expected value (the fold calibration's own error "
                   "included) and band; per held-out image the chi2 ratios")


def _trust() -> dict[str, Any]:
    return _obj({
        "verdict": _t("string", "ok: every check passed; caution: usable with the care the reasons say; poor: a "
                                "filter using this model is misled (e.g. held-out corners fall outside R's ellipses)",
                      enum=["ok", "caution", "poor"]),
        "reasons": _t("array", "why the verdict is what it is, most fundamental first", items=STR),
        "next_step": _t("string", "the single best next step"),
        "warnings": _t("array", "every caution and poor finding with its action", items=STR),
        "notes": _t("array", "findings worth knowing that do not change the verdict", items=STR),
    }, required=("verdict", "reasons", "warnings"),
        description="what a consumer must know before trusting R: load_model exposes it and warns when poor")


def _detector_noise() -> dict[str, Any]:
    """The noise of a SLAM front end's features (detector_noise.py, detector_noise_model.py)."""
    stats = {"n": INT, "sigma_px": _t(["number", "null"], "per-axis spread about mean_px, px, after the outlier gate"),
             "robust_sigma_px": _t(["number", "null"], "1.4826 MAD, px"), "rms_px": NUM_OR_NULL,
             "mean_px": _t(["array", "null"], "mean error [u, v], px", items=NUM), "outlier_fraction": NUM_OR_NULL}
    row = _obj(stats, required=("n", "sigma_px"))
    band = _obj({"range_m": _pair(NUM, "[lo, hi) metres; the outer bands also hold what lies beyond"), **stats},
                required=("range_m", "n", "sigma_px"))
    level = _obj({"level": _t("integer", "ORB pyramid level (0: full resolution) or SIFT octave (-1: doubled)"),
                  "scale": _t("number", "scaleFactor^level"), **stats}, required=("level", "n", "sigma_px"))
    detector = _obj({
        "description": STR, **stats, "n_images": INT, "n_landmarks": INT, "n_keypoints_detected": INT,
        "bands": _t("array", items=band), "levels": _t("array", items=level),
        "level_bands": _t("object", "level -> one row per band", additionalProperties=_t("array", items=row)),
        "kinds": _t("object", "x_junction | l_corner | square_centre -> the errors of keypoints on that kind of "
                              "designed point", additionalProperties=row),
    }, required=("bands", "levels"))
    return _obj({
        "definition": _t("string", "what the error is measured against"),
        "evaluation": _t("string", "how to evaluate sigma_px(detector, range_m, level) from this section"),
        "range_definition": STR, "band_edges_m": _t("array", items=NUM), "min_cell_keypoints": INT,
        "outlier_k": NUM, "gate_squares": NUM, "n_images": INT,
        "corner_sigma_px": _t(["array", "null"], "the checkerboard corners' sigma in the same bands, px",
                              items=NUM_OR_NULL),
        "detectors": _t("object", "orb | fast | klt | sift -> its measured noise", additionalProperties=detector),
        "skipped": _t("string", "why it was not measured"), "images_not_read": _t("array", items=STR),
    }, required=("detectors",), description="optional: the localisation noise of the features a SLAM front end "
                                            "tracks (ORB per pyramid level, FAST, Shi-Tomasi + KLT, SIFT)")


def sensor_model_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a camsensor.sensor_model/1 document (a fresh copy)."""
    return copy.deepcopy(_SCHEMA)


_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": SCHEMA_URI,
    "title": SCHEMA_ID,
    "description": ("camsensor sensor model: the calibrated camera h(x) and the pixel-noise covariance "
                    "R(range) for visual SLAM. Ranges in metres, pixels per pixel_convention. R(r): "
                    + RANGE_CLAMPING + "; " + SIGMA_FLOOR + "; " + R_FROM_SIGMA + "."),
    "type": "object",
    "required": ["schema", "camera", "calibration", "groups", "range_model", "range_definition", "trust"],
    "properties": {
        "schema": {"const": SCHEMA_ID},
        "pixel_convention": _t("string", "the pixel coordinate convention of every pixel value in the file"),
        "camera_frame": _t("string", "the camera frame the projected points are expressed in"),
        "camera": _camera(),
        "calibration": _calibration(),
        "groups": _t("array", items=_group()),
        "range_model": _range_model(),
        "range_definition": _t("string", "euclidean: r = |p| of the camera-frame point; depth: r = z",
                               enum=["euclidean", "depth"]),
        "trust": _trust(),
        "validation": _validation(),
        "projection_uncertainty": _t("object", "optional: the calibration's own error of where a point lands, as "
                                               "mrcal defines it (the point fixed in the calibration's reference "
                                               "frame, the covariance of intrinsics and board poses propagated), "
                                               "px, worst direction, per range and at infinity: a bias shared by "
                                               "every frame, not per-measurement noise, so not to be added to R"),
        "model_error": _t("object", "optional: the residual variance in parts: shares of a lens-model field "
                                    "(stays in use), the target's shape and square colours (absent in use), each "
                                    "image's own field, and noise"),
        "detector_noise": _detector_noise(),
        "rig": rig_schema(_camera(), _range_model()),
        "provenance": _obj({
            "software_version": STR, "created_utc": STR,
            "inputs": _obj({
                "board": _t("object"), "sessions": _t("array", items=_t("object")),
                "options": _obj({
                    "model": STR, "fix_aspect_ratio": BOOL, "range_kind": STR, "range_form": STR,
                    "fix": _t("array", "optional: intrinsics held fixed", items=STR),
                    "board_warp": _t("boolean", "optional: the board flatness was fitted"),
                    "detector_noise": _t("array", "optional: the front-end features measured", items=STR),
                }),
            }),
        }),
    },
    "$defs": {"range_model_axis": _range_model(nested=False)},
}


def validate_sensor_model(doc: object) -> None:
    """Raise ValueError listing every way `doc` breaks the schema (needs the `jsonschema` package)."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(_SCHEMA)
    errors = sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path))
    if errors:
        lines = [f"{'/'.join(str(p) for p in e.absolute_path) or '(document)'}: {e.message}" for e in errors[:20]]
        more = f" (and {len(errors) - 20} more)" if len(errors) > 20 else ""
        raise ValueError(f"not a valid {SCHEMA_ID} document{more}:\n  " + "\n  ".join(lines))
