"""Model error in parts: how much of the residual variance is the lens model's, the target's, the
square colour's, each image's own, and how much is noise.

The residuals r (observed - projected, all images) are regressed at once on three shared fields,
each after removing what the calibration's own parameters absorb, (I - J (J^T J)^-1 J^T) X
(calibration_state.py):

* image field: a smooth shift in pixel coordinates (u, v scaled to [-1, 1], polynomial of degree
  3, u and v separately), the same in every image: an error of the camera model. It is there
  whenever this camera model is used, so it belongs in what a filter must expect;
* board field: a smooth displacement of the target's points in its own frame (x, y and z each a
  degree-2 polynomial of the board coordinates), seen in each image through d(pixel)/d(board
  point) = J_point R_v: a bent or misprinted target, absent when the camera is in use;
* square colour: a shift between the corners of the two colour classes (board.square_colour_class),
  in pixels and along the board's axes: a detector that favours one colour (also absent in use).

What is left is split per image by systematic.py's smooth field in board coordinates (the
per-image remainder: focus, flex, motion within one shot, or what the shared fields miss),
and the rest is noise. Each part's share is its fitted sum of squares less what that many fitted
columns explain on pure noise (q sigma^2, sigma^2 from the final noise), over sum r^2: ~0 for pure
noise, so a share is an adjusted R^2 of that part.

Only the target's parts (board field and square colour) inflate R for use: R was fitted to
residuals that hold them, so sigma is inflated by 1 / sqrt(1 - target share).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .board import square_colour_class
from .calibration_state import CalibrationState
from .systematic import DEFAULT_DEGREE, board_basis, systematic_split

IMAGE_DEGREE = 3
BOARD_DEGREE = 2
PARTS = ("image_field", "board_field", "square_colour", "per_image", "noise")
TARGET_PARTS = ("board_field", "square_colour")
# a part worth a warning: above this share of the residual variance (the systematic threshold's
# 1.20x inflation of sigma at 0.3 in all; a single part at 0.1 inflates sigma by 5%)
PART_THRESHOLD = 0.10


def image_basis(uv_px: np.ndarray, image_size_px, degree: int = IMAGE_DEGREE) -> np.ndarray:
    """(N, p) monomials of the pixel coordinates scaled to [-1, 1] over the image."""
    w, h = image_size_px
    s = np.c_[2.0 * uv_px[:, 0] / max(w - 1, 1) - 1.0, 2.0 * uv_px[:, 1] / max(h - 1, 1) - 1.0]
    return np.stack([s[:, 0] ** i * s[:, 1] ** (d - i) for d in range(degree + 1) for i in range(d + 1)], axis=1)


def shared_columns(camera, T_cam_board, views, corners, board_cols: int, image_size_px) -> dict[str, np.ndarray]:
    """The shared fields' regressors, (N, 2, k) each, at the corners (views in order).

    views: the views as calibrated (their board points, bent by a warp if one was estimated)."""
    # where the calibrated camera puts each corner (the observed pixel would carry the residual
    # into the regressors, and a linear term would then fit the noise itself)
    uv = corners.observed_px - corners.residual_px
    n = len(uv)
    basis = image_basis(uv, image_size_px)
    p = basis.shape[1]
    X_img = np.zeros((n, 2, 2 * p))
    X_img[:, 0, :p], X_img[:, 1, p:] = basis, basis
    board_pts = np.concatenate([np.asarray(v.object_points_m, dtype=float) for v in views])
    _, _, J_point = camera.project_with_jacobians(corners.points_cam_m)
    T = np.asarray(T_cam_board, dtype=float)
    # d(pixel)/d(board point) = J_point R_v: (N, 2, 3)
    J_board = J_point @ T[corners.view_index, :3, :3]
    phi = board_basis(board_pts, BOARD_DEGREE)                                       # (N, q)
    X_board = (J_board[:, :, :, None] * phi[:, None, None, :]).reshape(n, 2, -1)      # (N, 2, 3q)
    c = 2.0 * square_colour_class(corners.corner_id, board_cols) - 1.0                # +-1
    X_col = np.zeros((n, 2, 4))
    X_col[:, 0, 0], X_col[:, 1, 1] = c, c
    X_col[:, :, 2:] = c[:, None, None] * J_board[:, :, :2]
    return {"image_field": X_img, "board_field": X_board, "square_colour": X_col}


@dataclass
class ModelError:
    shares: dict[str, float]          # PARTS -> share of sum r^2 (noise: the rest)
    dof: dict[str, int]               # columns fitted per part
    colour_offset_px: list[float]     # (du, dv) of colour class 1 relative to class 0, px
    board_displacement_mm: float      # largest fitted displacement of a board corner, mm
    fields_px: dict[str, np.ndarray]  # part -> (N, 2) fitted field at the corners
    noise_sigma_px: float

    @property
    def target_share(self) -> float:
        return sum(self.shares[p] for p in TARGET_PARTS)

    @property
    def r_inflation(self) -> float:
        """How much the target's parts inflate sigma (R fitted to residuals that hold them)."""
        return 1.0 / math.sqrt(max(1.0 - max(self.target_share, 0.0), 1e-9))

    def to_dict(self) -> dict:
        return {
            "shares": {k: float(v) for k, v in self.shares.items()}, "dof": dict(self.dof),
            "target_share": float(self.target_share), "r_inflation_from_target": float(self.r_inflation),
            "colour_offset_px": [float(v) for v in self.colour_offset_px],
            "board_displacement_mm": float(self.board_displacement_mm),
            "noise_sigma_px": float(self.noise_sigma_px),
            "definition": "share of the residual variance (sum of squares, less what as many fitted columns "
                          "explain on pure noise) of: a field shared by all images in image coordinates (the "
                          "camera model's error, which stays in use), a displacement of the target in its own "
                          "frame and a shift between the two square colours (the target's, absent in use), each "
                          "image's own smooth field, and noise",
            "stays_in_use": ["image_field", "per_image", "noise"], "target": list(TARGET_PARTS),
        }


def model_error(calibration, views, corners, board_cols: int, image_size_px, degree: int = DEFAULT_DEGREE,
                state: CalibrationState | None = None) -> ModelError:
    """The decomposition of the module docstring. calibration: the CalibrationResult whose residuals
    `corners` (CornerResiduals, views in order) are; views: as calibrated."""
    state = state or CalibrationState(calibration)
    r = np.asarray(corners.residual_px, dtype=float)
    total = float(np.sum(r * r))
    cols = shared_columns(calibration.camera, calibration.T_cam_board, views, corners, board_cols, image_size_px)
    names = list(cols)
    X = np.concatenate([cols[k] for k in names], axis=2)
    Xp = X - state.absorbed(X)
    flat = Xp.reshape(-1, Xp.shape[2])
    scale = np.sqrt(np.sum(flat * flat, axis=0))
    keep = scale > 1e-9 * max(scale.max(), 1e-300)
    beta = np.zeros(flat.shape[1])
    beta[keep] = np.linalg.lstsq(flat[:, keep] / scale[keep], r.ravel(), rcond=1e-9)[0] / scale[keep]
    offsets = np.cumsum([0] + [cols[k].shape[2] for k in names])
    # each part's share in turn (sequential sums of squares, the parts in PARTS' order): the part's
    # columns less what the parts before it span, so the shares add up to the joint fit's and each
    # is chi2 with its rank increment on pure noise. A pattern that two parts could both describe
    # goes to the earlier one: the camera model's field first, so the target is blamed (and R called
    # inflated) only for what the camera model cannot describe.
    fields, dof, basis_so_far = {}, {}, np.zeros((flat.shape[0], 0))
    for k, lo, hi in zip(names, offsets[:-1], offsets[1:]):
        part = flat[:, lo:hi]
        part = part - basis_so_far @ (basis_so_far.T @ part)
        # an orthonormal basis of the part's columns from its small Gram matrix (k x k: the tall
        # SVD cost 0.25 s at 20k corners); directions below 1e-5 of the largest singular value drop
        w, E = np.linalg.eigh(part.T @ part)
        keep = w > 1e-10 * max(w.max(initial=0.0), 1e-300)
        U = (part @ E[:, keep]) / np.sqrt(w[keep])
        fields[k] = (U @ (U.T @ r.ravel())).reshape(r.shape)
        dof[k] = int(U.shape[1])
        basis_so_far = np.concatenate([basis_so_far, U], axis=1)
    remainder = r - sum(fields.values())
    split = systematic_split(calibration.camera, views, calibration.T_cam_board, remainder, None, degree,
                             pose_jacobian=None if calibration.jacobians is None else calibration.jacobians[2])
    fields["per_image"] = split.field_px
    dof["per_image"] = int(split.field_dof.sum())
    noise = remainder - split.field_px
    n_state = state.n + 6 * state.n_views
    noise_dof = max(r.size - n_state - sum(dof.values()), 1)
    sigma2 = float(np.sum(noise * noise)) / noise_dof
    shares = {k: ((float(np.sum(fields[k] ** 2)) - dof[k] * sigma2) / total if total > 0 else 0.0)
              for k in ("image_field", "board_field", "square_colour", "per_image")}
    shares["noise"] = 1.0 - sum(shares.values())
    a = offsets[names.index("square_colour")]
    board_a, board_b = offsets[names.index("board_field")], offsets[names.index("board_field") + 1]
    phi = board_basis(np.concatenate([np.asarray(v.object_points_m, dtype=float) for v in views]), BOARD_DEGREE)
    disp = phi @ beta[board_a:board_b].reshape(3, -1).T                               # (N, 3) m
    return ModelError(shares=shares, dof=dof, colour_offset_px=[2.0 * beta[a], 2.0 * beta[a + 1]],
                      board_displacement_mm=float(1e3 * np.max(np.linalg.norm(disp, axis=1))) if len(disp) else 0.0,
                      fields_px=fields, noise_sigma_px=math.sqrt(sigma2) if sigma2 > 0 else 0.0)
