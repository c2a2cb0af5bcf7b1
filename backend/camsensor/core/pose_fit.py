"""Board poses with the intrinsics held: the pose Jacobian, a Levenberg-Marquardt pose fit, its hat matrix.

The pose convention is calibration.py's: T_cam_board <- (exp(dw) R, t + dt), a left
(camera-frame) rotation increment, so d(R X)/d(dw) = -[R X]x. Residuals here are
observed - projected (residuals.py's sign).

`fit_poses` fits many views at once: each view is its own 6-parameter problem (its own
damping, acceptance and stopping), but every iteration projects all views still running in
one call and solves their 6x6 systems as one batch, so the cost is one set of numpy calls per
iteration (2-4 for Gauss-Newton from a good start), not per view. `fit_pose` is one view.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .camera import Camera

__all__ = [
    "PoseFit", "PoseFits", "cross_rows", "fit_pose", "fit_poses", "hat_diagonal", "hat_diagonals",
    "orthonormal_columns", "pose_jacobian", "pose_jacobians",
]

_MAX_ITERATIONS = 50
_STEP_TOL = 1e-12


def cross_rows(p: np.ndarray, J: np.ndarray) -> np.ndarray:
    """p x J_k for each row k: p (..., 3), J (..., K, 3) -> (..., K, 3) (np.cross without its overhead)."""
    px, py, pz = p[..., None, 0], p[..., None, 1], p[..., None, 2]
    jx, jy, jz = J[..., 0], J[..., 1], J[..., 2]
    return np.stack([py * jz - pz * jy, pz * jx - px * jz, px * jy - py * jx], axis=-1)


def pose_jacobian(camera: Camera, T_cam_board: np.ndarray, points_board_m: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """-> projected pixels (N, 2) and d(projected)/d(dw, dt) (N, 2, 6) at the pose."""
    T = np.asarray(T_cam_board, dtype=float)
    rotated = points_board_m @ T[:3, :3].T
    uv, _, J_point = camera.project_with_jacobians(rotated + T[:3, 3])
    # d(R X)/d(dw) = -[R X]x, and row @ (-[w]x) = w x row (as calibration.py)
    return uv, np.concatenate([cross_rows(rotated, J_point), J_point], axis=2)


def pose_jacobians(camera: Camera, R: np.ndarray, t: np.ndarray, points_board_m: np.ndarray,
                   with_intrinsics: bool = False) -> tuple[np.ndarray, ...]:
    """Batched pose_jacobian: R (V, 3, 3), t (V, 3), points (V, L, 3) -> uv (V, L, 2),
    d(projected)/d(dw, dt) (V, L, 2, 6) and the camera-frame points (V, L, 3); one projection.
    with_intrinsics: also d(projected)/d(camera parameters) (V, L, 2, P), which that projection
    gives as well."""
    V, L = points_board_m.shape[:2]
    rotated = points_board_m @ np.transpose(R, (0, 2, 1))
    cam = rotated + t[:, None, :]
    uv, J_params, J_point = camera.project_with_jacobians(cam.reshape(-1, 3))
    rotated = rotated.reshape(-1, 3)
    B = np.concatenate([cross_rows(rotated, J_point), J_point], axis=2)
    out = uv.reshape(V, L, 2), B.reshape(V, L, 2, 6), cam
    return (*out, J_params.reshape(V, L, 2, -1)) if with_intrinsics else out


def _exp_so3(w: np.ndarray) -> np.ndarray:
    """(V, 3) rotation vectors -> (V, 3, 3) (Rodrigues; second-order series below 1e-8 rad)."""
    angle = np.linalg.norm(w, axis=1)
    small = angle < 1e-8
    a = np.where(small, 1.0, angle)
    s = np.where(small, 1.0, np.sin(a) / a)
    c = np.where(small, 0.5, (1.0 - np.cos(a)) / (a * a))
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    return np.eye(3) + s[:, None, None] * K + c[:, None, None] * (K @ K)


def orthonormal_columns(B: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the column space of each (..., m, k) B (m >= k, full column rank):
    B R^-1 with R from a Householder QR (numpy forms no Q: ~2x faster batched). Orthonormal to
    ~eps cond(B) (~1e-13 for pose Jacobians); a rank-deficient B falls back to the QR's own Q."""
    Bs = B / np.maximum(np.sqrt(np.einsum("...ij,...ij->...j", B, B)), 1e-300)[..., None, :]   # unit columns
    R = np.linalg.qr(Bs, mode="r")
    try:
        Q = Bs @ np.linalg.inv(R)
    except np.linalg.LinAlgError:
        return np.linalg.qr(B)[0]
    if not np.all(np.isfinite(Q)):
        return np.linalg.qr(B)[0]
    basis: np.ndarray = Q
    return basis


def hat_diagonal(B: np.ndarray) -> np.ndarray:
    """(N, 2) diagonal of the pose fit's hat matrix B (B^T B)^-1 B^T, B the (N, 2, 6) Jacobian."""
    Q = np.linalg.qr(B.reshape(-1, B.shape[2]))[0]
    h: np.ndarray = np.sum(Q * Q, axis=1).reshape(B.shape[0], 2)
    return h


def hat_diagonals(B: np.ndarray) -> np.ndarray:
    """Batched hat_diagonal: B (V, L, 2, 6) (zero rows for absent corners) -> (V, L, 2)."""
    V, L = B.shape[:2]
    Q = orthonormal_columns(B.reshape(V, 2 * L, 6))
    h: np.ndarray = np.sum(Q * Q, axis=2).reshape(V, L, 2)
    return h


@dataclass
class PoseFit:
    T_cam_board: np.ndarray      # 4x4
    residual_px: np.ndarray      # (N, 2) observed - projected
    leverage: np.ndarray         # (N, 2) hat-matrix diagonal of the pose fit (sums to 6)
    points_cam_m: np.ndarray     # (N, 3)
    iterations: int
    converged: bool

    def standardized_px(self) -> np.ndarray:
        """Residuals over sqrt(1 - h): unbiased for the corner noise (the pose absorbs 6 dof)."""
        standardized: np.ndarray = self.residual_px / np.sqrt(np.clip(1.0 - self.leverage, 1e-6, None))
        return standardized


@dataclass
class PoseFits:
    """Several views' pose fits; per-corner arrays stacked over the views in order (N rows)."""
    T_cam_board: np.ndarray      # (V, 4, 4)
    residual_px: np.ndarray      # (N, 2)
    leverage: np.ndarray         # (N, 2)
    points_cam_m: np.ndarray     # (N, 3)
    iterations: np.ndarray       # (V,)
    converged: np.ndarray        # (V,) bool
    # at the fitted poses, padded to the largest view (zero rows for absent corners): d r / d pose
    # (V, L, 2, 6) and d r / d camera parameters (V, L, 2, P), so that a caller does not project again
    pose_jacobian: np.ndarray | None = None
    intrinsics_jacobian: np.ndarray | None = None

    def standardized_px(self) -> np.ndarray:
        standardized: np.ndarray = self.residual_px / np.sqrt(np.clip(1.0 - self.leverage, 1e-6, None))
        return standardized


def fit_pose(camera: Camera, points_board_m: np.ndarray, observed_px: np.ndarray,
             T_init: np.ndarray) -> PoseFit:
    """Least-squares pose of a planar board with the camera held fixed (Levenberg-Marquardt).

    T_init: a starting pose (e.g. the pose a full calibration found for this image).
    """
    fits = fit_poses(camera, [points_board_m], [observed_px], [T_init])
    return PoseFit(fits.T_cam_board[0], fits.residual_px, fits.leverage, fits.points_cam_m,
                   int(fits.iterations[0]), bool(fits.converged[0]))


def fit_poses(camera: Camera, points_board_m: Sequence[np.ndarray], observed_px: Sequence[np.ndarray],
              T_init: npt.ArrayLike) -> PoseFits:
    """fit_pose for each view (lists of (N_v, 3) board points, (N_v, 2) pixels, 4x4 starts), batched.

    Each view runs fit_pose's own Levenberg-Marquardt (lambda from 1e-6, /10 on a success,
    x10 on a failure; done when a step is below 1e-12 relative, the cost falls by <= 1e-10
    relative, a rejected step could lower it by <= 1e-10 relative, or lambda passes 1e8), but the
    views still running are stepped together.
    """
    sizes = np.array([len(p) for p in points_board_m])
    V, L = len(sizes), int(sizes.max())
    valid = np.arange(L)[None, :] < sizes[:, None]                    # (V, L)
    pts = np.empty((V, L, 3))
    obs = np.empty((V, L, 2))
    for v, (p, o) in enumerate(zip(points_board_m, observed_px)):
        n = sizes[v]
        pts[v, :n], obs[v, :n] = p, o
        pts[v, n:], obs[v, n:] = p[0], o[0]        # padding: a real point, weighted 0 below
    w = valid[:, :, None].astype(float)
    T0 = np.asarray(T_init, dtype=float).reshape(V, 4, 4)
    R, t = T0[:, :3, :3].copy(), T0[:, :3, 3].copy()

    def evaluate(idx: np.ndarray, R_: np.ndarray, t_: np.ndarray
                 ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
        uv, B, cam, J = pose_jacobians(camera, R_, t_, pts[idx], with_intrinsics=True)
        r = (obs[idx] - uv) * w[idx]
        B = B * w[idx][:, :, :, None]
        return r, (B, J * w[idx][:, :, :, None]), cam, np.sum(r * r, axis=(1, 2))

    r, (B, J_params), cam, cost = evaluate(np.arange(V), R, t)
    lam = np.full(V, 1e-6)
    iterations = np.zeros(V, dtype=int)
    converged = np.zeros(V, dtype=bool)
    active = np.arange(V)
    for iteration in range(1, _MAX_ITERATIONS + 1):
        if active.size == 0:
            break
        iterations[active] = iteration
        J = B[active].reshape(active.size, 2 * L, 6)
        Jt = np.transpose(J, (0, 2, 1))
        A = Jt @ J
        g = (Jt @ r[active].reshape(active.size, 2 * L, 1))[:, :, 0]
        diag = np.einsum("vii->vi", A)
        step = np.linalg.solve(A + (lam[active] [:, None] * diag)[:, :, None] * np.eye(6), g[:, :, None])[:, :, 0]
        R_new = _exp_so3(step[:, :3]) @ R[active]
        t_new = t[active] + step[:, 3:]
        with np.errstate(invalid="ignore", over="ignore"):
            r_new, (B_new, J_new), cam_new, cost_new = evaluate(active, R_new, t_new)
        ok = np.isfinite(cost_new) & (cost_new <= cost[active])
        acc, rej = active[ok], active[~ok]
        small = np.linalg.norm(step[ok], axis=1) < _STEP_TOL * (1.0 + np.linalg.norm(t[acc], axis=1))
        done_acc = small | (cost[acc] - cost_new[ok] <= 1e-10 * np.maximum(cost[acc], 1e-300))
        # a rejected step the quadratic model says could lower the cost by no more than that
        # same 1e-10: at the optimum to rounding (else lambda climbs x10 per round to 1e8:
        # up to 15 more rounds). The model's decrease of sum r^2 is step . (g + lam D step).
        s_rej = step[~ok]
        predicted = np.sum(s_rej * (g[~ok] + lam[rej][:, None] * diag[~ok] * s_rej), axis=1)
        done_rej = np.isfinite(cost_new[~ok]) & (predicted <= 1e-10 * cost[rej])
        R[acc], t[acc], r[acc], B[acc], cam[acc], cost[acc] = R_new[ok], t_new[ok], r_new[ok], B_new[ok], \
            cam_new[ok], cost_new[ok]
        J_params[acc] = J_new[ok]
        lam[acc] = np.maximum(lam[acc] / 10, 1e-12)
        lam[rej] *= 10
        done_rej |= lam[rej] > 1e8                  # no step lowers the cost: at the optimum to rounding
        converged[acc[done_acc]] = True
        converged[rej[done_rej]] = True
        active = np.concatenate([acc[~done_acc], rej[~done_rej]])
        active.sort()
    T = np.zeros((V, 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = R, t, 1.0
    points_cam_m = pts @ np.transpose(R, (0, 2, 1)) + t[:, None, :]
    h = hat_diagonals(B)
    return PoseFits(T, r[valid], h[valid], points_cam_m[valid], iterations, converged, B, J_params)
