"""VINS-Fusion (and VINS-Mono): the camodocal camera YAML, and the one line of code that holds
its pixel noise, as a patch with the measured value.

VINS has no pixel-noise key: vins_estimator/src/estimator/estimator.cpp (Estimator::setParameter,
lines 105-107 at HKUST-Aerial-Robotics/VINS-Fusion be55a93) sets
    ProjectionTwoFrameOneCamFactor::sqrt_info = FOCAL_LENGTH / 1.5 * Matrix2d::Identity();
with FOCAL_LENGTH = 460 (parameters.h). The factors' residuals are on the normalised image
plane, so this is a pixel sigma of 1.5 px for a 460 px focal length, and 1.5 f / 460 px for a
camera of focal length f. The patch replaces it with diag(fx, fy) / sigma_px: the measured
sigma in this camera's own pixels. FOCAL_LENGTH itself also scales VINS' parallax and outlier
thresholds and stays as it is.

The camera file is what camodocal's CameraFactory reads (camera_models/src/camera_models/
CameraFactory.cc and the model's Parameters::readFromYamlFile): PINHOLE (k1 k2 p1 p2) for the
paper and radtan models, PINHOLE_FULL (OpenCV's rational model: k1..k6, p1, p2) for opencv5 and
rational, KANNALA_BRANDT (k2..k5 = cv2.fisheye's k1..k4, mu mv u0 v0 = fx fy cx cy) for fisheye:
each the calibration exactly.
"""

from __future__ import annotations

from typing import Any

from ..export_formats import _camera, _num, noise_comment_lines
from .constant_sigma import constant_sigma

__all__ = ["FACTORS", "PATCH_FILE", "camera_file_name", "camodocal_yaml", "files", "patch_text", "sqrt_info_line"]

PATCH_FILE = "vins_sqrt_info.patch"
FRONT_END_DETECTOR = "klt"            # VINS' feature tracker: goodFeaturesToTrack + KLT
VINS_COMMIT = "be55a937a57436548ddfb1bd324bc1e9a9e828e0"
ESTIMATOR_CPP = "vins_estimator/src/estimator/estimator.cpp"
FACTORS = ("ProjectionTwoFrameOneCamFactor", "ProjectionTwoFrameTwoCamFactor", "ProjectionOneFrameTwoCamFactor")
# estimator.cpp lines 102-110 at VINS_COMMIT: three lines of context, the three noise lines, three more
_BEFORE = ('        cout << " exitrinsic cam " << i << endl  << ric[i] << endl << tic[i].transpose() << endl;',
           "    }", "    f_manager.setRic(ric);")
_AFTER = ("    td = TD;", "    g = G;", '    cout << "set g " << g.transpose() << endl;')
ORIGINAL_LINE = "    {factor}::sqrt_info = FOCAL_LENGTH / 1.5 * Matrix2d::Identity();"
FIRST_CONTEXT_LINE = 102


def camera_file_name(model: str) -> str:
    return {"fisheye": "cam0_kannala_brandt.yaml", "opencv5": "cam0_pinhole_full.yaml",
            "rational": "cam0_pinhole_full.yaml"}.get(model, "cam0_pinhole.yaml")


def camodocal_yaml(doc: dict[str, Any]) -> str:
    model, w, h, k, dist = _camera(doc)
    if model == "fisheye":
        kind = "KANNALA_BRANDT"
        groups = [("projection_parameters", [("k2", dist["k1"]), ("k3", dist["k2"]), ("k4", dist["k3"]),
                                             ("k5", dist["k4"]), ("mu", k["fx"]), ("mv", k["fy"]),
                                             ("u0", k["cx"]), ("v0", k["cy"])])]
    else:
        kind = "PINHOLE_FULL" if model in ("opencv5", "rational") else "PINHOLE"
        names = ("k1", "k2", "k3", "k4", "k5", "k6", "p1", "p2") if kind == "PINHOLE_FULL" else ("k1", "k2", "p1", "p2")
        groups = [("distortion_parameters", [(n, dist.get(n, 0.0)) for n in names]),
                  ("projection_parameters", [(n, k[n]) for n in ("fx", "fy", "cx", "cy")])]
    return (
        "%YAML:1.0\n---\n"
        + "".join(f"# {line}\n" for line in noise_comment_lines(doc))
        + f"model_type: {kind}\ncamera_name: camera\nimage_width: {w}\nimage_height: {h}\n"
        + "".join(f"{group}:\n" + "".join(f"   {n}: {_num(v)}\n" for n, v in items) for group, items in groups)
    )


def sqrt_info_line(factor: str, fx: float, fy: float, sigma_px: float) -> str:
    return f"    {factor}::sqrt_info = Eigen::Vector2d({_num(fx)} / {_num(sigma_px)}, {_num(fy)} / {_num(sigma_px)}).asDiagonal();"


def patch_text(doc: dict[str, Any], *, working_range_m: float | None = None) -> str:
    """A unified diff of estimator.cpp that puts the measured sigma into the three sqrt_info lines,
    with how to apply it and what to set in the VINS config before it."""
    model, w, h, k, _dist = _camera(doc)
    c = constant_sigma(doc, working_range_m=working_range_m, detector=FRONT_END_DETECTOR, key="sigma_px")
    n_new = 3 + 2 + 3 + 3
    lines = [
        "camsensor: VINS-Fusion's pixel noise for this camera (there is no settings key: it is code).",
        "",
        f"1. In your VINS config (e.g. config/euroc/euroc_mono_imu_config.yaml): cam0_calib: \"{camera_file_name(model)}\" "
        f"(the camera file beside this patch), image_width: {w}, image_height: {h}.",
        "2. From the VINS-Fusion checkout: patch -p1 < " + PATCH_FILE + ", then rebuild (catkin_make).",
        "",
        "VINS sets sqrt_info = FOCAL_LENGTH / 1.5 (FOCAL_LENGTH = 460): its residuals are on the normalised image",
        f"plane, so that is 1.5 px at f = 460 px, {1.5 * k['fx'] / 460:.3g} px at this camera's fx = {k['fx']:.1f} px. "
        f"The patch puts diag(fx, fy) / sigma_px there:",
        *c.lines,
        "The TwoCam factors pair cam0 with cam1: for a stereo rig give them cam1's own fx, fy and sigma if they differ.",
        "FOCAL_LENGTH itself also scales VINS' parallax and outlier thresholds: leave it.",
        "",
        f"--- a/{ESTIMATOR_CPP}",
        f"+++ b/{ESTIMATOR_CPP}",
        f"@@ -{FIRST_CONTEXT_LINE},9 +{FIRST_CONTEXT_LINE},{n_new} @@",
        *(" " + line for line in _BEFORE),
        *("-" + ORIGINAL_LINE.format(factor=f) for f in FACTORS),
        f"+    // camsensor: the measured pixel sigma {c.sigma_px:.4g} px ({c.rule}) in this camera's pixels,",
        "+    // sqrt_info = diag(fx, fy) / sigma_px on the normalised image plane",
        *("+" + sqrt_info_line(f, k["fx"], k["fy"], c.sigma_px) for f in FACTORS),
        *(" " + line for line in _AFTER),
    ]
    return "\n".join(lines) + "\n"


def files(doc: dict[str, Any], *, working_range_m: float | None = None) -> dict[str, str]:
    """{file name: text}: the camodocal camera YAML and the sqrt_info patch."""
    model = _camera(doc)[0]
    return {camera_file_name(model): camodocal_yaml(doc), PATCH_FILE: patch_text(doc, working_range_m=working_range_m)}
