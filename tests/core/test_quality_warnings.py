"""Warnings fire on real problems only (oracles: hand-made inputs with known answers, a closed
form for the distortion effect, and synthetic truth for the range tags)."""

from types import SimpleNamespace

import numpy as np
import pytest
from camsensor.core.analysis import AnalysisOptions, SessionInput, run_analysis
from camsensor.core.camera import Camera
from camsensor.core.quality_warnings import (
    convergence_warnings,
    distortion_effect_px,
    distortion_warnings,
    rms_warnings,
    systematic_warnings,
    tag_mismatch_warnings,
)
from camsensor.core.range_model import GroupSigma, fit_range_model
from camsensor.core.synthetic import DEMO_BOARD
from known_truth import synthetic_inputs   # bench/known_truth.py


def test_convergence_warning_only_when_not_converged():
    assert convergence_warnings(SimpleNamespace(converged=True)) == []
    assert convergence_warnings(SimpleNamespace()) == []          # results without the field
    w = convergence_warnings(SimpleNamespace(converged=False, iterations=300, message="stopped after 300"))
    assert len(w) == 1 and "did not converge" in w[0] and "300 iterations" in w[0]


def test_rms_rule_scales_with_the_image_diagonal():
    assert rms_warnings(0.6, (640, 480)) == []
    assert len(rms_warnings(1.2, (640, 480))) == 1
    assert len(rms_warnings(1.2, (1920, 1080))) == 1           # 2 MP: still 1 px
    assert rms_warnings(1.5, (4000, 3000)) == []               # 12 MP: 1 px * 5000 / 2203 = 2.27 px
    assert len(rms_warnings(2.5, (4000, 3000))) == 1


def test_distortion_effect_closed_form():
    cam = Camera.from_params("paper", (640, 480), [500.0, 500.0, 319.5, 239.5, -0.2])
    # oracle: with k1 only, the corner's undistorted ray x (|x| = r) lands at f x (1 + k1 r^2);
    # setting k1 = 0 moves it by f |k1| r^3; r solves r (1 + k1 r^2) = |corner - c| / f
    rd = np.hypot(319.5, 239.5) / 500.0
    r = np.roots([-0.2, 0, 1, -rd]).real
    r = r[(r > 0) & (r < 1)].min()
    assert distortion_effect_px(cam, "k1") == pytest.approx(500 * 0.2 * r ** 3, rel=1e-6)


def test_distortion_warning_needs_both_a_loose_value_and_a_large_effect():
    cam = Camera.from_params("opencv5", (640, 480), [500.0, 500.0, 319.5, 239.5, -0.2, 0.05, 0, 0, 0.3])
    assert distortion_warnings(cam, {"k1": 0.002, "k2": 0.001, "p1": 0, "p2": 0, "k3": 0.01}) == []
    w = distortion_warnings(cam, {"k1": 0.002, "k2": 0.001, "p1": 0, "p2": 0, "k3": 0.2}, 3.2)   # k3 +- 0.2
    assert len(w) == 1 and w[0].startswith("distortion poorly determined: k3 = 0.3 +- 0.2") and "3.2 px" in w[0]
    w = distortion_warnings(cam, {"k1": 0.1, "k2": 0.001, "p1": 0, "p2": 0, "k3": 0.2})
    assert len(w) == 1 and "k1 = " in w[0] and "k3 = " in w[0]      # one warning for all of them
    small = Camera.from_params("opencv5", (640, 480), [500.0, 500.0, 319.5, 239.5, -0.2, 0.05, 0, 0, 1e-4])
    assert distortion_warnings(small, {"k3": 1.0}) == []        # loose but moves the corners < 1 px


def test_tilted_board_correctly_tagged_does_not_warn():
    # a board centred at 0.88 m in a 60-90 cm session, tilted 60 degrees: its corners span
    # ~0.81-0.95 m, so per corner ~20% lie beyond the band (+10%): the old per-corner rule warned
    rng = np.random.default_rng(0)
    corner_range = 0.88 + 0.07 * rng.uniform(-1, 1, 54)
    assert np.mean(corner_range > 0.93) > 0.05
    sessions = [SessionInput("60-90cm", (0.6, 0.9))]
    assert tag_mismatch_warnings(sessions, np.array([0, 0]), ["a", "b"], np.array([0.88, 0.7])) == []


def test_mistagged_session_is_named():
    _, sessions, images = synthetic_inputs(n_per_band=4)
    sessions[2] = SessionInput("120-150cm", (0.6, 0.9))       # shot at 1.2-1.5 m, tagged 60-90 cm
    result = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper", validation_folds=0))
    tag = [w for w in result["warnings"] if "outside its tag" in w]
    assert len(tag) == 1 and tag[0].startswith("session 120-150cm: 4 of 4 images") and "120-150cm_0" in tag[0]


def test_a_clean_synthetic_analysis_has_no_warnings():
    _, sessions, images = synthetic_inputs(n_per_band=6)
    result = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper"))
    assert result["warnings"] == []


def test_systematic_warning_says_what_to_do():
    assert systematic_warnings(0.1) == []
    w = systematic_warnings(0.45)
    assert len(w) == 1 and "systematic" in w[0] and "board" in w[0] and "camera model" in w[0] and "focus" in w[0]


def test_chi2_per_dof_near_one_is_not_flagged():
    def groups(offsets):
        return [GroupSigma(f"g{i}", r, 0.5 - 0.1 * r + d, 0.01, 1000) for i, (r, d) in
                enumerate(zip([0.7, 0.9, 1.1, 1.3, 1.5], offsets))]
    # chi2 = sum (d / 0.01)^2 over 3 dof: 3.9 (chi2/dof 1.3, p = 0.27) vs 100 (p ~ 1e-20)
    calm = fit_range_model(groups([0.01, -0.01, 0.0, 0.01, -0.01]))
    wild = fit_range_model(groups([0.05, -0.05, 0.0, 0.05, -0.05]))
    assert calm.fit["chi2"] / calm.fit["dof"] > 1 and not any("scatter" in n for n in calm.notes)
    assert any("scatter" in n for n in wild.notes)
