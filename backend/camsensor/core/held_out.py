"""Judge images a calibration was not fitted to against its camera, its covariance and R(range).

For each image the board pose is fitted with the camera held (pose_fit.py); its residuals are
then r = (I - H)(e + J delta): the corner noise e ~ N(0, R(range)), the calibration's own error
delta ~ N(0, Sigma) seen through the intrinsics Jacobian J, and the pose fit's projector.
Whitened by R^-1/2 and projected onto the complement of the (whitened) pose columns B_w, every
pose fit gives the same vector (the pose's share drops out exactly):

    r' = P_w R^-1/2 r = P_w (eps + J_w delta),   P_w = I - B_w (B_w^T B_w)^-1 B_w^T,

so Cov(r') = P_w + G Sigma G^T with G = P_w J_w, and by Woodbury on the range of P_w,
Cov(r')^+ y = y - G Sigma (I + G^T G Sigma)^-1 G^T y. Per image:

* image chi2 = r'^T Cov(r')^+ r' ~ chi2(2n - 6) if R and Sigma are right (its ratio to the dof
  is 1; > 1: the corners err more than R and the calibration's error explain);
* smooth chi2: the generalised least-squares fit of a smooth field (a degree-3 polynomial in
  board coordinates, u and v, as systematic.py) to r', ~ chi2(q) with q its rank after the pose:
  errors correlated within the image show here, even where R was fitted to include them
  (then the image chi2 alone sees nothing: the mean of a quadratic form only sees variances);
* per corner, NIS_i = r_std,i^T R_i^-1 r_std,i (r_std = r / sqrt(1 - h), as a filter would
  see it) and its expected value under the same model, which is not 2: the calibration's error
  adds E = [(I-H) J Sigma J^T (I-H)]_ii / ((1 - h) sigma^2) per axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .camera import Camera
from .pose_fit import PoseFits, fit_poses, orthonormal_columns
from .residuals import corner_range_m
from .systematic import DEFAULT_DEGREE, _degree_for, board_basis
from .special import chdtrc

if TYPE_CHECKING:
    from .range_model import RangeModel

__all__ = ["CHI2_2_95", "HeldOut", "chi2_sf", "chi2_sf_each", "coverage_expected", "judge_images"]

CHI2_2_95 = 5.991464547107979   # chi2.ppf(0.95, 2) = -2 ln 0.05


@dataclass
class HeldOut:
    """Per corner (N rows, the images in order) and per image (M rows)."""
    fits: PoseFits | None           # None once selected or stacked
    nis: np.ndarray               # (N,) with R alone
    nis_expected: np.ndarray      # (N,) E[NIS] with the calibration's own error
    image_chi2: np.ndarray        # (M,)
    image_dof: np.ndarray         # (M,) 2n - 6
    smooth_chi2: np.ndarray       # (M,)
    smooth_dof: np.ndarray        # (M,)
    image_of_corner: np.ndarray   # (N,)

    def select(self, images: np.ndarray) -> HeldOut:
        """The rows of these images (indices into M), in their order."""
        images = np.asarray(images, dtype=int)
        # each image's corners are one run (image_of_corner does not decrease)
        bounds = np.searchsorted(self.image_of_corner, np.arange(len(self.image_chi2) + 1))
        runs = [np.arange(int(bounds[i]), int(bounds[i + 1])) for i in images]
        corners = np.concatenate(runs) if runs else np.zeros(0, dtype=int)
        return HeldOut(None, self.nis[corners], self.nis_expected[corners], self.image_chi2[images],
                       self.image_dof[images], self.smooth_chi2[images], self.smooth_dof[images],
                       np.repeat(np.arange(len(images)), [len(r) for r in runs]))


def judge_images(camera: Camera, params_cov: np.ndarray, points_board_m: list[np.ndarray],
                 observed_px: list[np.ndarray], T_start: list[np.ndarray], range_model: RangeModel,
                 range_kind: str = "euclidean", degree: int = DEFAULT_DEGREE) -> HeldOut:
    """Fit each image's pose with `camera` held and judge its residuals (the module docstring).

    params_cov: (P, P) covariance of the camera's parameters (Camera.param_names; the fold's or the
    stored model's); points_board_m, observed_px: per image (n, 3) and (n, 2); T_start: a 4x4
    starting pose per image; range_model: R(range) (RangeModel)."""
    fits = fit_poses(camera, points_board_m, observed_px, T_start)
    sizes = np.array([len(p) for p in points_board_m])
    starts = np.concatenate([[0], np.cumsum(sizes)])
    Sigma = np.asarray(params_cov, dtype=float)
    range_m = corner_range_m(fits.points_cam_m, range_kind)
    R_diag = np.repeat(range_model.sigma_px(range_m)[:, None] ** 2, 2, axis=1)        # (N, 2) px^2
    r_std = fits.standardized_px()
    nis = np.sum(r_std ** 2 / R_diag, axis=1)
    M = len(sizes)
    out = {k: np.zeros(M) for k in ("image_chi2", "image_dof", "smooth_chi2", "smooth_dof")}
    nis_expected = np.zeros(len(nis))
    for d in np.unique([_degree_for(int(n), degree) for n in sizes]):
        idx = np.flatnonzero(np.array([_degree_for(int(n), degree) for n in sizes]) == d)
        part = _judge_batch(Sigma, [points_board_m[i] for i in idx], fits, idx, starts, R_diag, int(d))
        for k in out:
            out[k][idx] = part[k]
        for j, i in enumerate(idx):
            nis_expected[starts[i]:starts[i + 1]] = part["nis_expected"][j, :sizes[i]]
    return HeldOut(fits, nis, nis_expected, image_of_corner=np.repeat(np.arange(M), sizes), **out)


def _judge_batch(Sigma: np.ndarray, obj_list: list[np.ndarray], fits: PoseFits, idx: np.ndarray, starts: np.ndarray,
                 R_diag: np.ndarray, degree: int) -> dict[str, Any]:
    """The image statistics of images idx, padded to their largest corner count (zero rows
    change none of the products)."""
    sizes = np.array([len(o) for o in obj_list])
    G_, L = len(idx), int(sizes.max())
    valid = np.arange(L)[None, :] < sizes[:, None]                                      # (G, L)
    rows = np.where(valid, starts[idx, None] + np.arange(L)[None, :], starts[idx, None])
    w = valid[:, :, None].astype(float)                                                 # (G, L, 1)
    obj = np.empty((G_, L, 3))
    for g, o in enumerate(obj_list):
        obj[g, :len(o)], obj[g, len(o):] = o, o[0]
    assert fits.pose_jacobian is not None and fits.intrinsics_jacobian is not None   # fit_poses fills them
    B, J = fits.pose_jacobian[idx, :L], fits.intrinsics_jacobian[idx, :L]               # (G, L, 2, 6 | P)
    s = np.sqrt(R_diag[rows]) * w + (1.0 - w)                                           # sigma per row, 1 on pads
    r = fits.residual_px[rows] * w                                                      # (G, L, 2)

    def flat(X: np.ndarray) -> np.ndarray:
        return X.reshape(G_, 2 * L, -1)

    Bw, Jw, rw = flat(B * w[..., None] / s[..., None]), flat(J * w[..., None] / s[..., None]), flat((r / s)[..., None])
    Q = orthonormal_columns(Bw)                                                         # (G, 2L, 6)

    def perp(X: np.ndarray) -> np.ndarray:
        P_X: np.ndarray = X - Q @ (np.transpose(Q, (0, 2, 1)) @ X)
        return P_X

    Gm = perp(Jw)                                                                       # (G, 2L, P)
    GtG = np.transpose(Gm, (0, 2, 1)) @ Gm
    core = Sigma @ np.linalg.inv(np.eye(Sigma.shape[0]) + GtG @ Sigma)   # Sigma (I + G^T G Sigma)^-1

    def cov_pinv(Y: np.ndarray) -> np.ndarray:   # Cov(r')^+ Y for Y in the range of P_w
        K_Y: np.ndarray = Y - Gm @ (core @ (np.transpose(Gm, (0, 2, 1)) @ Y))
        return K_Y

    r_p = perp(rw)
    k_r = cov_pinv(r_p)
    image_chi2 = np.sum(r_p * k_r, axis=(1, 2))
    out = {"image_chi2": image_chi2, "image_dof": 2.0 * sizes - 6.0}
    if degree >= 0:
        basis = board_basis(obj, degree) * w                                            # (G, L, p)
        p = basis.shape[2]
        X = np.zeros((G_, L, 2, 2 * p))
        X[:, :, 0, :p], X[:, :, 1, p:] = basis, basis
        X_p = perp(flat(X / s[..., None]))
        k_X = cov_pinv(X_p)
        A = np.transpose(X_p, (0, 2, 1)) @ k_X                                          # X'^T Cov^+ X'
        b = np.transpose(X_p, (0, 2, 1)) @ k_r                                          # X'^T Cov^+ r'
        # per image b^T A^+ b and rank A from one batched eigendecomposition of the symmetric A
        lam, E = np.linalg.eigh(A)
        keep = lam > 1e-9 * np.maximum(lam.max(axis=1, keepdims=True), 1e-300)
        proj = np.transpose(E, (0, 2, 1)) @ b                                            # (G, 2p, 1)
        out["smooth_chi2"] = np.sum(np.where(keep, proj[:, :, 0] ** 2 / np.where(keep, lam, 1.0), 0.0), axis=1)
        out["smooth_dof"] = keep.sum(axis=1).astype(float)
    else:
        out["smooth_chi2"], out["smooth_dof"] = np.zeros(G_), np.zeros(G_)
    # E[NIS] per corner under the same model, with the pose fit the one done (OLS, unweighted):
    # Cov(r) = (I - H)(R + J Sigma J^T)(I - H), H = Q0 Q0^T from the unweighted pose columns
    Q0 = orthonormal_columns(flat(B * w[..., None]))
    h = np.sum(Q0 * Q0, axis=2)                                                         # (G, 2L)
    Rf = flat((s * s * w)[..., None])[..., 0]                                           # (G, 2L) sigma^2
    M6 = np.transpose(Q0 * Rf[..., None], (0, 2, 1)) @ Q0
    noise = Rf * (1.0 - 2.0 * h) + np.sum((Q0 @ M6) * Q0, axis=2)
    JI = flat(J * w[..., None])
    JI = JI - Q0 @ (np.transpose(Q0, (0, 2, 1)) @ JI)                                   # (I - H) J
    calib = np.sum((JI @ Sigma) * JI, axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.where(np.repeat(valid, 2, axis=1), (noise + calib) / (np.clip(1.0 - h, 1e-6, None) * np.where(Rf > 0, Rf, 1.0)),
                     0.0)
    out["nis_expected"] = e.reshape(G_, L, 2).sum(axis=2)
    return out


def coverage_expected(nis_expected: np.ndarray) -> np.ndarray:
    """P(NIS <= 5.991) per corner when E[NIS] = nis_expected, taking the two axes alike
    (NIS / (E/2) ~ chi2_2): 1 - exp(-5.991 / E). 0.95 at E = 2."""
    coverage: np.ndarray = 1.0 - np.exp(-CHI2_2_95 / np.maximum(np.asarray(nis_expected, dtype=float), 1e-12))
    return coverage


def chi2_sf(x: float, dof: float) -> float:
    """P(chi2_dof > x)."""
    return float(chdtrc(dof, x)) if dof > 0 else 1.0


def chi2_sf_each(x: np.ndarray, dof: np.ndarray) -> np.ndarray:
    """chi2_sf of each pair, in one call."""
    x, dof = np.asarray(x, dtype=float), np.asarray(dof, dtype=float)
    return np.where(dof > 0, chdtrc(np.where(dof > 0, dof, 1.0), x), 1.0)
