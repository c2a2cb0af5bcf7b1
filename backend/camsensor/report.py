"""One self-contained HTML report of an analysis result document ("camsensor.analysis/1").

Tables, headings and every word of text are written here; the plots are the dashboard's own
figure builders (frontend/js/figures) drawn in the browser by its plots.js, so each figure is
written once. The file opens offline from file://: plotly.js (the dashboard's own bundle, camsensor/vendor.py)
and those ES modules are inlined. A module cannot be loaded from file:// (browsers treat it as a
cross-origin fetch), so each module becomes a data: URL in an import map, under a bare specifier
("@camsensor/figures/common.js") that its importers' relative imports are rewritten to. Bare
specifiers, because a relative one cannot be resolved against a data: URL.

All user text (title, image and session names, reasons, warnings) is HTML-escaped; the JSON of the
plot data additionally escapes <, > and & so nothing in it can close the <script> element, and the
figure builders escape labels for Plotly's own HTML-like text.
"""

from __future__ import annotations

import base64
import functools
import html
import json
import math
import re
from pathlib import Path

import numpy as np

from .core.export_formats import noise_formula
from .core.text_policy import one_line
from .core.range_model import RangeModel
from .settings import DEFAULT_FRONTEND_DIR

AXES = ("u", "v")
ENTRY_MODULE = "report.js"          # under frontend/js: draws every div[data-figure]
SPECIFIER_PREFIX = "@camsensor/"
GROUP_FIGURES = ("hist-u", "hist-v", "scatter", "qq")   # per range group, in page order
CORNER_COLUMNS = ("u_px", "v_px", "du_px", "dv_px", "outlier")   # what the residual field draws

SECTIONS = {             # id -> heading, in page order
    "verdict": "Verdict",
    "intrinsics": "Camera intrinsics",
    "images": "Images",
    "per-image-rms": "Per-image RMS",
    "residual-field": "Residual vector field",
    "groups": "Range groups",
    "range-model": "Noise versus range",
    "r-of-range": "R(range)",
    "trust": "Can I trust this R?",
    "warnings": "Warnings",
}


# ---------------------------------------------------------------- small helpers


def _e(text) -> str:
    """User text as one escaped line: control, bidi (U+202E ...) and line-separator characters
    removed (one_line), so a name from an older data dir cannot reorder or break what it shows."""
    return html.escape("" if text is None else one_line(text))


def _fmt(x, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    x = float(x)
    if not math.isfinite(x):
        return "–"
    return f"{x:.{digits}g}"


def _table(header: list[str], rows: list[list[str]], cls: str = "") -> str:
    """A table from already escaped cell strings."""
    head = "".join(f"<th>{h}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _script_json(obj) -> str:
    # JSON is valid JS; escaping <, > and & keeps "</script>" or "<img ...>" from ever appearing raw
    text = json.dumps(obj, separators=(",", ":"), default=_json_default)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"cannot serialise {type(o).__name__}")


def _group_axis_label(group: dict) -> str:
    return f"{group.get('label', '?')} ({group.get('source', '?')})"


# ---------------------------------------------------------------- HTML sections


def _image_size(result: dict) -> tuple[float, float]:
    size = result.get("sensor_model", {}).get("camera", {}).get("image_size_px")
    return (float(size[0]), float(size[1])) if size else (0.0, 0.0)


def _intrinsics_html(result: dict) -> str:
    sm = result.get("sensor_model", {})
    cam, calib = sm.get("camera", {}), sm.get("calibration", {})
    std = cam.get("std", {})
    per_corner = cam.get("std_per_corner") or std
    values = {n: cam.get(n) for n in ("fx", "fy", "cx", "cy")} | dict(cam.get("distortion", {}))
    rows = [[_e(n), _fmt(v, 8), "± " + _fmt(std.get(n), 3), "± " + _fmt(per_corner.get(n), 3)]
            for n, v in values.items()]
    w, h = _image_size(result)
    summary = (f"<p>Model <b>{_e(cam.get('model'))}</b>, image {w:.0f} x {h:.0f} px. "
               f"RMS reprojection error {_fmt(calib.get('rms_px'))} px; "
               f"sigma0 {_fmt(calib.get('sigma0_px'))} px (the noise the per-corner standard deviations are scaled "
               "by). The std is what holds on images the calibration was not fitted to: the per-corner std (mrcal's "
               "and OpenCV's, which takes corner errors as independent), or the image-clustered one where that is "
               "significantly larger.</p>")
    return summary + _table(["Parameter", "Value", "Std. dev.", "Per-corner std"], rows, "num")


def _images_html(result: dict) -> str:
    images = result.get("images", [])
    used = sum(1 for i in images if i.get("used"))
    rows = []
    for img in images:
        r = img.get("range_m")
        rows.append([_e(img.get("name")), _e(img.get("session")), "used" if img.get("used") else "rejected",
                     _fmt(img.get("rms_px")), _fmt(r * 100 if r is not None else None, 3),
                     _e(img.get("n_corners", "")), _e(img.get("n_outliers", "")), _e(img.get("detector") or ""),
                     _percent(img.get("systematic_fraction")), _e(img.get("reason") or "")])
    return (f"<p>{used} of {len(images)} images used, {len(images) - used} rejected.</p>"
            + _table(["Image", "Session", "Status", "RMS (px)", "Mean range (cm)", "Corners", "Outliers",
                      "Detector", "Systematic share", "Reason"], rows))


def _verdict(test: dict) -> str:
    if "skipped" in test:
        return "skipped: " + _e(test["skipped"])
    return '<span class="bad">rejected</span>' if test.get("reject") else "not rejected"


def _normality_html(group: dict) -> str:
    tests = group.get("tests", {})
    rows = []
    for axis in AXES:
        t = tests.get(axis, {})
        g = t.get("geary", {})
        rows.append([f"Geary ({axis})", f"U = {_fmt(g.get('U'))}, Z = {_fmt(g.get('Z'))}", _fmt(g.get("p")), _verdict(g)])
        s = t.get("shapiro", {})
        rows.append([f"Shapiro-Wilk ({axis})", f"W = {_fmt(s.get('W'))}", _fmt(s.get("p")), _verdict(s)])
        d = t.get("dagostino", {})
        rows.append([f"D'Agostino K² ({axis})", f"K² = {_fmt(d.get('K2'))}", _fmt(d.get("p")), _verdict(d)])
        a = t.get("anderson", {})
        rows.append([f"Anderson-Darling ({axis})", f"A² = {_fmt(a.get('A2'))} (5% crit. {_fmt(a.get('crit_5pct'))})",
                     _fmt(a.get("p")), _verdict(a)])
    bi = tests.get("bivariate", {})
    if "skipped" in bi:
        rows.append(["Bivariate", "", "", _verdict(bi)])
    else:
        ms, mk, hz = bi.get("mardia_skew", {}), bi.get("mardia_kurtosis", {}), bi.get("henze_zirkler", {})
        rows.append(["Mardia skewness (u, v)", f"b1 = {_fmt(ms.get('b1'))}", _fmt(ms.get("p")), _verdict(ms)])
        rows.append(["Mardia kurtosis (u, v)", f"b2 = {_fmt(mk.get('b2'))} (normal {_fmt(mk.get('expected'))})",
                     _fmt(mk.get("p")), _verdict(mk)])
        if hz:
            rows.append(["Henze-Zirkler (u, v)", f"HZ = {_fmt(hz.get('statistic'))}", _fmt(hz.get("p")), _verdict(hz)])
    alpha = tests.get("u", {}).get("alpha", 0.05)
    notes = "".join(f"<li>{axis}: {_e(tests.get(axis, {}).get('summary', ''))}</li>" for axis in AXES
                    if tests.get(axis, {}).get("summary"))
    if "pooling_excess_kurtosis" in group:
        notes += (f"<li>Excess kurtosis that pooling corners of different sigma alone would cause: "
                  f"{_fmt(group['pooling_excess_kurtosis'], 3)} (measured u {_fmt(tests.get('u', {}).get('excess_kurtosis'), 3)}, "
                  f"v {_fmt(tests.get('v', {}).get('excess_kurtosis'), 3)}).</li>")
    return (f"<p>Normality tests at alpha = {_fmt(alpha)}; Geary rejects when |Z| &gt; z<sub>alpha/2</sub>.</p>"
            + _table(["Test", "Statistic", "p", "Verdict"], rows) + (f"<ul>{notes}</ul>" if notes else ""))


def _matrix_html(R) -> str:
    rows = [[_fmt(x, 5) for x in row] for row in R]
    return '<table class="matrix">' + "".join(
        "<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows) + "</table>"


def _group_html(group: dict, index: int) -> str:
    rng = group.get("range_m")
    band = f"{rng[0] * 100:.0f}-{rng[1] * 100:.0f} cm" if rng else "untagged"
    su, sv = group.get("sigma_px", [None, None])
    head = (f"<h3>Group {_e(group.get('label'))} <small>(by {_e(group.get('source'))}, {band}, "
            f"mean range {_fmt(group.get('mean_range_m', 0) * 100, 3)} cm)</small></h3>"
            f"<p>n = {_e(group.get('n'))} corners, {_e(group.get('n_outliers', 0))} flagged as outliers; "
            f"mean = ({_fmt(group.get('mean_px', [0, 0])[0])}, {_fmt(group.get('mean_px', [0, 0])[1])}) px; "
            f"sigma_u = {_fmt(su)} px, sigma_v = {_fmt(sv)} px "
            f"(robust {', '.join(_fmt(x) for x in group.get('robust_sigma_px', []))}); "
            f"correlation {_fmt(group.get('correlation'), 3)}.</p>"
            f"<div class='row'><div><b>R (px²), eq. 9</b>{_matrix_html(group.get('R_px2', [[0, 0], [0, 0]]))}</div></div>")
    plots = "".join(_plot_div(name, index) for name in GROUP_FIGURES)
    return head + f"<div class='grid'>{plots}</div>" + _normality_html(group)


def _verdict_html(result: dict) -> str:
    """The verdict first: ok / caution / poor, its reasons and the one best next step."""
    trust = result.get("sensor_model", {}).get("trust") or result.get("trust")
    if not trust:
        return "<p>This result predates the verdict (re-run the analysis).</p>"
    level = trust["verdict"]
    css = {"ok": "good", "caution": "fair", "poor": "bad"}.get(level, "")
    reasons = "".join(f"<li>{_e(r)}</li>" for r in trust.get("reasons", []))
    return (f"<p class='verdict {css}'><b>{_e(level.upper())}</b></p><ul>{reasons}</ul>"
            f"<p><b>Next step:</b> {_e(trust.get('next_step', ''))}</p>")


def _form_words(rm: dict) -> str:
    fit = rm.get("fit") or {}
    if fit.get("forced"):
        return f"forced ({_e(fit.get('form_choice', ''))}); QAIC prefers {_e(fit.get('preferred_form', ''))}"
    return "chosen by QAIC" if fit.get("form_choice") == "QAIC" else "the file's form"


def _range_model_html(result: dict) -> str:
    rm = result.get("sensor_model", {}).get("range_model") or {}
    out = _plot_div("sigma-range")
    if rm:
        out += (f"<p>R(range) uses the <b>{_e(rm.get('form'))}</b> form ({_form_words(rm)}): "
                f"{_e(rm.get('formula', ''))}.</p>")
        ci = rm.get("ci95") or {}
        rows = [["a (px/m)", _fmt(rm.get("a_px_per_m")), _fmt(rm.get("a_stderr"), 3),
                 " – ".join(_fmt(x) for x in ci.get("a") or []) or "–"],
                ["b (px)", _fmt(rm.get("b_px")), _fmt(rm.get("b_stderr"), 3),
                 " – ".join(_fmt(x) for x in ci.get("b") or []) or "–"]]
        out += (f"<p>The paper's linear fit sigma = a · range + b, R² = {_fmt(rm.get('r2'), 3)}"
                + ("" if rm.get("form") == "linear" else ", reported beside the chosen form")
                + f"; fitted over the groups by {_e(result.get('fit_source', 'tag'))}.</p>"
                + _table(["Parameter", "Value", "Std. error", "95% interval"], rows, "num"))
        alts = rm.get("alternatives", [])
        # ranked by QAIC (chi2 / c-hat + 2k) since the image bootstrap; plain AIC before it
        key = "qaic" if any(a.get("qaic") is not None for a in alts) else "aic"
        if alts:
            mark = " <b>(forced)</b>" if (rm.get("fit") or {}).get("forced") else " <b>(chosen)</b>"
            out += f"<p>The forms compared (lower {key.upper()} fits better):</p>" + _table(
                ["Form", "Formula", key.upper()],
                [[_e(a.get("form")) + (mark if a.get("form") == rm.get("form") else ""),
                  _e(a.get("formula") or ("skipped: " + str(a.get("skipped", "")))), _fmt(a.get(key))]
                 for a in sorted(alts, key=lambda a: (a.get(key) is None, a.get(key) or 0.0))])
    return out


def _r_of_range_html(result: dict) -> str:
    sm = result.get("sensor_model", {})
    rm = sm.get("range_model")
    if not rm:
        return "<p>No range model was fitted (it needs groups at two or more ranges).</p>"
    lo, hi = rm.get("valid_range_m", [math.nan, math.nan])
    kind = sm.get("range_definition", "euclidean")
    out = (f"<p class='formula'>R(r) = diag(σ(r)², σ(r)²) &nbsp; (eq. 21), &nbsp; "
           f"{_e(noise_formula(rm))}, &nbsp; r = {_e(kind)} range in m, valid {_fmt(lo, 3)}–{_fmt(hi, 3)} m; "
           f"outside it σ is held at the edge value and never drops to 0.</p>")
    try:
        model = RangeModel.from_dict(rm)   # the model's own evaluation: clamp, floor, eq. 21
    except (KeyError, TypeError, ValueError):
        return out
    at = np.array(sorted({lo, (lo + hi) / 2, hi}))
    rows = [[f"{r * 100:.0f} cm", _fmt(s), _matrix_html(R)]
            for r, s, R in zip(at, model.sigma_px(at), model.R_px2(at).tolist())]
    return out + _table(["Range", "σ (px)", "R (px²)"], rows)


def _percent(x) -> str:
    if not (isinstance(x, (int, float)) and math.isfinite(x)):
        return "–"
    return f"{100 * x:.0f}%".replace("-0%", "0%")


def _trust_html(result: dict) -> str:
    """Systematic vs random, cross-validation by image, the intervals' method, projection uncertainty."""
    model = result.get("sensor_model", {})
    parts = []
    systematic = result.get("systematic") or {}
    if systematic.get("fraction") is not None:
        ru, rv = systematic.get("random_sigma_px") or (None, None)
        parts.append(
            f"<h3>Noise or model error?</h3><p>A smooth field per image (degree {_e(systematic.get('degree'))} "
            f"in board coordinates) explains <b>{_percent(systematic['fraction'])}</b> of the residual variance "
            f"beyond what it explains on pure noise (about 0% for a flat board and an adequate camera model; "
            f"a warning above {_percent(systematic.get('threshold'))}). Random-only sigma u / v: "
            f"{_fmt(ru)} / {_fmt(rv)} px.</p>" + (_plot_div("systematic") if "systematic" in trust_figures(result) else ""))
    groups = [g for g in model.get("groups", []) if g.get("noise_sigma_px") and "random_sigma_px" in g]
    if groups:   # results older than the trust checks have no random-only sigma
        rows = [[_e(g.get("label")), _e(g.get("source")), _fmt(sum(g["noise_sigma_px"]) / 2),
                 _interval(g.get("noise_sigma_pooled_ci95_px")),
                 _fmt(sum(g["random_sigma_px"]) / 2) if g.get("random_sigma_px") else "–",
                 _percent(g.get("systematic_fraction"))] for g in groups]
        parts.append(_table(["Group", "Source", "Noise sigma (px)", "95% interval (image bootstrap)",
                             "Random-only sigma (px)", "Systematic share"], rows, "num"))
    parts.append(_model_error_html(model.get("model_error") or {}))
    validation = model.get("validation") or {}
    if validation.get("coverage95") is not None:
        rows = [[_e(g.get("label")), _e(g.get("source")), _e(g.get("n")), _percent(g.get("coverage95")),
                 _percent(g.get("coverage95_expected")), _fmt(g.get("mean_nis"), 3), _fmt(g.get("mean_nis_expected"), 3),
                 _fmt((g.get("images") or {}).get("smooth_chi2_ratio"), 3)] for g in validation.get("groups", [])]
        images = validation.get("images") or {}
        parts.append(
            f"<h3>Does R(range) predict images it never saw?</h3><p>{_e(validation.get('k'))}-fold cross-validation "
            f"by image: <b>{_percent(validation['coverage95'])}</b> of held-out corners fall inside their predicted "
            f"95% ellipse (expected {_percent(validation.get('coverage95_expected'))} with the fold calibration's own "
            f"error, band {_interval(validation.get('coverage95_band'))}), mean normalised squared residual "
            f"<b>{_fmt(validation.get('mean_nis'), 3)}</b> (expected {_fmt(validation.get('mean_nis_expected'), 3)}). "
            f"Per held-out image, chi2 over its degrees of freedom <b>{_fmt(images.get('chi2_ratio'), 3)}</b> and of "
            f"its smooth part <b>{_fmt(images.get('smooth_chi2_ratio'), 3)}</b> (1 if R is right and the errors of one "
            "image are independent; the smooth part rises when they are correlated within the image).</p>"
            + (_plot_div("coverage") if "coverage" in trust_figures(result) else "")
            + _table(["Group", "Source", "Corners", "Coverage of 95%", "Expected", "Mean NIS", "Expected",
                      "Smooth chi2 / dof"], rows, "num"))
        precision = model.get("camera", {}).get("precision") or {}
        if precision:
            rows = [[_e(name), _fmt(p.get("std_per_corner")), _fmt(p.get("std_image_clustered")), _fmt(p.get("std")),
                     _fmt(p.get("fold_spread")),
                     _fmt(p["fold_spread"] / p["std"], 3) if p.get("fold_spread") is not None and p.get("std") else "–"]
                    for name, p in precision.items()]
            parts.append("<p>Are the standard deviations honest? The per-corner std, the image-clustered one, the "
                         "std told (the larger where significantly so), and the spread of the fold calibrations "
                         "(grouped jackknife, ~k - 1 degrees of freedom) over the std told: about 1 when it holds.</p>"
                         + _table(["Parameter", "Per-corner std", "Image-clustered std", "Std told",
                                   "Spread over folds", "Spread / told"], rows, "num"))
    elif validation.get("skipped"):
        parts.append(f"<p>Cross-validation skipped: {_e(validation['skipped'])}.</p>")
    rm = model.get("range_model") or {}
    if rm.get("ci95_method"):
        fit = rm.get("fit") or {}
        parts.append(f"<h3>Intervals</h3><p>{_e(rm['ci95_method'])}. Form choice: {_e(fit.get('criterion', ''))}.</p>")
    parts.append(_projection_html(result.get("projection_uncertainty") or {}))
    if "projection-uncertainty" in trust_figures(result):
        parts.append(_plot_div("projection-uncertainty"))
    return "".join(parts) or "<p>Not computed for this result (re-run the analysis).</p>"


def _model_error_html(parts: dict) -> str:
    shares = parts.get("shares")
    if not shares:
        return ""
    names = {"image_field": "lens-model field (shared by all images, in image coordinates): stays in use",
             "board_field": "the target's shape (in board coordinates): absent in use",
             "square_colour": "square colours (a detector's colour bias): absent in use",
             "per_image": "each image's own smooth field", "noise": "noise"}
    rows = [[_e(names[k]), _percent(v)] for k, v in shares.items() if k in names]
    offset = parts.get("colour_offset_px") or [None, None]
    return ("<h3>Model error in parts</h3><p>Shares of the residual variance (each beyond what as many fitted "
            f"columns explain on pure noise). The target's parts inflate R for use by "
            f"<b>{_fmt(parts.get('r_inflation_from_target'), 3)}x</b> in sigma; the colour classes sit "
            f"({_fmt(offset[0], 3)}, {_fmt(offset[1], 3)}) px apart.</p>" + _table(["Part", "Share"], rows, "num"))


def trust_figures(result: dict) -> list[str]:
    """The trust figures report.js draws for this result (each one only where its data is)."""
    out = []
    if (result.get("systematic") or {}).get("fraction") is not None and any(
            isinstance(r.get("systematic_fraction"), (int, float)) for r in result.get("images", [])):
        out.append("systematic")
    validation = result.get("sensor_model", {}).get("validation") or {}
    if validation.get("coverage95") is not None and validation.get("groups"):
        out.append("coverage")
    pu = result.get("projection_uncertainty") or {}
    if pu.get("median_px") is not None and pu.get("sigma_px") and pu.get("u_px") and pu.get("v_px"):
        out.append("projection-uncertainty")
    return out


def _interval(pair) -> str:
    return f"{_fmt(pair[0])} – {_fmt(pair[1])}" if pair else "–"


def _projection_html(pu: dict) -> str:
    """The projection-uncertainty map as a shaded table (rows: v, columns: u), one per first range."""
    if pu.get("median_px") is None:
        return ""
    inf = pu.get("at_infinity") or {}
    per_range = ", ".join(f"{_fmt(p['median_px'], 3)} px at {_fmt(p['range_m'], 3)} m" for p in pu.get("per_range", []))
    head = (f"<h3>How well is the camera known?</h3><p>The calibration's own error of where a point lands, as mrcal "
            f"defines it (the point fixed in the calibration's reference frame; the covariance of the intrinsics and "
            f"the board poses propagated; 1 sigma, worst direction): median {per_range or _fmt(pu['median_px'], 3)}"
            + (f", {_fmt(inf.get('median_px'), 3)} px at infinity" if inf.get("median_px") is not None else "")
            + f"; max {_fmt(pu['max_px'], 3)} px. It is one error shared by every frame (a bias of the map), not "
              "independent noise per measurement: it does not belong in R (the cross-validation's held-out images "
              "already see what is left of it after their own pose fit).</p>")
    maps, u, v = pu.get("sigma_px") or [], pu.get("u_px") or [], pu.get("v_px") or []
    if not (maps and u and v):
        return head
    grid = maps[0]
    values = [x for row in grid for x in row if x is not None]
    lo, hi = (min(values), max(values)) if values else (0.0, 1.0)
    span = (hi - lo) or 1.0   # shade from the map's smallest to its largest value
    cells = []
    for vj, row in zip(v, grid):
        tds = "".join(
            f'<td style="background:rgba(176,0,0,{0.1 + 0.75 * (x - lo) / span:.2f})" title="{_fmt(x, 3)} px">{_fmt(x, 2)}</td>'
            if x is not None else "<td>–</td>" for x in row)
        cells.append(f"<tr><th>{_fmt(vj, 4)}</th>{tds}</tr>")
    header = "<tr><th>v \\ u (px)</th>" + "".join(f"<th>{_fmt(x, 4)}</th>" for x in u) + "</tr>"
    return head + f'<table class="num heat"><thead>{header}</thead><tbody>{"".join(cells)}</tbody></table>'


def _warnings_html(result: dict) -> str:
    warnings = list(result.get("warnings", []))
    if not warnings:
        return "<p>None.</p>"
    return "<ul>" + "".join(f"<li>{_e(w)}</li>" for w in warnings) + "</ul>"


def _plot_div(figure: str, group: int | None = None) -> str:
    """The placeholder report.js draws `figure` into (one of its FIGURES; group: index into groups)."""
    if group is None:
        return f'<div class="plot plot-{figure}" id="fig-{figure}" data-figure="{figure}"></div>'
    return (f'<div class="plot plot-{figure}" id="fig-{figure}-{group}" data-figure="{figure}" '
            f'data-group="{group}"></div>')


def plot_views(result: dict) -> dict:
    """The slices of the result the figure builders take, shaped as the API serves them to the
    dashboard (api/result_slices.py: groups with their index, the range plot with the range model)."""
    corners = result.get("corners", {})
    return {
        "images": result.get("images", []),
        "corners": {c: corners.get(c, []) for c in CORNER_COLUMNS},
        "groups": [dict(g, index=i) for i, g in enumerate(result.get("groups", []))],
        "range_plot": {**result.get("range_plot", {}),
                       "range_model": result.get("sensor_model", {}).get("range_model") or {}},
        # the trust figures (report.js draws each one only where trust_figures placed its div)
        "validation": result.get("sensor_model", {}).get("validation"),
        "systematic": result.get("systematic"),
        "projection_uncertainty": result.get("projection_uncertainty"),
        "fit_source": result.get("fit_source"),
        "image_size_px": (result.get("sensor_model", {}).get("camera") or {}).get("image_size_px"),
    }


# A static import or re-export of a relative module: `import {a} from "./x.js"`, `export {a} from
# "../y.js"`, `import "./z.js"` (group 2 is the specifier).
_RELATIVE_IMPORT = re.compile(r"""(\b(?:import|export)\b[^;"'`()]*?\bfrom\s*|\bimport\s*)(["'])(\.\.?/[^"']+)\2""")


def module_sources(js_dir: Path, entry: str = ENTRY_MODULE) -> dict[str, str]:
    """Bare specifier -> source of `entry` and every module it imports (transitively) under js_dir,
    with each relative import rewritten to the imported module's bare specifier."""
    root = js_dir.resolve()
    out: dict[str, str] = {}
    todo = [root / entry]
    while todo:
        path = todo.pop()
        spec = SPECIFIER_PREFIX + path.relative_to(root).as_posix()
        if spec in out:
            continue

        def rewrite(m: re.Match, here: Path = path) -> str:
            target = (here.parent / m.group(3)).resolve()
            if not target.is_relative_to(root) or not target.is_file():
                raise FileNotFoundError(f"{here.name} imports {m.group(3)}, not a module under {root}")
            todo.append(target)
            return f"{m.group(1)}{m.group(2)}{SPECIFIER_PREFIX}{target.relative_to(root).as_posix()}{m.group(2)}"

        # sourceURL: stack traces and devtools name the module, not its whole data: URL
        out[spec] = (_RELATIVE_IMPORT.sub(rewrite, path.read_text(encoding="utf-8"))
                     + f"\n//# sourceURL={spec}\n")
    return out


def import_map(sources: dict[str, str]) -> dict:
    """{"imports": {specifier: data: URL}}: base64, so the source needs no escaping in the page."""
    return {"imports": {spec: "data:text/javascript;base64," + base64.b64encode(src.encode()).decode("ascii")
                        for spec, src in sorted(sources.items())}}


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;max-width:1200px;
color:#222;padding:0 1em}
table{border-collapse:collapse;margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:3px 8px;font-size:.9em}
th{background:#f3f3f3}table.num td:nth-child(n+2){text-align:right;font-variant-numeric:tabular-nums}
table.matrix td{border:none;border-left:1px solid #888;border-right:1px solid #888;text-align:right}
.grid{display:grid;grid-template-columns:1fr 1fr;gap:8px}.plot{height:380px;min-width:0}
.plot-field{height:640px}.plot-sigma-range{height:440px}.plot-per-image{height:440px}
.bad{color:#b00;font-weight:bold}.formula{font-size:1.1em;background:#f7f7f7;padding:.6em}
small{color:#666;font-weight:normal}section{margin-bottom:2em}
table.heat td{font-size:.7em;padding:2px 3px}
.verdict{font-size:1.4em;padding:.3em .6em;display:inline-block;border-radius:4px}
.verdict.good{background:#dcfce7;color:#166534}.verdict.fair{background:#fef3c7;color:#92400e}
.verdict.bad{background:#fee2e2}
"""


@functools.cache
def _read_text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _plotly_js(frontend_dir: Path) -> str:
    """The dashboard's plotly.js (camsensor/vendor.py: the 1.2 MB slim bundle when setup.sh
    built it, else the plotly wheel's full 4.8 MB one), read from disk once per process."""
    from .vendor import plotly_bundle

    return _read_text(plotly_bundle(frontend_dir).path)


def render_report_html(result_doc: dict, title: str, frontend_dir: Path | None = None) -> str:
    """The whole report as one HTML string, self-contained (plotly.js and the figure modules
    inlined, no network needed). frontend_dir: where frontend/js is (the source checkout's)."""
    body = {
        "verdict": _verdict_html(result_doc),
        "intrinsics": _intrinsics_html(result_doc),
        "images": _images_html(result_doc),
        "per-image-rms": _plot_div("per-image"),
        "residual-field": _plot_div("field"),
        "groups": "".join(_group_html(g, i) for i, g in enumerate(result_doc.get("groups", [])))
        or "<p>No groups.</p>",
        "range-model": _range_model_html(result_doc),
        "r-of-range": _r_of_range_html(result_doc),
        "trust": _trust_html(result_doc),
        "warnings": _warnings_html(result_doc),
    }
    sections = "".join(f'<section id="{key}"><h2>{SECTIONS[key]}</h2>{content}</section>'
                       for key, content in body.items())
    prov = result_doc.get("sensor_model", {}).get("provenance", {})
    meta = (f"<p><small>camsensor {_e(prov.get('software_version', ''))}, created "
            f"{_e(prov.get('created_utc', ''))}; schema {_e(result_doc.get('schema', ''))}.</small></p>")
    frontend_dir = Path(frontend_dir or DEFAULT_FRONTEND_DIR)
    js_dir = frontend_dir / "js"
    try:
        modules = import_map(module_sources(js_dir))
    except FileNotFoundError as e:
        # an installed wheel ships no frontend: the tables still make a useful report
        modules = None
        meta += f"<p class='bad'>The plots are missing: the dashboard's figure modules were not found ({_e(e)}).</p>"
    scripts = "" if modules is None else (
        f'<script type="application/json" id="report-data">{_script_json(plot_views(result_doc))}</script>'
        f'<script type="importmap">{_script_json(modules)}</script>'
        f'<script type="module">import "{SPECIFIER_PREFIX}{ENTRY_MODULE}";</script>')
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{_e(title)}</title><style>{_CSS}</style>"
        f"<script>{_plotly_js(frontend_dir)}</script></head><body>"
        f"<h1>{_e(title)}</h1>{meta}{sections}{scripts}</body></html>\n"
    )
