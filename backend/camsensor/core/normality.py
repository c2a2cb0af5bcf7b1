"""Normality tests for pixel residuals: Geary (the paper's eq. 7-8), scipy's
Shapiro-Wilk, D'Agostino K^2 and Anderson-Darling, Mardia and Henze-Zirkler for
the (u, v) pair, and Q-Q plot data.

Everything returned is plain Python (float, int, bool, str, list, dict, None):
JSON-safe, and NaN never appears. A test that cannot run says why:
``{"skipped": "needs n >= 8"}``.

Geary's decision rule is printed backwards in the paper; the rule used here is
the standard two-sided one: reject normality when |Z| > z_(alpha/2).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any, SupportsFloat

import numpy as np
import numpy.typing as npt
# scipy.special, not scipy.stats: importing scipy.stats costs 1.5-2.8 s on every run (it builds
# its distributions' docstrings); the formulas below are scipy.stats' own, term for term, so
# every number is the same (tests/core/test_normality_scipy.py compares them bit for bit).
from .special import chdtrc, log_ndtr, ndtr, ndtri

__all__ = [
    "GEARY_SD", "HZ_FLOAT32_N", "HZ_MAX_N", "anderson_crit_5pct", "bivariate_normality", "geary",
    "henze_zirkler_test", "normality_tests", "pooled_kurtosis_expected", "qq_data",
]

# Asymptotic sd of sqrt(n) * (U - 1) under normality: sqrt((pi - 3) / 2) = 0.26607...
# The paper prints 0.2661; we use the exact value (they agree to 4 digits).
GEARY_SD = math.sqrt((math.pi - 3.0) / 2.0)

GEARY_METHODS = ("asymptotic", "monte_carlo", "bonett_seier")
SHAPIRO_MAX_N = 5000          # scipy: p-values may be inaccurate above this
# Henze-Zirkler is O(n^2): larger samples are tested on a fixed-seed random subsample of
# HZ_MAX_N points. That is a valid test of the same hypothesis (rows drawn without regard
# to their values are an iid sample of the same distribution; the subsample is re-whitened
# and beta uses its size), and it bounds the cost at HZ_MAX_N^2 / 2 kernel terms: 2e6, ~8-15 ms
# per group (an analysis runs it on ~9 groups). Why 2000 (5000 before: 12.5e6 terms, 0.1-0.2 s
# per group, a third of a 400-image analysis): its size is the nominal 5% already (0.0475 over 400
# seeded normal samples, tests/core/test_normality.py), but its power against subtle departures
# is lower than at 5000: a 50/50 mixture of sigma and 1.3 sigma is rejected in 28% of samples at
# n = 2000 against 51% at 5000 (1.2 sigma: 11% / 13%; bench/bench_hz.py). The
# other tests of a group (Mardia, D'Agostino, Anderson-Darling, Geary) still use every corner.
HZ_MAX_N = 2000
HZ_FLOAT32_N = 1000           # from here the pair kernel runs in float32 (_hz_pair_sum)
_SUBSAMPLE_SEED = 0           # fixed: the same input always gives the same result
_MIN_N = {"geary": 3, "shapiro": 3, "dagostino": 8, "anderson": 8, "moments": 3,
          "bivariate": 8}
# Stephens' asymptotic 5% critical value of A^2 (mean and sd estimated), for display.
_AD_CRIT_5PCT = 0.752


# ----------------------------------------------------------------- helpers
def _as_1d(x: npt.ArrayLike) -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    if not np.all(np.isfinite(a)):
        raise ValueError("residuals contain NaN or infinite values; remove them before testing")
    return a


def _check_alpha(alpha: float) -> float:
    alpha = float(alpha)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be between 0 and 1 (got {alpha})")
    return alpha


def _is_constant(a: np.ndarray) -> bool:
    # Relative test so that e.g. [1e6, 1e6 + 1e-10] counts as constant (round-off only).
    return a.size == 0 or float(np.ptp(a)) <= 1e-12 * max(1.0, float(np.max(np.abs(a))))


def _skip_reason(a: np.ndarray, need: int) -> str | None:
    if a.size < need:
        return f"needs n >= {need} (have {a.size})"
    if _is_constant(a):
        return "constant input (sigma = 0): there is no spread to test"
    return None


def _f(v: SupportsFloat) -> float:
    """Plain float; callers guarantee finiteness (we never hand out NaN)."""
    out = float(v)
    if not math.isfinite(out):
        raise FloatingPointError("internal: non-finite statistic")
    return out


def _geary_u(a: np.ndarray) -> np.ndarray:
    """U along the last axis (eq. 7): sqrt(pi/2) * mean|x - xbar| / sqrt(mean (x - xbar)^2)."""
    d = a - a.mean(axis=-1, keepdims=True)
    u: np.ndarray = math.sqrt(math.pi / 2.0) * np.abs(d).mean(axis=-1) / np.sqrt((d * d).mean(axis=-1))
    return u


# ----------------------------------------------------------------- Geary
def geary(x: npt.ArrayLike, alpha: float = 0.05, *, method: str = "asymptotic",
          rng: np.random.Generator | None = None, n_mc: int = 5000) -> dict[str, Any]:
    """Geary's test of normality (paper eq. 7-8) with the correct two-sided rule.

    U = sqrt(pi/2) * mean|x - xbar| / sqrt(mean (x - xbar)^2) is 1 for a normal sample
    and falls with heavy tails; Z = (U - 1) / (0.2661 / sqrt(n)). Normality is rejected
    when |Z| > z_(alpha/2) (the paper prints this rule backwards).

    Parameters
    ----------
    x : array_like
        The residuals, any shape (flattened); finite values only.
    alpha : float, optional
        Significance level, 0 < alpha < 1. Default 0.05.
    method : {"asymptotic", "monte_carlo", "bonett_seier"}, optional
        "asymptotic" (the paper's test): p = 2 (1 - Phi(|Z|)); conservative at small n
        (size ~3% at n = 10, ~4% at n = 20).
        "monte_carlo": p from `n_mc` simulated normal samples of the same n (U does not
        depend on the mean or sd, so this is exact up to Monte Carlo error); equal-tailed
        two-sided p; reject when p < alpha.
        "bonett_seier": Bonett & Seier (2002), w = 13.29 (ln sqrt(m2) - ln mean|x - xbar|),
        z_w = sqrt(n + 2) (w - 3) / 3.54, which keeps the size near alpha at small n.
    rng : numpy.random.Generator, optional
        For "monte_carlo"; None uses a fixed seed, so results are reproducible.
    n_mc : int, optional
        Number of Monte Carlo samples (>= 100). Default 5000.

    Returns
    -------
    dict
        {"n", "U", "Z", "p", "reject", "z_crit", "method"}, plus "Z_w" (Bonett-Seier) or
        "n_mc" (Monte Carlo). Z is always the asymptotic Z. When the test cannot run
        (n < 3, constant input): {"n", "skipped": reason}. Plain Python values, never NaN.

    Raises
    ------
    ValueError
        If `x` contains NaN or inf, `alpha` is outside (0, 1), `method` is unknown or
        `n_mc` < 100.

    References
    ----------
    .. [1] Geary, R. C., "The ratio of the mean deviation to the standard deviation as a test of
       normality", Biometrika 27(3/4), 310-332, 1935.
    .. [2] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
       Robot Vision (CRV), 2007, eq. 7-9 (docs/method.md: the errata).

    Examples
    --------
    >>> from camsensor.core.normality import geary
    >>> r = geary([1, 2, 3, 4, 10])
    >>> round(r["U"], 4), round(r["Z"], 3), r["reject"]
    (0.9512, -0.41, False)
    >>> geary([0.0] * 9 + [10.0])["reject"]          # one outlier in ten: heavy-tailed
    True
    >>> geary([1.0, 2.0])
    {'n': 2, 'skipped': 'needs n >= 3 (have 2)'}
    """
    alpha = _check_alpha(alpha)
    if method not in GEARY_METHODS:
        raise ValueError(f"unknown Geary method {method!r}; use one of {', '.join(GEARY_METHODS)}")
    a = _as_1d(x)
    n = int(a.size)
    reason = _skip_reason(a, _MIN_N["geary"])
    if reason:
        return {"n": n, "skipped": reason}

    u = float(_geary_u(a))
    z = (u - 1.0) / (GEARY_SD / math.sqrt(n))
    z_crit = float(_norm_isf(alpha / 2.0))
    out: dict[str, Any] = {"n": n, "U": _f(u), "Z": _f(z), "z_crit": z_crit, "method": method}

    if method == "asymptotic":
        out["p"] = _f(2.0 * _norm_sf(abs(z)))
        out["reject"] = bool(abs(z) > z_crit)
    elif method == "bonett_seier":
        d = a - a.mean()
        w = 13.29 * (math.log(math.sqrt(float(np.mean(d * d)))) - math.log(float(np.mean(np.abs(d)))))
        zw = math.sqrt(n + 2.0) * (w - 3.0) / 3.54
        out["Z_w"] = _f(zw)
        out["p"] = _f(2.0 * _norm_sf(abs(zw)))
        out["reject"] = bool(abs(zw) > z_crit)
    else:  # monte_carlo
        if n_mc < 100:
            raise ValueError("n_mc must be at least 100 for a usable Monte Carlo p-value")
        gen = rng if rng is not None else np.random.default_rng(_SUBSAMPLE_SEED)
        n_le = n_ge = 0
        chunk = max(1, 2_000_000 // n)          # bound memory to ~16 MB per chunk
        done = 0
        while done < n_mc:
            k = min(chunk, n_mc - done)
            u_sim = _geary_u(gen.standard_normal((k, n)))
            n_le += int(np.sum(u_sim <= u))
            n_ge += int(np.sum(u_sim >= u))
            done += k
        # Equal-tailed p: U's null distribution is skewed at small n, so |Z| is not
        # a fair two-sided measure there. The +1 keeps p > 0 (valid MC p-value).
        p = min(1.0, 2.0 * min(n_le + 1, n_ge + 1) / (n_mc + 1))
        out["p"] = _f(p)
        out["reject"] = bool(p < alpha)
        out["n_mc"] = int(n_mc)
    return out


# ----------------------------------------------------------------- scipy tests
def _shapiro(a: np.ndarray, alpha: float) -> dict[str, Any]:
    reason = _skip_reason(a, _MIN_N["shapiro"])
    if reason:
        return {"skipped": reason}
    out: dict[str, Any] = {}
    sample = a
    if a.size > SHAPIRO_MAX_N:
        # scipy's p is unreliable above 5000 points: test a fixed random subsample
        # (fixed seed -> deterministic). A sorted/evenly-spaced subsample would not do:
        # it is not a sample from the distribution and would inflate W.
        idx = np.random.default_rng(_SUBSAMPLE_SEED).choice(a.size, SHAPIRO_MAX_N, replace=False)
        sample = a[np.sort(idx)]
        out["note"] = (f"tested a fixed random subsample of {SHAPIRO_MAX_N} of {a.size} points "
                       "(Shapiro-Wilk p-values are unreliable above 5000)")
    if _is_constant(sample):
        return {"skipped": "constant input (sigma = 0): there is no spread to test"}
    w, pw = _shapiro_wilk(sample)
    out.update({"W": _f(w), "p": _f(pw), "reject": bool(pw < alpha),
                "n_used": int(sample.size)})
    return out


def _dagostino(a: np.ndarray, alpha: float) -> dict[str, Any]:
    reason = _skip_reason(a, _MIN_N["dagostino"])
    if reason:
        return {"skipped": reason}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")        # scipy warns for n < 20; we say it in "note"
        k2, pk = _normaltest(a)
    out: dict[str, Any] = {"K2": _f(k2), "p": _f(pk), "reject": bool(pk < alpha)}
    if a.size < 20:
        out["note"] = "the kurtosis part of K^2 is only approximate for n < 20"
    return out


def anderson_crit_5pct(n: int) -> float:
    """Stephens' 5% critical value of A^2 with mean and sd estimated (D'Agostino & Stephens
    1986, Table 4.7: 0.752 / (1 + 0.75/n + 2.25/n^2)), rounded to 3 digits as scipy does.
    Shown beside the statistic only; the decision uses scipy's p-value."""
    return float(np.around(_AD_CRIT_5PCT / (1.0 + 0.75 / n + 2.25 / n / n), 3))


def _anderson(a: np.ndarray, alpha: float) -> dict[str, Any]:
    reason = _skip_reason(a, _MIN_N["anderson"])
    if reason:
        return {"skipped": reason}
    # scipy >= 1.17 interpolates the p-value in Stephens' table itself (method="interpolate");
    # the table spans 1%..15% only, so p is clipped to that range.
    a2, p = _anderson_norm(a)
    return {"A2": _f(a2), "crit_5pct": anderson_crit_5pct(a.size), "p": _f(p),
            "reject": bool(p < alpha),
            "p_note": "interpolated in Stephens' table (scipy); clipped to [0.01, 0.15]"}


# ----------------------------------------------------------------- all together
def _shape_phrase(skew: float, exkurt: float, n: int) -> str:
    """Describe the departure only where it exceeds ~2 standard errors of the estimate."""
    parts = []
    if exkurt > 2.0 * math.sqrt(24.0 / n):
        parts.append(f"heavy tails (excess kurtosis {exkurt:.2f})")
    elif exkurt < -2.0 * math.sqrt(24.0 / n):
        parts.append(f"light tails (excess kurtosis {exkurt:.2f})")
    if abs(skew) > 2.0 * math.sqrt(6.0 / n):
        parts.append(f"skewed to the {'right' if skew > 0 else 'left'} (skewness {skew:.2f})")
    return ", ".join(parts)


def normality_tests(x: npt.ArrayLike, alpha: float = 0.05, *, geary_method: str = "asymptotic",
                    rng: np.random.Generator | None = None,
                    expected_excess_kurtosis: float | None = None) -> dict[str, Any]:
    """Geary + Shapiro-Wilk + D'Agostino K^2 + Anderson-Darling, skewness, excess kurtosis.

    Returns {"n", "alpha", "geary", "shapiro", "dagostino", "anderson", "skew",
    "excess_kurtosis", "n_rejected", "n_run", "summary"}. Each test is a dict with its
    statistic, "p" and "reject", or {"skipped": reason}. skew / excess_kurtosis are the
    plain moment estimates (scipy's bias=True), None when n < 3 or the input is constant.
    expected_excess_kurtosis (e.g. from pooled_kurtosis_expected) is quoted in the summary.
    """
    alpha = _check_alpha(alpha)
    a = _as_1d(x)
    n = int(a.size)
    out: dict[str, Any] = {"n": n, "alpha": alpha,
                 "geary": geary(a, alpha, method=geary_method, rng=rng),
                 "shapiro": _shapiro(a, alpha),
                 "dagostino": _dagostino(a, alpha),
                 "anderson": _anderson(a, alpha)}
    if _skip_reason(a, _MIN_N["moments"]) is None:
        out["skew"] = _f(_skew(a))
        out["excess_kurtosis"] = _f(_kurtosis(a) - 3)
    else:
        out["skew"] = out["excess_kurtosis"] = None

    names = ("geary", "shapiro", "dagostino", "anderson")
    ran = [k for k in names if "skipped" not in out[k]]
    rejected = [k for k in ran if out[k]["reject"]]
    out["n_run"], out["n_rejected"] = len(ran), len(rejected)

    if _is_constant(a) and n > 0:
        summary = "constant residuals (sigma = 0): normality cannot be tested"
    elif not ran:
        summary = f"too few points to test normality (n = {n})"
    elif rejected:
        shape = _shape_phrase(out["skew"], out["excess_kurtosis"], n)
        summary = f"normality rejected by {len(rejected)} of {len(ran)} tests" + (f": {shape}" if shape else "")
    else:
        summary = f"normality not rejected by any of {len(ran)} tests (n = {n}, alpha = {alpha:g})"
    if expected_excess_kurtosis is not None and out["excess_kurtosis"] is not None:
        summary += f"; excess kurtosis expected from pooling different sigmas alone: {float(expected_excess_kurtosis):.2f}"
    if geary_method == "asymptotic" and "skipped" not in out["geary"] and n < 50:
        summary += "; Geary's asymptotic test is conservative at n < 50"
    out["summary"] = summary
    return out


# ----------------------------------------------------------------- bivariate
def _whiten(xy: np.ndarray) -> np.ndarray | None:
    """Centre and whiten with the ML covariance (divisor n); None if singular."""
    d = xy - xy.mean(axis=0)
    s = d.T @ d / xy.shape[0]
    w, v = np.linalg.eigh(s)
    if w[0] <= 1e-12 * max(w[-1], 1e-300):
        return None
    y: np.ndarray = d @ v / np.sqrt(w)        # rows y_i with y_i . y_j = d_i^T S^-1 d_j
    return y


def _hz_pair_sum(y: np.ndarray, b2: float, block: int = 64) -> float:
    """sum_ij exp(-b2/2 |y_i - y_j|^2) over all ordered pairs, i = j included.

    Upper-triangle blocks only (the kernel is symmetric, the diagonal is n), with the
    squared distance built column by column from differences: an (n, p) @ (p, n) matmul
    with p = 2 is slow in BLAS and sq_i + sq_j - 2 y_i.y_j loses digits to cancellation.
    A 64-row block (64 x n doubles, 1 MB at n = HZ_MAX_N) stays in cache.
    From n = HZ_FLOAT32_N the kernel is evaluated in float32 and summed in float64: numpy's
    float32 exp is vectorised, 2.6x faster at n = 2000 (7.7 against 20 ms); each term is within
    1e-7 relative, the statistic within ~1.5e-6 and its p-value within ~3e-5 relative of the
    float64 sum, far below what any decision at n >= 1000 turns on. Smaller n keeps float64
    (published values are matched to 1e-6 there).
    """
    n, p = y.shape
    dtype = np.float32 if n >= HZ_FLOAT32_N else np.float64
    y = np.asarray(y, dtype=dtype)
    total = float(n)
    c = dtype(-0.5 * b2)
    for s in range(0, n, block):
        e = min(s + block, n)
        d = np.subtract.outer(y[s:e, 0], y[s:, 0])
        d *= d
        for k in range(1, p):
            t = np.subtract.outer(y[s:e, k], y[s:, k])
            t *= t
            d += t
        d *= c
        np.exp(d, out=d)
        total += 2.0 * (float(d[:, e - s:].sum(dtype=np.float64)) + float(np.triu(d[:, :e - s], 1).sum(dtype=np.float64)))
    return total


def _henze_zirkler(y: np.ndarray, alpha: float) -> dict[str, Any]:
    """Henze-Zirkler (1990) with the usual optimal beta and the log-normal approximation
    of the null distribution (as in R's MVN package, covariance with divisor n).
    y: whitened (n, p)."""
    n, p = y.shape
    note = None
    if n > HZ_MAX_N:
        idx = np.random.default_rng(_SUBSAMPLE_SEED).choice(n, HZ_MAX_N, replace=False)
        y_sub = _whiten(y[np.sort(idx)])
        note = f"computed on a fixed random subsample of {HZ_MAX_N} of {n} points (the test is O(n^2))"
        n = HZ_MAX_N
        if y_sub is None:
            return {"skipped": "covariance of the subsample is singular"}
        y = y_sub
    beta = (1.0 / math.sqrt(2.0)) * ((2 * p + 1) / 4.0) ** (1.0 / (p + 4)) * n ** (1.0 / (p + 4))
    b2 = beta * beta
    sq = np.sum(y * y, axis=1)                       # Mahalanobis^2 to the mean
    total = _hz_pair_sum(y, b2)
    hz = (total / n
          - 2.0 * (1 + b2) ** (-p / 2) * float(np.exp(-b2 / (2 * (1 + b2)) * sq).sum())
          + n * (1 + 2 * b2) ** (-p / 2))
    a = 1 + 2 * b2
    wb = (1 + b2) * (1 + 3 * b2)
    mu = 1 - a ** (-p / 2) * (1 + p * b2 / a + p * (p + 2) * b2 ** 2 / (2 * a * a))
    var = (2 * (1 + 4 * b2) ** (-p / 2)
           + 2 * a ** (-p) * (1 + 2 * p * b2 ** 2 / a ** 2 + 3 * p * (p + 2) * b2 ** 4 / (4 * a ** 4))
           - 4 * wb ** (-p / 2) * (1 + 3 * p * b2 ** 2 / (2 * wb) + p * (p + 2) * b2 ** 4 / (2 * wb * wb)))
    log_mu = math.log(math.sqrt(mu ** 4 / (var + mu * mu)))
    log_sd = math.sqrt(math.log((var + mu * mu) / (mu * mu)))
    pval = float(ndtr(-(np.log(hz / math.exp(log_mu)) / log_sd)))   # scipy's lognorm.sf
    out: dict[str, Any] = {"statistic": _f(hz), "p": _f(pval), "reject": bool(pval < alpha), "beta": _f(beta),
           "n_used": int(n)}
    if note:
        out["note"] = note
    return out


def bivariate_normality(xy: npt.ArrayLike, alpha: float = 0.05, henze_zirkler: bool = True) -> dict[str, Any]:
    """Mardia's multivariate skewness and kurtosis tests and Henze-Zirkler for (n, 2) residuals.

    Returns {"n", "mardia_skew": {"b1", "statistic", "df", "p", "reject"},
    "mardia_kurtosis": {"b2", "expected", "statistic", "p", "reject"},
    "henze_zirkler": {"statistic", "p", "reject", "beta", "n_used"}} or {"n", "skipped"}.
    Mardia (1970), covariance with divisor n:
      b1 = (1/n^2) sum_ij (d_i' S^-1 d_j)^3, n b1 / 6 ~ chi2 with p(p+1)(p+2)/6 df (4 for p = 2);
      b2 = (1/n) sum_i (d_i' S^-1 d_i)^2, z = (b2 - p(p+2)) / sqrt(8 p (p+2) / n) ~ N(0,1), two-sided.
    henze_zirkler: False leaves that key out (`henze_zirkler_test` computes it apart, e.g. on
    another core: it is the O(n^2) one).
    """
    alpha = _check_alpha(alpha)
    y, skipped = _whitened_pairs(xy)
    if skipped:
        return skipped
    assert y is not None   # None only with a skipped answer
    n, p = y.shape
    # sum_ij (y_i . y_j)^3 = n^2 * sum_{abc} (mean_i y_ia y_ib y_ic)^2: O(n) instead of O(n^2).
    m3 = np.einsum("ia,ib,ic->abc", y, y, y) / n
    b1 = float(np.sum(m3 * m3))
    df = p * (p + 1) * (p + 2) // 6
    skew_stat = n * b1 / 6.0
    p_skew = float(chdtrc(df, skew_stat))   # chi2.sf
    b2 = float(np.mean(np.sum(y * y, axis=1) ** 2))
    expected = p * (p + 2.0)
    zk = (b2 - expected) / math.sqrt(8.0 * p * (p + 2.0) / n)
    p_kurt = float(2.0 * _norm_sf(abs(zk)))
    return {
        "n": int(n),
        "mardia_skew": {"b1": _f(b1), "statistic": _f(skew_stat), "df": int(df), "p": _f(p_skew),
                        "reject": bool(p_skew < alpha)},
        "mardia_kurtosis": {"b2": _f(b2), "expected": float(expected), "statistic": _f(zk),
                            "p": _f(p_kurt), "reject": bool(p_kurt < alpha)},
        **({"henze_zirkler": _henze_zirkler(y, alpha)} if henze_zirkler else {}),
    }


def henze_zirkler_test(xy: npt.ArrayLike, alpha: float = 0.05) -> dict[str, Any] | None:
    """bivariate_normality's "henze_zirkler" entry on its own; None where it skips the test."""
    alpha = _check_alpha(alpha)
    y, skipped = _whitened_pairs(xy)
    if skipped:
        return None
    assert y is not None   # None only with a skipped answer
    return _henze_zirkler(y, alpha)


def _whitened_pairs(xy: npt.ArrayLike) -> tuple[np.ndarray | None, dict[str, Any] | None]:
    """-> (whitened (n, 2) residuals, None), or (None, bivariate_normality's "skipped" answer)."""
    a = np.asarray(xy, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"bivariate_normality needs an (n, 2) array of (u, v) residuals; got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("residuals contain NaN or infinite values; remove them before testing")
    n = len(a)
    if n < _MIN_N["bivariate"]:
        return None, {"n": int(n), "skipped": f"needs n >= {_MIN_N['bivariate']} (have {n})"}
    y = _whiten(a)
    if y is None:
        return None, {"n": int(n), "skipped": "the (u, v) covariance is singular (an axis is constant "
                                              "or u and v are exactly collinear)"}
    return y, None


# ----------------------------------------------------------------- Q-Q and pooling
def qq_data(x: npt.ArrayLike, max_points: int = 200, n_tail: int = 5) -> dict[str, Any]:
    """Normal Q-Q data: standardized sorted sample vs Blom plotting positions
    Phi^-1((i - 3/8) / (n + 1/4)), i = 1..n.

    Thinned to at most max_points: the n_tail most extreme points of each tail are
    always kept (that is where departures show), the middle is thinned evenly.
    Returns {"n", "theoretical": [...], "sample": [...]} (+ "note" for constant input,
    whose standardized sample is all zeros).
    """
    if max_points < 2:
        raise ValueError("max_points must be at least 2")
    a = np.sort(_as_1d(x))
    n = int(a.size)
    if n == 0:
        return {"n": 0, "theoretical": [], "sample": []}
    theo = ndtri((np.arange(1, n + 1) - 0.375) / (n + 0.25))   # norm.ppf
    sd = float(a.std(ddof=1)) if n > 1 else 0.0
    constant = _is_constant(a)
    z = np.zeros(n) if constant else (a - a.mean()) / sd
    if n > max_points:
        k = min(n_tail, (max_points - 2) // 2)
        middle = np.round(np.linspace(k, n - 1 - k, max_points - 2 * k)).astype(int)
        idx = np.unique(np.concatenate([np.arange(k), middle, np.arange(n - k, n)]))
        theo, z = theo[idx], z[idx]
    out: dict[str, Any] = {"n": n, "theoretical": [float(v) for v in theo], "sample": [float(v) for v in z]}
    if constant:
        out["note"] = "constant input (sigma = 0): the standardized sample is shown as 0"
    return out


def pooled_kurtosis_expected(sigmas: npt.ArrayLike, weights: npt.ArrayLike | None = None) -> float:
    """Excess kurtosis of a zero-mean Gaussian scale mixture: 3 E[s^4] / E[s^2]^2 - 3.

    Pooling corners whose sigmas differ (different ranges, blur, image regions) gives
    heavy-tailed residuals even when every corner is Gaussian; this is the excess
    kurtosis expected from pooling alone. weights: share of points with each sigma
    (defaults to equal); they are normalized.
    """
    s = np.asarray(sigmas, dtype=float).ravel()
    w = np.ones_like(s) if weights is None else np.asarray(weights, dtype=float).ravel()
    if s.size == 0 or s.shape != w.shape:
        raise ValueError("pooled_kurtosis_expected needs one weight per sigma (and at least one sigma)")
    if np.any(~np.isfinite(s)) or np.any(s < 0) or np.any(~np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("sigmas must be finite and >= 0, weights finite, >= 0 and not all 0")
    w = w / w.sum()
    m2 = float(np.sum(w * s ** 2))
    if m2 <= 0:
        raise ValueError("all sigmas are 0: the mixture has no spread")
    return float(3.0 * np.sum(w * s ** 4) / m2 ** 2 - 3.0)


# ----------------------------------------------------------------- scipy.stats' formulas
# Each is the code scipy.stats (1.17) runs for the call named, on a 1-D float sample; only the
# import differs. Shapiro-Wilk is written from its paper (below).
def _norm_sf(x: float) -> float:
    sf: float = ndtr(-x)            # stats.norm.sf
    return sf


def _norm_isf(q: float) -> float:
    isf: float = -ndtri(q)          # stats.norm.isf
    return isf


def _moments(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = a - np.mean(a, axis=0, keepdims=True)
    return d, np.mean(d ** 2, axis=0)


def _skew(a: np.ndarray) -> np.floating[Any]:
    """stats.skew(a) (bias=True): m3 / m2**1.5."""
    d, m2 = _moments(a)
    skew: np.floating[Any] = np.mean(d ** 2 * d, axis=0) / m2 ** 1.5
    return skew


def _kurtosis(a: np.ndarray) -> np.floating[Any]:
    """stats.kurtosis(a, fisher=False): m4 / m2**2."""
    d, m2 = _moments(a)
    kurtosis: np.floating[Any] = np.mean((d ** 2) ** 2, axis=0) / m2 ** 2.0
    return kurtosis


def _normaltest(a: np.ndarray) -> tuple[float, float]:
    """stats.normaltest(a): D'Agostino-Pearson K^2 = skewtest Z^2 + kurtosistest Z^2, chi2(2) p."""
    n = np.asarray(a.size, dtype=np.float64)   # a 0-d array, as in scipy (same rounding of ** 0.5)
    with np.errstate(divide="ignore", invalid="ignore"):
        b2 = _skew(a)                                     # skewtest
        y = b2 * np.sqrt((n + 1) * (n + 3) / (6.0 * (n - 2)))
        beta2 = 3.0 * (n ** 2 + 27 * n - 70) * (n + 1) * (n + 3) / ((n - 2.0) * (n + 5) * (n + 7) * (n + 9))
        W2 = -1 + np.sqrt(2 * (beta2 - 1))
        delta = 1 / np.sqrt(0.5 * np.log(W2))
        alpha = np.sqrt(2.0 / (W2 - 1))
        y = np.where(y == 0, 1.0, y)
        zs = delta * np.log(y / alpha + np.sqrt((y / alpha) ** 2 + 1))
        b2 = _kurtosis(a)                                 # kurtosistest
        E = 3.0 * (n - 1) / (n + 1)
        varb2 = 24.0 * n * (n - 2) * (n - 3) / ((n + 1) * (n + 1.0) * (n + 3) * (n + 5))
        x = (b2 - E) / varb2 ** 0.5
        sqrtbeta1 = (6.0 * (n * n - 5 * n + 2) / ((n + 7) * (n + 9))
                     * (6.0 * (n + 3) * (n + 5) / (n * (n - 2) * (n - 3))) ** 0.5)
        A = 6.0 + 8.0 / sqrtbeta1 * (2.0 / sqrtbeta1 + (1 + 4.0 / sqrtbeta1 ** 2) ** 0.5)
        term1 = 1 - 2 / (9.0 * A)
        denom = 1 + x * (2 / (A - 4.0)) ** 0.5
        term2 = np.sign(denom) * np.where(denom == 0.0, np.nan, ((1 - 2.0 / A) / np.abs(denom)) ** (1 / 3))
        zk = (term1 - term2) / (2 / (9.0 * A)) ** 0.5
    k2 = zs * zs + zk * zk
    return k2, chdtrc(np.asarray(2.0), k2)


_AD_SIG_NORM = np.array([15, 10, 5, 2.5, 1]) / 100
_AD_AVALS_NORM = np.array([0.561, 0.631, 0.752, 0.873, 1.035])


def _anderson_norm(a: np.ndarray) -> tuple[float, float]:
    """stats.anderson(a, dist="norm", method="interpolate"): A^2 and p interpolated in Stephens' table."""
    y = np.sort(a)
    n = len(y)
    w = (y - np.mean(a, axis=0)) / np.std(a, ddof=1, axis=0)
    logcdf, logsf = log_ndtr(w), log_ndtr(-w)
    critical = np.around(_AD_AVALS_NORM / (1.0 + 0.75 / n + 2.25 / n / n), 3)
    i = np.arange(1, n + 1)
    a2 = -n - np.sum((2 * i - 1.0) / n * (logcdf + logsf[::-1]), axis=0)
    return a2, np.interp(a2, critical, _AD_SIG_NORM)


# Royston (1995), "Remark AS R94: A remark on algorithm AS 181: The W-test for normality",
# Applied Statistics 44(4), 547-551: the coefficients' and the p-value's polynomials.
_SW_C1 = (0.0, 0.221157, -0.147981, -2.071190, 4.434685, -2.706056)
_SW_C2 = (0.0, 0.042981, -0.293762, -1.752461, 5.682633, -3.582633)
_SW_MEAN_SMALL, _SW_LOGSD_SMALL = (0.5440, -0.39978, 0.025054, -6.714e-4), (1.3822, -0.77857, 0.062767, -0.0020322)
_SW_MEAN_LARGE, _SW_LOGSD_LARGE = (-1.5861, -0.31082, -0.083751, 0.0038915), (-0.4803, -0.082676, 0.0030302)
_SW_GAMMA = (-2.273, 0.459)


def _poly(c: Sequence[float], x: float) -> float:
    """c[0] + c[1] x + c[2] x^2 + ..."""
    out = 0.0
    for ci in reversed(c):
        out = out * x + ci
    return out


def _shapiro_wilk(x: np.ndarray) -> tuple[float, float]:
    """Shapiro-Wilk (W, p) by algorithm AS R94 for 3 <= n <= 5000, as stats.shapiro computes it
    but with the exact normal quantile and tail (scipy keeps R94's 7-digit AS 111 and AS 66
    approximations, so the two differ by about 1e-6 relative)."""
    y = np.sort(np.ravel(x).astype(np.float64))
    n = y.size
    if n == 3:
        a = np.array([math.sqrt(0.5)])
    else:
        m = ndtri((np.arange(1, n // 2 + 1) - 0.375) / (n + 0.25))   # expected normal order statistics
        summ2 = 2.0 * float(m @ m)
        rsn = 1.0 / math.sqrt(n)
        a1 = _poly(_SW_C1, rsn) - m[0] / math.sqrt(summ2)
        if n > 5:   # the two outermost coefficients by polynomial, the rest scaled to unit norm
            a2 = _poly(_SW_C2, rsn) - m[1] / math.sqrt(summ2)
            scale = math.sqrt((summ2 - 2 * m[0] ** 2 - 2 * m[1] ** 2) / (1 - 2 * a1 ** 2 - 2 * a2 ** 2))
            a = -m / scale
            a[:2] = a1, a2
        else:
            scale = math.sqrt((summ2 - 2 * m[0] ** 2) / (1 - 2 * a1 ** 2))
            a = -m / scale
            a[0] = a1
    coef = np.concatenate([-a, np.zeros(n % 2), a[::-1]])
    xs = (y - y[n // 2]) / (y[-1] - y[0])          # centred and scaled, as R94 does before summing
    ca, xs = coef - coef.mean(), xs - xs.mean()
    ssa, ssx, sax = float(ca @ ca), float(xs @ xs), float(ca @ xs)
    root = math.sqrt(ssa * ssx)
    w1 = (root - sax) * (root + sax) / (ssa * ssx)   # 1 - W without cancellation
    w = 1.0 - w1
    if n == 3:   # exact; W >= 0.75 in theory
        return (0.75, 0.0) if w < 0.75 else (w, 1.0 - 6.0 / math.pi * math.acos(math.sqrt(w)))
    log_w1 = math.log(w1)
    if n <= 11:
        gamma = _poly(_SW_GAMMA, n)
        if log_w1 >= gamma:
            return w, 1e-19
        z, mean, sd = -math.log(gamma - log_w1), _poly(_SW_MEAN_SMALL, n), math.exp(_poly(_SW_LOGSD_SMALL, n))
    else:
        ln = math.log(n)
        z, mean, sd = log_w1, _poly(_SW_MEAN_LARGE, ln), math.exp(_poly(_SW_LOGSD_LARGE, ln))
    return w, float(_norm_sf((z - mean) / sd))
