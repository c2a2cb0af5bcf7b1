"""calibrate() options: fixed parameters (OpenCV's CALIB_FIX_*), the radtan model, board warp, solver honesty.

Oracles: cv2.calibrateCamera / calibrateCameraExtended with the matching flags (an independent
implementation), run on real corners (OpenCV's left01..14 samples, detected in the test with
cv2.findChessboardCorners + cornerSubPix) and on synthetic ones; the known bend of a synthetic
bent board (camsensor.core.synthetic, projected by cv2.projectPoints).
"""

from pathlib import Path

import cv2
import numpy as np
import pytest

from camsensor.core import synthetic as syn
from camsensor.core.board import BoardSpec
from camsensor.core.calibration import View, calibrate, check_fix, fixable_names
from camsensor.core.camera import MODELS
from test_calibration import opencv_left_views

DATA = Path(__file__).resolve().parents[1] / "data" / "opencv_left_right"
SIZE = (640, 480)
PINHOLE_ORDER = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
TIGHT = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 2000, 1e-16)


@pytest.fixture(scope="module")
def left_views() -> list[View]:
    return opencv_left_views()


def opencv_reference(views, flags):
    """cv2.calibrateCameraExtended -> (fx fy cx cy k1 k2 p1 p2 k3, their std)."""
    obj = [v.object_points_m.reshape(-1, 1, 3) for v in views]
    img = [v.image_points_px.reshape(-1, 1, 2) for v in views]
    _, K, dist, _, _, std_intr, _, _ = cv2.calibrateCameraExtended(obj, img, SIZE, np.eye(3), None,
                                                                   flags=flags, criteria=TIGHT)
    params = np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], np.ravel(dist)[:5]]
    return params, std_intr.ravel()[:9]


def ours_as_opencv5(res) -> tuple[np.ndarray, np.ndarray]:
    """Our result in OpenCV's 9-vector (k3 = 0 with std 0 for radtan)."""
    cam = res.camera
    d = {**dict.fromkeys(PINHOLE_ORDER[:5], 0.0), **cam.distortion}
    s = {**dict.fromkeys(PINHOLE_ORDER[:5], 0.0), **res.params_std}
    return (np.r_[cam.fx, cam.fy, cam.cx, cam.cy, [d[n] for n in PINHOLE_ORDER[:5]]],
            np.array([s[n] for n in ("fx", "fy", "cx", "cy", *PINHOLE_ORDER[:5])]))


REAL_CASES = {
    # name: (model, fix, OpenCV flags)
    "opencv5_fix_k3": ("opencv5", ("k3",), cv2.CALIB_FIX_K3),
    "radtan": ("radtan", (), cv2.CALIB_FIX_K3),
    "opencv5_fix_k3_aspect": ("opencv5", ("k3", "aspect_ratio"), cv2.CALIB_FIX_K3 | cv2.CALIB_FIX_ASPECT_RATIO),
    "radtan_aspect": ("radtan", ("aspect_ratio",), cv2.CALIB_FIX_K3 | cv2.CALIB_FIX_ASPECT_RATIO),
}


@pytest.mark.parametrize("case", list(REAL_CASES))
def test_fixed_parameters_and_radtan_match_opencv_on_real_corners(left_views, case):
    model, fix, flags = REAL_CASES[case]
    res = calibrate(left_views, SIZE, model, fix=fix)
    assert res.converged, res.message
    ours, std = ours_as_opencv5(res)
    ref, ref_std = opencv_reference(left_views, flags)
    free = std > 0
    # oracle: cv2.calibrateCameraExtended with the same CALIB_FIX_* flags, tight criteria.
    # Tolerances: 1e-3 of each parameter's own std (measured < 1e-7) and 1e-3 relative (the
    # issue's bound) for fx fy cx cy.
    np.testing.assert_array_less(np.abs(ours - ref)[free], 1e-3 * std[free])
    np.testing.assert_allclose(ours[:4], ref[:4], rtol=1e-3)
    # k3 (OpenCV: held at 0) is exactly 0 with std 0 in both
    assert ours[8] == ref[8] == 0.0 and std[8] == 0.0
    # oracle: OpenCV's std of the free parameters (same formula); 1e-4 relative (measured < 2e-7)
    ref_std = ref_std.copy()
    if "aspect_ratio" in fix:
        # OpenCV carries the shared focal length in fy (its fx std is 0); ours gives it for both
        ref_std[0] = ref_std[1]
        assert res.camera.fx == res.camera.fy
    np.testing.assert_allclose(std[free], ref_std[free], rtol=1e-4)
    if model == "opencv5":
        # a fixed parameter: zero row and column in the covariance, named in `fixed`
        k3 = res.camera.param_names.index("k3")
        assert np.all(res.params_cov[k3] == 0.0) and np.all(res.params_cov[:, k3] == 0.0)
        assert "k3" in res.fixed


def test_radtan_is_opencv5_with_k3_fixed(left_views):
    # identity: the same model written two ways reaches the same optimum (1e-9 relative)
    a = calibrate(left_views, SIZE, "radtan")
    b = calibrate(left_views, SIZE, "opencv5", fix=("k3",))
    assert a.cost == pytest.approx(b.cost, rel=1e-9)
    for name in a.camera.param_names:
        assert a.params_std[name] == pytest.approx(b.params_std[name], rel=1e-6)
    np.testing.assert_allclose(ours_as_opencv5(a)[0], ours_as_opencv5(b)[0], rtol=1e-7, atol=1e-10)


SYNTH_CASES = {
    # fix names -> OpenCV flags, on the opencv5 model
    "tangential": (("tangential",), cv2.CALIB_ZERO_TANGENT_DIST),
    "k2_k3": (("k2", "k3"), cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3),
    "principal_point": (("principal_point",), cv2.CALIB_FIX_PRINCIPAL_POINT),
    "k1_pp_aspect": (("k1", "principal_point", "aspect_ratio"),
                     cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_PRINCIPAL_POINT | cv2.CALIB_FIX_ASPECT_RATIO),
}


@pytest.mark.parametrize("case", list(SYNTH_CASES))
def test_each_fix_name_means_its_opencv_flag(case):
    fix, flags = SYNTH_CASES[case]
    cam = syn.default_camera("opencv5")
    board = BoardSpec.chessboard(9, 6, 25.0)
    rng = np.random.default_rng(31)
    views = [View(f"v{i}", obj, px + rng.normal(0, 0.2, px.shape), ids) for i, (obj, px, ids) in
             enumerate(syn.exact_views(cam, board, syn.random_poses(board, cam, (0.4, 0.9), 15, rng)))]
    res = calibrate(views, SIZE, "opencv5", fix=fix)
    assert res.converged, res.message
    ours, std = ours_as_opencv5(res)
    ref, _ = opencv_reference(views, flags)
    # oracle: cv2.calibrateCameraExtended with the flags; fixed entries equal exactly (0, or the
    # image centre ((w-1)/2, (h-1)/2) OpenCV starts from), free ones within 1e-3 std
    fixed = std == 0
    np.testing.assert_array_equal(ours[fixed], ref[fixed])
    np.testing.assert_array_less(np.abs(ours - ref)[~fixed], 1e-3 * std[~fixed])


def test_bad_fix_names_say_which_are_valid():
    with pytest.raises(ValueError, match=r"cannot fix 'k3' with model 'radtan': it takes k1, k2, tangential"):
        calibrate([], SIZE, "radtan", fix=("k3",))
    with pytest.raises(ValueError, match=r"cannot fix 'tangential' with model 'fisheye'.*k1, k2, k3, k4"):
        check_fix("fisheye", ["tangential"])
    with pytest.raises(ValueError, match="cannot fix 'focal'"):
        check_fix("opencv5", ("k1", "focal"))
    with pytest.raises(ValueError, match="list of parameter names"):
        check_fix("opencv5", 3)
    assert check_fix("opencv5", "k3") == ("k3",)                 # one name as a string
    assert check_fix("opencv5", ("k3", "k3", "k1")) == ("k3", "k1")
    assert fixable_names("rational") == ("k1", "k2", "k3", "k4", "k5", "k6", "tangential",
                                         "principal_point", "aspect_ratio")
    assert all(name in fixable_names(m) for m in MODELS for name in ("principal_point", "aspect_ratio"))


# ---- board warp ----------------------------------------------------------------------------------

WARP_BOARD = BoardSpec.chessboard(9, 6, 40.0)   # 320 x 200 mm of corners


def bent_views(bend_mm, sigma_px, seed=7, n=30):
    cam = syn.default_camera("opencv5")
    rng = np.random.default_rng(seed)
    poses = syn.random_poses(WARP_BOARD, cam, (0.5, 1.2), n, rng, max_tilt_deg=35)
    return [View(f"v{i}", obj, px + rng.normal(0, sigma_px, px.shape), ids)
            for i, (obj, px, ids) in enumerate(syn.exact_views(cam, WARP_BOARD, poses, bend_mm=bend_mm))], poses


def neighbour_correlation(res, views) -> float:
    """Correlation of the u residuals of horizontally adjacent corners, pooled over views:
    ~0 for independent noise, near 1 for a smooth systematic field."""
    a, b = [], []
    for v, T in zip(views, res.T_cam_board):
        pts = res.board_points_m(v.object_points_m) @ T[:3, :3].T + T[:3, 3]
        r = (res.camera.project(pts) - v.image_points_px)[:, 0].reshape(WARP_BOARD.rows, WARP_BOARD.cols)
        a.append(r[:, :-1].ravel())
        b.append(r[:, 1:].ravel())
    return float(np.corrcoef(np.concatenate(a), np.concatenate(b))[0, 1])


def test_board_warp_recovers_a_3_mm_bow():
    sigma_px = 0.1
    bend_mm = (3.0, 1.5)
    views, _ = bent_views(bend_mm, sigma_px)
    flat = calibrate(views, SIZE, "opencv5")
    bent = calibrate(views, SIZE, "opencv5", board_warp=True)
    assert bent.converged, bent.message
    w = bent.board_warp_mm
    assert set(w) == {"x", "y", "x_std", "y_std"} and flat.board_warp_mm is None
    # oracle: the synthetic truth; within 3 of its std and within 10%
    for axis, truth in zip("xy", bend_mm):
        assert abs(w[axis] - truth) < 3 * w[axis + "_std"], w
        assert abs(w[axis] - truth) < 0.1 * truth, w
    # oracle: the noise drawn; with the warp the residuals are the noise (sigma0 within 5% of it,
    # its sampling sd is ~1%) and uncorrelated between neighbours (|rho| < 0.1; sd ~0.01)
    assert bent.sigma0_px == pytest.approx(sigma_px, rel=0.05)
    assert abs(neighbour_correlation(bent, views)) < 0.1
    # without it: a smooth systematic field, well above the noise and correlated between neighbours
    assert flat.sigma0_px > 2 * sigma_px
    assert neighbour_correlation(flat, views) > 0.5
    # the std of the warp comes from the same covariance as the intrinsics: not zero, finite
    assert 0 < w["x_std"] < 0.1 and 0 < w["y_std"] < 0.1


def test_board_warp_of_a_flat_board_is_zero_within_its_std_and_sign_is_away_from_the_camera():
    views, poses = bent_views((0.0, 0.0), 0.1, seed=8)
    res = calibrate(views, SIZE, "opencv5", board_warp=True)
    w = res.board_warp_mm
    # oracle: the truth (flat); |estimate| < 3 std
    assert abs(w["x"]) < 3 * w["x_std"] and abs(w["y"]) < 3 * w["y_std"]
    # sign convention (BoardWarp, synthetic.bent_board_points_m): a positive bend moves the centre
    # corner away from the camera; identity check on the synthetic truth's geometry
    centre = np.array([WARP_BOARD.cols // 2 + WARP_BOARD.cols * (WARP_BOARD.rows // 2)])
    flat_c = syn.bent_board_points_m(WARP_BOARD, centre) @ poses[0][:3, :3].T + poses[0][:3, 3]
    bent_c = syn.bent_board_points_m(WARP_BOARD, centre, (3.0, 0.0)) @ poses[0][:3, :3].T + poses[0][:3, 3]
    assert np.linalg.norm(bent_c) > np.linalg.norm(flat_c)


def test_board_warp_formula_is_the_synthetic_one():
    # identity: BoardWarp.apply on flat corners == synthetic's bent corners (same formula, written twice)
    views, _ = bent_views((2.0, -1.0), 0.1, seed=9, n=12)
    res = calibrate(views, SIZE, "opencv5", board_warp=True)
    w = res.board_warp
    ids = np.arange(WARP_BOARD.n_corners)
    expected = syn.bent_board_points_m(WARP_BOARD, ids, (w.x_m * 1e3, w.y_m * 1e3))
    np.testing.assert_allclose(w.apply(WARP_BOARD.object_points_m(ids)), expected, atol=1e-15)


# ---- solver honesty --------------------------------------------------------------------------------

def test_a_solve_cut_short_says_so(monkeypatch):
    import camsensor.core.calibration as calibration
    views, _ = bent_views((0.0, 0.0), 0.2, seed=10, n=10)
    monkeypatch.setattr(calibration, "MAX_ITERATIONS", 3)
    res = calibrate(views, SIZE, "opencv5")
    assert not res.converged and res.iterations == 3
    assert "stopped after 3 iterations" in res.message
    assert res.warnings and "did not converge" in res.warnings[0]


def test_noisy_corners_converge_in_few_iterations():
    # oracle: OpenCV's own default cap is 30 iterations; a 0.2 px noisy set must converge well
    # inside it, with the reason saying the remaining step is below the tolerance
    views, _ = bent_views((0.0, 0.0), 0.2, seed=11, n=39)
    res = calibrate(views, SIZE, "opencv5")
    assert res.converged and res.iterations <= 20, (res.iterations, res.message)
    assert res.warnings == []
