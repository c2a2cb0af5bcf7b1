"""Checks on a located chessboard grid: is it regular, is it the whole board (no checker
pattern continuing beyond its outer corners), and which of its corners is corner 0 (the
canonical ordering, see `detection.detect`).
"""

from __future__ import annotations

import math

import numpy as np

from .corner_grid import extend_grid
from .opencv import cv2

MAX_IRREGULARITY = 0.3         # see irregularity


def irregularity(grid: np.ndarray) -> float:
    """Largest second difference along rows and columns, relative to the local spacing.

    Lens distortion and perspective bend a true grid only a little (<= 0.22 on the
    strongly distorted OpenCV left/right images); a wrong-size SB result that skips
    squares scores 0.3 and more.
    """
    worst = 0.0
    for g in (grid, grid.transpose(1, 0, 2)):
        if g.shape[1] >= 3:
            second = np.linalg.norm(g[:, :-2] + g[:, 2:] - 2 * g[:, 1:-1], axis=2)
            spacing = 0.5 * (np.linalg.norm(g[:, 1:-1] - g[:, :-2], axis=2) + np.linalg.norm(g[:, 2:] - g[:, 1:-1], axis=2))
            worst = max(worst, float((second / np.maximum(spacing, 1e-9)).max()))
    return worst
_SAMPLE_OFFSETS = np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], np.float64)   # 3x3, centre at 4


def sample_mean(image: np.ndarray, points_px: np.ndarray, radius_px: float) -> np.ndarray:
    """Mean intensity of up to 3x3 bilinear samples within radius_px of each point (those
    inside the image); NaN where the point itself is outside the image."""
    pts = points_px[:, None, :] + radius_px * _SAMPLE_OFFSETS[None]
    h, w = image.shape
    inside = (pts[..., 0] >= 0) & (pts[..., 0] <= w - 1) & (pts[..., 1] >= 0) & (pts[..., 1] <= h - 1)
    inside &= np.isfinite(pts).all(axis=2)
    safe = np.where(inside[..., None], pts, 0.0).astype(np.float32)
    vals = cv2.remap(image, safe[..., 0], safe[..., 1], cv2.INTER_LINEAR).astype(np.float64)
    with np.errstate(invalid="ignore"):
        out = np.where(inside, vals, 0.0).sum(axis=1) / inside.sum(axis=1)
    out[~inside[:, 4]] = np.nan                      # offset 4 is the centre
    return out


def canonical_grid(image: np.ndarray, grid: np.ndarray, square_px: float) -> np.ndarray:
    """Reorder a (rows, cols, 2) chessboard grid (`square_px`: its grid_square_px) to the canonical
    ordering (see `detect`)."""
    rows, cols = grid.shape[:2]
    # Right-handed board frame seen from the front: the image of +x (along a row) turned
    # towards the image of +y (down the columns) is clockwise on screen (y points down).
    x = grid[0, -1] - grid[0, 0]
    y = grid[-1, 0] - grid[0, 0]
    if x[0] * y[1] - x[1] * y[0] < 0:
        grid = grid[:, ::-1]
    candidates = [grid, grid[::-1, ::-1]]                   # identity and 180 degrees
    if (cols + rows) % 2 == 1:
        # The inner squares next to corner 0 and next to the last corner have opposite
        # colours; pick the candidate whose first square is the dark one.
        first = grid[:2, :2].reshape(-1, 2).mean(axis=0)
        last = grid[-2:, -2:].reshape(-1, 2).mean(axis=0)
        radius = 0.15 * square_px
        i_first, i_last = sample_mean(image, np.stack([first, last]), radius)
        if np.isfinite(i_first) and np.isfinite(i_last):
            return np.ascontiguousarray(candidates[0] if i_first <= i_last else candidates[1])
    elif cols == rows:
        t = grid.transpose(1, 0, 2)                          # 90-degree turns keep handedness
        candidates += [t[:, ::-1], t[::-1, :]]
    # Symmetric board: rows closest to running left-to-right in the image.
    def row_angle(g):
        v = g[:, -1].mean(axis=0) - g[:, 0].mean(axis=0)
        return abs(math.atan2(v[1], v[0]))
    return np.ascontiguousarray(min(candidates, key=row_angle))


def grid_extension(image: np.ndarray, grid: np.ndarray, square_px: float,
                    max_rings: int = 6) -> tuple[int, int] | None:
    """If the found grid (`square_px`: its grid_square_px) is part of a larger chessboard,
    (extra cols, extra rows); else None.

    Beyond the grid's outermost corners lies one ring of border squares, then the
    board's margin. A second ring of squares that alternate in colour, in opposite
    phase to the border squares, means the board has more corners than asked for.
    """
    rows, cols = grid.shape[:2]
    radius = 0.15 * square_px

    def rings(n):
        """Square centres of rings 1..n on each side: {side: [(rows or cols) + 1 points] * n}."""
        ext = extend_grid(grid, n)                 # grid corner (i, j) at ext[j + n, i + n]
        centres = 0.25 * (ext[:-1, :-1] + ext[1:, :-1] + ext[:-1, 1:] + ext[1:, 1:])  # square (i, j) at [j + n, i + n]
        ys, xs = slice(n - 1, n + rows), slice(n - 1, n + cols)
        return {"left": [centres[ys, n - k] for k in range(1, n + 1)],
                "right": [centres[ys, n + cols - 2 + k] for k in range(1, n + 1)],
                "top": [centres[n - k, xs] for k in range(1, n + 1)],
                "bottom": [centres[n + rows - 2 + k, xs] for k in range(1, n + 1)]}

    def continues(inner, outer):
        # The board goes on: squares alternate with comparable contrast, colours opposite to the ring inside.
        good = np.isfinite(inner) & np.isfinite(outer)
        if good.sum() < 3:
            return False
        a, b = outer[good] - outer[good].mean(), inner[good] - inner[good].mean()
        contrast_outer = np.abs(np.diff(outer[good])).mean()
        contrast_inner = np.abs(np.diff(inner[good])).mean()
        return bool(contrast_inner > 0 and contrast_outer >= 0.4 * contrast_inner
                    and np.dot(a, b) <= -0.5 * np.linalg.norm(a) * np.linalg.norm(b))

    # Rings 1 and 2 of all four sides in one sampling call (the common, cheap case).
    first = rings(2)
    sides = list(first)
    pts = np.concatenate([np.concatenate(first[side]) for side in sides])
    values = sample_mean(image, pts, radius)
    extra, offset, deeper = {}, 0, []
    for side in sides:
        n = len(first[side][0])
        inner, outer = values[offset:offset + n], values[offset + n:offset + 2 * n]
        offset += 2 * n
        extra[side] = int(continues(inner, outer))
        if extra[side]:
            deeper.append(side)
    if deeper:                                      # rare: follow the board outwards
        far = rings(max_rings + 1)
        for side in deeper:
            inner = sample_mean(image, far[side][1], radius)
            for k in range(2, max_rings + 1):
                outer = sample_mean(image, far[side][k], radius)
                if not continues(inner, outer):
                    break
                extra[side] += 1
                inner = outer
    dx, dy = extra["left"] + extra["right"], extra["top"] + extra["bottom"]
    return (dx, dy) if dx or dy else None
