"""Rig exports, key by key against each consumer's reader, and the round trip of each convention:
the transform read back the way its consumer reads it maps a point seen by camera 0 onto camera
1's pixel as camsensor's own model does.

Readers (sources fetched from upstream): Kalibr's kalibr_common/ConfigReader.py
(CameraChainParameters: every top-level key is a camera, camN's T_cn_cnm1 a 4x4 list);
ORB-SLAM3's src/Settings.cc (readCamera1/readCamera2, Stereo.T_c1_c2 as cv::Mat read with
Converter::toSophus's at<float>, Stereo.ThDepth; precomputeRectificationMaps inverts T_c1_c2 into
stereoRectify's R, T) and src/Tracking.cc (mThDepth = b * ThDepth); ROS image_pipeline's
camera_calibration calibrator.py (StereoCalibrator: stereoRectify's R1 R2 P1 P2 written as each
camera's rectification and projection matrices); OpenCV's stereo_calib.cpp keys; mrcal.cameramodel.
"""

from __future__ import annotations

import json
import os
import subprocess

import re

import numpy as np
import pytest
import yaml
from rig_helpers import opencv_pair_inputs

from camsensor.core.options import AnalysisOptions
from camsensor.core.rig import load_rig
from camsensor.core.rig_analysis import run_rig_analysis
from camsensor.core.rig_exports import RIG_FORMATS, rig_export_files, rig_export_support
from camsensor.core.rig_options import RigOptions
from camsensor.core.sensor_model_schema import validate_sensor_model

SYSTEM_PYTHON = "/usr/bin/python3"


def _model(detector="camsensor", model="radtan", **rig) -> dict:
    board, sessions, images = opencv_pair_inputs(detector)
    options = AnalysisOptions(model=model, validation_folds=0, bootstrap_resamples=199)
    return run_rig_analysis(board, sessions, images, options, RigOptions(**rig), plot_data=False)["sensor_model"]


@pytest.fixture(scope="module")
def doc():
    return _model()


@pytest.fixture(scope="module")
def reference_doc():
    # the reference: OpenCV's corners, each camera calibrated alone (opencv5) and held fixed
    return _model(detector="opencv", model="opencv5", fix_intrinsics=True)


def _points_cam0():
    """Points in camera 0's frame that both cameras see: a grid at 0.3, 1 and 3 m."""
    x, y = np.meshgrid(np.linspace(-0.25, 0.25, 6), np.linspace(-0.18, 0.18, 5))
    return np.concatenate([np.column_stack([x.ravel() * z, y.ravel() * z, np.full(x.size, z)]) for z in (0.3, 1.0, 3.0)])


def _cv_project(points_m, K, D):
    import cv2

    uv, _ = cv2.projectPoints(np.asarray(points_m, float).reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                              np.asarray(K, float), np.asarray(D, float))
    return uv.reshape(-1, 2)


def _file(doc, fmt, key=None, **kw):
    files, warnings = rig_export_files(doc, fmt, **kw)
    if key is None:
        assert len(files) == 1
        return files[0][2], warnings
    return next(text for k, _s, text in files if k == key), warnings


def _read_cv(text, tmp_path, name="f.yaml"):
    import cv2

    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    return fs


def test_the_rig_model_is_a_valid_file_with_its_transforms_both_ways(doc):
    validate_sensor_model(doc)
    rig = load_rig(doc)
    assert rig.names == ["cam0", "cam1"]
    T10, T01 = rig.T("cam1", "cam0"), rig.T("cam0", "cam1")
    assert np.abs(T10 @ T01 - np.eye(4)).max() < 1e-12                     # identity
    assert np.abs(np.asarray(doc["rig"]["transforms"]["T_cam1_cam0"]) - T10).max() == 0
    # a single-camera reader sees camera 0
    assert doc["camera"] == doc["rig"]["cameras"][0]["camera"]


def test_kalibr_camchain_round_trip(doc):
    text, _ = _file(doc, "kalibr")
    chain = yaml.safe_load(text)
    assert list(chain) == ["cam0", "cam1"]                                  # ConfigReader: every key is a camera
    for cam in chain.values():
        assert {"camera_model", "intrinsics", "distortion_model", "distortion_coeffs", "resolution", "rostopic",
                "cam_overlaps"} <= set(cam)
        assert cam["camera_model"] == "pinhole" and cam["distortion_model"] == "radtan"
        assert len(cam["intrinsics"]) == 4 and len(cam["distortion_coeffs"]) == 4
    assert "T_cn_cnm1" not in chain["cam0"] and chain["cam1"]["cam_overlaps"] == [0]
    T = np.array(chain["cam1"]["T_cn_cnm1"])                                # sm.Transformation(np.array(...))
    assert T.shape == (4, 4) and np.abs(T[:3, :3] @ T[:3, :3].T - np.eye(3)).max() < 1e-12
    p0 = _points_cam0()
    c1 = chain["cam1"]
    fx, fy, cx, cy = c1["intrinsics"]
    got = _cv_project(p0 @ T[:3, :3].T + T[:3, 3], [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], c1["distortion_coeffs"])
    want = load_rig(doc).project("cam1", p0)
    assert np.abs(got - want).max() < 1e-9


def test_ros_camera_info_round_trip_and_the_sign_of_tx(doc):
    files, warnings = rig_export_files(doc, "ros")
    assert [k for k, _s, _t in files] == ["cam0", "cam1"] and not warnings
    left, right = (yaml.safe_load(t) for _k, _s, t in files)
    keys = {"image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
            "distortion_coefficients", "rectification_matrix", "projection_matrix"}
    assert set(left) == keys and set(right) == keys                         # camera_calibration_parsers' keys
    P1 = np.reshape(left["projection_matrix"]["data"], (3, 4))
    P2 = np.reshape(right["projection_matrix"]["data"], (3, 4))
    R1 = np.reshape(left["rectification_matrix"]["data"], (3, 3))
    R2 = np.reshape(right["rectification_matrix"]["data"], (3, 3))
    assert P1[0, 3] == 0 and P2[0, 3] < 0 and P2[1, 3] == 0                 # Tx = -fx' B
    B = doc["rig"]["baselines"][0]["baseline_m"]
    assert abs(P2[0, 3] / P2[0, 0] + B) < 1e-12 * B + 1e-15
    # ROS's model of the pair: p1 = R2^T (R1 p0 + [Tx / fx', 0, 0]) -> camera 1's raw pixel with its K, D
    p0 = _points_cam0()
    p1 = (p0 @ R1.T + np.array([P2[0, 3] / P2[0, 0], 0.0, 0.0])) @ R2
    K2 = np.reshape(right["camera_matrix"]["data"], (3, 3))
    got = _cv_project(p1, K2, right["distortion_coefficients"]["data"])
    assert np.abs(got - load_rig(doc).project("cam1", p0)).max() < 1e-9


def test_ros_reference_on_the_opencv_pairs(reference_doc):
    # oracle: the published reference, P[0,3] of the right camera = -45.06 (stereoRectify, alpha -1)
    _left, right = (yaml.safe_load(t) for _k, _s, t in rig_export_files(reference_doc, "ros")[0])
    assert round(right["projection_matrix"]["data"][3], 2) == -45.06


def test_orbslam3_stereo_settings_as_settings_cc_reads_them(doc, tmp_path):
    text, warnings = _file(doc, "orbslam3", fps=20, th_depth_baselines=35.0)
    assert not warnings
    fs = _read_cv(text, tmp_path)
    assert fs.getNode("File.version").string() == "1.0" and fs.getNode("Camera.type").string() == "PinHole"
    for cam in ("Camera1", "Camera2"):
        for k in ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"):
            assert fs.getNode(f"{cam}.{k}").isReal(), f"{cam}.{k}"
        assert fs.getNode(f"{cam}.k3").empty()                              # radtan: no k3 key
    for k in ("Camera.width", "Camera.height", "Camera.fps", "Camera.RGB", "ORBextractor.nFeatures"):
        assert fs.getNode(k).isInt(), k
    assert fs.getNode("Stereo.ThDepth").real() == 35.0
    T = fs.getNode("Stereo.T_c1_c2").mat()
    assert T.shape == (4, 4) and T.dtype == np.float32                     # Converter::toSophus reads at<float>
    # Settings::precomputeRectificationMaps: R12, t12 = T_c1_c2^-1, camera 2's model from Camera2.* (floats)
    Tlr = T.astype(np.float64)
    R12 = Tlr[:3, :3].T
    t12 = -R12 @ Tlr[:3, 3]
    f32 = lambda k: float(np.float32(fs.getNode(k).real()))  # noqa: E731 -- readParameter<float>
    K2 = [[f32("Camera2.fx"), 0, f32("Camera2.cx")], [0, f32("Camera2.fy"), f32("Camera2.cy")], [0, 0, 1]]
    D2 = [f32(f"Camera2.{k}") for k in ("k1", "k2", "p1", "p2")]
    p0 = _points_cam0()
    got = _cv_project(p0 @ R12.T + t12, K2, D2)
    err = np.abs(got - load_rig(doc).project("cam1", p0)).max()
    # ORB-SLAM3 keeps every number in float32 (~6e-8 relative): its round trip holds to its own precision
    assert err < 1e-3, err
    print(f"ORB-SLAM3 round trip: {err:.2g} px (float32 storage)")
    # what the file holds, read in double: the convention itself round-trips exactly
    T64 = np.array([float(x) for x in re.search(r"Stereo\.T_c1_c2:.*?data:\s*\[([^\]]*)\]", text, re.S)[1].split(",")])
    R64 = T64.reshape(4, 4)[:3, :3].T
    K2d = [[fs.getNode("Camera2.fx").real(), 0, fs.getNode("Camera2.cx").real()],
           [0, fs.getNode("Camera2.fy").real(), fs.getNode("Camera2.cy").real()], [0, 0, 1]]
    D2d = [fs.getNode(f"Camera2.{k}").real() for k in ("k1", "k2", "p1", "p2")]
    exact = _cv_project(p0 @ R64.T - R64 @ T64.reshape(4, 4)[:3, 3], K2d, D2d)
    err64 = np.abs(exact - load_rig(doc).project("cam1", p0)).max()
    assert err64 < 1e-9, err64
    # the baseline ORB-SLAM3 computes (|t| of T_c1_c2) and its close-point threshold b * ThDepth
    b = float(np.linalg.norm(Tlr[:3, 3]))
    assert abs(b - doc["rig"]["baselines"][0]["baseline_m"]) < 1e-8
    assert f"35 x {b:.4g} m" in text


def test_orbslam3_reference_translation_on_the_opencv_pairs(reference_doc, tmp_path):
    # oracle: the published reference T_c1_c2 translation [+0.0836, -0.0007, -0.0010] m
    text, _ = _file(reference_doc, "orbslam3")
    fs = _read_cv(text, tmp_path)
    t = fs.getNode("Stereo.T_c1_c2").mat()[:3, 3]
    assert [round(float(v), 4) for v in t] == [0.0836, -0.0007, -0.0010]


def test_opencv_stereo_file_round_trip(doc, tmp_path):
    text, _ = _file(doc, "opencv")
    fs = _read_cv(text, tmp_path)
    M1, D1, M2, D2 = (fs.getNode(k).mat() for k in ("M1", "D1", "M2", "D2"))
    R, T, E, F = (fs.getNode(k).mat() for k in ("R", "T", "E", "F"))
    for k in ("R1", "R2", "P1", "P2", "Q"):
        assert not fs.getNode(k).empty(), k
    p0 = _points_cam0()
    got = _cv_project(p0 @ R.T + T.ravel(), M2, D2)
    assert np.abs(got - load_rig(doc).project("cam1", p0)).max() < 1e-9
    # identities: x1^T E x0 = 0 on normalised coordinates, u1^T F u0 = 0 on undistorted pixels
    x0 = p0 / p0[:, 2:]
    x1 = (p0 @ R.T + T.ravel())
    x1 = x1 / x1[:, 2:]
    assert np.abs(np.einsum("ni,ij,nj->n", x1, E, x0)).max() < 1e-12
    u0, u1 = x0 @ M1.T, x1 @ M2.T
    assert np.abs(np.einsum("ni,ij,nj->n", u1, F, u0)).max() < 1e-9


def test_opencv_essential_and_fundamental_are_stereocalibrates(reference_doc, tmp_path):
    # oracle: cv2.stereoCalibrate's E and F for the same corners and fixed intrinsics
    import cv2
    from rig_helpers import opencv_pair_observations

    obs = opencv_pair_observations("opencv")
    obj_m = [o.view.object_points_m.astype(np.float32) for o in obs if o.camera == 0]
    L = [o.view.image_points_px.astype(np.float32) for o in obs if o.camera == 0]
    Rt = [o.view.image_points_px.astype(np.float32) for o in obs if o.camera == 1]
    fs = _read_cv(_file(reference_doc, "opencv")[0], tmp_path)
    M1, D1, M2, D2 = (fs.getNode(k).mat() for k in ("M1", "D1", "M2", "D2"))
    *_x, E, F = cv2.stereoCalibrate(obj_m, L, Rt, M1, D1, M2, D2, (640, 480), flags=cv2.CALIB_FIX_INTRINSIC,
                                   criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))
    assert np.abs(fs.getNode("E").mat() - E).max() < 1e-7
    assert np.abs(fs.getNode("F").mat() - F).max() < 1e-6 * np.abs(F).max()


def _mrcal_missing():
    if not os.path.exists(SYSTEM_PYTHON):
        return f"{SYSTEM_PYTHON} not found"
    probe = subprocess.run([SYSTEM_PYTHON, "-c", "import mrcal"], capture_output=True, text=True)
    return None if probe.returncode == 0 else "mrcal is not installed (apt-get install mrcal python3-mrcal)"


MRCAL_PROJECT = r"""
import json, sys
import numpy as np
import mrcal
m = mrcal.cameramodel(sys.argv[1])
p0 = np.array(json.loads(sys.stdin.read()), dtype=float)
lensmodel, intrinsics = m.intrinsics()
p = mrcal.transform_point_rt(m.extrinsics_rt_fromref(), p0)
print(json.dumps({"uv": mrcal.project(p, lensmodel, intrinsics).tolist(), "rt": m.extrinsics_rt_fromref().tolist()}))
"""


@pytest.mark.skipif(_mrcal_missing() is not None, reason=str(_mrcal_missing()))
def test_mrcal_cameramodels_round_trip(doc, tmp_path):
    files, _ = rig_export_files(doc, "mrcal")
    p0 = _points_cam0()
    rig = load_rig(doc)
    for key, suffix, text in files:
        path = tmp_path / f"rig{suffix}"
        path.write_text(text, encoding="utf-8")
        out = subprocess.run([SYSTEM_PYTHON, "-c", MRCAL_PROJECT, str(path)], input=json.dumps(p0.tolist()),
                             capture_output=True, text=True, timeout=120, env={"PATH": os.environ.get("PATH", "")})
        assert out.returncode == 0, out.stderr
        got = json.loads(out.stdout)
        assert np.abs(np.array(got["uv"]) - rig.project(key, p0)).max() < 1e-9
        if key == "cam0":
            assert got["rt"] == [0.0] * 6


def test_fisheye_rigs_warn_about_orbslam3s_second_camera_keys(doc, tmp_path):
    # Settings::readCamera2 (KannalaBrandt8) reads camera 2's distortion from Camera1.k1..k4
    fish = json.loads(json.dumps(doc))
    for i, c in enumerate(fish["rig"]["cameras"]):
        c["camera"] = {**c["camera"], "model": "fisheye",
                       "distortion": {"k1": -0.01 * (i + 1), "k2": 0.02, "k3": -0.01, "k4": 0.003}}
    fish["rig"]["rectification"] = [{"pair": ["cam0", "cam1"], "skipped": "fisheye"}]
    text, warnings = _file(fish, "orbslam3")
    assert len(warnings) == 1 and "reads the second fisheye camera's distortion from the Camera1.k1..k4" in warnings[0]
    assert "differ by up to 0.01" in warnings[0]
    fs = _read_cv(text, tmp_path)
    assert fs.getNode("Camera.type").string() == "KannalaBrandt8"
    for k in ("Camera1.overlappingBegin", "Camera1.overlappingEnd", "Camera2.overlappingBegin",
              "Camera2.overlappingEnd"):
        assert fs.getNode(k).isInt(), k                                    # readParameter<int>, required
    assert fs.getNode("Camera2.k1").real() == -0.02
    assert rig_export_support(fish)["ros"] == "cam0 - cam1 has no rectification (fisheye)"


def test_a_single_camera_model_is_not_a_rig(doc):
    mono = {k: v for k, v in doc.items() if k != "rig"}
    for fmt in RIG_FORMATS:
        with pytest.raises(ValueError, match="of one camera, not a rig"):
            rig_export_files(mono, fmt)
    assert load_rig(mono).names == ["cam0"]
