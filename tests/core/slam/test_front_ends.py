"""The front-ends experiment: each system's default R against the measured noise of the feature
it tracks. Oracles: with the true (measured) R each measurement's NIS ~ chi2(3), mean 3, in every
range band and for ORB at every level; an R smaller than the truth (ORB-SLAM3's 1.2^level when the
features are noisier) raises the NIS by about the variance ratio; an inflated one lowers it."""

import numpy as np
import pytest

from camsensor.core.slam.experiments import run_experiment
from camsensor.core.slam.front_ends import SYSTEM_DEFAULTS, MeasuredNoise

EDGES = [0.6, 0.9, 1.2, 1.5]


def _model():
    """A paper-like camera model with a detector_noise section written by hand: KLT at 0.3-0.2 px,
    ORB at 2 x 1.2^level px (twice what ORB-SLAM3 assumes), levels 0-2 measured in every band."""
    def stats(s, n=400):
        return {"sigma_px": s, "n": n}
    orb_levels = [{"level": lv, "scale": 1.2 ** lv, **stats(2.0 * 1.2 ** lv)} for lv in range(3)]
    return {
        "camera": {"model": "paper", "image_size_px": [640, 480], "fx": 500.0, "fy": 500.0, "cx": 319.5, "cy": 239.5,
                   "distortion": {"k1": 0.0}},
        "range_model": {"form": "linear", "params": {"a_px_per_m": -0.2, "b_px": 0.5}, "a_px_per_m": -0.2,
                        "b_px": 0.5, "valid_range_m": [0.6, 1.5], "floor_px": 0.01},
        "detector_noise": {"band_edges_m": EDGES, "min_cell_keypoints": 20, "detectors": {
            "klt": {"sigma_px": 0.25, "n": 1200, "levels": [{"level": 0, **stats(0.25)}],
                    "bands": [{"range_m": EDGES[b:b + 2], **stats(s)} for b, s in enumerate((0.3, 0.25, 0.2))]},
            "orb": {"sigma_px": 2.4, "n": 1200, "levels": orb_levels,
                    "bands": [{"range_m": EDGES[b:b + 2], **stats(2.4)} for b in range(3)],
                    "level_bands": {str(lv): [stats(2.0 * 1.2 ** lv, 100 * (3 - lv)) for _ in range(3)]
                                    for lv in range(3)}}}},
    }


def test_measured_noise_follows_the_sections_evaluation():
    m = MeasuredNoise(_model()["detector_noise"])
    assert m.sigma_px("klt", np.array([0.1, 0.7, 1.0, 1.4, 9.0])).tolist() == [0.3, 0.3, 0.25, 0.2, 0.2]
    assert np.allclose(m.sigma_px("orb", np.array([0.7, 1.3]), np.array([0, 2])), [2.0, 2.0 * 1.44])
    levels = m.draw_levels("orb", np.full(60_000, 1.0), np.random.default_rng(0))
    # drawn with the measured frequencies 300 : 200 : 100
    assert np.bincount(levels) / len(levels) == pytest.approx([0.5, 1 / 3, 1 / 6], abs=0.01)
    assert (m.draw_levels("klt", np.ones(5), np.random.default_rng(0)) == 0).all()


def test_the_measured_R_is_consistent_and_the_defaults_are_not():
    r = run_experiment("front-ends", {"sensor_model": _model(), "n_steps": 1600}, seeds=[0, 1, 2])
    assert set(r["detectors"]) == {"klt", "orb"} and set(r["config"]["systems"]) == set(SYSTEM_DEFAULTS)
    for det in ("klt", "orb"):
        m = r["detectors"][det]["settings"]["measured"]["metrics"]
        for b in range(3):     # tolerance as the visual experiment's: 3 seeds x ~150 measurements per band
            assert m[f"nis_band{b}"]["mean"] == pytest.approx(3.0, abs=0.7), (det, b)
    orb = r["detectors"]["orb"]["settings"]["orbslam3"]["metrics"]["nis"]["mean"]
    assert orb > 6.0                                  # truth 2x its sigma: variance ratio 4, NIS ~ 4 x 3 at small P
    klt = r["detectors"]["klt"]["settings"]
    assert klt["kimera"]["metrics"]["nis"]["mean"] < klt["basalt"]["metrics"]["nis"]["mean"] < 3.0   # 3 px, 0.5 px
    assert "openvins_minus_measured" in r["detectors"]["klt"]["paired_differences"]


def test_front_ends_refuses_a_model_without_detector_noise():
    doc = _model()
    doc.pop("detector_noise")
    with pytest.raises(ValueError, match="needs a sensor model with a detector_noise section"):
        run_experiment("front-ends", {"sensor_model": doc, "n_steps": 10}, seeds=[0])
    with pytest.raises(ValueError, match="unknown system 'svo'"):
        run_experiment("front-ends", {"sensor_model": _model(), "systems": ["svo"], "n_steps": 10}, seeds=[0])
    doc = _model()
    del doc["detector_noise"]["detectors"]["orb"]
    with pytest.raises(ValueError, match="carries no orb noise"):
        run_experiment("front-ends", {"sensor_model": doc, "systems": ["orbslam3"], "n_steps": 10}, seeds=[0])


def test_the_cli_needs_a_model_with_detector_noise(tmp_path, capsys):
    from camsensor.cli.simulate import main

    assert main(["simulate", "--experiment", "front-ends", "--out", str(tmp_path / "r.json")]) == 2
    assert "needs --model model.json, a sensor model with detector noise" in capsys.readouterr().err
    assert main(["simulate", "--experiment", "visual", "--systems", "vins", "--out", str(tmp_path / "r.json")]) == 2
    assert "--systems applies to --experiment front-ends only" in capsys.readouterr().err
