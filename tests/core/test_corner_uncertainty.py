"""Each corner's 2x2 covariance from the image (core/corner_uncertainty.py).

Oracle: the scatter of the detected corners over noise seeds of one rendered pose (core/synthetic:
the same board, pose and blur, only the gray noise drawn anew); tolerance 20% on the variance
summed over the corners (its own sampling error with 16 seeds and 54 corners is about 5%).
bench/bench_corner_accuracy.py runs the sweep over more poses, conditions and seeds."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from camsensor.core import synthetic as syn
from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.board import BoardSpec
from camsensor.core.corner_uncertainty import covariance_columns
from camsensor.core.detection import Detection, detect, detect_bytes

DATA = Path(__file__).resolve().parents[1] / "data"
BOARD = BoardSpec.chessboard(9, 6, 25)
SEEDS = 16


# the last case is a pose whose wider-window score sits where a hard switch between the two windows
# used to be: the seeds split between them and the scatter was 1.27 / 1.60 times the prediction
@pytest.mark.parametrize("blur,noise,gamma,pose", [(0.8, 2.0, 1.0, 0), (1.5, 3.0, 2.2, 0), (0.5, 1.0, 1.0, 3)])
def test_predicted_covariance_matches_the_scatter_over_noise_seeds(blur, noise, gamma, pose):
    cam = syn.default_camera("opencv5")
    T = syn.random_poses(BOARD, cam, (0.4, 0.9), 4, np.random.default_rng(3))[pose]
    dets = [detect(syn.render_board_image(cam, BOARD, T, np.random.default_rng(s), blur_px=blur,
                                          image_noise_gray=noise, gamma=gamma), BOARD) for s in range(SEEDS)]
    assert all(d.found and d.n_corners == 54 for d in dets)
    measured = np.array([d.corners_px for d in dets]).var(axis=0, ddof=1)          # (54, 2)
    predicted = np.array([d.corner_cov_px2 for d in dets]).mean(axis=0)             # (54, 3)
    for axis, column in ((0, 0), (1, 2)):
        ratio = measured[:, axis].sum() / predicted[:, column].sum()
        assert 0.8 <= ratio <= 1.2, ("uv"[axis], ratio)
    # each covariance is a covariance: symmetric positive definite
    cov = dets[0].corner_cov_px2
    assert np.all(cov[:, 0] > 0) and np.all(cov[:, 2] > 0) and np.all(cov[:, 0] * cov[:, 2] > cov[:, 1] ** 2)


def test_real_images_get_a_covariance_per_corner_and_it_is_stored():
    data = (DATA / "opencv_left_right" / "left01.jpg").read_bytes()
    det = detect_bytes(data, BOARD, name="left01.jpg")
    cov = det.corner_cov_px2
    assert cov.shape == (54, 3) and np.all(cov[:, 0] > 0) and np.all(cov[:, 0] * cov[:, 2] > cov[:, 1] ** 2)
    # sharper than a tenth of a pixel from the image noise alone on this VGA photo (JPEG noise ~1 gray level)
    assert np.sqrt(cov[:, 0]).max() < 0.1
    # it travels with the detection: the store keeps Detection.to_dict() as JSON
    back = Detection.from_dict(json.loads(json.dumps(det.to_dict())))
    assert np.allclose(back.corner_cov_px2, cov, rtol=1e-3)
    # ChArUco corners get one too (their light squares hold markers: the noise is measured in the dark ones)
    gopro = cv2.imread(str(sorted((DATA / "pycalib_charuco_gopro_720p").glob("*.jpg"))[0]), cv2.IMREAD_GRAYSCALE)
    charuco = detect(gopro, BoardSpec.parse("charuco:18x9:20:15:DICT_4X4_250"))
    assert charuco.corner_cov_px2.shape == (charuco.n_corners, 3) and np.all(charuco.corner_cov_px2[:, 0] > 0)


def test_the_analysis_corner_columns_carry_the_covariances():
    cam, rng = syn.default_camera("paper"), np.random.default_rng(0)
    board = BoardSpec.chessboard(9, 6, 20)
    images = []
    for k, T in enumerate(syn.random_poses(board, cam, (0.6, 0.9), 4, rng)):
        uv, ids, _ = syn.project_corners(cam, board, T)
        cov = np.tile([0.01 * (k + 1), 0.001, 0.02], (54, 1))
        images.append(ImageInput(f"i{k}", "s", Detection(f"i{k}", True, None, (640, 480), uv + rng.normal(0, 0.1, uv.shape),
                                                        ids, "classic", 20.0, corner_cov_px2=cov)))
    result = run_analysis(board, [SessionInput("s", (0.6, 0.9))], images, AnalysisOptions(model="paper", validation_folds=0))
    corners = result["corners"]
    assert len(corners["cov_uu_px2"]) == len(corners["u_px"]) == 4 * 54
    assert corners["cov_uu_px2"][54 * 2] == pytest.approx(0.03) and corners["cov_vv_px2"][0] == pytest.approx(0.02)
    # given corners have none: no columns
    assert covariance_columns([Detection("g", True, None, (640, 480), np.zeros((4, 2)), np.arange(4), "given")]) == {}
