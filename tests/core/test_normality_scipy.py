"""The normality tests without scipy.stats: the same numbers as scipy.stats, bit for bit (Shapiro-Wilk
within R94's own approximations), and the analysis path never imports scipy.stats (its import costs
seconds per CLI run)."""

import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy import stats

from camsensor.core import normality as N


def _samples():
    rng = np.random.default_rng(0)
    for n in (8, 9, 20, 33, 100, 511, 2000, 5000):
        yield rng.normal(size=n) * 0.2 + 0.01
        yield rng.standard_t(3, size=n) * 0.2
        yield np.round(rng.normal(size=n), 2)


@pytest.mark.parametrize("a", list(_samples()))
def test_formulas_match_scipy_stats_exactly(a):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k2 = stats.normaltest(a)
        ad = stats.anderson(a, dist="norm", method="interpolate")
        sw = stats.shapiro(a)
    assert N._skew(a) == stats.skew(a)
    assert N._kurtosis(a) - 3 == stats.kurtosis(a, fisher=True)
    assert N._normaltest(a) == (k2.statistic, k2.pvalue)
    assert N._anderson_norm(a) == (ad.statistic, ad.pvalue)
    assert_shapiro_matches(N._shapiro_wilk(a), sw)


def assert_shapiro_matches(ours, sw):
    """Oracle: stats.shapiro, an independent implementation of the same algorithm (AS R94). Tolerance:
    scipy evaluates the normal quantile and tail by R94's 7-digit approximations (AS 111, AS 66) where
    camsensor uses the exact functions, which moves 1 - W and p by up to about 1e-6 relative."""
    w, p = ours
    assert abs(w - sw.statistic) <= 1e-5 * (1 - sw.statistic), (w, sw.statistic)
    assert abs(p - sw.pvalue) <= 1e-5 * sw.pvalue, (p, sw.pvalue)


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 11, 12, 13, 50, 4999])
def test_shapiro_wilk_matches_scipy_at_every_branch_of_r94(n):
    # n = 3 (exact p), 4-5 (one polynomial coefficient), 6-11 (small-n p), >= 12 (large-n p)
    rng = np.random.default_rng(n)
    for a in (rng.normal(size=n), rng.exponential(size=n), np.arange(float(n)) ** 1.5):
        assert_shapiro_matches(N._shapiro_wilk(a), stats.shapiro(a))


def test_analysis_path_does_not_import_scipy_stats():
    code = ("import sys, numpy as np\n"
            "from camsensor.core import analysis, normality\n"
            "rng = np.random.default_rng(1)\n"
            "normality.normality_tests(rng.normal(size=300)); normality.bivariate_normality(rng.normal(size=(300, 2)))\n"
            "w, p = normality._shapiro_wilk(np.arange(10.0) ** 1.5)\n"
            "from scipy import stats\n"
            "r = stats.shapiro(np.arange(10.0) ** 1.5)\n"
            "assert abs(w - r.statistic) <= 1e-5 * (1 - r.statistic) and abs(p - r.pvalue) <= 1e-5 * r.pvalue\n"
            "print('ok')\n")
    check = ("import sys\nfrom camsensor.core import analysis, normality\nimport numpy as np\n"
             "normality.normality_tests(np.random.default_rng(1).normal(size=300))\n"
             "print('scipy.stats' in sys.modules)\n")
    assert subprocess.run([sys.executable, "-c", check], capture_output=True, text=True,
                          check=True).stdout.strip() == "False"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.strip() == "ok"
