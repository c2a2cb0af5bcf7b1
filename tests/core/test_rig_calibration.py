"""The joint rig solve against known truth, cv2.stereoCalibrate and mrcal."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from camsensor.core.calibration import calibrate
from camsensor.core.rig import rotation_vector
from camsensor.core.rig_calibration import RigObservation, calibrate_rig

from rig_helpers import opencv_pair_observations
from rig_truth import synthetic_rig_observations

SIZES = [(640, 480), (640, 480)]
NAMES = ["cam0", "cam1"]
SYSTEM_PYTHON = "/usr/bin/python3"
MRCAL_SOLVE = Path(__file__).with_name("mrcal_rig_solve.py")


def _rotation_error_deg(R_est, R_true) -> float:
    return float(np.degrees(np.linalg.norm(rotation_vector(R_est @ R_true.T))))


def test_exact_corners_give_the_true_rig():
    # oracle: known truth (synthetic_rig, projected with OpenCV); noise-free corners -> the truth to ~1e-9
    rig, _board, obs = synthetic_rig_observations(seed=1, n_frames=8, sigma_px=0.0)
    rc = calibrate_rig(obs, NAMES, SIZES, model="radtan")
    assert rc.rms_px < 1e-8
    T = rc.T_cam_cam0[1]
    assert np.abs(T[:3, 3] - rig.T_cam_cam0[1][:3, 3]).max() < 1e-9
    assert _rotation_error_deg(T[:3, :3], rig.T_cam_cam0[1][:3, :3]) < 1e-8
    for cam, truth in zip(rc.cameras, rig.cameras):
        assert np.abs(cam.params - truth.params).max() < 1e-6


def test_the_reported_std_matches_the_spread_over_noise_draws():
    # oracle: Monte Carlo over corner-noise draws of a known rig (the same poses, fresh noise each
    # time); the reported 1-sigma of the baseline and of each translation component agrees with the
    # spread of the estimates within 35% (30 draws: the spread's own std is ~13%)
    rig, board, obs0 = synthetic_rig_observations(seed=2, n_frames=8, sigma_px=0.0)
    rng = np.random.default_rng(3)
    estimates, reported = [], []
    for _ in range(30):
        obs = [RigObservation(o.camera, o.frame, type(o.view)(o.view.name, o.view.object_points_m,
                                                               o.view.image_points_px + rng.normal(0, 0.3, (54, 2)),
                                                               o.view.ids)) for o in obs0]
        rc = calibrate_rig(obs, NAMES, SIZES, model="radtan")
        b = rc.baseline(1)
        estimates.append([b["baseline_m"], *b["translation_m"]])
        reported.append([b["baseline_std_m"], *b["translation_std_m"]])
    spread = np.std(estimates, axis=0, ddof=1)
    ratio = np.mean(reported, axis=0) / spread
    assert np.all((ratio > 0.65) & (ratio < 1.35)), ratio


def test_the_hat_matrix_blocks_hold_the_leverage():
    # identity: the dense per-frame hat block's diagonal is the solver's leverage
    _rig, _board, obs = synthetic_rig_observations(seed=4, n_frames=6, sigma_px=0.2)
    rc = calibrate_rig(obs, NAMES, SIZES, model="radtan")
    for f in range(6):
        rows = np.flatnonzero(rc.hat.frame_of_row == f)
        H = rc.hat.block(rows)
        assert np.abs(np.diag(H).reshape(-1, 2) - rc.leverage[rows]).max() < 1e-12
    # and the whole hat matrix's trace is the number of parameters
    n_params = len(rc.covariance_names) + 6 * 6
    assert abs(rc.leverage.sum() - n_params) < 1e-6


def _cv_arrays(obs):
    o0 = [o for o in obs if o.camera == 0]
    o1 = [o for o in obs if o.camera == 1]
    return ([o.view.object_points_m.astype(np.float32) for o in o0],
            [o.view.image_points_px.astype(np.float32) for o in o0],
            [o.view.image_points_px.astype(np.float32) for o in o1])


def test_opencv_pairs_reproduce_the_published_stereo_calibration():
    # oracle: the reference of cv2.stereoCalibrate with fixed intrinsics on OpenCV's own corners of the
    # 13 sample pairs (each camera calibrated alone with cv2.calibrateCamera first): RMS 0.448 px,
    # baseline 83.6 mm, rotation 0.31 deg. Ours with the same fixed intrinsics: the same to the printed
    # digits, and the same numbers as cv2.stereoCalibrate run here on the same input to 1e-6.
    import cv2

    obs = opencv_pair_observations("opencv")
    obj_m, L, R = _cv_arrays(obs)
    _, K1, D1, _, _ = cv2.calibrateCamera(obj_m, L, SIZES[0], None, None)
    _, K2, D2, _, _ = cv2.calibrateCamera(obj_m, R, SIZES[0], None, None)
    from camsensor.core.camera import Camera
    cams = [Camera.from_params("opencv5", SIZES[0], [K[0, 0], K[1, 1], K[0, 2], K[1, 2], *D.ravel()[:5]])
            for K, D in ((K1, D1), (K2, D2))]
    rc = calibrate_rig(list(obs), NAMES, SIZES, model="opencv5", fixed_cameras=cams)
    b = rc.baseline(1)
    assert round(rc.rms_px, 3) in (0.447, 0.448)
    assert abs(1e3 * b["baseline_m"] - 83.6) < 0.05
    assert abs(b["rotation_deg"] - 0.31) < 0.005
    rms, *_rest, Rm, T, _E, _F = cv2.stereoCalibrate(
        obj_m, L, R, K1, D1, K2, D2, SIZES[0], flags=cv2.CALIB_FIX_INTRINSIC,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))
    assert abs(rms - rc.rms_px) < 1e-6
    assert np.abs(T.ravel() - rc.T_cam_cam0[1][:3, 3]).max() < 1e-7
    assert np.abs(Rm - rc.T_cam_cam0[1][:3, :3]).max() < 1e-6
    print(f"OpenCV pairs, OpenCV corners, fixed intrinsics: RMS {rc.rms_px:.4f} px, baseline "
          f"{1e3 * b['baseline_m']:.3f} +- {1e3 * b['baseline_std_m']:.3f} mm, rotation {b['rotation_deg']:.3f} deg")


def test_the_reference_baseline_is_the_11x11_windows_and_smaller_windows_give_camsensors():
    # oracle: an independent detector, OpenCV's own corners, refined with a smaller cornerSubPix window.
    # The reference's 11x11 half-window is 23 px wide, most of a square of these boards (29-51 px at
    # 0.26-0.46 m): RMS 0.45 px against ~0.2 with 5x5 or 7x7, and the baseline 0.4 mm and the rotation
    # 0.2 deg away. With 5x5 and 7x7, OpenCV's corners give camsensor's rig (83.17 mm, 0.49 deg) within
    # 0.05 mm and 0.03 deg: the reference's window, not camsensor's detector, is the odd one out.
    import cv2

    def solve(obs):
        obj_m, L, R = _cv_arrays(obs)
        Ks = [cv2.calibrateCamera(obj_m, side, SIZES[0], None, None)[1:3] for side in (L, R)]
        rms, *_r, Rm, T, _E, _F = cv2.stereoCalibrate(obj_m, L, R, *Ks[0], *Ks[1], SIZES[0], flags=cv2.CALIB_FIX_INTRINSIC)
        return rms, 1e3 * float(np.linalg.norm(T)), float(np.degrees(np.linalg.norm(cv2.Rodrigues(Rm)[0])))

    ours = calibrate_rig(list(opencv_pair_observations("camsensor")), NAMES, SIZES, model="opencv5").baseline(1)
    b_ours, a_ours = 1e3 * ours["baseline_m"], ours["rotation_deg"]
    for window in (11, 7, 5):
        rms, b, a = solve(opencv_pair_observations("opencv", window))
        print(f"OpenCV corners, cornerSubPix {window}x{window}: RMS {rms:.4f} px, baseline {b:.3f} mm, "
              f"rotation {a:.3f} deg (camsensor's corners: {b_ours:.3f} mm, {a_ours:.3f} deg)")
        if window == 11:
            assert rms > 0.4 and b - b_ours > 0.3 and a_ours - a > 0.1
        else:
            assert rms < 0.25 and abs(b - b_ours) < 0.05 and abs(a - a_ours) < 0.03


def test_the_joint_solve_is_cv2_stereocalibrate_with_free_intrinsics():
    # oracle: cv2.stereoCalibrate (CALIB_USE_INTRINSIC_GUESS, everything free) on camsensor's corners
    # of the OpenCV pairs, started from the single-camera calibrations: the same optimum
    import cv2

    obs = opencv_pair_observations("camsensor")
    obj_m, L, R = _cv_arrays(obs)
    mono = [calibrate([o.view for o in obs if o.camera == c], SIZES[0]).camera for c in (0, 1)]
    rc = calibrate_rig(list(obs), NAMES, SIZES, model="opencv5")
    rms, K1, D1, K2, D2, Rm, T, _E, _F = cv2.stereoCalibrate(
        obj_m, L, R, mono[0].camera_matrix(), mono[0].opencv_distortion(), mono[1].camera_matrix(),
        mono[1].opencv_distortion(), SIZES[0], flags=cv2.CALIB_USE_INTRINSIC_GUESS,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))
    assert abs(rms - rc.rms_px) < 1e-6
    assert np.abs(T.ravel() - rc.T_cam_cam0[1][:3, 3]).max() < 1e-7
    assert abs(K1[0, 0] - rc.cameras[0].fx) < 1e-3 and abs(K2[0, 0] - rc.cameras[1].fx) < 1e-3
    b = rc.baseline(1)
    print(f"OpenCV pairs, camsensor corners, joint: RMS {rc.rms_px:.4f} px, baseline {1e3 * b['baseline_m']:.3f} +- "
          f"{1e3 * b['baseline_std_m']:.3f} mm, rotation {b['rotation_deg']:.3f} +- {b['rotation_std_deg']:.3f} deg")


def _mrcal_missing() -> str | None:
    if not (os.path.exists(SYSTEM_PYTHON) and shutil.which(SYSTEM_PYTHON)):
        return f"{SYSTEM_PYTHON} not found"
    probe = subprocess.run([SYSTEM_PYTHON, "-c", "import mrcal"], capture_output=True, text=True)
    return None if probe.returncode == 0 else "mrcal is not installed (apt-get install mrcal python3-mrcal)"


@pytest.mark.skipif(_mrcal_missing() is not None, reason=str(_mrcal_missing()))
def test_a_two_camera_mrcal_solve_on_the_same_corners_agrees():
    # oracle: mrcal.optimize (Debian's python3-mrcal) on the same corners with LENSMODEL_OPENCV5, no
    # regularization or outlier rejection, seeded 1e-3 away: the same intrinsics to 1e-5 px and
    # extrinsics to 1e-8
    obs = opencv_pair_observations("camsensor")
    rc = calibrate_rig(list(obs), NAMES, SIZES, model="opencv5")
    rng = np.random.default_rng(0)

    def rt(T):
        return [*rotation_vector(T[:3, :3]).tolist(), *T[:3, 3].tolist()]

    request = {"lensmodel": "LENSMODEL_OPENCV5", "imagersizes": [list(s) for s in SIZES], "spacing_m": 0.025,
               "board_wh": [9, 6],
               "intrinsics": [(c.params * (1 + 1e-3 * rng.standard_normal(9))).tolist() for c in rc.cameras],
               "extrinsics_rt_fromref": [(np.array(rt(rc.T_cam_cam0[1])) * 1.01).tolist()],
               "frames_rt_toref": [rt(T) for T in rc.T_cam0_board],
               "observations": [{"frame": o.frame, "camera": o.camera, "ids": o.view.ids.tolist(),
                                 "px": o.view.image_points_px.tolist()} for o in rc.observations]}
    out = subprocess.run([SYSTEM_PYTHON, str(MRCAL_SOLVE)], input=json.dumps(request), capture_output=True,
                         text=True, timeout=300, env={"PATH": os.environ.get("PATH", "")})
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    diff = np.abs(np.array(got["intrinsics"]) - np.array([c.params for c in rc.cameras]))
    assert diff[:, :4].max() < 1e-5 and diff[:, 4:].max() < 1e-7
    assert np.abs(np.array(got["extrinsics_rt_fromref"][0]) - np.array(rt(rc.T_cam_cam0[1]))).max() < 1e-8
    # mrcal's RMS is per coordinate: ours (per corner) / sqrt(2)
    assert abs(got["rms_px"] * np.sqrt(2) - rc.rms_px) < 1e-7


def test_a_camera_with_too_few_images_or_no_shared_frame_is_refused():
    _rig, _board, obs = synthetic_rig_observations(seed=5, n_frames=6, sigma_px=0.2)
    few = [o for o in obs if o.camera == 0 or o.frame < 2]
    with pytest.raises(ValueError, match="camera cam1 has 2 image.*at least 3"):
        calibrate_rig(few, NAMES, SIZES, model="radtan")
    apart = [RigObservation(o.camera, o.frame + (100 if o.camera == 1 else 0), o.view) for o in obs]
    with pytest.raises(ValueError, match="cam1 share no frame"):
        calibrate_rig(apart, NAMES, SIZES, model="radtan")
