"""Findings that help: each says what is wrong and what to do, and none fires on a healthy result.

Pure functions of the pipeline's stage outputs, each returning a list of verdict.Finding (empty
when all is well); trust.py collects them into the verdict and the result's `warnings`. Advice
that could contradict other advice takes what it depends on as an argument (e.g. the RMS check
advises a richer camera model only when the distortion is pinned down and a shared lens-model
field is seen), so the findings of one analysis never disagree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .coverage import outside_tag, tag_limits_m
from .projection_uncertainty import unproject
from .validation import CHI2_P, IMAGE_CHI2_RATIO, SMOOTH_CHI2_RATIO
from .verdict import Finding

if TYPE_CHECKING:
    from .range_model import RangeModel

__all__ = [
    "TaggedSession", "convergence_warnings", "distortion_effect_px", "distortion_warnings", "few_images_warnings",
    "good_sigma_px", "image_rms_warnings", "loose_distortion", "model_error_warnings", "noise_level",
    "precision_warnings", "projection_warnings", "rms_limit_px", "rms_warnings", "tag_mismatch_warnings",
    "validation_warnings",
]

# RMS rule: 1 px for images up to 2 MP (1920 x 1080, diagonal 2203 px), scaled with the image
# diagonal above. Sharp corners are located to 0.05-0.5 px by subpixel refinement, so a 1 px
# calibration RMS at HD means blur, a wrong board spec, misdetections or a camera model that
# does not fit the lens; optical blur and detector windows grow with the pixel count, so the
# same image quality on a larger sensor spreads over proportionally more pixels.
RMS_LIMIT_PX = 1.0
RMS_REFERENCE_DIAGONAL_PX = math.hypot(1920, 1080)
# Distortion rule: a coefficient known to worse than a third of its value (|value| < 3 std: not
# distinguishable from 0 at ~99.7%) that still moves the image corners by more than 1 px
# (several noise sigmas) is fitted noise or extrapolation beyond the board's coverage.
DISTORTION_REL_STD = 1.0 / 3.0
DISTORTION_EFFECT_PX = 1.0


class TaggedSession(Protocol):
    """What the warnings read of a session (analysis.SessionInput, which cannot be imported here:
    analysis imports this module): its label and range tag."""

    @property
    def label(self) -> str: ...

    @property
    def range_m(self) -> tuple[float, float] | None: ...


def convergence_warnings(calibration: object) -> list[Finding]:
    """The solver stopped before converging (works with results that lack `converged`)."""
    if getattr(calibration, "converged", True):
        return []
    iterations = getattr(calibration, "iterations", None)
    message = getattr(calibration, "message", "") or "stopped early"
    return [Finding("not_converged", "poor",
                    f"the calibration did not converge ({message}"
                    + (f", {iterations} iterations" if iterations is not None else "")
                    + "): its parameters and the noise model are not trustworthy",
                    "check the board size and the detections, remove bad images, or use a simpler camera model",
                    rank=0)]


def rms_limit_px(image_size_px: Sequence[int]) -> float:
    return RMS_LIMIT_PX * max(1.0, math.hypot(*image_size_px) / RMS_REFERENCE_DIAGONAL_PX)


def good_sigma_px(image_size_px: Sequence[int]) -> tuple[float, float]:
    """What good corners reach: 0.1-0.2 px at VGA (diagonal 800 px), scaled by the image diagonal."""
    scale = math.hypot(*image_size_px) / 800.0
    return 0.1 * scale, 0.2 * scale


def noise_level(sigma_px: float, image_size_px: Sequence[int]) -> dict[str, Any]:
    """One judgement of a noise sigma (or RMS) at this resolution, on one scale with the RMS check:
    good up to the top of what good corners reach, fair up to the RMS limit, high above it."""
    lo, hi = good_sigma_px(image_size_px)
    limit = max(rms_limit_px(image_size_px), hi)
    level = "good" if sigma_px <= hi else "fair" if sigma_px <= limit else "high"
    return {"level": level, "sigma_px": float(sigma_px), "good_px": [lo, hi], "limit_px": limit}


def rms_warnings(rms_px: float, image_size_px: Sequence[int], richer_model_helps: bool = False) -> list[Finding]:
    """richer_model_helps: a field shared by all images in image coordinates was seen and the
    distortion is pinned down (trust.py decides): only then is a richer camera model advised."""
    limit = rms_limit_px(image_size_px)
    if not rms_px > limit:
        return []
    w, h = image_size_px
    action = ("try a richer camera model (e.g. rational): a lens-model error shared by every image is part of it"
              if richer_model_helps else
              "look for blurred images or misdetected corners (the residual arrows show them) and check the "
              "board's square size and corner count")
    return [Finding("rms_high", "caution",
                    f"the calibration RMS {rms_px:.2f} px is high for {w}x{h} images (expect below {limit:.1f} px)",
                    action, rank=1)]


def distortion_effect_px(camera: Camera, name: str) -> float:
    """Largest pixel shift at the four image corners when coefficient `name` is set to 0."""
    w, h = camera.image_size_px
    corners_px = np.array([[0.0, 0.0], [w - 1.0, 0.0], [0.0, h - 1.0], [w - 1.0, h - 1.0]])
    rays = unproject(camera, corners_px)
    rays = rays[np.all(np.isfinite(rays), axis=1)]
    if not rays.size:
        return float("nan")
    without = Camera(camera.model, camera.image_size_px, camera.fx, camera.fy, camera.cx, camera.cy,
                     {**camera.distortion, name: 0.0})
    shift = np.linalg.norm(without.project(rays) - camera.project(rays), axis=1)
    return float(np.nanmax(shift))


def loose_distortion(camera: Camera, params_std: dict[str, Any]) -> list[str]:
    """The coefficients with std > |value| / 3 whose own effect at the image corners exceeds 1 px."""
    loose = []
    for name, value in camera.distortion.items():
        std = float(params_std.get(name, 0.0))
        if std == 0.0 or not (std > DISTORTION_REL_STD * abs(value)):
            continue
        effect = distortion_effect_px(camera, name)
        if effect > DISTORTION_EFFECT_PX:
            loose.append(f"{name} = {value:.3g} +- {std:.2g} (moves the image corners by {effect:.1f} px)")
    return loose


def distortion_warnings(camera: Camera, params_std: dict[str, Any], corner_uncertainty_px: float | None = None,
                        rms_ok: bool = True, loose: list[str] | None = None) -> list[Finding]:
    """One finding naming every loosely determined coefficient (loose_distortion);
    corner_uncertainty_px (e.g. projection_uncertainty's max_px) says what the correlated
    coefficients together leave uncertain there. The advice is to cover the image corners; fewer
    distortion terms only when the residuals are fine (rms_ok), since a lens that needs the terms
    would then fit worse. loose: loose_distortion(camera, params_std), when the caller has it."""
    loose = loose_distortion(camera, params_std) if loose is None else loose
    if not loose:
        return []
    where = (f"; together they leave the projection near the image corners uncertain by up to "
             f"{corner_uncertainty_px:.1f} px (1 sigma)" if corner_uncertainty_px else "")
    action = ("photograph the board near the image corners and edges"
              + (", or choose a camera model with fewer distortion terms" if rms_ok else
                 " (the RMS is high too, so first pin the distortion down there, then judge the camera model)"))
    return [Finding("distortion_loose", "caution",
                    f"distortion poorly determined: {', '.join(loose)}{where}. The images do not pin the distortion "
                    "down", action, rank=1)]


def tag_mismatch_warnings(sessions: Sequence[TaggedSession], session_of_view: np.ndarray, image_names: list[str],
                          image_range_m: np.ndarray) -> list[Finding]:
    """Per image, by its board distance (median corner range), not per corner: a tilted board
    spans a range of distances, and its far corners leaving the band is no sign of a wrong tag.
    The margin is coverage.TAG_MARGIN, the one the session page's distance check uses.

    sessions: SessionInput list (label, range_m); session_of_view (V,) index into it;
    image_range_m (V,) each used image's board distance.
    """
    out = []
    image_range_m = np.asarray(image_range_m, dtype=float)
    for s_index, session in enumerate(sessions):
        if session.range_m is None:
            continue
        members = np.flatnonzero(np.asarray(session_of_view) == s_index)
        if not members.size:
            continue
        lo, hi = session.range_m
        outside = members[outside_tag(image_range_m[members], session.range_m)]
        if not outside.size:
            continue
        ro = image_range_m[outside]
        a, b = tag_limits_m(session.range_m)
        where = f"{ro.min() * 100:.0f} cm" if f"{ro.min() * 100:.0f}" == f"{ro.max() * 100:.0f}" else f"{ro.min() * 100:.0f}-{ro.max() * 100:.0f} cm"
        names = ", ".join(image_names[i] for i in outside[:5]) + (" ..." if outside.size > 5 else "")
        out.append(Finding("tag_mismatch", "caution",
                           f"session {session.label}: {outside.size} of {members.size} image{'s' if members.size != 1 else ''} "
                           f"{'has' if outside.size == 1 else 'have'} the board at "
                           f"{where} (median corner range), outside its tag {lo * 100:.0f}-{hi * 100:.0f} cm "
                           f"(which allows {a * 100:.0f}-{b * 100:.0f} cm; {names})",
                           "check the tag, the board's square size, or move those images to the right session",
                           rank=1))
    return out


def image_rms_warnings(rows: Sequence[dict[str, Any]]) -> list[Finding]:
    """Images whose RMS is far above the others' (a misdetection, blur, a moved board)."""
    rms = np.array([r["rms_px"] for r in rows if r["used"]])
    if rms.size < 3:
        return []
    median = float(np.median(rms))
    return [Finding("image_rms", "caution",
                    f"image {r['name']}: RMS {r['rms_px']:.3f} px is {r['rms_px'] / median:.1f}x the median "
                    f"{median:.3f} px", "look at its residual arrows and consider excluding it", rank=1)
            for r in rows if r["used"] and r["rms_px"] > 3 * median and r["rms_px"] > 0.2]


def model_error_warnings(parts: dict[str, Any], distortion_loose: bool, threshold: float) -> list[Finding]:
    """The model-error parts (model_error.py) worth acting on: the target's (R is inflated by them
    for use), the shared lens-model field (it stays in use)."""
    shares = parts["shares"]
    out = []
    target = parts["target_share"]
    if target > threshold:
        colour = shares["square_colour"]
        out.append(Finding(
            "target_error", "caution",
            f"{target:.0%} of the residual variance is the target's (its shape {shares['board_field']:.0%}, the "
            f"square colours {colour:.0%}): R is inflated by {parts['r_inflation_from_target']:.2f}x in sigma for "
            "use, where these errors are absent",
            "use a flatter, stiffer board (or --board-warp for a bow)"
            + (" and check the corner detector's colour bias" if colour > threshold / 2 else ""), rank=2))
    if shares["image_field"] > threshold:
        out.append(Finding(
            "lens_model_error", "caution",
            f"{shares['image_field']:.0%} of the residual variance is a field shared by all images in image "
            "coordinates: an error of the camera model, which stays in use (R includes it, but at a given pixel it "
            "is the same in every frame, not independent noise)",
            "photograph the board near the image corners and edges first: the distortion is not pinned down there"
            if distortion_loose else "try a richer camera model (e.g. rational)", rank=2))
    return out


def validation_warnings(doc: dict[str, Any], parts: dict[str, Any] | None, distortion_loose: bool) -> list[Finding]:
    """What the cross-validation (validation.py) says against R, each outside the band it carries
    (coverage, mean NIS) or beyond the pooled chi2's 0.1% point and an effect size (the images' chi2
    ratios); and a finding whenever it did not run."""
    if doc.get("skipped"):
        if not doc.get("k"):
            return [Finding("validation_off", "caution",
                            "the cross-validation was turned off (0 folds): R is not checked on held-out images",
                            "run with cross-validation (the default 5 folds)", rank=8)]
        return [Finding("validation_skipped", "caution",
                        f"the cross-validation was skipped ({doc['skipped']}): R is not checked on held-out images",
                        "add images: at least 4 for two folds, 10 or more for a useful check", rank=8)]
    out = []
    cov, lo_hi = doc.get("coverage95"), doc.get("coverage95_band")
    scale = math.sqrt(doc["mean_nis"] / doc["mean_nis_expected"]) if doc.get("mean_nis_expected") else None
    if cov is not None and lo_hi and cov < lo_hi[0]:
        assert scale is not None   # cross_validate gives mean_nis_expected with every coverage95
        out.append(Finding(
            "coverage_low", "poor",
            f"held-out corners fall inside their predicted 95% ellipse {cov:.1%} of the time (expected "
            f"{doc['coverage95_expected']:.1%}, band {lo_hi[0]:.1%}-{lo_hi[1]:.1%}): R is too small, and a filter "
            "using it is overconfident", f"scale sigma by about {scale:.2f} (R by {scale * scale:.2f}) or find what "
                                         "the noise model misses (the model-error parts)", rank=3))
    elif cov is not None and lo_hi and cov > lo_hi[1]:
        out.append(Finding(
            "coverage_high", "caution",
            f"held-out corners fall inside their predicted 95% ellipse {cov:.1%} of the time (expected "
            f"{doc['coverage95_expected']:.1%}, band {lo_hi[0]:.1%}-{lo_hi[1]:.1%}): R is larger than the held-out "
            "images need, so a filter using it is conservative",
            f"sigma could be scaled by about {scale:.2f}; first check the images for outliers", rank=5))
    images = doc.get("images") or {}
    ratio, p = images.get("chi2_ratio"), images.get("p_value")
    if (ratio is not None and p is not None and ratio > IMAGE_CHI2_RATIO and p < CHI2_P
            and not any(f.code == "coverage_low" for f in out)):
        out.append(Finding(
            "image_chi2_high", "caution",
            f"the held-out images' residuals are {ratio:.2f}x what R and the calibration's own error explain "
            f"(chi2 per degree of freedom, p = {p:.1g}): some images err more than R says",
            "look for images with a high chi2 in the cross-validation table and exclude or re-take them", rank=4))
    s_ratio, s_p = images.get("smooth_chi2_ratio"), images.get("smooth_p_value")
    if s_ratio is not None and s_p is not None and s_ratio > SMOOTH_CHI2_RATIO and s_p < CHI2_P:
        shares = (parts or {}).get("shares", {})
        if parts and parts["target_share"] > 0.1:
            action = "fix the target first (a flatter board, or --board-warp for a bow)"
        elif shares.get("image_field", 0.0) > 0.1 and not distortion_loose:
            action = "try a richer camera model (e.g. rational): the correlated part is shared by all images"
        else:
            action = ("a filter that takes an image's corners as independent is overconfident: use fewer corners per "
                      "image, or inflate R when many are used")
        out.append(Finding(
            "correlated_within_image", "caution",
            f"the held-out images' errors are correlated within each image: their smooth part is {s_ratio:.1f}x what "
            f"independent corner errors with this R give (p = {s_p:.1g})", action, rank=4))
    return out


def projection_warnings(summary: dict[str, Any], sigma_at_ranges_px: npt.ArrayLike) -> list[Finding]:
    """The calibration's own error of where a point lands (projection_uncertainty.py) next to the
    pixel noise at the same ranges: a note above 0.3 of it. Only a note: the point is held fixed in
    the calibration's frame, while a filter estimates the pose with the same camera, which takes up
    much of this error (the cross-validation's held-out images include what is left of it)."""
    per_range = summary.get("per_range") or []
    ratios = [p["median_px"] / s for p, s in zip(per_range, np.atleast_1d(sigma_at_ranges_px))
              if p.get("median_px") is not None and s > 0]
    if not ratios or max(ratios) <= 0.3:
        return []
    worst = max(ratios)
    return [Finding(
        "projection_uncertainty", "note",
        f"the calibration's own error of where a point lands (projection uncertainty, median up to "
        f"{max(p['median_px'] for p in per_range):.2f} px) is {worst:.1f}x the pixel noise at the same ranges; it is "
        "one error shared by every frame (a bias of the map), not per-measurement noise, so it does not belong in R",
        "add images that cover the ranges and image areas the camera will be used at", rank=6)]


def precision_warnings(precision: dict[str, Any], ratio: float = 2.0) -> list[Finding]:
    """A note when the told std of an intrinsic (the image-clustered one, where significantly larger) is well above
    the per-corner std that mrcal and OpenCV report."""
    loose = [(name, p["std"] / p["std_per_corner"]) for name, p in precision.items()
             if p.get("std_per_corner") and p["std"] > ratio * p["std_per_corner"]]
    if not loose:
        return []
    text = ", ".join(f"{n} {r:.1f}x" for n, r in sorted(loose, key=lambda t: -t[1]))
    return [Finding("per_corner_std_optimistic", "note",
                    f"the per-corner std (mrcal's and OpenCV's) is optimistic: the intrinsics vary between images more "
                    f"than it says ({text}); the told std is the image-clustered one",
                    "read the told std as the precision; the per-corner std assumes independent corner errors",
                    rank=7)]


# Where the image bootstrap's 95% intervals of R hold the truth 93-97% of the time
# (bench/bench_coverage.py, 400 seeds per configuration, docs/trust.md): from 10 images per session
# when the images' sigmas differ little (c-hat up to ~13: 0.95-0.96 at lognormal spreads 0.15 and
# 0.25, 200 seeds), from 25 when they differ much (spread 0.4, c-hat 26-36). Below, the measured rates:
INTERVAL_MIN_IMAGES = 10
INTERVAL_MIN_IMAGES_SPREAD = 25
SPREAD_C_HAT = 20.0      # c-hat above this: the images' sigmas differ (measured: 10 images hold at c-hat 13, not at 26-36)
INTERVAL_COVERAGE_FEW = {False: "91% for the group sigmas at 5 images per session",
                         True: "83-90% at 5 images per session, 92% for the group sigmas at 10"}


def few_images_warnings(session_of_view: npt.ArrayLike, sessions: Sequence[TaggedSession],
                        range_model: RangeModel) -> list[Finding]:
    """The range model's intervals with too few images per session to be honest (the module's
    INTERVAL_* figures)."""
    if range_model.bootstrap is None:
        return []
    spread = float((range_model.fit or {}).get("c_hat", 1.0)) > SPREAD_C_HAT
    need = INTERVAL_MIN_IMAGES_SPREAD if spread else INTERVAL_MIN_IMAGES
    counts = np.bincount(np.asarray(session_of_view, dtype=int), minlength=len(sessions))
    few = [(s.label, int(c)) for s, c in zip(sessions, counts) if 0 < c < need]
    if not few:
        return []
    listed = ", ".join(f"{label} ({c})" for label, c in few[:5]) + (" ..." if len(few) > 5 else "")
    why = " and the images' noise differs (c-hat above 20)" if spread else ""
    return [Finding("few_images", "caution",
                    f"{len(few)} session{' has' if len(few) == 1 else 's have'} fewer than {need} images{why}: {listed}. With so few the 95% "
                    f"intervals of R hold the truth less often than 93% ({INTERVAL_COVERAGE_FEW[spread]}, "
                    "bench/bench_coverage.py)",
                    f"take at least {need} images per session", rank=6)]
