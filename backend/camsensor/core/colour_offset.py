"""The offset between a board's two colour classes of corners, removed by the detector and
measured per analysis.

Colour class of corner k (i = k mod cols, j = k div cols): class 0 when i + j is even, i.e.
its dark squares lie on the board's +x+y diagonal (canonically the square between corners 0, 1,
cols and cols + 1 is dark), class 1 otherwise (dark squares on the +x-y diagonal).

Why the classes can be offset from each other: a linear refinement (the saddle fit,
cornerSubPix) is unchanged by an affine change of the gray levels, and inverting the colours
is such a change, so with linear optics both classes get the same error. A tone curve that is
not linear (gamma, contrast) applied after a point spread function that is not point-symmetric
(lens coma, a smear along one axis) breaks that: its even term adds to one class's corners what
it takes from the other's. Rendered boards (core/synthetic.py) show it: a one-sided 2 px smear
or gamma 2.2 alone leave the classes within 0.002 px, both together offset them by 0.03-0.12 px,
more the larger the refinement window (bench/bench_corner_accuracy.py prints the table).

A board's true corners are a smooth function of (i, j) (perspective and lens distortion), so a
component that alternates with the colour class is error. `remove_colour_offset` fits each
image's grid with a smooth polynomial plus that alternating term and subtracts the term; it
needs neither the camera nor the calibration. `colour_offset_figure` measures what is left in
an analysis' residuals (the trust figure: an offset the noise model would count as noise).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from .board import BoardSpec
from .order_stats import median

__all__ = ["colour_sign", "grid_colour_offset", "remove_colour_offset", "colour_offset_figure"]

# Degree of the smooth part of the grid model, in (i, j). A wide lens bends a board's rows more
# than a quartic follows, and the alternating term then takes up the rest: on the GoPro ChArUco
# set (calibrateCamera, rational model; residual sigma u/v px, class offset left in u) degree 4
# gives 0.23798 / 0.16834 (+0.0077), 5 gives 0.23785 / 0.16829 (+0.0023), 6 the same as 5; the
# chessboard sets move by at most 0.00006 px (left 0.11464 -> 0.11469, studio unchanged).
MAX_DEGREE = 5
TRIM_SIGMA = 4.0         # corners further off the grid model than this many robust sigmas are left out of the fit
DEFINITION = ("mean position (or residual) of the corners whose dark squares lie on the board's +x+y diagonal "
              "(corner id k = j * cols + i with i + j even) minus that of the others, in px; per image, "
              "averaged over the images")


def colour_sign(ids: np.ndarray, cols: int) -> np.ndarray:
    """(N,) +1 for colour class 0 (i + j even), -1 for class 1."""
    ids = np.asarray(ids, dtype=int)
    sign: np.ndarray = 1.0 - 2.0 * ((ids % cols + ids // cols) % 2)
    return sign


def _design(ids: np.ndarray, board: BoardSpec, degree: int) -> np.ndarray:
    """Columns: the monomials i^a j^b (a + b <= degree, i and j scaled to [-1, 1]), then sign / 2."""
    i = 2.0 * (ids % board.cols) / max(board.cols - 1, 1) - 1.0
    j = 2.0 * (ids // board.cols) / max(board.rows - 1, 1) - 1.0
    columns = [i ** a * j ** b for a in range(degree + 1) for b in range(degree + 1 - a)]
    return np.column_stack(columns + [0.5 * colour_sign(ids, board.cols)])


def grid_colour_offset(corners_px: np.ndarray, ids: np.ndarray, board: BoardSpec) -> np.ndarray | None:
    """The class-0 minus class-1 offset (2,) px of one image's corners (N, 2) with board ids (N,),
    from a fit of the grid: per axis, a polynomial in (i, j) of degree up to MAX_DEGREE plus the
    alternating term. None when the corners are too few for a fit that keeps the two apart (the
    alternating pattern is a polynomial of degree cols + rows - 2 in (i, j) on the grid, so the
    degree stays below that, and half the corners at least are left for the residuals)."""
    ids = np.asarray(ids, dtype=int)
    corners_px = np.asarray(corners_px, dtype=float)
    n = len(ids)
    degree = min(MAX_DEGREE, board.cols + board.rows - 3)
    while degree >= 1 and (degree + 1) * (degree + 2) // 2 + 1 > n // 2:
        degree -= 1
    signs = colour_sign(ids, board.cols)
    if degree < 1 or min((signs > 0).sum(), (signs < 0).sum()) < 2:
        return None
    A, A_pinv = _design_and_inverse(ids, board, degree)
    coef = A_pinv @ corners_px
    residual = np.linalg.norm(corners_px - A @ coef, axis=1)
    keep = residual <= TRIM_SIGMA * (1.4826 * median(residual) + 1e-9)
    if not keep.all() and keep.sum() >= A.shape[1] + n // 4:   # again without the corners far off the fit
        coef, *_ = np.linalg.lstsq(A[keep], corners_px[keep], rcond=None)
    offset: np.ndarray = coef[-1]
    return offset


_PINV_CACHE: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}   # by (cols, rows, degree)


def _design_and_inverse(ids: np.ndarray, board: BoardSpec, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """(`_design`, its pseudo-inverse); kept for whole boards (every image of a set has the same)."""
    whole = len(ids) == board.n_corners
    key = (board.cols, board.rows, degree)
    if whole and key in _PINV_CACHE:
        return _PINV_CACHE[key]
    A = _design(ids, board, degree)
    out = (A, np.linalg.pinv(A))
    if whole:
        if len(_PINV_CACHE) > 8:
            _PINV_CACHE.clear()
        _PINV_CACHE[key] = out
    return out


def remove_colour_offset(corners_px: np.ndarray, ids: np.ndarray,
                         board: BoardSpec) -> tuple[np.ndarray, tuple[float, float] | None]:
    """(corners with the alternating term subtracted: class 0 moved by -offset / 2, class 1 by
    +offset / 2; the offset (u, v) px that was removed, or None when none could be estimated)."""
    offset = grid_colour_offset(corners_px, ids, board)
    if offset is None:
        return corners_px, None
    corrected = corners_px - 0.5 * colour_sign(ids, board.cols)[:, None] * offset[None, :]
    return corrected, (float(offset[0]), float(offset[1]))


def colour_offset_figure(residual_px: np.ndarray, corner_id: np.ndarray, view_index: np.ndarray,
                         board: BoardSpec,
                         removed_px: list[tuple[float, float] | None] | None = None) -> dict[str, Any]:
    """The colour-class offset left in an analysis' residuals (the trust figure).

    residual_px (N, 2), corner_id (N,), view_index (N,) of every used corner; removed_px: each
    used image's offset the detector removed ((u, v) or None). Per image, the mean residual of
    class 0 minus that of class 1; reported are their mean over the images ("offset_px"), its
    standard error from the spread across images, the share of the residual variance per axis
    that such an offset explains ((offset / 2)^2 / variance), and the mean removed offset.
    """
    residual_px = np.asarray(residual_px, dtype=float)
    view_index = np.asarray(view_index, dtype=int)
    signs = colour_sign(corner_id, board.cols)
    n_views = int(view_index.max()) + 1 if view_index.size else 0
    # per image and class: counts and sums by bincount (one pass over the corners, not one per image)
    cls = view_index * 2 + (signs < 0)
    counts = np.bincount(cls, minlength=2 * n_views).reshape(n_views, 2)
    sums = np.stack([np.bincount(cls, weights=residual_px[:, axis], minlength=2 * n_views)
                     for axis in range(2)], axis=-1).reshape(n_views, 2, 2)
    ok = (counts >= 2).all(axis=1)
    means = sums[ok] / counts[ok][:, :, None]
    per_image = list(means[:, 0] - means[:, 1])
    doc: dict[str, Any] = {"definition": DEFINITION, "offset_px": None, "se_px": None, "variance_share": None,
           "n_images": len(per_image), "removed_px": None}
    if per_image:
        offsets = np.array(per_image)
        mean = offsets.mean(axis=0)
        se = offsets.std(axis=0, ddof=1) / np.sqrt(len(offsets)) if len(offsets) >= 2 else np.full(2, np.nan)
        variance = residual_px.var(axis=0)
        doc.update(offset_px=_pair(mean), se_px=_pair(se),
                   variance_share=_pair(np.minimum(1.0, 0.25 * mean ** 2 / np.maximum(variance, 1e-12))))
    removed = [r for r in (removed_px or []) if r is not None]
    if removed:
        doc["removed_px"] = _pair(np.mean(np.asarray(removed, dtype=float), axis=0))
    return doc


def _pair(values: Iterable[float]) -> list[float | None]:
    return [round(float(x), 5) if np.isfinite(x) else None for x in values]
