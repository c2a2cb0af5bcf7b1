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
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .board import square_colour_class
from .calibration_state import CalibrationState
from .systematic import DEFAULT_DEGREE, SystematicBasis, board_basis

if TYPE_CHECKING:
    from .calibration import CalibrationResult, View
    from .camera import Camera
    from .residuals import CornerResiduals

__all__ = ["ModelError", "PART_THRESHOLD", "image_basis", "model_error", "shared_columns"]

IMAGE_DEGREE = 3
BOARD_DEGREE = 2
PARTS = ("image_field", "board_field", "square_colour", "per_image", "noise")
TARGET_PARTS = ("board_field", "square_colour")
# a part worth a warning: above this share of the residual variance (the systematic threshold's
# 1.20x inflation of sigma at 0.3 in all; a single part at 0.1 inflates sigma by 5%)
PART_THRESHOLD = 0.10
_CHUNK_CORNERS = 8000   # corners per run of views the model error streams over (~5 MB of regressors)


def _view_runs(state: CalibrationState, corners_per_run: int) -> list[tuple[int, int]]:
    """(first view, last view + 1) runs of whole views of about corners_per_run corners each."""
    ends = np.searchsorted(np.cumsum(state.sizes), np.arange(corners_per_run, state.sizes.sum(), corners_per_run))
    bounds = np.unique(np.r_[0, ends + 1, state.n_views].clip(0, state.n_views))
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def image_basis(uv_px: np.ndarray, image_size_px: Sequence[int], degree: int = IMAGE_DEGREE) -> np.ndarray:
    """(N, p) monomials of the pixel coordinates scaled to [-1, 1] over the image."""
    w, h = image_size_px
    s = np.c_[2.0 * uv_px[:, 0] / max(w - 1, 1) - 1.0, 2.0 * uv_px[:, 1] / max(h - 1, 1) - 1.0]
    return np.stack([s[:, 0] ** i * s[:, 1] ** (d - i) for d in range(degree + 1) for i in range(d + 1)], axis=1)


def shared_columns(camera: Camera, T_cam_board: npt.ArrayLike, views: Sequence[View], corners: CornerResiduals,
                   board_cols: int, image_size_px: Sequence[int]) -> dict[str, np.ndarray]:
    """The shared fields' regressors, (N, 2, k) each, at the corners (views in order).

    views: the views as calibrated (their board points, bent by a warp if one was estimated)."""
    regressors = _Regressors(camera, T_cam_board, views, corners, board_cols, image_size_px)
    X = regressors.rows(0, regressors.n)
    return {k: X[:, :, lo:hi] for k, lo, hi in zip(PARTS[:3], regressors.offsets[:-1], regressors.offsets[1:])}


class _Regressors:
    """shared_columns' matrix, made for any run of corner rows: the model error streams over the
    views instead of holding the (N, 2, 42) matrix and its projection (~180 MB each at 270k corners)."""

    def __init__(self, camera: Camera, T_cam_board: npt.ArrayLike, views: Sequence[View], corners: CornerResiduals,
                 board_cols: int, image_size_px: Sequence[int]) -> None:
        self.camera, self.image_size_px = camera, image_size_px
        # where the calibrated camera puts each corner (the observed pixel would carry the residual
        # into the regressors, and a linear term would then fit the noise itself)
        self.uv = corners.observed_px - corners.residual_px
        self.n = len(self.uv)
        self.points_cam_m, self.view_index = corners.points_cam_m, corners.view_index
        self.R = np.asarray(T_cam_board, dtype=float)[:, :3, :3]
        board_pts = np.concatenate([np.asarray(v.object_points_m, dtype=float) for v in views])
        self.phi = board_basis(board_pts, BOARD_DEGREE)                               # (N, q), over all points
        self.colour = 2.0 * square_colour_class(corners.corner_id, board_cols) - 1.0  # +-1
        p, q = (IMAGE_DEGREE + 1) * (IMAGE_DEGREE + 2) // 2, self.phi.shape[1]
        self.offsets = np.cumsum([0, 2 * p, 3 * q, 4])

    def rows(self, lo: int, hi: int) -> np.ndarray:
        """(hi - lo, 2, k) regressors of corners lo..hi-1."""
        n = hi - lo
        basis = image_basis(self.uv[lo:hi], self.image_size_px)
        p = basis.shape[1]
        X = np.zeros((n, 2, self.offsets[-1]))
        X[:, 0, :p], X[:, 1, p:2 * p] = basis, basis
        _, _, J_point = self.camera.project_with_jacobians(self.points_cam_m[lo:hi])
        # d(pixel)/d(board point) = J_point R_v: (n, 2, 3)
        J_board = J_point @ self.R[self.view_index[lo:hi]]
        a, b = self.offsets[1], self.offsets[2]
        X[:, :, a:b] = (J_board[:, :, :, None] * self.phi[lo:hi, None, None, :]).reshape(n, 2, -1)
        c = self.colour[lo:hi]
        X[:, 0, b], X[:, 1, b + 1] = c, c
        X[:, :, b + 2:] = c[:, None, None] * J_board[:, :, :2]
        return X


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

    def to_dict(self) -> dict[str, Any]:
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


def model_error(calibration: CalibrationResult, views: Sequence[View], corners: CornerResiduals, board_cols: int,
                image_size_px: Sequence[int], degree: int = DEFAULT_DEGREE,
                state: CalibrationState | None = None, systematic: SystematicBasis | None = None) -> ModelError:
    """The decomposition of the module docstring. calibration: the CalibrationResult whose residuals
    `corners` (CornerResiduals, views in order) are; views: as calibrated; systematic: these views'
    SystematicBasis at `degree`, when the caller has it."""
    state = state or CalibrationState(calibration)
    r = np.asarray(corners.residual_px, dtype=float)
    total = float(np.sum(r * r))
    regressors = _Regressors(calibration.camera, calibration.T_cam_board, views, corners, board_cols, image_size_px)
    names, offsets = list(PARTS[:3]), regressors.offsets
    # X' = (I - J (J^T J)^-1 J^T) X, never held whole: its Gram matrix and X'^T r from the views in
    # runs, then every part's fit in those terms (each basis vector a combination of X' columns)
    chunks = _view_runs(state, _CHUNK_CORNERS)
    z = state.absorbed_coefficients((lo, hi, regressors.rows(state.starts[lo], state.stop(hi - 1)))
                                    for lo, hi in chunks)
    k_all = offsets[-1]
    G, c = np.zeros((k_all, k_all)), np.zeros(k_all)
    for lo, hi in chunks:
        a, b = state.starts[lo], state.stop(hi - 1)
        Xp = (regressors.rows(a, b) - state.absorbed_rows(z, lo, hi)).reshape(-1, k_all)
        G += Xp.T @ Xp
        c += Xp.T @ r[a:b].ravel()
    # each part's share in turn (sequential sums of squares, the parts in PARTS' order): the part's
    # columns less what the parts before it span, so the shares add up to the joint fit's and each
    # is chi2 with its rank increment on pure noise. A pattern that two parts could both describe
    # goes to the earlier one: the camera model's field first, so the target is blamed (and R called
    # inflated) only for what the camera model cannot describe.
    coefs, dof, C_basis = {}, {}, np.zeros((k_all, 0))   # basis vectors = X' @ columns of C_basis
    for k, lo, hi in zip(names, offsets[:-1], offsets[1:]):
        P = np.eye(k_all)[:, lo:hi]
        P = P - C_basis @ (C_basis.T @ (G @ P))            # the part less the span so far
        # an orthonormal basis of the part's columns from its small Gram matrix; directions below
        # 1e-5 of the largest singular value drop
        w, E = np.linalg.eigh(P.T @ G @ P)
        keep = w > 1e-10 * max(w.max(initial=0.0), 1e-300)
        C_part = (P @ E[:, keep]) / np.sqrt(w[keep])
        coefs[k] = C_part @ (C_part.T @ c)                  # the part's field = X' @ coefs[k]
        dof[k] = int(C_part.shape[1])
        C_basis = np.concatenate([C_basis, C_part], axis=1)
    fields = {k: np.empty_like(r) for k in names}
    for lo, hi in chunks:
        a, b = state.starts[lo], state.stop(hi - 1)
        Xp = regressors.rows(a, b) - state.absorbed_rows(z, lo, hi)
        for k in names:
            fields[k][a:b] = Xp @ coefs[k]
    # the joint fit's coefficients (the colour offset and the board displacement), by least
    # squares within that orthonormal basis, X' = basis (basis^T X'): a (q x k) problem
    scale = np.sqrt(np.clip(np.diag(G), 0.0, None))
    keep = scale > 1e-9 * max(scale.max(), 1e-300)
    beta = np.zeros(k_all)
    coef = (C_basis.T @ G[:, keep]) / scale[keep]
    beta[keep] = np.linalg.lstsq(coef, C_basis.T @ c, rcond=1e-9)[0] / scale[keep]
    remainder = r - sum(fields.values())
    if systematic is None:
        systematic = SystematicBasis(calibration.camera, views, calibration.T_cam_board, degree,
                                     pose_jacobian=None if calibration.jacobians is None else calibration.jacobians[2])
    split = systematic.split(remainder)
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
    disp = regressors.phi @ beta[board_a:board_b].reshape(3, -1).T                    # (N, 3) m
    return ModelError(shares=shares, dof=dof, colour_offset_px=[2.0 * beta[a], 2.0 * beta[a + 1]],
                      board_displacement_mm=float(1e3 * np.max(np.linalg.norm(disp, axis=1))) if len(disp) else 0.0,
                      fields_px=fields, noise_sigma_px=math.sqrt(sigma2) if sigma2 > 0 else 0.0)
