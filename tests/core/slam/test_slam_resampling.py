"""Log-weight normalisation, effective sample size and stratified resampling."""

import numpy as np
import pytest

from camsensor.core.slam.fastslam2 import _Particles
from camsensor.core.slam.resampling import effective_sample_size, normalize_log_weights, stratified_resample


def test_normalize_log_weights_survives_huge_offsets():
    # oracle: identity sum(w) = 1, and ratios unchanged
    log_w = np.array([-1e4, -1e4 + 1.0, -1e4 + 2.0])
    w = np.exp(normalize_log_weights(log_w))
    assert w.sum() == pytest.approx(1.0, abs=1e-15)
    assert w[2] / w[1] == pytest.approx(np.e)


def test_effective_sample_size_limits():
    # oracle: Neff = M for equal weights, 1 for a single non-zero weight
    assert effective_sample_size(np.zeros(100)) == pytest.approx(100)
    assert effective_sample_size(np.array([0.0] + [-1e6] * 99)) == pytest.approx(1.0)


def test_stratified_one_draw_per_stratum():
    # oracle: the stratified construction; counts of particle i lie within [floor(M w) - 1, ceil(M w) + 1]
    rng = np.random.default_rng(0)
    w = rng.random(50)
    w /= w.sum()
    for _ in range(200):
        idx = stratified_resample(w, rng)
        assert np.all(np.diff(idx) >= 0)                     # sorted: one uniform per stratum
        counts = np.bincount(idx, minlength=50)
        assert np.all(counts >= np.floor(50 * w) - 1) and np.all(counts <= np.ceil(50 * w) + 1)


def test_stratified_is_unbiased():
    # oracle: E[count_i] = M w_i; over 4000 repeats the mean's sd is < sqrt(0.25 / 4000) = 0.008, tolerance 0.05
    rng = np.random.default_rng(1)
    w = np.array([0.5, 0.3, 0.15, 0.05])
    mean_counts = np.mean([np.bincount(stratified_resample(w, rng), minlength=4) for _ in range(4000)], axis=0)
    np.testing.assert_allclose(mean_counts, 4 * w, atol=0.05)


def test_particles_take_resets_normalised_weights():
    P = _Particles(4, 3, 1e-10)
    P.log_w = np.log([0.7, 0.1, 0.1, 0.1])
    P.pose[:, 0] = [0, 1, 2, 3]
    P.take(np.array([0, 0, 0, 2]))
    np.testing.assert_array_equal(P.pose[:, 0], [0, 0, 0, 2])
    assert np.exp(P.log_w).sum() == pytest.approx(1.0)
    np.testing.assert_allclose(P.log_w, -np.log(4))
