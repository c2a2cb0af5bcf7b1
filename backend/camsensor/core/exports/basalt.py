"""Basalt: its calibration JSON (the camera) and its VIO config JSON (the pixel noise in
config.vio_obs_std_dev), as Basalt's cereal JSON archives read them.

Both files are cereal JSON archives: one top-level member "value0", every key read by name
(basalt-headers serialization/headers_serialization.h for the calibration; basalt
src/utils/vio_config.cpp for the config) and required: a missing key throws. A member that no
loader asks for is skipped, which is where camsensor's note goes ("camsensor.note").

Units of vio_obs_std_dev: Basalt's residual is projection - observation in pixels
(utils/ba_utils.h, linearizePoint); each observation costs huber(|r|) / vio_obs_std_dev^2
(linearization/landmark_block_abs_dynamic.hpp), where the Huber threshold
vio_obs_huber_thresh is compared with the raw 2D residual norm |r| in pixels, not in sigmas.
Inside the threshold the cost is the Gaussian 0.5 |r|^2 / sigma^2, so vio_obs_std_dev is the
per-axis pixel sigma exactly; the threshold is a pixel distance. Basalt's defaults (std 0.5 px,
threshold 1.0 px) put it at 2 sigma of the residual norm; camsensor keeps that ratio, so the
same share of Gaussian inliers (exp(-2), 13.5%) is down-weighted as in Basalt's own tuning.

Camera: fisheye is Basalt's kb4 exactly (Kannala-Brandt 4 = cv2.fisheye); a pinhole without
distortion is Basalt's pinhole. Basalt has no radial-tangential model, so another camera is
written as the kb4 least-squares fit to its projection over the image (cx, cy and fy/fx kept)
when that fit is within KB4_MAX_RMS_PX RMS of the calibrated camera; the file says how close
it is (RMS, 95th percentile and worst pixel).
"""

from __future__ import annotations

import json
import math
from typing import Any

from ..export_formats import noise_comment_lines
from .constant_sigma import constant_sigma

__all__ = ["FILES", "KB4_MAX_RMS_PX", "files", "kb4_fit"]

FILES = ("basalt_calib.json", "basalt_config.json")
FRONT_END_DETECTOR = "klt"           # Basalt tracks patches by optical flow (KLT-like)
HUBER_PER_SIGMA = 2.0                # Basalt's default vio_obs_huber_thresh / vio_obs_std_dev = 1.0 / 0.5
KB4_MAX_RMS_PX = 0.1               # kb4 fit to a pinhole camera: RMS deviation over the image
_GRID = 41                           # pixels per image side sampled for the kb4 fit

# config.* keys in the order Basalt serializes them (vio_config.cpp), at the values of Basalt's
# data/euroc_config.json; vio_obs_std_dev and vio_obs_huber_thresh are set by `files`.
_CONFIG = [
    ("optical_flow_type", "frame_to_frame"), ("optical_flow_detection_grid_size", 50),
    ("optical_flow_max_recovered_dist2", 0.04), ("optical_flow_pattern", 51), ("optical_flow_max_iterations", 5),
    ("optical_flow_epipolar_error", 0.005), ("optical_flow_levels", 3), ("optical_flow_skip_frames", 1),
    ("vio_linearization_type", "ABS_QR"), ("vio_sqrt_marg", True), ("vio_max_states", 3), ("vio_max_kfs", 7),
    ("vio_min_frames_after_kf", 5), ("vio_new_kf_keypoints_thresh", 0.7), ("vio_debug", False),
    ("vio_extended_logging", False), ("vio_max_iterations", 7), ("vio_obs_std_dev", None),
    ("vio_obs_huber_thresh", None), ("vio_min_triangulation_dist", 0.05), ("vio_enforce_realtime", False),
    ("vio_use_lm", True), ("vio_lm_lambda_initial", 1e-4), ("vio_lm_lambda_min", 1e-6), ("vio_lm_lambda_max", 1e2),
    ("vio_scale_jacobian", False), ("vio_init_pose_weight", 1e8), ("vio_init_ba_weight", 1e1),
    ("vio_init_bg_weight", 1e2), ("vio_marg_lost_landmarks", True), ("vio_kf_marg_feature_ratio", 0.1),
    ("mapper_obs_std_dev", 0.25), ("mapper_obs_huber_thresh", 1.5), ("mapper_detection_num_points", 800),
    ("mapper_num_frames_to_match", 30), ("mapper_frames_to_match_threshold", 0.04), ("mapper_min_matches", 20),
    ("mapper_ransac_threshold", 5e-5), ("mapper_min_track_length", 5), ("mapper_max_hamming_distance", 70),
    ("mapper_second_best_test_ratio", 1.2), ("mapper_bow_num_bits", 16), ("mapper_min_triangulation_dist", 0.07),
    ("mapper_no_factor_weights", False), ("mapper_use_factors", True), ("mapper_use_lm", True),
    ("mapper_lm_lambda_min", 1e-32), ("mapper_lm_lambda_max", 1e3),
]

# Basalt's own IMU defaults (basalt-headers calibration.hpp, Calibration()): placeholders for the user's IMU
_IMU_DEFAULTS = {"imu_update_rate": 200.0, "accel_noise_std": [0.016] * 3, "gyro_noise_std": [0.000282] * 3,
                 "accel_bias_std": [0.001] * 3, "gyro_bias_std": [0.0001] * 3}


def kb4_fit(camera_dict: dict[str, Any]) -> tuple[dict[str, float], dict[str, float]]:
    """({fx fy cx cy k1..k4}, {rms_px, p95_px, max_px}): Basalt's kb4 fitted to the camera's
    projection over the image (the rays of a grid of pixels through the calibrated model). With
    cx, cy and fy/fx kept, u - cx = fx' dir_x theta_d(theta) is linear in (fx', fx' k1..fx' k4),
    so the fit is one linear least-squares solve."""
    import numpy as np

    from ..camera import Camera
    from ..unproject import unproject_px

    cam = Camera.from_dict(camera_dict)
    w, h = cam.image_size_px
    u, v = np.meshgrid(np.linspace(-0.5, w - 0.5, _GRID), np.linspace(-0.5, h - 0.5, _GRID))
    uv = np.column_stack([u.ravel(), v.ravel()])
    xy = unproject_px(cam, uv)
    r = np.hypot(xy[:, 0], xy[:, 1])
    ok = np.isfinite(r) & (r > 1e-12)          # the principal point itself constrains nothing
    uv, xy, r = uv[ok], xy[ok], r[ok]
    theta = np.arctan(r)
    dir_x, dir_y = xy[:, 0] / r, xy[:, 1] / r
    basis = np.column_stack([theta ** (2 * i + 1) for i in range(5)])
    A = np.vstack([cam.fx * dir_x[:, None] * basis, cam.fy * dir_y[:, None] * basis])
    b = np.concatenate([uv[:, 0] - cam.cx, uv[:, 1] - cam.cy])
    a = np.linalg.lstsq(A, b, rcond=None)[0]
    d = basis @ a
    err = np.linalg.norm(np.column_stack([cam.fx * dir_x * d + cam.cx, cam.fy * dir_y * d + cam.cy]) - uv, axis=1)
    s = float(a[0])
    params = {"fx": cam.fx * s, "fy": cam.fy * s, "cx": cam.cx, "cy": cam.cy,
              **{f"k{i}": float(a[i] / s) for i in range(1, 5)}}
    return params, {"rms_px": float(np.sqrt(np.mean(err ** 2))), "p95_px": float(np.quantile(err, 0.95)),
                    "max_px": float(err.max())}


def _camera(doc: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """(Basalt's intrinsics entry, note lines) for the model's camera; ValueError if kb4 cannot
    express it within KB4_MAX_DEVIATION_PX."""
    cam = doc.get("camera") or {}
    model, dist = cam.get("model"), {n: float(v) for n, v in (cam.get("distortion") or {}).items()}
    k = {n: float(cam[n]) for n in ("fx", "fy", "cx", "cy")}
    if not all(math.isfinite(v) for v in (*k.values(), *dist.values())):
        raise ValueError("the camera parameters are not finite numbers: the calibration failed, re-run it")
    if model == "fisheye":
        return {"camera_type": "kb4", "intrinsics": {**k, **{n: dist[n] for n in ("k1", "k2", "k3", "k4")}}}, \
            ["camera: Basalt's kb4 is cv2.fisheye's equidistant model: the calibration exactly"]
    if not any(dist.values()):
        return {"camera_type": "pinhole", "intrinsics": k}, ["camera: pinhole without distortion, exactly"]
    params, dev = kb4_fit(cam)
    if dev["rms_px"] > KB4_MAX_RMS_PX:
        raise ValueError(
            f"Basalt has no radial-tangential model, and its kb4 fitted to this {model} camera differs from it "
            f"by {dev['rms_px']:.2g} px RMS over the image (more than {KB4_MAX_RMS_PX} px): calibrate with the fisheye "
            f"model (Basalt's kb4 exactly), or hold the tangential terms (--fix tangential) so kb4 can follow it")
    return {"camera_type": "kb4", "intrinsics": params}, [
        f"camera: Basalt has no {model} model; this is its kb4 fitted to the calibrated camera over the image "
        f"(cx cy kept): {dev['rms_px']:.2g} px RMS, {dev['p95_px']:.2g} px at the 95th percentile, "
        f"{dev['max_px']:.2g} px at most (the image corners) from it"]


def files(doc: dict[str, Any], *, working_range_m: float | None = None) -> dict[str, str]:
    """{file name: text} of Basalt's calibration and VIO config for this camera."""
    intrinsics, camera_note = _camera(doc)
    w, h = (int(v) for v in doc["camera"]["image_size_px"])
    c = constant_sigma(doc, working_range_m=working_range_m, detector=FRONT_END_DETECTOR,
                       key="config.vio_obs_std_dev")
    huber = HUBER_PER_SIGMA * c.sigma_px
    header = list(noise_comment_lines(doc))
    calib = {
        "T_imu_cam": [{"px": 0.0, "py": 0.0, "pz": 0.0, "qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0}],
        "intrinsics": [intrinsics],
        "resolution": [[w, h]],
        "calib_accel_bias": [0.0] * 9,
        "calib_gyro_bias": [0.0] * 12,
        **_IMU_DEFAULTS,
        "cam_time_offset_ns": 0,
        "vignette": [],
        "camsensor.note": header + camera_note + [
            "T_imu_cam is the identity: REPLACE it with your camera-IMU extrinsics (basalt_calibrate_imu, or "
            "Kalibr's; the Kalibr export has the command line with this camera's noise)",
            "imu_update_rate and the *_noise_std / *_bias_std are Basalt's own defaults (Calibration() in "
            "basalt-headers): REPLACE them with your IMU's; camsensor measures the camera only",
            "one camera: Basalt's VIO is built for a stereo pair; add the second camera's T_imu_cam, intrinsics "
            "and resolution entries (its own camsensor analysis)",
            "pixel convention: OpenCV's and Basalt's alike (integer coordinates at pixel centres)"],
    }
    values = {"vio_obs_std_dev": c.sigma_px, "vio_obs_huber_thresh": huber}
    config = {f"config.{key}": values.get(key, value) for key, value in _CONFIG}
    config["camsensor.note"] = header + list(c.lines) + [
        f"config.vio_obs_huber_thresh = {huber:.4g} px: Basalt compares it with the raw pixel norm of the "
        f"residual, not in sigmas; its defaults (1.0 px for 0.5 px) put it at {HUBER_PER_SIGMA:g} sigma, and so "
        f"does this file (exp(-2) = 13.5% of Gaussian inliers are down-weighted)",
        "vio_obs_std_dev is the per-axis pixel sigma: inside the Huber threshold an observation costs "
        "0.5 |r|^2 / vio_obs_std_dev^2 with r in pixels",
        "every other key is Basalt's data/euroc_config.json value; the mapper_* keys (basalt_mapper) are kept"]
    return {FILES[0]: json.dumps({"value0": calib}, indent=4) + "\n",
            FILES[1]: json.dumps({"value0": config}, indent=4) + "\n"}
