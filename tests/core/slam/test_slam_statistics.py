"""Across-seed statistics."""

import math

import numpy as np
import pytest

from camsensor.core.slam.statistics import (fraction_mean_ci95, mean_ci95, metric_kind, paired_difference,
                                            paired_metric_difference, paired_proportion_difference,
                                            positive_mean_ci95, proportion_ci95, summarize_metric)


def test_mean_ci95_hand_value():
    # oracle: t_{0.975, 3} = 3.182446305284263 (tables); values 1..4: mean 2.5, sd sqrt(5/3)
    s = mean_ci95([1, 2, 3, 4])
    half = 3.182446305284263 * math.sqrt(5 / 3) / 2
    assert s["mean"] == 2.5
    assert s["ci95"] == pytest.approx([2.5 - half, 2.5 + half], rel=1e-12)


def test_mean_ci95_undefined_cases_are_none():
    assert mean_ci95([]) == {"mean": None, "ci95": [None, None], "sd": None, "n": 0}
    assert mean_ci95([2.0])["ci95"] == [None, None]


def test_wilson_interval_hand_value():
    # oracle: Wilson score interval for 0 of 20: [0, z^2 / (n + z^2)] = [0, 0.1611]
    s = proportion_ci95(0, 20)
    assert s["ci95"][0] == 0.0
    assert s["ci95"][1] == pytest.approx(1.959963984540054 ** 2 / (20 + 1.959963984540054 ** 2), rel=1e-12)


def test_paired_difference():
    d = paired_difference([3, 5, 7], [1, 2, 3])
    assert d["mean"] == pytest.approx(3.0)
    assert d["fraction_positive"] == 1.0


# ---- intervals that respect the range of their quantity



def test_positive_metrics_never_get_a_negative_lower_bound():
    # The two-seed case of the issue: mean 41 m, t interval [-213, 295]. Identity: Cox's
    # interval is exp(.) of a real interval, so it is > 0; it must still contain the mean.
    s = summarize_metric("path_error_accum_m", [10.0, 72.0])
    assert s["ci95"][0] > 0 and s["ci95"][0] <= s["mean"] <= s["ci95"][1]
    assert "Cox" in s["ci95_method"] and "sd" in s
    assert metric_kind("nees") == metric_kind("heading_error_rms_deg") == "positive"
    assert metric_kind("nees_log10") == "real"
    assert summarize_metric("landmarks_spurious", [0, 0, 0, 3])["ci95"][0] == 0.0   # a count, cut at 0


def test_positive_mean_interval_coverage_lognormal():
    # Oracle: known truth, log-normal metric (mu = 3, s = 0.8, mean exp(3 + 0.32)); 400 seeded
    # repetitions at n = 8 seeds. Nominal 95%, binomial sd 1.1%; accepted window [0.91, 0.99]
    # (Cox's interval is slightly conservative at small n).
    rng = np.random.default_rng(11)
    truth = math.exp(3 + 0.8 ** 2 / 2)
    hits = 0
    for _ in range(400):
        lo, hi = positive_mean_ci95(np.exp(3 + 0.8 * rng.standard_normal(8)))["ci95"]
        hits += lo <= truth <= hi
    assert 0.91 <= hits / 400 <= 0.99, hits


def test_fraction_interval_inside_unit_interval_and_covers():
    # The case: two seeds whose fractions gave [0.067, 1.316].
    s = summarize_metric("nees_in_95_fraction", [0.3, 1.0])
    assert 0.0 <= s["ci95"][0] <= s["mean"] <= s["ci95"][1] <= 1.0
    # Oracle: known truth, per-seed fractions ~ Beta(18, 2) (mean 0.9), n = 10 seeds, 400
    # repetitions; nominal 95% (binomial sd 1.1%), accepted window [0.90, 0.995].
    rng = np.random.default_rng(12)
    hits = 0
    for _ in range(400):
        lo, hi = fraction_mean_ci95(rng.beta(18, 2, 10))["ci95"]
        assert 0.0 <= lo <= hi <= 1.0
        hits += lo <= 0.9 <= hi
    assert 0.90 <= hits / 400 <= 0.995, hits
    with pytest.raises(ValueError):
        fraction_mean_ci95([0.5, 1.5])


def test_paired_divergence_difference_newcombe():
    # Identities: no discordant pairs -> difference 0 and the interval contains 0; all pairs
    # (1, 0) -> difference 1 with upper bound 1; the interval always lies in [-1, 1].
    same = paired_proportion_difference([1, 0, 1, 0, 0], [1, 0, 1, 0, 0])
    assert same["mean"] == 0 and same["ci95"][0] < 0 < same["ci95"][1]
    allon = paired_proportion_difference([1] * 6, [0] * 6)
    assert allon["mean"] == 1 and allon["ci95"][1] == 1.0 and allon["ci95"][0] > 0
    # Oracle: known truth, Monte Carlo: correlated pairs with P(a=1) = 0.3, P(b=1) = 0.15,
    # 30 seeds, 400 repetitions; nominal 95% (binomial sd 1.1%), window [0.91, 0.99].
    rng = np.random.default_rng(13)
    hits = 0
    for _ in range(400):
        u = rng.uniform(size=30)
        a, b = (u < 0.3).astype(float), (u < 0.15).astype(float)     # b = 1 implies a = 1
        flip = rng.uniform(size=30) < 0.1                             # some independent noise
        b[flip] = (rng.uniform(size=flip.sum()) < 0.15)
        p_b = 0.9 * 0.15 + 0.1 * 0.15
        lo, hi = paired_metric_difference("diverged", a, b)["ci95"]
        assert -1.0 <= lo <= hi <= 1.0
        hits += lo <= 0.3 - p_b <= hi
    assert 0.91 <= hits / 400 <= 0.99, hits


def test_wilson_bound_of_none_and_all_is_exact():
    # identity: 0 of n has lower bound exactly 0, n of n upper bound exactly 1 (not 2.8e-17 or 0.99999...)
    for n in (1, 6, 29, 400):
        assert proportion_ci95(0, n)["ci95"][0] == 0.0
        assert proportion_ci95(n, n)["ci95"][1] == 1.0


def test_paired_fraction_difference_stays_inside_minus_one_one_and_covers():
    # the t interval of these paired differences left [-1, 1] ([-1.385, -0.381] kind); the hybrid
    # score interval cannot: each fraction's Wilson interval is inside [0, 1]
    a, b = [0.05, 0.0, 0.1], [0.9, 1.0, 0.4]
    t = paired_difference(a, b)["ci95"]
    assert t[0] < -1.0
    d = paired_metric_difference("nees_in_95_fraction", a, b)
    assert -1.0 <= d["ci95"][0] <= d["mean"] <= d["ci95"][1] <= 1.0 and "hybrid score" in d["ci95_method"]
    # Oracle: known truth, Monte Carlo: per-seed fractions a ~ Beta(18, 2) (mean 0.9) and b its
    # correlated partner Beta-mixed down to mean 0.8, 10 seeds, 400 repetitions; nominal 95%
    # (binomial sd 1.1%), accepted window [0.90, 0.995] as for one fraction
    rng = np.random.default_rng(21)
    hits = 0
    for _ in range(400):
        x = rng.beta(18, 2, 10)
        y = np.clip(0.8 / 0.9 * x + rng.normal(0, 0.03, 10), 0, 1)
        lo, hi = paired_metric_difference("nees_in_95_fraction", x, y)["ci95"]
        assert -1.0 <= lo <= hi <= 1.0
        hits += lo <= 0.9 - 0.8 <= hi
    assert 0.90 <= hits / 400 <= 0.995, hits
