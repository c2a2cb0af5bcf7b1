"""Locating a chessboard's grid with OpenCV's two detectors (classic findChessboardCorners and
findChessboardCornersSB), and saying why when none is found.
"""

from __future__ import annotations

import numpy as np

from .corner_grid import grid_square_px
from .grid_checks import MAX_IRREGULARITY, canonical_grid, grid_extension, irregularity
from .opencv import cv2


def classic_flags() -> int:   # functions, not constants: cv2 is imported on first use
    return cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE


def sb_flags() -> int:
    return cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY


def find_chessboards(search, scale, board, method, problems):
    """Yield (grid (rows, cols, 2) at full resolution in canonical order, unrefined; detector name)
    for each detector of `method` that finds a grid passing the checks; append a sentence to
    `problems` for each grid that fails them."""
    cols, rows = board.cols, board.rows
    order = {"auto": ("classic", "sb"), "classic": ("classic",), "sb": ("sb",)}[method]
    for detector in order:
        if detector == "classic":
            ok, corners = cv2.findChessboardCorners(search, (cols, rows), flags=classic_flags())
        else:
            ok, corners = cv2.findChessboardCornersSB(search, (cols, rows), flags=sb_flags())
        if not ok or corners is None:
            continue
        grid = corners.reshape(rows, cols, 2).astype(np.float64)
        if irregularity(grid) > MAX_IRREGULARITY:
            problems.append(f"board found but its {cols}x{rows} grid is irregular ({detector} detector): check "
                            f"the board size (inner corners, as OpenCV counts them: columns x rows)")
            continue
        square_px = grid_square_px(grid)
        extra = grid_extension(search, grid, square_px)
        if extra is not None:
            problems.append(
                f"board found but with a different grid: it has about {cols + extra[0]}x{rows + extra[1]} "
                f"inner corners, not {cols}x{rows}; check the board size (inner corners, as OpenCV counts them: columns x rows)")
            continue
        grid = canonical_grid(search, grid, square_px)
        yield (grid + 0.5) / scale - 0.5, detector


def wrong_size_message(cols, rows) -> str:
    # One wording, without the size SB guesses (it is often off by a row): a session's images
    # then share one reason, which the summary counts ("12 x no chessboard ...")
    return (f"no chessboard of {cols}x{rows} inner corners found, though chessboard squares are visible: "
            f"check the board size (inner corners, as OpenCV counts them: columns x rows) and that the whole "
            f"board is in view")


def why_not_found(search, cols, rows) -> str:
    # Is there a chessboard of another size? SB with CALIB_CB_LARGER reports what it sees.
    try:
        ok, _, meta = cv2.findChessboardCornersSBWithMeta(search, (3, 3), flags=cv2.CALIB_CB_LARGER)
    except cv2.error:
        ok, meta = False, None
    if ok and meta is not None and sorted(meta.shape) != sorted((cols, rows)):
        return wrong_size_message(cols, rows)
    return (f"no chessboard of {cols}x{rows} inner corners found (board not fully in view, "
            f"blurred, too small or too oblique?)")
