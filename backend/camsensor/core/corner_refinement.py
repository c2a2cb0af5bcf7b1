"""Sub-pixel refinement of located corners: a saddle-point fit in a window chosen from the
apparent square size, restarted from cv2.cornerSubPix where the start was too far off.

Measured on OpenCV's 13 left images with cv2.calibrateCamera(FIX_ASPECT_RATIO) as the oracle,
residual sigma per axis (u, v): classic corners unrefined 0.247/0.233 px, cornerSubPix with the
tutorials' fixed (11, 11) half-window 0.210/0.351 (two corners jump to a neighbouring edge),
cornerSubPix with a half-window of 0.3 x square 0.124/0.126, the detector (this fit, colour
offset removed) 0.115/0.115. On every set in tests/data (chessboards and
ChArUco) the result is no higher than the best of cornerSubPix over full windows 3x3..31x31
(winSize (1, 1)..(15, 15)) and of the bare saddle fit over window fractions 0.1..0.4
(bench/bench_corner_accuracy.py prints the table; tests/core/test_detection_accuracy.py checks
it). A corner whose start is further off than the window (classic's corner 50 of right12.jpg
starts 4.3 px away) is restarted from cornerSubPix in a larger window, see `refine`.
"""

from __future__ import annotations

from typing import Literal, overload

import numpy as np

from .corner_grid import grid_square_px, spacing_linf
from .opencv import cv2

__all__ = [
    "BORDER_WINDOW_FRACTION", "CHARUCO_WINDOW_FRACTION", "SADDLE_WINDOW_FRACTION", "bilinear_weights", "refine",
    "saddle_operator", "saddle_refine", "saddle_refine_windows", "subpix_windows", "window_fit",
]


# Window half-size as a fraction of the image's smallest corner spacing (Chebyshev distance
# to the nearest grid neighbour; one axis-aligned square window per image, see refine).
# A wider window averages more noise, and reaches further from the corner, where lens curvature,
# the neighbouring corners' blur and the colour-class offset (removed after the fit,
# colour_offset.py) grow. Bare saddle fit on the left images (residual sigma u/v, px): 0.1 ->
# 0.126/0.125, 0.15 -> 0.118/0.119, 0.2 -> 0.116/0.117, 0.25 -> 0.115/0.116, 0.3 -> 0.116/0.116,
# 0.35 -> 0.117/0.117. The whole detector (colour offset removed), 0.2 -> 0.25: left
# 0.1150/0.1157 -> 0.1146/0.1150, right 0.1196/0.1128 -> 0.1188/0.1114, studio 0.2970/0.1976 ->
# 0.2970/0.1968; rendered boards take the wider window of corner_uncertainty either way.
SADDLE_WINDOW_FRACTION = 0.25
# A corner whose window would cross the image border gets the largest that fits, down to this
# fraction of the spacing (the window the detector used before 0.25); closer ones are left out
BORDER_WINDOW_FRACTION = 0.2
# ChArUco: the markers fill the light squares, and a wider window reaches them (GoPro set, bare
# saddle fit: 0.15 -> 0.2379/0.1684, 0.2 -> 0.2381/0.1686, 0.25 -> 0.2459/0.1773; see charuco.py)
CHARUCO_WINDOW_FRACTION = 0.2
SADDLE_COARSE_FRACTION = 0.4   # the first restart of a corner the fit rejects or moves past its window
SUBPIX_WINDOW_FRACTION = 0.3   # the cornerSubPix restart for corners the saddle fit still rejects
REFINE_AGREE_PX = 1.0          # saddle fit vs that cornerSubPix restart: further apart, keep cornerSubPix

_FIT_CACHE: dict[int, np.ndarray] = {}


def saddle_operator(half: int) -> np.ndarray:
    """B ((2 half + 2)^2, 4 * 5): the weighted least-squares fit of
    z = a x^2 + b xy + c y^2 + d x + e y + f over a (2 half + 1)^2 window of offsets
    (Gaussian weights, sigma = half / 1.5), with the window sampled bilinearly at a
    fractional position (gx, gy) inside a (2 half + 2)^2 integer patch. Sampling and fit
    are both linear, so patch @ B gives, for each of the four bilinear weights
    [(1-gx)(1-gy), gx(1-gy), (1-gx)gy, gx gy], the (a, b, c, d, e) of the patch shifted
    by (0,0), (0,1), (1,0), (1,1); the weighted sum of the four is the fit."""
    if half not in _FIT_CACHE:
        n = 2 * half + 1
        yy, xx = np.mgrid[-half:half + 1, -half:half + 1]
        x, y = xx.ravel().astype(np.float64), yy.ravel().astype(np.float64)
        w = np.exp(-(x * x + y * y) / (2 * (half / 1.5) ** 2))
        A = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], 1)
        P = (np.linalg.pinv(A * w[:, None]) * w[None, :])[:5]           # (5, n^2): window -> coefficients
        B = np.zeros((4, n + 1, n + 1, 5))
        for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            B[k, dy:dy + n, dx:dx + n] = P.T.reshape(n, n, 5)
        _FIT_CACHE[half] = np.ascontiguousarray(B.transpose(1, 2, 0, 3).reshape((n + 1) ** 2, 20))
    return _FIT_CACHE[half]


@overload
def window_fit(image: np.ndarray, points_px: np.ndarray, half: int,
               derivatives: Literal[False] = False) -> np.ndarray: ...
@overload
def window_fit(image: np.ndarray, points_px: np.ndarray, half: int,
               derivatives: Literal[True]) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def window_fit(image: np.ndarray, points_px: np.ndarray, half: int,
               derivatives: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 5) coefficients (a, b, c, d, e) of the quadratic fitted (`saddle_operator`) to the
    (2 half + 1)^2 window sampled bilinearly around each point (N, 2); offsets from the point.
    derivatives: also their change per pixel of window shift in u and in v ((N, 5) each), the
    bilinear sampling's own slope (the window moved across one pixel)."""
    B = saddle_operator(half)
    h, w = image.shape
    base = np.floor(points_px).astype(np.int64)
    g = points_px - base                                                # (gx, gy), the same for the whole window
    x, y = base[:, 0] - half, base[:, 1] - half                         # each patch's top-left pixel
    n = 2 * half + 2
    if len(base) and x.min() >= 0 and y.min() >= 0 and x.max() + n <= w and y.max() + n <= h:
        # each patch a block of the image's n x n windows: one gather of whole rows, 2-3x faster
        # than indexing the flattened image pixel by pixel
        patch = _blocks(image, n)[y, x].reshape(len(points_px), -1)
    else:   # near the border: clamp (the fit then rejects or ignores the repeated pixels)
        span = np.arange(n)
        ys = np.clip(y[:, None] + span[None], 0, h - 1)[:, :, None]
        xs = np.clip(x[:, None] + span[None], 0, w - 1)[:, None, :]
        patch = image[ys, xs].reshape(len(points_px), -1)
    shifted = _product(patch.astype(np.float64), B).reshape(len(points_px), 4, 5)
    if not derivatives:
        coef: np.ndarray = np.einsum("nk,nkc->nc", bilinear_weights(g), shifted)
        return coef
    # the four weights, and their change per pixel of shift in u and in v, in one product
    gx, gy = g[:, :1], g[:, 1:2]
    weights = np.concatenate([bilinear_weights(g), gy - 1, 1 - gy, -gy, gy, gx - 1, -gx, 1 - gx, gx], axis=1)
    out = weights.reshape(-1, 3, 4) @ shifted
    return out[:, 0], out[:, 1], out[:, 2]


def _blocks(image: np.ndarray, n: int) -> np.ndarray:
    """The read-only view (h - n + 1, w - n + 1, n, n) of every n x n block of a 2-D image: block
    [y, x] is image[y:y + n, x:x + n]. Built directly on a C-contiguous image's buffer (np.ndarray:
    a few us; as_strided, the general way, costs about 20 us, per window fit)."""
    h, w = image.shape
    s0, s1 = image.strides
    shape, strides = (h - n + 1, w - n + 1, n, n), (s0, s1, s0, s1)
    if not image.flags.c_contiguous:
        return np.lib.stride_tricks.as_strided(image, shape, strides, writeable=False)
    view = np.ndarray(shape, image.dtype, image, 0, strides)
    view.flags.writeable = False
    return view


def _product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b in blocks of rows small enough that OpenBLAS runs each on this thread: above about
    0.5 M multiply-adds it starts its own threads, which on a busy machine wait for a core (0.12 ms
    became 26 ms for 156 corners in a 15x15 window at load 10)."""
    rows = max(1, 250_000 // max(1, b.shape[0] * b.shape[1]))
    if len(a) <= rows:
        ab: np.ndarray = a @ b
        return ab
    return np.concatenate([a[i:i + rows] @ b for i in range(0, len(a), rows)])


def bilinear_weights(g: np.ndarray) -> np.ndarray:
    """(N, 4) weights of the integer patch shifted by (0,0), (0,1), (1,0), (1,1) for fractional
    positions g (N, 2) = (gx, gy): `saddle_operator`'s order."""
    gx, gy = g[:, 0], g[:, 1]
    hx, hy = 1 - gx, 1 - gy
    weights: np.ndarray = np.stack([hx * hy, gx * hy, hx * gy, gx * gy], axis=1)
    return weights


def saddle_refine(image: np.ndarray, corners_px: np.ndarray, half: int,
                  iterations: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Move each corner to the saddle point of a quadratic fitted to the image around it.

    A chessboard corner is a saddle of the intensity surface, and the surface is even
    about it (opposite quadrants share a colour), so a fit over a window centred on the
    true corner has no linear term. The window is sampled (bilinearly) centred on the
    current estimate, which makes that the unique fixed point: the result does not
    depend on where the iteration started (issue 6: the reduced-image path lands on
    the same corners). Returns (corners (N, 2), ok (N,)); a corner is not ok when the
    fit is not a saddle or its saddle leaves the window.
    """
    h, w = image.shape
    p = corners_px.astype(np.float64).copy()
    ok = np.ones(len(p), bool)
    active = np.arange(len(p))            # corners still moving; the others are done
    for _ in range(iterations):
        if active.size == 0:
            break
        coef = window_fit(image, p[active], half)
        a, b, c, d, e = coef.T
        det = 4 * a * c - b * b
        with np.errstate(divide="ignore", invalid="ignore"):
            sx = (b * e - 2 * c * d) / det               # solves [[2a, b], [b, 2c]] s = -[d, e]
            sy = (b * d - 2 * a * e) / det
        bad = ~(det < 0) | ~(np.abs(sx) <= half) | ~(np.abs(sy) <= half)
        ok[active[bad]] = False                          # not a saddle here: stays where it is, not ok
        step = np.stack([sx, sy], 1)[~bad]
        moving = active[~bad]
        p[moving] += step
        active = moving[np.abs(step).max(axis=1) >= 1e-3]
    inside = (p[:, 0] >= 0) & (p[:, 0] <= w - 1) & (p[:, 1] >= 0) & (p[:, 1] <= h - 1)
    return p, ok & inside


def saddle_refine_windows(image: np.ndarray, corners_px: np.ndarray,
                          halves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`saddle_refine` with one window half-size per corner (`halves` (N,) ints): one call
    per distinct size (a few per image)."""
    out, ok = corners_px.astype(np.float64).copy(), np.zeros(len(corners_px), bool)
    for half in _distinct(halves):
        m = halves == half
        out[m], ok[m] = saddle_refine(image, corners_px[m], int(half))
    return out, ok


def _distinct(halves: np.ndarray) -> list[int]:
    """The distinct window half-sizes, ascending. Not np.unique: its first call imports numpy.ma
    (about 20 ms of CPU, a tenth of a VGA set's detection)."""
    return sorted(set(np.asarray(halves).tolist()))


def subpix_windows(image: np.ndarray, corners_px: np.ndarray, halves: np.ndarray) -> np.ndarray:
    """cv2.cornerSubPix with winSize (half, half), i.e. a (2 half + 1)^2 window, per corner."""
    out = corners_px.astype(np.float64).copy()
    for half in _distinct(halves):
        m = halves == half
        sub = cv2.cornerSubPix(image, corners_px[m].astype(np.float32).reshape(-1, 1, 2), (int(half), int(half)),
                               (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-3))
        out[m] = sub.reshape(-1, 2)
    return out


def refine(image: np.ndarray, grid: np.ndarray, fraction: float = SADDLE_WINDOW_FRACTION,
           room_px: np.ndarray | None = None) -> tuple[np.ndarray, float, np.ndarray] | tuple[None, None, None]:
    """Refine a (rows, cols, 2) grid (NaN = missing) at full resolution.

    Each corner gets a saddle-point fit (`saddle_refine`) in a window whose half-size is
    `fraction` (chessboards `SADDLE_WINDOW_FRACTION`, ChArUco `CHARUCO_WINDOW_FRACTION`) of the
    image's smallest spacing (Chebyshev distance from a
    corner to its nearest grid neighbour), so no window reaches a neighbouring corner.
    A corner the fit rejects, or moves by more than its half-window (the start lay
    outside the window around the true corner, so the fit may have walked to another
    point), is fitted again in a window of `SADDLE_COARSE_FRACTION` of the spacing and then
    in the normal one; one that still does not settle is started from cv2.cornerSubPix in a
    larger window (`SUBPIX_WINDOW_FRACTION` of the spacing) and fitted again; if the two
    still disagree by more than `REFINE_AGREE_PX` the cornerSubPix value is kept.
    room_px (rows, cols): the largest half-size each corner's window may have (a corner near the
    image border gets the largest window that fits inside it, at least 2 px).

    Returns (corners (N, 2) of the present corners in row-major order, square_px, the window
    half-size of each (N,) ints px), or (None, None, None) when fewer than half of the corners refine.
    """
    present = np.isfinite(grid).all(axis=2).ravel()
    spacing = spacing_linf(grid).ravel()[present]
    finite = np.isfinite(spacing)
    if not finite.any():
        return None, None, None
    # One window per image from its smallest spacing (a window that reaches a neighbouring
    # corner or a ChArUco marker biases the fit, a smaller one only averages less noise).
    # Measured against per-corner windows (0.2 x each corner's own spacing): left 0.115/0.116
    # vs 0.115/0.116, studio 0.297/0.198 vs 0.297/0.197, GoPro 0.238/0.169 vs 0.242/0.174 px.
    spacing = np.full(len(spacing), spacing[finite].min())
    halves = np.maximum(2, (fraction * spacing).astype(int))
    if room_px is not None:
        halves = np.maximum(2, np.minimum(halves, np.asarray(room_px).ravel()[present])).astype(int)
    start = grid.reshape(-1, 2)[present]
    corners, ok = saddle_refine_windows(image, start, halves)
    redo = ~ok | (np.abs(corners - start).max(axis=1) > halves)
    if redo.any():
        if redo.sum() > 0.5 * len(redo):
            return None, None, None
        # First a saddle fit in a window twice as large (it reaches a start up to ~0.4 of the
        # spacing off: the classic detector's corners are 2-3 px off on blurred 14 px squares,
        # where cornerSubPix is pulled further off), then the fit in the normal window.
        wide_halves = np.maximum(2, (SADDLE_COARSE_FRACTION * spacing[redo]).astype(int))
        wide, ok_wide = saddle_refine_windows(image, start[redo], wide_halves)
        fine, ok_fine = saddle_refine_windows(image, wide, halves[redo])
        settled = ok_wide & ok_fine & (np.abs(fine - wide).max(axis=1) <= halves[redo])
        corners[np.flatnonzero(redo)[settled]] = fine[settled]
        redo[np.flatnonzero(redo)[settled]] = False
    if redo.any():
        # Still not: cornerSubPix in a larger window, then the fit; if the two disagree the
        # cornerSubPix value is kept.
        sub_halves = np.maximum(2, (SUBPIX_WINDOW_FRACTION * spacing[redo]).astype(int))
        coarse = subpix_windows(image, start[redo], sub_halves)
        fine, ok_fine = saddle_refine_windows(image, coarse, halves[redo])
        agree = ok_fine & (np.abs(fine - coarse).max(axis=1) <= REFINE_AGREE_PX)
        corners[redo] = np.where(agree[:, None], fine, coarse)
    return corners, grid_square_px(grid), halves
