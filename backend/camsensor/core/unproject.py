"""Pixels back to rays through a calibrated camera: the inverse of Camera.project.

Gauss-Newton on the normalised coordinates (x, y) = (X/Z, Y/Z), started at the pinhole
inverse, with the projection's own point Jacobian. A pixel whose ray the model cannot
reach (distortion folding back) comes out as NaN rather than as a wrong ray.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .camera import Camera

__all__ = ["unproject_px"]

_ITERATIONS = 20
_TOL_PX = 1e-9


def unproject_px(camera: Camera, uv_px: npt.ArrayLike, tol_px: float = 1e-6) -> np.ndarray:
    """(N, 2) pixels -> (N, 2) normalised rays (x, y) with camera.project([x, y, 1]) = uv within
    `tol_px`; NaN rows where it does not converge."""
    uv = np.atleast_2d(np.asarray(uv_px, dtype=float))
    xy = np.column_stack([(uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy])
    for _ in range(_ITERATIONS):
        pts = np.column_stack([xy, np.ones(len(xy))])
        proj, _, J = camera.project_with_jacobians(pts)
        r = uv - proj
        if np.nanmax(np.abs(r), initial=0.0) < _TOL_PX:
            break
        A = J[:, :, :2]                       # d(uv)/d(x, y) at z = 1
        det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = (A[:, 1, 1] * r[:, 0] - A[:, 0, 1] * r[:, 1]) / det
            dy = (A[:, 0, 0] * r[:, 1] - A[:, 1, 0] * r[:, 0]) / det
        xy = xy + np.column_stack([dx, dy])
    err = np.linalg.norm(uv - camera.project(np.column_stack([xy, np.ones(len(xy))])), axis=1)
    xy[~(err < tol_px)] = np.nan
    return xy
