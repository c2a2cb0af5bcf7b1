"""OpenVINS: estimator_config.yaml (with the pixel noise in up_msckf_sigma_px and up_slam_sigma_px)
and kalibr_imucam_chain.yaml (the camera), as ov_msckf's YamlParser reads them.

OpenVINS opens both with cv::FileStorage (ov_core/src/utils/opencv_yaml_parse.h) and stops
(run_subscribe_msckf.cpp: `if (!parser->successful())`) when any required key is missing, so
the estimator config carries every key it reads: the noise keys set by camsensor, max_cameras 1
and use_stereo false for one camera, and every other key at the value of OpenVINS's own
config/euroc_mav/estimator_config.yaml (rpng/open_vins 6948812). Its IMU noise
(relative_config_imu) and the camera-IMU extrinsics (T_imu_cam) are the user's: camsensor
measures the camera alone, so T_imu_cam is the identity and the comment says to replace it.
"""

from __future__ import annotations

from typing import Any

from ..export_formats import _num, kalibr_camera_block, noise_comment_lines
from .constant_sigma import constant_sigma

__all__ = ["FILES", "files"]

FILES = ("estimator_config.yaml", "kalibr_imucam_chain.yaml")
IMU_FILE = "kalibr_imu_chain.yaml"   # the user's (OpenVINS's example name)
FRONT_END_DETECTOR = "klt"           # use_klt: true (FAST detections tracked by KLT)

# Every key ov_msckf reads from the estimator config, at OpenVINS's euroc_mav example value
# (two keys changed for one camera); the noise keys are filled in by `files`.
_EXAMPLE = [
    ("verbosity", '"INFO"'), ("use_fej", "true"), ("integration", '"rk4"'), ("use_stereo", "false"),
    ("max_cameras", "1"), ("calib_cam_extrinsics", "true"), ("calib_cam_intrinsics", "true"),
    ("calib_cam_timeoffset", "true"), ("calib_imu_intrinsics", "false"), ("calib_imu_g_sensitivity", "false"),
    ("max_clones", "11"), ("max_slam", "50"), ("max_slam_in_update", "25"), ("max_msckf_in_update", "40"),
    ("dt_slam_delay", "1.0"), ("gravity_mag", "9.81"), ("feat_rep_msckf", '"GLOBAL_3D"'),
    ("feat_rep_slam", '"ANCHORED_MSCKF_INVERSE_DEPTH"'), ("feat_rep_aruco", '"ANCHORED_MSCKF_INVERSE_DEPTH"'),
    ("try_zupt", "false"), ("zupt_chi2_multipler", "0.0"), ("zupt_max_velocity", "0.1"),
    ("zupt_noise_multiplier", "10.0"), ("zupt_max_disparity", "0.5"), ("zupt_only_at_beginning", "false"),
    ("init_window_time", "2.0"), ("init_imu_thresh", "1.5"), ("init_max_disparity", "10.0"),
    ("init_max_features", "50"), ("init_dyn_use", "false"), ("init_dyn_mle_opt_calib", "false"),
    ("init_dyn_mle_max_iter", "50"), ("init_dyn_mle_max_time", "0.05"), ("init_dyn_mle_max_threads", "6"),
    ("init_dyn_num_pose", "6"), ("init_dyn_min_deg", "10.0"), ("init_dyn_inflation_ori", "10.0"),
    ("init_dyn_inflation_vel", "100.0"), ("init_dyn_inflation_bg", "10.0"), ("init_dyn_inflation_ba", "100.0"),
    ("init_dyn_min_rec_cond", "1.0e-12"), ("init_dyn_bias_g", "[0.0, 0.0, 0.0]"),
    ("init_dyn_bias_a", "[0.0, 0.0, 0.0]"), ("record_timing_information", "false"),
    ("record_timing_filepath", '"/tmp/traj_timing.txt"'), ("use_klt", "true"), ("num_pts", "200"),
    ("fast_threshold", "20"), ("grid_x", "5"), ("grid_y", "5"), ("min_px_dist", "10"), ("knn_ratio", "0.7"),
    ("track_frequency", "21.0"), ("downsample_cameras", "false"), ("num_opencv_threads", "4"),
    ("histogram_method", '"HISTOGRAM"'), ("use_aruco", "false"), ("num_aruco", "1024"), ("downsize_aruco", "true"),
    ("up_msckf_chi2_multipler", "1.0"), ("up_slam_chi2_multipler", "1.0"), ("up_aruco_chi2_multipler", "1.0"),
    ("use_mask", "false"),
]


def files(doc: dict[str, Any], *, working_range_m: float | None = None) -> dict[str, str]:
    """{file name: text} of the OpenVINS configuration for this camera (ValueError when OpenVINS's
    radtan/equidistant models cannot express it)."""
    note, block = kalibr_camera_block(doc, "OpenVINS")
    feature = constant_sigma(doc, working_range_m=working_range_m, detector=FRONT_END_DETECTOR,
                             key="up_msckf_sigma_px = up_slam_sigma_px")
    corners = constant_sigma(doc, working_range_m=working_range_m, key="up_aruco_sigma_px")
    header = "".join(f"# {line}\n" for line in noise_comment_lines(doc))
    config = (
        "%YAML:1.0\n"
        + header
        + "# OpenVINS estimator config written by camsensor: the pixel noise keys below are measured;\n"
        + "# max_cameras 1 and use_stereo false for this one camera; every other key is OpenVINS's\n"
        + "# config/euroc_mav/estimator_config.yaml value: review them for your platform.\n"
        + feature.comment()
        + f"up_msckf_sigma_px: {_num(feature.sigma_px)}\n"
        + f"up_slam_sigma_px: {_num(feature.sigma_px)}\n"
        + "# ArUco tags are located by their corners: the checkerboard corners' noise\n"
        + corners.comment()
        + f"up_aruco_sigma_px: {_num(corners.sigma_px)}\n"
        + "".join(f"{key}: {value}\n" for key, value in _EXAMPLE)
        + f"# your IMU's noise (Kalibr imu.yaml keys under imu0:, as OpenVINS's {IMU_FILE}); camsensor\n"
        + "# measures the camera only\n"
        + f'relative_config_imu: "{IMU_FILE}"\n'
        + f'relative_config_imucam: "{FILES[1]}"\n'
    )
    chain = (
        "%YAML:1.0\n"
        + header + note
        + "cam0:\n"
        + "  # T_imu_cam (camera -> IMU) is the identity: REPLACE it with your camera-IMU extrinsics\n"
        + "  # (kalibr_calibrate_imu_camera; the command line with this camera's noise is in the Kalibr export)\n"
        + "  T_imu_cam:\n"
        + "".join(f"    - {row}\n" for row in ("[1.0, 0.0, 0.0, 0.0]", "[0.0, 1.0, 0.0, 0.0]",
                                                 "[0.0, 0.0, 1.0, 0.0]", "[0.0, 0.0, 0.0, 1.0]"))
        + block
    )
    return {FILES[0]: config, FILES[1]: chain}
