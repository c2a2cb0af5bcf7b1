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

import numpy as np


class CalibrationState:
    """J^T J of a CalibrationResult, factored for solves (see the module docstring)."""

    def __init__(self, calibration):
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

    def _by_size(self):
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
        return (self.sigma0_px ** 2 * quad).reshape(*lead, K, K)

    def absorbed(self, X: np.ndarray) -> np.ndarray:
        """J (J^T J)^-1 J^T X: the part of residual patterns X (N, 2, k) the calibration's own
        parameters take up (so X - absorbed(X) is what is left in its residuals)."""
        N, k = X.shape[0], X.shape[2]
        A2, X2 = self.A.reshape(2 * N, self.n), X.reshape(2 * N, k)
        b_theta = A2.T @ X2
        b_pose = self._per_view_gram(self.B, X)                              # (V, 6, k)
        h = self.V_inv @ b_pose
        z_theta = self.S_inv @ (b_theta - (self.W @ h).sum(axis=0))
        z_pose = h - self.V_inv @ (np.transpose(self.W, (0, 2, 1)) @ z_theta)
        return (A2 @ z_theta).reshape(N, 2, k) + self._per_view_apply(self.B, z_pose)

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
        return self.basis @ cov_free[:k, :k] @ self.basis.T


def _scaled_inverse(S: np.ndarray) -> np.ndarray:
    """S^-1 with Jacobi scaling (focal ~1e2 px and k6 ~1e-2 in one matrix)."""
    d = 1.0 / np.sqrt(np.diag(S))
    return d[:, None] * np.linalg.inv(S * np.outer(d, d)) * d[None, :]
