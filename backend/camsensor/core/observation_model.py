"""R per observation: sigma as a function of range, tilt and image radius, each term kept only
where the data prefer it over range alone.

    sigma(r, tilt, radius) = sigma_range(r) * m_tilt(x_t) * m_radius(x_r)
    x_t = 1 / cos(tilt)                 tilt: the angle between the ray to the point and the
                                        board's (the surface's) normal
    x_r = 1 + (radius_px / f_px)^2      radius_px: the point's distance from the principal point,
                                        f_px = sqrt(fx * fy): the squared normalised image radius
    m(x) = max(a * min(max(x, x_lo), x_hi) + b, floor)    for a kept term; 1 for one left out

The terms and sigma(r) are fitted jointly, sigma(r, x_t, x_r) = sigma_c(r) * m_t(x_t) * m_r(x_r),
by backfitting: sigma_c the way the analysis fits sigma(range) (its groups and form) to the noise
residuals over m_t m_r, then each m the same way (analysis.group_and_fit: equal-count bins of x,
the image bootstrap, QAIC) to the residuals over sigma_c and the other m, each m scaled to a root
mean square of 1 over the corners. Of the constant multiplier (the term left out: range alone
explains it) and the linear one, a term is kept only when the linear form's QAIC is lower by
more than TERM_QAIC_GAIN: overdispersion between images (c-hat > 1) raises the bar, so images
that differ in more than tilt do not make a term. The file's range_model stays the marginal
model (a point whose tilt and radius are not known); sigma_c goes with the terms.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from .groups import Group

if TYPE_CHECKING:
    from .range_model import RangeModel

__all__ = ["Residuals", "fit_terms", "kept", "multiplier", "radius_x", "terms_multiplier", "tilt_x"]
# A term is kept when QAIC drops by more than this: Burnham & Anderson's "considerably less support"
# for the simpler model (delta > 4). Two terms are tested against range alone, so the range model's
# own parsimony of 2 (chi2_1 > 4, 4.6% each) would keep a spurious term in about 1 run in 11.
TERM_QAIC_GAIN = 4.0

TERMS = ("tilt", "radius")
N_BINS = 5
ITERATIONS = 3                 # backfitting rounds: sigma_c(r), then each term given the others
VARIABLES = {"tilt": "x = 1 / cos(tilt_rad), tilt_rad the angle between the ray to the point and the surface "
                     "normal (0: seen face-on)",
             "radius": "x = 1 + (radius_px / f_px)^2, radius_px the point's distance from the principal point "
                       "(cx, cy) in pixels, f_px = sqrt(fx * fy)"}
EVALUATION = ("with tilt or radius given and a term kept: sigma_px = max(sigma_c(r) * m_tilt * m_radius, "
              "floor_px), sigma_c the terms' own range_model (evaluated as the range model is), m = 1 for a term "
              "with kept false or whose variable is not given, else m = max(params.a * min(max(x, valid_x[0]), "
              "valid_x[1]) + params.b, floor); without tilt and radius, or with no term kept: the range model "
              "alone (the marginal over the calibration's tilts and radii)")


@dataclass
class Residuals:
    """What analysis.group_and_fit reads of a corner set: noise residuals (already leverage-
    corrected, and divided by what is modelled besides), the variable it fits over, the views."""

    residual_px: np.ndarray
    range_m: np.ndarray           # the range, or a term's variable x
    view_index: np.ndarray

    def standardized_px(self) -> np.ndarray:
        return self.residual_px


class _FitResult(Protocol):
    """What fit_terms reads of group_and_fit's result (analysis.NoiseFit)."""

    @property
    def range_model(self) -> RangeModel: ...


# analysis.group_and_fit(corners, groups, fit_source, form, images=, n_resamples=, rng=, per_axis=)
_GroupAndFit = Callable[..., _FitResult]


def tilt_x(points_cam_m: np.ndarray, normals_cam: np.ndarray) -> np.ndarray:
    """x_t = 1 / cos(tilt) of (N, 3) camera-frame points on surfaces with (N, 3) unit normals."""
    p = np.asarray(points_cam_m, float)
    cos = np.abs(np.einsum("ij,ij->i", p, np.asarray(normals_cam, float))) / np.linalg.norm(p, axis=1)
    x_t: np.ndarray = 1.0 / np.clip(cos, 1e-6, 1.0)
    return x_t


def radius_x(uv_px: np.ndarray, cx: float, cy: float, f_px: float) -> np.ndarray:
    """x_r = 1 + (radius / f)^2 of (N, 2) pixels."""
    uv = np.asarray(uv_px, float)
    x_r: np.ndarray = 1.0 + ((uv[:, 0] - cx) ** 2 + (uv[:, 1] - cy) ** 2) / f_px ** 2
    return x_r


def _bins(x: np.ndarray, n_bins: int) -> list[Group]:
    edges = np.unique(np.quantile(x, np.linspace(0, 1, n_bins + 1)))
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    # the bin's number in its label: labels key the image sums, and x often spans only 1.00-1.05
    return [Group(f"x{b} {edges[b]:.4g}-{edges[b + 1]:.4g}", "measured", (float(edges[b]), float(edges[b + 1])),
                  np.flatnonzero(which == b)) for b in range(len(edges) - 1) if np.sum(which == b) >= 2]


def _linear(name: str, x: np.ndarray, scaled_px: np.ndarray, view_index: np.ndarray, group_and_fit: _GroupAndFit,
            images: tuple[list[str], list[str]] | None = None, n_resamples: int = 0,
            rng: np.random.Generator | None = None) -> RangeModel | None:
    """The linear multiplier's fit (a RangeModel over x), with the image bootstrap when `images`."""
    groups = _bins(x, N_BINS)
    if len(groups) < 3 or np.ptp(x) <= 1e-9:
        return None
    return group_and_fit(Residuals(scaled_px, x, view_index), groups, "measured", "linear", images=images,
                         n_resamples=n_resamples, rng=rng, per_axis=False).range_model   # a multiplier of both axes


def _normalised(fit: RangeModel, x: np.ndarray) -> tuple[float, float, float]:
    """(a, b, s): the fit's a x + b divided by s, its root mean square over the corners' x."""
    a, b = float(fit.params["a_px_per_m"]), float(fit.params["b_px"])
    s = float(np.sqrt(np.mean(np.maximum(a * np.clip(x, *fit.valid_range_m) + b, fit.floor_px) ** 2)))
    return a / s, b / s, s


def fit_terms(noise_px: np.ndarray, range_m: np.ndarray, variables: dict[str, np.ndarray], view_index: np.ndarray,
              images: tuple[list[str], list[str]], range_fit: Callable[[np.ndarray], RangeModel],
              group_and_fit: _GroupAndFit, n_resamples: int, rng: np.random.Generator) -> dict[str, Any]:
    """{"tilt": term, "radius": term, "range_model": sigma(r) with the kept terms}: the joint fit
    sigma(r, x_t, x_r) = sigma_c(r) * m_t(x_t) * m_r(x_r), by backfitting (ITERATIONS rounds of
    sigma_c on noise / (m_t m_r), then each m on noise / (sigma_c * the other m), each m scaled to
    a root mean square of 1 over the corners); then each term's image-bootstrap fit given the
    others decides whether QAIC keeps it, and a term left out is refitted without. `range_fit`
    fits sigma(range) to scaled noise residuals as the analysis does (its groups and form);
    `variables` = {"tilt": x_t, "radius": x_r} per corner; `images` = (names, sessions)."""
    names = [n for n in TERMS if n in variables]
    active = list(names)
    dropped_entries: dict[str, dict[str, Any]] = {}
    for _round in range(len(names) + 1):
        m = {n: np.ones(len(range_m)) for n in names}
        for _ in range(ITERATIONS):
            cond = range_fit(noise_px / np.prod([m[n] for n in names], axis=0)[:, None])
            sigma = np.asarray(cond.sigma_px(range_m), float)
            for n in active:
                others = np.prod([m[o] for o in names if o != n], axis=0)
                fit = _linear(n, variables[n], noise_px / (sigma * others)[:, None], view_index, group_and_fit)
                if fit is None:
                    continue
                a, b, _s = _normalised(fit, variables[n])
                m[n] = np.maximum(a * np.clip(variables[n], *fit.valid_range_m) + b, fit.floor_px / _s)
        terms: dict[str, Any] = {}
        for n in names:    # a term dropped in an earlier round keeps the entry that dropped it
            terms[n] = dropped_entries.get(n) or _decide(n, variables[n], noise_px, sigma, m, names, view_index,
                                                         images, group_and_fit, n_resamples, rng)
        dropped = [n for n in active if not terms[n]["kept"]]
        dropped_entries.update({n: terms[n] for n in dropped})
        if not dropped:
            break
        active = [n for n in active if n not in dropped]
    if any(terms[n]["kept"] for n in names):
        terms["range_model"] = cond.to_dict()
    terms["evaluation"] = EVALUATION
    return terms


def _decide(name: str, x: np.ndarray, noise_px: np.ndarray, sigma: np.ndarray, m: dict[str, np.ndarray],
            names: list[str], view_index: np.ndarray, images: tuple[list[str], list[str]], group_and_fit: _GroupAndFit,
            n_resamples: int, rng: np.random.Generator) -> dict[str, Any]:
    """A term's entry: its bootstrap fit given sigma_c and the other terms, scaled to RMS 1, and
    whether QAIC keeps the linear multiplier over the constant one."""
    entry: dict[str, Any] = {"variable": VARIABLES[name], "kept": False, "form": "linear"}
    others = np.prod([m[o] for o in names if o != name], axis=0)
    fit = _linear(name, x, noise_px / (sigma * others)[:, None], view_index, group_and_fit, images, n_resamples, rng)
    if fit is None:
        return {**entry, "reason": f"the {name} varies too little over the corners to fit a term"}
    qaic = {alt["form"]: alt.get("qaic") for alt in fit.alternatives if "skipped" not in alt}
    qaic_linear, qaic_constant = qaic.get("linear"), qaic.get("constant")
    if qaic_linear is None or qaic_constant is None:
        return {**entry, "reason": "the constant and linear multipliers could not both be fitted"}
    a, b, s = _normalised(fit, x)
    ci = fit.ci95 or {}
    def scaled(pair: list[float] | None) -> list[float] | None:
        return [float(v) / s for v in pair] if pair else None
    gain = float(qaic_constant - qaic_linear)
    entry.update({
        "params": {"a": a, "b": b}, "ci95": {"a": scaled(ci.get("a")), "b": scaled(ci.get("b"))},
        "valid_x": [float(v) for v in fit.valid_range_m], "floor": float(fit.floor_px) / s,
        "qaic_gain": gain, "c_hat": float(fit.fit.get("c_hat", 1.0)),
        "criterion": f"kept when QAIC(constant) - QAIC(linear) > {TERM_QAIC_GAIN:g} (QAIC = chi2 / c-hat + 2k, "
                     f"c-hat from the image bootstrap); scaled to a root mean square of 1 over the corners",
        "kept": gain > TERM_QAIC_GAIN,
    })
    return entry


def multiplier(term: dict[str, Any] | None, x: npt.ArrayLike) -> np.ndarray:
    """m(x) of a term as EVALUATION says (1 where it is not kept)."""
    x = np.asarray(x, float)
    if not term or not term.get("kept"):
        ones: np.ndarray = np.ones_like(x)
        return ones
    lo, hi = term["valid_x"]
    p = term["params"]
    m: np.ndarray = np.maximum(p["a"] * np.clip(x, lo, hi) + p["b"], term["floor"])
    return m


def terms_multiplier(terms: dict[str, Any] | None, *, tilt_rad: npt.ArrayLike | None = None,
                     radius_px: npt.ArrayLike | None = None, cx: float = 0.0, cy: float = 0.0,
                     f_px: float = 1.0) -> np.ndarray | float:
    """The product of the kept terms for a point at `tilt_rad` and `radius_px` (either None:
    that term left out); radius_px is the distance from the principal point in pixels."""
    m = 1.0
    if terms and tilt_rad is not None:
        t = np.asarray(tilt_rad, float)
        if not np.all(np.isfinite(t)):
            raise ValueError("tilt_rad must be finite")
        m = m * multiplier(terms.get("tilt"), 1.0 / np.clip(np.abs(np.cos(t)), 1e-6, 1.0))
    if terms and radius_px is not None:
        rp = np.asarray(radius_px, float)
        if not np.all(np.isfinite(rp)) or np.any(rp < 0):
            raise ValueError("radius_px must be a finite distance in pixels, >= 0")
        m = m * multiplier(terms.get("radius"), 1.0 + (rp / f_px) ** 2)
    return m


def kept(terms: dict[str, Any] | None) -> list[str]:
    return [name for name in TERMS if (terms or {}).get(name, {}).get("kept")]

