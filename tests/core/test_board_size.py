"""A wrong board size is refused, never calibrated (core/board_size.py and the detection's checks).

Oracles: the real sets' documented sizes (tests/data/README.md: OpenCV's left images are 9x6),
the renderer's board (core/synthetic), and cameras whose intrinsics are known (a published
reference calibration, synthetic's default cameras)."""

from pathlib import Path

import numpy as np
import pytest

from camsensor.core import synthetic as syn
from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.board import BoardSpec
from camsensor.core.board_size import check_board_size, check_plausible_camera, folds_inside_image
from camsensor.core.camera import Camera
from camsensor.core.detection import Detection, detect

DATA = Path(__file__).resolve().parents[1] / "data"
LEFT = sorted((DATA / "opencv_left_right").glob("left*.jpg"))
TOOLBOX_CAMERA = syn.SyntheticCamera("opencv5", (640, 480), 657.3, 657.7, 302.7, 242.3,
                                     {"k1": -0.256, "k2": 0.128, "p1": -0.0002, "p2": 0.00003, "k3": 0.0})
BIG = BoardSpec.chessboard(12, 13, 30)


def gray(path):
    import cv2
    return cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)


@pytest.fixture(scope="module")
def left_images():
    return [gray(p) for p in LEFT[:4]]


@pytest.fixture(scope="module")
def big_board_images():
    """Three rendered 640x480 views of a 12x13 board (the toolbox example's size), blurred and noisy."""
    rng = np.random.default_rng(1)
    poses = syn.random_poses(BIG, TOOLBOX_CAMERA, (0.45, 0.95), 3, rng, max_tilt_deg=40, margin_px=2)
    return [syn.render_board_image(TOOLBOX_CAMERA, BIG, T, rng, blur_px=1.2, image_noise_gray=2.0, gamma=2.2)
            for T in poses]


@pytest.mark.parametrize("size", ["8x6", "10x7"])
def test_wrong_sizes_on_a_real_set_are_refused_with_the_measured_size(left_images, size):
    # smaller (a sub-grid of the board) and larger than the 9x6 board: never found, and the whole
    # pattern is measured: 9x6 (oracle: tests/data/README.md)
    cols, rows = map(int, size.split("x"))
    dets = [detect(im, BoardSpec.chessboard(cols, rows, 25)) for im in left_images]
    assert not any(d.found for d in dets)
    seen = [d.board_seen for d in dets if d.board_seen]
    assert len(seen) >= 2 and all(s == (9, 6) for s in seen), [d.reason for d in dets]
    assert all("it has about 9x6 inner corners" in d.reason for d in dets if d.board_seen)


def test_swapped_size_is_the_same_board(left_images):
    # 6x9 for a 9x6 board: the same corners (the board frame turned by 90 degrees), not refused;
    # test_detection_border checks the calibration is unchanged
    dets = [detect(im, BoardSpec.chessboard(6, 9, 25)) for im in left_images]
    assert all(d.found and d.n_corners == 54 for d in dets)


def test_sub_grids_of_a_larger_rendered_board_are_refused(big_board_images):
    # The toolbox case: a 12x13 board asked for as 9x6 took 12 of 25 images as sub-grids (more
    # sizes: bench/bench_corner_accuracy.py). Oracle: the renderer's 12x13 board, measured as 13x12
    # in the orientation of the size asked for.
    cols, rows = 9, 6
    dets = [detect(im, BoardSpec.chessboard(cols, rows, 30)) for im in big_board_images]
    assert not any(d.found for d in dets), [d.reason for d in dets]
    assert [d.board_seen for d in dets] == [(13, 12)] * 3, [d.reason for d in dets]
    # and the analysis names the size
    images = [ImageInput(f"i{k}", "s", d) for k, d in enumerate(dets)]
    with pytest.raises(ValueError, match=r"the board has about 13x12 inner corners, not 9x6: 3 of 3 images"):
        run_analysis(BoardSpec.chessboard(cols, rows, 30), [SessionInput("s")], images)


def _found(name, n=54):
    return Detection(name, True, None, (640, 480), np.zeros((n, 2)), np.arange(n), "classic", 20.0)


def _seen(name, size):
    return Detection(name, False, "board found but with a different grid", (640, 480), board_seen=size)


def test_images_must_agree_on_one_size():
    board = BoardSpec.chessboard(9, 6, 25)
    # one image of twenty in doubt (a second board in view, say) does not stop the analysis
    check_board_size(board, [_found(f"f{k}") for k in range(19)] + [_seen("x", (12, 13))])
    # a quarter or more showing another size does: the accepted ones are likely parts of it
    dets = [_found(f"f{k}") for k in range(12)] + [_seen(f"s{k}", (12, 13)) for k in range(5)]
    with pytest.raises(ValueError, match=r"disagree on the board size: 5 show a board of about 12x13 inner "
                                         r"corners, 12 were taken as 9x6 .* run again with 12x13"):
        check_board_size(board, dets)


def test_implausible_cameras_are_refused_naming_the_measured_size():
    board = BoardSpec.chessboard(9, 6, 25)
    dets = [_seen("a", (13, 12)), _seen("b", (13, 12)), _seen("c", (12, 13))]
    # the wrong-size fit: fx 2588 / fy 1619
    squashed = Camera("opencv5", (640, 480), 2588, 1619, 320, 240, {"k1": 3.0, "k2": -1042.0, "p1": 0, "p2": 0, "k3": 0})
    with pytest.raises(ValueError, match=r"implausible \(fx / fy = 2588 / 1619 = 1.60.*folds.*likely 13x12 inner "
                                         r"corners \(measured in 2 of 3 images\)"):
        check_plausible_camera(squashed, board, dets)
    # a lens that folds inside the image alone (oracle: r (1 - 1.5 r^2) turns back at r = 0.47, 141 px)
    folding = Camera("paper", (640, 480), 300, 300, 320, 240, {"k1": -1.5})
    assert folds_inside_image(folding)
    with pytest.raises(ValueError, match="folds the image over itself.*check the board size"):
        check_plausible_camera(folding, board, [_found("a")], fix_aspect_ratio=True)


@pytest.mark.parametrize("model", ["paper", "radtan", "opencv5", "rational", "fisheye"])
def test_real_cameras_are_plausible(model):
    # synthetic's default cameras, and the published calibrations of the real sets with their
    # corners' reach (oracle: tests/data/README.md; the GoPro's rational fit turns over at 564 px
    # from its centre, beyond 0.9 of its farthest corner at 570 px)
    check_plausible_camera(syn.default_camera(model), BoardSpec.chessboard(9, 6, 25), [])
    gopro = Camera("rational", (1280, 720), 586.82909, 586.82909, 641.01813, 356.16961,
                   dict(zip(("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
                            (0.570126, -0.570435, 0.000389, -0.000589, -0.048894, 0.865418, -0.513054, -0.178884))))
    corner = Detection("g", True, None, (1280, 720), np.array([[641.0 + 570.0, 356.0]]), np.array([0]), "charuco", 20.0)
    assert not folds_inside_image(gopro, 570.0)
    check_plausible_camera(gopro, BoardSpec.parse("charuco:18x9:20:15:DICT_4X4_250"), [corner])


def test_analysis_refuses_the_calibration_of_skipped_squares():
    # A wrong size matched as a grid that skips every other row of squares (what SB returned on
    # the toolbox images): metric nonsense the camera fit shows. Oracle: the renderer's camera
    # (square pixels) against the fit's fx / fy.
    rng = np.random.default_rng(1)
    small = BoardSpec.chessboard(9, 6, 30)
    images = []
    for k, T in enumerate(syn.random_poses(BIG, TOOLBOX_CAMERA, (0.45, 0.95), 8, rng, max_tilt_deg=40, margin_px=2)):
        grid = syn.project_corners(TOOLBOX_CAMERA, BIG, T)[0].reshape(13, 12, 2)
        oi, oj = rng.integers(0, 4), rng.integers(0, 3)
        corners = grid[oj:oj + 11:2, oi:oi + 9].reshape(-1, 2) + rng.normal(0, 0.1, (54, 2))
        images.append(ImageInput(f"i{k}", "s", Detection(f"i{k}", True, None, (640, 480), corners, np.arange(54),
                                                         "sb", 20.0)))
    with pytest.raises(ValueError, match=r"the calibration is implausible \(fx / fy = .*No model was written"):
        run_analysis(small, [SessionInput("s")], images, AnalysisOptions(model="opencv5", validation_folds=0))
