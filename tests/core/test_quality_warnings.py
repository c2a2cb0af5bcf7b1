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
    few_images_warnings,
    noise_level,
    rms_limit_px,
    rms_warnings,
    tag_mismatch_warnings,
    validation_warnings,
)
from camsensor.core.verdict import NEXT_STEP_NONE, Finding, verdict
from camsensor.core.range_model import GroupSigma, fit_range_model
from camsensor.core.synthetic import DEMO_BOARD
from known_truth import synthetic_inputs   # bench/known_truth.py


def test_convergence_warning_only_when_not_converged():
    assert convergence_warnings(SimpleNamespace(converged=True)) == []
    assert convergence_warnings(SimpleNamespace()) == []          # results without the field
    w = convergence_warnings(SimpleNamespace(converged=False, iterations=300, message="stopped after 300"))
    assert len(w) == 1 and "did not converge" in w[0].message and "300 iterations" in w[0].message
    assert w[0].severity == "poor" and w[0].rank == 0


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
    assert len(w) == 1 and w[0].message.startswith("distortion poorly determined: k3 = 0.3 +- 0.2")
    assert "3.2 px" in w[0].message
    w = distortion_warnings(cam, {"k1": 0.1, "k2": 0.001, "p1": 0, "p2": 0, "k3": 0.2})
    assert len(w) == 1 and "k1 = " in w[0].message and "k3 = " in w[0].message   # one warning for all of them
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


def test_a_clean_synthetic_analysis_has_no_warnings_and_verdict_ok():
    _, sessions, images = synthetic_inputs(n_per_band=10)
    result = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper"))
    assert result["warnings"] == []
    trust = result["sensor_model"]["trust"]
    assert trust["verdict"] == "ok" and trust["next_step"] == NEXT_STEP_NONE and trust["warnings"] == []


def test_few_images_per_session_warn():
    # Oracle: bench/bench_coverage.py's 400-seed rates: below 10 images per session (25 when the
    # images' sigmas differ) the intervals hold the truth less than 93% of the time
    _, sessions, images = synthetic_inputs(n_per_band=6)
    result = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper"))
    assert result["sensor_model"]["range_model"]["fit"]["c_hat"] < 20       # the 10-image rule applies
    assert [w for w in result["warnings"] if "fewer than 10 images" in w]
    assert result["trust"]["verdict"] == "caution"
    spread = SimpleNamespace(bootstrap={}, fit={"c_hat": 30.0})
    (f,) = few_images_warnings(np.zeros(12, dtype=int), sessions[:1], spread)
    assert "fewer than 25 images" in f.message and "92%" in f.message


def test_high_rms_and_loose_distortion_give_one_consistent_advice():
    # both fire on a high RMS with a loose k3: neither advises a richer model, neither fewer terms
    cam = Camera.from_params("opencv5", (640, 480), [520, 520, 320, 240, -0.2, 0.05, 0, 0, 0.3])
    loose = {"k1": 0.002, "k2": 0.001, "p1": 0, "p2": 0, "k3": 0.2}
    advice = [f.action for f in rms_warnings(1.5, (640, 480)) + distortion_warnings(cam, loose, rms_ok=False)]
    assert len(advice) == 2
    assert not any("richer" in a for a in advice) and not any("fewer distortion terms" in a for a in advice)
    # a shared lens-model field with the distortion pinned down: then (only) a richer model
    assert "richer camera model" in rms_warnings(1.5, (640, 480), richer_model_helps=True)[0].action
    assert "fewer distortion terms" in distortion_warnings(cam, loose, rms_ok=True)[0].action


def test_noise_level_is_one_scale_with_the_rms_limit():
    # 16 MP: good corners reach 0.72-1.44 px, the RMS check warns above 2.6 px: fair in between
    size = (4608, 3456)
    assert noise_level(1.0, size)["level"] == "good"
    assert noise_level(2.0, size)["level"] == "fair"
    level = noise_level(3.0, size)
    assert level["level"] == "high" and level["limit_px"] == pytest.approx(rms_limit_px(size))
    assert level["good_px"] == pytest.approx([0.72, 1.44])
    assert rms_warnings(2.0, size) == [] and rms_warnings(3.0, size)


def test_coverage_below_its_band_is_poor_and_says_by_how_much():
    doc = {"k": 5, "coverage95": 0.917, "coverage95_expected": 0.949, "coverage95_band": [0.929, 0.969],
           "mean_nis": 2.6, "mean_nis_expected": 2.0, "images": {}}
    (f,) = validation_warnings(doc, None, False)
    assert f.code == "coverage_low" and f.severity == "poor" and "91.7%" in f.message
    assert "1.14" in f.action                      # sqrt(2.6 / 2.0): the sigma scale that would fix it
    assert validation_warnings({**doc, "coverage95": 0.95}, None, False) == []
    skipped = validation_warnings({"k": 5, "skipped": "needs at least 4 images"}, None, False)
    assert skipped[0].code == "validation_skipped" and skipped[0].severity == "caution"
    assert validation_warnings({"k": 0, "skipped": "validation_folds = 0"}, None, False)[0].code == "validation_off"


def test_verdict_is_the_worst_finding_and_the_next_step_its_most_fundamental():
    assert verdict([])["verdict"] == "ok"
    findings = [Finding("a", "caution", "A", "do a", rank=4), Finding("b", "poor", "B", "do b", rank=3),
                Finding("c", "poor", "C", "do c", rank=1), Finding("d", "note", "D", "do d", rank=0)]
    v = verdict(findings)
    assert v["verdict"] == "poor" and v["reasons"] == ["C", "B"] and v["next_step"] == "do c"
    assert v["warnings"] == ["C; do c", "B; do b", "A; do a"] and v["notes"] == ["D; do d"]


def test_chi2_per_dof_near_one_is_not_flagged():
    def groups(offsets):
        return [GroupSigma(f"g{i}", r, 0.5 - 0.1 * r + d, 0.01, 1000) for i, (r, d) in
                enumerate(zip([0.7, 0.9, 1.1, 1.3, 1.5], offsets))]
    # chi2 = sum (d / 0.01)^2 over 3 dof: 3.9 (chi2/dof 1.3, p = 0.27) vs 100 (p ~ 1e-20)
    calm = fit_range_model(groups([0.01, -0.01, 0.0, 0.01, -0.01]))
    wild = fit_range_model(groups([0.05, -0.05, 0.0, 0.05, -0.05]))
    assert calm.fit["chi2"] / calm.fit["dof"] > 1 and not any("scatter" in n for n in calm.notes)
    assert any("scatter" in n for n in wild.notes)
