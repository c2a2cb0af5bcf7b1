"""Stereo rectification of a camera pair and how well it lines the board corners up.

`rectify_pair` is cv2.stereoRectify (Bouguet's method, CALIB_ZERO_DISPARITY) of two calibrated
pinhole cameras and their T_b_a: the rotations R1, R2 into the rectified frames and the projection
matrices P1, P2 (P2[0, 3] = -f' B for a horizontal pair: ROS camera_info's Tx times f'), with
OpenCV's `alpha` (-1: OpenCV's default scaling; 0: only valid pixels, what ROS's camera_calibration
writes; 1: every source pixel kept). `rectified_px` maps pixels into a rectified image (the
undistortion iterated to convergence); `epipolar_residuals` gives, for the same board corner seen by
both cameras, the disparity across the epipolar lines after rectification (the vertical disparity
of a horizontal pair), which is zero for a perfect calibration and noise-free corners.

OpenCV is imported here only when called (analyses run in worker processes).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from .camera import Camera

__all__ = ["epipolar_residuals", "rectified_px", "rectify_pair", "summarize_across"]

_UNDISTORT_CRITERIA = (3, 100, 1e-12)   # cv2.TERM_CRITERIA_COUNT + EPS: converged, not OpenCV's 5 steps
DEFAULT_ALPHA = -1.0


def rectify_pair(cam_a: Camera, cam_b: Camera, T_b_a: np.ndarray, alpha: float = DEFAULT_ALPHA) -> dict[str, Any]:
    """cv2.stereoRectify of the pair -> {"R1", "R2", "P1", "P2", "Q" (lists), "alpha", "horizontal",
    "f_px" (the rectified focal length), "baseline_m", "Tx_px_m" (P2's [0|1, 3])}.

    ValueError for fisheye cameras (cv2.fisheye.stereoRectify's model is not this one) and for a
    zero baseline."""
    import cv2

    if "fisheye" in (cam_a.model, cam_b.model):
        raise ValueError("rectification is computed for pinhole models only (cv2.stereoRectify); a fisheye "
                         "pair is rectified by cv2.fisheye.stereoRectify in the consumer")
    T = np.asarray(T_b_a, dtype=float)
    baseline = float(np.linalg.norm(T[:3, 3]))
    if baseline <= 0:
        raise ValueError("the two cameras are at the same place (zero baseline): a pair cannot be rectified")
    alpha = float(alpha)
    if not (alpha == -1.0 or 0.0 <= alpha <= 1.0):
        raise ValueError(f"alpha must be -1 (OpenCV's default scaling) or in [0, 1], got {alpha!r}")
    R1, R2, P1, P2, Q, _roi1, _roi2 = cv2.stereoRectify(
        cam_a.camera_matrix(), cam_a.opencv_distortion(), cam_b.camera_matrix(), cam_b.opencv_distortion(),
        tuple(cam_a.image_size_px), T[:3, :3], T[:3, 3].reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)
    horizontal = abs(P2[0, 3]) >= abs(P2[1, 3])
    return {"alpha": alpha, "R1": R1.tolist(), "R2": R2.tolist(), "P1": P1.tolist(), "P2": P2.tolist(),
            "Q": Q.tolist(), "horizontal": bool(horizontal), "f_px": float(P1[0, 0]), "baseline_m": baseline,
            "Tx_px_m": float(P2[0, 3] if horizontal else P2[1, 3]), "image_size_px": list(cam_a.image_size_px)}


def rectified_px(camera: Camera, uv_px: np.ndarray, R_rect: npt.ArrayLike, P: npt.ArrayLike) -> np.ndarray:
    """(N, 2) pixels of `camera` -> (N, 2) pixels of its rectified image (R_rect, P of rectify_pair)."""
    import cv2

    uv = np.ascontiguousarray(np.asarray(uv_px, dtype=np.float64).reshape(-1, 1, 2))
    if uv.shape[0] == 0:
        return np.zeros((0, 2))
    out = cv2.undistortPoints(uv, camera.camera_matrix(), camera.opencv_distortion(), R=np.asarray(R_rect, float),
                              P=np.asarray(P, float)[:3, :3], criteria=_UNDISTORT_CRITERIA)
    return out.reshape(-1, 2)


def epipolar_residuals(rect: dict[str, Any], cam_a: Camera, cam_b: Camera, uv_a: np.ndarray, uv_b: np.ndarray) -> dict[str, Any]:
    """The same corners (N, 2) in both images -> their rectified pixels and the disparity across the
    epipolar lines (px): v_a - v_b for a horizontal pair, u_a - u_b for a vertical one."""
    ra = rectified_px(cam_a, uv_a, rect["R1"], rect["P1"])
    rb = rectified_px(cam_b, uv_b, rect["R2"], rect["P2"])
    across = 1 if rect["horizontal"] else 0
    return {"rect_a_px": ra, "rect_b_px": rb, "across_px": ra[:, across] - rb[:, across],
            "disparity_px": ra[:, 1 - across] - rb[:, 1 - across]}


def summarize_across(across_px: np.ndarray) -> dict[str, Any]:
    """RMS, median |.|, 95th percentile |.| and max |.| of the disparity across the epipolar lines, px."""
    a = np.abs(np.asarray(across_px, dtype=float))
    if a.size == 0:
        return {"n": 0, "rms_px": None, "median_px": None, "p95_px": None, "max_px": None}
    return {"n": int(a.size), "rms_px": float(np.sqrt(np.mean(a * a))), "median_px": float(np.median(a)),
            "p95_px": float(np.percentile(a, 95)), "max_px": float(a.max())}
