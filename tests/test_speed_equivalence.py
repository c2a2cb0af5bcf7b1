"""The fast paths give the same answers as the slow ones (issue 6). No timing here: the
benchmarks in bench/ measure speed; these tests pin down that speed changed nothing.

Reduced-image detection vs full-resolution refinement (within 0.05 px) is tested in
tests/core/test_detection.py::test_large_image_path_matches_full_resolution_refinement.
"""

from pathlib import Path

import cv2
import numpy as np
import pytest

from camsensor.service.jobs import file_detection
from camsensor.core import calibration
from camsensor.core.board import BoardSpec
from camsensor.core.calibration import View, calibrate
from camsensor.core.synthetic import DEMO_BOARD, SigmaModel, default_camera, noisy_corners, project_corners, random_poses

DATA = Path(__file__).resolve().parent / "data" / "opencv_left_right"
BOARD = BoardSpec.chessboard(9, 6, 25)


def _same_detections(a, b):
    assert [d.name for d in a] == [d.name for d in b]
    for x, y in zip(a, b):
        assert (x.found, x.reason, x.image_size_px, x.detector) == (y.found, y.reason, y.image_size_px, y.detector)
        # oracle: the serial run; tolerance: none (bit-identical corners)
        assert np.array_equal(x.corners_px, y.corners_px), x.name
        assert np.array_equal(x.ids, y.ids), x.name


@pytest.fixture(scope="module")
def image_paths(tmp_path_factory):
    paths = sorted(DATA.glob("left*.jpg"))[:6]
    unreadable = tmp_path_factory.mktemp("bad") / "broken.jpg"
    unreadable.write_bytes(b"\xff\xd8 not really a jpeg")
    return [str(p) for p in paths] + [str(unreadable)]


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_parallel_detection_equals_serial(image_paths, start_method, monkeypatch):
    # The CLI's pool forks where that is safe and spawns elsewhere: both must give the serial answers.
    monkeypatch.setattr(file_detection, "_one_run_start_method", lambda: start_method)
    serial = file_detection.detect_files(image_paths, BOARD, workers=1)
    seen = []
    parallel = file_detection.detect_files(image_paths, BOARD, workers=2, progress=lambda done, total, det: seen.append(done))
    assert sum(d.found for d in serial) == len(image_paths) - 1 and not serial[-1].found
    _same_detections(serial, parallel)
    assert seen == list(range(1, len(image_paths) + 1))


def test_the_cli_pool_forks_only_without_other_threads():
    import threading

    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        # another thread could hold a lock (logging, a queue) that a forked child would wait on forever
        assert file_detection._one_run_start_method() == "spawn"
    finally:
        stop.set()
        other.join()


def test_one_opencv_thread_gives_the_same_corners(image_paths):
    # The pool's workers run cv2 on one thread (pool.worker_init); the serial path uses the default.
    before = cv2.getNumThreads()
    try:
        default = file_detection.detect_files(image_paths, BOARD, workers=1)
        cv2.setNumThreads(1)
        single = file_detection.detect_files(image_paths, BOARD, workers=1)
    finally:
        cv2.setNumThreads(before)
    _same_detections(default, single)


def _views(n_per_band=4, seed=5):
    rng = np.random.default_rng(seed)
    camera = default_camera("opencv5")
    sigma = SigmaModel.linear(a_px_per_m=-0.45, b_px=0.76)
    views = []
    for band in ((0.6, 0.9), (0.9, 1.2), (1.2, 1.5)):
        for T in random_poses(DEMO_BOARD, camera, band, n_per_band, rng):
            exact_px, ids, points_cam_m = project_corners(camera, DEMO_BOARD, T)
            noisy = noisy_corners(exact_px, np.linalg.norm(points_cam_m, axis=1), sigma, rng)
            views.append(View(f"v{len(views)}", DEMO_BOARD.object_points_m(ids), noisy, ids))
    return camera, views


@pytest.mark.parametrize("model", ["paper", "opencv5"])
def test_covariance_and_leverage_from_the_solvers_last_jacobian_equal_a_fresh_one(model):
    """calibrate() reuses the Jacobians of the LM's last accepted step for the covariance and
    the leverage (one QR + SVD instead of two Jacobians, two QRs, two SVDs). Oracle: the
    same quantities recomputed from scratch at the returned optimum; tolerance: none."""
    camera, views = _views()
    result = calibrate(views, camera.image_size_px, model)

    M, _names = calibration._parametrisation(model, set())
    offset = np.zeros(M.shape[0])   # nothing fixed
    problem = calibration._Problem(model, [v.object_points_m for v in views], [v.image_points_px for v in views],
                                   M, offset)
    theta = np.linalg.lstsq(M, result.camera.params - offset, rcond=None)[0]
    R = np.stack([T[:3, :3] for T in result.T_cam_board])
    t = np.stack([T[:3, 3] for T in result.T_cam_board])
    blocks = problem.normal_equations(theta, R, t)
    r = blocks.residuals
    dof = 2 * r.shape[0] - (M.shape[1] + 6 * len(views))
    fresh_cov = M @ (float(np.sum(r * r)) / dof * problem.intrinsics_covariance(theta, R, t)) @ M.T
    fresh_leverage = problem.leverage(theta, R, t)
    np.testing.assert_allclose(result.params_cov, fresh_cov, rtol=1e-12, atol=0)
    np.testing.assert_allclose(result.leverage, fresh_leverage, rtol=1e-12, atol=1e-15)
    assert np.isclose(result.cost, 0.5 * float(np.sum(r * r)), rtol=1e-12)


def test_summary_leaves_out_only_plot_data_that_the_group_view_serves():
    """/result drops each group's plot data (hist, qq, scatter: ~60 KB per group); /groups/{i}
    still serves it. Oracle: the full stored document; tolerance: none (same values)."""
    from camsensor.api import result_slices

    groups = [{"label": f"g{i}", "n": 10 + i, "sigma_px": [0.1, 0.2], "tests": {"u": {"geary": {"U": 1.0}}},
               "hist": {"u": {"edges": [0, 1], "counts": [3]}}, "qq": {"u": {"theoretical": [0.0]}},
               "scatter": {"du_px": [0.1, -0.2], "dv_px": [0.3, 0.0], "step": 1}} for i in range(3)]
    doc = {"sensor_model": {"camera": {}}, "images": [], "corners": {"u_px": [1.0]}, "range_plot": {"points": []},
           "groups": groups}
    summary = result_slices.summary(doc)
    assert "corners" not in summary and "range_plot" not in summary
    for i, (short, full) in enumerate(zip(summary["groups"], groups)):
        assert short == {**{k: v for k, v in full.items() if k not in ("hist", "qq", "scatter")}, "index": i}
        assert result_slices.group(doc, 1, i) == {**full, "index": i}


@pytest.mark.parametrize("model, rtol", [("paper", 1e-12), ("opencv5", 1e-12), ("rational", 1e-7)])
def test_two_level_qr_gives_the_svd_of_the_stacked_projected_jacobian(model, rtol):
    """projected_intrinsics gets the SVD of the stacked (2N x n) projected intrinsics Jacobian from
    a QR per view, a QR of the stacked R factors and an n x n SVD. Oracle: numpy's SVD of the
    stacked matrix itself (what it used before). Tolerance: rounding, which grows with the
    condition number (~30 for opencv5, ~1.6e7 for rational on these views: eps * cond ~ 4e-9)."""
    camera, views = _views()
    result = calibrate(views, camera.image_size_px, model)
    M, _names = calibration._parametrisation(model, set())
    problem = calibration._Problem(model, [v.object_points_m for v in views], [v.image_points_px for v in views],
                                   M, np.zeros(M.shape[0]))
    theta = np.linalg.lstsq(M, result.camera.params, rcond=None)[0]
    R = np.stack([T[:3, :3] for T in result.T_cam_board])
    t = np.stack([T[:3, 3] for T in result.T_cam_board])
    blocks = problem.normal_equations(theta, R, t)
    Q, U, sv, Vt, scale = problem.projected_intrinsics(theta, R, t, blocks)
    Ap = problem._padded(blocks.A)
    A_proj = (Ap - Q @ (np.transpose(Q, (0, 2, 1)) @ Ap)).reshape(-1, blocks.A.shape[2])
    U0, sv0, Vt0 = np.linalg.svd(A_proj / scale, full_matrices=False)
    np.testing.assert_allclose(sv, sv0, rtol=rtol, atol=0)
    cov, cov0 = (Vt.T / sv ** 2) @ Vt, (Vt0.T / sv0 ** 2) @ Vt0
    np.testing.assert_allclose(cov, cov0, rtol=0, atol=rtol * np.abs(cov0).max())
    np.testing.assert_allclose(np.sum(U * U, axis=1), np.sum(U0 * U0, axis=1), rtol=0, atol=rtol)


@pytest.mark.parametrize("model", ["paper", "opencv5"])
def test_a_warm_started_fold_calibration_equals_a_cold_one(model):
    """The cross-validation folds start from the all-images solution (calibrate(initial=...)).
    Oracle: the same fold calibrated from Zhang's closed form. Tolerance: both stop within
    STEP_STD_TOL = 1e-4 std of the optimum, so they agree within 2e-4 std per intrinsic;
    the leverage within 1e-6 (it moves with the solution)."""
    camera, views = _views(n_per_band=6)
    full = calibrate(views, camera.image_size_px, model)
    train = [v for i, v in enumerate(views) if i % 5 != 2]
    poses = [T for i, T in enumerate(full.T_cam_board) if i % 5 != 2]
    cold = calibrate(train, camera.image_size_px, model)
    warm = calibrate(train, camera.image_size_px, model, initial=(full.camera.params, poses))
    assert warm.converged and warm.iterations < cold.iterations
    std = np.array([cold.params_std[n] for n in cold.camera.param_names])
    assert np.all(np.abs(warm.camera.params - cold.camera.params) <= 2e-4 * std)
    scale = np.sqrt(np.outer(np.diag(cold.params_cov), np.diag(cold.params_cov)))   # 1e-3 in correlation
    np.testing.assert_allclose(warm.params_cov, cold.params_cov, rtol=0, atol=1e-3 * scale.max())
    assert np.all(np.abs(warm.params_cov - cold.params_cov) <= 1e-3 * scale)
    np.testing.assert_allclose(warm.leverage, cold.leverage, rtol=0, atol=1e-6)
    # the folds also skip the polishing steps: within 2e-4 std of the polished answer
    quick = calibrate(train, camera.image_size_px, model, initial=(full.camera.params, poses), polish=False)
    assert quick.converged and np.all(np.abs(quick.camera.params - warm.camera.params) <= 2e-4 * std)
    np.testing.assert_allclose(quick.leverage, warm.leverage, rtol=0, atol=1e-5)   # 1e-5 of sqrt(1 - h)
    # the folds' own tolerance (analysis.FOLD_STEP_TOL_STD: the step left below 0.05 std in the
    # intrinsics, 0.1 in all): within 0.05 std of the optimum per intrinsic, in fewer iterations
    from camsensor.core.analysis import FOLD_STEP_TOL_STD
    loose = calibrate(train, camera.image_size_px, model, initial=(full.camera.params, poses), polish=False,
                      step_tol_std=FOLD_STEP_TOL_STD)
    assert loose.converged and loose.iterations < quick.iterations
    assert np.all(np.abs(loose.camera.params - warm.camera.params) <= FOLD_STEP_TOL_STD[0] * std)
    # the start's residuals and Jacobians taken from the full calibration's rows: the same numbers
    rows = np.concatenate([np.arange(54 * i, 54 * (i + 1)) for i in range(len(views)) if i % 5 != 2])
    assert all(len(v.ids) == 54 for v in views)
    reused = calibrate(train, camera.image_size_px, model, polish=False,
                       initial=(full.camera.params, poses, tuple(x[rows] for x in full.jacobians)))
    np.testing.assert_allclose(reused.camera.params, quick.camera.params, rtol=1e-12, atol=0)
    assert reused.iterations == quick.iterations
    with pytest.raises(ValueError, match="initial must be"):
        calibrate(train, camera.image_size_px, model, initial=(full.camera.params, poses[:-1]))
