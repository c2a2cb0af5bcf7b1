"""The whole pipeline on known truth (synthetic.py), on rendered images and on bad input."""

import json

import numpy as np
import pytest

from camsensor import load_model
from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.detection import Detection, detect_bytes
from camsensor.core.synthetic import DEMO_BOARD, demo_sessions
from known_truth import BANDS, TRUTH_SIGMA, synthetic_inputs   # bench/known_truth.py


@pytest.fixture(scope="module")
def synthetic_result():
    camera, sessions, images = synthetic_inputs()
    return camera, run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper"))


def test_truth_recovery_intrinsics_within_3_std(synthetic_result):
    camera, result = synthetic_result
    cam = result["sensor_model"]["camera"]
    # oracle: the generator's camera (paper Table 3); tolerance 3 of our own standard deviations
    for name, truth in [("fx", camera.fx), ("fy", camera.fy), ("cx", camera.cx), ("cy", camera.cy),
                        ("k1", camera.distortion["k1"])]:
        value = cam[name] if name in cam else cam["distortion"][name]
        assert abs(value - truth) < 3 * cam["std"][name], (name, value, truth, cam["std"][name])


def test_truth_recovery_sigma_of_range_within_95_intervals(synthetic_result):
    _, result = synthetic_result
    rm = result["sensor_model"]["range_model"]
    # oracle: the generator's sigma(range) = -0.45 r + 0.76 px; tolerance: the fit's own 95% intervals
    assert rm["form"] == "linear" and result["fit_source"] == "tag"
    assert rm["ci95"]["a"][0] < -0.45 < rm["ci95"]["a"][1], rm["ci95"]
    assert rm["ci95"]["b"][0] < 0.76 < rm["ci95"]["b"][1], rm["ci95"]


def test_group_noise_matches_truth_after_leverage_correction(synthetic_result):
    _, result = synthetic_result
    for group, (label, _band) in zip(result["groups"], BANDS):
        assert group["label"] == label and group["source"] == "tag"
        # oracle: the rms of the generator's sigma over the group's own corners
        ranges = np.array(result["corners"]["range_m"])[
            [result["images"][i]["session"] == label for i in result["corners"]["image"]]]
        truth = float(np.sqrt(np.mean(TRUTH_SIGMA(ranges) ** 2)))
        raw, noise = np.mean(group["sigma_px"]), np.mean(group["noise_sigma_px"])
        # 1000+ values per axis: a sigma estimate is good to ~2.2% (1 sd); allow 3 sd
        assert abs(noise - truth) < 0.066 * truth, (label, noise, truth)
        # the raw residuals understate the noise: the fitted poses absorb part of it
        assert raw < noise


def test_leverages_sum_to_the_number_of_free_parameters():
    from camsensor.core.calibration import View, calibrate

    _, _, images = synthetic_inputs(n_per_band=4)
    views = [View(i.name, DEMO_BOARD.object_points_m(i.detection.ids), i.detection.corners_px, i.detection.ids)
             for i in images]
    for model, fix, n_intrinsics in [("paper", False, 5), ("opencv5", True, 8)]:
        result = calibrate(views, (640, 480), model=model, fix_aspect_ratio=fix)
        # identity: trace of the hat matrix = rank of J = free intrinsics + 6 per view
        assert result.leverage.sum() == pytest.approx(n_intrinsics + 6 * len(views), rel=1e-9)
        assert np.all((result.leverage > 0) & (result.leverage < 1))


def test_outliers_are_flagged_but_still_counted():
    _, sessions, images = synthetic_inputs(n_per_band=5)
    images[0].detection.corners_px[7] += [4.0, -3.0]      # a gross error on one corner
    result = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper"))
    corners = result["corners"]
    flagged = [(corners["image"][k], corners["id"][k]) for k, o in enumerate(corners["outlier"]) if o]
    assert (0, 7) in flagged
    first = result["groups"][0]
    # identity: the tag group counts every corner of its 5 images, flagged or not
    assert first["n"] == 5 * DEMO_BOARD.n_corners and first["n_outliers"] >= 1
    assert result["images"][0]["n_outliers"] >= 1
    assert first["robust_sigma_px"][0] < first["sigma_px"][0]


def test_excluding_an_image_and_rerunning():
    _, sessions, images = synthetic_inputs(n_per_band=4)
    full = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper"))
    again = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper", exclude=("60-90cm_0",)))
    row = next(r for r in again["images"] if r["name"] == "60-90cm_0")
    assert row["used"] is False and row["excluded"] and row["reason"] == "excluded by the user"
    assert again["sensor_model"]["calibration"]["n_images_used"] == full["sensor_model"]["calibration"]["n_images_used"] - 1
    assert again["groups"][0]["n"] == full["groups"][0]["n"] - DEMO_BOARD.n_corners
    with pytest.raises(ValueError, match="cannot exclude unknown image"):
        run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper", exclude=("nope.png",)))


def test_too_few_usable_images_is_a_clear_error():
    _, sessions, images = synthetic_inputs(n_per_band=1)
    lost = Detection("bad.png", False, "no chessboard of 9x6 inner corners found", (640, 480),
                     np.zeros((0, 2)), np.zeros(0, dtype=int), None, None)
    with pytest.raises(ValueError, match=r"only 2 usable images \(need at least 3\): 1 x no chessboard"):
        run_analysis(DEMO_BOARD, sessions, images[:2] + [ImageInput("bad.png", "60-90cm", lost)])


def test_an_image_of_another_size_is_rejected_with_its_reason():
    _, sessions, images = synthetic_inputs(n_per_band=2)
    odd = images[-1].detection
    odd.image_size_px = (1280, 720)
    result = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper"))
    row = result["images"][-1]
    assert not row["used"] and row["reason"].startswith("image size 1280x720 differs from the other images' 640x480")


def test_untagged_session_fits_over_measured_bins():
    _, _, images = synthetic_inputs(n_per_band=4)
    for img in images:
        img.session = "all"
    result = run_analysis(DEMO_BOARD, [SessionInput("all", None)], images, AnalysisOptions(model="paper"))
    assert result["fit_source"] == "measured"
    assert result["groups"][0]["range_m"] is None and result["groups"][0]["source"] == "tag"
    assert len([g for g in result["groups"] if g["source"] == "measured"]) >= 3


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="unknown camera model 'pinhole'"):
        AnalysisOptions(model="pinhole")
    with pytest.raises(ValueError, match="outlier_k must be a positive number"):
        AnalysisOptions(outlier_k=-1)
    with pytest.raises(ValueError, match="unknown analysis option"):
        AnalysisOptions.from_dict({"modle": "paper"})
    with pytest.raises(ValueError, match="near limit must be smaller"):
        SessionInput("x", (0.9, 0.6))


def test_sensor_model_round_trip(synthetic_result, tmp_path):
    _, result = synthetic_result
    path = tmp_path / "model.json"
    path.write_text(json.dumps(result["sensor_model"]))
    model = load_model(path)
    rm = result["sensor_model"]["range_model"]
    # identity: R(r) = diag(sigma(r)^2, sigma(r)^2) with the fitted line inside the valid range
    r = 1.0
    sigma = rm["a_px_per_m"] * r + rm["b_px"]
    np.testing.assert_allclose(model.R(r), np.diag([sigma ** 2, sigma ** 2]), rtol=1e-12)
    # identity: projection of the loaded camera equals the camera of the result
    pts = np.array([[0.1, -0.05, 1.0], [0.0, 0.0, 0.7]])
    cam = result["sensor_model"]["camera"]
    x, y = pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2]
    radial = 1 + cam["distortion"]["k1"] * (x * x + y * y)            # the paper's eq. 4-5 by hand
    expected = np.column_stack([cam["fx"] * x * radial + cam["cx"], cam["fy"] * y * radial + cam["cy"]])
    np.testing.assert_allclose(model.project(pts), expected, rtol=1e-12)
    lo, hi = model.valid_range_m
    assert np.all(model.sigma_px(np.linspace(0.0, 10.0, 101)) > 0)
    with pytest.raises(ValueError, match="not a camsensor sensor model"):
        load_model({"schema": "other"})


@pytest.mark.slow
def test_rendered_images_through_the_whole_pipeline_recover_the_camera():
    sessions, truth = demo_sessions(np.random.default_rng(3), n_per_session=8)
    images = []
    for s in sessions:
        for name, png in s["images"]:
            images.append(ImageInput(name, s["label"], detect_bytes(png, truth.board, name=name)))
    inputs = [SessionInput(s["label"], (s["range_cm"][0] / 100, s["range_cm"][1] / 100)) for s in sessions]
    result = run_analysis(truth.board, inputs, images, AnalysisOptions(model="paper"))
    assert all(r["used"] for r in result["images"])
    cam = result["sensor_model"]["camera"]
    # oracle: the renderer's camera; tolerance 3.5 std (detector error adds ~0.035 px per corner on top)
    for name in ("fx", "fy", "cx", "cy"):
        assert abs(cam[name] - getattr(truth.camera, name)) < 3.5 * cam["std"][name], name
    assert abs(cam["distortion"]["k1"] - truth.camera.distortion["k1"]) < 3.5 * cam["std"]["k1"]
    # sigma falls with range as drawn: near > middle > far
    sigmas = [np.mean(g["noise_sigma_px"]) for g in result["groups"] if g["source"] == "tag"]
    assert sigmas[0] > sigmas[1] > sigmas[2]
    # oracle: the drawn sigma(range) = 0.76 - 0.45 r; the detector's own ~0.02 px adds in quadrature,
    # so allow the fit's 95% interval widened by 0.02 px/m and 0.02 px
    rm = result["sensor_model"]["range_model"]
    assert rm["ci95"]["a"][0] - 0.02 < -0.45 < rm["ci95"]["a"][1] + 0.02, rm["ci95"]
    assert rm["ci95"]["b"][0] - 0.02 < 0.76 < rm["ci95"]["b"][1] + 0.02, rm["ci95"]


def test_gaussian_corners_are_rarely_flagged(synthetic_result):
    _, result = synthetic_result
    rate = np.mean(result["corners"]["outlier"])
    # oracle: for Gaussian noise, P(|z| > 3 on u or v) = 1 - (1 - 0.0027)^2 = 0.54%; 2430 corners,
    # so the binomial sd is 0.15%: allow up to 1.2%. (One sigma for all ranges flagged ~13% here.)
    assert rate < 0.012, rate


def test_without_plot_data_the_model_is_the_same():
    # plot_data=False (the CLI writing only the sensor model) leaves out what only the plots
    # read; oracle: identity of everything else with the full document.
    _, sessions, images = synthetic_inputs(seed=4, n_per_band=4)
    options = AnalysisOptions(model="paper", range_bins=3)
    full = run_analysis(DEMO_BOARD, sessions, images, options)
    lean = run_analysis(DEMO_BOARD, sessions, images, options, plot_data=False)
    assert "corners" in full and "systematic_field" in full and "qq" in full["groups"][0]
    assert "corners" not in lean and "systematic_field" not in lean
    assert not {"qq", "hist", "scatter"} & set(lean["groups"][0])
    for doc in (full, lean):
        doc["sensor_model"]["provenance"].pop("created_utc")
    assert lean["sensor_model"] == full["sensor_model"]
    plot_keys = {"qq", "hist", "scatter"}
    assert [{k: v for k, v in g.items() if k not in plot_keys} for g in full["groups"]] == lean["groups"]
