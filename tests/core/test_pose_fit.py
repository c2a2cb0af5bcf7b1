"""The batched pose fits (pose_fit.fit_poses) give what one fit_pose per view gave.

Oracle: the per-view Levenberg-Marquardt as it was before batching (written out below, the
same algorithm and stopping rules with one view at a time). Tolerances: 1e-9 px on residuals and 1e-9 on leverages
(the same steps in another order of floating-point sums; both stop within 1e-10 relative cost).
"""

import numpy as np

from camsensor.core.board import BoardSpec
from camsensor.core.pose_fit import _exp_so3, fit_pose, fit_poses, hat_diagonal, pose_jacobian
from camsensor.core.synthetic import default_camera, project_corners, random_poses


def _reference_fit_pose(camera, points_board_m, observed_px, T_init):
    T = np.array(T_init, dtype=float)
    uv, B = pose_jacobian(camera, T, points_board_m)
    r = observed_px - uv
    cost = float(np.sum(r * r))
    lam = 1e-6
    for _ in range(50):
        J = B.reshape(-1, 6)
        A = J.T @ J
        step = np.linalg.solve(A + lam * np.diag(np.diag(A)), J.T @ r.ravel())
        T_new = np.eye(4)
        T_new[:3, :3] = _exp_so3(step[None, :3])[0] @ T[:3, :3]
        T_new[:3, 3] = T[:3, 3] + step[3:]
        uv_new, B_new = pose_jacobian(camera, T_new, points_board_m)
        r_new = observed_px - uv_new
        cost_new = float(np.sum(r_new * r_new))
        if np.isfinite(cost_new) and cost_new <= cost:
            small = np.linalg.norm(step) < 1e-12 * (1.0 + np.linalg.norm(T[:3, 3]))
            T, B, r, lam = T_new, B_new, r_new, max(lam / 10, 1e-12)
            done = small or cost - cost_new <= 1e-10 * max(cost, 1e-300)
            cost = cost_new
            if done:
                break
        else:
            # a rejected step whose model decrease step . (g + lam D step) is within the same 1e-10
            predicted = float(step @ (J.T @ r.ravel() + lam * np.diag(A) * step))
            lam *= 10
            if lam > 1e8 or (np.isfinite(cost_new) and predicted <= 1e-10 * cost):
                break
    return T, r, hat_diagonal(B)


def test_batched_pose_fits_equal_one_fit_per_view():
    board, cam = BoardSpec.chessboard(9, 6, 25.0), default_camera("opencv5")
    camera = _camera_of(cam)
    rng = np.random.default_rng(3)
    poses = random_poses(board, cam, (0.5, 1.4), 12, rng)
    pts, obs, starts = [], [], []
    for v, T in enumerate(poses):
        uv, ids, _ = project_corners(cam, board, T)
        keep = np.sort(rng.choice(len(ids), len(ids) - 3 * (v % 4), replace=False))   # unequal corner counts
        pts.append(board.object_points_m(ids[keep]))
        obs.append(uv[keep] + rng.normal(0, 0.3, (keep.size, 2)))
        start = np.array(T, dtype=float)
        start[:3, 3] += rng.normal(0, 0.01, 3)          # a start off the optimum, as a fold's intrinsics give
        starts.append(start)
    fits = fit_poses(camera, pts, obs, starts)
    row = 0
    for v in range(len(poses)):
        T_ref, r_ref, h_ref = _reference_fit_pose(camera, pts[v], obs[v], starts[v])
        n = len(pts[v])
        assert np.allclose(fits.T_cam_board[v], T_ref, rtol=0, atol=1e-9)
        assert np.allclose(fits.residual_px[row:row + n], r_ref, rtol=0, atol=1e-9)
        assert np.allclose(fits.leverage[row:row + n], h_ref, rtol=0, atol=1e-9)
        assert abs(fits.leverage[row:row + n].sum() - 6.0) < 1e-9       # a pose absorbs 6 dof
        row += n
    assert fits.converged.all() and row == fits.residual_px.shape[0]
    one = fit_pose(camera, pts[0], obs[0], starts[0])
    assert np.allclose(one.residual_px, fits.residual_px[:len(pts[0])], rtol=0, atol=1e-12)


def _camera_of(cam):
    from camsensor.core.camera import Camera
    return Camera(cam.model, cam.image_size_px, cam.fx, cam.fy, cam.cx, cam.cy, dict(cam.distortion))
