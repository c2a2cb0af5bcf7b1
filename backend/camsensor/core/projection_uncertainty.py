"""How well the calibration knows where a point lands: projection uncertainty as mrcal defines it.

A point is fixed in the reference frame of the calibration (the camera at calibration time,
whose position is known only through the board poses), not in a camera frame that moves with
every intrinsics error. Following mrcal (`mrcal.projection_uncertainty`, mrcal 2.x; its docs'
"uncertainty" page, the method later named "mean-pcam"): the query point p, at pixel q and
range r, is written in each board's frame, X_v = T_board_v_cam p; a perturbed calibration
(intrinsics theta', poses T'_v) puts it back at the mean p' = 1/V sum_v T'_cam_board_v X_v and
projects it with theta'. The gradient of that projection over the whole state,

    dq/dtheta = d(project)/d(intrinsics),
    dq/d(pose_v) = 1/V d(project)/dp [-[p - t_v]x, I]    (calibration.py's pose increments),

is propagated with the calibration's full covariance sigma0^2 (J^T J)^-1, intrinsics-pose
correlations included (calibration_state.py):

    C = sigma0^2 g^T (J^T J)^-1 g (2 x 2),   sigma_px = sqrt(largest eigenvalue of C)  (worst direction).

At infinity only the rotations move the point: dq/d(pose_v) = 1/V d(project)/dp [-[p]x, 0].

This is the calibration's error of where a point lands, shared by every frame the camera
takes (a bias of the whole map, not independent per measurement): it does not belong in R,
which a filter takes as independent noise per measurement and frame. The cross-validation
(validation.py) already includes it in what the held-out images see.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from .calibration_state import CalibrationState, _rotation_lever
from .camera import Camera

# `calibration` below is a calibration.CalibrationResult, typed Any: calibration.py imports this
# module, and an import back (even for the type alone) would be an import cycle

__all__ = [
    "pixel_grid", "projection_uncertainty", "reference_projection_cov", "unproject", "worst_axis_sigma_px",
]

DEFAULT_GRID = (16, 12)   # (columns, rows) over the image
METHOD = ("mrcal's: the point fixed in the reference frame, re-fitted as the mean over the board poses "
          "(mean-pcam), the full covariance of intrinsics and poses")


def unproject(camera: Camera, uv_px: np.ndarray, iterations: int = 30) -> np.ndarray:
    """(N, 2) pixels -> (N, 3) unit-depth points (x, y, 1) that project onto them (Gauss-Newton
    from the undistorted pinhole guess). NaN rows where it does not converge to 1e-6 px."""
    uv = np.asarray(uv_px, dtype=float)
    xy = np.empty((len(uv), 2))
    xy[:, 0], xy[:, 1] = (uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy
    active = np.arange(len(uv))   # the points still moving: one that never converges (where the lens
    for _ in range(iterations):   # model folds over) does not keep the others iterating
        P = np.ones((active.size, 3))
        P[:, :2] = xy[active]
        proj, _, J_point = camera.project_with_jacobians(P)
        err = uv[active] - proj
        done = np.all(np.abs(err) < 1e-9, axis=1)
        # 2x2 solve by hand: where the lens model folds over (|det| ~ 0, strong distortion at the
        # image corners) the point stays put and is marked NaN below, instead of a singular error
        a, b, c, d = J_point[:, 0, 0], J_point[:, 0, 1], J_point[:, 1, 0], J_point[:, 1, 1]
        det = a * d - b * c
        ok = np.abs(det) > 1e-12
        inv_det = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        xy[active, 0] += (d * err[:, 0] - b * err[:, 1]) * inv_det
        xy[active, 1] += (a * err[:, 1] - c * err[:, 0]) * inv_det
        active = active[~done]
        if active.size == 0:
            break
    P = np.ones((len(uv), 3))
    P[:, :2] = xy
    bad = ~np.all(np.abs(camera.project(P) - uv) < 1e-6, axis=1)
    P[bad] = np.nan
    return P


def pixel_grid(image_size_px: Sequence[int], grid: tuple[int, int] = DEFAULT_GRID) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres of a (cols x rows) grid over the image: u (cols,), v (rows,) in px."""
    w, h = image_size_px
    cols, rows = grid
    return (np.arange(cols) + 0.5) * w / cols - 0.5, (np.arange(rows) + 0.5) * h / rows - 0.5


def worst_axis_sigma_px(cov: np.ndarray) -> np.ndarray:
    """sqrt of the largest eigenvalue of each (..., 2, 2) covariance (NaN stays NaN)."""
    a, b, c = cov[..., 0, 0], 0.5 * (cov[..., 0, 1] + cov[..., 1, 0]), cov[..., 1, 1]
    sigma_px: np.ndarray = np.sqrt(np.clip((a + c) / 2 + np.sqrt((a - c) ** 2 / 4 + b * b), 0.0, None))
    return sigma_px


def reference_projection_cov(calibration: Any, points_ref_m: np.ndarray, at_infinity: bool = False,
                             state: CalibrationState | None = None) -> np.ndarray:
    """(N, 2, 2) covariance of projecting points fixed in the calibration's reference frame (the
    module docstring). points_ref_m (N, 3): metres; with at_infinity, directions (any scale).
    NaN rows stay NaN."""
    state = state or CalibrationState(calibration)
    p = np.asarray(points_ref_m, dtype=float)
    ok = np.all(np.isfinite(p), axis=1)
    out = np.full((len(p), 2, 2), np.nan)
    if not ok.any():
        return out
    p = p[ok]
    _, J_params, J_point = calibration.camera.project_with_jacobians(p)       # (Q, 2, P), (Q, 2, 3)
    T = np.asarray(calibration.T_cam_board, dtype=float)
    # d(R_v X_v)/d(pose_v) = [-[R_v X_v]x, I] with R_v X_v = p - t_v; only the rotations move a
    # point at infinity (R_v X_v = p for every view): [-[p]x, 0]
    lever = _rotation_lever(p)
    if not at_infinity:
        lever[:, :, 3:] = np.eye(3)
    out[ok] = state.mean_pose_covariance(state.free_gradient(J_params), J_point, lever,
                                         None if at_infinity else T[:, :3, 3])
    return out


def _map(calibration: Any, state: CalibrationState, rays: np.ndarray, shape: tuple[int, ...],
         range_m: float | None, range_kind: str) -> np.ndarray:
    if range_m is None:
        cov = reference_projection_cov(calibration, rays, at_infinity=True, state=state)
    else:
        scale = range_m if range_kind == "depth" else range_m / np.linalg.norm(rays, axis=1, keepdims=True)
        cov = reference_projection_cov(calibration, rays * scale, state=state)
    return worst_axis_sigma_px(cov).reshape(shape)


def _stats(m: np.ndarray, centre: float) -> dict[str, Any]:
    finite = m[np.isfinite(m)]
    return {"median_px": float(np.median(finite)) if finite.size else None,
            "max_px": float(np.max(finite)) if finite.size else None, "at_center_px": centre}


def projection_uncertainty(calibration: Any, ranges_m: npt.ArrayLike,
                           grid: tuple[int, int] = DEFAULT_GRID, range_kind: str = "euclidean",
                           state: CalibrationState | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """-> (summary for the sensor-model file, full maps for the analysis result).

    calibration: a CalibrationResult (its Jacobians, poses and sigma0); ranges_m: the ranges (m)
    to evaluate at (e.g. the range groups'); range_kind: "euclidean" (distance from the camera
    centre) or "depth" (z), as the residuals' ranges. Every range gets a map, and so does infinity.
    state: the calibration's CalibrationState, when the caller has it.
    """
    camera = calibration.camera
    state = state or CalibrationState(calibration)
    u, v = pixel_grid(camera.image_size_px, grid)
    uu, vv = np.meshgrid(u, v)                       # (rows, cols)
    rays = unproject(camera, np.c_[uu.ravel(), vv.ravel()])
    centre = unproject(camera, np.array([[(camera.image_size_px[0] - 1) / 2, (camera.image_size_px[1] - 1) / 2]]))
    ranges = sorted({round(float(r), 6) for r in np.atleast_1d(ranges_m) if np.isfinite(r) and r > 0}) or [1.0]
    # the grid and the image centre in one propagation per range (its last row is the centre)
    both = np.concatenate([rays, centre])
    n = uu.size
    per = [_map(calibration, state, both, (n + 1,), r, range_kind) for r in ranges]
    maps, centres = [m[:n].reshape(uu.shape) for m in per], [float(m[n]) for m in per]
    inf = _map(calibration, state, both, (n + 1,), None, range_kind)
    at_infinity, infinity_centre = inf[:n].reshape(uu.shape), float(inf[n])
    stack = np.stack(maps)
    summary = {
        "definition": "1-sigma pixel error of projecting a point fixed in the calibration's reference frame, "
                      "worst direction: sqrt(max eigenvalue of sigma0^2 g^T (J^T J)^-1 g) over the whole state "
                      "(intrinsics and board poses); a shared error of the calibration, not per-measurement noise",
        "method": METHOD,
        "range_m": ranges,
        "grid": list(grid),
        **_stats(stack, centres[0]),
        "per_range": [{"range_m": r, **_stats(m, c)} for r, m, c in zip(ranges, maps, centres)],
        "at_infinity": _stats(at_infinity, infinity_centre),
    }
    def r6(m: np.ndarray) -> list[Any]:
        # None where not finite: numpy's stubs take no None in np.where (it makes an object array)
        return np.where(np.isfinite(m), np.round(m, 6), None).tolist()  # type: ignore[call-overload, no-any-return]

    full = {**summary, "u_px": u.tolist(), "v_px": v.tolist(), "sigma_px": [r6(m) for m in maps],
            "sigma_at_infinity_px": r6(at_infinity)}
    return summary, full
