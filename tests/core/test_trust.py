"""The trust checks against injected truth: model error in parts, the held-out per-image statistics,
and the told precision.

Oracle: core/synthetic_residuals.model_error_views, which injects each part of the model error on
its own (a shared image-coordinate field, a bowed target, a square-colour offset, a smooth field
per image) on top of Gaussian corner noise; and pure noise, where every check must stay quiet.
"""

import numpy as np
import pytest
from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.board import BoardSpec, square_colour_class
from camsensor.core.calibration import calibrate
from camsensor.core.calibration_state import CalibrationState
from camsensor.core.detection import Detection
from camsensor.core.model_error import model_error
from camsensor.core.residuals import compute_residuals
from camsensor.core.synthetic_residuals import model_error_views

TOOLBOX_BOARD = BoardSpec.chessboard(8, 6, 30.0)
VALIDATION_CODES = {"coverage_low", "coverage_high", "image_chi2_high", "correlated_within_image",
                    "validation_skipped", "validation_off"}


def _analysis(sample, model="radtan"):
    bands = {0: "45-90cm"} if sample.session_of_view.max() == 0 else {0: "45-60cm", 1: "60-75cm", 2: "75-90cm"}
    ranges = {"45-90cm": (0.45, 0.9), "45-60cm": (0.45, 0.6), "60-75cm": (0.6, 0.75), "75-90cm": (0.75, 0.9)}
    sessions = [SessionInput(label, ranges[label]) for label in bands.values()]
    images = [ImageInput(v.name, bands[int(s)], Detection(v.name, True, None, sample.image_size_px, v.image_points_px,
                                                          v.ids)) for v, s in zip(sample.views, sample.session_of_view)]
    return run_analysis(sample.board, sessions, images, AnalysisOptions(model=model), plot_data=False)


def _toolbox_like(seed, field_px=0.0):
    """A 640x480 radtan camera, an 8x6 board, 10 images at 0.45-0.9 m (the toolbox example's shape)."""
    return model_error_views(np.random.default_rng(seed), board=TOOLBOX_BOARD, n_per_band=10, bands=((0.45, 0.9),),
                             camera_model="radtan", per_image_field_px=field_px)


def _codes(result) -> set[str]:
    return {f["code"] for f in result["trust"]["findings"]}


def test_square_colour_class_alternates_like_the_squares():
    ids = np.arange(12)
    assert square_colour_class(ids, 4).reshape(3, 4).tolist() == [[0, 1, 0, 1], [1, 0, 1, 0], [0, 1, 0, 1]]


@pytest.mark.parametrize("part, kw", [
    ("image_field", {"image_field_px": 1.5}),
    ("board_field", {"board_bow_mm": 1.5}),
    ("square_colour", {"colour_offset_px": 0.3}),
    ("per_image", {"per_image_field_px": 0.15}),
    (None, {}),
])
def test_each_injected_part_is_recovered_and_no_other(part, kw):
    sample = model_error_views(np.random.default_rng(1), **kw)
    cal = calibrate(sample.views, sample.image_size_px, model="opencv5")
    corners = compute_residuals(cal.camera, sample.views, cal.T_cam_board, leverage=cal.leverage)
    state = CalibrationState(cal)
    found = model_error(cal, sample.views, corners, sample.board.cols, sample.image_size_px, state=state)
    total = float(np.sum(corners.residual_px ** 2))
    # the truth: the injected displacement less what the calibration itself takes up, over all
    for name, field in sample.parts_px.items():
        left = field - state.absorbed(field[:, :, None])[:, :, 0]
        truth = float(np.sum(left ** 2)) / total
        # tolerance 0.04: the noise's cross term with a part of share s has sd ~2 sigma sqrt(s / sum r^2)
        # ~0.012 here (0.2 px noise, 2100 corners); a part not injected is 0 +- 0.01
        assert abs(found.shares[name] - truth) < 0.04, (name, found.shares[name], truth)
        if name == part:
            assert truth > 0.1, (name, truth)
    assert found.shares["noise"] == pytest.approx(1.0 - sum(v for k, v in found.shares.items() if k != "noise"))
    if part == "square_colour":   # the offset itself: 0.3 px along the diagonal, (0.21, 0.21) px in u and v
        np.testing.assert_allclose(found.colour_offset_px, [0.3 / np.sqrt(2)] * 2, atol=0.03)
    if part == "board_field":     # only the target inflates R: 1 / sqrt(1 - target share)
        assert found.r_inflation == pytest.approx(1 / np.sqrt(1 - found.target_share))
        assert found.target_share > 0.1


def test_pure_noise_lands_on_the_expected_held_out_statistics():
    # Pure noise, 10 images of an 8x6 board: the held-out mean NIS is not 2 but ~2.03-2.04, the
    # fold calibration's own error added. Oracle: over 10 seeds the mean of mean_nis / expected
    # lands within 2% of 1 (per-seed sd measured 0.013: the mean's sd ~0.004) and every seed within
    # 4%; the per-image chi2 over its dof likewise (per-seed sd 0.009). None of the validation's
    # checks fires on any seed.
    ratios, chi2 = [], []
    for seed in range(10):
        v_result = _analysis(_toolbox_like(seed))
        v = v_result["validation"]
        ratios.append(v["mean_nis"] / v["mean_nis_expected"])
        chi2.append(v["images"]["chi2_ratio"])
        assert v["mean_nis_expected"] > 2.0
        assert v["coverage95_band"][0] <= v["coverage95"] <= v["coverage95_band"][1], (seed, v)
        assert not (_codes(v_result) & VALIDATION_CODES), (seed, v_result["warnings"])
    assert abs(np.mean(ratios) - 1) < 0.02 and np.all(np.abs(np.array(ratios) - 1) < 0.04), ratios
    assert abs(np.mean(chi2) - 1) < 0.02 and np.all(np.abs(np.array(chi2) - 1) < 0.04), chi2


def test_within_image_correlated_error_is_caught_and_the_told_std_covers_the_fold_spread():
    # A smooth field in each image (a third of the residual variance, as on the toolbox example):
    # per corner the coverage looks right (R was fitted to include the field), but the held-out
    # images' smooth part is far above its dof and the finding fires on every seed.
    spread_told, spread_corner = [], []
    for seed in range(3):
        result = _analysis(_toolbox_like(seed, field_px=0.35))
        assert 0.25 < result["model_error"]["shares"]["per_image"] < 0.5
        images = result["validation"]["images"]
        assert images["smooth_chi2_ratio"] > 2 and images["smooth_p_value"] < 1e-6
        assert "correlated_within_image" in _codes(result)
        for p in result["precision"].values():
            spread_told.append(p["fold_spread"] / p["std"])
            spread_corner.append(p["fold_spread"] / p["std_per_corner"])
    # the told std holds on held-out images: the 5-fold spread over it is ~1 in mean square (each
    # fold spread has ~4 dof, so single ratios scatter 0.4-1.6); the per-corner std is 2-4x short
    assert 0.6 < np.sqrt(np.mean(np.square(spread_told))) < 1.3, spread_told
    assert np.sqrt(np.mean(np.square(spread_corner))) > 2.0, spread_corner


def test_told_std_is_the_per_corner_std_on_pure_noise():
    ratios = []
    for seed in range(3):
        result = _analysis(_toolbox_like(seed))
        ratios += [p["std"] / p["std_per_corner"] for p in result["precision"].values()]
        cam = result["sensor_model"]["camera"]
        assert cam["std_per_corner"] and set(cam["std"]) == set(cam["std_per_corner"])
    # the image-clustered std agrees with the per-corner std on independent noise, so the told std is
    # the per-corner one but where the clustered one passes its 95% point by chance (~5% of the 27)
    ratios = np.array(ratios)
    assert np.mean(ratios > 1.0) <= 0.15 and np.mean(ratios) < 1.1, ratios


def test_the_model_file_carries_its_verdict_and_load_model_warns_when_poor():
    import copy
    import warnings

    from camsensor.core.sensor_model import SensorModelWarning, load_model
    from camsensor.core.sensor_model_schema import validate_sensor_model

    doc = _analysis(_toolbox_like(0))["sensor_model"]
    validate_sensor_model(doc)
    assert set(doc["trust"]) >= {"verdict", "reasons", "next_step", "warnings", "notes"}
    with warnings.catch_warnings():
        warnings.simplefilter("error")                      # a verdict that is not poor: silent
        assert load_model(doc).trust["verdict"] == doc["trust"]["verdict"] != "poor"
    poor = copy.deepcopy(doc)
    poor["trust"] = {"verdict": "poor", "reasons": ["held-out corners fall inside ... 61% of the time"],
                     "next_step": "scale sigma by about 2", "warnings": [], "notes": []}
    with pytest.warns(SensorModelWarning, match="verdict poor: held-out corners.*Next step: scale sigma by about 2"):
        model = load_model(poor)
    assert model.trust["verdict"] == "poor"
    old = {k: v for k, v in doc.items() if k != "trust"}   # a file from before the verdict: loads, trust None
    assert load_model(old).trust is None
