"""Every board a careful user would keep: a grid is checked on its refined corners and the search
goes on when one detector's grid fails; boards cut by each image edge and at each corner keep
their canonical ids.

Oracle: the renderer's exact corners (core/synthetic, with lens distortion); a wrong id is off
by a square (15-40 px), so an error below a fraction of a pixel means the ids are right."""

from pathlib import Path

import cv2
import numpy as np
import pytest

import camsensor.core.detection as detection
from camsensor.core import synthetic as syn
from camsensor.core.board import BoardSpec
from camsensor.core.chessboard_search import classic_flags
from camsensor.core.detection import detect
from camsensor.core.grid_checks import MAX_IRREGULARITY, irregularity

DATA = Path(__file__).resolve().parents[1] / "data"
TOOLBOX_CAMERA = syn.SyntheticCamera("opencv5", (640, 480), 657.3, 657.7, 302.7, 242.3,
                                     {"k1": -0.256, "k2": 0.128, "p1": -0.0002, "p2": 0.00003, "k3": 0.0})


def test_board_whose_top_row_touches_the_edge_is_kept():
    # The toolbox's lost image: the board's top row of squares touching the image edge, where the
    # classic detector's unrefined grid is irregular. Rendered: a 12x13 board of 30 mm squares,
    # 14-20 px squares, blur 2 px, gamma 2.2, noise 3 gray levels.
    board = BoardSpec.chessboard(12, 13, 30)
    T = syn.random_poses(board, TOOLBOX_CAMERA, (0.5, 0.9), 5, np.random.default_rng(5), max_tilt_deg=35,
                         margin_px=2)[4]
    T = syn.pose_at_border(TOOLBOX_CAMERA, board, T, ("top",), 0.0)
    image = syn.render_board_image(TOOLBOX_CAMERA, board, T, np.random.default_rng(4), blur_px=2.0,
                                   image_noise_gray=3.0, gamma=2.2)
    truth = syn.project_corners(TOOLBOX_CAMERA, board, T)[0]
    ok, raw = cv2.findChessboardCorners(image, (12, 13), flags=classic_flags())
    assert ok and irregularity(raw.reshape(13, 12, 2).astype(float)) > MAX_IRREGULARITY   # the case is real
    det = detect(image, board)
    assert det.found and det.detector == "classic" and det.n_corners == 156, det.reason
    # tolerance 0.3 px: 14 px squares blurred by 2 px (measured 0.11)
    assert np.abs(det.corners_px - truth[det.ids]).max() < 0.3


CUTS = [  # (sides, edge_px as a multiple of the square: -1.5 puts a row of corners out of view)
    (("top",), -1.5), (("bottom",), -1.5), (("left",), -1.5), (("right",), -1.5),
    (("top", "left"), -0.5), (("top", "right"), -1.5), (("bottom", "left"), -1.5), (("bottom", "right"), -0.5),
]


@pytest.mark.parametrize("sides,edge", CUTS, ids=["-".join(s) + f"{e:+g}" for s, e in CUTS])
def test_board_cut_by_an_edge_or_a_corner_keeps_its_ids(sides, edge):
    board, cam = BoardSpec.chessboard(9, 6, 25), syn.default_camera("opencv5")
    T = syn.random_poses(board, cam, (0.45, 0.6), 1, np.random.default_rng(len(sides) * 10 + len(sides[0])))[0]
    square_px = np.linalg.norm(np.diff(syn.project_corners(cam, board, T)[0][:2], axis=0))
    T = syn.pose_at_border(cam, board, T, sides, edge * square_px)
    image = syn.render_board_image(cam, board, T, np.random.default_rng(0), blur_px=0.8, image_noise_gray=2.0)
    truth = syn.project_corners(cam, board, T)[0]
    h, w = image.shape
    visible = (truth[:, 0] >= 0) & (truth[:, 0] <= w - 1) & (truth[:, 1] >= 0) & (truth[:, 1] <= h - 1)
    det = detect(image, board)
    assert det.found, det.reason
    assert 0.5 * visible.sum() <= det.n_corners <= visible.sum()
    assert np.abs(det.corners_px - truth[det.ids]).max() < 0.1, det.detector


def test_a_board_failing_its_checks_is_searched_on_and_the_size_is_not_blamed(monkeypatch):
    # Every grid reported irregular: all the detectors are tried, and the reason says what was
    # tried and why, without "check the board size" (the 9x6 size of OpenCV's left01 is right).
    monkeypatch.setattr(detection, "irregularity", lambda grid: 0.5)
    image = cv2.imread(str(DATA / "opencv_left_right" / "left01.jpg"), cv2.IMREAD_GRAYSCALE)
    det = detect(image, BoardSpec.chessboard(9, 6, 25))
    assert not det.found
    assert det.reason.startswith("board found but its 9x6 grid is irregular even after refinement (0.50) (classic "
                                 "detector); also tried: "), det.reason
    assert "(sb detector)" in det.reason and "padded copy" in det.reason and "partial-board search" in det.reason
    assert "check the board size" not in det.reason


def test_a_cut_board_is_found_whatever_ran_before():
    # findChessboardCornersSB draws its starts from OpenCV's random generator, which every earlier
    # call moves on: before seeding, this board cut by the top edge was found after 5 of 12 seeds.
    board, cam = BoardSpec.chessboard(9, 6, 25), syn.default_camera("opencv5")
    T = syn.random_poses(board, cam, (0.45, 0.6), 1, np.random.default_rng(13))[0]
    square_px = np.linalg.norm(np.diff(syn.project_corners(cam, board, T)[0][:2], axis=0))
    T = syn.pose_at_border(cam, board, T, ("top",), -1.5 * square_px)
    image = syn.render_board_image(cam, board, T, np.random.default_rng(0), blur_px=0.8, image_noise_gray=2.0)
    results = []
    for seed in range(6):
        cv2.setRNGSeed(seed)
        det = detect(image, board)
        assert det.found, (seed, det.reason)
        results.append(det.corners_px)
    assert all(np.array_equal(r, results[0]) for r in results)   # identity: the same answer every time
