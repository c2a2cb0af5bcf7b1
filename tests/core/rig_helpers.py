"""Rig inputs for the tests: the OpenCV left/right sample pairs with OpenCV's own corners
(findChessboardCorners + cornerSubPix 11x11, as OpenCV's stereo_calib.cpp sample) or camsensor's,
and corner observations as RigImageInputs. The known-truth rigs are bench/rig_truth.py's."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from camsensor.core.analysis import SessionInput
from camsensor.core.board import BoardSpec
from camsensor.core.calibration import View
from camsensor.core.detection import Detection, detect_bytes
from camsensor.core.rig_analysis import RigImageInput
from camsensor.core.rig_calibration import RigObservation

DATA = Path(__file__).resolve().parents[1] / "data" / "opencv_left_right"
OPENCV_BOARD = BoardSpec.parse("chessboard:9x6:25")
OPENCV_NUMBERS = ("01", "02", "03", "04", "05", "06", "07", "08", "09", "11", "12", "13", "14")


def rig_image_inputs(observations, session: str = "rig") -> list[RigImageInput]:
    """RigImageInput of corner observations (Detection objects of the given corners)."""
    out = []
    for o in observations:
        name = o.view.name
        det = Detection(name, True, None, (640, 480), np.asarray(o.view.image_points_px), np.asarray(o.view.ids), "given")
        out.append(RigImageInput(name, session, f"cam{o.camera}", det))
    return out


@lru_cache(maxsize=4)
def opencv_pair_observations(detector: str = "opencv", window_px: int = 11) -> tuple:
    """The 13 OpenCV pairs as RigObservations: OpenCV's corners (detector="opencv", cornerSubPix with
    a window_px x window_px half-window, 11 as stereo_calib.cpp) or camsensor's."""
    import cv2

    obs = []
    for f, n in enumerate(OPENCV_NUMBERS):
        for c, side in enumerate(("left", "right")):
            data = (DATA / f"{side}{n}.jpg").read_bytes()
            if detector == "opencv":
                gray = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
                found, corners = cv2.findChessboardCorners(gray, (9, 6))
                assert found, f"{side}{n}.jpg"
                corners = cv2.cornerSubPix(gray, corners, (window_px, window_px), (-1, -1),
                                           (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01))
                px, ids = corners.reshape(-1, 2).astype(float), np.arange(54)
            else:
                det = detect_bytes(data, OPENCV_BOARD, name=f"{side}{n}.jpg")
                assert det.found, det.reason
                px, ids = det.corners_px, det.ids
            obs.append(RigObservation(c, f, View(f"cam{c}/{side}{n}.jpg", OPENCV_BOARD.object_points_m(ids), px, ids)))
    return tuple(obs)


def opencv_pair_inputs(detector: str = "camsensor"):
    """(board, sessions, images) of the OpenCV pairs for run_rig_analysis."""
    return OPENCV_BOARD, [SessionInput("rig", None)], rig_image_inputs(opencv_pair_observations(detector))
