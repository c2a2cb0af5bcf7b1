"""Cross-validation by image: held-out corners fall in their predicted 95% ellipses 95% of the time.

Oracles: synthetic truth with a known sigma(range) (Gaussian corners, so NIS ~ chi2_2: mean 2,
P(NIS <= 5.991) = 0.95), and the closed form P(chi2_2 <= 5.991 s^2) = 1 - exp(-5.991 s^2 / 2)
for an R whose sigma is s times the true one.
"""

import math

import numpy as np
import pytest
from camsensor.core.analysis import AnalysisOptions, run_analysis
from camsensor.core.calibration import calibrate
from camsensor.core.camera import Camera
from camsensor.core.pose_fit import fit_pose
from camsensor.core.range_model import RangeModel
from camsensor.core.synthetic import (
    DEMO_BOARD,
    default_camera,
    project_corners,
    random_poses,
)
from camsensor.core.validation import CHI2_2_95, assign_folds, cross_validate
from known_truth import bent_board_views, synthetic_inputs   # bench/known_truth.py


@pytest.fixture(scope="module")
def validated():
    _, sessions, images = synthetic_inputs(seed=0, n_per_band=15)
    return run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper", range_bins=3))


def test_every_group_covers_95_percent(validated):
    v = validated["validation"]
    assert v["method"] == "k-fold by image" and v["k"] == 5 and v["seed"] == 0 and not v["folds_failed"]
    assert v["n"] == 45 * DEMO_BOARD.n_corners            # identity: every corner is held out once
    # oracle: Gaussian truth -> 0.95; tolerance 0.02 = ~2.5 binomial sd at ~800 corners per group
    assert len(v["groups"]) == 6
    for g in v["groups"]:
        assert 0.93 <= g["coverage95"] <= 0.97, g
        assert abs(g["mean_nis"] - 2.0) < 0.2, g          # chi2_2 mean; sd of the mean ~0.07 at 800
    assert 0.94 <= v["coverage95"] <= 0.96 and abs(v["mean_nis"] - 2.0) < 0.1
    assert validated["sensor_model"]["validation"] == v


def test_fold_spread_is_reported_beside_the_std(validated):
    spread = validated["validation"]["intrinsics"]
    assert set(spread) == {"fx", "fy", "cx", "cy", "k1"}
    for name, s in spread.items():
        # a 5-fold jackknife std has ~4 dof: within a factor 3 of the reported std (loose on purpose)
        assert s["reported_std"] / 3 < s["fold_spread"] < 3 * s["reported_std"], (name, s)


def _constant_model(sigma_px):
    return RangeModel.from_params("constant", {"c0_px": sigma_px}, (0.5, 1.6))


@pytest.mark.parametrize("scale", [1.0, 0.7])
def test_coverage_follows_the_closed_form_for_a_scaled_R(scale):
    views, sessions, _ = bent_board_views(3, 0.0, lambda r: np.full_like(r, 0.3))
    full = calibrate(views, (640, 480), model="paper")
    v = cross_validate(views, sessions, full, lambda vs: calibrate(vs, (640, 480), model="paper"),
                       lambda cal, vs, idx: _constant_model(0.3 * scale), k=4, seed=1)
    expected = 1 - math.exp(-CHI2_2_95 * scale ** 2 / 2)   # 0.95 and 0.77
    assert abs(v["coverage95"] - expected) < 0.02, (v["coverage95"], expected)
    assert v["mean_nis"] == pytest.approx(2 / scale ** 2, rel=0.08)


def test_folds_spread_every_session():
    sessions = np.repeat([0, 1, 2], [10, 7, 3])
    fold = assign_folds(sessions, 5, np.random.default_rng(0))
    for s, n in [(0, 10), (1, 7), (2, 3)]:
        counts = np.bincount(fold[sessions == s], minlength=5)
        assert counts.max() - counts.min() <= 1 and counts.sum() == n   # dealt round the folds


def test_pose_only_fit_recovers_the_pose_and_absorbs_six_dof():
    rng = np.random.default_rng(5)
    cam = default_camera("paper")
    T = random_poses(DEMO_BOARD, cam, (0.8, 1.0), 1, rng)[0]
    exact_px, ids, _ = project_corners(cam, DEMO_BOARD, T)
    start = T.copy()
    start[:3, 3] += [0.01, -0.005, 0.03]                # 3 cm off
    camera = Camera.from_dict(cam.to_dict())
    fit = fit_pose(camera, DEMO_BOARD.object_points_m(ids), exact_px, start)
    # oracle: the generating pose; identity: trace of the pose hat matrix = 6
    assert np.allclose(fit.T_cam_board, T, atol=1e-9) and fit.converged
    assert fit.leverage.sum() == pytest.approx(6.0)
    # Monte Carlo: standardized residuals are unbiased for sigma^2 (E r^2 = sigma^2 (1 - h))
    sq = []
    for _ in range(200):
        noisy = exact_px + rng.normal(0, 0.5, exact_px.shape)
        sq.append(fit_pose(camera, DEMO_BOARD.object_points_m(ids), noisy, T).standardized_px() ** 2)
    assert np.mean(sq) == pytest.approx(0.25, rel=0.03)   # 21600 squares: sd of the mean ~1%


def test_the_analysis_quick_folds_give_the_exact_folds_validation(monkeypatch):
    # The analysis' folds stop when the step left is below 0.05 std (0.1 in all), unpolished, and
    # reuse the all-images leverage (analysis._Folds). Oracle: the same cross-validation
    # with every fold calibrated to the polished optimum with its own leverage. Tolerances:
    # coverage within one corner in 2000 (0.0005), mean NIS 2e-3 relative, fold spreads 5%
    # (observed at these 15 images: 0, 1e-3, 3.4% low; at 39 / 405 images 2.4% / 0.9%).
    import camsensor.core.analysis as analysis

    _, sessions, images = synthetic_inputs(seed=3, n_per_band=5)
    options = AnalysisOptions(model="paper", range_bins=3)
    quick = run_analysis(DEMO_BOARD, sessions, images, options)["validation"]
    exact_calibrate = analysis.calibrate

    def exact(views, size, **kw):
        if kw.get("initial") is not None:                     # a fold: drop every shortcut
            kw = {k: v for k, v in kw.items() if k not in ("polish", "step_tol_std", "leverage")}
        return exact_calibrate(views, size, **kw)

    monkeypatch.setattr(analysis, "calibrate", exact)
    reference = run_analysis(DEMO_BOARD, sessions, images, options)["validation"]
    assert quick["n"] == reference["n"] == 15 * DEMO_BOARD.n_corners
    assert abs(quick["coverage95"] - reference["coverage95"]) <= 5e-4
    assert quick["mean_nis"] == pytest.approx(reference["mean_nis"], rel=2e-3)
    assert quick["mean_nis"] != reference["mean_nis"]            # the shortcuts are in force
    for name, s in reference["intrinsics"].items():
        assert quick["intrinsics"][name]["fold_spread"] == pytest.approx(s["fold_spread"], rel=0.05), name
