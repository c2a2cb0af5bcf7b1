"""The noise of the features a front end tracks (core/detector_noise.py, detector_noise_model.py).

Oracles: rendered images with exact truth (synthetic.py: the true camera and poses), against
which the pipeline's measurement (its own calibration and pose fits) must agree within 15%
over seeds; identities for the geometry (a ray back onto the board and projected again); known
sigma for the statistics (Gaussian errors drawn with a known spread).
"""

import json

import numpy as np
import pytest

from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.board import BoardSpec
from camsensor.core.camera import Camera
from camsensor.core.detection import detect
from camsensor.core.detector_noise import (KINDS, Errors, ImageView, _plane_motion_residuals, _stats, associate,
                                           designed_points, fit_landmarks, measure_detector_noise, rays_to_board,
                                           summarize, to_camera)
from camsensor.core.detector_noise_model import DETECTORS, DetectorNoise, parse_detectors, summary_table
from camsensor.core.sensor_model import load_model
from camsensor.core.sensor_model_schema import validate_sensor_model
from camsensor.core.synthetic import DEMO_BOARD, default_camera, random_poses, render_board_image
from camsensor.core.unproject import unproject_px

BANDS = (("60-90cm", (0.6, 0.9)), ("90-120cm", (0.9, 1.2)), ("120-150cm", (1.2, 1.5)))
EDGES = [0.6, 0.9, 1.2, 1.5]
BLUR_PX, NOISE_GRAY = 1.0, 8.0     # a realistic rendering: KLT then errs by ~0.03 px, not 0.01


# ---------------------------------------------------------------- the geometry

def test_designed_points_of_a_chessboard():
    pts, kind = designed_points(BoardSpec.chessboard(9, 6, 25))
    assert np.bincount(kind).tolist() == [54, 2 * (9 + 6), 10 * 7]        # X-junctions, L-corners, squares
    assert KINDS[kind[0]] == "x_junction" and pts[0].tolist() == [0.0, 0.0]
    assert np.allclose(pts[kind == 2].min(axis=0), [-0.0125, -0.0125])   # centre of the square before corner 0
    charuco = designed_points(BoardSpec.charuco(5, 4, 20, 15, "DICT_4X4_50"))[1]
    assert set(charuco.tolist()) == {0}          # markers are full of L-corners: junctions only


def test_a_pixel_back_onto_the_board_and_projected_again_is_itself():
    cam = Camera.from_dict(default_camera("opencv5").to_dict())
    T = random_poses(DEMO_BOARD, default_camera("opencv5"), (0.6, 0.9), 1, np.random.default_rng(1))[0]
    uv = np.random.default_rng(2).uniform([100, 80], [540, 400], (50, 2))
    xy = rays_to_board(T, unproject_px(cam, uv))
    assert np.abs(cam.project(to_camera(T, xy)) - uv).max() < 1e-6


def test_association_keeps_the_strongest_keypoint_per_point_and_level_within_the_gate():
    designed = np.array([[0.0, 0.0], [0.02, 0.0]])
    board_xy = np.array([[0.001, 0.0], [0.0, 0.002], [0.019, 0.0], [0.012, 0.0], [0.0, 0.001]])
    level = np.array([0, 0, 0, 0, 1])
    response = np.array([1.0, 5.0, 2.0, 9.0, 1.0])
    kp, pt = associate(board_xy, level, response, designed, gate_m=0.005)
    # point 0, level 0: keypoint 1 (the stronger); level 1: keypoint 4; point 1: keypoint 2;
    # keypoint 3 (0.008 from both) is outside the gate
    assert sorted(zip(pt.tolist(), kp.tolist())) == [(0, 1), (0, 4), (1, 2)]


def test_landmarks_fit_their_keypoints_exactly_when_there_is_no_noise():
    cam = Camera.from_dict(default_camera("paper").to_dict())
    poses = np.array(random_poses(DEMO_BOARD, default_camera("paper"), (0.6, 1.2), 5, np.random.default_rng(3)))
    truth = np.array([[0.0312, 0.0147], [0.101, 0.066]])
    image, landmark = np.repeat(np.arange(5), 2), np.tile([0, 1], 5)
    uv = cam.project(np.einsum("nij,nj->ni", poses[image, :3, :2], truth[landmark]) + poses[image, :3, 3])
    start = truth + 0.004                         # a few millimetres off, as a designed point is
    assert np.abs(fit_landmarks(cam, poses, image, landmark, start, uv) - truth).max() < 1e-9


def test_plane_motion_residuals_vanish_for_pure_plane_motion_and_keep_per_track_noise():
    cam = Camera.from_dict(default_camera("opencv5").to_dict())
    Ta, Tb = random_poses(DEMO_BOARD, default_camera("opencv5"), (0.6, 0.9), 2, np.random.default_rng(4))
    xy = np.random.default_rng(5).uniform([0, 0], [0.16, 0.1], (200, 2))
    start, moved = cam.project(to_camera(Ta, xy)), cam.project(to_camera(Tb, xy))
    assert np.abs(_plane_motion_residuals(cam, start, moved)).max() < 1e-5
    noise = np.random.default_rng(6).normal(0, 0.05, moved.shape)
    r = _plane_motion_residuals(cam, start, moved + noise)
    # oracle: the drawn 0.05 px (the 8 homography parameters' share restored by the dof factor)
    assert np.std(r) == pytest.approx(0.05, rel=0.1)


def test_statistics_of_gaussian_errors_with_outliers():
    rng = np.random.default_rng(7)
    e = rng.normal(0, 0.3, (20_000, 2))
    e[:200] += 30.0                                 # 1% gross outliers
    s = _stats(e)
    assert s["sigma_px"] == pytest.approx(0.3, rel=0.02) and s["robust_sigma_px"] == pytest.approx(0.3, rel=0.02)
    assert s["outlier_fraction"] == pytest.approx(0.0127, abs=0.003)     # the 1% and Gaussian tails beyond 3 sigma
    assert _stats(e[:1])["sigma_px"] is None


def test_summary_per_level_band_and_kind():
    rng = np.random.default_rng(8)
    n = 3000
    level = rng.integers(0, 3, n)
    errors = Errors(rng.normal(0, 1, (n, 2)) * (0.2 * 1.2 ** level)[:, None], level, rng.uniform(0.6, 1.5, n),
                    rng.integers(0, 3, n), rng.integers(0, 10, n), 40, 5000)
    out = summarize(errors, EDGES)
    assert [b["range_m"] for b in out["bands"]] == [[0.6, 0.9], [0.9, 1.2], [1.2, 1.5]]
    for row in out["levels"]:
        assert row["sigma_px"] == pytest.approx(0.2 * 1.2 ** row["level"], rel=0.06)
        assert row["scale"] == pytest.approx(1.2 ** row["level"])
    assert len(out["level_bands"]["2"]) == 3 and set(out["kinds"]) == set(KINDS)


# ---------------------------------------------------------------- the section as a model

def _section():
    return {"band_edges_m": EDGES, "min_cell_keypoints": 20, "corner_sigma_px": [0.3, 0.2, 0.1], "detectors": {
        "orb": {"sigma_px": 1.0, "n": 500, "bands": [{"range_m": [0.6, 0.9], "sigma_px": 1.2, "n": 200},
                                                      {"range_m": [0.9, 1.2], "sigma_px": 1.0, "n": 200},
                                                      {"range_m": [1.2, 1.5], "sigma_px": 0.8, "n": 100}],
                "levels": [{"level": 0, "sigma_px": 0.9, "n": 300}, {"level": 1, "sigma_px": 1.1, "n": 200}],
                "level_bands": {"0": [{"sigma_px": 0.95, "n": 150}, {"sigma_px": 0.85, "n": 10}, None],
                                "1": [None, None, None]}}}}


def test_detector_noise_evaluates_as_its_evaluation_text_says():
    m = DetectorNoise.from_dict(_section())
    assert m.sigma_px("orb", 0.7) == 1.2 and m.sigma_px("orb", 1.3) == 0.8
    assert m.sigma_px("orb", 0.1) == 1.2 and m.sigma_px("orb", 9.0) == 0.8      # clamped to the outer bands
    assert m.sigma_px("orb", 0.7, level=0) == 0.95       # its (level, band) cell
    assert m.sigma_px("orb", 1.0, level=0) == 0.9        # a cell of 10 < 20 keypoints: the level's sigma
    assert m.sigma_px("orb", 1.0, level=1) == 1.1
    assert m.R_px2("orb", 0.7) == [[1.44, 0.0], [0.0, 1.44]]
    with pytest.raises(ValueError, match="'klt' was not measured in this model"):
        m.sigma_px("klt", 1.0)
    with pytest.raises(ValueError, match="level 5 of orb was not measured"):
        m.sigma_px("orb", 1.0, level=5)
    header, rows = summary_table(_section())
    assert header == ["feature", "0.60-0.90 m", "0.90-1.20 m", "1.20-1.50 m", "all", "n"]
    assert rows[0][:4] == ["checkerboard corners", "0.300", "0.200", "0.100"] and rows[1][0] == "ORB"


def test_detector_names_are_checked():
    assert parse_detectors("klt, ORB") == ("orb", "klt") and parse_detectors("") == ()
    with pytest.raises(ValueError, match="unknown detector 'surf': use one or more of orb, fast, klt, sift"):
        parse_detectors("orb,surf")
    with pytest.raises(ValueError, match="unknown detector"):
        AnalysisOptions(detector_noise=("harris",))
    assert AnalysisOptions(detector_noise="sift,fast").to_dict()["detector_noise"] == ["fast", "sift"]


# ---------------------------------------------------------------- rendered images with exact truth

def _rendered(seed: int, n_per_band: int = 4):
    rng = np.random.default_rng(seed)
    cam = default_camera("opencv5")
    sessions, images, grays, truth_views = [], [], {}, []
    for label, band in BANDS:
        sessions.append(SessionInput(label, band))
        for i, T in enumerate(random_poses(DEMO_BOARD, cam, band, n_per_band, rng)):
            img = render_board_image(cam, DEMO_BOARD, T, rng, blur_px=BLUR_PX, image_noise_gray=NOISE_GRAY)
            name = f"{label}_{i}.png"
            images.append(ImageInput(name, label, detect(img, DEMO_BOARD, name=name)))
            grays[name] = img
            truth_views.append(ImageView(name, label, img, T))
    return cam, sessions, images, grays, truth_views


@pytest.fixture(scope="module")
def rendered_runs():
    """Two seeds: the pipeline's measurement (its calibration, its poses) and the exact truth's."""
    runs = []
    for seed in (11, 12):
        cam, sessions, images, grays, truth_views = _rendered(seed)
        options = AnalysisOptions(model="opencv5", validation_folds=0, range_bins=EDGES, detector_noise=DETECTORS)
        result = run_analysis(DEMO_BOARD, sessions, images, options, plot_data=False, pixels=grays.__getitem__)
        exact = measure_detector_noise(Camera.from_dict(cam.to_dict()), DEMO_BOARD, truth_views, DETECTORS, EDGES)
        runs.append((result, exact))
    return runs


def _pooled(sections, detector, key=lambda e: [e]):
    """sigma over both seeds: sqrt of the keypoint-weighted mean of sigma^2 (rows chosen by `key`)."""
    rows = [r for s in sections for r in key(s["detectors"][detector]) if r.get("sigma_px") is not None]
    n = np.array([r["n"] for r in rows], float)
    return float(np.sqrt(np.sum(n * np.square([r["sigma_px"] for r in rows])) / n.sum())), int(n.sum())


@pytest.mark.slow
@pytest.mark.parametrize("detector", DETECTORS)
def test_measured_sigma_matches_the_exact_truth_over_seeds(rendered_runs, detector):
    measured = [r["sensor_model"]["detector_noise"] for r, _ in rendered_runs]
    exact = [e for _, e in rendered_runs]
    got, n = _pooled(measured, detector)
    want, _ = _pooled(exact, detector)
    print(f"{detector}: measured {got:.4f} px, exact truth {want:.4f} px over {n} keypoints")
    assert n > 300 and got == pytest.approx(want, rel=0.15)
    for b in range(3):     # each range band too
        got_b, n_b = _pooled(measured, detector, lambda e, b=b: [e["bands"][b]])
        want_b, _ = _pooled(exact, detector, lambda e, b=b: [e["bands"][b]])
        if n_b >= 100:
            assert got_b == pytest.approx(want_b, rel=0.15), (detector, b)


@pytest.mark.slow
def test_orb_is_measured_per_pyramid_level_and_the_model_file_carries_it(rendered_runs):
    result, _ = rendered_runs[0]
    doc = result["sensor_model"]
    validate_sensor_model(json.loads(json.dumps(doc)))
    section = doc["detector_noise"]
    orb = section["detectors"]["orb"]
    assert [row["level"] for row in orb["levels"]][:6] == [0, 1, 2, 3, 4, 5]
    assert section["band_edges_m"] == EDGES and len(section["corner_sigma_px"]) == 3
    model = load_model(doc)
    assert model.detector_sigma_px("orb", 1.0, level=0) > 0
    assert model.detector_sigma_px("klt", 1.0) == pytest.approx(section["detectors"]["klt"]["bands"][1]["sigma_px"])
    assert doc["provenance"]["inputs"]["options"]["detector_noise"] == list(DETECTORS)


def test_without_pixels_the_section_says_why(tmp_path):
    cam, sessions, images, _grays, _tv = _rendered(13, n_per_band=2)
    result = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="opencv5", validation_folds=0,
                                                                         detector_noise=("klt",)), plot_data=False)
    assert "pre-detected corners" in result["sensor_model"]["detector_noise"]["skipped"]
    assert any(w.startswith("detector noise not measured") for w in result["warnings"])
    assert load_model(result["sensor_model"]).detector_noise is None
