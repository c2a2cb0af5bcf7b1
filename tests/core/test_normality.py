"""Tests of camsensor.core.normality. Every numeric assertion names its oracle and tolerance."""

import json
import math

import numpy as np
import pytest
from scipy import stats

from camsensor.core import normality as nm


def _no_nan(obj) -> bool:
    """Oracle for 'NaN never appears': strict JSON serialization refuses NaN/inf."""
    json.dumps(obj, allow_nan=False)
    return True


def _u_batch(x: np.ndarray) -> np.ndarray:
    d = x - x.mean(axis=1, keepdims=True)
    return math.sqrt(math.pi / 2) * np.abs(d).mean(axis=1) / np.sqrt((d * d).mean(axis=1))


# ----------------------------------------------------------------- Geary by hand
def test_geary_hand_computed_small_sample():
    # Oracle: hand computation. x = [1,2,3,4,10]: xbar = 4, deviations -3,-2,-1,0,6;
    # mean|d| = 12/5 = 2.4; mean d^2 = 50/5 = 10, sqrt = 3.162278;
    # U = sqrt(pi/2) * 2.4 / 3.162278 = 1.2533141 * 0.7589466 = 0.951198;
    # Z = (0.951198 - 1) / (0.2661 / sqrt 5) = -0.048802 / 0.119004 = -0.41009;
    # p = 2 (1 - Phi(0.41009)) = 0.6817. |Z| < 1.96: not rejected.
    r = nm.geary([1, 2, 3, 4, 10])
    assert r["n"] == 5
    assert r["U"] == pytest.approx(0.951198, abs=1e-6)
    # 1e-3 relative: the code uses sqrt((pi-3)/2) = 0.266069, the paper prints 0.2661.
    assert r["Z"] == pytest.approx(-0.41009, rel=1e-3)
    assert r["p"] == pytest.approx(0.6817, abs=1e-3)
    assert r["reject"] is False
    assert r["z_crit"] == pytest.approx(1.959964, abs=1e-6)
    assert r["method"] == "asymptotic"
    assert _no_nan(r)


def test_geary_decision_rule_rejects_large_abs_z():
    # The paper prints the rule backwards; the correct rule rejects when |Z| > 1.96.
    # Oracle: hand computation.
    # (a) light tails: ten -1 and ten +1: |d| = 1 everywhere, rms = 1, U = sqrt(pi/2) = 1.253314;
    #     Z = 0.253314 / (0.266069 / sqrt 20) = 0.253314 / 0.059495 = 4.2577 -> reject.
    light = nm.geary([-1.0] * 10 + [1.0] * 10)
    assert light["U"] == pytest.approx(math.sqrt(math.pi / 2), abs=1e-12)
    assert light["Z"] == pytest.approx(4.2577, abs=1e-3)
    assert light["reject"] is True
    # (b) heavy tail: nine 0 and one 10: xbar = 1, |d| = 1 (x9) and 9, mean|d| = 1.8;
    #     mean d^2 = (9 + 81) / 10 = 9, rms = 3; U = 1.253314 * 0.6 = 0.751988;
    #     Z = -0.248012 / (0.266069 / sqrt 10) = -0.248012 / 0.084138 = -2.9477 -> reject.
    heavy = nm.geary([0.0] * 9 + [10.0])
    assert heavy["U"] == pytest.approx(0.751988, abs=1e-6)
    assert heavy["Z"] == pytest.approx(-2.9477, abs=1e-3)
    assert heavy["reject"] is True
    # (c) the boundary itself: a sample with small |Z| is not rejected (see the hand case above),
    #     and reject is exactly |Z| > z_crit.
    for r in (light, heavy, nm.geary([1, 2, 3, 4, 10])):
        assert r["reject"] == (abs(r["Z"]) > r["z_crit"])


def test_geary_constant_monte_carlo():
    # Oracle: Monte Carlo. sd of sqrt(n) (U - 1) under normality is the paper's 0.2661.
    # n = 1000, 5000 draws: the sd estimate's relative standard error is 1/sqrt(2*5000) = 1%;
    # the finite-n bias at n = 1000 is ~0.1%. Tolerance 3%.
    rng = np.random.default_rng(20240101)
    n = 1000
    u = np.concatenate([_u_batch(rng.standard_normal((1000, n))) for _ in range(5)])
    sd = float(np.std(math.sqrt(n) * (u - 1.0), ddof=1))
    assert sd == pytest.approx(0.2661, rel=0.03)
    assert nm.GEARY_SD == pytest.approx(0.2661, abs=1e-4)  # identity: sqrt((pi-3)/2)


def test_geary_false_rejection_rate_on_gaussian():
    # Oracle: the nominal size alpha = 5% (the asymptotic size at n = 100 is ~4.8%).
    # 1000 seeded draws of n = 100; binomial sd of the rate ~0.7%; the brief's window [2%, 8%].
    rejections = [nm.geary(np.random.default_rng(1000 + k).normal(3.0, 0.4, 100))["reject"] for k in range(1000)]
    rate = float(np.mean(rejections))
    assert 0.02 <= rate <= 0.08, rate


def test_geary_rejects_student_t3_at_n1000():
    # Oracle: known alternative. t(3) has U -> sqrt(pi/2) E|T| / sd(T) = 0.80, Z ~ -24 at n = 1000:
    # every one of 20 seeded draws must be rejected.
    for k in range(20):
        r = nm.geary(np.random.default_rng(500 + k).standard_t(3, 1000))
        assert r["reject"] is True
        assert r["Z"] < -1.96  # heavy tails push U below 1


def test_geary_small_sample_sizes():
    # Oracle: nominal size 5%, and DESIGN's statement that the asymptotic test has ~3% size
    # at n = 10. 4000 seeded samples of n = 10 -> binomial sd ~0.35%.
    rng = np.random.default_rng(7)
    samples = rng.standard_normal((4000, 10))
    asym = np.mean([nm.geary(s)["reject"] for s in samples])
    bs = np.mean([nm.geary(s, method="bonett_seier")["reject"] for s in samples])
    assert 0.02 <= asym <= 0.04, asym          # conservative, as DESIGN says (~2.9%)
    assert 0.035 <= bs <= 0.065, bs            # Bonett-Seier: near 5% (~4.1%)
    # Monte Carlo p-values: 300 samples, 1000 simulations each; size 5% +- 1.3% (binomial sd).
    mc = np.mean([nm.geary(s, method="monte_carlo", rng=np.random.default_rng(k), n_mc=1000)["reject"]
                  for k, s in enumerate(samples[:300])])
    assert 0.02 <= mc <= 0.09, mc


def test_geary_monte_carlo_is_reproducible_and_reports_method():
    x = np.random.default_rng(3).standard_normal(30)
    a = nm.geary(x, method="monte_carlo", rng=np.random.default_rng(11), n_mc=2000)
    b = nm.geary(x, method="monte_carlo", rng=np.random.default_rng(11), n_mc=2000)
    assert a == b  # identity: same seed, same answer
    assert a["method"] == "monte_carlo" and a["n_mc"] == 2000
    assert 0.0 < a["p"] <= 1.0
    # U and Z do not depend on the method (identity).
    assert a["U"] == nm.geary(x)["U"] and a["Z"] == nm.geary(x)["Z"]


def test_geary_bonett_seier_matches_its_formula():
    # Oracle: Bonett & Seier (2002) formula evaluated by hand-written numpy.
    x = np.random.default_rng(4).standard_normal(40)
    d = x - x.mean()
    w = 13.29 * (math.log(math.sqrt(np.mean(d ** 2))) - math.log(np.mean(np.abs(d))))
    zw = math.sqrt(42) * (w - 3) / 3.54
    r = nm.geary(x, method="bonett_seier")
    assert r["Z_w"] == pytest.approx(zw, rel=1e-12)
    assert r["p"] == pytest.approx(2 * stats.norm.sf(abs(zw)), rel=1e-12)


def test_geary_bad_and_degenerate_input():
    assert nm.geary([1.0, 2.0]) == {"n": 2, "skipped": "needs n >= 3 (have 2)"}
    const = nm.geary([0.5] * 50)
    assert "constant" in const["skipped"]
    with pytest.raises(ValueError):
        nm.geary([1.0, float("nan"), 2.0, 3.0])
    with pytest.raises(ValueError):
        nm.geary([1.0, 2.0, 3.0], alpha=1.5)
    with pytest.raises(ValueError):
        nm.geary([1.0, 2.0, 3.0], method="nope")


# ----------------------------------------------------------------- scipy tests
def test_scipy_tests_equal_scipy_directly():
    # Oracle: identity with scipy.stats called directly on the same data.
    x = np.random.default_rng(8).normal(0.0, 0.3, 400)
    r = nm.normality_tests(x)
    sw = stats.shapiro(x)
    # Shapiro-Wilk within R94's own approximations (tests/core/test_normality_scipy.py says which)
    assert abs(r["shapiro"]["W"] - sw.statistic) <= 1e-5 * (1 - sw.statistic)
    assert abs(r["shapiro"]["p"] - sw.pvalue) <= 1e-5 * sw.pvalue
    k2 = stats.normaltest(x)
    assert r["dagostino"]["K2"] == k2.statistic and r["dagostino"]["p"] == k2.pvalue
    ad = stats.anderson(x, dist="norm", method="interpolate")  # scipy >= 1.17: p-value, no deprecated API
    assert r["anderson"]["A2"] == float(ad.statistic) and r["anderson"]["p"] == float(ad.pvalue)
    assert r["anderson"]["reject"] == bool(ad.pvalue < 0.05)
    assert r["skew"] == pytest.approx(float(stats.skew(x)), rel=1e-12)
    assert r["excess_kurtosis"] == pytest.approx(float(stats.kurtosis(x)), rel=1e-12)
    assert r["n_run"] == 4
    assert _no_nan(r)


def test_anderson_crit_5pct_published_and_consistent_with_scipy_p():
    # Oracle 1: the published table (D'Agostino & Stephens 1986, Table 4.7, case 3): 0.752 at n -> inf,
    # modified by 1 + 0.75/n + 2.25/n^2; by hand at n = 20: 0.752 / 1.043125 = 0.72091 -> 0.721.
    assert nm.anderson_crit_5pct(20) == 0.721
    assert nm.anderson_crit_5pct(10**9) == 0.752
    # Oracle 2: identity with scipy's interpolated p (same table): A2 > crit_5pct exactly when p < 5%.
    # Normal and t(3) samples so both verdicts occur.
    verdicts = set()
    for k, n in enumerate((8, 20, 57, 1000) * 10):
        rng = np.random.default_rng(100 + k)
        x = rng.standard_normal(n) if k % 2 else rng.standard_t(3, n)
        r = nm.normality_tests(x)["anderson"]
        assert r["reject"] == (r["A2"] > r["crit_5pct"]) == (r["p"] < 0.05)
        verdicts.add(r["reject"])
    assert verdicts == {True, False}


def test_tests_skip_at_tiny_n_and_constant_input():
    r = nm.normality_tests(np.arange(5.0))
    assert r["dagostino"] == {"skipped": "needs n >= 8 (have 5)"}
    assert r["anderson"] == {"skipped": "needs n >= 8 (have 5)"}
    assert "W" in r["shapiro"] and "U" in r["geary"]
    assert r["n_run"] == 2
    assert _no_nan(r)
    r = nm.normality_tests(np.arange(10.0))
    assert "note" in r["dagostino"]       # n < 20: kurtosis part approximate
    c = nm.normality_tests(np.full(100, 0.25))
    assert all("skipped" in c[k] for k in ("geary", "shapiro", "dagostino", "anderson"))
    assert c["skew"] is None and c["excess_kurtosis"] is None
    assert "constant" in c["summary"]
    assert _no_nan(c)
    e = nm.normality_tests([])
    assert e["n_run"] == 0 and _no_nan(e)


def test_shapiro_large_n_uses_deterministic_subsample():
    x = np.random.default_rng(9).standard_normal(12000)
    a = nm.normality_tests(x)["shapiro"]
    b = nm.normality_tests(x)["shapiro"]
    assert a == b and a["n_used"] == 5000 and "subsample" in a["note"]


def test_summary_strings():
    gauss = nm.normality_tests(np.random.default_rng(10).standard_normal(500))
    assert gauss["summary"].startswith("normality not rejected by any of 4 tests")
    t3 = nm.normality_tests(np.random.default_rng(11).standard_t(3, 2000), expected_excess_kurtosis=0.4)
    assert t3["summary"].startswith("normality rejected by 4 of 4 tests")
    assert "heavy tails (excess kurtosis" in t3["summary"]
    assert "expected from pooling" in t3["summary"] and "0.40" in t3["summary"]
    small = nm.normality_tests(np.random.default_rng(12).standard_normal(20))
    assert "conservative" in small["summary"]


# ----------------------------------------------------------------- bivariate
def _mardia_loops(xy):
    """Independent implementation: explicit double loop with S^-1 (divisor n)."""
    n = len(xy)
    d = xy - xy.mean(axis=0)
    s_inv = np.linalg.inv(d.T @ d / n)
    b1 = 0.0
    for i in range(n):
        for j in range(n):
            b1 += float(d[i] @ s_inv @ d[j]) ** 3
    b1 /= n * n
    b2 = sum(float(d[i] @ s_inv @ d[i]) ** 2 for i in range(n)) / n
    return b1, b2


def _hz_loops(xy):
    """Independent implementation of the Henze-Zirkler statistic (Henze & Zirkler 1990)."""
    n, p = xy.shape
    d = xy - xy.mean(axis=0)
    s_inv = np.linalg.inv(d.T @ d / n)
    beta = (1 / math.sqrt(2)) * ((2 * p + 1) / 4) ** (1 / (p + 4)) * n ** (1 / (p + 4))
    b2 = beta ** 2
    t1 = sum(math.exp(-b2 / 2 * float((xy[i] - xy[j]) @ s_inv @ (xy[i] - xy[j])))
             for i in range(n) for j in range(n)) / n
    t2 = 2 * (1 + b2) ** (-p / 2) * sum(math.exp(-b2 / (2 * (1 + b2)) * float(d[i] @ s_inv @ d[i]))
                                         for i in range(n))
    return t1 - t2 + n * (1 + 2 * b2) ** (-p / 2)


def test_mardia_and_hz_match_double_loop():
    # Oracle: independent explicit double-loop computation; tolerance 1e-9 relative (round-off).
    xy = np.random.default_rng(13).standard_t(5, (40, 2)) @ np.array([[1.0, 0.3], [0.0, 0.5]])
    r = nm.bivariate_normality(xy)
    b1, b2 = _mardia_loops(xy)
    assert r["mardia_skew"]["b1"] == pytest.approx(b1, rel=1e-9)
    assert r["mardia_skew"]["statistic"] == pytest.approx(40 * b1 / 6, rel=1e-9)
    assert r["mardia_skew"]["df"] == 4
    assert r["mardia_skew"]["p"] == pytest.approx(stats.chi2.sf(40 * b1 / 6, 4), rel=1e-9)
    assert r["mardia_kurtosis"]["b2"] == pytest.approx(b2, rel=1e-9)
    z = (b2 - 8) / math.sqrt(64 / 40)
    assert r["mardia_kurtosis"]["statistic"] == pytest.approx(z, rel=1e-9)
    assert r["henze_zirkler"]["statistic"] == pytest.approx(_hz_loops(xy), rel=1e-9)
    assert _no_nan(r)


def test_bivariate_false_rejection_rate_and_power():
    # Oracle: nominal size 5%. 300 seeded bivariate Gaussian draws of n = 200 (correlated,
    # unequal scales: the tests are affine invariant); binomial sd ~1.3%; window [1%, 10%].
    cov_l = np.array([[0.4, 0.0], [0.1, 0.2]])
    rej = np.zeros(3)
    for k in range(300):
        xy = np.random.default_rng(2000 + k).standard_normal((200, 2)) @ cov_l.T
        r = nm.bivariate_normality(xy)
        rej += [r["mardia_skew"]["reject"], r["mardia_kurtosis"]["reject"], r["henze_zirkler"]["reject"]]
    rates = rej / 300
    assert np.all((rates >= 0.01) & (rates <= 0.10)), rates
    # Heavy tails: bivariate t(3), n = 500: all three tests reject in each of 10 seeded draws.
    for k in range(10):
        r = nm.bivariate_normality(np.random.default_rng(3000 + k).standard_t(3, (500, 2)))
        assert r["mardia_kurtosis"]["reject"] and r["henze_zirkler"]["reject"] and r["mardia_skew"]["reject"]


def test_bivariate_degenerate_and_bad_input():
    assert "skipped" in nm.bivariate_normality(np.zeros((3, 2)))
    collinear = np.random.default_rng(1).standard_normal(50)
    r = nm.bivariate_normality(np.c_[collinear, 2 * collinear])
    assert "singular" in r["skipped"]
    with pytest.raises(ValueError):
        nm.bivariate_normality(np.zeros((10, 3)))


def test_hz_large_n_subsamples():
    xy = np.random.default_rng(14).standard_normal((6000, 2))
    r = nm.bivariate_normality(xy)["henze_zirkler"]
    assert r["n_used"] == nm.HZ_MAX_N and "subsample" in r["note"]


# Fisher's iris, Iris setosa (R's `iris[1:50, 1:4]`): sepal length, sepal width, petal length, petal width (cm)
IRIS_SETOSA = np.array([
    [5.1, 3.5, 1.4, 0.2], [4.9, 3.0, 1.4, 0.2], [4.7, 3.2, 1.3, 0.2], [4.6, 3.1, 1.5, 0.2], [5.0, 3.6, 1.4, 0.2],
    [5.4, 3.9, 1.7, 0.4], [4.6, 3.4, 1.4, 0.3], [5.0, 3.4, 1.5, 0.2], [4.4, 2.9, 1.4, 0.2], [4.9, 3.1, 1.5, 0.1],
    [5.4, 3.7, 1.5, 0.2], [4.8, 3.4, 1.6, 0.2], [4.8, 3.0, 1.4, 0.1], [4.3, 3.0, 1.1, 0.1], [5.8, 4.0, 1.2, 0.2],
    [5.7, 4.4, 1.5, 0.4], [5.4, 3.9, 1.3, 0.4], [5.1, 3.5, 1.4, 0.3], [5.7, 3.8, 1.7, 0.3], [5.1, 3.8, 1.5, 0.3],
    [5.4, 3.4, 1.7, 0.2], [5.1, 3.7, 1.5, 0.4], [4.6, 3.6, 1.0, 0.2], [5.1, 3.3, 1.7, 0.5], [4.8, 3.4, 1.9, 0.2],
    [5.0, 3.0, 1.6, 0.2], [5.0, 3.4, 1.6, 0.4], [5.2, 3.5, 1.5, 0.2], [5.2, 3.4, 1.4, 0.2], [4.7, 3.2, 1.6, 0.2],
    [4.8, 3.1, 1.6, 0.2], [5.4, 3.4, 1.5, 0.4], [5.2, 4.1, 1.5, 0.1], [5.5, 4.2, 1.4, 0.2], [4.9, 3.1, 1.5, 0.2],
    [5.0, 3.2, 1.2, 0.2], [5.5, 3.5, 1.3, 0.2], [4.9, 3.6, 1.4, 0.1], [4.4, 3.0, 1.3, 0.2], [5.1, 3.4, 1.5, 0.2],
    [5.0, 3.5, 1.3, 0.3], [4.5, 2.3, 1.3, 0.3], [4.4, 3.2, 1.3, 0.2], [5.0, 3.5, 1.6, 0.6], [5.1, 3.8, 1.9, 0.4],
    [4.8, 3.0, 1.4, 0.3], [5.1, 3.8, 1.6, 0.2], [4.6, 3.2, 1.4, 0.2], [5.3, 3.7, 1.5, 0.2], [5.0, 3.3, 1.4, 0.2],
])


def test_hz_matches_published_iris_setosa_values():
    # Oracle 1: published value. Korkmaz, Goksuluk & Zararsiz (2014), "MVN: An R package for assessing
    # multivariate normality", The R Journal 6(2):151-162: hzTest(iris[1:50, 1:4]) (covariance with
    # divisor n) gives HZ = 0.9488453, p = 0.04995356; Trujillo-Ortiz's HZmvntest (MATLAB) prints the
    # same. Printed to 7 significant digits: tolerance 1e-6 relative. p = 4 here exercises the
    # dimension-dependent lognormal moments that the (u, v) case (p = 2) alone would not.
    assert IRIS_SETOSA.mean(axis=0) == pytest.approx([5.006, 3.428, 1.462, 0.246], abs=1e-12)  # R's means
    r = nm._henze_zirkler(nm._whiten(IRIS_SETOSA), 0.05)
    assert r["statistic"] == pytest.approx(0.9488453, rel=1e-6)
    assert r["p"] == pytest.approx(0.04995356, rel=1e-6)
    assert r["reject"] is True and r["n_used"] == 50
    # Oracle 2: Praat's regression test (dwtest/test_henzeZirklerMultivariateNormalityTest.praat), which
    # whitens with divisor n - 1 and reports the smoothing h = 1 / (sqrt(2) beta): HZ = 0.958366538697967,
    # p = 0.04292525730817163, h = 0.5541226910830553. We agree to 1e-7 in HZ (tolerance 1e-6) and
    # 1.5e-6 in p (tolerance 1e-5: p's relative slope in HZ is ~15 here, so 1e-7 in HZ is 1.5e-6 in p).
    d = IRIS_SETOSA - IRIS_SETOSA.mean(axis=0)
    w, v = np.linalg.eigh(d.T @ d / (len(d) - 1))
    r1 = nm._henze_zirkler(d @ v / np.sqrt(w), 0.05)
    assert r1["statistic"] == pytest.approx(0.958366538697967, rel=1e-6)
    assert r1["p"] == pytest.approx(0.04292525730817163, rel=1e-5)
    assert 1.0 / (math.sqrt(2.0) * r1["beta"]) == pytest.approx(0.5541226910830553, rel=1e-12)


@pytest.mark.parametrize("n", [20, 50, 200])
def test_hz_size_under_bivariate_normal(n):
    # Oracle: the nominal size. Under bivariate normal data (correlated, unequal scales: the test is
    # affine invariant) the rejection rate at alpha = 0.05 over N = 2000 seeded samples is binomial
    # with sd sqrt(0.05 * 0.95 / 2000) = 0.0049; band 0.05 +- 3 sd = [0.035, 0.065].
    # (Observed: 0.043, 0.052, 0.048; the lognormal null approximation is slightly conservative at n = 20.)
    L = np.array([[0.4, 0.0], [0.1, 0.2]])
    N = 2000
    rej = [nm._henze_zirkler(nm._whiten(np.random.default_rng(10_000 * n + k).standard_normal((n, 2)) @ L.T),
                             0.05)["reject"] for k in range(N)]
    assert 0.035 <= np.mean(rej) <= 0.065, np.mean(rej)


def test_hz_subsample_keeps_the_size(monkeypatch):
    # Oracle: the nominal size again. With the cap lowered to m = 100, 1000 seeded normal samples of
    # n = 1000 are each tested on their fixed-seed subsample: an iid sample of the same law, so the
    # rate is binomial around 0.05 with sd 0.0069; band +- 3 sd = [0.029, 0.071]. Fails (checked) when
    # the subsample is not re-whitened.
    monkeypatch.setattr(nm, "HZ_MAX_N", 100)
    rej = []
    for k in range(1000):
        r = nm._henze_zirkler(nm._whiten(np.random.default_rng(50_000 + k).standard_normal((1000, 2))), 0.05)
        assert r["n_used"] == 100
        rej.append(r["reject"])
    assert 0.029 <= np.mean(rej) <= 0.071, np.mean(rej)


def test_hz_pair_sum_matches_pdist():
    # Oracle: independent implementation, scipy.spatial.distance.pdist (squared Euclidean distances of
    # the whitened rows, each unordered pair once) -> n + 2 sum exp(-b2/2 d2). Tolerance 1e-12 relative
    # (summation order only). n = 900 (float64: below HZ_FLOAT32_N) spans several 64-row blocks and
    # a ragged last block.
    from scipy.spatial.distance import pdist
    assert 900 < nm.HZ_FLOAT32_N
    y = nm._whiten(np.random.default_rng(17).standard_t(4, (900, 2)))
    b2 = 2.7
    ref = 900 + 2.0 * float(np.exp(-0.5 * b2 * pdist(y, "sqeuclidean")).sum())
    assert nm._hz_pair_sum(y, b2) == pytest.approx(ref, rel=1e-12)


def test_hz_float32_kernel_matches_float64():
    # Oracle: the same sum by pdist in float64 (an independent implementation). From n = HZ_FLOAT32_N
    # the kernel runs in float32: tolerance 1e-6 relative on the pair sum (each term within 1e-7; the
    # observed error is ~3e-8), and the statistic and p-value within 5e-6 / 1e-4 relative of the
    # float64 path (observed 1.5e-6 / 3e-5 at n = 500-2000).
    from scipy.spatial.distance import pdist
    n = nm.HZ_MAX_N
    assert n >= nm.HZ_FLOAT32_N > 50       # the published-value tests (n = 40-50) run in float64
    y = nm._whiten(np.random.default_rng(19).standard_t(6, (n, 2)))
    beta = (1.0 / math.sqrt(2.0)) * (5 / 4.0) ** (1.0 / 6) * n ** (1.0 / 6)
    b2 = beta * beta
    ref = n + 2.0 * float(np.exp(-0.5 * b2 * pdist(y, "sqeuclidean")).sum())
    assert nm._hz_pair_sum(y, b2) == pytest.approx(ref, rel=1e-6)
    r32 = nm._henze_zirkler(y, 0.05)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(nm, "HZ_FLOAT32_N", n + 1)
        r64 = nm._henze_zirkler(y, 0.05)
    assert r32["statistic"] == pytest.approx(r64["statistic"], rel=5e-6)
    assert r32["p"] == pytest.approx(r64["p"], rel=1e-4)


# ----------------------------------------------------------------- Q-Q and pooling
def test_qq_data_shape_and_extremes():
    x = np.random.default_rng(15).standard_t(4, 1000) * 0.3 + 1.0
    q = nm.qq_data(x, max_points=200)
    assert len(q["theoretical"]) == len(q["sample"]) == 200 and q["n"] == 1000
    z = np.sort((x - x.mean()) / x.std(ddof=1))
    # Oracle: identity. Both tails' 5 most extreme points are kept exactly.
    assert q["sample"][:5] == pytest.approx(list(z[:5]), rel=1e-12)
    assert q["sample"][-5:] == pytest.approx(list(z[-5:]), rel=1e-12)
    # Oracle: Blom positions Phi^-1((i - 3/8) / (n + 1/4)) at i = 1 and i = n.
    assert q["theoretical"][0] == pytest.approx(stats.norm.ppf(0.625 / 1000.25), rel=1e-12)
    assert q["theoretical"][-1] == pytest.approx(stats.norm.ppf(999.625 / 1000.25), rel=1e-12)
    assert np.all(np.diff(q["theoretical"]) > 0) and np.all(np.diff(q["sample"]) >= 0)
    small = nm.qq_data(x[:50])
    assert len(small["sample"]) == 50
    assert nm.qq_data([])["sample"] == []
    assert "note" in nm.qq_data([2.0] * 10)
    assert _no_nan(nm.qq_data([2.0] * 10))


def test_pooled_kurtosis_formula_vs_monte_carlo_mixture():
    # Oracle: Monte Carlo of a Gaussian scale mixture. sigmas 0.1 / 0.4 px, shares 70 / 30%.
    # Formula: E s^2 = 0.7*0.01 + 0.3*0.16 = 0.055; E s^4 = 0.7*1e-4 + 0.3*0.0256 = 0.00775;
    # 3 * 0.00775 / 0.055^2 - 3 = 4.6860. 4e6 draws; sample kurtosis se here ~0.03; tolerance 0.15.
    expected = nm.pooled_kurtosis_expected([0.1, 0.4], [0.7, 0.3])
    assert expected == pytest.approx(3 * 0.00775 / 0.055 ** 2 - 3, rel=1e-12)
    rng = np.random.default_rng(16)
    n = 4_000_000
    s = np.where(rng.random(n) < 0.7, 0.1, 0.4)
    mc = float(stats.kurtosis(rng.standard_normal(n) * s))
    assert mc == pytest.approx(expected, abs=0.15)
    # Identity: equal sigmas -> a plain Gaussian -> 0.
    assert nm.pooled_kurtosis_expected([0.3, 0.3, 0.3]) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        nm.pooled_kurtosis_expected([0.1, 0.2], [1.0])


@pytest.mark.slow
def test_hz_size_at_the_subsample_cap():
    # Oracle: the nominal size at n = HZ_MAX_N (2000), the largest n an analysis tests: 400 seeded
    # normal samples (correlated, unequal scales), binomial sd sqrt(0.05 * 0.95 / 400) = 0.011;
    # band 0.05 +- 3 sd = [0.017, 0.083]. (Observed 0.0475 with seeds 7000..7399 uncorrelated.)
    L = np.array([[0.4, 0.0], [0.1, 0.2]])
    n = nm.HZ_MAX_N
    assert n == 2000
    rej = [nm._henze_zirkler(nm._whiten(np.random.default_rng(70_000 + k).standard_normal((n, 2)) @ L.T),
                             0.05)["reject"] for k in range(400)]
    assert 0.017 <= np.mean(rej) <= 0.083, np.mean(rej)


def test_henze_zirkler_apart_is_the_bivariate_entry():
    """normality.henze_zirkler_test (what the CLI runs beside the validation) against
    bivariate_normality's own entry (oracle: the same function on the same data), and the
    bivariate answer without it keeps every other key; both skip alike."""
    rng = np.random.default_rng(3)
    for n in (40, 1500, 6000):   # float64, float32 and the subsampled kernel
        xy = rng.standard_t(5, size=(n, 2)) @ np.array([[1.0, 0.3], [0.0, 0.7]])
        full = nm.bivariate_normality(xy, 0.05)
        assert nm.henze_zirkler_test(xy, 0.05) == full["henze_zirkler"]
        without = nm.bivariate_normality(xy, 0.05, henze_zirkler=False)
        assert without == {k: v for k, v in full.items() if k != "henze_zirkler"}
    assert nm.henze_zirkler_test(np.ones((30, 2)), 0.05) is None          # singular covariance
    assert "skipped" in nm.bivariate_normality(np.ones((30, 2)), 0.05)
    assert nm.henze_zirkler_test(rng.normal(size=(3, 2)), 0.05) is None   # too few points
