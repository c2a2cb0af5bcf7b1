"""JSON Schema of the sensor-model file's "rig" section (part of camsensor.sensor_model/1).

A rig's file is camera 0's model (every single-camera reader loads it unchanged) with this
section beside it: one block per camera, the transforms named with their direction, the
baselines, the pair noise and the rectification. No numpy (the schema command loads it cheaply).
"""

from __future__ import annotations

from typing import Any

__all__ = ["rig_schema"]

_NUM = {"type": "number"}
_NUM_OR_NULL = {"type": ["number", "null"]}
_STR = {"type": "string"}
_MATRIX4 = {"type": "array", "items": {"type": "array", "items": _NUM, "minItems": 4, "maxItems": 4},
            "minItems": 4, "maxItems": 4}
_MATRIX3 = {"type": "array", "items": {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3},
            "minItems": 3, "maxItems": 3}
_PAIR_NAMES = {"type": "array", "items": _STR, "minItems": 2, "maxItems": 2, "description": "[camera a, camera b]"}
_CI = {"type": ["array", "null"], "items": _NUM, "minItems": 2, "maxItems": 2, "description": "95% interval [lo, hi]"}


def rig_schema(camera_schema: dict[str, Any], range_model_schema: dict[str, Any]) -> dict[str, Any]:
    """The "rig" property; camera and range-model blocks use the file's own schemas."""
    camera_block = {
        "type": "object",
        "required": ["name", "camera", "range_model", "T_cam_cam0"],
        "properties": {
            "name": {"type": "string", "pattern": "^[A-Za-z][A-Za-z0-9_-]{0,31}$"},
            "camera": camera_schema,
            "range_model": range_model_schema,
            "range_definition": {"enum": ["euclidean", "depth"]},
            "calibration": {"type": "object", "description": "this camera's RMS and image counts in the joint solve"},
            "T_cam_cam0": {**_MATRIX4, "description": "maps the reference camera's points into this camera's frame, "
                                                      "metres (identity for the reference)"},
            "rt_cam_cam0": {"type": "array", "items": _NUM, "minItems": 6, "maxItems": 6,
                            "description": "T_cam_cam0 as [rotation vector rad (3), translation m (3)] (mrcal's rt)"},
            "T_cam_cam0_covariance": {"type": "object", "required": ["names", "matrix"],
                                      "description": "6x6 covariance of (rotation vector, translation) of T_cam_cam0",
                                      "properties": {"names": {"type": "array", "items": _STR},
                                                     "matrix": {"type": "array", "items": {"type": "array"}}}},
        },
    }
    baseline = {
        "type": "object",
        "required": ["pair", "transform", "baseline_m", "baseline_std_m", "rotation_deg", "rotation_std_deg"],
        "properties": {
            "pair": _PAIR_NAMES, "transform": {"type": "string", "description": "the key in transforms (T_b_a)"},
            "baseline_m": {"type": "number", "minimum": 0, "description": "distance between the camera centres"},
            "baseline_std_m": _NUM, "rotation_deg": _NUM, "rotation_std_deg": _NUM,
            "rotation_vector_rad": {"type": "array", "items": _NUM}, "translation_m": {"type": "array", "items": _NUM},
            "translation_std_m": {"type": "array", "items": _NUM},
            "centre_in_reference_m": {"type": "array", "items": _NUM,
                                      "description": "camera b's centre in camera a's frame"},
            "E": {**_MATRIX3, "description": "essential matrix: x_b^T E x_a = 0 (normalised coordinates)"},
            "F": {**_MATRIX3, "description": "fundamental matrix: u_b^T F u_a = 0 (undistorted pixels), F[2][2] = 1"},
        },
    }
    noise_group = {
        "type": "object", "required": ["label", "source", "n_pairs", "correlation_uv"],
        "properties": {
            "label": _STR, "source": {"enum": ["tag", "measured", "all"]},
            "range_m": {"type": ["array", "null"], "items": _NUM},
            "n_pairs": {"type": "integer", "minimum": 0}, "n_frames": {"type": "integer", "minimum": 0},
            "correlation_uv": {"type": "array", "items": _NUM_OR_NULL, "minItems": 2, "maxItems": 2,
                               "description": "corr(noise_a, noise_b) of the same corner, per axis u, v"},
            "correlation_ci95_uv": {"type": "array", "items": _CI},
            "correlation": _NUM_OR_NULL, "correlation_ci95": _CI,
            "disparity_sigma_px": _NUM_OR_NULL, "disparity_sigma_ci95_px": _CI,
            "mean_depth_m": _NUM_OR_NULL, "depth_sigma_m": _NUM_OR_NULL, "depth_sigma_ci95_m": _CI,
            "triangulation_sigma_m": _NUM_OR_NULL, "triangulation_sigma_ci95_m": _CI,
        },
    }
    return {
        "type": "object",
        "description": ("optional: the rig of cameras this file's camera belongs to (the top-level camera is the "
                        "reference, cameras[0]); transforms T_<to>_<from> map points in camera <from>'s frame "
                        "into camera <to>'s, metres"),
        "required": ["reference", "cameras", "transforms"],
        "properties": {
            "reference": _STR, "convention": _STR,
            "cameras": {"type": "array", "items": camera_block, "minItems": 2},
            "transforms": {"type": "object", "additionalProperties": _MATRIX4,
                           "propertyNames": {"pattern": "^T_[A-Za-z][A-Za-z0-9_-]*_[A-Za-z][A-Za-z0-9_-]*$"}},
            "baselines": {"type": "array", "items": baseline},
            "pair_noise": {"type": "array", "items": {
                "type": "object", "required": ["pair", "groups"],
                "properties": {"pair": _PAIR_NAMES, "groups": {"type": "array", "items": noise_group},
                               "f_px": _NUM, "baseline_m": _NUM, "depth_formula": _STR, "disparity_formula": _STR,
                               "ci95_method": _STR, "correlation_method": _STR}}},
            "rectification": {"type": "array", "items": {
                "type": "object", "required": ["pair"],
                "properties": {"pair": _PAIR_NAMES, "R1": _MATRIX3, "R2": _MATRIX3,
                               "P1": {"type": "array", "items": {"type": "array", "items": _NUM}},
                               "P2": {"type": "array", "items": {"type": "array", "items": _NUM}},
                               "Q": _MATRIX4, "alpha": _NUM, "f_px": _NUM, "Tx_px_m": _NUM, "horizontal": {"type": "boolean"},
                               "epipolar": {"type": "object"}, "skipped": _STR}}},
            "joint_calibration": {"type": "object"}, "pairing": {"type": "object"}, "checks": {"type": "object"},
            "warnings": {"type": "array", "items": _STR},
        },
    }
