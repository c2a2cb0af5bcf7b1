"""A wrong board size is refused, never calibrated: the checks an analysis makes on the whole set
of detections and on the fitted camera.

Each image's detection already rejects a grid that is part of a larger board and measures the
larger pattern (Detection.board_seen, grid_checks.grid_extension). Here: (1) the images must agree
on one size: when a good share of them show a board of another size, the analysis stops; (2) a
calibration whose result no real camera has (pixels far from square, or a lens model that folds
the image over itself) stops it too, naming the board size the images show when they show one.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .board import BoardSpec

if TYPE_CHECKING:
    from .camera import Camera
    from .detection import Detection

__all__ = ["check_board_size", "check_plausible_camera", "likely_board_size", "folds_inside_image"]

OTHER_SIZE_SHARE = 0.25     # images showing another board size, of those with a board: more stops the analysis
MIN_OTHER_SIZE_IMAGES = 2
MAX_ASPECT = 1.15           # fx / fy beyond 1.15 (or below 1 / 1.15): no camera with square pixels fits that


def likely_board_size(detections: Sequence[Detection]) -> tuple[tuple[int, int], int] | None:
    """((cols, rows), number of images) of the board size most images measured beside the one
    asked for (Detection.board_seen), or None when none did."""
    seen = Counter(tuple(seen_size) for d in detections if (seen_size := getattr(d, "board_seen", None)))
    if not seen:
        return None
    size, count = seen.most_common(1)[0]
    return size, count


def _size_hint(board: BoardSpec, detections: Sequence[Detection]) -> str:
    likely = likely_board_size(detections)
    if likely is None:
        return ("check the board size: count the inner corners (where four squares meet), columns x rows, "
                "as OpenCV does")
    (cols, rows), count = likely
    return (f"the board is likely {cols}x{rows} inner corners (measured in {count} of {len(detections)} images), "
            f"not {board.cols}x{board.rows}: run again with that size")


def check_board_size(board: BoardSpec, detections: Sequence[Detection]) -> None:
    """Raise ValueError when the images disagree on the board size: at least
    MIN_OTHER_SIZE_IMAGES and more than OTHER_SIZE_SHARE of the images with a board in them show
    a board of another size. The images accepted with the size asked for are then most likely
    parts of that larger board, seen where its continuation was out of view."""
    likely = likely_board_size(detections)
    if likely is None or board.type != "chessboard":
        return
    (cols, rows), count = likely
    with_board = sum(1 for d in detections if d.found) + sum(1 for d in detections if getattr(d, "board_seen", None))
    if count >= MIN_OTHER_SIZE_IMAGES and count > OTHER_SIZE_SHARE * with_board:
        found = sum(1 for d in detections if d.found)
        asked = f"{board.cols}x{board.rows}"
        if not found:
            raise ValueError(f"the board has about {cols}x{rows} inner corners, not {asked}: {count} of "
                             f"{len(detections)} images show a board of that size and none one of {asked}; "
                             f"run again with {cols}x{rows}")
        raise ValueError(f"the images disagree on the board size: {count} show a board of about {cols}x{rows} "
                         f"inner corners, {found} were taken as {asked} (likely parts of the larger board, its "
                         f"continuation out of view); run again with {cols}x{rows}")


def check_plausible_camera(camera: Camera, board: BoardSpec, detections: Sequence[Detection],
                           fix_aspect_ratio: bool = False) -> None:
    """Raise ValueError, one line naming the likely board size, when no real camera has the
    calibrated intrinsics: an aspect ratio fx / fy far from 1 (square pixels), or a distortion
    that folds the image over itself (`folds_inside_image`). A wrong board size gives both."""
    problems = []
    aspect = camera.fx / camera.fy if camera.fy else math.inf
    if not fix_aspect_ratio and not (1 / MAX_ASPECT <= aspect <= MAX_ASPECT):
        problems.append(f"fx / fy = {camera.fx:.0f} / {camera.fy:.0f} = {aspect:.2f}, where a camera's pixels "
                        f"are square (1.00)")
    corners = [d.corners_px for d in detections if d.found and len(d.corners_px)]
    reach_px = (float(np.max(np.linalg.norm(np.concatenate(corners) - [camera.cx, camera.cy], axis=1)))
                if corners else None)
    if folds_inside_image(camera, reach_px):
        problems.append("the fitted distortion folds the image over itself where the board was seen")
    if problems:
        raise ValueError(f"the calibration is implausible ({'; '.join(problems)}), the mark of a wrong board size; "
                         f"{_size_hint(board, detections)}. No model was written")


def folds_inside_image(camera: Camera, reach_px: float | None = None, n: int = 400) -> bool:
    """Does the lens model fold inside the image: along the ray towards one of the image corners
    (or edge midpoints), does the projected distance from the principal point stop growing
    before it reaches that point (or 0.9 `reach_px` from the principal point, when nearer: most
    of where the board was seen)? Then pixels there would be where two rays land, which no lens
    does. (Near the edge of the corners a fit saw, a rational model may turn over: the GoPro
    set's reference calibration does at 564 px from its centre, its farthest corner is at 570 px
    and its image corners at 733 px; a wrong board size folds far inside.)"""
    w, h = camera.image_size_px
    targets = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1], [(w - 1) / 2, 0], [(w - 1) / 2, h - 1],
                        [0, (h - 1) / 2], [w - 1, (h - 1) / 2]], float)
    centre = np.array([camera.cx, camera.cy])
    for target in targets:
        direction = (target - centre) / np.array([camera.fx, camera.fy])      # pinhole guess of the ray
        reach = min(float(np.linalg.norm(target - centre)), 0.9 * reach_px if reach_px else np.inf)
        if not np.isfinite(direction).all() or reach < 1 or not np.linalg.norm(direction) > 0:
            continue
        # rays from the axis out to 89 degrees, evenly in angle
        radius = np.tan(np.linspace(0.0, math.radians(89.0), n)[1:])
        xy = radius[:, None] * (direction / np.linalg.norm(direction))[None, :]
        uv = camera.project(np.column_stack([xy, np.ones(len(xy))]))
        distance = np.linalg.norm(uv - centre, axis=1)
        if not np.isfinite(distance).all():
            continue
        reached = np.flatnonzero(distance >= reach)
        end = reached[0] if reached.size else len(distance) - 1
        if np.any(np.diff(distance[:end + 1]) <= 0):
            return True
    return False
