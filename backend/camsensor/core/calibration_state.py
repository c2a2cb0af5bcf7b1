"""The calibration's whole state at its optimum, as one least-squares problem to solve with.

The state is the free intrinsics theta (with the board warp's 2 parameters when it is
estimated) and one pose per view; J^T J is block-arrow,

    J^T J = [[U, W], [W^T, diag(V_v)]],   U (n, n), W_v (n, 6), V_v (6, 6),

so solves eliminate the poses with the Schur complement S = U - sum_v W_v V_v^-1 W_v^T
(calibration.py's solver does the same). Built from the residuals and Jacobians a calibration
returns (`CalibrationResult.jacobians`), nothing is projected again. Used for:

* the variance of any function q of the state, sigma0^2 g^T (J^T J)^-1 g for its gradient
  g = dq/d(state) (projection_uncertainty.py): with y = g_theta - sum_v W_v V_v^-1 g_v,
  g^T (J^T J)^-1 g = y^T S^-1 y + sum_v g_v^T V_v^-1 g_v;
* the part of a residual pattern the calibration cannot absorb, (I - J (J^T J)^-1 J^T) X
  (model_error.py);
* the image-clustered covariance of the intrinsics (the told precision, `image_clustered_cov`).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Protocol

import numpy as np

__all__ = ["CalibrationState"]


class _Calibrated(Protocol):
    """What CalibrationState reads of a calibration (calibration.CalibrationResult)."""

    @property
    def jacobians(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None: ...
    @property
    def corners_per_view(self) -> np.ndarray | None: ...
    @property
    def sigma0_px(self) -> float: ...
    @property
    def intrinsics_basis(self) -> np.ndarray | None: ...


class CalibrationState:
    """J^T J of a CalibrationResult, factored for solves (see the module docstring)."""

    def __init__(self, calibration: _Calibrated) -> None:
        if calibration.jacobians is None or calibration.corners_per_view is None:
            raise ValueError("the calibration carries no Jacobians to propagate its uncertainty with")
        r, A, B = (np.asarray(a, dtype=float) for a in calibration.jacobians)
        self.residual_px, self.A, self.B = r, A, B
        self.sizes = np.asarray(calibration.corners_per_view, dtype=int)
        self.starts = np.concatenate([[0], np.cumsum(self.sizes)[:-1]])
        self.view_of_corner = np.repeat(np.arange(len(self.sizes)), self.sizes)
        self.sigma0_px = float(calibration.sigma0_px)
        self.basis = np.asarray(calibration.intrinsics_basis, dtype=float)   # (P, n_intrinsics)
        self.n = A.shape[2]
        self.U_v = self._per_view_gram(A, A)                                  # (V, n, n)
        self.W = self._per_view_gram(A, B)                                    # (V, n, 6)
        self.V = self._per_view_gram(B, B)                                    # (V, 6, 6)
        self.V_inv = np.linalg.inv(self.V)
        # each view's share of the Schur complement, S = sum_v S_v
        self.S_v = self.U_v - self.W @ self.V_inv @ np.transpose(self.W, (0, 2, 1))
        self.S_inv = _scaled_inverse(self.S_v.sum(axis=0))

    @property
    def n_views(self) -> int:
        return len(self.sizes)

    def _per_view(self, per_corner: np.ndarray) -> np.ndarray:
        return np.add.reduceat(per_corner, self.starts, axis=0)

    def _by_size(self) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
        """(views, their corner rows (flat)) for each corner count: the views of one count are one batch."""
        for size in np.unique(self.sizes):
            views = np.flatnonzero(self.sizes == size)
            yield size, views, (self.starts[views, None] + np.arange(size)[None, :]).ravel()

    def _per_view_gram(self, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """(V, a, b): sum over each view's corners and axes of P^T Q, P (N, 2, a), Q (N, 2, b)."""
        out = np.empty((self.n_views, P.shape[2], Q.shape[2]))
        for size, views, rows in self._by_size():
            p = P[rows].reshape(len(views), 2 * size, -1)
            q = Q[rows].reshape(len(views), 2 * size, -1)
            out[views] = np.transpose(p, (0, 2, 1)) @ q
        return out

    def _per_view_apply(self, P: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """(N, 2, k): each corner's P (N, 2, a) times its view's Z (V, a, k)."""
        out = np.empty((P.shape[0], 2, Z.shape[2]))
        for size, views, rows in self._by_size():
            p = P[rows].reshape(len(views), 2 * size, -1)
            out[rows] = (p @ Z[views]).reshape(-1, 2, Z.shape[2])
        return out

    def free_gradient(self, g_params: np.ndarray) -> np.ndarray:
        """(..., P) gradients over the camera parameters -> (..., n) over the free state columns
        (the fixed parameters drop out, a shared focal sums fx and fy, the warp columns are 0)."""
        g = np.asarray(g_params, dtype=float) @ self.basis
        pad = self.n - g.shape[-1]
        return np.concatenate([g, np.zeros(g.shape[:-1] + (pad,))], axis=-1) if pad else g

    def covariance(self, g_theta: np.ndarray, g_pose: np.ndarray) -> np.ndarray:
        """sigma0^2 g^T (J^T J)^-1 g for K-vectors q of the state: g_theta (..., K, n) over the free
        columns, g_pose (..., K, V, 6) over the poses -> (..., K, K)."""
        lead, K, V = g_pose.shape[:-3], g_pose.shape[-3], g_pose.shape[-2]
        # batched matrix products over the views (einsum's own loops were ~10x slower here)
        g = np.moveaxis(g_pose.reshape(-1, V, 6), 1, 0)                     # (V, M K, 6)
        h = g @ np.transpose(self.V_inv, (0, 2, 1))                         # V_v^-1 g_v, (V, M K, 6)
        y = g_theta.reshape(-1, self.n) - np.moveaxis(h, 0, 1).reshape(-1, V * 6) @ \
            np.transpose(self.W, (0, 2, 1)).reshape(V * 6, self.n)          # g_theta - sum_v W_v h_v
        y = y.reshape(-1, K, self.n)
        gf = np.moveaxis(g, 0, 1).reshape(-1, K, V * 6)
        hf = np.moveaxis(h, 0, 1).reshape(-1, K, V * 6)
        quad = y @ self.S_inv @ np.transpose(y, (0, 2, 1)) + gf @ np.transpose(hf, (0, 2, 1))
        cov: np.ndarray = (self.sigma0_px ** 2 * quad).reshape(*lead, K, K)
        return cov

    def mean_pose_covariance(self, g_theta: np.ndarray, J_point: np.ndarray, lever: np.ndarray,
                             t_views_m: np.ndarray | None) -> np.ndarray:
        """covariance() for gradients whose pose part is the same map of every view but for its
        translation: g_v = 1/V J (lever - [-[t_v]x, 0]) (t_views_m (V, 3) given) or g_v = 1/V J lever
        (None), with J (Q, 2, 3) and lever (Q, 3, 6) per query: a point fixed in the reference frame
        (projection_uncertainty.py). The sums over the views are taken once, so Q queries cost
        O(V + Q), not O(V Q). g_theta (Q, 2, n) -> (Q, 2, 2)."""
        V = self.n_views
        WK = self.W @ self.V_inv                                             # W_v V_v^-1, (V, n, 6)
        A1, K = WK.sum(axis=0), self.V_inv.sum(axis=0)                      # (n, 6), (6, 6)
        Lt = lever @ np.transpose(A1)                                        # (Q, 3, n)
        mid = lever @ K @ np.transpose(lever, (0, 2, 1))                     # (Q, 3, 3)
        if t_views_m is not None:
            T = _rotation_lever(np.asarray(t_views_m, dtype=float))          # [-[t_v]x, 0], (V, 3, 6)
            Tt = np.transpose(T, (0, 2, 1))
            A2 = (WK @ Tt).sum(axis=0)                                       # (n, 3)
            E = (self.V_inv @ Tt).sum(axis=0)                                # (6, 3)
            F = (T @ self.V_inv @ Tt).sum(axis=0)                            # (3, 3)
            Lt = Lt - A2.T
            LE = lever @ E
            mid = mid - LE - np.transpose(LE, (0, 2, 1)) + F
        y = g_theta - J_point @ Lt / V                                       # g_theta - sum_v W_v V_v^-1 g_v
        quad = y @ self.S_inv @ np.transpose(y, (0, 2, 1)) + J_point @ mid @ np.transpose(J_point, (0, 2, 1)) / V ** 2
        cov: np.ndarray = self.sigma0_px ** 2 * quad
        return cov

    def absorbed(self, X: np.ndarray) -> np.ndarray:
        """J (J^T J)^-1 J^T X: the part of residual patterns X (N, 2, k) the calibration's own
        parameters take up (so X - absorbed(X) is what is left in its residuals)."""
        z = self.absorbed_coefficients([(0, self.n_views, X)])
        return self.absorbed_rows(z, 0, self.n_views)

    def stop(self, v: int) -> int:
        """The row after view v's last corner."""
        return int(self.starts[v] + self.sizes[v])

    def absorbed_coefficients(self, runs: Iterable[tuple[int, int, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """(J^T J)^-1 J^T X -> (z_theta (n, k), z_pose (V, 6, k)), X given as runs of whole views:
        (first view, last view + 1, X of their corners (rows, 2, k)), covering every view in order
        (an iterable: one run at a time need be held)."""
        b_theta, b_pose = 0.0, np.zeros((self.n_views, 6, 0))
        for lo, hi, X in runs:
            a, b = int(self.starts[lo]), self.stop(hi - 1)
            k = X.shape[2]
            if b_pose.shape[2] != k:
                b_pose = np.zeros((self.n_views, 6, k))
            b_theta = b_theta + self.A[a:b].reshape(-1, self.n).T @ X.reshape(-1, k)
            b_pose[lo:hi] = _gram_by_view(self.B[a:b], X, self.sizes[lo:hi])
        h = self.V_inv @ b_pose
        z_theta = self.S_inv @ (b_theta - (self.W @ h).sum(axis=0))
        return z_theta, h - self.V_inv @ (np.transpose(self.W, (0, 2, 1)) @ z_theta)

    def absorbed_rows(self, z: tuple[np.ndarray, np.ndarray], lo: int, hi: int) -> np.ndarray:
        """J z at the corners of views lo..hi-1: (rows, 2, k) for absorbed_coefficients' z."""
        z_theta, z_pose = z
        a, b = int(self.starts[lo]), self.stop(hi - 1)
        k = z_theta.shape[1]
        out: np.ndarray = (self.A[a:b].reshape(-1, self.n) @ z_theta).reshape(b - a, 2, k)
        sizes = self.sizes[lo:hi]
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        for size in np.unique(sizes):
            views = np.flatnonzero(sizes == size)
            rows = (starts[views, None] + np.arange(size)[None, :]).ravel()
            p = self.B[a:b][rows].reshape(len(views), 2 * size, 6)
            out[rows] += (p @ z_pose[lo + views]).reshape(-1, 2, k)
        return out

    def image_clustered_cov(self) -> np.ndarray:
        """(P, P) covariance of the camera parameters with the images as clusters: the sandwich
        S^-1 (sum_v g_v g_v^T) S^-1 of the images' scores g_v = A_v^T r_v (their pose gradients are
        0 at the optimum), each taken as CR2 does (Bell & McCaffrey 2002): g_v = S^1/2 (I - M_v)^-1/2
        S^-1/2 A_v^T r_v, M_v = S^-1/2 S_v S^-1/2 the image's own share of S, so that with
        independent corner errors of equal variance it is unbiased for the per-corner covariance.
        It rests on how much the images disagree, not on the corners being independent: larger
        than the per-corner covariance when the errors of one image are correlated."""
        scores = self._per_view_gram(self.A, self.residual_px[:, :, None])[:, :, 0]   # (V, n): A_v^T r_v
        S = self.S_v.sum(axis=0)
        w, Q = np.linalg.eigh(S)
        half, inv_half = (Q * np.sqrt(w)) @ Q.T, (Q / np.sqrt(w)) @ Q.T
        M = inv_half @ self.S_v @ inv_half                                            # (V, n, n)
        lam, E = np.linalg.eigh(M)
        shrink = 1.0 / np.sqrt(np.clip(1.0 - lam, 1e-6, None))                        # (I - M_v)^-1/2
        adj = np.einsum("vij,vj,vkj,vk->vi", E, shrink, E, scores @ inv_half)          # (V, n)
        g = adj @ half                                                                # S^1/2 (...)
        S_inv = self.S_inv
        cov_free = S_inv @ (g.T @ g) @ S_inv
        k = self.basis.shape[1]
        cov: np.ndarray = self.basis @ cov_free[:k, :k] @ self.basis.T
        return cov


def _gram_by_view(P: np.ndarray, Q: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """(V, a, b): each view's sum over its corners and axes of P^T Q, for the views of `sizes` whose
    corners are the rows of P (rows, 2, a) and Q (rows, 2, b), in order; the views of one corner
    count are one batch."""
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    out = np.empty((len(sizes), P.shape[2], Q.shape[2]))
    for size in np.unique(sizes):
        views = np.flatnonzero(sizes == size)
        rows = (starts[views, None] + np.arange(size)[None, :]).ravel()
        p = P[rows].reshape(len(views), 2 * size, -1)
        q = Q[rows].reshape(len(views), 2 * size, -1)
        out[views] = np.transpose(p, (0, 2, 1)) @ q
    return out


def _rotation_lever(a: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 6) [-[a]x, 0]: how a rotation increment (calibration.py's, on the
    left) moves the point a, and a translation does not."""
    out = np.zeros(a.shape[:-1] + (3, 6))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = a[..., 2], -a[..., 1], a[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = -a[..., 2], a[..., 1], -a[..., 0]
    return out


def _scaled_inverse(S: np.ndarray) -> np.ndarray:
    """S^-1 with Jacobi scaling (focal ~1e2 px and k6 ~1e-2 in one matrix)."""
    d = 1.0 / np.sqrt(np.diag(S))
    S_inv: np.ndarray = d[:, None] * np.linalg.inv(S * np.outer(d, d)) * d[None, :]
    return S_inv
