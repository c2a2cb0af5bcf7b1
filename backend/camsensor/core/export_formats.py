"""The sensor-model document as text in the formats SLAM systems read.

Pure functions from the "camsensor.sensor_model/1" document (a dict) to text:

- ``ros``      ROS camera_info YAML (camera_calibration_parsers / camera_info_manager)
- ``opencv``   OpenCV FileStorage YAML (cv2.FileStorage), with the noise model as real keys
- ``orbslam3`` ORB-SLAM3 settings, File.version "1.0" (parsed by cv::FileStorage in Settings.cc)
- ``kalibr``   Kalibr camchain YAML (cam0 with pinhole + radtan / equidistant)
- ``mrcal``    mrcal .cameramodel (a Python literal; LENSMODEL_OPENCV4 / OPENCV5 / OPENCV8)
- ``json``     the document itself

The estimator formats (OpenVINS, Basalt, Kimera-VIO, VINS-Fusion: several files each) and the
registry of every format, with `export_support` (which formats can express a model, and why
not), are in `core/exports/`. Every string written into a text format passes through
`core.text_policy.one_line`.

Every YAML file opens with a comment header carrying the fitted noise model R(range),
so formats with a fixed schema still travel with it (comments are ignored by every reader).

Numbers are written with ``repr`` (shortest round-trip form) so they read back bit-exact,
and always with a decimal point: PyYAML reads ``1e-05`` as a string, ``1.0e-05`` as a float.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable
from typing import Any

from .detector_noise_model import ORB_LEVELS, ORB_SCALE_FACTOR
from .exports.command_lines import kalibr_command_comment, mrcal_command_comment, orbslam3_level_comment
from .camera_models import MODELS as CAMERA_DISTORTION
from .text_policy import one_line, yaml_double_quoted

__all__ = [
    "DEFAULT_CAMERA_NAME", "DEFAULT_FPS", "FORMATS", "export_text", "kalibr_camera_block", "kalibr_yaml",
    "mrcal_cameramodel", "noise_comment_lines", "noise_formula", "noise_params", "opencv_yaml",
    "optimal_new_camera_matrix_alpha0", "orbslam3_yaml", "ros_camera_info_yaml", "ros_camera_name",
]

# Distortion names per model, OpenCV order (numpy-free, like this module: the CLI reads FORMATS).
_MODEL_COEFFS = CAMERA_DISTORTION

FORMATS: dict[str, str] = {  # format -> file name suffix
    "json": ".json",
    "ros": "-ros.yaml",
    "opencv": "-opencv.yaml",
    "orbslam3": "-orbslam3.yaml",
    "kalibr": "-kalibr.yaml",
    "mrcal": ".cameramodel",
}

DEFAULT_CAMERA_NAME = "camera"   # ROS camera_name
DEFAULT_FPS = 30                 # ORB-SLAM3 Camera.fps (frames per second of the image stream)

# Kalibr's radtan has no k3; a k3 whose effect at the image corners stays below this is dropped.
KALIBR_K3_NEGLIGIBLE_PX = 0.01

# camsensor camera model -> mrcal lens model (intrinsics fx fy cx cy + these coefficients)
MRCAL_LENSMODELS = {"paper": ("LENSMODEL_OPENCV4", ("k1", "k2", "p1", "p2")),
                    "radtan": ("LENSMODEL_OPENCV4", ("k1", "k2", "p1", "p2")),
                    "opencv5": ("LENSMODEL_OPENCV5", ("k1", "k2", "p1", "p2", "k3")),
                    "rational": ("LENSMODEL_OPENCV8", ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"))}


def export_text(doc: dict[str, Any], fmt: str, *, camera_name: str = DEFAULT_CAMERA_NAME,
                fps: int = DEFAULT_FPS, working_range_m: float | None = None) -> tuple[str, str]:
    """(file name suffix, text) of the sensor model `doc` in format `fmt` (one of FORMATS).

    `camera_name` goes into the ROS file (sanitised to a valid ROS name); `fps` (a positive whole
    number, default 30) into ORB-SLAM3's Camera.fps; `working_range_m` picks the range of the
    constant sigma in Kalibr's and mrcal's command lines (default: the largest sigma over the
    valid range). ValueError for an unknown format, a bad option, or a camera the format cannot
    express (the message says which model to calibrate with).
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}: use one of {', '.join(FORMATS)}")
    if fmt == "json":
        text = json.dumps(doc, indent=2)
    elif fmt == "ros":
        text = ros_camera_info_yaml(doc, camera_name=camera_name)
    elif fmt == "opencv":
        text = opencv_yaml(doc)
    elif fmt == "orbslam3":
        text = orbslam3_yaml(doc, fps=fps)
    elif fmt == "mrcal":
        text = mrcal_cameramodel(doc, working_range_m)
    else:
        text = kalibr_yaml(doc, working_range_m)
    return FORMATS[fmt], text


# ---------------------------------------------------------------- the camera and the noise model


def _camera(doc: dict[str, Any]) -> tuple[str, int, int, dict[str, float], dict[str, float]]:
    """(model, w, h, intrinsics {fx, fy, cx, cy}, distortion {name: value}) with checks."""
    try:
        cam = doc["camera"]
        model = cam["model"]
        w, h = (int(v) for v in cam["image_size_px"])
        k = {n: float(cam[n]) for n in ("fx", "fy", "cx", "cy")}
        dist_in = cam.get("distortion", {})
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"not a camsensor sensor model: its camera is incomplete ({exc})") from None
    if model not in _MODEL_COEFFS:
        raise ValueError(f"unknown camera model {model!r}: use one of {', '.join(_MODEL_COEFFS)}")
    missing = [n for n in _MODEL_COEFFS[model] if n not in dist_in]
    if missing:
        raise ValueError(f"the {model} camera lacks distortion {', '.join(missing)}")
    dist = {n: float(dist_in[n]) for n in _MODEL_COEFFS[model]}
    if not all(math.isfinite(v) for v in (*k.values(), *dist.values())):
        raise ValueError("the camera parameters are not finite numbers: the calibration failed, re-run it")
    return model, w, h, k, dist


def _pinhole5(dist: dict[str, float]) -> list[float]:
    """plumb_bob [k1, k2, p1, p2, k3]; the paper model is k1 with the rest 0."""
    return [dist.get(n, 0.0) for n in ("k1", "k2", "p1", "p2", "k3")]


def _num(x: float) -> str:
    """Shortest round-trip decimal, always with a '.', so every YAML reader sees a float."""
    s = repr(float(x))
    if "e" in s and "." not in s:
        mantissa, exponent = s.split("e")
        s = f"{mantissa}.0e{exponent}"
    return s


def _nums(values: Iterable[float]) -> str:
    return "[" + ", ".join(_num(v) for v in values) + "]"


def _signed(x: float, digits: int) -> str:
    return f"- {abs(x):.{digits}g}" if x < 0 else f"+ {x:.{digits}g}"


def noise_formula(range_model: dict[str, Any] | None) -> str:
    """The fitted sigma(r) as one line of text, e.g. "sigma(r) = 0.764 - 0.458 r px"."""
    if not range_model:
        return "no range model was fitted"
    form = range_model.get("form", "linear")
    if form == "linear":
        a, b = float(range_model["a_px_per_m"]), float(range_model["b_px"])
        return f"sigma(r) = {b:.4g} {_signed(a, 4)} r px"
    formula = range_model.get("formula")
    for alt in range_model.get("alternatives", []):
        if not formula and alt.get("form") == form:
            formula = alt.get("formula")
    if not formula:
        return f"sigma(r) of form {form}"
    # it is written into comments and quoted strings: one line, no double quotes
    return one_line(formula).replace('"', "'")


def noise_comment_lines(doc: dict[str, Any]) -> list[str]:
    """The noise-model header: R(range) (eq. 21), where it is valid, and the per-group sigmas."""
    rm = doc.get("range_model")
    lines = [f"camsensor sensor model ({doc.get('schema', 'camsensor.sensor_model/1')}), camera "
             f"model {doc.get('camera', {}).get('model', '?')}"]
    if rm:
        lo, hi = (float(v) for v in rm.get("valid_range_m", (math.nan, math.nan)))
        lines.append(f"camsensor noise model: {noise_formula(rm)}, r in m "
                     f"({doc.get('range_definition', 'euclidean')} range), valid {lo:.2f}-{hi:.2f} m "
                     f"(clamped outside); R = diag(sigma^2, sigma^2)")
        if rm.get("floor_px") is not None:
            lines.append(f"  r is clamped to [{lo:.4g}, {hi:.4g}] m before evaluation; sigma is floored at "
                         f"{float(rm['floor_px']):.4g} px")
        if rm.get("form", "linear") == "linear" and rm.get("a_stderr") is not None:
            lines.append(f"  a = {float(rm['a_px_per_m']):.4g} +- {float(rm['a_stderr']):.2g} px/m, "
                         f"b = {float(rm['b_px']):.4g} +- {float(rm['b_stderr']):.2g} px (1 sigma)")
    else:
        lines.append("camsensor noise model: none fitted (needs groups at two or more ranges)")
    for g in doc.get("groups", []):
        su, sv = (float(v) for v in g.get("sigma_px", (math.nan, math.nan)))
        lines.append(f"  group {g.get('label', '?')} ({g.get('source', '?')}): n = {g.get('n', '?')}, "
                     f"sigma_u = {su:.4g} px, sigma_v = {sv:.4g} px")
    rms = doc.get("calibration", {}).get("rms_px")
    if rms is not None:
        lines.append(f"calibration RMS reprojection error: {float(rms):.4g} px")
    # user text (labels, the range definition) must not end the comment and start a key
    return [one_line(line) if i == 0 or not line.startswith("  ") else "  " + one_line(line)
            for i, line in enumerate(lines)]


def _header(doc: dict[str, Any]) -> str:
    return "".join(f"# {line}\n" for line in noise_comment_lines(doc))


def noise_params(range_model: dict[str, Any]) -> tuple[str, dict[str, float]]:
    """(form, {parameter name: value}) of the form the range model evaluates: its `params`; for
    a file with only the paper's a, b, the linear a_px_per_m and b_px."""
    form = str(range_model.get("form", "linear"))
    params = range_model.get("params")
    if not params:
        for alt in range_model.get("alternatives", []):
            if alt.get("form") == form and alt.get("params"):
                params = alt["params"]
                break
    if not params and form == "linear":
        params = {"a_px_per_m": range_model["a_px_per_m"], "b_px": range_model["b_px"]}
    if not params:
        raise ValueError(f"the range model's {form} form has no parameters: re-run the analysis")
    out = {}
    for name, value in params.items():
        if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", str(name)):
            raise ValueError(f"range-model parameter name {one_line(name)!r} is not a plain name")
        out[str(name)] = float(value)
    return form, out


# ---------------------------------------------------------------- the formats


def ros_camera_info_yaml(doc: dict[str, Any], camera_name: str = DEFAULT_CAMERA_NAME) -> str:
    """ROS camera_info YAML, the keys camera_calibration_parsers reads, with P as ROS's
    camera_calibration writes it for a monocular camera (MonoCalibrator.set_alpha(0.0)):
    pinhole models P = [K' | 0] with K' = cv2.getOptimalNewCameraMatrix(K, D, size, alpha=0);
    fisheye P = [K | 0] (its set_alpha divides fx, fy by 1 + alpha)."""
    model, w, h, k, dist = _camera(doc)
    if model == "rational":
        ros_model, d = "rational_polynomial", [dist[n] for n in _MODEL_COEFFS["rational"]]
    elif model == "fisheye":
        ros_model, d = "equidistant", [dist[n] for n in _MODEL_COEFFS["fisheye"]]
    else:
        ros_model, d = "plumb_bob", _pinhole5(dist)
    K = [k["fx"], 0.0, k["cx"], 0.0, k["fy"], k["cy"], 0.0, 0.0, 1.0]
    if model == "fisheye":
        fx1, fy1, cx1, cy1 = k["fx"], k["fy"], k["cx"], k["cy"]
    else:
        fx1, fy1, cx1, cy1 = optimal_new_camera_matrix_alpha0(k, d, w, h)
    P = [fx1, 0.0, cx1, 0.0, 0.0, fy1, cy1, 0.0, 0.0, 0.0, 1.0, 0.0]
    name = ros_camera_name(camera_name)

    def matrix(key: str, rows: int, cols: int, data: Iterable[float]) -> str:
        return f"{key}:\n  rows: {rows}\n  cols: {cols}\n  data: {_nums(data)}\n"

    return (
        _header(doc)
        + f"image_width: {w}\nimage_height: {h}\ncamera_name: {name}\n"
        + matrix("camera_matrix", 3, 3, K)
        + f"distortion_model: {ros_model}\n"
        + matrix("distortion_coefficients", 1, len(d), d)
        + matrix("rectification_matrix", 3, 3, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
        + matrix("projection_matrix", 3, 4, P)
    )


def ros_camera_name(camera_name: str) -> str:
    """camera_info_manager's name rule: letters, digits and '_', starting with a letter."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", one_line(camera_name)) or DEFAULT_CAMERA_NAME
    return name if name[0].isalpha() else "camera_" + name


def _undistort_normalised(u: float, v: float, k: dict[str, float], d: list[float]) -> tuple[float, float]:
    """cv::undistortPoints of one pixel to normalised coordinates with its default criteria
    (5 fixed-point iterations, TermCriteria(COUNT, 5, 0.01)); `d` in OpenCV order (5 or 8)."""
    c = list(d) + [0.0] * (8 - len(d))
    k1, k2, p1, p2, k3, k4, k5, k6 = c
    x0 = x = (u - k["cx"]) / k["fx"]
    y0 = y = (v - k["cy"]) / k["fy"]
    for _ in range(5):
        r2 = x * x + y * y
        icdist = (1 + ((k6 * r2 + k5) * r2 + k4) * r2) / (1 + ((k3 * r2 + k2) * r2 + k1) * r2)
        if icdist < 0:  # OpenCV gives up and returns the distorted point
            return x0, y0
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x, y = (x0 - dx) * icdist, (y0 - dy) * icdist
    return x, y


def optimal_new_camera_matrix_alpha0(k: dict[str, float], d: list[float], w: int, h: int
                                     ) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of cv2.getOptimalNewCameraMatrix(K, D, (w, h), alpha=0) as OpenCV 4.x/5.x
    computes it (the largest rectangle inside the undistorted 9 x 9 border grid at steps
    (w - 1)/8, (h - 1)/8 fills the image). Pure Python: the web process does not load OpenCV;
    tests/core/test_export_formats.py compares it with cv2 itself."""
    n = 9
    ix0 = iy0 = -math.inf
    ix1 = iy1 = math.inf
    for j in range(n):
        for i in range(n):
            if i not in (0, n - 1) and j not in (0, n - 1):
                continue
            x, y = _undistort_normalised(i * (w - 1) / (n - 1), j * (h - 1) / (n - 1), k, d)
            if i == 0:
                ix0 = max(ix0, x)
            if i == n - 1:
                ix1 = min(ix1, x)
            if j == 0:
                iy0 = max(iy0, y)
            if j == n - 1:
                iy1 = min(iy1, y)
    fx0, fy0 = (w - 1) / (ix1 - ix0), (h - 1) / (iy1 - iy0)
    return fx0, fy0, -fx0 * ix0, -fy0 * iy0


def _cv_matrix(key: str, rows: int, cols: int, data: Iterable[float]) -> str:
    return f"{key}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: {_nums(data)}\n"


def opencv_yaml(doc: dict[str, Any]) -> str:
    """OpenCV FileStorage YAML: camera_matrix, distortion_coefficients (OpenCV order and length;
    cv2.fisheye's 4 for fisheye), the std of each parameter, and the noise model as keys."""
    model, w, h, k, dist = _camera(doc)
    d = _pinhole5(dist) if model == "paper" else [dist[n] for n in _MODEL_COEFFS[model]]
    K = [k["fx"], 0.0, k["cx"], 0.0, k["fy"], k["cy"], 0.0, 0.0, 1.0]
    names = ("fx", "fy", "cx", "cy", *_MODEL_COEFFS[model])
    std = doc["camera"].get("std", {})
    out = [
        "%YAML:1.0\n---\n",
        _header(doc),
        f"image_width: {w}\nimage_height: {h}\n",
        f"camera_model: {yaml_double_quoted(model)}\n",
        _cv_matrix("camera_matrix", 3, 3, K),
        _cv_matrix("distortion_coefficients", 1, len(d), d),
    ]
    if all(n in std for n in names):
        out.append(f'intrinsics_std_names: "{" ".join(names)}"\n')
        out.append(_cv_matrix("intrinsics_std", 1, len(names), [float(std[n]) for n in names]))
    calib = doc.get("calibration", {})
    if calib.get("rms_px") is not None:
        out.append(f"avg_reprojection_error: {_num(calib['rms_px'])}\n")
    rm = doc.get("range_model")
    if rm:
        form, params = noise_params(rm)
        lo, hi = (float(v) for v in rm["valid_range_m"])
        out.append(f"noise_model_form: {yaml_double_quoted(form)}\n")
        out.append(f"noise_formula: {yaml_double_quoted(noise_formula(rm))}\n")
        out.append(f"noise_param_names: {yaml_double_quoted(' '.join(params))}\n")
        out += [f"noise_{name}: {_num(value)}\n" for name, value in params.items()]
        out.append(f"noise_valid_range_m: {_nums((lo, hi))}\n")
        if rm.get("floor_px") is not None:
            out.append(f"noise_floor_px: {_num(rm['floor_px'])}\n")
        out.append(f"noise_range_definition: {yaml_double_quoted(doc.get('range_definition', 'euclidean'))}\n")
        out.append('noise_evaluation: "r clamped to noise_valid_range_m, sigma = max(formula(r), noise_floor_px), '
                   'R = diag(sigma^2, sigma^2) px^2"\n')
    return "".join(out)


def orbslam3_yaml(doc: dict[str, Any], fps: int = DEFAULT_FPS) -> str:
    """ORB-SLAM3 settings (File.version "1.0"): PinHole or KannalaBrandt8 camera, image info
    with Camera.fps = `fps` (Settings.cc reads an int; default 30), and the ORB extractor and
    viewer defaults of the EuRoC example."""
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) \
            or fps != int(fps) or fps < 1:
        raise ValueError(f"fps must be a positive whole number of frames per second (got {fps!r}); "
                         "ORB-SLAM3 reads Camera.fps as an integer")
    model, w, h, k, dist = _camera(doc)
    if model == "rational":
        raise ValueError("ORB-SLAM3 has no rational (8-coefficient) model: "
                         "calibrate with the opencv5, radtan or fisheye model")
    lines = [f"Camera1.{n}: {_num(k[n])}" for n in ("fx", "fy", "cx", "cy")]
    if model == "fisheye":
        cam_type = "KannalaBrandt8"  # ORB-SLAM3's KB8 is cv2.fisheye's equidistant model
        lines += [f"Camera1.{n}: {_num(dist[n])}" for n in ("k1", "k2", "k3", "k4")]
    else:
        cam_type = "PinHole"
        d = _pinhole5(dist)
        # Settings.cc reads k1 k2 p1 p2 and k3 only when the key exists: omit it for paper and radtan
        names = ("k1", "k2", "p1", "p2", "k3") if model == "opencv5" else ("k1", "k2", "p1", "p2")
        lines += [f"Camera1.{n}: {_num(v)}" for n, v in zip(names, d)]
    viewer = {"KeyFrameSize": 0.05, "KeyFrameLineWidth": 1.0, "GraphLineWidth": 0.9, "PointSize": 2.0,
              "CameraSize": 0.08, "CameraLineWidth": 3.0, "ViewpointX": 0.0, "ViewpointY": -0.7,
              "ViewpointZ": -1.8, "ViewpointF": 500.0}
    return (
        "%YAML:1.0\n"
        + _header(doc) + orbslam3_level_comment(doc)
        + '\nFile.version: "1.0"\n\n'
        + f'Camera.type: "{cam_type}"\n\n'
        + "\n".join(lines) + "\n\n"
        + f"Camera.width: {w}\nCamera.height: {h}\n\n"
        + f"# Camera frames per second (set it to your stream's rate)\nCamera.fps: {int(fps)}\n"
        + "# Color order of the images (0: BGR, 1: RGB; ignored for grayscale)\nCamera.RGB: 1\n\n"
        + f"ORBextractor.nFeatures: 1000\nORBextractor.scaleFactor: {ORB_SCALE_FACTOR}\nORBextractor.nLevels: {ORB_LEVELS}\n"
        + "ORBextractor.iniThFAST: 20\nORBextractor.minThFAST: 7\n\n"
        + "".join(f"Viewer.{key}: {_num(v)}\n" for key, v in viewer.items())
    )


def kalibr_yaml(doc: dict[str, Any], working_range_m: float | None = None) -> str:
    """Kalibr camchain YAML with one camera: pinhole + radtan [k1 k2 p1 p2] or equidistant [k1..k4],
    and kalibr_calibrate_imu_camera's command line with --reprojection-sigma from the model."""
    note, block = kalibr_camera_block(doc, "Kalibr")
    return _header(doc) + kalibr_command_comment(doc, working_range_m) + note + "cam0:\n" + block


def kalibr_camera_block(doc: dict[str, Any], consumer: str) -> tuple[str, str]:
    """(comment, the cam0 keys indented two spaces) of a Kalibr-style camera: pinhole + radtan
    [k1 k2 p1 p2] or equidistant [k1..k4] (Kalibr's camchain; OpenVINS reads the same keys).
    `consumer` names the reader in the refusal messages."""
    model, w, h, k, dist = _camera(doc)
    note = ""
    if model == "rational":
        raise ValueError(f"{consumer} has no rational (8-coefficient) model: calibrate with the radtan model "
                         "(Kalibr's pinhole-radtan) or the fisheye model (Kalibr's pinhole-equidistant)")
    if model == "fisheye":
        dist_model, d = "equidistant", [dist[n] for n in _MODEL_COEFFS["fisheye"]]
    else:
        dist_model, d = "radtan", _pinhole5(dist)[:4]
        k3 = dist.get("k3", 0.0)
        shift = _k3_shift_px(k3, w, h, k)
        if shift > KALIBR_K3_NEGLIGIBLE_PX:
            raise ValueError(
                f"{consumer}'s radtan model has no k3, and this calibration's k3 = {k3:.4g} moves the image "
                f"corners by about {shift:.2g} px: calibrate with the radtan model (k1 k2 p1 p2, Kalibr's "
                f"radtan exactly), or export to ros, opencv, orbslam3 or mrcal instead"
            )
        if k3:
            note = f"# k3 = {_num(k3)} left out (radtan has no k3; it moves the image corners by {shift:.1g} px)\n"
    return note, (
        "  cam_overlaps: []\n"
        + "  camera_model: pinhole\n"
        + f"  distortion_coeffs: {_nums(d)}\n"
        + f"  distortion_model: {dist_model}\n"
        + f"  intrinsics: {_nums([k['fx'], k['fy'], k['cx'], k['cy']])}\n"
        + f"  resolution: [{w}, {h}]\n"
        + "  rostopic: /cam0/image_raw\n"
    )


def _k3_shift_px(k3: float, w: int, h: int, k: dict[str, float]) -> float:
    """Pixel displacement the k3 r^6 term causes at the farthest image corner (first-order estimate)."""
    if k3 == 0.0:
        return 0.0
    r2 = max(((u - k["cx"]) / k["fx"]) ** 2 + ((v - k["cy"]) / k["fy"]) ** 2
             for u in (-0.5, w - 0.5) for v in (-0.5, h - 0.5))
    return abs(k3) * r2 ** 3 * math.sqrt(r2) * max(k["fx"], k["fy"])


def mrcal_cameramodel(doc: dict[str, Any], working_range_m: float | None = None) -> str:
    """mrcal .cameramodel (read by mrcal.cameramodel(path), a Python literal with '#' comments):
    paper and radtan as LENSMODEL_OPENCV4 (the paper's k2 = p1 = p2 = 0 exactly), opencv5 as
    LENSMODEL_OPENCV5, rational as LENSMODEL_OPENCV8; extrinsics identity (rt_fromref = 0: the
    camera is the reference frame). mrcal's pixel convention is OpenCV's (integer coordinates at
    pixel centres), so the numbers carry over unchanged. The header adds mrcal-triangulate's
    command line with --q-observation-stdev from the model."""
    model, w, h, k, dist = _camera(doc)
    if model not in MRCAL_LENSMODELS:
        raise ValueError("mrcal has no equidistant (cv2.fisheye / Kannala-Brandt) lens model: calibrate with "
                         "the rational model (mrcal's LENSMODEL_OPENCV8) or export the fisheye camera to "
                         "ros, opencv, orbslam3 or kalibr instead")
    lensmodel, names = MRCAL_LENSMODELS[model]
    intrinsics = [k["fx"], k["fy"], k["cx"], k["cy"], *(dist.get(n, 0.0) for n in names)]
    return (
        _header(doc) + mrcal_command_comment(doc, working_range_m)
        + "{\n"
        + f"    'lensmodel': '{lensmodel}',\n"
        + f"    # intrinsics are fx,fy,cx,cy,{','.join(names)} (camsensor model {model})\n"
        + f"    'intrinsics': {_nums(intrinsics)},\n"
        + "    # extrinsics are rt_fromref: identity, the camera frame is the reference frame\n"
        + "    'extrinsics': [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],\n"
        + f"    'imagersize': [{w}, {h}],\n"
        + "}\n"
    )
