"""Systematic vs random residuals: ~0 on pure noise, most of the variance on a bent board.

Oracles: synthetic truth (Gaussian corners: no systematic part; a 3 mm bow: a smooth model
error whose random part is the generator's sigma).
"""

import numpy as np
import pytest
from camsensor.core.calibration import calibrate
from camsensor.core.residuals import compute_residuals
from camsensor.core.synthetic import SigmaModel
from camsensor.core.systematic import board_basis, systematic_split
from known_truth import bent_board_views   # bench/known_truth.py

SIGMA = SigmaModel.linear(a_px_per_m=-0.45, b_px=0.76)


def _split(seed, bow_m, sigma, degree=3):
    views, _, _ = bent_board_views(seed, bow_m, sigma)
    cal = calibrate(views, (640, 480), model="paper")
    corners = compute_residuals(cal.camera, views, cal.T_cam_board, leverage=cal.leverage)
    return systematic_split(cal.camera, views, cal.T_cam_board, corners.residual_px, cal.leverage, degree), corners


@pytest.mark.parametrize("seed", [0, 1])
def test_pure_noise_has_no_systematic_part(seed):
    split, corners = _split(seed, 0.0, SIGMA)
    # oracle: Gaussian corners (no model error); tolerance 0.03 (~3 sd of the estimate over 36 images)
    assert abs(split.fraction()) < 0.03
    per_image = [split.fraction(np.flatnonzero(corners.view_index == v)) for v in range(36)]
    assert abs(np.mean(per_image)) < 0.03
    # the random-only sigma is the leverage-corrected sigma when there is no field: within 3%
    assert np.allclose(split.random_sigma_px(), np.std(corners.standardized_px(), axis=0), rtol=0.03)


def test_degree_two_field_is_also_unbiased_on_noise():
    split, _ = _split(2, 0.0, SIGMA, degree=2)
    assert abs(split.fraction()) < 0.03


def test_bent_board_is_mostly_systematic_and_its_random_part_is_the_true_noise():
    constant = SigmaModel.constant(0.3)
    split, corners = _split(0, 0.003, constant)
    # oracle: a 3 mm bow under 0.3 px noise (bench: ~0.6)
    assert split.fraction() > 0.5
    # what is left after the field is the generator's 0.3 px, within 5% (the bow's non-polynomial rest)
    assert np.allclose(split.random_sigma_px(), 0.3, rtol=0.05), split.random_sigma_px()
    # while the leverage-corrected residuals, field included, overstate it
    assert np.all(np.std(corners.standardized_px(), axis=0) > 0.35)


def test_board_basis_counts_monomials():
    xy = np.random.default_rng(0).uniform(0, 0.2, (30, 2))
    # identity: (d + 1)(d + 2) / 2 monomials of total degree <= d; scaled to [-1, 1]
    assert board_basis(xy, 3).shape == (30, 10) and board_basis(xy, 2).shape == (30, 6)
    assert np.abs(board_basis(xy, 1)).max() == pytest.approx(1.0)


def _reference_split(camera, views, T_cam_board, residual_px, degree=3):
    """systematic_split as it was before batching: one QR and one SVD per image (the oracle of
    the batched version below)."""
    from camsensor.core.pose_fit import pose_jacobian
    from camsensor.core.systematic import _degree_for
    field, p_diag, h_all = (np.zeros_like(residual_px) for _ in range(3))
    start, dofs = 0, []
    for view, T in zip(views, T_cam_board):
        n = len(view.ids)
        sl = slice(start, start + n)
        start += n
        Q = np.linalg.qr(pose_jacobian(camera, T, view.object_points_m)[1].reshape(2 * n, 6))[0]
        h_all[sl] = np.sum(Q * Q, axis=1).reshape(n, 2)
        d = _degree_for(n, degree)
        if d < 0:
            dofs.append(0)
            continue
        basis = board_basis(view.object_points_m, d)
        p = basis.shape[1]
        X = np.zeros((n, 2, 2 * p))
        X[:, 0, :p], X[:, 1, p:] = basis, basis
        X = X.reshape(2 * n, 2 * p)
        U, sv, _ = np.linalg.svd(X - Q @ (Q.T @ X), full_matrices=False)
        U = U[:, sv > sv[0] * 1e-9]
        dofs.append(U.shape[1])
        field[sl] = (U @ (U.T @ residual_px[sl].reshape(-1))).reshape(n, 2)
        p_diag[sl] = np.sum(U * U, axis=1).reshape(n, 2)
    return field, h_all, p_diag, np.array(dofs)


def test_batched_split_equals_one_fit_per_image():
    # images of unequal corner counts (so unequal field degrees, one with no field at all)
    from camsensor.core.calibration import View
    views, _, _ = bent_board_views(4, 0.002, SigmaModel.constant(0.3), n_per_band=5)
    cal = calibrate(views, (640, 480), model="paper")
    rng = np.random.default_rng(0)
    cut = []
    for v, view in enumerate(views):
        n = len(view.ids) if v % 3 == 0 else (5 if v == 1 else len(view.ids) - 7 * (v % 5))
        keep = np.sort(rng.choice(len(view.ids), n, replace=False))
        cut.append(View(view.name, view.object_points_m[keep], view.image_points_px[keep], view.ids[keep]))
    corners = compute_residuals(cal.camera, cut, cal.T_cam_board)
    split = systematic_split(cal.camera, cut, cal.T_cam_board, corners.residual_px, None)
    field, h, p, dofs = _reference_split(cal.camera, cut, cal.T_cam_board, corners.residual_px)
    assert split.degree.min() == -1 and len(set(split.degree.tolist())) >= 3
    # tolerance: rounding of the same projections in another order (QR/SVD bases differ by signs only)
    assert np.allclose(split.field_px, field, rtol=0, atol=1e-10)
    assert np.allclose(split.total_px2, corners.residual_px ** 2 / np.clip(1 - h, 0.05, None), rtol=1e-10, atol=0)
    assert np.allclose(split.random_px2, (corners.residual_px - field) ** 2 / np.clip(1 - h - p, 0.05, None),
                       rtol=1e-9, atol=1e-14)
    assert np.array_equal(split.field_dof, dofs)


def test_the_calibrations_pose_jacobian_gives_the_same_split():
    # Oracle: the split that projects every corner again for its pose Jacobian (identity: the
    # calibration's d(pixel)/d(pose) at its optimum is that same Jacobian); tolerance 1e-12 px.
    views, _, _ = bent_board_views(4, 0.003, SIGMA)
    cal = calibrate(views, (640, 480), model="paper")
    corners = compute_residuals(cal.camera, views, cal.T_cam_board, leverage=cal.leverage)
    own = systematic_split(cal.camera, views, cal.T_cam_board, corners.residual_px, cal.leverage)
    reused = systematic_split(cal.camera, views, cal.T_cam_board, corners.residual_px, cal.leverage,
                              pose_jacobian=cal.jacobians[2])
    assert own.fraction() > 0.3                      # a bent board: there is a field to get wrong
    np.testing.assert_allclose(reused.field_px, own.field_px, rtol=0, atol=1e-12)
    np.testing.assert_allclose(reused.random_px2, own.random_px2, rtol=1e-10, atol=1e-15)
