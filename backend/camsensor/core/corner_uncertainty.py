"""Each refined corner's 2x2 covariance, from the image itself: the saddle fit's sensitivity to
the image noise, propagated to the corner position.

The saddle fit (corner_refinement.py) puts the corner where the linear coefficients (d, e) of
a quadratic fitted to the window around it vanish. Both are linear in the window's gray levels:
(d, e) = M g with a fixed operator M (2 x pixels). Noise n of variance s2 per pixel moves them by
M n (covariance s2 M M^T), and the corner by -J^-1 M n, J the 2x2 change of (d, e) per pixel of
window shift, measured on the image itself (the fit with the window moved across a pixel). So

    cov_px2 = s2 J^-1 (M M^T) J^-T

which carries the corner's contrast, blur and shape (a blurred or low-contrast corner has a
small J) and the window size. s2 is the image noise measured in the flat middle of the board's
squares (`square_noise_gray2`). Validated against the scatter of detected corners over noise
seeds of rendered boards: bench/bench_corner_accuracy.py prints predicted against measured,
tests/core/test_corner_uncertainty.py checks it. The model assumes white noise: JPEG and
demosaicing correlate neighbouring pixels' noise, so on camera images it is the part of the
error the image noise explains, not all of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from .board import BoardSpec
from .corner_grid import id_grid, spacing_linf
from .corner_refinement import bilinear_weights, saddle_operator, window_fit
from .detection_format import COVARIANCE_COLUMNS
from .order_stats import median

__all__ = [
    "corner_covariances", "corner_noise_gray2", "square_noise_gray2", "widest_consistent_window",
    "covariance_columns",
]

# The wider window tried, as a fraction of the smallest corner spacing (corner_refinement's is
# 0.25 for chessboards, 0.2 for ChArUco), and how far beyond the image noise its corners may
# move before it is refused (see widest_consistent_window: rendered boards score a median 4.7,
# the least real image 154).
WIDER_FRACTIONS = (0.4,)
CONSISTENT_RATIO = 12.0
MAX_NOISE_CELLS = 48     # squares whose middle the image noise is measured in
MAX_NOISE_PATCH_HALF = 6  # px: a 13x13 patch in each holds plenty of samples
MAX_WIDENED_HALF = 12     # px: a base window this large already averages the noise (12-16 MP images)
_GRAM_CACHE: dict[int, np.ndarray] = {}


def _gram(half: int) -> np.ndarray:
    """(4, 4, 2, 2): sum over the patch of B[:, k, j] B[:, l, j'] for the (d, e) columns j, j' of
    the four shifted operators k, l (`saddle_operator`)."""
    if half not in _GRAM_CACHE:
        B = saddle_operator(half).reshape(-1, 4, 5)[:, :, 3:5]
        _GRAM_CACHE[half] = np.einsum("pkj,plm->kljm", B, B)
    return _GRAM_CACHE[half]


def corner_noise_gray2(image: np.ndarray, corners_px: np.ndarray, ids: np.ndarray, board: BoardSpec,
                       square_px: float | None) -> float | None:
    """The image noise variance around a board's refined corners (`square_noise_gray2`)."""
    if len(corners_px) == 0 or not square_px:
        return None
    return square_noise_gray2(image, id_grid(corners_px, ids, board), square_px, light_plain=board.type == "chessboard")


def corner_covariances(image: np.ndarray, corners_px: np.ndarray, half: int | np.ndarray,
                       noise_gray2: float) -> np.ndarray:
    """(N, 3) [var_u, cov_uv, var_v] px^2 of each refined corner (N, 2) for the window half-size
    `half` the refinement used (one, or one per corner: `refine` returns them) and the image noise
    `noise_gray2`.

    J is the change of the fit's (d, e) as the window moves across one pixel (`window_fit`'s
    derivatives), not the fitted quadratic's Hessian: a corner is no quadratic, and the Hessian
    predicts 10-30% too little scatter on rendered boards."""
    corners_px = np.asarray(corners_px, dtype=float)
    halves = np.broadcast_to(np.asarray(half, dtype=int), (len(corners_px),))
    cov = np.empty((len(corners_px), 3))
    for h in sorted(set(halves.tolist())):          # corners near the image border: a smaller window
        m = halves == h
        _, d_du, d_dv = window_fit(image, corners_px[m], h, derivatives=True)
        cov[m] = _covariances(np.stack([d_du[:, 3:5], d_dv[:, 3:5]], axis=2), corners_px[m], h, noise_gray2)
    return cov


def _covariances(J: np.ndarray, corners_px: np.ndarray, half: int, noise_gray2: float) -> np.ndarray:
    """`corner_covariances` from J (N, 2, 2) = d(d, e) / d(u, v)."""
    w = bilinear_weights(corners_px - np.floor(corners_px))
    MMt = ((w[:, :, None] * w[:, None, :]).reshape(-1, 16) @ _gram(half).reshape(16, 4)).reshape(-1, 2, 2)
    with np.errstate(invalid="ignore", divide="ignore"):                # the 2x2 inverse, written out
        Jinv = np.stack([J[:, 1, 1], -J[:, 0, 1], -J[:, 1, 0], J[:, 0, 0]], axis=1).reshape(-1, 2, 2) \
            / (J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0])[:, None, None]
    cov = noise_gray2 * Jinv @ MMt @ Jinv.transpose(0, 2, 1)
    return np.column_stack([cov[:, 0, 0], 0.5 * (cov[:, 0, 1] + cov[:, 1, 0]), cov[:, 1, 1]])


def widest_consistent_window(image: np.ndarray, corners_px: np.ndarray, ids: np.ndarray, board: BoardSpec,
                             half: int, cov_px2: np.ndarray,
                             noise_gray2: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(corners, covariances, half) in the widest window whose corners agree with the narrower
    ones within the image noise.

    A wider window averages more noise away, and reaches further from the corner, where the
    pattern stops being a clean X (neighbouring edges, lens curvature, JPEG, the colour-class
    offset that grows with the window). The wider window (WIDER_FRACTIONS of the spacing) refits
    the corners (two steps of the fit from the narrower corners: they start within the noise of
    its fixed point) and is kept while sum |moved|^2 over the corners stays within
    CONSISTENT_RATIO times the variance the noise gives the move (about the narrower window's
    variance minus the wider one's). At 0.4 of the spacing rendered boards (pure noise) score a
    median 4.7, and most take it; every image of every real set in tests/data scores 154 or more
    (medians 570-51000) and keeps the base window: its corners are limited by the image's
    departures from a clean corner, not by its noise. A base window of MAX_WIDENED_HALF px or
    more (large images) averages hundreds of pixels already and is kept as it is.
    """
    spacing = spacing_linf(id_grid(corners_px, ids, board))
    finite = np.isfinite(spacing)
    if not finite.any():
        return corners_px, cov_px2, half
    smallest = float(spacing[finite].min())
    if half >= MAX_WIDENED_HALF:
        return corners_px, cov_px2, half
    for fraction in WIDER_FRACTIONS:
        wider = max(2, int(fraction * smallest))
        if wider <= half:
            continue
        # Two steps of the wider fit from the narrower corners (they start within the noise of
        # its fixed point, so two suffice), each with the wider window's covariance from the same
        # window fit; most real images fail after the first.
        # corners whose wider window would leave the image keep the narrower one (a window cut by
        # the border biases the fit)
        h, w = image.shape
        margin = np.minimum(np.minimum(corners_px[:, 0], w - 1 - corners_px[:, 0]),
                            np.minimum(corners_px[:, 1], h - 1 - corners_px[:, 1]))
        inside = margin >= wider + 1
        if inside.mean() < 0.5:
            break
        moved, moved_cov = corners_px[inside], None
        for _ in range(2):
            coef, d_du, d_dv = window_fit(image, moved, wider, derivatives=True)
            moved_cov = _covariances(np.stack([d_du[:, 3:5], d_dv[:, 3:5]], axis=2), moved, wider, noise_gray2)
            moved = moved + _saddle_step(coef)
            if not _consistent(moved - corners_px[inside], cov_px2[inside], moved_cov):
                return corners_px, cov_px2, half
        corners_px, cov_px2 = corners_px.copy(), cov_px2.copy()
        corners_px[inside], cov_px2[inside], half = moved, moved_cov, wider
    return corners_px, cov_px2, half


def _saddle_step(coef: np.ndarray) -> np.ndarray:
    """(N, 2) the saddle fit's step from its coefficients (a, b, c, d, e), as `saddle_refine`
    takes it; NaN where the fit is no saddle."""
    a, b, c, d, e = coef.T
    det = 4 * a * c - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.stack([(b * e - 2 * c * d) / det, (b * d - 2 * a * e) / det], axis=1)
    step[~(det < 0)] = np.nan
    return step


def _consistent(moved: np.ndarray, cov: np.ndarray, wider_cov: np.ndarray) -> bool:
    """Is sum |moved|^2 over the corners (NaN: not refined) within CONSISTENT_RATIO times the
    variance the noise gives the move, about the narrower window's variance minus the wider one's?"""
    good = np.isfinite(moved).all(axis=1)
    if good.mean() < 0.9:
        return False
    trace, wider_trace = cov[:, 0] + cov[:, 2], wider_cov[:, 0] + wider_cov[:, 2]
    noise = np.maximum(trace - wider_trace, 0.2 * trace)[good]
    return bool(np.sum(moved[good] ** 2) <= CONSISTENT_RATIO * np.sum(noise))


_PLANE_CACHE: dict[int, np.ndarray] = {}


def _plane_basis(r: int) -> np.ndarray:
    """((2r+1)^2, 3): an orthonormal basis of the planes over a flattened (2r+1)^2 patch."""
    if r not in _PLANE_CACHE:
        offs = np.arange(-r, r + 1)
        yy, xx = np.meshgrid(offs, offs, indexing="ij")
        _PLANE_CACHE[r] = np.linalg.qr(np.column_stack([np.ones(xx.size), xx.ravel(), yy.ravel()]))[0]
    return _PLANE_CACHE[r]


def square_noise_gray2(image: np.ndarray, grid: np.ndarray, square_px: float, light_plain: bool = True) -> float | None:
    """The image noise variance (gray levels^2) in the middle of the board's squares: in a patch
    of 0.3 square around each cell centre of the grid (rows, cols, 2), the variance left after
    fitting a plane (a light gradient is not noise); the mean of the dark and the light squares'
    medians, as a corner's window is half dark, half light. light_plain=False (ChArUco: markers
    fill the light squares): the dark squares' alone. None without a usable patch."""
    cells = 0.25 * (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:])
    parity = (np.add.outer(np.arange(cells.shape[0]), np.arange(cells.shape[1])) % 2).ravel()
    centres = cells.reshape(-1, 2)
    r = min(int(0.15 * square_px), MAX_NOISE_PATCH_HALF)
    h, w = image.shape
    with np.errstate(invalid="ignore"):
        usable = (np.isfinite(centres).all(axis=1) & (centres[:, 0] >= r) & (centres[:, 0] < w - r - 1)
                  & (centres[:, 1] >= r) & (centres[:, 1] < h - r - 1))
    if r < 1 or usable.sum() < 2:
        return None
    c, parity = np.rint(centres[usable]).astype(int), parity[usable]
    if len(c) > MAX_NOISE_CELLS:                      # spread over the board, a few dozen are plenty
        pick = np.linspace(0, len(c) - 1, MAX_NOISE_CELLS).astype(int)
        c, parity = c[pick], parity[pick]
    offs = np.arange(-r, r + 1)
    patches = image[c[:, 1, None, None] + offs[None, :, None], c[:, 0, None, None] + offs[None, None, :]]
    patches = patches.reshape(len(c), -1).astype(float)
    Q = _plane_basis(r)                                   # what a plane fit keeps: |p|^2 - |Q^T p|^2 is left
    var = ((patches ** 2).sum(axis=1) - ((patches @ Q) ** 2).sum(axis=1)) / ((2 * r + 1) ** 2 - 3)
    mean = patches.mean(axis=1)
    classes = [var[parity == k] for k in (0, 1) if (parity == k).any()]
    if len(classes) < 2:
        return median(var)
    dark_first = sorted(range(2), key=lambda k: median(mean[parity == k]))
    dark, light = var[parity == dark_first[0]], var[parity == dark_first[1]]
    if not light_plain:
        return median(dark)
    return 0.5 * (median(dark) + median(light))


class _WithCovariances(Protocol):
    """What covariance_columns reads of a detection (detection.Detection)."""

    @property
    def corner_cov_px2(self) -> np.ndarray | None: ...
    @property
    def n_corners(self) -> int: ...


def covariance_columns(detections: Sequence[_WithCovariances]) -> dict[str, Any]:
    """{"cov_uu_px2", "cov_uv_px2", "cov_vv_px2": [per corner]} over the detections' corners in
    order (an analysis' corner columns), None for corners without one; {} when none has any."""
    if not any(d.corner_cov_px2 is not None for d in detections):
        return {}
    cov = np.concatenate([d.corner_cov_px2 if d.corner_cov_px2 is not None else np.full((d.n_corners, 3), np.nan)
                          for d in detections])
    return {name: [float(f"{v:.4g}") if np.isfinite(v) else None for v in cov[:, k]]
            for k, name in enumerate(COVARIANCE_COLUMNS)}
