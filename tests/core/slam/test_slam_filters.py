"""FastSLAM 2.0 and EKF-SLAM: convergence, consistency (NEES), reproducibility, the visual filter."""

import numpy as np
import pytest
from scipy import stats

from camsensor.core.slam.ekf_slam import run_ekf_slam
from camsensor.core.slam.experiments import run_experiment
from camsensor.core.slam.fastslam2 import run_fastslam2
from camsensor.core.slam.filter_config import FilterConfig
from camsensor.core.slam.metrics import nees_series, pose_errors
from camsensor.core.slam.world import WorldConfig, dead_reckoning, simulate_world


def _band(n_runs, dof=3):
    # 95% band of the mean NEES over n_runs independent consistent runs at one time step
    # (Bar-Shalom's chi-square test). The time average of that mean varies less than a single
    # step's value, so this band is conservative for it.
    return stats.chi2.ppf(0.025, dof * n_runs) / n_runs, stats.chi2.ppf(0.975, dof * n_runs) / n_runs


def _rms(e):
    return float(np.sqrt(np.mean(e ** 2)))


def test_fastslam_beats_dead_reckoning_with_exact_noise():
    # oracle: the odometry-only path of the same run; SLAM with the true R must at least halve its RMS error
    cfg = WorldConfig(n_steps=800)
    ratios = []
    for seed in range(3):
        run = simulate_world(cfg, np.random.default_rng(seed))
        est = run_fastslam2(run, cfg, FilterConfig(), np.random.default_rng(100 + seed))
        ratios.append(_rms(pose_errors(run.true_pose, est.pose_mean)[0])
                      / _rms(pose_errors(run.true_pose, dead_reckoning(run, cfg))[0]))
    assert np.mean(ratios) < 0.5, ratios


def test_fastslam_nees_near_3_on_short_runs():
    # oracle: E[NEES] = 3 for a consistent 3-dof pose estimate; band from chi2(3 * 16) / 16 = [1.97, 4.24].
    # 300 particles: with Table 1's 100 the cloud is measurably overconfident even on short runs
    # (documented in docs/slam.md); with 1000 the mean is ~3.1.
    cfg = WorldConfig(n_steps=300)
    nees = []
    for seed in range(16):
        run = simulate_world(cfg, np.random.default_rng(seed))
        est = run_fastslam2(run, cfg, FilterConfig(n_particles=300), np.random.default_rng(1000 + seed))
        nees.append(nees_series(run.true_pose, est.pose_mean, est.cov_mean)[8:].mean())
    lo, hi = _band(16)
    assert lo < np.mean(nees) < hi, (np.mean(nees), lo, hi)


def test_ekf_nees_near_3_on_short_runs():
    # oracle: as above, 20 runs: chi2(60) / 20 band = [2.11, 4.08]
    cfg = WorldConfig(n_steps=400)
    nees = []
    for seed in range(20):
        run = simulate_world(cfg, np.random.default_rng(seed))
        est = run_ekf_slam(run, cfg, FilterConfig())
        nees.append(nees_series(run.true_pose, est.pose_mean, est.cov_mean)[8:].mean())
    lo, hi = _band(20)
    assert lo < np.mean(nees) < hi, (np.mean(nees), lo, hi)


def test_wrong_R_moves_nees_the_expected_way():
    # oracle: an under-estimated R makes the filter overconfident (NEES up), an inflated one conservative
    r = run_experiment("paper-table2", {"n_steps": 300, "reference_ekf": False}, seeds=[0, 1, 2, 3])
    nees = {k: v["metrics"]["nees"]["mean"] for k, v in r["settings"].items()}
    assert nees["under"] > nees["accurate"] > nees["over"], nees


def test_seeds_reproduce_exactly():
    # oracle: identity; same seeds -> bit-identical results; another seed -> a different result
    cfg = {"n_steps": 160, "n_particles": 20}
    a = run_experiment("paper-table2", cfg, seeds=[3, 4])
    b = run_experiment("paper-table2", cfg, seeds=[3, 4])
    c = run_experiment("paper-table2", cfg, seeds=[5, 4])
    assert a == b
    assert a["settings"]["accurate"]["per_seed"] != c["settings"]["accurate"]["per_seed"]


def test_common_random_numbers_share_the_world():
    # oracle: the design; every setting of a seed sees the same dead-reckoning (same odometry noise)
    r = run_experiment("paper-table2", {"n_steps": 160, "n_particles": 10}, seeds=[0, 1])
    dr = [s["per_seed"]["dead_reckoning_error_accum_m"] for s in r["settings"].values()]
    assert dr[0] == dr[1] == dr[2]


def test_unknown_association_maps_each_seen_landmark_once_on_a_short_run():
    # oracle: truth; with the true R and gates 4 / 25 a short run should neither lose nor duplicate many landmarks
    cfg = WorldConfig(n_steps=800)
    run = simulate_world(cfg, np.random.default_rng(0))
    n_seen = len(np.unique(np.concatenate(run.obs_ids)))
    est = run_fastslam2(run, cfg, FilterConfig(association="unknown"), np.random.default_rng(0))
    assert est.landmark_ids is None
    assert abs(int(est.landmark_valid.sum()) - n_seen) <= 1
    ekf = run_ekf_slam(run, cfg, FilterConfig(association="unknown"))
    assert abs(int(ekf.landmark_valid.sum()) - n_seen) <= 1


def test_visual_range_aware_R_is_consistent_per_range_band():
    # oracle: with the true R(range) each measurement's NIS ~ chi2(3), mean 3. Tolerance 0.6: the mean of
    # ~4 seeds x 200 measurements per band has sd ~ sqrt(6/800) = 0.09 plus EKF linearisation.
    r = run_experiment("visual", {"n_steps": 1600}, seeds=[0, 1, 2, 3])
    m = r["settings"]["range_aware"]["metrics"]
    for b in range(4):
        assert m[f"nis_band{b}"]["mean"] == pytest.approx(3.0, abs=0.6), b
    # the constant model is over-confident at near range (paper-bands sigma falls with range)
    assert r["settings"]["constant_mean"]["metrics"]["nis_band0"]["mean"] > 4.0
