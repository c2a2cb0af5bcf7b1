"""Left/right noise correlation, disparity and depth noise against known truth."""

from __future__ import annotations

import numpy as np
import pytest
from rig_truth import rendered_rig_observations, synthetic_rig_observations

from camsensor.core.calibration import View
from camsensor.core.rig_calibration import RigObservation, calibrate_rig
from camsensor.core.rig_noise import PairGroup, camera_sigma_rows, moment_terms, pair_noise
from camsensor.core.rig_rectify import rectify_pair
from camsensor.core.synthetic import SigmaModel

NAMES, SIZES = ["cam0", "cam1"], [(640, 480), (640, 480)]


def _noise(rc, rect=True, n_resamples=999):
    rows_a, _ = rc.corner_pairs[(0, 1)]
    groups = [PairGroup("all", "all", None, np.arange(len(rows_a)))]
    r = rectify_pair(rc.cameras[0], rc.cameras[1], rc.T(1, 0)) if rect else None
    return pair_noise(rc, 0, 1, groups, {}, r, n_resamples=n_resamples, rng=np.random.default_rng(0))["groups"][0]


def test_the_moment_terms_are_the_dense_formula():
    # identity: A = [(I-H) D (I-H)]_ab and B = [(I-H) C (I-H)]_ab with H formed densely over all rows
    _rig, _board, obs = synthetic_rig_observations(seed=11, n_frames=4, sigma_px=0.2)
    rc = calibrate_rig(obs, NAMES, SIZES, model="radtan")
    rows_a, rows_b = rc.corner_pairs[(0, 1)]
    rng = np.random.default_rng(1)
    sigma = rng.uniform(0.1, 0.4, rc.residuals_px.shape)
    A, B = moment_terms(rc.hat, rows_a, rows_b, sigma)
    n = len(sigma)
    f, pos = rc.hat.components(np.arange(n))
    Z_q = np.zeros((2 * n, rc.hat.Q.shape[0] * 6))                  # the pose bases, frame by frame
    for i, (ff, p) in enumerate(zip(f, pos)):
        Z_q[i, 6 * ff:6 * ff + 6] = rc.hat.Q[ff, p]
    U = rc.hat.U[f * rc.hat.two_l + pos]
    H = Z_q @ Z_q.T + U @ U.T
    M = np.eye(2 * n) - H
    D = np.diag(sigma.ravel() ** 2)
    for axis in (0, 1):
        pa, pb = 2 * rows_a + axis, 2 * rows_b + axis
        C = np.zeros((2 * n, 2 * n))
        s = sigma[rows_a, axis] * sigma[rows_b, axis]
        C[pa, pb], C[pb, pa] = s, s
        assert np.abs((M @ D @ M)[pa, pb] - A[:, axis]).max() < 1e-12
        assert np.abs((M @ C @ M)[pa, pb] - B[:, axis]).max() < 1e-12


@pytest.mark.parametrize("rho", [0.0, 0.5, -0.3])
def test_an_injected_correlation_is_recovered_within_its_interval(rho):
    # oracle: known truth (corner noise drawn with corr(e_cam0, e_cam1) = rho per axis); 6 noise draws,
    # 12 intervals (u, v): at least 9 hold rho (a 95% interval misses 3 of 12 with probability 2%;
    # the frame bootstrap over 10 frames covers 90-99%, bench/bench_rig.py), the mean estimate within 0.04
    hits, estimates = 0, []
    for seed in range(6):
        _rig, _board, obs = synthetic_rig_observations(seed=200 + seed, n_frames=10, sigma_px=0.25, correlation=rho)
        g = _noise(calibrate_rig(obs, NAMES, SIZES, model="radtan"), rect=False)
        for k in (0, 1):
            lo, hi = g["correlation_ci95_uv"][k]
            hits += lo <= rho <= hi
            assert hi - lo < 0.35
            estimates.append(g["correlation_uv"][k])
    assert hits >= 9, (hits, estimates)
    assert abs(np.mean(estimates) - rho) < 0.04, estimates
    print(f"rho {rho}: mean estimate {np.mean(estimates):+.3f}, {hits} of 12 intervals hold it")


def test_the_fit_biases_the_plain_correlation_and_the_estimate_removes_it():
    # oracle: known truth rho = 0 over 12 noise draws: the residuals' plain correlation is pushed
    # negative by the shared board pose (about -h/(1-h), h ~ 6 pose parameters / 216 residuals a frame);
    # the method-of-moments estimate is not
    est, plain = [], []
    for seed in range(12):
        _rig, _board, obs = synthetic_rig_observations(seed=100 + seed, n_frames=6, sigma_px=0.25)
        g = _noise(calibrate_rig(obs, NAMES, SIZES, model="radtan"), rect=False, n_resamples=99)
        est.append(g["correlation_uv"])
        plain.append(g["plain_correlation_uv"])
    est, plain = np.array(est), np.array(plain)
    se = est.std(ddof=1) / np.sqrt(est.size)
    assert abs(est.mean()) < 3 * se + 0.005, (est.mean(), se)
    # the correction is the same sign in every draw: the fit's share removed
    shift = est - plain
    assert np.all(shift > 0.005) and shift.mean() > 0.01, shift


def test_depth_noise_matches_the_triangulation_scatter():
    # oracle: the measured scatter of the triangulated board corners about the fitted ones, against
    # sigma_Z = Z^2 sigma_d / (f B); and sigma_d against the truth sqrt(2 (1 - rho)) sigma (f'/f ~ 1)
    _rig, _board, obs = synthetic_rig_observations(seed=31, n_frames=12, sigma_px=0.3, correlation=0.4)
    g = _noise(calibrate_rig(obs, NAMES, SIZES, model="radtan"))
    lo, hi = g["triangulation_sigma_ci95_m"]
    assert lo <= g["depth_sigma_m"] <= hi
    lo, hi = g["depth_sigma_ci95_m"]
    assert lo <= g["triangulation_sigma_m"] <= hi
    truth = 0.3 * np.sqrt(2 * (1 - 0.4))
    lo, hi = g["disparity_sigma_ci95_px"]
    assert lo * 0.97 <= truth <= hi * 1.03, (truth, g["disparity_sigma_px"], g["disparity_sigma_ci95_px"])


@pytest.mark.slow
def test_rendered_pairs_with_an_injected_correlation_recover_it():
    # oracle: rendered image pairs (synthetic_rig.render_rig_frames: each corner drawn at exact + offset,
    # the two cameras' offsets of a corner correlated 0.5), detected by camsensor's detector (its own
    # ~0.03 px error lowers the correlation by < 1%), calibrated jointly. The baseline within 3 sigma
    # (the 20-seed rate within 2 sigma is bench/bench_rig.py's)
    rig, _board, obs = rendered_rig_observations(seed=41)
    rc = calibrate_rig(obs, NAMES, SIZES, model="radtan")
    g = _noise(rc)
    for k in (0, 1):
        lo, hi = g["correlation_ci95_uv"][k]
        assert lo <= 0.5 <= hi, g
    cov = rc.extrinsics_covariance_with(camera_sigma_rows(rc), {(0, 1): tuple(g["correlation_uv"])})[1]
    b = rc.baseline(1, extrinsics_cov=cov)
    assert abs(b["baseline_m"] - rig.baseline_m) < 3 * b["baseline_std_m"]
    print(f"rendered: rho {g['correlation_uv']} in {g['correlation_ci95_uv']}; baseline error "
          f"{1e3 * (b['baseline_m'] - rig.baseline_m):+.3f} mm (std {1e3 * b['baseline_std_m']:.3f})")


def test_the_extrinsics_std_with_the_measured_correlation_matches_the_spread():
    # oracle: Monte Carlo over 30 draws of corner noise with corr 0.5 between the cameras (same poses):
    # the covariance under the measured noise (per-row sigma, the pair's rho) gives the spread of the
    # baseline and translation within 30%; the solve's own (independent-noise) std overstates ty by > 15%
    from camsensor.core.synthetic_rig import correlated_offsets

    _rig, _board, obs0 = synthetic_rig_observations(seed=2, n_frames=8, sigma_px=0.0)
    rng = np.random.default_rng(3)
    est, corr, plain = [], [], []
    for _ in range(30):
        offsets = [correlated_offsets([np.ones(54), np.ones(54)], SigmaModel.constant(0.3), 0.5, rng) for _f in range(8)]
        obs = [RigObservation(o.camera, o.frame, View(o.view.name, o.view.object_points_m,
                                                      o.view.image_points_px + offsets[o.frame][o.camera], o.view.ids))
               for o in obs0]
        rc = calibrate_rig(obs, NAMES, SIZES, model="radtan")
        g = _noise(rc, rect=False, n_resamples=99)
        cov = rc.extrinsics_covariance_with(camera_sigma_rows(rc), {(0, 1): tuple(g["correlation_uv"])})[1]
        b, bc = rc.baseline(1), rc.baseline(1, extrinsics_cov=cov)
        est.append([b["baseline_m"], *b["translation_m"]])
        corr.append([bc["baseline_std_m"], *bc["translation_std_m"]])
        plain.append([b["baseline_std_m"], *b["translation_std_m"]])
    spread = np.std(est, axis=0, ddof=1)
    ratio = np.mean(corr, axis=0) / spread
    assert np.all((ratio > 0.7) & (ratio < 1.3)), ratio
    assert np.mean(plain, axis=0)[2] / spread[2] > 1.15
