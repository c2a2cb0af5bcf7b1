"""Export formats: each file parses back with the reader its tool uses (cv2.FileStorage for
OpenCV and ORB-SLAM3, a YAML parser for ROS and Kalibr, mrcal.cameramodel for mrcal) and gives
back the model's numbers.

Oracles: identity (what we wrote is what the reader returns), 1e-12 relative; ROS's P is
cv2.getOptimalNewCameraMatrix(K, D, size, 0.0), the call ROS's camera_calibration makes (1e-9
relative); mrcal's own mrcal.project against Camera.project (1e-6 px).
"""

import ast
import json
import os
import shutil
import subprocess

import cv2
import numpy as np
import pytest
import yaml

from camsensor.core.export_formats import FORMATS, _num, export_text
from camsensor.core.exports.estimator_formats import FORMATS as ALL_FORMATS, export_support

REL = 1e-12
COEFFS = {
    "paper": {"k1": -0.2846},
    "opencv5": {"k1": -0.28340811, "k2": 0.07395907, "p1": 0.00019359, "p2": 1.76187114e-05, "k3": 0.1 / 3},
    "radtan": {"k1": -0.2781, "k2": 0.0712, "p1": 0.00021, "p2": -1.5e-05},
    "rational": {"k1": 0.1, "k2": -0.02, "p1": 1e-4, "p2": -2e-4, "k3": 0.003, "k4": 0.05, "k5": -0.01, "k6": 0.002},
    "fisheye": {"k1": 0.0123, "k2": -0.00456, "k3": 7.89e-06, "k4": -1.0 / 7},
}


def model_doc(model="opencv5", label="60-90cm", **dist):
    """A sensor-model document by hand, shaped like docs/core-contracts.md."""
    coeffs = {**COEFFS[model], **dist}
    names = ["fx", "fy", "cx", "cy", *coeffs]
    return {
        "schema": "camsensor.sensor_model/1",
        "camera": {
            "model": model, "image_size_px": [640, 480],
            "fx": 534.0 + 1.0 / 3, "fy": 534.2, "cx": 335.6864320439489, "cy": 240.66183054066337,
            "distortion": coeffs,
            "std": {n: 0.01 * (i + 1) for i, n in enumerate(names)},
            "covariance": {"names": names, "matrix": np.diag([1e-4] * len(names)).tolist()},
        },
        "calibration": {"rms_px": 0.1234, "sigma0_px": 0.12, "n_images_used": 12, "n_images_rejected": 1,
                        "fix_aspect_ratio": False, "images": []},
        "groups": [{"label": label, "source": "tag", "range_m": [0.6, 0.9], "mean_range_m": 0.75, "n": 540,
                    "sigma_px": [0.42, 0.41]}],
        "range_model": {"form": "linear", "a_px_per_m": -0.458, "b_px": 0.764, "a_stderr": 0.05,
                        "b_stderr": 0.04, "ci95": {"a": [-0.56, -0.36], "b": [0.68, 0.84]}, "r2": 0.98,
                        "params": {"a_px_per_m": -0.458, "b_px": 0.764}, "floor_px": 0.05,
                        "valid_range_m": [0.6, 1.5], "alternatives": []},
        "range_definition": "euclidean",
        "provenance": {"software_version": "0.1.0", "created_utc": "2024-01-01T00:00:00Z", "inputs": {}},
    }


def close(a, b):
    return np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=REL, atol=0)


def K_of(doc):
    c = doc["camera"]
    return [[c["fx"], 0, c["cx"]], [0, c["fy"], c["cy"]], [0, 0, 1]]


def read_cv(text):
    fs = cv2.FileStorage(text, cv2.FileStorage_READ | cv2.FileStorage_MEMORY)
    assert fs.isOpened()
    return fs


def test_suffixes_and_unknown_format():
    assert {f: export_text(model_doc("paper"), f)[0] for f in FORMATS} == {
        "json": ".json", "ros": "-ros.yaml", "opencv": "-opencv.yaml",
        "orbslam3": "-orbslam3.yaml", "kalibr": "-kalibr.yaml", "mrcal": ".cameramodel"}
    with pytest.raises(ValueError, match="json, ros, opencv, orbslam3, kalibr, mrcal"):
        export_text(model_doc(), "matlab")


def test_json_is_the_document():
    doc = model_doc()
    assert json.loads(export_text(doc, "json")[1]) == doc


@pytest.mark.parametrize("x", [1e-05, -1.76187114e-05, 1e20, 1.0 / 3, -0.0, 0.0, 534.2, 1e-300, 123456789.0])
def test_numbers_read_back_exactly_as_floats(x):
    # PyYAML needs a '.' to see a float; cv2.FileStorage must see a real (ORB-SLAM3 checks isReal)
    assert yaml.safe_load(f"x: {_num(x)}")["x"] == x
    fs = read_cv(f"%YAML:1.0\n---\nx: {_num(x)}\n")  # keep fs alive while its nodes are read
    node = fs.getNode("x")
    assert node.isReal() and node.real() == x


@pytest.mark.parametrize("model,ros_model,n", [("paper", "plumb_bob", 5), ("opencv5", "plumb_bob", 5),
                                               ("radtan", "plumb_bob", 5),
                                               ("rational", "rational_polynomial", 8), ("fisheye", "equidistant", 4)])
def test_ros_camera_info(model, ros_model, n):
    doc = model_doc(model)
    y = yaml.safe_load(export_text(doc, "ros")[1])
    # every key camera_calibration_parsers reads, with its shape
    assert set(y) == {"image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
                      "distortion_coefficients", "rectification_matrix", "projection_matrix"}
    assert (y["image_width"], y["image_height"]) == (640, 480)
    assert y["distortion_model"] == ros_model
    for key, rows, cols in [("camera_matrix", 3, 3), ("distortion_coefficients", 1, n),
                            ("rectification_matrix", 3, 3), ("projection_matrix", 3, 4)]:
        assert (y[key]["rows"], y[key]["cols"], len(y[key]["data"])) == (rows, cols, rows * cols)
        assert all(isinstance(v, float) for v in y[key]["data"])
    assert close(np.reshape(y["camera_matrix"]["data"], (3, 3)), K_of(doc))
    assert np.reshape(y["rectification_matrix"]["data"], (3, 3)).tolist() == np.eye(3).tolist()
    expected = list(COEFFS[model].values()) + [0.0] * (n - len(COEFFS[model]))  # paper: [k1, 0, 0, 0, 0]
    assert close(y["distortion_coefficients"]["data"], expected)
    # P as ROS's camera_calibration (MonoCalibrator.set_alpha(0.0)) writes it: pinhole models
    # [getOptimalNewCameraMatrix(K, D, size, alpha=0) | 0]; fisheye [K / (1 + alpha) | 0] = [K | 0]
    P = np.reshape(y["projection_matrix"]["data"], (3, 4))
    assert P[:, 3].tolist() == [0.0, 0.0, 0.0]
    if model == "fisheye":
        assert close(P[:, :3], K_of(doc))
    else:
        ncm, _ = cv2.getOptimalNewCameraMatrix(np.array(K_of(doc), float), np.array(expected), (640, 480), 0.0)
        assert np.allclose(P[:, :3], ncm, rtol=1e-9, atol=1e-9)
        assert not np.allclose(P[:, :3], K_of(doc), rtol=1e-3)   # distortion changes K': a real check


def test_ros_camera_name_is_a_valid_ros_name():
    assert yaml.safe_load(export_text(model_doc(), "ros")[1])["camera_name"] == "camera"   # the default
    y = yaml.safe_load(export_text(model_doc(), "ros", camera_name="my cam/1")[1])
    assert y["camera_name"] == "my_cam_1"
    y = yaml.safe_load(export_text(model_doc(), "ros", camera_name="2nd\u2028injected_key: 666")[1])
    assert y["camera_name"] == "camera_2nd_injected_key__666" and "injected_key" not in y


def test_ros_projection_on_a_real_opencv_camera():
    # a strongly distorted VGA camera (close to OpenCV's left-camera sample): same oracle
    K = np.array([[534.07088364, 0, 341.53407554], [0, 534.11914595, 232.94565259], [0, 0, 1.0]])
    D = np.array([-0.29297164, 0.10770696, 0.00131038, -3.1126e-05, 0.0434798])
    doc = model_doc("opencv5", **dict(zip(("k1", "k2", "p1", "p2", "k3"), D)))
    doc["camera"].update(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2])
    P = np.reshape(yaml.safe_load(export_text(doc, "ros")[1])["projection_matrix"]["data"], (3, 4))
    ncm, _ = cv2.getOptimalNewCameraMatrix(K, D, (640, 480), 0.0)
    assert np.allclose(P[:, :3], ncm, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("model", ["paper", "opencv5", "radtan", "rational", "fisheye"])
def test_opencv_filestorage(model):
    doc = model_doc(model)
    fs = read_cv(export_text(doc, "opencv")[1])
    assert (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())) == (640, 480)
    assert fs.getNode("camera_model").string() == model
    assert close(fs.getNode("camera_matrix").mat(), K_of(doc))
    d = fs.getNode("distortion_coefficients").mat().ravel()
    expected = list(COEFFS[model].values()) + ([0.0] * 4 if model == "paper" else [])
    assert close(d, expected)
    names = fs.getNode("intrinsics_std_names").string().split()
    assert close(fs.getNode("intrinsics_std").mat().ravel(), [doc["camera"]["std"][n] for n in names])
    assert fs.getNode("noise_model_form").string() == "linear"
    assert fs.getNode("noise_param_names").string() == "a_px_per_m b_px"
    assert fs.getNode("noise_a_px_per_m").real() == -0.458
    assert fs.getNode("noise_b_px").real() == 0.764
    assert fs.getNode("noise_floor_px").real() == 0.05
    valid = fs.getNode("noise_valid_range_m")
    assert [valid.at(0).real(), valid.at(1).real()] == [0.6, 1.5]
    assert fs.getNode("avg_reprojection_error").real() == 0.1234


def test_opencv_distortion_works_in_cv2_projection():
    # the loaded matrices go straight into cv2.projectPoints (identity oracle: same call, same inputs)
    doc = model_doc("opencv5")
    fs = read_cv(export_text(doc, "opencv")[1])
    pts = np.array([[0.1, -0.05, 1.0], [-0.2, 0.1, 0.8]])
    got, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), fs.getNode("camera_matrix").mat(),
                               fs.getNode("distortion_coefficients").mat())
    want, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), np.array(K_of(doc), float),
                                np.array(list(COEFFS["opencv5"].values())))
    assert np.array_equal(got, want)


ORB_DEFAULTS = {"ORBextractor.nFeatures": 1000, "ORBextractor.nLevels": 8,
                "ORBextractor.iniThFAST": 20, "ORBextractor.minThFAST": 7}
VIEWER = ["KeyFrameSize", "KeyFrameLineWidth", "GraphLineWidth", "PointSize", "CameraSize",
          "CameraLineWidth", "ViewpointX", "ViewpointY", "ViewpointZ", "ViewpointF"]


@pytest.mark.parametrize("model,cam_type,keys", [
    ("paper", "PinHole", ["k1", "k2", "p1", "p2"]),
    ("opencv5", "PinHole", ["k1", "k2", "p1", "p2", "k3"]),
    ("radtan", "PinHole", ["k1", "k2", "p1", "p2"]),
    ("fisheye", "KannalaBrandt8", ["k1", "k2", "k3", "k4"]),
])
def test_orbslam3_settings(model, cam_type, keys):
    doc = model_doc(model)
    text = export_text(doc, "orbslam3")[1]
    assert text.startswith("%YAML:1.0\n")
    fs = read_cv(text)
    # Settings.cc: File.version must be the string "1.0"; floats must be reals, ints must be ints
    assert fs.getNode("File.version").string() == "1.0"
    assert fs.getNode("Camera.type").string() == cam_type
    c = doc["camera"]
    for n in ("fx", "fy", "cx", "cy"):
        node = fs.getNode(f"Camera1.{n}")
        assert node.isReal() and close(node.real(), c[n])
    expected = {**dict.fromkeys(keys, 0.0), **COEFFS[model]}
    for n in keys:
        node = fs.getNode(f"Camera1.{n}")
        assert node.isReal() and close(node.real(), expected[n])
    if model in ("paper", "radtan"):  # Settings.cc switches to 5 coefficients when Camera1.k3 exists
        assert fs.getNode("Camera1.k3").empty()
    assert fs.getNode("Camera.fps").real() == 30   # the documented default
    for key in ("Camera.width", "Camera.height", "Camera.fps", "Camera.RGB", *ORB_DEFAULTS):
        assert fs.getNode(key).isInt(), key
    assert (fs.getNode("Camera.width").real(), fs.getNode("Camera.height").real()) == (640, 480)
    assert {k: int(fs.getNode(k).real()) for k in ORB_DEFAULTS} == ORB_DEFAULTS
    assert fs.getNode("ORBextractor.scaleFactor").real() == 1.2
    assert all(fs.getNode(f"Viewer.{v}").isReal() for v in VIEWER)


def test_orbslam3_rejects_rational():
    with pytest.raises(ValueError, match=r"ORB-SLAM3 has no rational \(8-coefficient\) model: "
                                         r"calibrate with the opencv5, radtan or fisheye model"):
        export_text(model_doc("rational"), "orbslam3")


def test_orbslam3_fps_option():
    fs = read_cv(export_text(model_doc("paper"), "orbslam3", fps=25)[1])
    assert fs.getNode("Camera.fps").isInt() and fs.getNode("Camera.fps").real() == 25
    for bad in (0, -30, 29.97, "30", True, float("nan")):
        with pytest.raises(ValueError, match="fps must be a positive whole number"):
            export_text(model_doc("paper"), "orbslam3", fps=bad)


@pytest.mark.parametrize("model,dist_model,coeffs", [
    ("paper", "radtan", [-0.2846, 0.0, 0.0, 0.0]),
    ("opencv5", "radtan", [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]),
    ("radtan", "radtan", list(COEFFS["radtan"].values())),
    ("fisheye", "equidistant", list(COEFFS["fisheye"].values())),
])
def test_kalibr_camchain(model, dist_model, coeffs):
    doc = model_doc(model, **({"k3": 1e-9} if model == "opencv5" else {}))  # negligible k3 is dropped
    y = yaml.safe_load(export_text(doc, "kalibr")[1])
    cam = y["cam0"]
    assert set(cam) == {"cam_overlaps", "camera_model", "distortion_coeffs", "distortion_model",
                        "intrinsics", "resolution", "rostopic"}
    assert cam["camera_model"] == "pinhole" and cam["distortion_model"] == dist_model
    assert cam["cam_overlaps"] == [] and cam["resolution"] == [640, 480]
    c = doc["camera"]
    assert close(cam["intrinsics"], [c["fx"], c["fy"], c["cx"], c["cy"]])
    assert close(cam["distortion_coeffs"], coeffs) and len(cam["distortion_coeffs"]) == 4


def test_kalibr_rejects_k3_and_rational():
    with pytest.raises(ValueError, match=r"Kalibr's radtan model has no k3.*calibrate with the radtan model"):
        export_text(model_doc("opencv5"), "kalibr")  # k3 = 1/30 moves VGA corners by pixels
    with pytest.raises(ValueError, match="Kalibr has no rational.*calibrate with the radtan model"):
        export_text(model_doc("rational"), "kalibr")


@pytest.mark.parametrize("fmt", ["ros", "opencv", "orbslam3", "kalibr"])
def test_noise_model_header(fmt):
    text = export_text(model_doc("paper"), fmt)[1]
    assert ("# camsensor noise model: sigma(r) = 0.764 - 0.458 r px, r in m (euclidean range), "
            "valid 0.60-1.50 m (clamped outside); R = diag(sigma^2, sigma^2)") in text


def test_a_chosen_alternative_form_is_written_with_its_formula():
    doc = model_doc("paper")
    doc["range_model"]["form"] = "inverse"
    del doc["range_model"]["params"]     # an older file: the form's parameters only in its alternative
    doc["range_model"]["alternatives"] = [{"form": "inverse", "params": {"c0_px": 0.1, "c1_px_m": 0.2},
                                           "aic": -3.0, "formula": 'sigma(r) = 0.1 + 0.2 / r px "x"'}]
    fs = read_cv(export_text(doc, "opencv")[1])
    assert fs.getNode("noise_model_form").string() == "inverse"
    assert fs.getNode("noise_formula").string() == "sigma(r) = 0.1 + 0.2 / r px 'x'"
    assert (fs.getNode("noise_c0_px").real(), fs.getNode("noise_c1_px_m").real()) == (0.1, 0.2)


@pytest.mark.parametrize("form,params", [
    ("constant", {"c0_px": 0.31}),
    ("inverse", {"c0_px": 0.12, "c1_px_m": 0.21}),
    ("linear", {"a_px_per_m": -0.31, "b_px": 0.3671}),
    ("quadratic", {"c0_px": 0.9, "c1_px_per_m": -1.1, "c2_px_per_m2": 0.45}),
])
def test_opencv_writes_the_chosen_forms_parameters(form, params):
    """Oracle: cv2.FileStorage reads back exactly the parameters RangeModel holds, under their names."""
    from camsensor.core.range_model import RangeModel

    doc = model_doc("paper")
    doc["range_model"] = RangeModel.from_params(form, params, (0.6, 1.5), floor_px=0.07).to_dict()
    fs = read_cv(export_text(doc, "opencv")[1])
    assert fs.getNode("noise_model_form").string() == form
    assert fs.getNode("noise_param_names").string().split() == list(params)
    assert {n: fs.getNode(f"noise_{n}").real() for n in params} == params
    assert fs.getNode("noise_floor_px").real() == 0.07
    if form != "linear":   # no stale linear a, b beside another form
        assert fs.getNode("noise_a_px_per_m").empty() and fs.getNode("noise_b_px").empty()


def test_a_label_with_a_newline_cannot_inject_a_key():
    doc = model_doc("paper", label="x\nimage_width: 1")
    assert yaml.safe_load(export_text(doc, "ros")[1])["image_width"] == 640
    assert yaml.safe_load(export_text(doc, "kalibr")[1])["cam0"]["resolution"] == [640, 480]
    fs = read_cv(export_text(doc, "opencv")[1])
    assert fs.getNode("image_width").real() == 640


def test_no_range_model_still_exports():
    doc = model_doc("paper")
    doc["range_model"] = None
    for fmt in ("ros", "opencv", "orbslam3", "kalibr"):
        assert "camsensor noise model: none fitted" in export_text(doc, fmt)[1]
    fs = read_cv(export_text(doc, "opencv")[1])
    assert fs.getNode("noise_b_px").empty()


def test_non_finite_camera_is_refused():
    doc = model_doc("paper")
    doc["camera"]["fx"] = float("nan")
    with pytest.raises(ValueError, match="not finite"):
        export_text(doc, "ros")


def test_every_format_of_a_real_sensor_model_reads_back():
    """The document from the real pipeline (synthetic corners of the paper camera) exports to
    every format and the camera numbers read back unchanged (identity)."""
    from pipeline_helpers import pipeline_model

    doc = pipeline_model("paper")
    c = doc["camera"]
    assert json.loads(export_text(doc, "json")[1]) == doc
    ros = yaml.safe_load(export_text(doc, "ros")[1])
    assert close(np.reshape(ros["camera_matrix"]["data"], (3, 3)), K_of(doc))
    fs = read_cv(export_text(doc, "opencv")[1])
    assert close(fs.getNode("camera_matrix").mat(), K_of(doc))
    assert fs.getNode("noise_b_px").real() == doc["range_model"]["b_px"]
    orb = read_cv(export_text(doc, "orbslam3")[1])
    assert close(orb.getNode("Camera1.k1").real(), c["distortion"]["k1"])
    kal = yaml.safe_load(export_text(doc, "kalibr")[1])["cam0"]
    assert close(kal["intrinsics"], [c["fx"], c["fy"], c["cx"], c["cy"]])


def test_the_distortion_names_are_the_cameras():
    # export_formats keeps its own copy so that it (and the CLI's parser) load without numpy
    import subprocess
    import sys

    from camsensor.core import camera, export_formats

    assert export_formats._MODEL_COEFFS is camera.MODELS   # one table (camera_models.py), not a copy
    probe = "import sys, camsensor.cli; print('numpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.strip() == "False"


# ---------------------------------------------------------------- mrcal

SYSTEM_PYTHON = "/usr/bin/python3"


def _mrcal_available() -> str | None:
    if not (os.path.exists(SYSTEM_PYTHON) and shutil.which(SYSTEM_PYTHON)):
        return f"{SYSTEM_PYTHON} not found"
    probe = subprocess.run([SYSTEM_PYTHON, "-c", "import mrcal"], capture_output=True, text=True)
    return None if probe.returncode == 0 else "mrcal is not installed (apt-get install python3-mrcal)"


MRCAL_MISSING = _mrcal_available()
MRCAL_PROJECT = r"""
import json, sys
import numpy as np
import mrcal
model = mrcal.cameramodel(sys.argv[1])
pts = np.array(json.loads(sys.stdin.read()), dtype=float)
lensmodel, intrinsics = model.intrinsics()
print(json.dumps({"lensmodel": lensmodel, "intrinsics": intrinsics.tolist(),
                  "imagersize": [int(v) for v in model.imagersize()],
                  "extrinsics": model.extrinsics_rt_fromref().tolist(),
                  "uv": mrcal.project(pts, lensmodel, intrinsics).tolist()}))
"""


def _points_in_view(doc, n=15):
    """(n*n*3, 3) camera-frame points whose pixels cover the image and a margin (z = 0.5, 1, 3 m)."""
    c = doc["camera"]
    w, h = c["image_size_px"]
    u, v = np.meshgrid(np.linspace(-0.1 * w, 1.1 * w, n), np.linspace(-0.1 * h, 1.1 * h, n))
    xy = np.stack([(u.ravel() - c["cx"]) / c["fx"], (v.ravel() - c["cy"]) / c["fy"]], axis=1) * 0.9
    return np.concatenate([np.column_stack([xy * z, np.full(len(xy), z)]) for z in (0.5, 1.0, 3.0)])


@pytest.mark.skipif(MRCAL_MISSING is not None, reason=str(MRCAL_MISSING))
@pytest.mark.parametrize("model,lensmodel", [("paper", "LENSMODEL_OPENCV4"), ("radtan", "LENSMODEL_OPENCV4"),
                                             ("opencv5", "LENSMODEL_OPENCV5"), ("rational", "LENSMODEL_OPENCV8")])
def test_mrcal_loads_and_projects_as_camsensor(tmp_path, model, lensmodel):
    """Oracle: mrcal itself (Debian's python3-mrcal, in the system Python) loads the file and
    mrcal.project gives camsensor's Camera.project pixels within 1e-6 px."""
    from camsensor.core.camera import Camera

    doc = model_doc(model)
    suffix, text = export_text(doc, "mrcal")
    path = tmp_path / f"cam{suffix}"
    path.write_text(text, encoding="utf-8")
    pts = _points_in_view(doc)
    out = subprocess.run([SYSTEM_PYTHON, "-c", MRCAL_PROJECT, str(path)], input=json.dumps(pts.tolist()),
                         capture_output=True, text=True, timeout=120, env={"PATH": os.environ.get("PATH", "")})
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["lensmodel"] == lensmodel
    assert got["imagersize"] == [640, 480] and got["extrinsics"] == [0.0] * 6
    want_uv = Camera.from_dict(doc["camera"]).project(pts)
    diff_px = np.abs(np.array(got["uv"]) - want_uv).max()
    assert diff_px < 1e-6, f"mrcal and camsensor differ by {diff_px:.3g} px"
    print(f"mrcal {model}: max |mrcal.project - Camera.project| = {diff_px:.3g} px over {len(pts)} points")


def test_mrcal_file_is_a_python_literal_with_the_intrinsics():
    # what mrcal's reader does first (ast.literal_eval); runs without mrcal installed
    doc = model_doc("paper")
    m = ast.literal_eval(export_text(doc, "mrcal")[1])
    assert set(m) == {"lensmodel", "intrinsics", "extrinsics", "imagersize"}
    c = doc["camera"]
    assert m["intrinsics"] == [c["fx"], c["fy"], c["cx"], c["cy"], -0.2846, 0.0, 0.0, 0.0]   # k2 = p1 = p2 = 0


def test_mrcal_refuses_fisheye_with_a_reason():
    with pytest.raises(ValueError, match="mrcal has no equidistant.*calibrate with the rational model"):
        export_text(model_doc("fisheye"), "mrcal")


# ---------------------------------------------------------------- which format can express which model

def test_export_support_says_which_formats_can_express_the_model():
    every = dict.fromkeys(ALL_FORMATS)
    assert export_support(model_doc("paper")) == every
    assert export_support(model_doc("radtan")) == every
    assert export_support(model_doc("opencv5", k3=1e-9)) == every    # a negligible k3 goes to Kalibr too
    s = export_support(model_doc("opencv5"))                          # k3 = 1/30
    assert [f for f, why in s.items() if why] == ["kalibr", "openvins"] and "calibrate with the radtan model" in s["kalibr"]
    s = export_support(model_doc("rational"))
    assert [f for f, why in s.items() if why] == ["orbslam3", "kalibr", "openvins"]
    s = export_support(model_doc("fisheye"))
    assert [f for f, why in s.items() if why] == ["mrcal"]
    # the reason is the exporter's own message
    with pytest.raises(ValueError) as exc:
        export_text(model_doc("fisheye"), "mrcal")
    assert s["mrcal"] == str(exc.value)


# ---------------------------------------------------------------- injection through user text (Hardening 1)

# Every character YAML (PyYAML, libyaml) or a terminal treats as a line break, a control or a
# direction override
HOSTILE = ["\n", "\r", "\r\n", "\x85", "\u2028", "\u2029", "\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x00", "\x1b",
           "\x7f", "\u202a", "\u202b", "\u202c", "\u202d", "\u202e", "\u2066", "\u2067", "\u2068", "\u2069",
           "\u200b", "\ufeff", "\t"]


class _OpenCVTagsLoader(yaml.SafeLoader):
    """PyYAML's safe loader plus OpenCV's !!opencv-matrix tag (read as a plain mapping)."""


_OpenCVTagsLoader.add_multi_constructor("tag:yaml.org,2002:opencv-", lambda loader, suffix, node:
                                        loader.construct_mapping(node, deep=True))


def _yaml_keys(fmt, text):
    if fmt in ("opencv", "orbslam3"):   # the '%YAML:1.0' directive is OpenCV's, not YAML's
        assert text.startswith("%YAML:1.0\n")
        return yaml.load(text.split("\n", 1)[1], Loader=_OpenCVTagsLoader)
    return yaml.safe_load(text)


@pytest.mark.parametrize("ch", HOSTILE, ids=[f"U+{ord(c[-1]):04X}" for c in HOSTILE])
def test_no_label_character_injects_a_key_in_any_format(ch):
    """Oracles: yaml.safe_load (the YAML readers of ROS and Kalibr), cv2.FileStorage (OpenCV,
    ORB-SLAM3) and ast.literal_eval (mrcal's reader): the same keys as a clean label gives."""
    hostile = f"60-90cm{ch}injected_key: 666{ch}# {ch}"
    clean = model_doc("paper")
    doc = model_doc("paper", label=hostile)
    doc["range_definition"] = "euclidean"
    doc["calibration"]["images"] = [{"name": hostile, "session": hostile, "found": True, "reason": hostile,
                                     "rms_px": 0.1, "range_m": 0.7, "used": True}]
    for fmt in ("ros", "opencv", "orbslam3", "kalibr"):
        text = export_text(doc, fmt, camera_name=hostile)[1]
        assert not any(c in text for c in ch if c != "\n"), fmt
        got = _yaml_keys(fmt, text)
        assert "injected_key" not in got and set(got) == set(_yaml_keys(fmt, export_text(clean, fmt)[1])), fmt
        if fmt in ("opencv", "orbslam3"):
            fs = read_cv(text)
            assert fs.getNode("injected_key").empty()
            width = fs.getNode("image_width" if fmt == "opencv" else "Camera.width")
            assert width.real() == 640
    assert set(ast.literal_eval(export_text(doc, "mrcal")[1])) == {"lensmodel", "intrinsics", "extrinsics",
                                                                   "imagersize"}
    assert json.loads(export_text(doc, "json")[1])["groups"][0]["label"] == hostile   # JSON escapes it


def test_quoted_strings_read_back_in_both_yaml_readers():
    # the range definition goes into a double-quoted OpenCV string: quotes and backslashes escaped
    doc = model_doc("paper")
    doc["range_definition"] = 'eu"cl\\id\u2028ean'
    text = export_text(doc, "opencv")[1]
    assert read_cv(text).getNode("noise_range_definition").string() == 'eu"cl\\id ean'
    assert _yaml_keys("opencv", text)["noise_range_definition"] == 'eu"cl\\id ean'


def test_one_line_removes_every_separator_and_control():
    import unicodedata

    from camsensor.core.text_policy import one_line

    # breaks become a space, invisible characters (U+202E, U+2066) go
    assert one_line("a\u2028b\u2029c\x85d\r\ne\u202ef\u2066g  h") == "a b c d efg h"
    # exhaustively: no character of a removed category survives
    removed = [chr(i) for i in range(0x110000) if unicodedata.category(chr(i)) in ("Cc", "Cf", "Zl", "Zp")]
    out = one_line("x".join(removed))
    assert set(out) <= {"x", " "} and out.strip() == out
