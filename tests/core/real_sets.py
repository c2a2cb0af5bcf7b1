"""The real photographs in tests/data, detected once per test process (about 4 s for all three)."""

from __future__ import annotations

import functools
from pathlib import Path

from camsensor.core.board import BoardSpec
from camsensor.core.calibration import View
from camsensor.core.detection import detect_bytes

DATA = Path(__file__).resolve().parents[1] / "data"
# name -> (glob under tests/data, board, the mrcal lens model matching camsensor's `model`, model)
REAL_SETS = {
    "opencv_left": ("opencv_left_right/left*.jpg", BoardSpec.chessboard(9, 6, 25), "radtan"),
    "studio_1080p": ("pycalib_chessboard_1080p/*.jpg", BoardSpec.chessboard(10, 7, 160), "opencv5"),
    "gopro_charuco": ("pycalib_charuco_gopro_720p/*.jpg", BoardSpec.parse("charuco:18x9:20:15:DICT_4X4_250"),
                      "opencv5"),
}


@functools.cache
def real_detections(name: str):
    """-> (board, [Detection, ...] of every image, sorted by file name)."""
    pattern, board, _ = REAL_SETS[name]
    paths = sorted(DATA.glob(pattern))
    return board, [detect_bytes(p.read_bytes(), board, name=p.name) for p in paths]


def real_views(name: str) -> tuple[list[View], tuple[int, int]]:
    """The views of the images whose board was found, and the image size."""
    board, detections = real_detections(name)
    found = [d for d in detections if d.found]
    return [View(d.name, board.object_points_m(d.ids), d.corners_px, d.ids) for d in found], found[0].image_size_px
