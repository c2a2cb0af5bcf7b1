"""The noise a tool takes on its command line, or assumes in its code, as comment lines for the
files that go to it: Kalibr's --reprojection-sigma, mrcal's --q-observation-stdev, and
ORB-SLAM3's per-level sigma beside the measured one.

Pure Python: these lines go into the ROS/OpenCV-style text exports (export_formats.py).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ..detector_noise_model import GATE_NOTE, ORB_LEVELS, ORB_SCALE_FACTOR, sigma_text
from .constant_sigma import constant_sigma, corner_sigma_px, detector_bands

__all__ = ["kalibr_command_comment", "mrcal_command_comment", "orbslam3_level_comment"]


def _lines(text_lines: Iterable[str]) -> str:
    return "".join(f"# {line}\n" for line in text_lines)


def kalibr_command_comment(doc: dict[str, Any], working_range_m: float | None = None) -> str:
    """kalibr_calibrate_imu_camera's command line with --reprojection-sigma: Kalibr weighs the
    target's corners with it (kalibr_calibrate_imu_camera, IccSensors.py: IccCamera
    reprojectionSigma), so the checkerboard corners' own sigma is the measured value."""
    if not doc.get("range_model"):
        return ""
    c = constant_sigma(doc, working_range_m=working_range_m, key="--reprojection-sigma")
    return _lines([
        "Kalibr camera-IMU calibration with this camera and its measured corner noise (--cams: this file):",
        f"  kalibr_calibrate_imu_camera --bag YOUR.bag --cams camchain.yaml --imu imu.yaml "
        f"--target checkerboard.yaml --reprojection-sigma {c.sigma_px:.3g}",
        *c.lines,
        "  measured on a checkerboard: an aprilgrid's corners are detected differently and may differ",
    ])


def mrcal_command_comment(doc: dict[str, Any], working_range_m: float | None = None) -> str:
    """mrcal-triangulate's command line with --q-observation-stdev (the noise of the matched
    feature; mrcal-triangulate matches it by template correlation, mrcal.match_feature)."""
    if not doc.get("range_model"):
        return ""
    c = constant_sigma(doc, working_range_m=working_range_m, detector="klt", key="--q-observation-stdev")
    return _lines([
        "mrcal triangulation with this camera's measured pixel noise (two models: this one and the second "
        "camera's, with its extrinsics):",
        f"  mrcal-triangulate --q-observation-stdev {c.sigma_px:.3g} camera0.cameramodel camera1.cameramodel "
        f"image0.jpg image1.jpg X0 Y0",
        *c.lines,
        "  --q-calibration-stdev needs mrcal's own optimization_inputs, which this file does not carry",
    ])


def orbslam3_level_comment(doc: dict[str, Any]) -> str:
    """ORB-SLAM3's assumed sigma per pyramid level (ORBextractor.cc: mvLevelSigma2[i] =
    mvScaleFactor[i]^2, i.e. 1 px at level 0 times scaleFactor^i, in level-0 pixels; no settings
    key) beside the measured ORB sigma per level when the model has it."""
    orb = (doc.get("detector_noise") or {}).get("detectors", {}).get("orb") or {}
    levels = {int(row["level"]): row for row in orb.get("levels", []) if row.get("sigma_px") is not None}
    lines = ["ORB-SLAM3's pixel noise is not a settings key: ORBextractor.cc sets sigma^2 = scaleFactor^(2 level) "
             "(1 px at level 0, in level-0 px)",
             "  level  scale  ORB-SLAM3 sigma (px)  measured ORB sigma (px)  keypoints"]
    for level in range(ORB_LEVELS):
        scale = ORB_SCALE_FACTOR ** level
        row = levels.get(level)
        measured = sigma_text(row) if row else "-"
        n = str(row["n"]) if row else "-"
        lines.append(f"  {level:<5}  {scale:<5.3f}  {scale:<20.3f}  {measured:<23}  {n}")
    if not levels:
        lines.append("  measured: not in this model (camsensor analyze --detector-noise orb measures it per level)")
    else:
        lines.append("  measured sigma is about each level's mean offset; the mean offsets (px) are in the "
                     "model's detector_noise section")
        if any(row.get("gate_limited") for row in levels.values()):
            lines.append("  " + GATE_NOTE)
    rm = doc.get("range_model")
    if rm:
        lo, hi = (float(v) for v in rm["valid_range_m"])
        lines.append(f"  for comparison, checkerboard corners: {corner_sigma_px(rm, lo):.3f} px at {lo:.2f} m, "
                     f"{corner_sigma_px(rm, hi):.3f} px at {hi:.2f} m")
    if detector_bands(doc, "orb"):
        lines.append("  the measured ORB sigma per range band is in the model's detector_noise section")
    return _lines(lines)
