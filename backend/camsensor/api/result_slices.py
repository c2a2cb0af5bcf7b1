"""Slices of an analysis result document for the UI, so no view ships everything at once.

Pure functions of the document as result_cache.load gives it (with "image_id" on each image row).
"""

from __future__ import annotations

from ..core.detection_format import COVARIANCE_COLUMNS
from ..store import NotFound

CORNER_COLUMNS = ("id", "u_px", "v_px", "du_px", "dv_px", "range_m", "outlier")
# and each corner's covariance from the image noise, COVARIANCE_COLUMNS (absent in older results)
# the smooth per-image field fitted to the residuals (core/systematic.py), sampled at each corner:
# result["systematic_field"] {du_px, dv_px}, served beside the residuals as field_du_px, field_dv_px
FIELD_COLUMNS = {"field_du_px": "du_px", "field_dv_px": "dv_px"}
_PLOT_KEYS = ("qq", "hist", "scatter")   # served by /groups/{index}; ~60 KB per group

def summary(doc: dict) -> dict:
    """Everything but the per-corner arrays and the plot data (histograms, Q-Q, u-v scatter,
    range plot): each group's plot data comes with /groups/{index} when its tab is shown."""
    out = {k: v for k, v in doc.items() if k not in ("corners", "range_plot", "image_sums", "systematic_field",
                                                      "rig_cameras", "rig_plots")}   # a rig's: /rig views
    out["groups"] = [dict({k: v for k, v in g.items() if k not in _PLOT_KEYS}, index=i)
                     for i, g in enumerate(doc.get("groups", []))]
    return out


def _image_row(doc: dict, image: str, analysis_id: int) -> int:
    rows = doc.get("images", [])
    for i, row in enumerate(rows):
        if row["name"] == image:
            return i
    if image.isdigit():
        for i, row in enumerate(rows):
            if row.get("image_id") == int(image):
                return i
    raise NotFound(f"image {image!r} is not in analysis {analysis_id}")


def residuals(doc: dict, analysis_id: int, image: str | None = None) -> dict:
    """Columnar per-corner residuals: all images (with an `image` index column into `images`),
    or one image (by its name in the analysis or its image id)."""
    corners = doc.get("corners", {})
    fld = doc.get("systematic_field") or {}
    if fld.get("du_px") and len(fld["du_px"]) == len(corners.get("du_px") or []):   # absent in older results
        corners = {**corners, **{c: fld[k] for c, k in FIELD_COLUMNS.items()}}
    images = [{"index": i, "name": r["name"], "image_id": r.get("image_id"), "session": r.get("session"),
               "used": r.get("used"), "rms_px": r.get("rms_px"), "image_size_px": r.get("image_size_px")}
              for i, r in enumerate(doc.get("images", []))]
    if image is None:
        return {"images": images, "image": corners.get("image", []),
                **{c: corners.get(c, []) for c in CORNER_COLUMNS}}
    index = _image_row(doc, image, analysis_id)
    keep = [k for k, v in enumerate(corners.get("image", [])) if v == index]
    return {"image": images[index], **{c: [corners[c][k] for k in keep]
                                       for c in (*CORNER_COLUMNS, *FIELD_COLUMNS, *COVARIANCE_COLUMNS) if c in corners}}


def group(doc: dict, analysis_id: int, index: int) -> dict:
    groups = doc.get("groups", [])
    if not 0 <= index < len(groups):
        raise NotFound(f"analysis {analysis_id} has no group {index} (it has {len(groups)}: "
                       f"0..{len(groups) - 1})")
    return dict(groups[index], index=index)


def range_plot(doc: dict) -> dict:
    """sigma(range): group points with error bars, the fitted line with its 95% band, the
    alternatives, and the range model itself (formula, validity)."""
    return {**doc.get("range_plot", {}), "range_model": doc.get("sensor_model", {}).get("range_model", {})}


def truth_view(truth: dict | None, doc: dict) -> dict:
    """A rendered project's truth with its sigma(range) curve cut to the range plot's x extent (plus 10%)."""
    if not truth:
        return {"truth": None}
    xs = [p["range_m"] for p in doc.get("range_plot", {}).get("points", []) if p.get("range_m") is not None]
    curve = truth.get("sigma_curve") or {}
    r, s = curve.get("range_m", []), curve.get("sigma_px", [])
    if xs and r:
        lo, hi = min(xs), max(xs)
        pad = 0.1 * max(hi - lo, 0.1)
        keep = [i for i, x in enumerate(r) if lo - pad <= x <= hi + pad]
        r, s = [r[i] for i in keep], [s[i] for i in keep]
    return {"truth": {**truth, "sigma_curve": {"range_m": r, "sigma_px": s}}}
