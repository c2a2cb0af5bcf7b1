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
    "blend_wider_window", "corner_covariances", "corner_noise_gray2", "square_noise_gray2",
    "covariance_columns",
]

# The wider window tried, as a fraction of the smallest corner spacing (corner_refinement's is
# 0.25 for chessboards, 0.2 for ChArUco), and the scores (its corners' move against the image
# noise's share of it) over which its weight falls from 1 to 0 (see blend_wider_window: rendered
# boards score 0.8-15, the least real image in tests/data 61).
WIDER_FRACTION = 0.4
BLEND_SCORES = (3.0, 30.0)
MAX_NOISE_CELLS = 48     # squares whose middle the image noise is measured in
MAX_NOISE_PATCH_HALF = 6  # px: a 13x13 patch in each holds plenty of samples
MAX_WIDENED_HALF = 12     # px: a base window this large already averages the noise (12-16 MP images)
_GRAM_CACHE: dict[tuple[int, int, int, int], np.ndarray] = {}


def corner_noise_gray2(image: np.ndarray, corners_px: np.ndarray, ids: np.ndarray, board: BoardSpec,
                       square_px: float | None) -> float | None:
    """The image noise variance around a board's refined corners (`square_noise_gray2`)."""
    if len(corners_px) == 0 or not square_px:
        return None
    return square_noise_gray2(image, id_grid(corners_px, ids, board), square_px, light_plain=board.type == "chessboard")


def corner_covariances(image: np.ndarray, corners_px: np.ndarray, half: int | np.ndarray,
                       noise_gray2: float) -> tuple[np.ndarray, np.ndarray]:
    """((N, 3) [var_u, cov_uv, var_v] px^2, J (N, 2, 2)) of each refined corner (N, 2) for the
    window half-size `half` the refinement used (one, or one per corner: `refine` returns them) and
    the image noise `noise_gray2`.

    J is the change of the fit's (d, e) as the window moves across one pixel (`window_fit`'s
    derivatives), not the fitted quadratic's Hessian: a corner is no quadratic, and the Hessian
    predicts 10-30% too little scatter on rendered boards."""
    corners_px = np.asarray(corners_px, dtype=float)
    halves = np.broadcast_to(np.asarray(half, dtype=int), (len(corners_px),))
    cov, J = np.empty((len(corners_px), 3)), np.empty((len(corners_px), 2, 2))
    for h in sorted(set(halves.tolist())):          # corners near the image border: a smaller window
        m = halves == h
        J[m] = _jacobian(image, corners_px[m], h)[1]
        cov[m] = _covariances(J[m], corners_px[m], h, noise_gray2)
    return cov, J


def _covariances(J: np.ndarray, corners_px: np.ndarray, half: int, noise_gray2: float) -> np.ndarray:
    """`corner_covariances` from J (N, 2, 2) = d(d, e) / d(u, v)."""
    Jinv = _inverse(J)
    return _columns(_propagate(_shared_gram(corners_px, half, corners_px, half), Jinv, Jinv, noise_gray2))


def _propagate(gram: np.ndarray, Ainv: np.ndarray, Binv: np.ndarray, noise_gray2: float) -> np.ndarray:
    """(N, 2, 2) E[error_a error_b^T] px^2 of two fits with (d, e) = M g and J^-1 Ainv, Binv, from
    gram = M_a M_b^T: white noise n moves the corners by -J^-1 M n."""
    cov: np.ndarray = noise_gray2 * Ainv @ gram @ Binv.transpose(0, 2, 1)
    return cov


def _inverse(J: np.ndarray) -> np.ndarray:
    """(N, 2, 2) inverses, written out (NaN where singular)."""
    inverse = np.empty_like(J)
    inverse[:, 0, 0], inverse[:, 1, 1] = J[:, 1, 1], J[:, 0, 0]
    inverse[:, 0, 1], inverse[:, 1, 0] = -J[:, 0, 1], -J[:, 1, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        inverse /= (J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0])[:, None, None]
    return inverse


def _columns(cov: np.ndarray) -> np.ndarray:
    """(N, 3) [var_u, cov_uv, var_v] of (N, 2, 2) matrices, the off-diagonal symmetrised."""
    return np.column_stack([cov[:, 0, 0], 0.5 * (cov[:, 0, 1] + cov[:, 1, 0]), cov[:, 1, 1]])


def _matrices(cov: np.ndarray) -> np.ndarray:
    """(N, 2, 2) of (N, 3) [var_u, cov_uv, var_v]."""
    return cov[:, [0, 1, 1, 2]].reshape(-1, 2, 2)


def _jacobian(image: np.ndarray, corners_px: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray]:
    """(the fit's coefficients (N, 5), J (N, 2, 2) = d(d, e) / d(u, v)) at each corner."""
    coef, d_du, d_dv = window_fit(image, corners_px, half, derivatives=True)
    return coef, np.stack([d_du[:, 3:5], d_dv[:, 3:5]], axis=2)


def _gram(a_half: int, b_half: int, ox: int, oy: int) -> np.ndarray:
    """(16, 4): over the pixels two windows share, sum of B_a[:, k, j] B_b[:, l, j'] for the four
    shifted operators k, l of each (`saddle_operator`) and the (d, e) columns j, j'; window a's
    patch has its top-left pixel at (ox, oy) in window b's."""
    key = (a_half, b_half, ox, oy)
    if key not in _GRAM_CACHE:
        na, nb = 2 * a_half + 2, 2 * b_half + 2
        Ba = saddle_operator(a_half).reshape(na, na, 4, 5)[..., 3:5]
        Bb = saddle_operator(b_half).reshape(nb, nb, 4, 5)[..., 3:5]
        x0, x1, y0, y1 = max(ox, 0), min(ox + na, nb), max(oy, 0), min(oy + na, nb)
        gram = np.zeros((4, 4, 2, 2))
        if x0 < x1 and y0 < y1:
            gram = np.einsum("yxkj,yxlm->kljm", Ba[y0 - oy:y1 - oy, x0 - ox:x1 - ox], Bb[y0:y1, x0:x1])
        _GRAM_CACHE[key] = gram.reshape(16, 4)
    return _GRAM_CACHE[key]


def _shared_gram(a_px: np.ndarray, a_half: int, b_px: np.ndarray, b_half: int) -> np.ndarray:
    """(N, 2, 2) M_a M_b^T of each corner's fits in two windows (the same window twice: M M^T),
    summed over the pixels the windows share, each sampled bilinearly at its corner (`_gram` of
    the integer patches, weighted by both corners' bilinear weights)."""
    base_a = np.floor(a_px).astype(np.int64)
    weights_a = bilinear_weights(a_px - base_a)
    if b_px is a_px and b_half == a_half:                           # one window: M M^T, one offset
        pairs = (weights_a[:, :, None] * weights_a[:, None, :]).reshape(-1, 16)
        same: np.ndarray = (pairs @ _gram(a_half, a_half, 0, 0)).reshape(-1, 2, 2)
        return same
    base_b = np.floor(b_px).astype(np.int64)
    pairs = (weights_a[:, :, None] * bilinear_weights(b_px - base_b)[:, None, :]).reshape(-1, 16)
    offset = (base_a - a_half) - (base_b - b_half)                  # window a's patch in window b's
    # grouped by offset (a few per image) through a sort: np.unique's first call imports numpy.ma
    key = (offset[:, 0] - offset[:, 0].min()) * (1 + int(np.ptp(offset[:, 1]))) + offset[:, 1] - offset[:, 1].min()
    order = np.argsort(key, kind="stable")
    starts = np.flatnonzero(np.diff(key[order], prepend=-1))
    gram = np.empty((len(offset), 4))
    for start, stop in zip(starts, [*starts[1:], len(order)], strict=True):
        rows = order[start:stop]
        ox, oy = offset[rows[0]]
        gram[rows] = pairs[rows] @ _gram(a_half, b_half, int(ox), int(oy))
    return gram.reshape(-1, 2, 2)


def blend_wider_window(image: np.ndarray, corners_px: np.ndarray, ids: np.ndarray, board: BoardSpec,
                       halves: np.ndarray, cov_px2: np.ndarray, J: np.ndarray,
                       noise_gray2: float) -> tuple[np.ndarray, np.ndarray]:
    """(corners, covariances): the corners moved toward a wider window's fit by as much as
    its agreement with the narrower window allows, and their covariances. halves, cov_px2, J: each
    corner's window half-size, covariance and J in it (`corner_covariances`).

    A wider window averages more noise away, and reaches further from the corner, where the
    pattern stops being a clean X (neighbouring edges, lens curvature, JPEG, the colour-class
    offset that grows with the window). The wider window (WIDER_FRACTION of the spacing) refits
    the corners (two steps of the fit from the narrower corners: they start within the noise of
    its fixed point). Its score is sum |moved|^2 over the corners against the variance the image
    noise alone gives the move (C_n + C_w - C_nw - C_nw^T, with the two fits' cross-covariance
    C_nw from the pixels their windows share; about 1 where the two windows see the same clean
    corner). The corners become (1 - w) narrow + w wider, w falling from 1 to 0 as the score grows
    across BLEND_SCORES, linearly in its logarithm; their covariance is
    (1 - w)^2 C_n + w^2 C_w + w (1 - w) (C_nw + C_nw^T). A hard switch at one score made the
    corners of a pose whose score sits near it take one window or the other by the noise seed, and
    their scatter over seeds then carried the two windows' difference (1.27 / 1.60 times the
    prediction on one rendered pose).

    Rendered boards (pure noise) score 0.8-15 and take the wider window wholly or in part; every
    image of every real set in tests/data scores 61 or more (medians 122-5200) and keeps the base
    window: its corners are limited by the image's departures from a clean corner, not by its
    noise. A base window of MAX_WIDENED_HALF px or more (large images) averages hundreds of pixels
    already and is kept as it is.
    """
    spacing = spacing_linf(id_grid(corners_px, ids, board))
    finite = np.isfinite(spacing)
    half = int(np.max(halves))
    if not finite.any() or half >= MAX_WIDENED_HALF:
        return corners_px, cov_px2
    wider = max(2, int(WIDER_FRACTION * float(spacing[finite].min())))
    # corners whose wider window would leave the image keep the narrower one (a window cut by
    # the border biases the fit), as do those the border already narrowed
    h, w = image.shape
    margin = np.minimum(np.minimum(corners_px[:, 0], w - 1 - corners_px[:, 0]),
                        np.minimum(corners_px[:, 1], h - 1 - corners_px[:, 1]))
    inside = (margin >= wider + 1) & (np.asarray(halves) == half)
    if wider <= half or inside.mean() < 0.5:
        return corners_px, cov_px2
    narrow, narrow_inv, narrow_cov = corners_px[inside], _inverse(J[inside]), _matrices(cov_px2[inside])
    moved, J_wider = narrow.copy(), np.full((len(narrow), 2, 2), np.nan)
    good = np.ones(len(narrow), bool)
    for _ in range(2):
        coef, J_wider[good] = _jacobian(image, moved[good], wider)
        moved[good] += _saddle_step(coef)
        good = np.isfinite(moved).all(axis=1)
        if good.mean() < 0.9:             # more than a tenth of the corners no saddle: not this window
            return corners_px, cov_px2
        n_px, w_px, n_inv, w_inv = narrow[good], moved[good], narrow_inv[good], _inverse(J_wider[good])
        cov_n = narrow_cov[good]
        cov_w = _propagate(_shared_gram(w_px, wider, w_px, wider), w_inv, w_inv, noise_gray2)
        cross = _propagate(_shared_gram(n_px, half, w_px, wider), n_inv, w_inv, noise_gray2)
        both = cross + cross.transpose(0, 2, 1)
        weight = _wider_weight(w_px - n_px, cov_n + cov_w - both)
        if weight == 0.0:                 # most real images stop after the first step
            return corners_px, cov_px2
    keep, fitted = 1.0 - weight, np.flatnonzero(inside)[good]   # a corner the wider fit lost keeps the narrower one
    corners_px, cov_px2 = corners_px.copy(), cov_px2.copy()
    corners_px[fitted] = keep * n_px + weight * w_px
    cov_px2[fitted] = _columns(keep ** 2 * cov_n + weight ** 2 * cov_w + keep * weight * both)
    return corners_px, cov_px2


def _saddle_step(coef: np.ndarray) -> np.ndarray:
    """(N, 2) the saddle fit's step from its coefficients (a, b, c, d, e), as `saddle_refine`
    takes it; NaN where the fit is no saddle."""
    a, b, c, d, e = coef.T
    det = 4 * a * c - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.stack([(b * e - 2 * c * d) / det, (b * d - 2 * a * e) / det], axis=1)
    step[~(det < 0)] = np.nan
    return step


def _wider_weight(moved: np.ndarray, move_cov: np.ndarray) -> float:
    """The wider window's weight in [0, 1] from the score: sum |moved|^2 over the corners against
    the sum of the traces of the move's covariance (N, 2, 2) under the image noise alone."""
    score = float(np.sum(moved ** 2) / np.sum(move_cov[:, 0, 0] + move_cov[:, 1, 1]))
    low, high = BLEND_SCORES
    return float(np.clip(np.log(high / max(score, 1e-12)) / np.log(high / low), 0.0, 1.0))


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
