"""The estimator exports, each read by its consumer's loader or a mirror of it.

The loaders are C++ (OpenVINS, Kimera-VIO and camodocal read cv::FileStorage YAML; Basalt
reads cereal JSON), so each is mirrored here: its key list and types, copied from its source
(file and line at the commit named), and its loader's rules (a missing key fails, an int must be
an int). cv2.FileStorage is the very parser the YAML loaders use. The cameras are checked by
the consumer's own projection formula (mirrored from its source) against Camera.project.
Kalibr's --reprojection-sigma is parsed by a copy of its argparse options; mrcal-triangulate
(Debian's mrcal) runs on the mrcal export with the --q-observation-stdev it carries.

Oracles: identity (the value written is the value read), 1e-12 relative; projections 1e-9 px
(exact models) or the kb4 fit's own reported deviation (Basalt's approximation of a pinhole camera).
"""

import argparse
import io
import json
import math
import re
import shutil
import subprocess
import zipfile

import cv2
import numpy as np
import pytest

from camsensor.core.camera import Camera
from camsensor.core.exports import basalt, kimera, openvins, vins
from camsensor.core.exports.constant_sigma import constant_sigma, corner_sigma_px
from camsensor.core.exports.estimator_formats import (FOLDER_FORMATS, FORMATS, export_download, export_files,
                                                      export_support, zip_bytes)
from camsensor.core.range_model import RangeModel
from test_export_formats import COEFFS, model_doc

OPENVINS = "rpng/open_vins 69488123ed9362dd44b6f28e7f4680abbff1442b"
BASALT = "VladyslavUsenko/basalt 0f3b2b52, basalt-headers a585db34"
KIMERA = "MIT-SPARK/Kimera-VIO ce8c59b7b273ab5ac29db7e5572e1623760e19c7"
VINS = "HKUST-Aerial-Robotics/VINS-Fusion be55a937a57436548ddfb1bd324bc1e9a9e828e0"
REL = 1e-12


def points_in_view(doc, n=9):
    """Camera-frame points spread over the image (rays of a pixel grid, at 1 m)."""
    cam = Camera.from_dict(doc["camera"])
    w, h = cam.image_size_px
    u, v = np.meshgrid(np.linspace(0.05 * w, 0.95 * w, n), np.linspace(0.05 * h, 0.95 * h, n))
    from camsensor.core.unproject import unproject_px
    xy = unproject_px(cam, np.column_stack([u.ravel(), v.ravel()]))
    return np.column_stack([xy, np.ones(len(xy))])


def with_detector_noise(doc, klt_bands=((0.6, 1.0, 0.31), (1.0, 1.5, 0.27))):
    doc = dict(doc)
    doc["detector_noise"] = {"detectors": {"klt": {
        "sigma_px": 0.3, "bands": [{"range_m": [lo, hi], "sigma_px": s, "n": 400} for lo, hi, s in klt_bands]}}}
    return doc


# ---------------------------------------------------------------- the constant for a constant key

def test_constant_sigma_is_the_largest_over_the_valid_range_or_the_working_ranges():
    doc = model_doc("radtan")      # sigma(r) = 0.764 - 0.458 r, valid 0.6-1.5 m, floor 0.05
    rm = RangeModel.from_dict(doc["range_model"])
    c = constant_sigma(doc)
    # oracle: RangeModel.sigma_px (numpy) against the document's contract evaluated in pure Python
    assert c.sigma_px == pytest.approx(float(rm.sigma_px(0.6)), rel=REL) and c.range_m == pytest.approx(0.6)
    assert "largest" in c.lines[0] and c.rule == "largest over the valid range"
    for r in (0.3, 0.7, 1.2, 1.5, 4.0):
        assert corner_sigma_px(doc["range_model"], r) == pytest.approx(float(rm.sigma_px(r)), rel=REL)
    w = constant_sigma(doc, working_range_m=1.2)
    assert w.sigma_px == pytest.approx(float(rm.sigma_px(1.2)), rel=REL) and "working range 1.2 m" in w.lines[0]
    far = constant_sigma(doc, working_range_m=3.0)
    assert far.sigma_px == pytest.approx(float(rm.sigma_px(1.5)), rel=REL) and "outside the measured" in far.lines[1]
    for bad in (0, -1, float("nan"), "near"):
        with pytest.raises(ValueError, match="working range must be"):
            constant_sigma(doc, working_range_m=bad)


def test_constant_sigma_uses_the_front_ends_measured_feature_noise_when_the_model_has_it():
    doc = with_detector_noise(model_doc("radtan"))
    assert constant_sigma(doc, detector="klt").sigma_px == 0.31
    assert constant_sigma(doc, detector="klt", working_range_m=1.2).sigma_px == 0.27
    assert constant_sigma(doc, detector="klt", working_range_m=0.2).sigma_px == 0.31   # below: the first band
    plain = constant_sigma(model_doc("radtan"), detector="klt")
    assert plain.source == "corners" and any("--detector-noise klt" in line for line in plain.lines)


# ---------------------------------------------------------------- OpenVINS

# ov_msckf's estimator-config keys: (key, type, required) from the parse_config calls it makes
# when run_subscribe_msckf / ros1_serial_msckf load a config (OPENVINS):
#   ov_msckf/src/run_subscribe_msckf.cpp:79 verbosity
#   ov_msckf/src/state/StateOptions.h:97-137
#   ov_init/src/init/InertialInitializerOptions.h:127-146 (initializer), 222 (noise), 262-265 (state)
#   ov_msckf/src/core/VioManagerOptions.h:114-121 (estimator), 166-175 (noise), 230, 281 (state), 455-484 (trackers)
#   ov_core/src/feat/FeatureInitializerOptions.h:74-85 (fi_*, all required = false: not listed)
OPENVINS_KEYS = [
    ("verbosity", str), ("use_fej", bool), ("integration", str), ("calib_cam_extrinsics", bool),
    ("calib_cam_intrinsics", bool), ("calib_cam_timeoffset", bool), ("calib_imu_intrinsics", bool),
    ("calib_imu_g_sensitivity", bool), ("max_clones", int), ("max_slam", int), ("max_slam_in_update", int),
    ("max_msckf_in_update", int), ("num_aruco", int), ("max_cameras", int), ("feat_rep_msckf", str),
    ("feat_rep_slam", str), ("feat_rep_aruco", str), ("init_window_time", float), ("init_imu_thresh", float),
    ("init_max_disparity", float), ("init_max_features", int), ("init_dyn_use", bool),
    ("init_dyn_mle_opt_calib", bool), ("init_dyn_mle_max_iter", int), ("init_dyn_mle_max_threads", int),
    ("init_dyn_mle_max_time", float), ("init_dyn_num_pose", int), ("init_dyn_min_deg", float),
    ("init_dyn_inflation_ori", float), ("init_dyn_inflation_vel", float), ("init_dyn_inflation_bg", float),
    ("init_dyn_inflation_ba", float), ("init_dyn_min_rec_cond", float), ("init_dyn_bias_g", "vector<double>"),
    ("init_dyn_bias_a", "vector<double>"), ("up_slam_sigma_px", float), ("gravity_mag", float),
    ("use_stereo", bool), ("downsample_cameras", bool), ("dt_slam_delay", float), ("try_zupt", bool),
    ("zupt_max_velocity", float), ("zupt_noise_multiplier", float), ("zupt_max_disparity", float),
    ("zupt_only_at_beginning", bool), ("record_timing_information", bool), ("record_timing_filepath", str),
    ("up_msckf_sigma_px", float), ("up_msckf_chi2_multipler", float), ("up_slam_chi2_multipler", float),
    ("up_aruco_sigma_px", float), ("up_aruco_chi2_multipler", float), ("zupt_chi2_multipler", float),
    ("use_mask", bool), ("use_klt", bool), ("use_aruco", bool), ("downsize_aruco", bool),
    ("num_opencv_threads", int), ("num_pts", int), ("fast_threshold", int), ("grid_x", int), ("grid_y", int),
    ("min_px_dist", int), ("histogram_method", str), ("knn_ratio", float), ("track_frequency", float),
    ("relative_config_imu", str), ("relative_config_imucam", str),
]
# parse_external(relative_config_imucam, "cam0", ...): VioManagerOptions.h:236-264 and the ROS
# visualiser's rostopic (ov_msckf/src/ros/ROS1Visualizer.cpp:189); timeshift_cam_imu is optional
OPENVINS_CAM_KEYS = [("distortion_model", str), ("intrinsics", "vector<double>"),
                     ("distortion_coeffs", "vector<double>"), ("resolution", "vector<int>"),
                     ("T_imu_cam", "Matrix4d"), ("rostopic", str)]
# The user's IMU file (OpenVINS's config/euroc_mav/kalibr_imu_chain.yaml, abridged): camsensor does not write it
USER_IMU_FILE = """%YAML:1.0
imu0:
  accelerometer_noise_density: 2.0000e-3
  accelerometer_random_walk: 3.0000e-3
  gyroscope_noise_density: 1.6968e-04
  gyroscope_random_walk: 1.9393e-05
  rostopic: /imu0
  model: "kalibr"
  Tw: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
  R_IMUtoGYRO: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
  Ta: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
  R_IMUtoACC: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
  Tg: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
"""
OPENVINS_IMU_KEYS = [("gyroscope_noise_density", float), ("gyroscope_random_walk", float),
                     ("accelerometer_noise_density", float), ("accelerometer_random_walk", float),
                     ("model", str), ("rostopic", str), ("Tw", "Matrix3d"), ("Ta", "Matrix3d"),
                     ("R_IMUtoACC", "Matrix3d"), ("R_IMUtoGYRO", "Matrix3d"), ("Tg", "Matrix3d")]


def cv_read(node, kind):
    """ov_core::YamlParser::parse (opencv_yaml_parse.h:282-430) / Kimera's `file_handle >> *output`:
    the value cv::FileNode gives for a C++ type, or raise where the loader fails."""
    if node.isNone():
        raise KeyError("not found")
    if kind is bool:        # ints 0/1, or the text true/false (opencv_yaml_parse.h:324-343)
        if node.isInt() and int(node.real()) in (0, 1):
            return bool(int(node.real()))
        text = node.string().split("#")[0].split(" ")[0]
        if text in ("1", "true", "True", "TRUE", "0", "false", "False", "FALSE"):
            return text in ("1", "true", "True", "TRUE")
        raise TypeError(f"not a boolean: {text!r}")
    if kind is int:
        if not node.isInt():
            raise TypeError("not an int")
        return int(node.real())
    if kind is float:
        if not (node.isInt() or node.isReal()):
            raise TypeError("not a number")
        return node.real()
    if kind is str:
        if not node.isString():
            raise TypeError("not a string")
        return node.string()
    if kind in ("vector<double>", "vector<int>"):
        if not node.isSeq():
            raise TypeError("not a sequence")
        items = [node.at(i) for i in range(node.size())]
        if kind == "vector<int>" and not all(i.isInt() for i in items):
            raise TypeError("not ints")
        if not all(i.isInt() or i.isReal() for i in items):
            raise TypeError("not numbers")
        return [i.real() for i in items]
    if kind in ("Matrix3d", "Matrix4d"):       # rows of rows (opencv_yaml_parse.h:360-380)
        n = 3 if kind == "Matrix3d" else 4
        rows = [node.at(r) for r in range(min(node.size(), n))]
        return np.array([[rows[r].at(c).real() for c in range(n)] for r in range(n)])
    raise AssertionError(kind)


def read_all(fs_node, keys):
    out = {}
    for key, kind in keys:
        out[key] = cv_read(fs_node.getNode(key), kind)
    return out


def write_folder(tmp_path, files):
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    return tmp_path


def radtan_project(xy, fx, fy, cx, cy, d):
    """ov_core/src/cam/CamRadtan.h:127-145 (distort_d), camodocal PinholeCamera.cc:520-545, 646-668."""
    x, y = xy[:, 0], xy[:, 1]
    k1, k2, p1, p2 = d
    r2 = x * x + y * y
    x1 = x * (1 + k1 * r2 + k2 * r2 * r2) + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    y1 = y * (1 + k1 * r2 + k2 * r2 * r2) + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([fx * x1 + cx, fy * y1 + cy])


def equidistant_project(p, fx, fy, cx, cy, k):
    """ov_core/src/cam/CamEqui.h (distort_d), basalt-headers kannala_brandt_camera4.hpp:130-175,
    camodocal EquidistantCamera.cc:451-468: theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8)."""
    r = np.hypot(p[:, 0], p[:, 1])
    theta = np.arctan2(r, p[:, 2])
    t2 = theta * theta
    d = theta * (1 + k[0] * t2 + k[1] * t2 ** 2 + k[2] * t2 ** 3 + k[3] * t2 ** 4)
    return np.column_stack([fx * d * p[:, 0] / r + cx, fy * d * p[:, 1] / r + cy])


@pytest.mark.parametrize("model", ["paper", "radtan", "fisheye"])
def test_openvins_loads_every_key_with_its_type_and_projects_as_camsensor(tmp_path, model):
    doc = with_detector_noise(model_doc(model))
    files = export_files(doc, "openvins")
    assert list(files) == ["estimator_config.yaml", "kalibr_imucam_chain.yaml"]
    folder = write_folder(tmp_path, files)
    (folder / "kalibr_imu_chain.yaml").write_text(USER_IMU_FILE)        # the user's own IMU file
    fs = cv2.FileStorage(str(folder / "estimator_config.yaml"), cv2.FILE_STORAGE_READ)
    cfg = read_all(fs.root(), OPENVINS_KEYS)
    assert cfg["up_msckf_sigma_px"] == cfg["up_slam_sigma_px"] == pytest.approx(0.31, rel=REL)   # KLT's, largest
    assert cfg["up_aruco_sigma_px"] == pytest.approx(constant_sigma(doc).sigma_px, rel=REL)     # the corners'
    assert cfg["max_cameras"] == 1 and cfg["use_stereo"] is False
    assert cfg["integration"] in ("discrete", "rk4", "analytical")                       # StateOptions.h:102-113
    assert cfg["histogram_method"] in ("NONE", "HISTOGRAM", "CLAHE")                     # VioManagerOptions.h:470-482
    # parse_external: the file named by the key, relative to the config's folder (opencv_yaml_parse.h:580-600)
    cam_fs = cv2.FileStorage(str(folder / cfg["relative_config_imucam"]), cv2.FILE_STORAGE_READ)
    cam = read_all(cam_fs.getNode("cam0"), OPENVINS_CAM_KEYS)
    imu_fs = cv2.FileStorage(str(folder / cfg["relative_config_imu"]), cv2.FILE_STORAGE_READ)
    read_all(imu_fs.getNode("imu0"), OPENVINS_IMU_KEYS)
    assert len(cam["intrinsics"]) == 4 and len(cam["distortion_coeffs"]) == 4 and cam["resolution"] == [640, 480]
    assert np.array_equal(cam["T_imu_cam"], np.eye(4))
    c = doc["camera"]
    assert cam["intrinsics"] == [c["fx"], c["fy"], c["cx"], c["cy"]]
    pts = points_in_view(doc)
    ours = Camera.from_dict(c).project(pts)
    if model == "fisheye":      # VioManagerOptions.h:276: "equidistant" -> CamEqui, else CamRadtan
        assert cam["distortion_model"] == "equidistant"
        theirs = equidistant_project(pts, *cam["intrinsics"], cam["distortion_coeffs"])
    else:
        assert cam["distortion_model"] == "radtan"
        theirs = radtan_project(pts[:, :2], *cam["intrinsics"], cam["distortion_coeffs"])
    assert np.abs(theirs - ours).max() < 1e-9


def test_openvins_refuses_what_its_camera_models_cannot_express():
    with pytest.raises(ValueError, match="OpenVINS has no rational"):
        export_files(model_doc("rational"), "openvins")
    with pytest.raises(ValueError, match="OpenVINS's radtan model has no k3"):
        export_files(model_doc("opencv5"), "openvins")
    assert export_files(model_doc("opencv5", k3=1e-9), "openvins")     # a negligible k3 is left out, and said


def test_a_missing_key_is_what_openvins_would_refuse(tmp_path):
    """The mirror fails where OpenVINS fails: without a required key (all_params_found_successfully
    = false, run_subscribe_msckf.cpp:96 exits), or with a float where it reads an int."""
    text = export_files(model_doc("radtan"), "openvins")["estimator_config.yaml"]
    for broken, error in ((text.replace("\nnum_pts: 200\n", "\n"), KeyError),
                          (text.replace("\nnum_pts: 200\n", "\nnum_pts: 200.5\n"), TypeError)):
        (tmp_path / "c.yaml").write_text(broken)
        fs = cv2.FileStorage(str(tmp_path / "c.yaml"), cv2.FILE_STORAGE_READ)
        with pytest.raises(error):
            read_all(fs.root(), OPENVINS_KEYS)


# ---------------------------------------------------------------- Basalt

# cereal JSON (cereal/archives/json.hpp): the root's first member is the unnamed archive
# ("value0"); named values are searched by name (a missing one throws); an int must be a JSON
# integer (rapidjson GetInt), a bool a JSON bool, a float/double any number.
# VioConfig keys and C++ types: basalt include/basalt/utils/vio_config.h:47-103, read in the order
# of src/utils/vio_config.cpp:157-207 (BASALT).
BASALT_CONFIG_KEYS = [
    ("optical_flow_type", str), ("optical_flow_detection_grid_size", int), ("optical_flow_max_recovered_dist2", float),
    ("optical_flow_pattern", int), ("optical_flow_max_iterations", int), ("optical_flow_epipolar_error", float),
    ("optical_flow_levels", int), ("optical_flow_skip_frames", int), ("vio_linearization_type", "enum"),
    ("vio_sqrt_marg", bool), ("vio_max_states", int), ("vio_max_kfs", int), ("vio_min_frames_after_kf", int),
    ("vio_new_kf_keypoints_thresh", float), ("vio_debug", bool), ("vio_extended_logging", bool),
    ("vio_max_iterations", int), ("vio_obs_std_dev", float), ("vio_obs_huber_thresh", float),
    ("vio_min_triangulation_dist", float), ("vio_enforce_realtime", bool), ("vio_use_lm", bool),
    ("vio_lm_lambda_initial", float), ("vio_lm_lambda_min", float), ("vio_lm_lambda_max", float),
    ("vio_scale_jacobian", bool), ("vio_init_pose_weight", float), ("vio_init_ba_weight", float),
    ("vio_init_bg_weight", float), ("vio_marg_lost_landmarks", bool), ("vio_kf_marg_feature_ratio", float),
    ("mapper_obs_std_dev", float), ("mapper_obs_huber_thresh", float), ("mapper_detection_num_points", int),
    ("mapper_num_frames_to_match", float), ("mapper_frames_to_match_threshold", float),
    ("mapper_min_matches", float), ("mapper_ransac_threshold", float), ("mapper_min_track_length", float),
    ("mapper_max_hamming_distance", float), ("mapper_second_best_test_ratio", float), ("mapper_bow_num_bits", int),
    ("mapper_min_triangulation_dist", float), ("mapper_no_factor_weights", bool), ("mapper_use_factors", bool),
    ("mapper_use_lm", bool), ("mapper_lm_lambda_min", float), ("mapper_lm_lambda_max", float),
]
# Calibration<Scalar> (basalt-headers serialization/headers_serialization.h:232-246) and the
# camera entries (GenericCamera load, :61-70; each model's load, :73-200); SE3 as px..qw (eigen_io.h:178-186)
BASALT_CAMERA_KEYS = {"kb4": ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"), "pinhole": ("fx", "fy", "cx", "cy"),
                      "ds": ("fx", "fy", "cx", "cy", "xi", "alpha"), "eucm": ("fx", "fy", "cx", "cy", "alpha", "beta"),
                      "ucm": ("fx", "fy", "cx", "cy", "alpha"), "fov": ("fx", "fy", "cx", "cy", "w")}


def cereal_value(value, kind):
    if kind is bool:
        assert isinstance(value, bool), value
    elif kind is int:
        assert isinstance(value, int) and not isinstance(value, bool), value
    elif kind is float:
        assert isinstance(value, (int, float)) and not isinstance(value, bool), value
    elif kind is str:
        assert isinstance(value, str)
    elif kind == "enum":                    # magic_enum over LinearizationType (vio_config.h:41)
        assert value in ("ABS_QR", "ABS_SC", "REL_SC")
    return value


def cereal_root(text):
    root = json.loads(text)
    assert list(root)[0] == "value0"        # the unnamed top-level archive reads the first member
    return root["value0"]


def numbers(value, n):
    assert isinstance(value, list) and len(value) == n and all(isinstance(v, (int, float)) for v in value)
    return value


@pytest.mark.parametrize("model", ["fisheye", "radtan", "paper", "rational"])
def test_basalt_reads_every_key_and_its_camera_projects_as_camsensor(model):
    doc = with_detector_noise(model_doc(model))
    files = export_files(doc, "basalt")
    cfg = cereal_root(files["basalt_config.json"])
    values = {key: cereal_value(cfg[f"config.{key}"], kind) for key, kind in BASALT_CONFIG_KEYS}
    assert values["vio_obs_std_dev"] == 0.31                                        # KLT, the largest band
    assert values["vio_obs_huber_thresh"] == pytest.approx(2 * 0.31, rel=REL)      # Basalt's ratio 1.0 / 0.5
    calib = cereal_root(files["basalt_calib.json"])
    for pose in calib["T_imu_cam"]:
        numbers([pose[k] for k in ("px", "py", "pz", "qx", "qy", "qz", "qw")], 7)
    assert [list(r) for r in calib["resolution"]] == [[640, 480]]
    assert all(isinstance(v, int) for v in calib["resolution"][0])
    numbers(calib["calib_accel_bias"], 9)
    numbers(calib["calib_gyro_bias"], 12)
    for key in ("accel_noise_std", "gyro_noise_std", "accel_bias_std", "gyro_bias_std"):
        numbers(calib[key], 3)
    cereal_value(calib["imu_update_rate"], float)
    cereal_value(calib["cam_time_offset_ns"], int)
    assert isinstance(calib["vignette"], list)
    (entry,) = calib["intrinsics"]
    kind = entry["camera_type"]
    intr = [entry["intrinsics"][k] for k in BASALT_CAMERA_KEYS[kind]]
    pts = points_in_view(doc)
    ours = Camera.from_dict(doc["camera"]).project(pts)
    theirs = equidistant_project(pts, *intr[:4], intr[4:])
    if model == "fisheye":
        assert kind == "kb4" and np.abs(theirs - ours).max() < 1e-9
    else:   # the kb4 fit: within what its note says
        assert kind == "kb4"
        rms = float(re.search(r"([0-9.e-]+) px RMS", " ".join(calib["camsensor.note"])).group(1))
        assert rms <= basalt.KB4_MAX_RMS_PX
        assert np.sqrt(np.mean(np.sum((theirs - ours) ** 2, axis=1))) < 2 * rms + 1e-3


def test_basalt_pinhole_without_distortion_is_exact_and_a_bad_fit_is_refused():
    doc = model_doc("radtan", k1=0.0, k2=0.0, p1=0.0, p2=0.0)
    calib = cereal_root(export_files(doc, "basalt")["basalt_calib.json"])
    assert calib["intrinsics"][0]["camera_type"] == "pinhole"
    assert set(calib["intrinsics"][0]["intrinsics"]) == set(BASALT_CAMERA_KEYS["pinhole"])
    with pytest.raises(ValueError, match="Basalt has no radial-tangential model.*calibrate with the fisheye"):
        export_files(model_doc("radtan", p1=0.01, p2=-0.01), "basalt")


def test_basalt_huber_threshold_is_in_pixels_of_the_residual_norm():
    """The mapping stated in the file: cost = huber(|r|; thresh) / std^2 with |r| in pixels
    (landmark_block_abs_dynamic.hpp:168-175, 474-490): a residual inside the threshold costs
    0.5 |r|^2 / std^2, the Gaussian negative log-likelihood with per-axis sigma = std."""
    cfg = cereal_root(export_files(with_detector_noise(model_doc("radtan")), "basalt")["basalt_config.json"])
    std, thresh = cfg["config.vio_obs_std_dev"], cfg["config.vio_obs_huber_thresh"]

    def basalt_cost(r_px):     # compute_error_weight and the 1 / obs_std_dev^2 scaling, mirrored
        r2 = float(np.dot(r_px, r_px))
        w = 1.0 if r2 <= thresh * thresh else thresh / math.sqrt(r2)
        return 0.5 * (2 - w) * w * r2 / std ** 2

    r = np.array([0.2, -0.3])
    assert basalt_cost(r) == pytest.approx(0.5 * np.sum((r / std) ** 2), rel=REL)
    # Gaussian residual norms beyond the threshold: exp(-thresh^2 / (2 std^2)) = exp(-2)
    rng = np.random.default_rng(0)
    norms = np.linalg.norm(rng.normal(0, std, (200_000, 2)), axis=1)
    assert np.mean(norms > thresh) == pytest.approx(math.exp(-2), abs=0.003)


# ---------------------------------------------------------------- Kimera-VIO

# BackendParams::parseYAMLVioBackendParams (src/backend/VioBackendParams.cpp:67-172) and
# RegularVioBackendParams::parseYAMLRegularVioBackendParams (RegularVioBackendParams.cpp:65-80);
# C++ types from include/kimera-vio/backend/VioBackendParams.h:109-153, RegularVioBackendParams.h:63-76 (KIMERA).
KIMERA_BACKEND_KEYS = [
    ("autoInitialize", int), ("roundOnAutoInitialize", bool), ("initialPositionSigma", float),
    ("initialRollPitchSigma", float), ("initialYawSigma", float), ("initialVelocitySigma", float),
    ("initialAccBiasSigma", float), ("initialGyroBiasSigma", float), ("linearizationMode", int),
    ("degeneracyMode", int), ("smartNoiseSigma", float), ("rankTolerance", float),
    ("landmarkDistanceThreshold", float), ("outlierRejection", float), ("retriangulationThreshold", float),
    ("addBetweenStereoFactors", bool), ("betweenRotationPrecision", float), ("betweenTranslationPrecision", float),
    ("relinearizeThreshold", float), ("relinearizeSkip", float), ("zero_velocity_precision", float),
    ("no_motion_position_precision", float), ("no_motion_rotation_precision", float),
    ("constant_vel_precision", float), ("numOptimize", int), ("nr_states", float), ("wildfire_threshold", float),
    ("useDogLeg", bool), ("pose_guess_source", int), ("mono_translation_scale_factor", float),
    ("monoNoiseSigma", float), ("monoNormType", int), ("monoNormParam", float), ("stereoNoiseSigma", float),
    ("stereoNormType", int), ("stereoNormParam", float), ("regularityNoiseSigma", float),
    ("regularityNormParam", float), ("regularityNormType", int), ("backend_modality", int),
]
# CameraParams::parseYAML (src/frontend/CameraParams.cpp:26-60, 62-69, 165-200)
KIMERA_CAMERA_KEYS = [("camera_id", str), ("distortion_model", str), ("camera_model", str),
                      ("distortion_coefficients", "vector<double>"), ("resolution", "vector<int>"),
                      ("rate_hz", int), ("intrinsics", "vector<double>")]


def kimera_read(path, keys):
    """YamlParser::getYamlParam (include/kimera-vio/utils/YamlParser.h:41-49): CHECK that the node
    exists, then `file_handle >> *output` (cv_read gives what cv::FileNode >> gives)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    return read_all(fs.root(), keys), fs


@pytest.mark.parametrize("model", ["paper", "opencv5", "rational", "fisheye"])
def test_kimera_reads_every_key_and_its_camera_projects_as_camsensor(tmp_path, model):
    doc = with_detector_noise(model_doc(model))
    folder = write_folder(tmp_path, export_files(doc, "kimera", fps=20))
    backend, _ = kimera_read(folder / "BackendParams.yaml", KIMERA_BACKEND_KEYS)
    assert backend["smartNoiseSigma"] == backend["monoNoiseSigma"] == backend["stereoNoiseSigma"] == 0.31
    assert backend["linearizationMode"] in (0, 1, 2, 3) and backend["degeneracyMode"] in (0, 1, 2)
    assert backend["pose_guess_source"] in (0, 1, 2, 3, 4)
    cam, fs = kimera_read(folder / "LeftCameraParams.yaml", KIMERA_CAMERA_KEYS)
    t_bs = cv_read(fs.getNode("T_BS").getNode("data"), "vector<double>")      # getNestedYamlParam, :51-66
    assert np.array_equal(np.reshape(t_bs, (4, 4)), np.eye(4)) and cam["rate_hz"] == 20
    assert cam["camera_model"].lower() == "pinhole" and len(cam["distortion_coefficients"]) >= 4   # :104, :158
    K = np.array([[cam["intrinsics"][0], 0, cam["intrinsics"][2]], [0, cam["intrinsics"][1], cam["intrinsics"][3]],
                  [0, 0, 1]])
    D = np.array(cam["distortion_coefficients"])
    pts = points_in_view(doc)
    ours = Camera.from_dict(doc["camera"]).project(pts)
    # UndistorterRectifier.cpp:39-60: radtan -> cv::undistortPoints, equidistant -> cv::fisheye
    if model == "fisheye":
        assert cam["distortion_model"].lower() == "equidistant"
        theirs = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)[0].reshape(-1, 2)
    else:
        assert cam["distortion_model"].lower() in ("radtan", "radial-tangential", "plumb_bob")
        theirs = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, D)[0].reshape(-1, 2)
    assert np.abs(theirs - ours).max() < 1e-7


def test_kimera_rate_must_be_a_whole_number():
    with pytest.raises(ValueError, match="rate_hz as an integer"):
        export_files(model_doc("radtan"), "kimera", fps=0)


# ---------------------------------------------------------------- VINS-Fusion (camodocal + the patch)

# estimator.cpp lines 102-110 at VINS (Estimator::setParameter), the context the patch applies to
VINS_ESTIMATOR_EXCERPT = """        cout << " exitrinsic cam " << i << endl  << ric[i] << endl << tic[i].transpose() << endl;
    }
    f_manager.setRic(ric);
    ProjectionTwoFrameOneCamFactor::sqrt_info = FOCAL_LENGTH / 1.5 * Matrix2d::Identity();
    ProjectionTwoFrameTwoCamFactor::sqrt_info = FOCAL_LENGTH / 1.5 * Matrix2d::Identity();
    ProjectionOneFrameTwoCamFactor::sqrt_info = FOCAL_LENGTH / 1.5 * Matrix2d::Identity();
    td = TD;
    g = G;
    cout << "set g " << g.transpose() << endl;
"""


def camodocal_read(path):
    """CameraFactory::generateCameraFromYamlFile (camera_models/src/camera_models/CameraFactory.cc:95-190)
    and the model's Parameters::readFromYamlFile (PinholeCamera.cc:145-183, PinholeFullCamera.cc:209-251,
    EquidistantCamera.cc:146-182): model_type compared exactly, then `static_cast<double>(n[key])`."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    kind = fs.getNode("model_type").string()
    assert kind in ("PINHOLE", "PINHOLE_FULL", "KANNALA_BRANDT")
    assert fs.getNode("camera_name").isString()
    size = (cv_read(fs.getNode("image_width"), int), cv_read(fs.getNode("image_height"), int))
    groups = {"PINHOLE": {"distortion_parameters": ("k1", "k2", "p1", "p2"),
                          "projection_parameters": ("fx", "fy", "cx", "cy")},
              "PINHOLE_FULL": {"distortion_parameters": ("k1", "k2", "k3", "k4", "k5", "k6", "p1", "p2"),
                               "projection_parameters": ("fx", "fy", "cx", "cy")},
              "KANNALA_BRANDT": {"projection_parameters": ("k2", "k3", "k4", "k5", "mu", "mv", "u0", "v0")}}[kind]
    values = {k: cv_read(fs.getNode(g).getNode(k), float) for g, keys in groups.items() for k in keys}
    return kind, size, values


def camodocal_project(kind, v, pts):
    if kind == "KANNALA_BRANDT":
        return equidistant_project(pts, v["mu"], v["mv"], v["u0"], v["v0"], [v["k2"], v["k3"], v["k4"], v["k5"]])
    x, y = pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2]
    if kind == "PINHOLE":
        return radtan_project(np.column_stack([x, y]), v["fx"], v["fy"], v["cx"], v["cy"],
                              [v["k1"], v["k2"], v["p1"], v["p2"]])
    # PinholeFullCamera::distortion (PinholeFullCamera.cc:700-730): OpenCV's rational model
    r2 = x * x + y * y
    cdist = (1 + v["k1"] * r2 + v["k2"] * r2 ** 2 + v["k3"] * r2 ** 3) / (1 + v["k4"] * r2 + v["k5"] * r2 ** 2 + v["k6"] * r2 ** 3)
    xd = x * cdist + 2 * v["p1"] * x * y + v["p2"] * (r2 + 2 * x * x)
    yd = y * cdist + v["p1"] * (r2 + 2 * y * y) + 2 * v["p2"] * x * y
    return np.column_stack([v["fx"] * xd + v["cx"], v["fy"] * yd + v["cy"]])


@pytest.mark.parametrize("model,kind", [("paper", "PINHOLE"), ("radtan", "PINHOLE"), ("opencv5", "PINHOLE_FULL"),
                                        ("rational", "PINHOLE_FULL"), ("fisheye", "KANNALA_BRANDT")])
def test_vins_camera_file_reads_back_and_projects_as_camsensor(tmp_path, model, kind):
    doc = model_doc(model)
    files = export_files(doc, "vins")
    name = vins.camera_file_name(model)
    assert list(files) == [name, vins.PATCH_FILE]
    write_folder(tmp_path, files)
    got_kind, size, values = camodocal_read(tmp_path / name)
    assert got_kind == kind and size == (640, 480)
    pts = points_in_view(doc)
    assert np.abs(camodocal_project(kind, values, pts) - Camera.from_dict(doc["camera"]).project(pts)).max() < 1e-9


@pytest.mark.skipif(shutil.which("patch") is None, reason="GNU patch is not installed (apt-get install patch)")
def test_vins_patch_applies_to_estimator_cpp_and_holds_the_measured_sigma(tmp_path):
    doc = with_detector_noise(model_doc("radtan"))
    patch = export_files(doc, "vins")[vins.PATCH_FILE]
    src = tmp_path / "vins_estimator/src/estimator/estimator.cpp"
    src.parent.mkdir(parents=True)
    # the excerpt at its own line numbers (101 lines before it), as in the file
    src.write_text("//\n" * 101 + VINS_ESTIMATOR_EXCERPT)
    out = subprocess.run(["patch", "-p1", "--dry-run"], input=patch, text=True, capture_output=True, cwd=tmp_path)
    assert out.returncode == 0 and "offset" not in out.stdout, out.stdout + out.stderr
    subprocess.run(["patch", "-p1"], input=patch, text=True, capture_output=True, cwd=tmp_path, check=True)
    new = src.read_text()
    assert "FOCAL_LENGTH / 1.5" not in new
    c = doc["camera"]
    for factor in vins.FACTORS:
        m = re.search(rf"{factor}::sqrt_info = Eigen::Vector2d\(([0-9.e+-]+) / ([0-9.e+-]+), ([0-9.e+-]+) / "
                      rf"([0-9.e+-]+)\)\.asDiagonal\(\);", new)
        fx, s1, fy, s2 = (float(g) for g in m.groups())
        # residuals on the normalised plane (projectionTwoFrameOneCamFactor.cpp:73-76): sigma_norm = sigma_px / f
        assert (fx, fy) == (c["fx"], c["fy"]) and s1 == s2 == 0.31
        assert (fx / s1) * (0.31 / c["fx"]) == pytest.approx(1.0, rel=REL)


# ---------------------------------------------------------------- Kalibr and mrcal command lines

def kalibr_parser():
    """kalibr_calibrate_imu_camera's options used on the line (aslam_offline_calibration/kalibr/python/
    kalibr_calibrate_imu_camera:70-81, 84, 90 at ethz-asl/kalibr 1f602274)."""
    p = argparse.ArgumentParser(prog="kalibr_calibrate_imu_camera")
    p.add_argument("--bag", dest="bagfile", nargs=1, required=True)
    p.add_argument("--cams", dest="chain_yaml")
    p.add_argument("--reprojection-sigma", type=float, default=1.0, dest="reprojection_sigma", required=False)
    p.add_argument("--imu", dest="imu_yamls", nargs="+", required=True)
    p.add_argument("--target", dest="target_yaml", required=True)
    return p


def command_line(text, program):
    line = next(line for line in text.splitlines() if line.lstrip("# ").startswith(program))
    return line.lstrip("# ").split()[1:]


def test_kalibr_command_line_parses_and_carries_the_corner_sigma():
    doc = with_detector_noise(model_doc("radtan"))
    text = export_files(doc, "kalibr", working_range_m=1.0)["model-kalibr.yaml"]
    args = kalibr_parser().parse_args(command_line(text, "kalibr_calibrate_imu_camera"))
    # the target's corners: the checkerboard corners' sigma, never a tracked feature's
    assert args.reprojection_sigma == pytest.approx(corner_sigma_px(doc["range_model"], 1.0), rel=1e-2)
    assert args.chain_yaml == "camchain.yaml"


MRCAL_TRIANGULATE = shutil.which("mrcal-triangulate")


@pytest.mark.skipif(MRCAL_TRIANGULATE is None, reason="mrcal-triangulate is not installed (apt-get install mrcal)")
def test_mrcal_triangulate_runs_with_the_exported_model_and_its_stdev(tmp_path):
    """mrcal-triangulate itself (Debian's mrcal 2.2) reads the .cameramodel and the
    --q-observation-stdev from the line in its header; the reported range uncertainty scales
    with that stdev, so it is taken as a pixel sigma."""
    doc = with_detector_noise(model_doc("radtan"))
    text = export_files(doc, "mrcal")["model.cameramodel"]
    args = command_line(text, "mrcal-triangulate")
    stdev = float(args[args.index("--q-observation-stdev") + 1])
    assert stdev == pytest.approx(0.31, rel=1e-2)
    (tmp_path / "camera0.cameramodel").write_text(text)
    # the second camera: the same model 10 cm to the right (mrcal's own writer)
    subprocess.run(["/usr/bin/python3", "-c", "import mrcal, numpy as np, sys; m = mrcal.cameramodel(sys.argv[1]); "
                    "m.extrinsics_rt_fromref(np.array([0, 0, 0, -0.1, 0, 0.0])); m.write(sys.argv[2])",
                    str(tmp_path / "camera0.cameramodel"), str(tmp_path / "camera1.cameramodel")], check=True)

    def sigma_m(q_stdev):   # a 3 px disparity: a far point, so the printed sigma (cm) resolves 5%
        out = subprocess.run([MRCAL_TRIANGULATE, "--q-observation-stdev", str(q_stdev), "camera0.cameramodel",
                              "camera1.cameramodel", "320", "240", "317", "240"], cwd=tmp_path, capture_output=True,
                             text=True, check=True).stdout
        return float(re.search(r"observation-time noise suggests worst confidence of sigma=([0-9.]+)m", out).group(1))
    assert sigma_m(2 * stdev) == pytest.approx(2 * sigma_m(stdev), rel=0.05)


def test_orbslam3_lists_its_assumed_sigma_per_level_beside_the_measured_one():
    doc = model_doc("radtan")
    doc["detector_noise"] = {"detectors": {"orb": {"mean_px": [0.0, 0.0], "levels": [
        {"level": 0, "sigma_px": 0.41, "n": 900}, {"level": 3, "sigma_px": 0.77, "n": 120}]}}}
    text = export_files(doc, "orbslam3")["model-orbslam3.yaml"]
    rows = {int(m.group(1)): m.groups() for m in re.finditer(r"^#\s+(\d)\s+([0-9.]+)\s+([0-9.]+)\s+(\S+)\s+(\S+)$",
                                                              text, re.M)}
    assert sorted(rows) == list(range(8))
    assert rows[0][1:] == ("1.000", "1.000", "0.410", "900") and rows[3][3:] == ("0.770", "120")
    assert float(rows[7][2]) == pytest.approx(1.2 ** 7, abs=5e-4) and rows[5][3] == "-"
    fs = cv2.FileStorage()
    assert fs.open(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)        # comments leave it readable
    assert fs.getNode("ORBextractor.scaleFactor").real() == 1.2 and fs.getNode("ORBextractor.nLevels").real() == 8


# ---------------------------------------------------------------- the registry and the zips

def test_every_estimator_format_downloads_as_a_zip_of_its_files():
    doc = model_doc("fisheye")
    for fmt in FOLDER_FORMATS:
        suffix, content = export_download(doc, fmt)
        assert suffix == FORMATS[fmt] == f"-{fmt}.zip"
        with zipfile.ZipFile(io.BytesIO(content)) as z:
            assert {n: z.read(n).decode() for n in z.namelist()} == export_files(doc, fmt)
        assert export_download(doc, fmt)[1] == content            # deterministic bytes
    assert zip_bytes({"a.txt": "x"}) == zip_bytes({"a.txt": "x"})


def test_export_support_covers_every_format_with_the_exporters_reason():
    s = export_support(model_doc("rational"))
    assert set(s) == set(FORMATS)
    for fmt, why in s.items():
        if why:
            with pytest.raises(ValueError) as exc:
                export_files(model_doc("rational"), fmt)
            assert str(exc.value) == why


def test_a_model_without_sigma_range_says_so_for_the_noise_keys():
    doc = model_doc("radtan")
    doc["range_model"] = None
    with pytest.raises(ValueError, match="no sigma\\(range\\)"):
        export_files(doc, "openvins")
    assert export_files(doc, "kalibr")          # a camera-only format still writes, without the command line


def test_the_camera_coefficients_are_the_models():
    # every exporter reads the camera from the document: the test documents carry COEFFS
    assert set(COEFFS) == {"paper", "radtan", "opencv5", "rational", "fisheye"}
    for fmt in ("kimera", "vins"):
        for model in COEFFS:
            assert export_files(model_doc(model), fmt)
    assert openvins.FILES and kimera.FILES and basalt.FILES
