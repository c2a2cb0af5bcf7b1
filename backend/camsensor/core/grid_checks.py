"""Checks on a located chessboard grid: is it regular, is it the whole board (no checker
pattern continuing beyond its outer corners), and which of its corners is corner 0 (the
canonical ordering, see `detection.detect`).
"""

from __future__ import annotations

import math

import numpy as np

from .board import BoardSpec
from .corner_grid import extend_grid
from .corner_refinement import SADDLE_WINDOW_FRACTION, refine, saddle_refine
from .opencv import cv2
from .order_stats import median

__all__ = [
    "MAX_IRREGULARITY", "canonical_grid", "chessboard_grid_problem", "grid_extension", "irregularity",
    "measured_board_size", "pattern_beyond", "sample_mean",
]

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
            ratio = second / np.maximum(spacing, 1e-9)
            if np.isfinite(ratio).any():                       # NaN: a missing corner (cut by the border)
                worst = max(worst, float(np.nanmax(ratio)))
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
        out: np.ndarray = np.where(inside, vals, 0.0).sum(axis=1) / inside.sum(axis=1)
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
    def row_angle(g: np.ndarray) -> float:
        v = g[:, -1].mean(axis=0) - g[:, 0].mean(axis=0)
        return abs(math.atan2(v[1], v[0]))
    return np.ascontiguousarray(min(candidates, key=row_angle))


def chessboard_grid_problem(image: np.ndarray, grid: np.ndarray,
                            square_px: float) -> tuple[str | None, tuple[int, int] | None]:
    """(what is wrong with a grid (rows, cols, 2) of refined corners as a whole chessboard's inner
    corners, or None; (extra cols, extra rows) when the checker pattern continues beyond it).

    Three checks, on one sampling of the image:
    - the cells (the squares between four neighbouring corners) alternate dark and light: each
      differs from the mean of its edge neighbours by a quarter of the board's contrast at least,
      on the side its parity says, for 90% of the cells (a light gradient does not matter). A
      lattice of one colour class of corners, or a grid that skips squares, has its cell centres
      on corners or edges, all mid-gray: findChessboardCornersSB fitting a wrong size returns such;
    - the outer squares surround it: on each side in view the last row of cells continues into a
      ring of squares (a grid with a row of points on the board's edge, where the outer squares
      meet the margin, has the margin there);
    - nothing beyond them: a second ring of squares alternating in opposite phase means the board
      has more corners (`grid_extension` then measures how many).
    """
    radius = RING_SAMPLE_RADIUS * square_px
    cells = 0.25 * (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:])
    r, c = cells.shape[:2]
    ext = extend_grid(grid, 2)                                   # grid corner (j, i) at ext[j + 2, i + 2]
    rings = {side: _rings_of(ext, side) for side in _SIDES}
    pts = np.concatenate([cells.reshape(-1, 2)] + [np.concatenate(rings[side]) for side in _SIDES])
    values = sample_mean(image, pts, radius)
    cell_values, offset = values[:r * c].reshape(r, c), r * c
    if not _cells_alternate(cell_values, _contrast_under(image, grid)):
        return (f"its {grid.shape[1]}x{grid.shape[0]} grid's squares do not alternate in colour (a grid skipping "
                f"squares: check the board size)"), None
    sides_continue = []
    for side in _SIDES:
        n = len(rings[side][0])
        ring1, ring2 = values[offset:offset + n], values[offset + n:offset + 2 * n]
        offset += 2 * n
        last = _as_bottom(cell_values, side)[-1]                    # the cells along that side
        if np.isfinite(ring1[1:-1]).sum() >= max(3, 0.6 * len(last)) and not _continues(last, ring1[1:-1]):
            return (f"its {grid.shape[1]}x{grid.shape[0]} grid ends on the board's edge, not at its outer squares "
                    f"(a row or column too many: check the board size)"), None
        if _continues(ring1, ring2):
            sides_continue.append(side)
    if not sides_continue:
        return None, None
    return None, grid_extension(image, grid, square_px, sides=sides_continue)


def _cells_alternate(values: np.ndarray, contrast: float) -> bool:
    r, c = values.shape
    if r * c < 4:
        return True
    padded = np.pad(values, 1, constant_values=np.nan)
    neighbours = np.stack([padded[:-2, 1:-1], padded[2:, 1:-1], padded[1:-1, :-2], padded[1:-1, 2:]])
    known = np.isfinite(neighbours)
    count = known.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        around = np.where(known, neighbours, 0.0).sum(axis=0) / count   # a cell without neighbours: NaN
    local = values - around
    good = np.isfinite(local)
    if good.sum() < 4:
        return True
    parity = np.where((np.add.outer(np.arange(r), np.arange(c)) % 2) == 0, 1.0, -1.0)
    signed = (local * parity)[good]
    signed *= np.sign(median(signed)) or 1.0                    # which parity is dark does not matter here
    return bool(contrast > 0 and np.mean(signed > 0.25 * contrast) >= 0.9)


def _contrast_under(image: np.ndarray, grid: np.ndarray) -> float:
    """The spread (5th to 95th percentile) of the gray levels in the grid's bounding box: the
    board's dark-to-light contrast, whatever the grid's cells are."""
    pts = grid.reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    h, w = image.shape
    (u0, v0), (u1, v1) = np.clip(np.floor(pts.min(axis=0)), 0, None).astype(int), np.ceil(pts.max(axis=0)).astype(int)
    box = image[v0:min(v1, h - 1) + 1, u0:min(u1, w - 1) + 1]
    step = max(1, int(math.sqrt(box.size / 4000)))                   # ~4000 pixels are plenty for two percentiles
    sample = box[::step, ::step].ravel()
    if not sample.size:
        return 0.0
    lo, hi = int(0.05 * (sample.size - 1)), int(0.95 * (sample.size - 1))
    part = np.partition(sample, (lo, hi))
    return float(part[hi]) - float(part[lo])


def grid_extension(image: np.ndarray, grid: np.ndarray, square_px: float, sides: list[str] | None = None,
                   max_extra: int = 200) -> tuple[int, int] | None:
    """If the grid (refined corners; `square_px`: its grid_square_px) is part of a larger
    chessboard, (extra cols, extra rows): how far the checker pattern continues; else None.

    Beyond the grid's outermost corners lies one ring of border squares, then the board's
    margin. A second ring of squares that alternate in colour, in opposite phase to the border
    squares, means the board has more corners than asked for. Then the grid grows on that
    side one row at a time, each new row of corners extrapolated and snapped to the image by
    the saddle fit (so the extrapolation never drifts), until the pattern stops: the count is
    a measurement of the board, not a guess. sides: those already seen to continue (skips the
    first look).
    """
    if sides is None:
        radius = RING_SAMPLE_RADIUS * square_px
        ext = extend_grid(grid, 2)
        rings = {side: _rings_of(ext, side) for side in _SIDES}
        values = sample_mean(image, np.concatenate([np.concatenate(rings[side]) for side in _SIDES]), radius)
        sides, offset = [], 0
        for side in _SIDES:
            n = len(rings[side][0])
            if _continues(values[offset:offset + n], values[offset + n:offset + 2 * n]):
                sides.append(side)
            offset += 2 * n
    extra = {side: _grow(image, _as_bottom(grid, side), square_px, max_extra) if side in sides else 0
             for side in _SIDES}
    dx, dy = extra["left"] + extra["right"], extra["top"] + extra["bottom"]
    return (dx, dy) if dx or dy else None


def pattern_beyond(image: np.ndarray, grid: np.ndarray, square_px: float) -> dict[str, bool | None]:
    """{side ("top", "bottom", "left", "right" of the grid's rows and columns): True where the
    checker pattern goes on beyond that side (a second ring of squares alternating in opposite
    phase, on the part in view), False where it ends (the outer squares, then the margin, in
    view), None where too much of it is out of the image to tell}."""
    ext = extend_grid(grid, 2)
    rings = {side: _rings_of(ext, side) for side in _SIDES}
    values = sample_mean(image, np.concatenate([np.concatenate(rings[side]) for side in _SIDES]),
                         RING_SAMPLE_RADIUS * square_px)
    out: dict[str, bool | None] = {}
    offset = 0
    for side in _SIDES:
        n = len(rings[side][0])
        ring1, ring2 = values[offset:offset + n], values[offset + n:offset + 2 * n]
        offset += 2 * n
        if _continues(ring1, ring2):
            out[side] = True
        else:
            out[side] = False if np.isfinite(ring2).mean() >= 0.6 else None
    return out


def measured_board_size(image: np.ndarray, grid: np.ndarray, board: BoardSpec) -> tuple[int, int] | None:
    """(cols, rows) inner corners of the whole checker pattern around a grid (rows, cols, 2) of
    real corners that is larger than `board` (e.g. findChessboardCornersSB(CALIB_CB_LARGER)'s),
    in the orientation that matches the board's (cols >= rows when board.cols >= board.rows); None
    when the grid does not refine into a clean checkerboard grid."""
    h, w = image.shape
    grid = grid.copy()
    inside = (grid[..., 0] >= 2) & (grid[..., 0] <= w - 3) & (grid[..., 1] >= 2) & (grid[..., 1] <= h - 3)
    grid[~inside] = np.nan
    result = refine(image, grid)
    if result[0] is None:
        return None
    corners, square_px, _ = result
    refined = np.full_like(grid, np.nan)
    refined.reshape(-1, 2)[inside.ravel()] = corners
    if irregularity(refined) > MAX_IRREGULARITY:
        return None
    problem, extra = chessboard_grid_problem(image, refined, square_px)
    if problem is not None:
        return None
    extra = extra or (0, 0)
    seen = sorted((grid.shape[1] + extra[0], grid.shape[0] + extra[1]))
    return (seen[1], seen[0]) if board.cols >= board.rows else (seen[0], seen[1])


_SIDES = ("top", "bottom", "left", "right")
RING_SAMPLE_RADIUS = 0.1     # of the square: the samples stay within 0.15..0.35 of a square into each ring


def _as_bottom(grid: np.ndarray, side: str) -> np.ndarray:
    """The grid (rows, cols, ...) turned so that `side` is its last row."""
    t = grid.swapaxes(0, 1)
    return {"bottom": grid, "top": grid[::-1], "right": t, "left": t[::-1]}[side]


def _rings_of(ext: np.ndarray, side: str) -> list[np.ndarray]:
    """Points a quarter of a square into the two rings of squares beyond `side` of the grid that
    ext = extend_grid(grid, 2) extends (a board's outer squares are often printed narrower than
    the others): [(cols + 1, 2)] * 2, the ring's corner squares included."""
    e = _as_bottom(ext, side)                                # grid row j at e[j + 2]
    rows, cols = e.shape[0] - 4, e.shape[1] - 4
    out = []
    for k in (1, 2):
        line = 0.75 * e[rows + k] + 0.25 * e[rows + k + 1]   # a quarter of the way into ring k
        out.append(0.5 * (line[:-1] + line[1:])[1:cols + 2])
    return out


def _rings_below(g: np.ndarray) -> list[np.ndarray]:
    """`_rings_of` below the grid's last row."""
    return _rings_of(extend_grid(g, 2), "bottom")


def _continues(inner: np.ndarray, outer: np.ndarray) -> bool:
    """The board goes on: squares alternate with comparable contrast, colours opposite to the ring inside."""
    # Most of the ring in view (a few samples beyond the image border can alternate by chance: the
    # edge of a dark frame around a board cut by it), comparable contrast, strongly anti-correlated:
    # a continuing board scores ~1 and ~-0.95.
    good = np.isfinite(inner) & np.isfinite(outer)
    n = int(good.sum())
    if n < max(3, 0.6 * good.size):
        return False
    a, b = outer[good], inner[good]
    contrast_outer, contrast_inner = np.abs(a[1:] - a[:-1]).sum(), np.abs(b[1:] - b[:-1]).sum()
    a, b = a - a.sum() / n, b - b.sum() / n
    return bool(contrast_inner > 0 and contrast_outer >= 0.5 * contrast_inner
                and a @ b <= -0.7 * math.sqrt((a @ a) * (b @ b)))


def _grow(image: np.ndarray, g: np.ndarray, square_px: float, max_extra: int) -> int:
    """How many rows of corners the pattern has below the grid's last row (at least 1: the
    caller saw it continue)."""
    half = max(2, int(SADDLE_WINDOW_FRACTION * square_px))
    radius = RING_SAMPLE_RADIUS * square_px
    count = 0
    while count < max_extra:
        count += 1
        nxt = 3 * g[-1] - 3 * g[-2] + g[-3] if len(g) >= 3 else 2 * g[-1] - g[-2]
        known = np.isfinite(nxt).all(axis=1)                      # NaN: a corner cut by the image border
        snapped, ok = nxt.copy(), np.zeros(len(nxt), bool)
        if known.any():
            snapped[known], ok[known] = saddle_refine(image, nxt[known], half)
        ok &= np.linalg.norm(snapped - nxt, axis=1) <= 0.3 * square_px
        if not known.any() or ok[known].mean() < 0.8:              # not a row of corners after all
            break
        g = np.concatenate([g, np.where(ok[:, None], snapped, nxt)[None]])
        inner, outer = _rings_below(g)
        values = sample_mean(image, np.concatenate([inner, outer]), radius)
        if not _continues(values[:len(inner)], values[len(inner):]):
            break
    return count
