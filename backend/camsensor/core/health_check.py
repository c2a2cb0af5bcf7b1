"""A health check of a deployed camera: fresh photos of the board judged against a stored sensor model.

Three questions, each with the stored model's own numbers:

1. Do the fresh corners fall where the stored camera puts them, as tightly as the stored R says?
   Each image's pose is fitted with the stored camera held (from its homography), and the
   residuals are judged as the cross-validation judges held-out images (held_out.py): per corner
   the coverage of R's 95% ellipse and the mean NIS beside their expected values (the stored
   calibration's own error, its told covariance, included), per image the chi2 ratios.
2. Have the intrinsics moved? With 3 or more fresh images the camera is calibrated again from
   them alone (same model and fixed parameters, started from the stored camera) and the change
   is a chi2 against the stored and the fresh told covariances,
       chi2 = d^T (Sigma_stored + Sigma_fresh)^+ d,  dof = rank,
   which is chi2(dof) when nothing moved. The commonest change, the focal length (a focus or
   zoom change, a knock, heat), is also tested on its own: the scale s with d ~ s (fx, fy, 0 ...)
   by generalised least squares against the same covariance, z = s / std(s). A 1-dof test sees
   a focal change the omnibus chi2 spreads over all its dof (a 0.5% change of 9 photos of
   tests/data/studio_1080p: p 0.04 in the chi2 on 9 dof, z 3.5 on its own); the two p-values are
   combined by Bonferroni (twice the smaller), and `smallest_focal_change` is the change the
   check would flag (z at the caution point), so a user knows what it can see.
3. The verdict (verdict.py): poor when held-out corners fall outside R's band or the intrinsics
   moved beyond the 0.1% point; caution at the 1% point or on the images' chi2 ratios.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .calibration import View, calibrate, check_fix, initial_poses
from .calibration_state import CalibrationState
from .held_out import chi2_sf, judge_images
from .quality_warnings import validation_warnings
from .sensor_model import load_model
from .trust import told_precision
from .validation import held_out_summary
from .verdict import Finding, verdict

if TYPE_CHECKING:
    from .board import BoardSpec
    from .camera import Camera
    from .detection import Detection

__all__ = ["check_camera", "stored_covariance"]

DRIFT_POOR_P = 0.001
DRIFT_CAUTION_P = 0.01
FOCAL_Z_CAUTION = 2.807   # two-sided z at p = 0.005: the focal test's share of DRIFT_CAUTION_P (Bonferroni)
MIN_CORNERS = 6


def stored_covariance(doc: dict[str, Any]) -> np.ndarray:
    """(P, P) told covariance of the camera parameters a model file carries (camera.covariance,
    reordered to the camera's parameter order); zeros when it has none."""
    cam = doc["camera"]
    names = ("fx", "fy", "cx", "cy", *cam["distortion"])
    cov = cam.get("covariance") or {}
    out = np.zeros((len(names), len(names)))
    if cov.get("names"):
        index = [cov["names"].index(n) for n in names]
        out = np.asarray(cov["matrix"], dtype=float)[np.ix_(index, index)]
    return out


def check_camera(model_doc: dict[str, Any], board: BoardSpec, detections: Sequence[Detection]) -> dict[str, Any]:
    """Judge fresh photos of a board against a stored sensor model (`camsensor check`).

    Parameters
    ----------
    model_doc : dict
        The sensor-model document.
    board : BoardSpec
        The board in the photos.
    detections : list of Detection
        The fresh photos' detections (core.detection).

    Returns
    -------
    dict
        The JSON-safe check document: "images" (one row per image), "held_out"
        (validation.held_out_summary of the fresh images), "drift" (the intrinsics' change as a
        chi-square against the stored covariance, and a focal-scale z-test), and the verdict
        ("verdict", "reasons", "next_step", "warnings", "notes", "findings").

    Raises
    ------
    ValueError
        When no image is usable (none found, another resolution, too few corners).

    References
    ----------
    .. [1] Kogan, D., "mrcal: camera calibration", https://mrcal.secretsauce.net (projection
       uncertainty, and checking a calibration on data it did not see).
    .. [2] Bonferroni's correction, as in Dunn, O. J., "Multiple comparisons among means",
       Journal of the American Statistical Association 56(293), 1961 (the combined p).
    """
    model = load_model(model_doc)
    camera, doc = model.camera, model.document
    rows, used = _usable(detections, camera.image_size_px)
    if not used:
        raise ValueError("no usable image to check: " + "; ".join(f"{r['name']}: {r['reason']}" for r in rows[:5]))
    views = [View(d.name, board.object_points_m(d.ids), np.asarray(d.corners_px, dtype=float), d.ids) for d in used]
    stored_cov = stored_covariance(doc)
    held = judge_images(camera, stored_cov, [v.object_points_m for v in views], [v.image_points_px for v in views],
                        initial_poses(camera, views), model.range_model, model.range_definition)
    assert held.fits is not None   # judge_images keeps its pose fits
    by_name = {r["name"]: r for r in rows}
    for j, v in enumerate(views):
        row = by_name[v.name]
        row.update(used=True, chi2=float(held.image_chi2[j]), dof=float(held.image_dof[j]),
                   smooth_chi2=float(held.smooth_chi2[j]), smooth_dof=float(held.smooth_dof[j]),
                   p_value=chi2_sf(float(held.image_chi2[j]), float(held.image_dof[j])),
                   rms_px=float(np.sqrt(np.mean(held.fits.residual_px[held.image_of_corner == j] ** 2) * 2)))
    summary = held_out_summary(held)
    drift = _drift(doc, camera, stored_cov, views)
    findings = [_relative_to_model(f, summary, doc) for f in validation_warnings({"k": 1, **summary}, None, False)]
    findings += _drift_findings(drift)
    if len(views) < 3:
        findings.append(Finding("few_check_images", "caution",
                                f"only {len(views)} usable image{'' if len(views) == 1 else 's'}: the intrinsics' drift is not checked",
                                "check with at least 3 images of the board at different tilts", rank=6))
    return {"schema": "camsensor.check/1", "model": {"camera": camera.model, "image_size_px": list(camera.image_size_px),
                                                    "created_utc": (doc.get("provenance") or {}).get("created_utc"),
                                                    "stored_verdict": (doc.get("trust") or {}).get("verdict")},
            "board": board.to_dict(), "images": rows, "held_out": summary, "drift": drift, **verdict(findings)}


def _usable(detections: Sequence[Detection],
            image_size_px: tuple[int, int]) -> tuple[list[dict[str, Any]], list[Detection]]:
    rows: list[dict[str, Any]] = []
    used: list[Detection] = []
    for d in detections:
        row = {"name": d.name, "found": bool(d.found), "used": False, "reason": d.reason}
        size = cast("tuple[int, int]", d.image_size_px)   # None only when not found
        if not d.found:
            pass
        elif tuple(size) != tuple(image_size_px):
            w, h = size
            row["reason"] = (f"image size {w}x{h} differs from the model's {image_size_px[0]}x{image_size_px[1]}: "
                             "another camera or resolution")
        elif len(d.ids) < MIN_CORNERS:
            row["reason"] = f"only {len(d.ids)} corners found (need at least {MIN_CORNERS})"
        else:
            used.append(d)
        rows.append(row)
    return rows, used


def _drift(doc: dict[str, Any], camera: Camera, stored_cov: np.ndarray, views: list[View]) -> dict[str, Any]:
    """The fresh calibration against the stored camera (module docstring, 2)."""
    if len(views) < 3:
        return {"skipped": f"needs at least 3 images (have {len(views)})"}
    cal = doc.get("calibration") or {}
    fixed = [n for n in cal.get("fixed", []) if n not in ("fx", "fy", "cx", "cy")]
    fix = [n for n in fixed if n.startswith("k")] + (["tangential"] if {"p1", "p2"} <= set(fixed) else [])
    if {"cx", "cy"} <= set(cal.get("fixed", [])):
        fix.append("principal_point")
    try:
        fresh = calibrate(views, camera.image_size_px, model=camera.model,
                          fix_aspect_ratio=bool(cal.get("fix_aspect_ratio")), fix=check_fix(camera.model, fix),
                          initial=(camera.params, initial_poses(camera, views)))
    except ValueError as exc:
        return {"skipped": f"the fresh images do not calibrate on their own ({exc})"}
    _, fresh_cov = told_precision(fresh, CalibrationState(fresh))
    d = fresh.camera.params - camera.params
    cov = stored_cov + fresh_cov
    w, U = np.linalg.eigh(cov)
    keep = w > w.max() * 1e-10
    z = (U[:, keep].T @ d) / np.sqrt(w[keep])
    chi2, dof = float(z @ z), int(keep.sum())
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    names = camera.param_names
    focal = _focal_scale(camera.params, d, U[:, keep], w[keep])
    p_chi2 = chi2_sf(chi2, dof)
    return {"chi2": chi2, "dof": dof, "p_value": min(1.0, 2.0 * min(p_chi2, focal["p_value"])),
            "p_value_chi2": p_chi2, "focal_scale": focal, "n_images": len(views),
            "parameters": {n: {"stored": float(camera.params[i]), "fresh": float(fresh.camera.params[i]),
                               "change": float(d[i]), "z": float(d[i] / std[i]) if std[i] > 0 else None}
                           for i, n in enumerate(names)},
            "definition": "chi2 = d^T (Sigma_stored + Sigma_fresh)^+ d over the camera parameters, d the fresh "
                          "calibration less the stored one, each Sigma the told covariance; chi2(dof) if nothing moved. "
                          "focal_scale: d ~ s (fx, fy, 0, ...) fitted by GLS, z = s / std(s). p_value: twice the "
                          "smaller of the two (Bonferroni)"}


def _focal_scale(params: np.ndarray, d: np.ndarray, U: np.ndarray, w: np.ndarray) -> dict[str, Any]:
    """The relative focal change s (d ~ s v, v = (fx, fy, 0 ...)) by GLS against the covariance
    U diag(w) U^T (its kept eigenpairs), its std, z, two-sided p and the change z = 2.81 flags."""
    v = np.zeros_like(params)
    v[:2] = params[:2]
    a, b = (U.T @ v) / np.sqrt(w), (U.T @ d) / np.sqrt(w)
    info = float(a @ a)
    if info <= 0:
        return {"change": None, "std": None, "z": None, "p_value": 1.0, "smallest_focal_change": None}
    scale, sd = float(a @ b) / info, 1.0 / np.sqrt(info)
    z = scale / sd
    return {"change": scale, "std": sd, "z": z, "p_value": chi2_sf(z * z, 1),
            "smallest_focal_change": FOCAL_Z_CAUTION * sd}


def _relative_to_model(f: Finding, summary: dict[str, Any], doc: dict[str, Any]) -> Finding:
    """Errors correlated within an image are a property of the target and the lens the model
    already saw (its own cross-validation measured them): only a clearly larger smooth part in the
    fresh images is news, else it is a note."""
    if f.code != "correlated_within_image":
        return f
    stored = ((doc.get("validation") or {}).get("images") or {}).get("smooth_chi2_ratio")
    fresh = summary["images"]["smooth_chi2_ratio"]
    if stored is not None and fresh <= 1.5 * stored:
        return Finding(f.code, "note", f"{f.message}, as in the model's own cross-validation ({stored:.1f}x)",
                       "nothing new: the target and lens behave as when the model was made", f.rank)
    return Finding(f.code, "caution", f.message + (f", more than in the model's own cross-validation ({stored:.1f}x)"
                                                   if stored is not None else ""),
                   "look at the check images' residuals: a new pattern (focus, a bent board, a moved lens)", f.rank)


def _drift_findings(drift: dict[str, Any]) -> list[Finding]:
    if "chi2" not in drift:
        return []
    p = drift["p_value"]
    if p >= DRIFT_CAUTION_P:
        return []
    moved = sorted(((n, v) for n, v in drift["parameters"].items() if v["z"] is not None),
                   key=lambda t: -abs(t[1]["z"]))[:3]
    text = ", ".join(f"{n} {v['change']:+.3g} ({v['z']:+.1f} std)" for n, v in moved)
    focal = drift["focal_scale"]
    if focal["z"] is not None and abs(focal["z"]) >= FOCAL_Z_CAUTION:
        text = (f"the focal length {100 * focal['change']:+.2f}% +- {100 * focal['std']:.2f}% "
                f"({focal['z']:+.1f} std); {text}")
    severity = "poor" if p < DRIFT_POOR_P else "caution"
    return [Finding("intrinsics_drift", severity,
                    f"the intrinsics have moved since the model was made: chi2 {drift['chi2']:.1f} on {drift['dof']} "
                    f"dof{'' if focal['z'] is None else f', the focal test z {focal[chr(122)]:+.1f}'} (p = {p:.1g}); most: {text}",
                    "recalibrate (a knock, a focus or zoom change, or another camera)" if severity == "poor"
                    else "take more check images to confirm, then recalibrate if it persists", rank=1)]

