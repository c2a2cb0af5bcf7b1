"""sigma(range): how the pixel noise grows or shrinks with the range of a feature.

The paper (sec. 4.4, eq. 20-21) fits sigma(r) = a * r + b over the range groups and
uses R(r) = diag(sigma^2, sigma^2). Here:

* the fit is weighted least squares with weights 1 / sigma_stderr^2;
* alternatives (constant, c0 + c1/r, quadratic, linear) are compared by AIC with
  the same weighted Gaussian likelihood;
* sigma is never <= 0 where R(r) can be evaluated: outside the observed ranges the
  range is clamped to the edges ("extrapolation holds the edge value"), and inside,
  sigma is floored at floor_px (with a warning when the floor is reached; the
  paper's printed fit reaches 0 px at 1.18 m, inside its own data).

Standard errors (the choice, since with 3 groups a linear fit has 1 dof):
  "known"  covariance (X' W X)^-1 from the groups' stated errors, normal quantiles.
           Exact when the stated errors are right.
  "birge"  (default) the same, inflated by max(1, chi2/dof) (the Birge ratio, as the
           Particle Data Group does). With ~1000 corners per group the stated errors
           are tiny (~2%), while sessions at different distances differ in more than
           range (focus, blur, light); when the groups scatter more than their errors
           allow, the intervals widen accordingly, and they never shrink below the
           stated errors on a lucky small chi2. Normal quantiles: the errors are
           anchored on the stated errors, and a t with 1 dof (12.7) would make the
           interval useless.
  "chi2"   covariance scaled by chi2/dof (up or down), t quantile with dof = n_groups -
           n_params (textbook unknown-scale regression; very wide with 1 dof).

With per-image sums (`images=ImageSums`, what an analysis passes), the intervals come
from the image bootstrap instead (`ci95_method` says which): images are resampled within
their sessions, the group sigmas recomputed and every form refitted; 95% intervals are
the 2.5th/97.5th percentiles and `cov` the resamples' covariance (for band95). Corners of
one image are correlated, so the image is the unit of replication.

Form choice allows for overdispersion (QAIC, Burnham & Anderson 2002, sec. 6.2): when the
group sigmas scatter more than their corner counts allow (images differ), chi2 is divided
by c-hat >= 1 before the 2k penalty, QAIC = chi2 / c-hat + 2k. c-hat is the mean over groups
of (bootstrap variance of the group sigma) / (its stated variance) when images are given,
else chi2/dof of the most general fitted form with dof > 0. Of the forms within 2 QAIC of
the best, the one with the fewest parameters is preferred, and of two-parameter forms
that close, the paper's linear one ("no significant difference" keeps the simpler, or
the paper's, form). Plain AIC (`aic`, `delta_aic`) is still reported.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from .special import chdtrc, ndtri, stdtrit   # scipy.special's functions (not scipy.stats: its import costs seconds)

from .image_bootstrap import (CI95_KIND, DEFAULT_N_RESAMPLES, DEFAULT_SEED, GROUP_CI95_KIND,
                              STUDENTIZED_MIN_IMAGES, ImageSums, _log_sigma_se, expanded_percentile_ci95,
                              group_moments, resample_counts, studentized_group_ci95)

__all__ = ["FORMS", "GroupSigma", "RangeModel", "fit_range_model", "wls_batch"]

PARAM_STUDENTIZED_KIND = "bootstrap-t (studentized by each resample's image-level error)"

DEFAULT_MIN_FLOOR_PX = 0.01
ERROR_SCALES = ("birge", "known", "chi2")
QAIC_PARSIMONY = 2.0      # forms within this many QAIC of the best count as equally good
_CI95_METHODS = {"birge": "normal quantiles, stated errors inflated by the Birge ratio max(1, chi2/dof)",
                 "known": "normal quantiles, the groups' stated errors taken as known",
                 "chi2": "t quantiles, covariance scaled by chi2/dof"}

# form -> (parameter names, basis functions of r, minimum number of groups)
_FORMS: dict[str, tuple[tuple[str, ...], Callable[[np.ndarray], list[np.ndarray]], int]] = {
    "constant": (("c0_px",), lambda r: [np.ones_like(r)], 1),
    "inverse": (("c0_px", "c1_px_m"), lambda r: [np.ones_like(r), 1.0 / r], 2),
    "linear": (("a_px_per_m", "b_px"), lambda r: [r, np.ones_like(r)], 2),
    # Three params through three points leaves nothing to judge the fit by.
    "quadratic": (("c0_px", "c1_px_per_m", "c2_px_per_m2"), lambda r: [np.ones_like(r), r, r * r], 4),
}
FORMS = tuple(_FORMS)


def _design(form: str, r: np.ndarray) -> np.ndarray:
    return np.stack(_FORMS[form][1](np.asarray(r, dtype=float)), axis=-1)


def _formula(form: str, p: dict[str, float]) -> str:
    def term(v: float, s: str) -> str:
        return f"{'-' if v < 0 else '+'} {abs(v):.4f}{s}"
    if form == "constant":
        return f"sigma(r) = {p['c0_px']:.4f}  [px]"
    if form == "linear":
        return f"sigma(r) = {p['b_px']:.4f} {term(p['a_px_per_m'], ' r')}  [px, r in m]"
    if form == "inverse":
        return f"sigma(r) = {p['c0_px']:.4f} {term(p['c1_px_m'], ' / r')}  [px, r in m]"
    return (f"sigma(r) = {p['c0_px']:.4f} {term(p['c1_px_per_m'], ' r')} "
            f"{term(p['c2_px_per_m2'], ' r^2')}  [px, r in m]")


def _eval_raw(form: str, params: dict[str, float], r: np.ndarray) -> np.ndarray:
    coef = np.array([params[k] for k in _FORMS[form][0]], dtype=float)
    sigma_px: np.ndarray = _design(form, r) @ coef
    return sigma_px


# ----------------------------------------------------------------- groups
@dataclass
class GroupSigma:
    """One range group's noise. sigma_px: the per-axis sigma of the group (u and v
    pooled, sqrt((sigma_u^2 + sigma_v^2) / 2)); n: number of corners."""
    label: str
    range_m: float                       # mean range of the group's corners
    sigma_px: float
    sigma_stderr_px: float | None        # None -> Gaussian formula from sigma and n
    n: int
    range_lo_m: float | None = None
    range_hi_m: float | None = None
    sigma_u_px: float | None = None      # per-axis values (Fig. 10 shows both axes)
    sigma_v_px: float | None = None
    sigma_u_stderr_px: float | None = None
    sigma_v_stderr_px: float | None = None

    @classmethod
    def from_residuals(cls, label: str, residuals_px: npt.ArrayLike, range_m: npt.ArrayLike,
                       stderr: str = "gaussian") -> GroupSigma:
        """From (n, 2) residuals (u, v) and the (n,) ranges of their corners.

        stderr="gaussian": se(sigma) = sigma / sqrt(2 dof), dof = n - 1 per axis and
        2(n - 1) for the pooled sigma (u and v treated as independent).
        stderr="moments": se from the sample kurtosis, sigma/2 * sqrt((m4/m2^2 - (N-3)/(N-1)) / N),
        which equals the Gaussian formula for Gaussian data and is honest for heavy tails.
        """
        res = np.asarray(residuals_px, dtype=float)
        rng_m = np.asarray(range_m, dtype=float).ravel()
        if res.ndim != 2 or res.shape[1] != 2 or res.shape[0] != rng_m.size:
            raise ValueError("from_residuals needs (n, 2) residuals and (n,) ranges of the same n")
        n = res.shape[0]
        if n < 2:
            raise ValueError(f"group {label!r} has {n} corner(s); a sigma needs at least 2")
        if stderr not in ("gaussian", "moments"):
            raise ValueError("stderr must be 'gaussian' or 'moments'")
        d = res - res.mean(axis=0)
        su, sv = (float(v) for v in d.std(axis=0, ddof=1))
        sigma = math.sqrt((su * su + sv * sv) / 2.0)

        def se(values: np.ndarray, s: float) -> float:
            m = values.size
            if stderr == "gaussian":
                return s / math.sqrt(2.0 * (m - 1))
            m2 = float(np.mean(values ** 2))
            kurt = float(np.mean(values ** 4)) / m2 ** 2 if m2 > 0 else 3.0
            return 0.5 * s * math.sqrt(max(kurt - (m - 3.0) / (m - 1.0), 0.0) / m)

        if stderr == "gaussian":
            se_all = sigma / math.sqrt(2.0 * 2.0 * (n - 1))
        else:
            se_all = se(d.ravel(), sigma)
        return cls(label=label, range_m=float(rng_m.mean()), sigma_px=sigma, sigma_stderr_px=se_all, n=n,
                   range_lo_m=float(rng_m.min()), range_hi_m=float(rng_m.max()),
                   sigma_u_px=su, sigma_v_px=sv,
                   sigma_u_stderr_px=se(d[:, 0], su), sigma_v_stderr_px=se(d[:, 1], sv))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GroupSigma:
        return cls(**d)


def _checked(groups: list[GroupSigma]) -> list[GroupSigma]:
    if not groups:
        raise ValueError("no range groups: a range model needs at least one group of residuals")
    for g in groups:
        for name in ("range_m", "sigma_px"):
            v = getattr(g, name)
            if v is None or not math.isfinite(float(v)) or float(v) <= 0:
                raise ValueError(f"group {g.label!r}: {name} must be a positive number (got {v}); "
                                 + ("noise-free corners cannot give a noise model" if name == "sigma_px" else
                                    "ranges are metres from the camera"))
        if int(g.n) < 2:
            raise ValueError(f"group {g.label!r} has n = {g.n}; a sigma needs at least 2 corners")
        if g.sigma_stderr_px is not None and not (math.isfinite(g.sigma_stderr_px) and g.sigma_stderr_px > 0):
            raise ValueError(f"group {g.label!r}: sigma_stderr_px must be > 0 (got {g.sigma_stderr_px})")
    return list(groups)


def _stderr(g: GroupSigma, axis: str = "") -> float:
    s = getattr(g, f"sigma{axis}_px")
    se = getattr(g, f"sigma{axis}_stderr_px")
    return float(se) if se is not None else float(s) / math.sqrt(2.0 * (int(g.n) - 1))


# ----------------------------------------------------------------- WLS
def _wls(form: str, r: np.ndarray, s: np.ndarray, se: np.ndarray, error_scale: str, lo: float, hi: float) -> dict[str, Any]:
    names = _FORMS[form][0]
    k = len(names)
    X = _design(form, r)
    w = 1.0 / se ** 2
    xtwx = X.T @ (w[:, None] * X)
    coef = np.linalg.solve(xtwx, X.T @ (w * s))
    w = 1.0 / _curve_se(se, s, X @ coef) ** 2     # refit with errors scaled to the fitted curve
    xtwx = X.T @ (w[:, None] * X)
    coef = np.linalg.solve(xtwx, X.T @ (w * s))
    resid = s - X @ coef
    chi2 = float(np.sum(w * resid ** 2))
    dof = len(s) - k
    cov_known = np.linalg.inv(xtwx)
    factor, quantile = 1.0, float(ndtri(0.975))
    if dof > 0 and error_scale == "birge":
        factor = max(1.0, chi2 / dof)
    elif dof > 0 and error_scale == "chi2":
        factor, quantile = chi2 / dof, float(stdtrit(dof, 0.975))
    cov = cov_known * factor
    sd = np.sqrt(np.diag(cov))
    sbar = float(np.sum(w * s) / np.sum(w))
    sstot = float(np.sum(w * (s - sbar) ** 2))
    params = {n: float(c) for n, c in zip(names, coef)}
    edges = _eval_raw(form, params, np.array([lo, hi]))
    grid = _eval_raw(form, params, np.linspace(lo, hi, 2001))
    return {
        "form": form, "params": params,
        "stderr": {n: float(v) for n, v in zip(names, sd)},
        "ci95": {n: [float(c - quantile * v), float(c + quantile * v)] for n, c, v in zip(names, coef, sd)},
        "cov": cov.tolist(),
        "chi2": chi2, "dof": int(dof), "scale_factor": float(factor), "ci_quantile": quantile,
        # -2 ln L up to a constant shared by all forms (the stated errors are known, not
        # fitted). AIC is then exact for these linear-in-parameter models (Mallows' Cp);
        # AICc's correction comes from estimating the noise level, which is not done here.
        "aic": chi2 + 2.0 * k,
        "r2": (1.0 - chi2 / sstot) if sstot > 0 else None,
        "formula": _formula(form, params),
        "sigma_at_valid_range_px": [float(edges[0]), float(edges[1])],
        "positive_in_valid_range": bool(np.all(grid > 0)),
    }


def _curve_se(se: np.ndarray, s: np.ndarray, fitted: np.ndarray) -> np.ndarray:
    """A group's standard error is proportional to its sigma (se = sigma / sqrt(2 n)); taken from
    its own noisy sigma, the weights favour groups that came out low and bias the fit down.
    Scaled to the fitted curve instead (one reweighting step), where the curve is positive."""
    # bounded to [0.5, 2]: a curve far from a group (a bad form, a degenerate resample) must not
    # give it all or none of the weight
    scaled_se: np.ndarray = se * np.clip(np.where(fitted > 0, fitted / s, 1.0), 0.5, 2.0)
    return scaled_se


def wls_batch(form: str, r: np.ndarray, s: np.ndarray, se: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares of many data sets at once: r, s, se (B, G) -> coefficients
    (B, k) in the order of the form's parameter names, and chi2 (B,). Rows with any
    non-finite value give NaN."""
    r, s, se = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (r, s, se))
    k = len(_FORMS[form][0])
    coef, chi2 = np.full((r.shape[0], k), np.nan), np.full(r.shape[0], np.nan)
    ok = np.all(np.isfinite(r) & np.isfinite(s) & np.isfinite(se) & (se > 0) & (r > 0), axis=1)
    if not ok.any():
        return coef, chi2
    X = _design(form, r[ok])                                     # (b, G, k)
    w, c = 1.0 / se[ok] ** 2, None
    for _ in range(2):
        if c is not None:   # the second pass: errors scaled to the fitted curve, as in _wls
            w = 1.0 / _curve_se(se[ok], s[ok], np.einsum("bgi,bi->bg", X, c)) ** 2
        xtwx = np.einsum("bgi,bg,bgj->bij", X, w, X)
        xtws = np.einsum("bgi,bg,bg->bi", X, w, s[ok])
        solvable = np.abs(np.linalg.det(xtwx)) > 0   # a resample whose groups collapse onto one range
        xtwx[~solvable] = np.eye(k)
        c = np.where(solvable[:, None], np.linalg.solve(xtwx, xtws[..., None])[..., 0], np.nan)
    assert c is not None   # (the loop ran)
    resid = s[ok] - np.einsum("bgi,bi->bg", X, c)
    coef[ok], chi2[ok] = c, np.sum(w * resid ** 2, axis=1)
    return coef, chi2


def _preferred(qaic: dict[str, float]) -> str:
    """The form with the fewest parameters among those within QAIC_PARSIMONY of the best;
    between two-parameter forms that close, the paper's linear form; else the lower QAIC."""
    forms = list(qaic)
    return forms[int(_preferred_rows(np.array([[qaic[f] for f in forms]], dtype=float), forms)[0])]


def _preferred_rows(qaic: np.ndarray, forms: list[str]) -> np.ndarray:
    """_preferred for each row of qaic (B, F) over `forms` (NaN: not fitted) -> (B,) column index;
    every row needs one finite value."""
    q = np.where(np.isfinite(qaic), qaic, np.inf)
    k = np.array([len(_FORMS[f][0]) for f in forms], dtype=float)
    candidate = q <= q.min(axis=1, keepdims=True) + QAIC_PARSIMONY
    candidate &= k == np.where(candidate, k, np.inf).min(axis=1, keepdims=True)     # fewest parameters
    is_linear = np.array([f == "linear" for f in forms])
    linear_there = (candidate & is_linear).any(axis=1, keepdims=True)
    candidate &= ~linear_there | is_linear                                          # then the linear form
    best: np.ndarray = np.argmin(np.where(candidate, q, np.inf), axis=1)             # then the lower QAIC
    return best


# ----------------------------------------------------------------- the model
@dataclass
class RangeModel:
    form: str                                   # the form sigma_px evaluates
    a_px_per_m: float                           # the paper's linear fit, always reported
    b_px: float
    a_stderr: float | None                      # None with one range (slope unknown)
    b_stderr: float | None
    ci95: dict[str, Any]                                  # {"a": [lo, hi] | None, "b": [lo, hi] | None}
    r2: float | None                            # weighted R^2 of the linear fit
    valid_range_m: tuple[float, float]          # observed ranges; outside, the edge value holds
    params: dict[str, float]                    # of `form`
    cov: list[list[float]] | None = None        # of `params` (for band95)
    ci_quantile: float = 1.959963984540054
    floor_px: float = DEFAULT_MIN_FLOOR_PX
    alternatives: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    fit: dict[str, Any] = field(default_factory=dict)     # chi2, dof, error_scale, criterion, ...
    groups: list[dict[str, Any]] = field(default_factory=list)
    per_axis: dict[str, RangeModel] | None = None
    ci95_method: str = _CI95_METHODS["birge"]   # how ci95, the stderrs and cov were made
    bootstrap: dict[str, Any] | None = None               # image bootstrap: resamples, strata, selection frequency

    def __post_init__(self) -> None:
        if self.form not in _FORMS:
            raise ValueError(f"unknown range-model form {self.form!r}; use one of {', '.join(FORMS)}")
        lo, hi = (float(v) for v in self.valid_range_m)
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise ValueError(f"valid_range_m must be 0 < lo <= hi metres (got {self.valid_range_m})")
        missing = set(_FORMS[self.form][0]) - set(self.params or {})
        if missing:
            raise ValueError(f"a {self.form} range model needs parameters {', '.join(sorted(missing))}")
        self.params = {k: float(self.params[k]) for k in _FORMS[self.form][0]}
        if not (self.floor_px > 0 and math.isfinite(self.floor_px)):
            raise ValueError(f"floor_px must be a positive number of pixels (got {self.floor_px})")
        self.valid_range_m = (lo, hi)

    # --- evaluation
    def _clamped(self, range_m: npt.ArrayLike) -> np.ndarray:
        r = np.asarray(range_m, dtype=float)
        if not np.all(np.isfinite(r)):
            raise ValueError("range_m must be finite")
        clamped: np.ndarray = np.clip(r, *self.valid_range_m)
        return clamped

    def sigma_px(self, range_m: npt.ArrayLike) -> np.ndarray:
        """Per-axis sigma in px at range_m (m): > 0 everywhere. Ranges outside
        valid_range_m are clamped to its edges; values are floored at floor_px."""
        sigma: np.ndarray = np.maximum(_eval_raw(self.form, self.params, self._clamped(range_m)), self.floor_px)
        return sigma

    def R_px2(self, range_m: npt.ArrayLike, per_axis: bool = False) -> np.ndarray:
        """(..., 2, 2) covariance in px^2 (eq. 21): diag(sigma^2, sigma^2); with
        per_axis=True and per-axis fits available, diag(sigma_u^2, sigma_v^2)."""
        if per_axis and self.per_axis:
            su, sv = self.per_axis["u"].sigma_px(range_m), self.per_axis["v"].sigma_px(range_m)
        else:
            su = sv = self.sigma_px(range_m)
        out = np.zeros(np.shape(su) + (2, 2))
        out[..., 0, 0] = su ** 2
        out[..., 1, 1] = sv ** 2
        return out

    def band95(self, range_m: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """95% confidence band of the fitted curve (not of single residuals), from the
        parameter covariance, at range_m clamped like sigma_px. The lower edge is cut
        at 0 px (sigma cannot be negative); the floor is not applied to the band."""
        r = self._clamped(range_m)
        f = _eval_raw(self.form, self.params, r)
        if self.cov is None:
            return f.copy(), f.copy()
        X = _design(self.form, r)
        var = np.einsum("...i,ij,...j->...", X, np.asarray(self.cov, dtype=float), X)
        half = self.ci_quantile * np.sqrt(np.maximum(var, 0.0))
        return np.maximum(f - half, 0.0), f + half

    # --- construction from published or hand-picked parameters
    @classmethod
    def from_params(cls, form: str, params: dict[str, float], valid_range_m: tuple[float, float],
                    floor_px: float = DEFAULT_MIN_FLOOR_PX, cov: list[list[float]] | None = None) -> RangeModel:
        """A model from given parameters (e.g. the paper's a = -0.31 px/m, b = 0.3671 px),
        with the same positivity rule and warnings as a fitted one."""
        if form not in _FORMS:
            raise ValueError(f"unknown range-model form {form!r}; use one of {', '.join(FORMS)}")
        missing = set(_FORMS[form][0]) - set(params)
        if missing:
            raise ValueError(f"form {form!r} needs parameters {', '.join(sorted(missing))}")
        params = {k: float(params[k]) for k in _FORMS[form][0]}
        a, b = (params["a_px_per_m"], params["b_px"]) if form == "linear" else (0.0, 0.0)
        m = cls(form=form, a_px_per_m=a, b_px=b, a_stderr=None, b_stderr=None,
                # tuple() of a pair is typed tuple[float, ...]; __post_init__ checks it is a pair
                ci95={"a": None, "b": None}, r2=None, valid_range_m=tuple(valid_range_m),  # type: ignore[arg-type]
                params=params, cov=cov, floor_px=float(floor_px))
        m.warnings = _floor_warnings(m)
        m.notes.append("parameters given, not fitted")
        m.ci95_method = "none: parameters given, not fitted"
        return m

    # --- serialization
    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in (
            "form", "a_px_per_m", "b_px", "a_stderr", "b_stderr", "ci95", "r2", "params", "cov",
            "ci_quantile", "floor_px", "alternatives", "warnings", "notes", "fit", "groups",
            "ci95_method", "bootstrap")}
        d["valid_range_m"] = [float(v) for v in self.valid_range_m]
        d["formula"] = _formula(self.form, self.params)
        d["per_axis"] = {k: m.to_dict() for k, m in self.per_axis.items()} if self.per_axis else None
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RangeModel:
        per_axis = d.get("per_axis")
        return cls(
            form=d["form"], a_px_per_m=float(d.get("a_px_per_m", 0.0)), b_px=float(d.get("b_px", 0.0)),
            a_stderr=d.get("a_stderr"), b_stderr=d.get("b_stderr"),
            ci95=d.get("ci95", {"a": None, "b": None}), r2=d.get("r2"),
            valid_range_m=tuple(d["valid_range_m"]),
            # A file with only the paper's a, b (form linear) still loads.
            params=d.get("params") or {"a_px_per_m": d.get("a_px_per_m"), "b_px": d.get("b_px")},
            cov=d.get("cov"), ci_quantile=float(d.get("ci_quantile", 1.959963984540054)),
            floor_px=float(d.get("floor_px", DEFAULT_MIN_FLOOR_PX)),
            alternatives=list(d.get("alternatives", [])), warnings=list(d.get("warnings", [])),
            notes=list(d.get("notes", [])), fit=dict(d.get("fit", {})), groups=list(d.get("groups", [])),
            per_axis={k: cls.from_dict(v) for k, v in per_axis.items()} if per_axis else None,
            ci95_method=d.get("ci95_method", _CI95_METHODS["birge"]), bootstrap=d.get("bootstrap"),
        )


def _floor_warnings(m: RangeModel) -> list[str]:
    lo, hi = m.valid_range_m
    r = np.linspace(lo, hi, 2001)
    raw = _eval_raw(m.form, m.params, r)
    below = raw < m.floor_px
    if not below.any():
        return []
    where = f"for r in [{r[below].min():.2f}, {r[below].max():.2f}] m"
    if m.form == "linear" and m.params["a_px_per_m"] != 0:
        r0 = -m.params["b_px"] / m.params["a_px_per_m"]
        if lo <= r0 <= hi:
            where = f"reaches 0 px at {r0:.2f} m"
    return [f"the {m.form} fit {where} inside the data ({lo:.2f}-{hi:.2f} m); "
            f"sigma is floored at {m.floor_px:.3f} px there"]


def fit_range_model(groups: list[GroupSigma], form: str = "auto", *, error_scale: str = "birge",
                    floor_px: float | None = None, per_axis: bool = True, images: ImageSums | None = None,
                    n_resamples: int = DEFAULT_N_RESAMPLES, rng: np.random.Generator | None = None,
                    weights: np.ndarray | None = None) -> RangeModel:
    """Weighted least-squares fit of sigma(range) over the groups (paper sec. 4.4).

    Parameters
    ----------
    groups : list of GroupSigma
        One per range group: its mean range (m), pooled per-axis sigma (px), standard
        error (None: the Gaussian formula from sigma and n) and corner count.
    form : {"auto", "linear", "constant", "inverse", "quadratic"}, optional
        The form `sigma_px` evaluates: "auto" (default: the QAIC choice, see the module
        docstring), or one forced: "linear" (the paper's, sigma = a * range + b), "constant",
        "inverse" (c0 + c1 / range), "quadratic"; `fit["form_choice"]` says which. Whatever
        the form, `a_px_per_m` / `b_px` report the linear fit, and every form that can be
        fitted is listed in `alternatives`.
    error_scale : {"birge", "known", "chi2"}, optional
        How the parameter errors are scaled (see the module docstring); default "birge":
        inflated by max(1, chi2/dof), which allows for overdispersion between groups.
    floor_px : float, optional
        Smallest sigma the model returns; None: max(0.01, half the smallest group sigma),
        i.e. never far below what was observed.
    per_axis : bool, optional
        Also fit sigma_u and sigma_v when every group has them. Default True.
    images : ImageSums, optional
        Per-image sums of the same groups (labels in the same order). With them the
        intervals are image-bootstrap percentiles (the image is the unit of replication).
    n_resamples : int, optional
        Bootstrap resamples (default 999).
    rng : numpy.random.Generator, optional
        The bootstrap's generator; None: default_rng(DEFAULT_SEED), so a fit is reproducible.
    weights : array (n_resamples, images), optional
        The image-resample counts to use (`resample_counts` of `images.stratum`) instead of
        drawing new ones, e.g. those the analysis' group intervals used: one set of resamples
        for every interval of an analysis.

    Returns
    -------
    RangeModel
        The fit: `sigma_px(range_m)` and `R(range_m)` (clamped to `valid_range_m`, floored
        at `floor_px`), parameters with standard errors and 95% intervals, alternatives,
        warnings and notes.

    Raises
    ------
    ValueError
        For no groups, a non-positive or non-finite sigma or range, a group of fewer than
        2 corners, or an unknown `form` or `error_scale`.

    References
    ----------
    .. [1] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
       Robot Vision (CRV), 2007, eq. 20-21: sigma linear in the range.
    .. [2] Birge, R. T., "The calculation of errors by the method of least squares", Physical
       Review 40(2), 207-227, 1932 (the Birge ratio that scales the fit's errors).

    Examples
    --------
    The paper's three bands (sec. 4.3: R1..R3, mean of the u and v sigmas):

    >>> from camsensor.core.range_model import GroupSigma, fit_range_model
    >>> groups = [GroupSigma("60-90cm", 0.75, 0.4227, None, 2000),
    ...           GroupSigma("90-120cm", 1.05, 0.2964, None, 2000),
    ...           GroupSigma("120-150cm", 1.35, 0.1459, None, 2000)]
    >>> m = fit_range_model(groups)
    >>> m.form, round(m.a_px_per_m, 3), round(m.b_px, 3), m.valid_range_m
    ('linear', -0.474, 0.786, (0.75, 1.35))
    >>> round(float(m.sigma_px(1.0)), 3)
    0.313
    """
    groups = _checked(groups)
    if form not in FORMS + ("auto",):
        raise ValueError(f"unknown range-model form {form!r}; use one of {', '.join(FORMS + ('auto',))}")
    if error_scale not in ERROR_SCALES:
        raise ValueError(f"unknown error_scale {error_scale!r}; use one of {', '.join(ERROR_SCALES)}")
    boot: dict[str, Any] | None = None
    if images is not None:
        if list(images.groups) != [g.label for g in groups]:
            raise ValueError("images must hold the sums of the same groups, in the same order "
                             f"(groups {[g.label for g in groups]}, image sums {list(images.groups)})")
        counts = np.asarray(images.n.sum(axis=0)).round().astype(int)
        if any(c != int(g.n) for c, g in zip(counts, groups)):
            raise ValueError("the image sums do not hold the groups' corners (corner counts differ)")
        if int(n_resamples) < 99:
            raise ValueError("an image bootstrap needs at least 99 resamples for a 95% interval")
        rng = rng if rng is not None else np.random.default_rng(DEFAULT_SEED)
        if weights is None:
            weights = resample_counts(images.stratum, int(n_resamples), rng)
        elif np.shape(weights) != (int(n_resamples), len(images.stratum)):
            raise ValueError(f"weights must be ({int(n_resamples)} resamples, {len(images.stratum)} images), "
                             f"got {np.shape(weights)}")
        boot = {"sums": images, "weights": weights, "moments": group_moments(images, weights)}
        empty = ~np.all(boot["moments"]["n"] >= 2, axis=1)
        if empty.mean() > 0.1 or np.all(images.images_per_group() < 2):
            boot = None
            fallback = (f"{empty.mean():.0%} of the image resamples left a range group without corners, or "
                        "every group has one image: the intervals rest on the stated errors (use fewer range "
                        "bins, or sessions with more images)")
    model = _fit(groups, form, error_scale, floor_px, axis="", boot=boot)
    if images is not None and boot is None:
        model.notes.append(fallback)
    if per_axis and all(g.sigma_u_px is not None and g.sigma_v_px is not None for g in groups):
        model.per_axis = {ax: _fit(groups, model.form, error_scale, floor_px, axis="_" + ax, boot=boot,
                                   form_choice="the pooled fit's form") for ax in ("u", "v")}
    return model


def _resampled(boot: dict[str, Any], axis: str, s: np.ndarray, se: np.ndarray, n: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group sigmas, ranges and stated errors (B, G) of each resample. The stated error
    keeps its ratio to sigma and scales with 1/sqrt(n - 1) of the resample's corners."""
    m = boot["moments"]
    var = 0.5 * (m["var_u"] + m["var_v"]) if axis == "" else m["var" + axis]
    s_b = np.sqrt(var)
    with np.errstate(invalid="ignore", divide="ignore"):
        se_b = (se / s) * s_b * np.sqrt((n - 1.0) / (m["n"] - 1.0))
    return s_b, m["range_m"], se_b


@dataclass
class _FitData:
    """One axis' group values, as the fit reads them: ranges r, sigmas s, stated errors se and
    corner counts n (G,), the observed range [lo, hi] and the floor."""
    r: np.ndarray
    s: np.ndarray
    se: np.ndarray
    n: np.ndarray
    lo: float
    hi: float
    floor: float

    @classmethod
    def of(cls, groups: list[GroupSigma], axis: str, floor_px: float | None) -> _FitData:
        s = np.array([getattr(g, f"sigma{axis}_px") for g in groups], dtype=float)
        if not np.all(np.isfinite(s) & (s > 0)):
            raise ValueError(f"every group needs sigma{axis}_px > 0 for the per-axis fit")
        r = np.array([g.range_m for g in groups], dtype=float)
        lo = min(float(g.range_lo_m if g.range_lo_m is not None else g.range_m) for g in groups)
        hi = max(float(g.range_hi_m if g.range_hi_m is not None else g.range_m) for g in groups)
        floor = float(floor_px) if floor_px is not None else max(DEFAULT_MIN_FLOOR_PX, 0.5 * float(s.min()))
        return cls(r=r, s=s, se=np.array([_stderr(g, axis) for g in groups], dtype=float),
                   n=np.array([int(g.n) for g in groups], dtype=float),
                   lo=min(lo, float(r.min())), hi=max(hi, float(r.max())), floor=floor)

    @property
    def n_groups(self) -> int:
        return len(self.r)

    @property
    def n_ranges(self) -> int:
        return len(np.unique(self.r))


@dataclass
class _Overdispersion:
    """c-hat and, with the image bootstrap, the resampled group values it came from."""
    c_hat_raw: float
    source: str
    # (s_b, r_b, se_b) of the valid resamples, (B', G) each
    resampled: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    n_valid: int = 0
    valid: np.ndarray | None = None       # (B,) which resamples those are
    group_ci: np.ndarray | None = None    # (G, 2) studentized group intervals
    several: np.ndarray | None = None     # (G,) groups of >= 2 images
    n_img: int = 0
    n_strata: int = 0
    param_dof: int = 1

    @property
    def c_hat(self) -> float:
        return max(1.0, self.c_hat_raw)


def _fit_alternatives(d: _FitData, error_scale: str) -> list[dict[str, Any]]:
    """Every form fitted by weighted least squares, or skipped with the reason (too few groups)."""
    out = []
    for f in ("constant", "inverse", "quadratic", "linear"):
        need = _FORMS[f][2]
        if d.n_groups < need or d.n_ranges < len(_FORMS[f][0]):
            why = f"needs >= {need} range groups at distinct ranges (have {d.n_groups} at {d.n_ranges} ranges)"
            out.append({"form": f, "skipped": why, "aic": None})
        else:
            out.append(_wls(f, d.r, d.s, d.se, error_scale, d.lo, d.hi))
    return out


def _overdispersion(d: _FitData, fitted: list[dict[str, Any]], boot: dict[str, Any] | None, axis: str) -> _Overdispersion:
    """c-hat: from the image bootstrap (the groups' resample variance over their stated variance)
    when given, else chi2/dof of the most general fitted form with dof > 0."""
    if boot is None:
        general = max((a for a in fitted if a["dof"] > 0), key=lambda a: len(a["params"]), default=None)
        if general is None:
            return _Overdispersion(1.0, "1 (no form with dof > 0)")
        return _Overdispersion(general["chi2"] / general["dof"],
                               f"chi2/dof of the {general['form']} fit (the most general with dof > 0)")
    s_b, r_b, se_b = _resampled(boot, axis, d.s, d.se, d.n)
    valid = np.all(np.isfinite(s_b) & np.isfinite(r_b) & np.isfinite(se_b), axis=1)
    s_b, r_b, se_b = s_b[valid], r_b[valid], se_b[valid]
    m_img = boot["sums"].images_per_group().astype(float)
    several = m_img >= 2          # a one-image group has no image-to-image spread to resample
    # the bootstrap variance over m images is (m - 1) / m of the sampling variance: m / (m - 1) undoes it
    ratio = (np.var(s_b[:, several], axis=0, ddof=1) * m_img[several] / (m_img[several] - 1.0)
             / d.se[several] ** 2)
    n_img, n_strata = len(boot["sums"].image), len(set(boot["sums"].stratum))
    return _Overdispersion(
        c_hat_raw=float(np.mean(ratio)),
        source=f"image bootstrap: mean over groups of var(group sigma) / stated variance ({valid.sum()} resamples)",
        resampled=(s_b, r_b, se_b), n_valid=int(valid.sum()), valid=valid,
        group_ci=studentized_group_ci95(boot["sums"], boot["weights"][valid], axis, estimate=d.s).T,
        several=several, n_img=n_img, n_strata=n_strata,
        # the parameters rest on every image: M images in S sessions, M / S per session to
        # resample, M - S degrees of freedom
        param_dof=max(n_img - n_strata, 1))


def _rank_by_qaic(fitted: list[dict[str, Any]], c_hat: float) -> tuple[str, str]:
    """QAIC = chi2 / c-hat + 2k, its rank, delta and Akaike weight on each fitted form (in place)
    -> (the preferred form by the parsimony rule, the form plain AIC prefers)."""
    for a in fitted:
        a["qaic"] = a["chi2"] / c_hat + 2.0 * len(a["params"])
    qaic = {a["form"]: a["qaic"] for a in fitted}
    best_q, best_a = min(qaic.values()), min(a["aic"] for a in fitted)
    total = sum(math.exp(-0.5 * (q - best_q)) for q in qaic.values())
    for rank, a in enumerate(sorted(fitted, key=lambda a: a["qaic"]), 1):
        a["rank"], a["delta_qaic"], a["delta_aic"] = rank, a["qaic"] - best_q, a["aic"] - best_a
        a["akaike_weight"] = math.exp(-0.5 * a["delta_qaic"]) / total     # QAIC weight
    return _preferred(qaic), min(fitted, key=lambda a: a["aic"])["form"]


def _image_se(form: str, r: np.ndarray, s: np.ndarray, se: np.ndarray, sd_group: np.ndarray) -> np.ndarray:
    """(B, k) standard errors of the WLS coefficients when each group sigma varies by sd_group
    (B, G) between image samples: the sandwich (X'WX)^-1 X'W diag(sd^2) W X (X'WX)^-1, W = 1/se^2."""
    X = _design(form, r)                                               # (B, G, k)
    w = 1.0 / se ** 2
    bread = np.linalg.inv(np.einsum("bgi,bg,bgj->bij", X, w, X))
    meat = np.einsum("bgi,bg,bgj->bij", X, w * w * sd_group ** 2, X)
    se_coef: np.ndarray = np.sqrt(np.clip(np.einsum("bii->bi", bread @ meat @ bread), 0.0, None))
    return se_coef


def _studentized_ci95(a: dict[str, Any], coef_b: np.ndarray, ok: np.ndarray, d: _FitData, boot: dict[str, Any],
                      od: _Overdispersion, axis: str) -> np.ndarray | None:
    """(2, k) bootstrap-t intervals of a form's coefficients (Efron & Tibshirani 1993, ch. 12):
    each resample's coefficients studentized by its own image-level standard error (_image_se of
    the groups' delta-method errors, image_bootstrap._log_sigma_se), the t quantiles widened by
    sqrt(m / (m - 1)) for m images per session. A group sigma's spread grows with the sigma, so a
    low estimate comes with a narrow resample spread and percentile intervals miss the truth
    above them; studentizing corrects that. None below STUDENTIZED_MIN_IMAGES images per session
    (their own errors are then too noisy to studentize by)."""
    m = od.n_img / od.n_strata
    if m < STUDENTIZED_MIN_IMAGES:
        return None
    sums, weights = boot["sums"], boot["weights"][od.valid]
    assert od.resampled is not None   # the image bootstrap's c-hat keeps its resamples
    s_b, r_b, se_b = od.resampled
    sd_b = s_b * _log_sigma_se(sums, weights, axis)
    sd_hat = d.s * _log_sigma_se(sums, np.ones((1, len(sums.image))), axis)[0]
    coef_hat = np.array(list(a["params"].values()))
    se_hat = _image_se(a["form"], d.r[None], d.s[None], d.se[None], sd_hat[None])[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (coef_b[ok] - coef_hat) / _image_se(a["form"], r_b[ok], s_b[ok], se_b[ok], sd_b[ok])
    t = t[np.all(np.isfinite(t), axis=1)]
    if len(t) < 0.9 * len(coef_b) or not np.all(np.isfinite(se_hat)):
        return None
    q_lo, q_hi = np.percentile(t, [2.5, 97.5], axis=0)
    widen = math.sqrt(m / (m - 1.0))
    return np.stack([coef_hat - widen * q_hi * se_hat, coef_hat - widen * q_lo * se_hat])


def _bootstrap_forms(fitted: list[dict[str, Any]], od: _Overdispersion, boot: dict[str, Any], d: _FitData, axis: str) -> dict[str, Any]:
    """Refit every form on each image resample (in place: bootstrap-t intervals, or expanded
    percentile ones with few images, stderr, cov and how often the fit's own rule picks it) -> the
    result's `bootstrap` section."""
    assert od.resampled is not None   # the image bootstrap's c-hat keeps its resamples
    s_b, r_b, se_b = od.resampled
    qaic_b = {}
    for a in fitted:
        names = list(a["params"])
        coef_b, chi2_b = wls_batch(a["form"], r_b, s_b, se_b)
        ok = np.all(np.isfinite(coef_b), axis=1)
        a["ci95_analytic"], a["stderr_analytic"] = a["ci95"], a["stderr"]
        lo_hi = _studentized_ci95(a, coef_b, ok, d, boot, od, axis)
        a["ci95_kind"] = CI95_KIND if lo_hi is None else PARAM_STUDENTIZED_KIND
        if lo_hi is None:
            lo_hi = expanded_percentile_ci95(coef_b[ok], od.n_img / od.n_strata, od.param_dof)
        a["ci95"] = {nm: [float(lo_hi[0, j]), float(lo_hi[1, j])] for j, nm in enumerate(names)}
        a["stderr"] = {nm: float(np.std(coef_b[ok, j], ddof=1)) for j, nm in enumerate(names)}
        a["cov"] = np.atleast_2d(np.cov(coef_b[ok].T)).tolist()
        a["ci_quantile"] = float(ndtri(0.975))
        qaic_b[a["form"]] = chi2_b / od.c_hat + 2.0 * len(names)
    forms_b = list(qaic_b)
    q_b = np.stack([qaic_b[f] for f in forms_b], axis=1)                       # (B, F)
    # each resample's choice by the fit's own rule; resamples where no form could be fitted do not vote
    pick = _preferred_rows(q_b[np.isfinite(q_b).any(axis=1)], forms_b)
    freq = {f: float(np.mean(pick == j)) if len(pick) else 0.0 for j, f in enumerate(forms_b)}
    for a in fitted:
        a["selection_frequency"] = freq[a["form"]]
    return {"n_resamples": int(len(boot["weights"])), "n_valid": od.n_valid, "unit": "image",
            "strata": "session", "n_images": od.n_img, "n_strata": od.n_strata,
            "selection_frequency": freq,
            "selection_rule": f"QAIC with the fit's c-hat, simplest form within {QAIC_PARSIMONY:g}"}


def _chosen_form(form: str, preferred: str, d: _FitData, by_form: dict[str, Any], notes: list[str]) -> str:
    """The form sigma_px evaluates: QAIC's preference for "auto", else the one asked for;
    constant when all groups sit at one range."""
    chosen = preferred if form == "auto" else form
    if d.n_ranges < 2:
        notes.append(("one range group" if d.n_groups == 1 else "all groups at one range")
                     + ": sigma is constant; add sessions at other distances to fit sigma(range)")
        chosen = "constant"
    if "skipped" in by_form[chosen]:
        raise ValueError(f"the {chosen} form {by_form[chosen]['skipped']}; choose another form")
    return chosen


def _paper_linear(by_form: dict[str, Any]) -> dict[str, Any]:
    """The paper's a, b with their errors, always reported (a = 0 and b the constant with one range)."""
    lin = by_form["linear"]
    if "skipped" in lin:
        const = by_form["constant"]
        return {"a_px_per_m": 0.0, "b_px": const["params"]["c0_px"], "a_stderr": None,
                "b_stderr": const["stderr"]["c0_px"], "ci95": {"a": None, "b": const["ci95"]["c0_px"]}, "r2": None}
    return {"a_px_per_m": lin["params"]["a_px_per_m"], "b_px": lin["params"]["b_px"],
            "a_stderr": lin["stderr"]["a_px_per_m"], "b_stderr": lin["stderr"]["b_px"],
            "ci95": {"a": lin["ci95"]["a_px_per_m"], "b": lin["ci95"]["b_px"]}, "r2": lin["r2"]}


def _fit_notes(c: dict[str, Any], chosen: str, why_form: str, preferred: str, aic_best: str, od: _Overdispersion,
               d: _FitData, error_scale: str, bootstrapped: bool) -> list[str]:
    notes = []
    if c["dof"] == 0 and chosen != "constant":
        notes.append(f"{d.n_groups} groups, {len(c['params'])} parameters: the curve passes through the groups; "
                     + ("its intervals come from the image bootstrap" if bootstrapped
                        else "its intervals rest on the groups' stated errors only"))
    if bootstrapped and od.c_hat_raw > 1.5:
        notes.append(f"the group sigmas vary between image resamples {od.c_hat_raw:.1f}x more (in variance) than "
                     "their corner counts imply: sigma differs from image to image; intervals resample images "
                     "and the form choice divides chi2 by this c-hat (QAIC)")
    # chi2/dof near 1 is the groups agreeing with their errors: say so only when chi2 rejects that (5%)
    elif (c["scale_factor"] > 1.0 and error_scale == "birge" and not bootstrapped
          and chdtrc(c["dof"], c["chi2"]) < 0.05):
        notes.append(f"the groups scatter about the {chosen} fit more than their stated errors allow "
                     f"(chi2/dof = {c['chi2'] / c['dof']:.2f}); standard errors are inflated by "
                     f"{math.sqrt(c['scale_factor']):.2f}")
    if preferred != chosen:
        notes.append(f"the {chosen} form is {why_form}; QAIC prefers the {preferred} form "
                     f"(delta QAIC = {c['delta_qaic']:.1f}, c-hat = {od.c_hat:.2f})")
    if aic_best != preferred and od.c_hat > 1.0:
        notes.append(f"plain AIC would prefer the {aic_best} form, but by less than the image-to-image "
                     f"scatter explains (c-hat = {od.c_hat:.2f})")
    return notes


def _fit(groups: list[GroupSigma], form: str, error_scale: str, floor_px: float | None, axis: str,
         boot: dict[str, Any] | None = None, form_choice: str | None = None) -> RangeModel:
    """One axis' fit (axis "", "_u" or "_v"): every form, c-hat, the QAIC ranking, the image
    bootstrap of every form when `boot` is given, the chosen form and its notes.

    form_choice: why `form` (not "auto") is used, for the file and the notes; default
    "forced (range_form = <form>)"."""
    if form_choice is None:
        form_choice = "QAIC" if form == "auto" else f"forced (range_form = {form})"
    d = _FitData.of(groups, axis, floor_px)
    alternatives = _fit_alternatives(d, error_scale)
    fitted = [a for a in alternatives if "skipped" not in a]
    by_form = {a["form"]: a for a in alternatives}
    od = _overdispersion(d, fitted, boot, axis)
    preferred, aic_best = _rank_by_qaic(fitted, od.c_hat)
    bootstrap = _bootstrap_forms(fitted, od, boot, d, axis) if boot is not None else None
    kind = next((a.get("ci95_kind") for a in fitted if a["form"] == (preferred if form == "auto" else form)), CI95_KIND)
    ci95_method = _CI95_METHODS[error_scale] if bootstrap is None else (   # (bootstrap: with boot)
        f"image bootstrap, {bootstrap['n_resamples']} resamples within sessions; parameters: {kind}"
        + (f" (Hesterberg 2015; {od.param_dof} image degrees of freedom)" if kind == CI95_KIND else "")
        + f"; group sigmas: {GROUP_CI95_KIND}")
    notes: list[str] = []
    chosen = _chosen_form(form, preferred, d, by_form, notes)
    c = by_form[chosen]
    why_form = "the only one with all groups at one range" if d.n_ranges < 2 else form_choice
    notes += _fit_notes(c, chosen, why_form, preferred, aic_best, od, d, error_scale, boot is not None)

    group_dicts = []
    for j, (g, sv, e) in enumerate(zip(groups, d.s, d.se)):
        gd = {"label": g.label, "range_m": float(g.range_m), "sigma_px": float(sv), "sigma_stderr_px": float(e),
              "n": int(g.n)}
        if od.group_ci is not None:
            assert od.several is not None and boot is not None   # group intervals come from the bootstrap
            gd["sigma_ci95_px"] = [float(od.group_ci[j, 0]), float(od.group_ci[j, 1])] if od.several[j] else None
            gd["n_images"] = int(boot["sums"].images_per_group()[j])
        group_dicts.append(gd)
    m = RangeModel(
        form=chosen, **_paper_linear(by_form),
        valid_range_m=(d.lo, d.hi), params=dict(c["params"]), cov=c["cov"],
        ci_quantile=c.get("ci_quantile", 1.959963984540054) if boot is not None else c["ci_quantile"],
        floor_px=d.floor, alternatives=alternatives, notes=notes,
        fit={"chi2": c["chi2"], "dof": c["dof"], "error_scale": error_scale, "scale_factor": c["scale_factor"],
             "criterion": f"QAIC = chi2 / c-hat + 2k, c-hat = {od.c_hat:.3g}; the simplest form within "
                          f"{QAIC_PARSIMONY:g} of the lowest QAIC",
             "c_hat": od.c_hat, "c_hat_raw": od.c_hat_raw, "c_hat_source": od.source,
             "preferred_form": preferred, "aic_preferred_form": aic_best,
             "form_choice": form_choice, "forced": form_choice.startswith("forced"),
             "n_groups": d.n_groups, "axis": axis.strip("_") or "pooled"},
        groups=group_dicts, ci95_method=ci95_method, bootstrap=bootstrap,
    )
    m.warnings = _floor_warnings(m)
    return m
