"""Calibration: truth recovery, the same optimum and covariance as OpenCV, real images, bad input.

Synthetic corners are made here with cv2.projectPoints / cv2.fisheye.projectPoints from
known poses (an oracle independent of camsensor.core.camera).
"""

from pathlib import Path

import cv2
import numpy as np
import pytest

from camsensor.core.calibration import View, calibrate
from camsensor.core.camera import MODELS, Camera

DATA = Path(__file__).resolve().parents[1] / "data" / "opencv_left_right"
SIZE = (640, 480)
PINHOLE_ORDER = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")

# Narrow-ish lenses for paper/opencv5 at the paper's 0.6-1.5 m; the 8- and 4-coefficient
# models need a wide field of view (board closer) to be determined at all.
TRUTH = {
    "paper": (Camera.from_params("paper", SIZE, [520.0, 524.0, 322.0, 241.0, -0.21]), (0.6, 1.5)),
    "radtan": (Camera.from_params("radtan", SIZE, [520.0, 524.0, 322.0, 241.0, -0.25, 0.08, 1e-3, -5e-4]),
               (0.6, 1.5)),
    "opencv5": (Camera.from_params("opencv5", SIZE, [520.0, 524.0, 322.0, 241.0,
                                                     -0.25, 0.08, 1e-3, -5e-4, -0.01]), (0.6, 1.5)),
    "rational": (Camera.from_params("rational", SIZE, [330.0, 332.0, 322.0, 241.0,
                                                       0.6, -0.1, 1e-3, -2e-3, 0.01, 0.9, 0.05, 0.02]), (0.25, 0.6)),
    "fisheye": (Camera.from_params("fisheye", SIZE, [300.0, 302.0, 322.0, 241.0,
                                                     -0.02, 0.01, -0.003, 0.001]), (0.3, 0.8)),
}


def board_points_m(cols=9, rows=6, square_m=0.025) -> np.ndarray:
    k = np.arange(cols * rows)
    return np.c_[(k % cols) * square_m, (k // cols) * square_m, np.zeros(k.size)]


def synthetic_views(cam: Camera, rng: np.random.Generator, n_views: int, ranges_m, sigma_px: float):
    """Random tilted poses of a 9x6, 25 mm board at ranges_m, fully inside the image."""
    X = board_points_m()
    centre = X.mean(axis=0)
    views, poses = [], []
    while len(views) < n_views:
        range_m = rng.uniform(*ranges_m)
        rvec = rng.normal(0.0, 0.35, 3)
        R = cv2.Rodrigues(rvec)[0]
        tvec = np.r_[rng.uniform(-0.25, 0.25, 2) * range_m, range_m] - R @ centre
        if cam.model == "fisheye":
            uv = cv2.fisheye.projectPoints(X[None], rvec, tvec, cam.camera_matrix(), cam.opencv_distortion())[0][0]
        else:
            uv = cv2.projectPoints(X, rvec, tvec, cam.camera_matrix(), cam.opencv_distortion())[0][:, 0]
        if np.any(uv < 0) or np.any(uv > np.array(SIZE) - 1):
            continue
        uv = uv + rng.normal(0.0, sigma_px, uv.shape)
        views.append(View(f"img{len(views):02d}", X, uv, np.arange(len(X))))
        poses.append((R, tvec))
    return views, poses


def opencv_params(model, K, dist) -> np.ndarray:
    dist = np.ravel(dist)
    if model == "fisheye":
        return np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist[:4]]
    return np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], [dist[PINHOLE_ORDER.index(n)] for n in MODELS[model]]]


def opencv_cost(views, K, dist, rvecs, tvecs, fisheye=False) -> float:
    total = 0.0
    for v, rvec, tvec in zip(views, rvecs, tvecs):
        if fisheye:
            uv = cv2.fisheye.projectPoints(v.object_points_m[None], rvec, tvec, K, dist)[0][0]
        else:
            uv = cv2.projectPoints(v.object_points_m, rvec, tvec, K, dist)[0][:, 0]
        total += float(np.sum((uv - v.image_points_px) ** 2))
    return 0.5 * total


def dense_opencv_std(views, res, model, fix_aspect, fix_pp) -> np.ndarray:
    """Intrinsics std from the full dense Jacobian that cv2.projectPoints returns."""
    K, dist = res.camera.camera_matrix(), res.camera.opencv_distortion()
    n_dist = len(MODELS[model])
    dist_cols = [PINHOLE_ORDER.index(name) for name in MODELS[model]]
    rows_intr, rows_pose, residuals = [], [], []
    for v, T in zip(views, res.T_cam_board):
        rvec = cv2.Rodrigues(T[:3, :3])[0]
        uv, jac = cv2.projectPoints(v.object_points_m, rvec, T[:3, 3], K, dist)
        residuals.append((uv[:, 0] - v.image_points_px).ravel())
        intr = np.c_[jac[:, 6:10], jac[:, 10:][:, dist_cols]]
        rows_intr.append(intr)
        rows_pose.append(jac[:, :6])
    n_views = len(views)
    J_intr = np.concatenate(rows_intr)
    J_pose = np.zeros((len(J_intr), 6 * n_views))
    row = 0
    for i, block in enumerate(rows_pose):
        J_pose[row:row + len(block), 6 * i:6 * i + 6] = block
        row += len(block)
    # the free intrinsics: fx = fy = f shares one column; a held principal point has none
    M = np.eye(4 + n_dist)
    if fix_aspect:
        M = np.delete(M, 1, axis=1)
        M[1, 0] = 1.0
    if fix_pp:
        keep = [j for j in range(M.shape[1]) if not (M[2, j] or M[3, j])]
        M = M[:, keep]
    J = np.c_[J_intr @ M, J_pose]
    scale = np.linalg.norm(J, axis=0)
    _, sv, Vt = np.linalg.svd(J / scale, full_matrices=False)
    cov = (Vt.T / sv ** 2) @ Vt / np.outer(scale, scale)
    r = np.concatenate(residuals)
    sigma0_sq = r @ r / (len(r) - J.shape[1])
    cov_intr = M @ cov[:M.shape[1], :M.shape[1]] @ M.T * sigma0_sq
    return np.sqrt(np.diag(cov_intr))


# ---- truth recovery ----------------------------------------------------------------------------

@pytest.mark.parametrize("model", list(MODELS))
def test_recovers_the_true_camera(model):
    truth, ranges_m = TRUTH[model]
    sigma_px = 0.2
    views, poses = synthetic_views(truth, np.random.default_rng(100), 25, ranges_m, sigma_px)
    res = calibrate(views, SIZE, model)
    assert res.converged, res.message
    std = np.array([res.params_std[n] for n in truth.param_names])
    if model != "rational":
        # oracle: known truth; the estimate of each intrinsic lies within 3 of its own std
        assert np.all(np.abs(res.camera.params - truth.params) <= 3 * std), \
            (res.camera.params - truth.params) / std
    # The rational model's 8 coefficients are not individually identifiable on such data
    # (numerator and denominator nearly share factors): over seeds its estimates land up to
    # >100 linearised std from the truth while fitting as well, so the linear 3-sigma check
    # does not apply to it. All models get the prediction test below instead.
    # oracle: the true noise sigma; with ~2700 residuals sigma0 is within 5% (its sampling sd is ~1.4%)
    assert res.sigma0_px == pytest.approx(sigma_px, rel=0.05)
    # identity: rms and sigma0 differ only by the degrees of freedom; per-view rms average to rms
    n_corners = sum(len(v.ids) for v in views)
    n_free = len(truth.param_names) + 6 * len(views)
    assert res.rms_px == pytest.approx(res.sigma0_px * np.sqrt((2 * n_corners - n_free) / n_corners), rel=1e-12)
    assert np.sqrt(np.mean(res.per_view_rms_px ** 2)) == pytest.approx(res.rms_px, rel=1e-12)
    # oracle: the true poses; translations within 2% of the range at this noise
    for T, (_R, t) in zip(res.T_cam_board, poses):
        assert np.linalg.norm(T[:3, 3] - t) < 0.02 * np.linalg.norm(t)
        assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)

    # Prediction on 10 new views of the true camera: poses by cv2.solvePnP with the calibrated
    # intrinsics; oracle: the noise alone gives rms = sigma * sqrt(2 (2n - 6) / 2n) = 0.28 px.
    held_out, _ = synthetic_views(truth, np.random.default_rng(101), 10, ranges_m, sigma_px)
    cam, sq, n = res.camera, 0.0, 0
    for v in held_out:
        if model == "fisheye":
            ok, rvec, tvec = cv2.fisheye.solvePnP(v.object_points_m[None], v.image_points_px[None],
                                                  cam.camera_matrix(), cam.opencv_distortion())
            uv = cv2.fisheye.projectPoints(v.object_points_m[None], rvec, tvec, cam.camera_matrix(),
                                           cam.opencv_distortion())[0][0]
        else:
            ok, rvec, tvec = cv2.solvePnP(v.object_points_m, v.image_points_px, cam.camera_matrix(),
                                          cam.opencv_distortion())
            uv = cv2.projectPoints(v.object_points_m, rvec, tvec, cam.camera_matrix(), cam.opencv_distortion())[0][:, 0]
        assert ok
        sq, n = sq + float(np.sum((uv - v.image_points_px) ** 2)), n + len(uv)
    expected = sigma_px * np.sqrt(2 * (2 * 54 - 6) / (2 * 54))
    # tolerance 10%: the sampling sd of this rms is ~2.5%, a 0.1 px mapping error would add ~10%
    assert np.sqrt(sq / n) < 1.10 * expected


def test_exact_corners_give_the_exact_camera():
    truth, ranges_m = TRUTH["opencv5"]
    views, _ = synthetic_views(truth, np.random.default_rng(101), 12, ranges_m, 0.0)
    res = calibrate(views, SIZE, "opencv5")
    # oracle: known truth; noise-free corners leave only float64 rounding (~1e-13 px)
    assert res.rms_px < 1e-9
    np.testing.assert_allclose(res.camera.params[:4], truth.params[:4], rtol=1e-9)
    np.testing.assert_allclose(res.camera.params[4:], truth.params[4:], rtol=0, atol=1e-7)


# ---- the same optimum and covariance as OpenCV -------------------------------------------------

OPENCV_CASES = {
    # name: (model, fix_aspect_ratio, fix_principal_point, OpenCV flags)
    "paper": ("paper", False, False, cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST),
    "opencv5": ("opencv5", False, False, 0),
    "radtan": ("radtan", False, False, cv2.CALIB_FIX_K3),
    "opencv5_fix_aspect": ("opencv5", True, False, cv2.CALIB_FIX_ASPECT_RATIO),
    "paper_fix_aspect_pp": ("paper", True, True, cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
                            | cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_FIX_PRINCIPAL_POINT),
    "rational": ("rational", False, False, cv2.CALIB_RATIONAL_MODEL),
}
TIGHT = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 2000, 1e-16)


@pytest.mark.parametrize("case", list(OPENCV_CASES))
def test_same_optimum_and_covariance_as_opencv(case):
    model, fix_aspect, fix_pp, flags = OPENCV_CASES[case]
    truth, ranges_m = TRUTH[model]
    if fix_aspect:
        truth = Camera.from_params(model, SIZE, np.r_[truth.fx, truth.fx, truth.params[2:]])
    views, _ = synthetic_views(truth, np.random.default_rng(200), 20, ranges_m, 0.2)
    res = calibrate(views, SIZE, model, fix_aspect_ratio=fix_aspect, fix_principal_point=fix_pp)
    assert res.converged, res.message

    obj = [v.object_points_m.reshape(-1, 1, 3) for v in views]
    img = [v.image_points_px.reshape(-1, 1, 2) for v in views]
    _, K, dist, rvecs, tvecs, std_intr, _, per_view = cv2.calibrateCameraExtended(
        obj, img, SIZE, np.eye(3), None, flags=flags, criteria=TIGHT)
    ref = opencv_params(model, K, dist)
    ref_cost = opencv_cost(views, K, dist, rvecs, tvecs)
    ours = res.camera.params
    std = np.array([res.params_std[n] for n in res.camera.param_names])

    # oracle: cv2.calibrateCamera with tight criteria; cost within 1e-9 relative (measured ~1e-14)
    assert res.cost == pytest.approx(ref_cost, rel=1e-9)
    # oracle: same; fx, fy, cx, cy within 1e-6 relative (measured < 1e-9)
    np.testing.assert_allclose(ours[:4], ref[:4], rtol=1e-6)
    # Distortion within 1e-4 of each coefficient's std: the coefficients are strongly correlated,
    # and both solvers stop where float64 no longer resolves the cost (~1e-5 std from each other:
    # ours when the Gauss-Newton step left is < 1e-4 std, calibration.STEP_STD_TOL), which is up
    # to 2e-5 relative for a small coefficient.
    np.testing.assert_array_less(np.abs(ours[4:] - ref[4:]), 1e-4 * std[4:])
    # oracle: OpenCV's per-view error is our per-view rms; 1e-6 relative
    np.testing.assert_allclose(res.per_view_rms_px, per_view.ravel(), rtol=1e-6)

    # oracle 1: the dense Jacobian from cv2.projectPoints (poses as Rodrigues vectors: the
    # intrinsics covariance does not depend on how the poses are parametrised), column-scaled
    # SVD, sigma0^2 with 2N - n_free dof; 1e-6 relative (measured < 1e-8).
    np.testing.assert_allclose(std, dense_opencv_std(views, res, model, fix_aspect, fix_pp), rtol=1e-6)
    # oracle 2: calibrateCameraExtended's stdDeviationsIntrinsics (the same formula, but it
    # inverts the unscaled J^T J); 1e-5 relative (measured ~1e-6). Not for rational: there
    # that inversion loses everything (its std are off by up to 99% from oracle 1).
    ref_std = np.r_[std_intr.ravel()[:4], [std_intr.ravel()[4 + PINHOLE_ORDER.index(n)] for n in MODELS[model]]]
    if fix_aspect:
        # OpenCV carries the single focal parameter in fy (fx is derived): its fx std is 0; ours
        # reports the shared focal std for both.
        assert ref_std[0] == 0.0
        ref_std[0] = ref_std[1]
    if model != "rational":
        np.testing.assert_allclose(std, ref_std, rtol=1e-5, atol=1e-12)
    if fix_pp:
        # OpenCV's initial principal point, held: ((w-1)/2, (h-1)/2) with zero std
        assert (res.camera.cx, res.camera.cy) == ((SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2)
        assert res.params_std["cx"] == res.params_std["cy"] == 0.0
        assert np.all(res.params_cov[2:4] == 0.0)
    if fix_aspect:
        assert res.camera.fx == res.camera.fy


def test_fisheye_same_optimum_as_cv2_fisheye_calibrate():
    truth, ranges_m = TRUTH["fisheye"]
    views, _ = synthetic_views(truth, np.random.default_rng(300), 20, ranges_m, 0.2)
    res = calibrate(views, SIZE, "fisheye")
    obj = [v.object_points_m.reshape(1, -1, 3) for v in views]
    img = [v.image_points_px.reshape(1, -1, 2) for v in views]
    # cv2.fisheye alternates intrinsics and extrinsics; eps 1e-10 reaches its optimum (tighter only
    # runs out the iteration count without changing the result).
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 1000, 1e-10)
    _, K, D, rvecs, tvecs = cv2.fisheye.calibrate(
        obj, img, SIZE, np.eye(3), np.zeros(4),
        flags=cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW, criteria=crit)
    # oracle: cv2.fisheye.calibrate; cost within 1e-9 relative (measured ~1e-14)
    assert res.cost == pytest.approx(opencv_cost(views, K, D, rvecs, tvecs, fisheye=True), rel=1e-9)
    # oracle: same; all 8 intrinsics within 1e-6 relative (measured < 5e-9)
    np.testing.assert_allclose(res.camera.params, opencv_params("fisheye", K, D), rtol=1e-6)


# ---- real photographs ----------------------------------------------------------------------------

def opencv_left_views() -> list[View]:
    """Real corners: OpenCV's 13 left images (9x6 inner corners, 25 mm squares), found and
    refined by OpenCV itself (findChessboardCorners, cornerSubPix 11x11)."""
    obj = board_points_m(9, 6, 0.025)
    views = []
    for path in sorted(DATA.glob("left*.jpg")):
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        found, corners = cv2.findChessboardCorners(gray, (9, 6))
        assert found, path.name
        corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        views.append(View(path.name, obj, corners.reshape(-1, 2).astype(float), np.arange(54)))
    assert len(views) == 13
    return views


def test_opencv_left_images_match_the_published_calibration():
    views = opencv_left_views()
    res = calibrate(views, SIZE, "opencv5", fix_aspect_ratio=True)
    cam = res.camera
    # oracle: tests/data/opencv_left_right/reference/left_intrinsics.yml (OpenCV's calibration
    # sample, FIX_ASPECT_RATIO): within 0.5 px (the corner refinement is not byte-identical)
    assert cam.fx == cam.fy
    assert abs(cam.fx - 535.91573) < 0.5
    assert abs(cam.cx - 342.28315) < 0.5
    assert abs(cam.cy - 235.57083) < 0.5
    # same source: avg_reprojection_error 0.39259 px; ours within 0.05 px
    assert abs(res.rms_px - 0.39259) < 0.05
    # same source: left02 is the worst view (1.18 px)
    assert views[int(np.argmax(res.per_view_rms_px))].name == "left02.jpg"


# ---- bad input ------------------------------------------------------------------------------------

def _views(n=5, rng_seed=400):
    truth, ranges_m = TRUTH["opencv5"]
    return synthetic_views(truth, np.random.default_rng(rng_seed), n, ranges_m, 0.2)[0]


def test_fewer_than_three_views_raises():
    with pytest.raises(ValueError, match="at least 3 images"):
        calibrate(_views(2), SIZE)


def test_all_views_at_one_pose_raises():
    truth, _ = TRUTH["opencv5"]
    X = board_points_m()
    rvec, tvec = np.array([0.3, 0.2, 0.1]), np.array([-0.1, -0.06, 0.8])
    uv = cv2.projectPoints(X, rvec, tvec, truth.camera_matrix(), truth.opencv_distortion())[0][:, 0]
    rng = np.random.default_rng(401)
    views = [View(f"same{i}", X, uv + rng.normal(0, 0.2, uv.shape), np.arange(len(X))) for i in range(6)]
    with pytest.raises(ValueError, match="same pose; move or tilt the board"):
        calibrate(views, SIZE)


def test_fronto_parallel_views_raise():
    truth, _ = TRUTH["paper"]
    X = board_points_m()
    rng = np.random.default_rng(402)
    views = []
    for i in range(8):   # board parallel to the image plane, only translated: focal unobservable
        tvec = np.array([rng.uniform(-0.2, 0.0), rng.uniform(-0.15, 0.0), rng.uniform(0.6, 1.2)])
        uv = cv2.projectPoints(X, np.zeros(3), tvec, truth.camera_matrix(), truth.opencv_distortion())[0][:, 0]
        views.append(View(f"fp{i}", X, uv + rng.normal(0, 0.2, uv.shape), np.arange(len(X))))
    with pytest.raises(ValueError, match="tilt the board"):
        calibrate(views, SIZE, "paper")


def test_non_finite_and_short_views_raise():
    views = _views()
    views[1].image_points_px = views[1].image_points_px.copy()
    views[1].image_points_px[3, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        calibrate(views, SIZE)
    views = _views()
    views[2] = View("short", views[2].object_points_m[:3], views[2].image_points_px[:3], np.arange(3))
    with pytest.raises(ValueError, match="at least 4"):
        calibrate(views, SIZE)
    with pytest.raises(ValueError, match="unknown camera model"):
        calibrate(_views(), SIZE, model="pinhole")


def test_scrambled_corners_are_reported_not_crashed():
    views = _views(6)
    rng = np.random.default_rng(403)
    for v in views:   # corners in a random order per image: no consistent camera exists
        v.image_points_px = v.image_points_px[rng.permutation(len(v.ids))]
    with pytest.raises(ValueError):
        calibrate(views, SIZE)


def test_progress_is_reported():
    seen = []
    calibrate(_views(6), SIZE, progress=seen.append)
    assert seen and seen[-1] == 1.0 and all(0.0 <= f <= 1.0 for f in seen)
    assert seen == sorted(seen)


def test_a_pose_left_off_its_optimum_keeps_the_solve_going():
    # The stopping rule judges every pose on its own (its step left in its own std), so one pose
    # far from its optimum cannot hide behind intrinsics and other poses that are at theirs.
    # Oracle: the calibration solved from Zhang's start; the same views are then started at its
    # optimum with one small, distant board (nearly flat pose directions) moved 3 std along its
    # flattest direction. Tolerance: the rule's 1e-3 std per pose, twice (both solves stop there).
    from camsensor.core.pose_fit import _exp_so3, pose_jacobian

    cam = TRUTH["opencv5"][0]
    rng = np.random.default_rng(0)
    views, _ = synthetic_views(cam, rng, 30, (0.6, 1.5), 0.2)
    X = board_points_m(9, 6, 0.01)                       # 10 mm squares at 1.4 m, off-centre
    R = cv2.Rodrigues(np.array([0.05, -0.04, 0.02]))[0]
    tvec = np.r_[-0.15, -0.12, 1.4] - R @ X.mean(axis=0)
    uv = cv2.projectPoints(X, cv2.Rodrigues(R)[0], tvec, cam.camera_matrix(), cam.opencv_distortion())[0][:, 0]
    views.append(View("small-far", X, uv + rng.normal(0.0, 0.2, uv.shape), np.arange(len(X))))
    ref = calibrate(views, SIZE)
    assert ref.converged
    slow = len(views) - 1
    T_ref = ref.T_cam_board[slow]
    _, B = pose_jacobian(ref.camera, T_ref, X)
    info = B.reshape(-1, 6).T @ B.reshape(-1, 6) / ref.sigma0_px ** 2      # the pose's own information
    w, E = np.linalg.eigh(info)
    assert w[0] < 1e-3 * w[-1]                                              # nearly flat directions
    d = 3.0 * E[:, 0] / np.sqrt(w[0])                                       # 3 std along the flattest
    T_start = T_ref.copy()
    T_start[:3, :3] = _exp_so3(d[None, :3])[0] @ T_ref[:3, :3]
    T_start[:3, 3] += d[3:]
    poses = list(ref.T_cam_board)
    poses[slow] = T_start
    res = calibrate(views, SIZE, initial=(ref.camera.params, poses))
    assert res.converged and res.iterations >= 1
    T = res.T_cam_board[slow]
    off = np.r_[cv2.Rodrigues(T[:3, :3] @ T_ref[:3, :3].T)[0][:, 0], T[:3, 3] - T_ref[:3, 3]]
    assert np.sqrt(off @ info @ off) < 2e-3
    for name, std in ref.params_std.items():
        value = dict(zip(res.camera.param_names, res.camera.params))[name]
        assert abs(value - dict(zip(ref.camera.param_names, ref.camera.params))[name]) < 2e-3 * std
