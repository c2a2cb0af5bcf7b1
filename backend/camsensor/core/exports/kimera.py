"""Kimera-VIO: LeftCameraParams.yaml (the camera) and BackendParams.yaml (the pixel noise in
smartNoiseSigma, monoNoiseSigma and stereoNoiseSigma), as Kimera's YamlParser reads them.

Kimera opens both with cv::FileStorage (include/kimera-vio/utils/YamlParser.h) and CHECK-fails
on any missing key, so BackendParams.yaml carries every key that BackendParams and
RegularVioBackendParams read (src/backend/VioBackendParams.cpp, RegularVioBackendParams.cpp),
with the values of Kimera's params/EurocMono/BackendParams.yaml except the noise keys.
Kimera's smart and projection factors take these sigmas in pixels of its undistorted image
(an isotropic noise model on the pixel residual); the robust norms' parameters (monoNormParam,
stereoNormParam) act on the whitened residual, i.e. in sigmas, so they keep their meaning.

The camera's distortion coefficients go to cv::undistortPoints / cv::initUndistortRectifyMap
(src/frontend/UndistorterRectifier.cpp) in OpenCV's order and length, so every pinhole model
(4, 5 or 8 coefficients) is exact; fisheye is Kimera's equidistant (cv::fisheye).
"""

from __future__ import annotations

from typing import Any

from ..export_formats import _camera, _num, _nums, noise_comment_lines
from .constant_sigma import constant_sigma

__all__ = ["FILES", "files"]

FILES = ("LeftCameraParams.yaml", "BackendParams.yaml")
FRONT_END_DETECTOR = "klt"          # Kimera's frontend: GFTT (Shi-Tomasi) corners tracked by KLT

# Every BackendParams / RegularVioBackendParams key, at params/EurocMono/BackendParams.yaml's value
_BACKEND = [
    ("backend_modality", "0"), ("autoInitialize", "0"), ("roundOnAutoInitialize", "0"),
    ("initialPositionSigma", "1.0e-05"), ("initialRollPitchSigma", "0.174533"), ("initialYawSigma", "0.00174533"),
    ("initialVelocitySigma", "0.001"), ("initialAccBiasSigma", "0.1"), ("initialGyroBiasSigma", "0.01"),
    ("linearizationMode", "0"), ("degeneracyMode", "1"), ("rankTolerance", "1.0"),
    ("landmarkDistanceThreshold", "10.0"), ("outlierRejection", "3.0"), ("retriangulationThreshold", "0.001"),
    ("smartNoiseSigma", None), ("monoNoiseSigma", None), ("monoNormType", "2"), ("monoNormParam", "4.6851"),
    ("stereoNoiseSigma", None), ("stereoNormType", "2"), ("stereoNormParam", "4.6851"),
    ("regularityNoiseSigma", "0.03"), ("regularityNormType", "1"), ("regularityNormParam", "0.04"),
    ("addBetweenStereoFactors", "0"), ("betweenRotationPrecision", "0.0"), ("betweenTranslationPrecision", "100.0"),
    ("relinearizeThreshold", "0.01"), ("relinearizeSkip", "1"), ("zero_velocity_precision", "1000.0"),
    ("no_motion_position_precision", "1000.0"), ("no_motion_rotation_precision", "10000.0"),
    ("constant_vel_precision", "100.0"), ("numOptimize", "1"), ("nr_states", "25"),
    ("wildfire_threshold", "0.001"), ("useDogLeg", "0"), ("pose_guess_source", "0"),
    ("mono_translation_scale_factor", "0.1"),
]


def _distortion(model: str, dist: dict[str, float]) -> tuple[str, list[float]]:
    if model == "fisheye":
        return "equidistant", [dist[n] for n in ("k1", "k2", "k3", "k4")]
    names = {"paper": ("k1", "k2", "p1", "p2"), "radtan": ("k1", "k2", "p1", "p2"),
             "opencv5": ("k1", "k2", "p1", "p2", "k3"),
             "rational": ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")}[model]
    return "radtan", [dist.get(n, 0.0) for n in names]


def files(doc: dict[str, Any], *, working_range_m: float | None = None, fps: int = 30) -> dict[str, str]:
    """{file name: text}: Kimera's left-camera and backend parameters for this camera; `fps` is
    the camera's rate_hz (a positive whole number)."""
    if isinstance(fps, bool) or not isinstance(fps, int) or fps < 1:
        raise ValueError(f"fps must be a positive whole number of frames per second (got {fps!r}); "
                         "Kimera reads rate_hz as an integer")
    model, w, h, k, dist = _camera(doc)
    dist_model, d = _distortion(model, dist)
    c = constant_sigma(doc, working_range_m=working_range_m, detector=FRONT_END_DETECTOR,
                       key="smartNoiseSigma = monoNoiseSigma = stereoNoiseSigma")
    header = "".join(f"# {line}\n" for line in noise_comment_lines(doc))
    camera = (
        "%YAML:1.0\n" + header
        + "camera_id: left_cam\n"
        + "# T_BS (camera -> body) is the identity: REPLACE it with your camera's extrinsics (e.g. Kalibr's)\n"
        + "T_BS:\n  cols: 4\n  rows: 4\n"
        + "  data: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]\n"
        + "# the camera's frame rate (camsensor --fps)\n"
        + f"rate_hz: {fps}\n"
        + f"resolution: [{w}, {h}]\n"
        + "camera_model: pinhole\n"
        + f"intrinsics: {_nums([k['fx'], k['fy'], k['cx'], k['cy']])}\n"
        + f"# camsensor model {model}: OpenCV's distortion vector, as Kimera passes it to cv::undistortPoints\n"
        + f"distortion_model: {dist_model}\n"
        + f"distortion_coefficients: {_nums(d)}\n"
    )
    values = {"smartNoiseSigma": c.sigma_px, "monoNoiseSigma": c.sigma_px, "stereoNoiseSigma": c.sigma_px}
    backend = (
        "%YAML:1.0\n" + header
        + "# Kimera-VIO backend parameters written by camsensor: the three *NoiseSigma keys are measured\n"
        + "# (pixels of the undistorted image); every other key is Kimera's params/EurocMono value\n"
        + c.comment()
        + "".join(f"{key}: {_num(values[key]) if value is None else value}\n" for key, value in _BACKEND)
    )
    return {FILES[0]: camera, FILES[1]: backend}
