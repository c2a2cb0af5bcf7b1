"""Locating a chessboard's grid with OpenCV's two detectors (classic findChessboardCorners and
findChessboardCornersSB), and saying why when none is found.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .board import BoardSpec
from .corner_grid import grid_square_px
from .grid_checks import canonical_grid
from .opencv import cv2

__all__ = ["Found", "NotFound", "classic_flags", "locate_grids", "sb_flags", "why_not_found", "wrong_size_message"]


@dataclass(frozen=True)
class NotFound:
    """Why a search found no board: `reason` a sentence for the user; `board_seen` (cols, rows)
    when a checker pattern of another size was measured in the image."""

    reason: str
    board_seen: tuple[int, int] | None = None


# what a detector gives for a board it found: corners (N, 2) px, their board ids (N,), square_px,
# the refinement window's half-size per corner (N,) px
Found = tuple[np.ndarray, np.ndarray, float, np.ndarray]

DETECTORS = {"auto": ("classic", "sb"), "classic": ("classic",), "sb": ("sb",)}


def classic_flags() -> int:   # functions, not constants: cv2 is imported on first use
    return int(cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)


def sb_flags() -> int:
    return int(cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)


def locate_grids(search: np.ndarray, scale: float, board: BoardSpec,
                 method: str) -> Iterator[tuple[str, np.ndarray]]:
    """Yield (detector name, grid (rows, cols, 2) at full resolution in canonical order,
    unrefined) for each of `method`'s detectors that finds a grid of the board's size in
    `search` (the image reduced by `scale`); the checks are the caller's."""
    cols, rows = board.cols, board.rows
    for detector in DETECTORS[method]:
        if detector == "classic":
            ok, corners = cv2.findChessboardCorners(search, (cols, rows), flags=classic_flags())
        else:
            cv2.setRNGSeed(0)   # SB draws from OpenCV's generator: the same image gives the same answer
            ok, corners = cv2.findChessboardCornersSB(search, (cols, rows), flags=sb_flags())
        if not ok or corners is None:
            continue
        grid = corners.reshape(rows, cols, 2).astype(np.float64)
        grid = canonical_grid(search, grid, grid_square_px(grid))
        yield detector, (grid + 0.5) / scale - 0.5


def wrong_size_message(cols: int, rows: int) -> str:
    # One wording, without the size SB guesses (it is often off by a row): a session's images
    # then share one reason, which the summary counts ("12 x no chessboard ...")
    return (f"no chessboard of {cols}x{rows} inner corners found, though chessboard squares are visible: "
            f"check the board size (inner corners, as OpenCV counts them: columns x rows) and that the whole "
            f"board is in view")


def why_not_found(search: np.ndarray, cols: int, rows: int) -> str:
    # Is there a chessboard of another size? SB with CALIB_CB_LARGER reports what it sees.
    cv2.setRNGSeed(0)
    try:
        ok, _, meta = cv2.findChessboardCornersSBWithMeta(search, (3, 3), flags=cv2.CALIB_CB_LARGER)
    except cv2.error:
        ok, meta = False, None
    if ok and meta is not None and sorted(meta.shape) != sorted((cols, rows)):
        return wrong_size_message(cols, rows)
    return (f"no chessboard of {cols}x{rows} inner corners found (board not fully in view, "
            f"blurred, too small or too oblique?)")
