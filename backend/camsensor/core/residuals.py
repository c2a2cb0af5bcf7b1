"""Per-corner reprojection residuals (paper eq. 4) and the range of each corner.

residual_px = observed - reprojected, in pixels, u horizontal and v vertical.
The corner's range is its Euclidean distance from the camera centre by default
(`range_kind="euclidean"`), or its depth z in the camera frame (`"depth"`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .camera import Camera

if TYPE_CHECKING:
    from .calibration import View

__all__ = [
    "CornerResiduals", "RANGE_KINDS", "compute_residuals", "corner_range_m", "flag_outliers",
    "flag_outliers_by_range", "robust_sigma_px", "transform_points",
]

RANGE_KINDS = ("euclidean", "depth")


@dataclass
class CornerResiduals:
    """Columnar per-corner data over all used views (N corners in all)."""

    view_index: np.ndarray      # (N,) int, index into the list of views
    corner_id: np.ndarray       # (N,) int, board corner id
    observed_px: np.ndarray     # (N, 2)
    residual_px: np.ndarray     # (N, 2) observed - reprojected
    points_cam_m: np.ndarray    # (N, 3) corner in the camera frame
    range_m: np.ndarray         # (N,) by `range_kind`
    range_kind: str
    leverage: np.ndarray | None = None   # (N, 2) hat-matrix diagonal from the calibration

    @property
    def n(self) -> int:
        return int(self.view_index.size)

    def standardized_px(self) -> np.ndarray:
        """(N, 2) residuals divided by sqrt(1 - leverage): unbiased for the corner noise.

        A fitted pose absorbs part of each image's noise, so raw residuals understate the
        noise sigma by sqrt(1 - h) (2-10% for 35-150 corners per image); SLAM needs the noise.
        """
        if self.leverage is None:
            return self.residual_px
        standardized: np.ndarray = self.residual_px / np.sqrt(np.clip(1.0 - self.leverage, 1e-6, None))
        return standardized


def transform_points(T_cam_board: np.ndarray, points_board_m: np.ndarray) -> np.ndarray:
    """Map (N, 3) board-frame points into the camera frame with a 4x4 transform."""
    points_cam_m: np.ndarray = points_board_m @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    return points_cam_m


def _check_range_kind(range_kind: str) -> None:
    if range_kind not in RANGE_KINDS:
        raise ValueError(f"unknown range kind {range_kind!r}: use one of {', '.join(RANGE_KINDS)}")


def corner_range_m(points_cam_m: np.ndarray, range_kind: str = "euclidean") -> np.ndarray:
    """Range of (..., 3) camera-frame points by `range_kind`: (...,) distance or depth z."""
    _check_range_kind(range_kind)
    if range_kind == "euclidean":
        distance_m: np.ndarray = np.linalg.norm(points_cam_m, axis=-1)
        return distance_m
    return points_cam_m[..., 2].copy()


def compute_residuals(camera: Camera, views: Sequence[View], T_cam_board: list[np.ndarray],
                      range_kind: str = "euclidean", leverage: np.ndarray | None = None) -> CornerResiduals:
    """Residuals of every corner of every view, given the calibrated camera and poses.

    `views` are calibration.View objects (object_points_m, image_points_px, ids).
    """
    _check_range_kind(range_kind)
    if not views:
        raise ValueError("no views to compute residuals from")
    # all views at once: one projection of every corner (the camera is the same for all)
    sizes = np.array([len(v.ids) for v in views])
    view_index = np.repeat(np.arange(len(views)), sizes)
    T = np.asarray(T_cam_board, dtype=float).reshape(len(views), 4, 4)
    points_board_m = np.concatenate([np.asarray(v.object_points_m, dtype=float) for v in views])
    observed_px = np.concatenate([np.asarray(v.image_points_px, dtype=float) for v in views])
    if np.all(sizes == sizes[0]):
        points_cam_m = (points_board_m.reshape(len(views), sizes[0], 3) @ np.transpose(T[:, :3, :3], (0, 2, 1))
                        + T[:, None, :3, 3]).reshape(-1, 3)
    else:
        points_cam_m = np.einsum("nij,nj->ni", T[view_index, :3, :3], points_board_m) + T[view_index, :3, 3]
    return CornerResiduals(
        view_index=view_index,
        corner_id=np.concatenate([np.asarray(v.ids, dtype=int) for v in views]),
        observed_px=observed_px,
        residual_px=observed_px - camera.project(points_cam_m),
        points_cam_m=points_cam_m,
        range_m=corner_range_m(points_cam_m, range_kind),
        range_kind=range_kind,
        leverage=None if leverage is None else np.asarray(leverage, dtype=float),
    )


def _median_and_robust_sigma_px(residual_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    residual_px = np.atleast_2d(residual_px)
    med = np.median(residual_px, axis=0)
    return med, 1.4826 * np.median(np.abs(residual_px - med), axis=0)


def robust_sigma_px(residual_px: np.ndarray) -> np.ndarray:
    """Per-axis robust sigma: 1.4826 * median absolute deviation (equals sigma for Gaussian data)."""
    return _median_and_robust_sigma_px(residual_px)[1]


def flag_outliers(residual_px: np.ndarray, k: float = 3.0) -> np.ndarray:
    """(N,) bool: corners whose residual lies beyond k robust sigmas on either axis.

    Flagged corners are reported, never dropped: statistics still count them.
    A robust sigma keeps a few gross outliers from hiding themselves by inflating sigma.
    """
    if not np.isfinite(k) or k <= 0:
        raise ValueError(f"outlier threshold k must be a positive number of sigmas, got {k!r}")
    if len(residual_px) == 0:
        return np.zeros(0, dtype=bool)
    centre, sigma = _median_and_robust_sigma_px(residual_px)
    sigma = np.where(sigma > 0, sigma, np.inf)
    outlier: np.ndarray = np.any(np.abs(residual_px - centre) > k * sigma, axis=1)
    return outlier


def flag_outliers_by_range(residual_px: np.ndarray, index_groups: list[np.ndarray], k: float = 3.0) -> np.ndarray:
    """flag_outliers within each range group (index arrays); corners in no group use all corners.

    The noise changes with range, so one sigma for all corners would flag the near, noisier
    corners wholesale and miss gross errors among the far ones.
    """
    outlier = flag_outliers(residual_px, k)
    for index in index_groups:
        if len(index) >= 20:   # a MAD of fewer corners is too rough to judge by
            outlier[index] = flag_outliers(residual_px[index], k)
    return outlier
