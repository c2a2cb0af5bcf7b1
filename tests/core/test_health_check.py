"""`camsensor check`'s core: fresh photos judged against a stored sensor model.

Oracles: synthetic truth (the same camera's unseen images pass; the same images with the focal
length scaled by 0.5% fail, an exact focal change since the distortion acts on normalised
coordinates), and the real sets: unseen images of the 1080p studio camera pass, the right camera
of OpenCV's stereo pair fails against the left camera's model.
"""

import numpy as np
import pytest
from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.board import BoardSpec
from camsensor.core.detection import Detection, detect_bytes
from camsensor.core.health_check import check_camera
from camsensor.core.synthetic_residuals import model_error_views
from real_sets import DATA, real_detections

BOARD = BoardSpec.chessboard(10, 7, 40.0)
BANDS = ((0.5, 0.7), (0.7, 0.9), (0.9, 1.1))


def _model(board, detections, model, session=("all", None)):
    images = [ImageInput(d.name, session[0], d) for d in detections]
    return run_analysis(board, [SessionInput(*session)], images, AnalysisOptions(model=model),
                        plot_data=False)["sensor_model"]


def _detections(sample, scale=1.0, centre=(0.0, 0.0)):
    c = np.asarray(centre)
    return [Detection(v.name, True, None, sample.image_size_px, (v.image_points_px - c) * scale + c, v.ids)
            for v in sample.views]


@pytest.fixture(scope="module")
def synthetic():
    # 36 model images and 18 check images of a board that fills much of the image, 0.1 px noise:
    # fx is known to ~0.35 px, so a 0.5% focal change (2.7 px) is ~5 combined std
    train = model_error_views(np.random.default_rng(1), n_per_band=12, camera_model="radtan", board=BOARD,
                              bands=BANDS, noise_px=0.1)
    fresh = model_error_views(np.random.default_rng(2), n_per_band=6, camera_model="radtan", board=BOARD,
                              bands=BANDS, noise_px=0.1)
    return _model(BOARD, _detections(train), "radtan", ("50-110cm", (0.5, 1.1))), fresh


def test_unseen_images_of_the_same_camera_pass(synthetic):
    model, fresh = synthetic
    out = check_camera(model, BOARD, _detections(fresh))
    assert out["verdict"] == "ok", out["reasons"]
    h, d = out["held_out"], out["drift"]
    assert h["coverage95_band"][0] <= h["coverage95"] <= h["coverage95_band"][1]
    assert d["p_value"] > 0.01 and d["dof"] == 8 and d["n_images"] == 18
    assert all(r["used"] for r in out["images"]) and len(out["images"]) == 18


def test_a_focal_length_half_a_percent_longer_fails(synthetic):
    model, fresh = synthetic
    centre = (model["camera"]["cx"], model["camera"]["cy"])
    out = check_camera(model, BOARD, _detections(fresh, 1.005, centre))
    assert out["verdict"] == "poor", out["reasons"]
    moved = out["drift"]["parameters"]
    assert out["drift"]["p_value"] < 0.001 and moved["fx"]["z"] > 3 and moved["fy"]["z"] > 3
    assert moved["fx"]["change"] == pytest.approx(0.005 * model["camera"]["fx"], rel=0.3)
    assert "recalibrate" in out["next_step"]


def test_real_unseen_images_pass_and_another_camera_fails():
    board, detections = real_detections("studio_1080p")
    studio = _model(board, detections[:20], "opencv5")
    same = check_camera(studio, board, detections[20:])
    assert same["verdict"] != "poor" and same["drift"]["p_value"] > 0.01, same["reasons"]
    # the same 9 photos with a 0.5% longer focal length (exact: pixels scaled about the principal
    # point): the omnibus chi2 on 9 dof alone gives p 0.04, the focal test z 3.5 flags it
    c = np.array([studio["camera"]["cx"], studio["camera"]["cy"]])
    longer = [Detection(d.name, True, None, d.image_size_px, (d.corners_px - c) * 1.005 + c, d.ids)
              for d in detections[20:]]
    moved = check_camera(studio, board, longer)
    focal = moved["drift"]["focal_scale"]
    assert moved["verdict"] != "ok" and "intrinsics_drift" in {f["code"] for f in moved["findings"]}
    assert focal["z"] > 2.807 and focal["change"] - same["drift"]["focal_scale"]["change"] == pytest.approx(0.005, abs=0.001)
    assert 0.003 < focal["smallest_focal_change"] < 0.01   # what 9 photos of this camera can see
    board, left = real_detections("opencv_left")
    right = [detect_bytes(p.read_bytes(), board, name=p.name) for p in sorted((DATA / "opencv_left_right").glob("right*.jpg"))]
    other = check_camera(_model(board, left, "radtan"), board, right)
    assert other["verdict"] == "poor"
    codes = {f["code"] for f in other["findings"]}
    assert {"intrinsics_drift", "coverage_low"} <= codes, codes


def test_images_another_camera_or_too_few_are_named():
    board, detections = real_detections("opencv_left")
    model = _model(board, detections, "radtan")
    wrong = Detection("big.png", True, None, (1280, 960), detections[0].corners_px * 2, detections[0].ids)
    with pytest.raises(ValueError, match="image size 1280x960 differs"):
        check_camera(model, board, [wrong])
    two = check_camera(model, board, detections[:2])
    assert "skipped" in two["drift"] and any(f["code"] == "few_check_images" for f in two["findings"])
