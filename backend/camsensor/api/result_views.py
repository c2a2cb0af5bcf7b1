"""Slices of an analysis result document for the UI, so no view ships everything at once.

Pure functions of the stored document (plus the analysis' input snapshot, which maps
image names in the result to image ids in the store).
"""

from __future__ import annotations

import gzip
import json
import threading
from collections import OrderedDict

from ..store import NotFound, repo

CORNER_COLUMNS = ("id", "u_px", "v_px", "du_px", "dv_px", "range_m", "outlier")
# the smooth per-image field fitted to the residuals (core/systematic.py), sampled at each corner:
# result["systematic_field"] {du_px, dv_px}, served beside the residuals as field_du_px, field_dv_px
FIELD_COLUMNS = {"field_du_px": "du_px", "field_dv_px": "dv_px"}
_PLOT_KEYS = ("qq", "hist", "scatter")   # served by /groups/{index}; ~60 KB per group

_cache: "OrderedDict[tuple[str, int], dict]" = OrderedDict()
_cache_lock = threading.Lock()
_loading: "dict[tuple[str, int], threading.Lock]" = {}   # one parse per result at a time
_CACHE_SIZE = 8
# Views of the cached documents as gzip-compressed JSON, made once: the 30k-corner residuals
# took ~150 ms of server time to encode and compress on every page load. They go when their
# document leaves _cache.
_encoded: "dict[tuple[str, int], tuple[dict, dict[str, bytes]]]" = {}   # key -> (the document, {view: gzip})
ENCODE_LEVEL = 6


def load(conn, db_path, analysis_id: int) -> dict:
    """The result document with "image_id" on each image row; parsed once, then cached
    (results never change once written)."""
    key = (str(db_path), analysis_id)
    state = repo.analysis_state(conn, analysis_id)   # 404 for unknown ids, even when cached
    with _cache_lock:
        if key in _cache and state == "succeeded":
            _cache.move_to_end(key)
            return _cache[key]
        loading = _loading.setdefault(key, threading.Lock())
    # The page asks for several views of one result at once: parse it once, not once per request.
    with loading:
        with _cache_lock:
            if key in _cache and state == "succeeded":
                _cache.move_to_end(key)
                return _cache[key]
        try:
            return _parse(conn, analysis_id, key)
        finally:
            with _cache_lock:
                _loading.pop(key, None)


def _parse(conn, analysis_id: int, key) -> dict:
    doc = repo.get_result(conn, analysis_id)            # 409 with the reason if there is none
    ids = {img["name"]: img["image_id"] for img in repo.analysis_inputs(conn, analysis_id)["images"]}
    for row in doc.get("images", []):
        row["image_id"] = ids.get(row["name"])
    with _cache_lock:
        _cache[key] = doc
        _encoded.pop(key, None)
        while len(_cache) > _CACHE_SIZE:
            _encoded.pop(_cache.popitem(last=False)[0], None)
    return doc


def encoded(conn, db_path, analysis_id: int, view: str, make) -> bytes:
    """make(doc) as gzip-compressed JSON; kept while the document is cached (load() caches
    finished results only: any other is encoded anew each time)."""
    doc = load(conn, db_path, analysis_id)
    key = (str(db_path), analysis_id)
    with _cache_lock:
        of, views = _encoded.get(key, (None, {}))
        if of is doc and view in views:
            return views[view]
    packed = gzip.compress(dumps(make(doc)).encode(), ENCODE_LEVEL, mtime=0)
    with _cache_lock:
        if _cache.get(key) is doc:
            of, views = _encoded.get(key, (None, {}))
            if of is not doc:
                _encoded[key] = (doc, views := {})
            views[view] = packed
    return packed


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
    return {"image": images[index], **{c: [corners[c][k] for k in keep] for c in (*CORNER_COLUMNS, *FIELD_COLUMNS)
                                       if c in corners}}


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


def dumps(value) -> str:
    return json.dumps(value, separators=(",", ":"))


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
