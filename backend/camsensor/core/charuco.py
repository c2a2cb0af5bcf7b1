"""ChArUco boards: corners identified by cv2.aruco, refined like chessboard corners."""

from __future__ import annotations

from typing import Any

import numpy as np

from .board import BoardSpec
from .chessboard_search import Found, NotFound
from .corner_grid import id_grid
from .corner_refinement import CHARUCO_WINDOW_FRACTION, refine
from .opencv import cv2

__all__ = ["charuco_detector", "find_charuco"]

MIN_CHARUCO_CORNERS = 6


def charuco_detector(board: BoardSpec, legacy: bool) -> Any:   # a cv2.aruco.CharucoDetector
    assert board.dictionary is not None and board.marker_mm is not None   # a ChArUco BoardSpec has both
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
    cv_board = cv2.aruco.CharucoBoard((board.squares_x, board.squares_y), board.square_m,
                                      board.marker_mm / 1000.0, dictionary)
    cv_board.setLegacyPattern(legacy)
    return cv2.aruco.CharucoDetector(cv_board)


def find_charuco(image: np.ndarray, search: np.ndarray, scale: float, board: BoardSpec) -> Found | NotFound:
    """The refined corners of a ChArUco `board` found in `search` (`image` reduced by `scale`):
    (corners (N, 2), ids (N,) ascending, square_px, window half-sizes (N,) px), or NotFound."""
    # OpenCV >= 4.6 prints boards with a black square at the top-left; older versions
    # (the "legacy pattern") differ only when squares_y is even. Try both then.
    best: tuple[Any, Any, int] = (None, None, 0)   # (corners, ids) as cv2 gives them, their count
    for legacy in ((False, True) if board.squares_y % 2 == 0 else (False,)):
        corners, ids, _, marker_ids = charuco_detector(board, legacy).detectBoard(search)
        n = 0 if ids is None else len(ids)
        if n > best[2]:
            best = (corners, ids, n)
        if marker_ids is not None and n >= 0.9 * board.n_corners:
            break
    corners, ids, n = best
    if n < MIN_CHARUCO_CORNERS:
        return NotFound(f"ChArUco board {board} not found: {n} corners identified, at least "
                        f"{MIN_CHARUCO_CORNERS} needed (check the dictionary, sizes and that the board is in view)")
    ids = ids.reshape(-1).astype(int)
    corners = (corners.reshape(-1, 2).astype(np.float64) + 0.5) / scale - 0.5
    grid = id_grid(corners, ids, board)
    # A narrower window than chessboards' (CHARUCO_WINDOW_FRACTION), although it reaches past
    # the white margin around the markers: measured on the GoPro set (calibrateCamera, rational
    # model), sigma u/v is 0.238/0.169 px with it, 0.260/0.194 capped inside the margin, and
    # 0.244/0.177 with OpenCV's own ChArUco corners (the Gaussian weights keep the marker
    # edges' pull small).
    result = refine(image, grid, CHARUCO_WINDOW_FRACTION)
    if result[0] is None:
        return NotFound("ChArUco board found but its corners could not be refined")
    refined, square_px, half = result
    order = np.sort(ids)
    return refined, order, square_px, half
