"""One pixel sigma for an estimator's constant noise key, and the comment that says what it is.

Every estimator in this package reads its pixel noise from one constant (OpenVINS'
up_msckf_sigma_px, Basalt's vio_obs_std_dev, Kimera's smartNoiseSigma, VINS-Fusion's
sqrt_info, Kalibr's --reprojection-sigma, mrcal's --q-observation-stdev). A constant cannot
hold sigma(range), so `constant_sigma` picks one value by a stated rule:

- with a working range (`working_range_m`): sigma there (clamped into the measured ranges, as
  the model itself evaluates);
- without: the largest sigma over the model's valid range, so that no observation inside the
  measured ranges is given more weight than its noise deserves (an over-confident R is what
  breaks a filter's consistency; a slightly inflated one costs little, docs/slam.md).

Its source is the noise of the features that front end tracks when the model carries it
(`detector_noise`, e.g. KLT for OpenVINS), else the checkerboard corners' sigma(range).

Pure Python (no numpy): the model is evaluated from the document's own contract
(sensor_model_schema: clamp, the form's expression, floor), so the CLI parser and the web
process import this cheaply.
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass
from typing import Any

from ..sensor_model_schema import RANGE_FORM_EXPRESSIONS

__all__ = [
    "ConstantSigma", "check_working_range", "constant_sigma", "corner_sigma_px", "detector_bands",
    "evaluate_expression", "terms_largest", "valid_range",
]

TERMS = ("tilt", "radius")     # range_model.terms' multipliers (observation_model.TERMS; numpy-free here)

DEFAULT_FLOOR_PX = 0.01        # range_model.DEFAULT_MIN_FLOOR_PX, for files written without floor_px
_GRID = 2001                   # ranges the largest sigma is searched over (endpoints included)


@dataclass(frozen=True)
class ConstantSigma:
    """The value for a constant noise key: sigma_px at range_m, from `source` by `rule`."""

    sigma_px: float
    range_m: float                 # where sigma_px was evaluated (metres)
    source: str                    # "corners" or "detector <name>"
    rule: str                      # "working range" or "largest over the valid range"
    lines: tuple[str, ...]         # comment lines: the value, the rule and why

    def comment(self, prefix: str = "# ") -> str:
        return "".join(f"{prefix}{line}\n" for line in self.lines)


# ------------------------------------------------------------------ evaluating the document's model

def evaluate_expression(expression: str, names: dict[str, float]) -> float:
    """`expression` (the schema's arithmetic: + - * / on names and numbers) with `names` bound."""
    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
            a, b = ev(node.left), ev(node.right)
            return a + b if isinstance(node.op, ast.Add) else a - b if isinstance(node.op, ast.Sub) \
                else a * b if isinstance(node.op, ast.Mult) else a / b
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            return -ev(node.operand) if isinstance(node.op, ast.USub) else ev(node.operand)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id in names:
            return float(names[node.id])
        raise ValueError(f"range-model expression {expression!r} is not plain arithmetic on its parameters")
    return ev(ast.parse(expression, mode="eval"))


def corner_sigma_px(range_model: dict[str, Any], range_m: float) -> float:
    """sigma(r) of the document's range_model as the schema says: clamp, form, floor."""
    form = str(range_model.get("form", "linear"))
    if form not in RANGE_FORM_EXPRESSIONS:
        raise ValueError(f"unknown range-model form {form!r}; use one of {', '.join(RANGE_FORM_EXPRESSIONS)}")
    params = range_model.get("params") or {"a_px_per_m": range_model.get("a_px_per_m"),
                                           "b_px": range_model.get("b_px")}
    lo, hi = valid_range(range_model)
    r = min(max(float(range_m), lo), hi)
    raw = evaluate_expression(RANGE_FORM_EXPRESSIONS[form][0], {**params, "r": r})
    return max(raw, float(range_model.get("floor_px") or DEFAULT_FLOOR_PX))


def valid_range(range_model: dict[str, Any]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in range_model["valid_range_m"])
    except (KeyError, TypeError, ValueError):
        raise ValueError("the range model has no valid_range_m [lo, hi]: re-run the analysis") from None
    if not (0 < lo <= hi and math.isfinite(hi)):
        raise ValueError(f"the range model's valid_range_m {lo}-{hi} m is not 0 < lo <= hi")
    return lo, hi


def detector_bands(doc: dict[str, Any], detector: str) -> list[dict[str, Any]] | None:
    """The measured range bands of `detector` in the model's detector_noise section (bands with
    a sigma), or None when that detector was not measured."""
    section = (doc.get("detector_noise") or {}).get("detectors", {}).get(detector)
    if not section:
        return None
    bands = [b for b in section.get("bands", []) if b.get("sigma_px") is not None]
    return bands or None


def terms_largest(terms: dict[str, Any] | None) -> float:
    """The largest product of the kept tilt and radius multipliers (range_model.terms) over their
    valid x: each is linear there, so at one of the ends."""
    out = 1.0
    for name in TERMS:
        term = (terms or {}).get(name) or {}
        if term.get("kept"):
            a, b = term["params"]["a"], term["params"]["b"]
            out *= max(max(a * x + b for x in term["valid_x"]), term["floor"])
    return out


def _band_at(bands: list[dict[str, Any]], range_m: float) -> dict[str, Any]:
    for band in bands:
        lo, hi = band["range_m"]
        if lo <= range_m < hi:
            return band
    return bands[0] if range_m < bands[0]["range_m"][0] else bands[-1]


# ------------------------------------------------------------------ the choice

def check_working_range(working_range_m: float | str | None) -> float | None:
    if working_range_m is None:
        return None
    try:
        r = float(working_range_m)
    except (TypeError, ValueError):
        raise ValueError(f"the working range must be a distance in metres, got {working_range_m!r}") from None
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"the working range must be a positive distance in metres, got {working_range_m!r}")
    return r


def constant_sigma(doc: dict[str, Any], *, working_range_m: float | None = None, detector: str | None = None,
                   key: str = "the noise key") -> ConstantSigma:
    """The sigma (px, per axis) to write into a constant noise key, with the comment lines saying
    which value it is and why. `detector`: the front end's feature (orb, fast, klt, sift) whose
    measured noise is used when the model has it; `key` names the key in the comment."""
    working = check_working_range(working_range_m)
    rm = doc.get("range_model")
    if not rm:
        raise ValueError("the model has no sigma(range) (it needs range groups at two or more ranges): "
                         "an estimator's noise key cannot be filled")
    lo, hi = valid_range(rm)
    bands = detector_bands(doc, detector) if detector else None
    if bands and detector:   # bands only with a detector
        source = f"detector {detector}"
        b_lo, b_hi = bands[0]["range_m"][0], bands[-1]["range_m"][1]
        if working is not None:
            band = _band_at(bands, working)
            sigma, at = float(band["sigma_px"]), working
        else:
            band = max(bands, key=lambda b: float(b["sigma_px"]))
            sigma, at = float(band["sigma_px"]), 0.5 * (band["range_m"][0] + band["range_m"][1])
        what = (f"the measured {detector.upper()} feature noise ({band['n']} keypoints in the "
                f"{band['range_m'][0]:.2f}-{band['range_m'][1]:.2f} m band)")
        span = (b_lo, b_hi)
    else:
        source = "corners"
        if working is not None:
            sigma, at = corner_sigma_px(rm, working), working
        else:
            grid = [lo + (hi - lo) * i / (_GRID - 1) for i in range(_GRID)]
            values = [corner_sigma_px(rm, r) for r in grid]
            k = max(range(_GRID), key=values.__getitem__)
            sigma, at = values[k], grid[k]
        what = "the checkerboard corners' sigma(range)"
        span = (lo, hi)
        terms = rm.get("terms") or {}
        if working is None and terms.get("range_model") and terms_largest(terms) > 1.0:
            # R per observation: the worst tilt and radius with the range law fitted beside them
            joint = [corner_sigma_px(terms["range_model"], r) * terms_largest(terms) for r in grid]
            k = max(range(_GRID), key=joint.__getitem__)
            if joint[k] > sigma:
                sigma, at = joint[k], grid[k]
                what += " at its largest tilt and radius terms"
    if working is not None:
        rule = "working range"
        lines = [f"{key} = {sigma:.4g} px: {what} at the working range {working:.3g} m"]
        if not span[0] <= working <= span[1]:
            lines.append(f"  {working:.3g} m is outside the measured {span[0]:.2f}-{span[1]:.2f} m: the value at the "
                         f"nearest measured range is used (as the model clamps); measure at that range to be sure")
    else:
        rule = "largest over the valid range"
        lines = [f"{key} = {sigma:.4g} px: the largest of {what} over {span[0]:.2f}-{span[1]:.2f} m "
                 f"(reached at {at:.2f} m)",
                 "  a constant key cannot hold sigma(range); the largest value keeps every observation in the "
                 "measured ranges from being over-weighted (give a working range to use sigma there instead)"]
    if detector and not bands:
        lines.append(f"  this front end tracks {detector.upper()} features, whose noise this model does not carry: "
                     f"corners are the best-localised features there are, a tracked feature is usually noisier "
                     f"(camsensor analyze --detector-noise {detector} measures it)")
    return ConstantSigma(float(sigma), float(at), source, rule, tuple(lines))
