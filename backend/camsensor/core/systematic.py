"""Systematic vs random residuals: how much of what looks like noise is a smooth model error.

A bent or warped board, a camera model too poor for the lens, or a focus gradient leaves
residuals that vary smoothly over the board. Per image, a low-order polynomial field in
board coordinates (total degree `degree`, for u and v separately) is fitted to the
residuals; what it explains beyond what it would explain on pure noise is systematic.

The dof accounting. The calibration's pose fit has already removed from each image's
residual vector r (2n values) the part its 6 pose columns B can explain; a polynomial
field overlaps that space (a shift is a translation, a linear field nearly a rotation).
So the field is fitted in the part of its span the pose cannot absorb, X' = (I - P_B) X,
with q = rank(X') <= 2p dof. With pure noise of variance sigma_i^2, r = (I - H) e and
(I - H - P_X') is a projector (P_X' lies inside the residual space), so per corner and axis

    total_i  = r_i^2 / (1 - h_i)                     (h: the image's pose-fit leverage)
    random_i = (r_i - f_i)^2 / (1 - h_i - p_i)       (f: the fitted field, p: diag of P_X')

are both unbiased for sigma_i^2. systematic_fraction = 1 - sum(random) / sum(total) over an
image or a group: ~0 on pure noise (an adjusted R^2), the share of the residual variance
that is model error otherwise. random_sigma_px = sqrt(mean(random)) per axis.

The intrinsics' share of each image's residual dof (~n_intrinsics / n_images, ~1% of 2n) is
left out of both sums alike: h and X' use the image's own pose columns only, so that
(I - P_B) and (I - P_B - P_X') are exact projectors and no denominator can reach 0.
`leverage` is accepted for the interface and not used.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .pose_fit import pose_jacobians

if TYPE_CHECKING:
    from .calibration import View

__all__ = [
    "DEFAULT_DEGREE", "SYSTEMATIC_THRESHOLD", "SystematicBasis", "SystematicSplit", "board_basis",
    "systematic_split",
]

DEFAULT_DEGREE = 3
_BATCH_VIEWS = 256   # views per batched QR and SVD
_MIN_FREE = 0.05   # 1 - leverage below this: a corner the fits pin down; do not blow its residual up
# Above this share of the residual variance being systematic, R estimated from the residuals
# is inflated by more than 1/sqrt(1 - 0.3) = 1.20 in sigma (20%), and the "noise" is
# correlated over the board, which R = diag(sigma^2) cannot describe.
SYSTEMATIC_THRESHOLD = 0.3


def board_basis(xy_board_m: np.ndarray, degree: int) -> np.ndarray:
    """(n, p) monomials x^i y^j, i + j <= degree, of board coordinates scaled to [-1, 1]
    (also batched: (..., n, >= 2) -> (..., n, p), each set scaled over its own n points)."""
    xy = np.asarray(xy_board_m, dtype=float)[..., :2]
    lo, hi = xy.min(axis=-2, keepdims=True), xy.max(axis=-2, keepdims=True)
    half = np.where(hi > lo, (hi - lo) / 2, 1.0)
    s = (xy - (lo + hi) / 2) / half
    cols = [s[..., 0] ** i * s[..., 1] ** (d - i) for d in range(degree + 1) for i in range(d + 1)]
    return np.stack(cols, axis=-1)


def _degree_for(n_corners: int, degree: int) -> int:
    """The largest degree <= `degree` whose 2p field dof leave >= 2/3 of the image's dof to noise."""
    for d in range(degree, -1, -1):
        p = (d + 1) * (d + 2) // 2
        if 3 * 2 * p <= 2 * n_corners - 6:
            return d
    return -1


@dataclass
class SystematicSplit:
    """Per corner (N rows, views in order, as CornerResiduals)."""
    field_px: np.ndarray       # (N, 2) the fitted smooth field
    total_px2: np.ndarray      # (N, 2) r^2 / (1 - h)
    random_px2: np.ndarray     # (N, 2) (r - f)^2 / (1 - h - p)
    degree: np.ndarray         # (V,) degree used per image (-1: too few corners, no field)
    field_dof: np.ndarray      # (V,) q = rank of the field after the pose

    def fraction(self, index: np.ndarray | slice | None = None) -> float:
        """Systematic share of the residual variance over the corners `index` (all when None)."""
        t = self.total_px2 if index is None else self.total_px2[index]
        r = self.random_px2 if index is None else self.random_px2[index]
        total = float(np.sum(t))
        return 1.0 - float(np.sum(r)) / total if total > 0 else 0.0

    def random_sigma_px(self, index: np.ndarray | slice | None = None) -> list[float]:
        r = self.random_px2 if index is None else self.random_px2[index]
        sigma_px: list[float] = np.sqrt(np.mean(r, axis=0)).tolist()
        return sigma_px


def systematic_split(camera: Camera, views: Sequence[View], T_cam_board: npt.ArrayLike, residual_px: np.ndarray,
                     leverage: np.ndarray | None,
                     degree: int = DEFAULT_DEGREE, pose_jacobian: np.ndarray | None = None) -> SystematicSplit:
    """Fit the smooth field per image. views: calibration.View list; residual_px (N, 2) observed -
    reprojected over the views in order; leverage (N, 2) the calibration's hat diagonal (None: pose only);
    pose_jacobian: (N, 2, 6) d(pixel)/d(pose) at these poses, e.g. the calibration's own (its
    `jacobians[2]`), which saves projecting every corner again; None computes it."""
    return SystematicBasis(camera, views, T_cam_board, degree, pose_jacobian).split(residual_px)


class SystematicBasis:
    """The per-image geometry of systematic_split, which does not depend on the residuals: each
    image's pose-fit leverage and an orthonormal basis of its field after the pose. Built once, it
    splits any residuals of the same views (the analysis splits its residuals, and model_error.py
    what the shared fields leave of them)."""

    def __init__(self, camera: Camera, views: Sequence[View], T_cam_board: npt.ArrayLike,
                 degree: int = DEFAULT_DEGREE, pose_jacobian: np.ndarray | None = None) -> None:
        sizes = np.array([len(v.ids) for v in views])
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.n_corners = int(sizes.sum())
        self.degrees = np.array([_degree_for(int(n), degree) for n in sizes])
        self.dofs = np.zeros(len(views), dtype=int)
        self.h = np.zeros((self.n_corners, 2))
        self.p_diag = np.zeros((self.n_corners, 2))
        self.batches = []   # (rows (G, L), valid (G, L), U (G, 2L, 2p)) per field degree
        T = np.asarray(T_cam_board, dtype=float).reshape(len(views), 4, 4)
        # the views of one field degree in batches of up to _BATCH_VIEWS (the QR's and SVD's
        # workspace stays small), each padded to its largest corner count with zero rows (which
        # change neither a QR's column space nor an SVD's non-zero part)
        batches = [(d, idx[i:i + _BATCH_VIEWS]) for d in np.unique(self.degrees)
                   for idx in [np.flatnonzero(self.degrees == d)] for i in range(0, idx.size, _BATCH_VIEWS)]
        for d, idx in batches:
            L = int(sizes[idx].max())
            valid = np.arange(L)[None, :] < sizes[idx, None]                     # (G, L)
            rows = np.where(valid, starts[idx, None] + np.arange(L)[None, :], starts[idx, None])  # pad: a real corner
            obj = _stack_points(views, idx, L, sizes)
            w = valid[:, :, None].astype(float)
            if pose_jacobian is None:
                _, B, _ = pose_jacobians(camera, T[idx, :3, :3], T[idx, :3, 3], obj)
            else:
                B = pose_jacobian[rows]
            B = (B * w[:, :, :, None]).reshape(len(idx), 2 * L, 6)
            Q = np.linalg.qr(B)[0]   # (G, 2L, 6); Householder's Q: the field is sensitive to Q's orthogonality
            self.h[rows[valid]] = np.sum(Q * Q, axis=2).reshape(len(idx), L, 2)[valid]
            if d < 0:
                continue
            basis = board_basis(obj, int(d)) * w                                  # (G, L, p)
            p = basis.shape[2]
            X = np.zeros((len(idx), L, 2, 2 * p))        # rows interleaved (u0, v0, u1, v1, ...) like B
            X[:, :, 0, :p], X[:, :, 1, p:] = basis, basis
            X = X.reshape(len(idx), 2 * L, 2 * p)
            Xp = X - Q @ (np.transpose(Q, (0, 2, 1)) @ X)
            U, sv, _ = np.linalg.svd(Xp, full_matrices=False)
            keep = sv > sv[:, :1] * 1e-9
            U = U * keep[:, None, :]
            self.dofs[idx] = keep.sum(axis=1)
            self.p_diag[rows[valid]] = np.sum(U * U, axis=2).reshape(len(idx), L, 2)[valid]
            self.batches.append((rows, valid, U))

    def split(self, residual_px: np.ndarray) -> SystematicSplit:
        """The smooth field of these residuals (N, 2) and the totals of the module docstring."""
        residual_px = np.asarray(residual_px, dtype=float)
        field = np.zeros_like(residual_px)
        for rows, valid, U in self.batches:
            r = (residual_px[rows] * valid[:, :, None]).reshape(len(rows), -1, 1)
            f = (U @ (np.transpose(U, (0, 2, 1)) @ r)).reshape(len(rows), -1, 2)
            field[rows[valid]] = f[valid]
        total = residual_px ** 2 / np.clip(1.0 - self.h, _MIN_FREE, None)
        random = (residual_px - field) ** 2 / np.clip(1.0 - self.h - self.p_diag, _MIN_FREE, None)
        return SystematicSplit(field, total, random, self.degrees, self.dofs.copy())


def _stack_points(views: Sequence[View], idx: np.ndarray, L: int, sizes: np.ndarray) -> np.ndarray:
    """(G, L, 3) board points of views idx, each padded with copies of its first point."""
    out = np.empty((len(idx), L, 3))
    for g, i in enumerate(idx):
        p = np.asarray(views[i].object_points_m, dtype=float)
        out[g, :sizes[i]] = p
        out[g, sizes[i]:] = p[0]
    return out
