"""Chessboards cut by the image border: the search on a padded copy, corners kept only where the
refinement window fits inside the image, and a board partly out of frame placed on the board
(its visible grid given ids) when exactly one placement fits.
"""

from __future__ import annotations

import math

import numpy as np

from .board import BoardSpec
from .chessboard_search import Found, NotFound, sb_flags, why_not_found, wrong_size_message
from .corner_grid import grid_square_px, id_grid, spacing_linf
from .corner_refinement import BORDER_WINDOW_FRACTION, refine
from .grid_checks import MAX_IRREGULARITY, irregularity, measured_board_size, pattern_beyond, sample_mean
from .opencv import cv2
from .order_stats import median

__all__ = [
    "border_message", "image_border_sides", "larger_than_board", "measured_other_size", "padded_for_search",
    "partial_chessboard", "place_partial_grid", "refine_near_border", "visible_grid",
]

MIN_BORDER_CORNERS = 4


def padded_for_search(search: np.ndarray, scale: float) -> tuple[np.ndarray, float]:
    """(copy of `search` padded with the board's light colour, the padding in full-resolution
    pixels): OpenCV's detectors need the outer squares closed, and a board whose outer squares
    the image border cuts is closed again by the padding."""
    pad = max(8, round(0.04 * max(search.shape)))
    light = int(np.percentile(search[::4, ::4], 99))
    padded: np.ndarray = cv2.copyMakeBorder(search, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=light)
    return padded, pad / scale


def refine_near_border(image: np.ndarray, corners_px: np.ndarray, ids: np.ndarray,
                       board: BoardSpec) -> Found | tuple[None, None, None, None]:
    """`refine` for corners of `board` (`ids`), keeping only those whose refinement window
    (at least BORDER_WINDOW_FRACTION of the spacing, 2 px) fits inside the image, each in the largest
    window up to the normal one that fits. Returns (corners, ids, square_px, window half-sizes (N,) px) or
    (None, None, None, None)."""
    h, w = image.shape
    grid = id_grid(corners_px, ids, board)
    spacing = spacing_linf(grid)
    finite = np.isfinite(spacing)
    if not finite.any():
        return None, None, None, None
    smallest = max(2, int(BORDER_WINDOW_FRACTION * spacing[finite].min()))
    margin = np.minimum(np.minimum(grid[..., 0], w - 1 - grid[..., 0]), np.minimum(grid[..., 1], h - 1 - grid[..., 1]))
    with np.errstate(invalid="ignore"):
        grid[~(margin >= smallest + 1)] = np.nan                # the window must not reach past the border
        room = np.floor(np.nan_to_num(margin, nan=0.0)) - 1     # a smaller window for corners near it
    keep = np.isfinite(grid).all(axis=2).ravel()
    if keep.sum() < MIN_BORDER_CORNERS:
        return None, None, None, None
    result = refine(image, grid, room_px=room)
    if result[0] is None:
        return None, None, None, None
    refined, square_px, half = result
    return refined, np.flatnonzero(keep), square_px, half


def image_border_sides(image_shape: tuple[int, ...], corners_px: np.ndarray, square_px: float) -> list[str]:
    """Which image borders ("top", "bottom", "left", "right") the board reaches: a corner
    within one square of that border."""
    h, w = image_shape
    c = corners_px[np.isfinite(corners_px).all(axis=1)]
    out = []
    for side, near in (("top", c[:, 1] < square_px), ("bottom", c[:, 1] > h - 1 - square_px),
                       ("left", c[:, 0] < square_px), ("right", c[:, 0] > w - 1 - square_px)):
        if near.any():
            out.append(side)
    return out


def border_message(image: np.ndarray, corners_px: np.ndarray, board: BoardSpec, n_visible: int) -> str:
    corners_px = np.asarray(corners_px, np.float64).reshape(-1, 2)
    square = grid_square_px(id_grid(corners_px[:board.n_corners], np.arange(len(corners_px[:board.n_corners])), board)) \
        if len(corners_px) == board.n_corners else float("nan")
    if not math.isfinite(square):
        d = np.linalg.norm(corners_px[:, None] - corners_px[None], axis=2)
        d[d == 0] = np.inf
        square = median(d.min(axis=1))
    sides = image_border_sides(image.shape, corners_px, square) or ["edge"]
    verb = "leaves" if n_visible < board.n_corners else "touches"
    return (f"board {verb} the image border at the {' and '.join(sides)}; {n_visible} of {board.n_corners} "
            f"corners visible")


# findChessboardCornersSB(CALIB_CB_LARGER) grows its grid from starts drawn from OpenCV's random
# generator: from one start it often stops at 3x3 where another start grows over the whole visible
# board. Each try is seeded, so a result never depends on what ran before in the process; the
# first that grows is kept.
VISIBLE_GRID_SEEDS = tuple(range(6))


def visible_grid(padded: np.ndarray, scale: float, offset: float) -> np.ndarray | None:
    """The chessboard grid (r, c, 2) findChessboardCornersSB(CALIB_CB_LARGER) sees in `padded`
    (`padded_for_search`'s copy, `offset` its padding), at full resolution: the largest grid of
    any size it finds over `VISIBLE_GRID_SEEDS`' starts (the first grown beyond 3x3), part of the
    board when the board leaves the image; None when none."""
    best = None
    for seed in VISIBLE_GRID_SEEDS:
        cv2.setRNGSeed(seed)
        try:
            ok, corners, meta = cv2.findChessboardCornersSBWithMeta(padded, (3, 3), flags=cv2.CALIB_CB_LARGER | sb_flags())
        except cv2.error:
            ok = False
        if not ok or meta is None or corners is None:
            if best is None:
                return None   # no checker pattern at all: another start will not find one
            continue
        r, c = meta.shape
        if best is None or r * c > best.shape[0] * best.shape[1]:
            best = (corners.reshape(r, c, 2).astype(np.float64) + 0.5) / scale - 0.5 - offset
        if r * c > 9:   # it grew beyond the 3x3 it starts from: over the whole pattern in view
            break
    return best


def larger_than_board(grid: np.ndarray | None, board: BoardSpec) -> bool:
    """Is the visible grid (`visible_grid`) larger than the board in either direction?"""
    if grid is None:
        return False
    r, c = grid.shape[:2]
    return not (max(r, c) <= max(board.rows, board.cols) and min(r, c) <= min(board.rows, board.cols))


def measured_other_size(image: np.ndarray, grid: np.ndarray | None, board: BoardSpec) -> tuple[int, int] | None:
    """The size of the whole checker pattern around the visible grid when that grid is larger
    than the board and refines into a clean checkerboard grid (then the board size is wrong),
    else None."""
    return measured_board_size(image, grid, board) if grid is not None and larger_than_board(grid, board) else None


def partial_chessboard(image: np.ndarray, grid: np.ndarray | None, padded: np.ndarray,
                       board: BoardSpec) -> Found | NotFound:
    """A chessboard partly out of frame, from its visible grid (`visible_grid`): placed on the
    board when exactly one placement fits (see `place_partial_grid`). Returns (corners (N, 2),
    ids (N,), square_px, window half-size px), or NotFound (with the whole pattern's size when the visible grid is
    larger than the board)."""
    cols, rows = board.cols, board.rows
    if grid is None:
        return NotFound(why_not_found(padded, cols, rows))
    if larger_than_board(grid, board):
        return NotFound(wrong_size_message(cols, rows), measured_other_size(image, grid, board))
    if irregularity(grid) > MAX_IRREGULARITY:   # not a grid of squares (SB on a heavily blurred board)
        return NotFound(why_not_found(padded, cols, rows))
    r, c = grid.shape[:2]
    square_px = grid_square_px(grid)
    n_visible = r * c
    where = border_message(image, grid.reshape(-1, 2), board, n_visible)
    if (r, c) in ((rows, cols), (cols, rows)):
        if measured_board_size(image, grid, board) is None:            # not a clean checkerboard grid
            return NotFound(why_not_found(padded, cols, rows))
        return NotFound(f"board of {cols}x{rows} found by the partial-board search only; its corners are "
                        f"too close to the image border to refine")
    placed = place_partial_grid(image, grid, square_px, board)
    if placed == 0:
        # no cut of this board by the border looks like that: not a partial view of it. A clean
        # checkerboard of another size, measured whole, is then what the image shows.
        seen = measured_board_size(image, grid, board)
        if seen is not None and sorted(seen) != sorted((cols, rows)):
            return NotFound(wrong_size_message(cols, rows), seen)
        return NotFound(why_not_found(padded, cols, rows))
    if isinstance(placed, int):
        symmetric = " (a board with columns + rows even looks the same turned by 180 degrees)"
        return NotFound(f"{where}; which corners these are cannot be told from the visible part"
                        f"{symmetric if (cols + rows) % 2 == 0 else ''}: keep the whole board in view")
    flat, ids = placed
    order = np.argsort(ids)
    refined = refine_near_border(image, flat[order], ids[order], board)
    if refined[0] is None:
        return NotFound(f"{where}; its corners could not be refined")
    return refined


def place_partial_grid(image: np.ndarray, grid: np.ndarray, square_px: float,
                       board: BoardSpec) -> tuple[np.ndarray, np.ndarray] | int:
    """(corners (r * c, 2), board ids (r * c,)) of a visible (r, c, 2) grid (image order) of a
    board partly out of frame when exactly one placement fits, else the number that fit
    (0: the grid is no border-cut view of this board; 2 or more: ambiguous).

    A placement is an orientation (turns that keep the board frame right-handed) and an
    offset of the grid on the board. It fits when (1) the board continues beyond each grid side
    where the image shows the checker pattern going on, and ends where the image shows its outer
    squares and then the margin (`pattern_beyond`; a side mostly out of view says nothing: a
    turned board can show part of its next row); and (2) the colours agree
    with the board's: canonically the inner square next to corner 0 is dark, so square
    (i, j) (between corners (i, j) and (i + 1, j + 1)) is dark when i + j is even. (2) is
    only meaningful when cols + rows is odd; even boards are 180-degree symmetric and a
    partial view of one is accepted only when (1) alone leaves one placement.
    """
    cols, rows = board.cols, board.rows
    x = grid[0, -1] - grid[0, 0]
    y = grid[-1, 0] - grid[0, 0]
    if x[0] * y[1] - x[1] * y[0] < 0:
        grid = grid[:, ::-1]
    t = grid.transpose(1, 0, 2)
    r0, c0 = grid.shape[:2]
    ids_img = np.arange(r0 * c0).reshape(r0, c0)                  # ids in the (right-handed) image grid
    orientations = [(grid, ids_img), (grid[::-1, ::-1], ids_img[::-1, ::-1]),
                    (t[:, ::-1], ids_img.T[:, ::-1]), (t[::-1, :], ids_img.T[::-1, :])]
    dark_square = None
    if (cols + rows) % 2 == 1 and r0 >= 2 and c0 >= 2:
        centres = 0.25 * (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:])
        vals = sample_mean(image, centres.reshape(-1, 2), 0.15 * square_px).reshape(r0 - 1, c0 - 1)
        parity = (np.add.outer(np.arange(r0 - 1), np.arange(c0 - 1)) % 2) == 0
        a, b = np.nanmean(vals[parity]), np.nanmean(vals[~parity])
        if np.isfinite(a) and np.isfinite(b) and abs(a - b) > 10:
            dark_square = bool(a < b)                              # is the image grid's square (0, 0) dark?
    fits = []
    for g, ids in orientations:
        r, c = g.shape[:2]
        if r > rows or c > cols:
            continue
        beyond = pattern_beyond(image, g, square_px)
        for oj in range(rows - r + 1):
            for oi in range(cols - c + 1):
                more = {"top": oj > 0, "bottom": oj + r < rows, "left": oi > 0, "right": oi + c < cols}
                if any(beyond[s] is not None and beyond[s] != more[s] for s in more):
                    continue
                if dark_square is not None:
                    # g's square (0, 0) is the image grid square between image ids g[0, 0] and g[1, 1]
                    (ja, ia), (jb, ib) = divmod(int(ids[0, 0]), c0), divmod(int(ids[1, 1]), c0)
                    same_colour = (min(ja, jb) + min(ia, ib)) % 2 == 0       # as image square (0, 0)
                    if (dark_square == same_colour) != ((oi + oj) % 2 == 0):
                        continue
                board_ids = (oj + np.arange(r))[:, None] * cols + (oi + np.arange(c))[None, :]
                out = np.empty(r0 * c0, int)
                out[ids.ravel()] = board_ids.ravel()
                fits.append(out)
    if len(fits) != 1:
        return len(fits)
    return grid.reshape(-1, 2), fits[0]
