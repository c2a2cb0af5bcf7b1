"""One self-contained HTML report of an analysis result document ("camsensor.analysis/1").

The file opens offline: plotly.js (from the installed plotly package) is inlined once and every
figure is a plain figure dict handed to Plotly.newPlot. The figure builders below are small pure
functions of the result document, so tests can check them without a browser.

All user text (title, image and session names, reasons, warnings) is HTML-escaped; figure JSON
additionally escapes <, > and & so nothing in it can close the <script> element.
"""

from __future__ import annotations

import functools
import html
import json
import math

import numpy as np

from .core.export_formats import noise_formula

AXES = ("u", "v")
MAX_ARROWS = 8000        # the residual field is thinned beyond this many corners (SVG drawing speed)
# SVG traces only: a report holds a dozen scatter plots, and browsers keep ~16 WebGL contexts,
# dropping the oldest, so scattergl plots would go blank as the page loads.
SCATTER = "scatter"
ELLIPSE_K = 2.0          # the u-v scatter shows the 2-sigma (Mahalanobis distance 2) ellipse

SECTIONS = {             # id -> heading, in page order
    "intrinsics": "Camera intrinsics",
    "images": "Images",
    "per-image-rms": "Per-image RMS",
    "residual-field": "Residual vector field",
    "groups": "Range groups",
    "range-model": "Noise versus range",
    "r-of-range": "R(range)",
    "warnings": "Warnings",
}

_PLOT_CONFIG = {"displaylogo": False, "responsive": True}


# ---------------------------------------------------------------- small helpers


def _e(text) -> str:
    return html.escape("" if text is None else str(text))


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


# ---------------------------------------------------------------- figure builders (pure)


def fig_image_rms(result: dict) -> dict:
    """Bar chart of the RMS reprojection error of every used image, one colour per session."""
    used = [img for img in result.get("images", []) if img.get("used")]
    sessions = list(dict.fromkeys(img.get("session") for img in used))
    traces = []
    for s in sessions:
        rows = [img for img in used if img.get("session") == s]
        traces.append({"type": "bar", "name": _e(s), "x": [_e(img["name"]) for img in rows],
                       "y": [img.get("rms_px") for img in rows]})
    return {"data": traces, "layout": {"title": {"text": "RMS reprojection error per image"},
                                       "xaxis": {"title": {"text": "image"}, "type": "category"},
                                       "yaxis": {"title": {"text": "RMS (px)"}}, "barmode": "group"}}


def residual_segments(u, v, du, dv, scale: float) -> tuple[list, list]:
    """Line segments corner -> corner + scale * residual, separated by None (plotly line gaps)."""
    u, v, du, dv = (np.asarray(a, dtype=float) for a in (u, v, du, dv))
    xs = np.full(3 * u.size, np.nan)
    ys = np.full(3 * u.size, np.nan)
    xs[0::3], xs[1::3] = u, u + scale * du
    ys[0::3], ys[1::3] = v, v + scale * dv
    to_list = lambda a: [None if math.isnan(x) else round(float(x), 3) for x in a]  # noqa: E731
    return to_list(xs), to_list(ys)


def arrow_scale(du, dv, image_width_px: float) -> float:
    """Magnification that makes the median residual arrow 1.5% of the image width."""
    mag = np.hypot(np.asarray(du, float), np.asarray(dv, float))
    median = float(np.median(mag)) if mag.size else 0.0
    if median <= 0:
        return 1.0
    raw = 0.015 * image_width_px / median
    decade = 10.0 ** math.floor(math.log10(raw))
    return max(m for m in (1, 2, 5) if m * decade <= raw * (1 + 1e-12)) * decade  # 1-2-5 reads well


def fig_residual_field(result: dict, max_arrows: int = MAX_ARROWS) -> dict:
    """Residual vectors over the whole imager (quiver from line segments), outliers in red."""
    c = result.get("corners", {})
    n = len(c.get("u_px", []))
    w, h = _image_size(result)
    step = max(1, math.ceil(n / max_arrows))
    idx = np.arange(0, n, step)
    pick = lambda key: np.asarray(c.get(key, []), dtype=float)[idx] if n else np.zeros(0)  # noqa: E731
    u, v, du, dv = pick("u_px"), pick("v_px"), pick("du_px"), pick("dv_px")
    outlier = np.asarray(c.get("outlier", [False] * n), dtype=bool)[idx] if n else np.zeros(0, bool)
    scale = arrow_scale(du, dv, w or 1.0)
    traces = []
    for name, mask, colour in (("inliers", ~outlier, "#1f77b4"), ("outliers", outlier, "#d62728")):
        xs, ys = residual_segments(u[mask], v[mask], du[mask], dv[mask], scale)
        traces.append({"type": SCATTER, "mode": "lines", "name": f"{name} ({int(mask.sum())})",
                       "x": xs, "y": ys, "line": {"width": 1, "color": colour}, "hoverinfo": "skip"})
        traces.append({"type": SCATTER, "mode": "markers", "showlegend": False,
                       "x": np.round(u[mask], 2).tolist(), "y": np.round(v[mask], 2).tolist(),
                       "marker": {"size": 2, "color": colour}, "name": name})
    thinned = f", every {step}th corner" if step > 1 else ""
    return {"data": traces,
            "layout": {"title": {"text": f"Residuals over the imager (arrows x{scale:g}{thinned})"},
                       "xaxis": {"title": {"text": "u (px)"}, "range": [0, w], "constrain": "domain"},
                       "yaxis": {"title": {"text": "v (px)"}, "range": [h, 0], "scaleanchor": "x"},
                       "height": 600},
            "meta": {"scale": scale, "step": step}}


def gaussian_curve(mean: float, sigma: float, n: int, bin_width: float, k: float = 4.0,
                   points: int = 121) -> tuple[list, list]:
    """N(mean, sigma) scaled to a histogram of n values in bins of bin_width (expected counts)."""
    if not (sigma > 0 and bin_width > 0):
        return [], []
    x = np.linspace(mean - k * sigma, mean + k * sigma, points)
    y = n * bin_width * np.exp(-0.5 * ((x - mean) / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi))
    return x.tolist(), y.tolist()


def fig_histogram(group: dict, axis: str) -> dict:
    """Histogram of one axis' residuals with the fitted Gaussian (paper Fig. 6)."""
    i = AXES.index(axis)
    hist = group.get("hist", {}).get(axis, {})
    edges = np.asarray(hist.get("edges", []), dtype=float)
    counts = hist.get("counts", [])
    mean = float(hist.get("mean", group.get("mean_px", [0.0, 0.0])[i]))
    sigma = float(hist.get("sigma", group.get("sigma_px", [0.0, 0.0])[i]))
    data = []
    if edges.size >= 2:
        centres = ((edges[:-1] + edges[1:]) / 2).tolist()
        width = float(np.mean(np.diff(edges)))
        data.append({"type": "bar", "name": "residuals", "x": centres, "y": counts,
                     "width": np.diff(edges).tolist(), "marker": {"color": "#9ecae1"}})
        gx, gy = gaussian_curve(mean, sigma, int(np.sum(counts)), width)
        data.append({"type": "scatter", "mode": "lines", "name": f"N({mean:.3g}, {sigma:.3g}²)",
                     "x": gx, "y": gy, "line": {"color": "#d62728"}})
    return {"data": data, "layout": {
        "title": {"text": f"{_e(_group_axis_label(group))}: {axis} residuals"},
        "xaxis": {"title": {"text": f"{axis} residual (px)"}}, "yaxis": {"title": {"text": "count"}},
        "bargap": 0, "showlegend": True}}


def covariance_ellipse(mean, R, k: float = ELLIPSE_K, points: int = 73) -> tuple[list, list]:
    """The k-sigma ellipse of N(mean, R): points at Mahalanobis distance k from the mean."""
    R = np.asarray(R, dtype=float)
    vals, vecs = np.linalg.eigh(R)
    t = np.linspace(0, 2 * math.pi, points)
    circle = np.stack([np.cos(t), np.sin(t)])
    pts = np.asarray(mean, float)[:, None] + k * vecs @ (np.sqrt(np.clip(vals, 0, None))[:, None] * circle)
    return pts[0].tolist(), pts[1].tolist()


def group_residuals(result: dict, group: dict) -> tuple[np.ndarray, np.ndarray]:
    """(du, dv) of the corners in a group: a tag group is its session's corners, a measured group
    its range bin ([lo, hi), the farthest bin closed), as core/groups.py forms them."""
    c = result.get("corners", {})
    du, dv = np.asarray(c.get("du_px", []), float), np.asarray(c.get("dv_px", []), float)
    if du.size == 0:
        return du, dv
    if group.get("source") == "tag":
        sessions = [img.get("session") for img in result.get("images", [])]
        mask = np.array([sessions[i] == group.get("label") for i in c.get("image", [])], dtype=bool)
    else:
        lo, hi = group["range_m"]
        r = np.asarray(c.get("range_m", []), float)
        farthest = max(g["range_m"][1] for g in result.get("groups", [])
                       if g.get("source") == "measured" and g.get("range_m"))
        mask = (r >= lo) & ((r <= hi) if hi >= farthest else (r < hi))
    return du[mask], dv[mask]


def fig_scatter(result: dict, group: dict, max_points: int = 2000) -> dict:
    """u-v scatter of a group's residuals with its 2-sigma covariance ellipse (paper Fig. 7)."""
    if "scatter" in group:  # the producer's thinned scatter
        du, dv = np.asarray(group["scatter"]["du_px"], float), np.asarray(group["scatter"]["dv_px"], float)
    else:
        du, dv = group_residuals(result, group)
        step = max(1, math.ceil(du.size / max_points))
        du, dv = du[::step], dv[::step]
    ex, ey = covariance_ellipse(group.get("mean_px", [0.0, 0.0]), group.get("R_px2", [[0, 0], [0, 0]]))
    return {"data": [
        {"type": SCATTER, "mode": "markers", "name": f"residuals ({du.size} shown)",
         "x": np.round(du, 4).tolist(), "y": np.round(dv, 4).tolist(),
         "marker": {"size": 3, "opacity": 0.5, "color": "#1f77b4"}},
        {"type": "scatter", "mode": "lines", "name": f"{ELLIPSE_K:g}-sigma ellipse of R", "x": ex, "y": ey,
         "line": {"color": "#d62728", "width": 2}},
    ], "layout": {"title": {"text": f"{_e(_group_axis_label(group))}: u-v residuals"},
                  "xaxis": {"title": {"text": "u residual (px)"}},
                  "yaxis": {"title": {"text": "v residual (px)"}, "scaleanchor": "x"}}}


def fig_qq(group: dict) -> dict:
    """Normal Q-Q plot of the standardized u and v residuals against the y = x line (paper Fig. 8)."""
    data, lim = [], 1.0
    for axis, colour in zip(AXES, ("#1f77b4", "#ff7f0e")):
        qq = group.get("qq", {}).get(axis, {})
        th, sa = qq.get("theoretical", []), qq.get("sample", [])
        lim = max([lim, *(abs(x) for x in th), *(abs(x) for x in sa)])
        data.append({"type": "scatter", "mode": "markers", "name": axis, "x": th, "y": sa,
                     "marker": {"size": 4, "color": colour}})
    data.append({"type": "scatter", "mode": "lines", "name": "normal", "x": [-lim, lim], "y": [-lim, lim],
                 "line": {"color": "#444", "dash": "dash"}})
    return {"data": data, "layout": {"title": {"text": f"{_e(_group_axis_label(group))}: normal Q-Q"},
                                     "xaxis": {"title": {"text": "theoretical quantile"}},
                                     "yaxis": {"title": {"text": "standardized residual"}}}}


def alternative_curve(alt: dict, range_m: list) -> list | None:
    """sigma(r) of an alternative fit on the grid range_m (None when it was skipped or unknown)."""
    from .core.range_model import RangeModel  # the producer's own evaluation, so the curves agree

    if "skipped" in alt or not alt.get("params") or not range_m:
        return None
    try:
        model = RangeModel.from_params(alt["form"], alt["params"], (min(range_m), max(range_m)))
    except (ValueError, KeyError):
        return None
    return np.asarray(model.sigma_px(np.asarray(range_m, float))).tolist()


def fig_range_model(result: dict) -> dict:
    """sigma vs range: group points with 95% error bars, the fitted line and its 95% band (Fig. 10)."""
    rp = result.get("range_plot", {})
    data = []
    line = rp.get("line", {})
    if line.get("range_m"):
        if line.get("lo") and line.get("hi"):
            data.append({"type": "scatter", "mode": "lines", "x": line["range_m"], "y": line["hi"],
                         "line": {"width": 0}, "showlegend": False, "hoverinfo": "skip"})
            data.append({"type": "scatter", "mode": "lines", "x": line["range_m"], "y": line["lo"],
                         "fill": "tonexty", "fillcolor": "rgba(214,39,40,0.15)", "line": {"width": 0},
                         "name": "95% band of the fit"})
        data.append({"type": "scatter", "mode": "lines", "x": line["range_m"], "y": line["sigma_px"],
                     "name": f"fit: {_e(noise_formula(result.get('sensor_model', {}).get('range_model')))}",
                     "line": {"color": "#d62728"}})
    chosen = rp.get("form", (result.get("sensor_model", {}).get("range_model") or {}).get("form"))
    for alt in rp.get("alternatives", []):
        curve = alternative_curve(alt, line.get("range_m", []))
        if curve and alt.get("form") != chosen:
            data.append({"type": "scatter", "mode": "lines", "x": line["range_m"], "y": curve,
                         "name": _e(f"{alt.get('form')} (AIC {_fmt(alt.get('aic'))})"),
                         "line": {"dash": "dot", "width": 1}})
    points = rp.get("points", [])
    for source, symbol in (("tag", "circle"), ("measured", "diamond")):
        pts = [p for p in points if p.get("source") == source]
        if not pts:
            continue
        data.append({
            "type": "scatter", "mode": "markers", "name": f"groups by {source}",
            "x": [p["range_m"] for p in pts], "y": [p["sigma_px"] for p in pts],
            "text": [_e(p.get("label")) for p in pts],
            "error_y": {"type": "data", "symmetric": False,
                        "array": [p["sigma_hi"] - p["sigma_px"] for p in pts],
                        "arrayminus": [p["sigma_px"] - p["sigma_lo"] for p in pts]},
            "marker": {"size": 9, "symbol": symbol}})
    return {"data": data, "layout": {"title": {"text": "Pixel noise sigma versus range"},
                                     "xaxis": {"title": {"text": "range (m)"}},
                                     "yaxis": {"title": {"text": "sigma (px)"}, "rangemode": "tozero"}}}


# ---------------------------------------------------------------- HTML sections


def _image_size(result: dict) -> tuple[float, float]:
    size = result.get("sensor_model", {}).get("camera", {}).get("image_size_px")
    return (float(size[0]), float(size[1])) if size else (0.0, 0.0)


def _intrinsics_html(result: dict) -> str:
    sm = result.get("sensor_model", {})
    cam, calib = sm.get("camera", {}), sm.get("calibration", {})
    std = cam.get("std", {})
    values = {n: cam.get(n) for n in ("fx", "fy", "cx", "cy")} | dict(cam.get("distortion", {}))
    rows = [[_e(n), _fmt(v, 8), "± " + _fmt(std.get(n), 3)] for n, v in values.items()]
    w, h = _image_size(result)
    summary = (f"<p>Model <b>{_e(cam.get('model'))}</b>, image {w:.0f} x {h:.0f} px. "
               f"RMS reprojection error {_fmt(calib.get('rms_px'))} px; "
               f"sigma0 {_fmt(calib.get('sigma0_px'))} px (the noise the standard deviations are scaled by).</p>")
    return summary + _table(["Parameter", "Value", "Std. dev."], rows, "num")


def _images_html(result: dict) -> str:
    images = result.get("images", [])
    used = sum(1 for i in images if i.get("used"))
    rows = []
    for img in images:
        r = img.get("range_m")
        rows.append([_e(img.get("name")), _e(img.get("session")), "used" if img.get("used") else "rejected",
                     _fmt(img.get("rms_px")), _fmt(r * 100 if r is not None else None, 3),
                     _e(img.get("n_corners", "")), _e(img.get("n_outliers", "")), _e(img.get("detector") or ""),
                     _e(img.get("reason") or "")])
    return (f"<p>{used} of {len(images)} images used, {len(images) - used} rejected.</p>"
            + _table(["Image", "Session", "Status", "RMS (px)", "Mean range (cm)", "Corners", "Outliers",
                      "Detector", "Reason"], rows))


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


def _group_html(result: dict, group: dict, figures: list[dict]) -> str:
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
    plots = "".join(_figure_div(figures, f) for f in (fig_histogram(group, "u"), fig_histogram(group, "v"),
                                                       fig_scatter(result, group), fig_qq(group)))
    return head + f"<div class='grid'>{plots}</div>" + _normality_html(group)


def _range_model_html(result: dict, figures: list[dict]) -> str:
    rm = result.get("sensor_model", {}).get("range_model") or {}
    out = _figure_div(figures, fig_range_model(result))
    if rm:
        ci = rm.get("ci95") or {}
        rows = [["a (px/m)", _fmt(rm.get("a_px_per_m")), _fmt(rm.get("a_stderr"), 3),
                 " – ".join(_fmt(x) for x in ci.get("a") or []) or "–"],
                ["b (px)", _fmt(rm.get("b_px")), _fmt(rm.get("b_stderr"), 3),
                 " – ".join(_fmt(x) for x in ci.get("b") or []) or "–"]]
        out += (f"<p>Linear fit sigma = a · range + b (the paper's form), R² = {_fmt(rm.get('r2'), 3)}; "
                f"fitted over the groups by {_e(result.get('fit_source', 'tag'))}.</p>"
                + _table(["Parameter", "Value", "Std. error", "95% interval"], rows, "num"))
        alts = rm.get("alternatives", [])
        if alts:
            out += "<p>Alternative forms (lower AIC fits better):</p>" + _table(
                ["Form", "Formula", "AIC"],
                [[_e(a.get("form")) + (" <b>(chosen)</b>" if a.get("form") == rm.get("form") else ""),
                  _e(a.get("formula") or ("skipped: " + str(a.get("skipped", "")))), _fmt(a.get("aic"))]
                 for a in alts])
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
    line = result.get("range_plot", {}).get("line", {})
    if line.get("range_m"):
        rows = []
        for r in sorted({lo, (lo + hi) / 2, hi}):
            s = float(np.interp(r, line["range_m"], line["sigma_px"]))
            rows.append([f"{r * 100:.0f} cm", _fmt(s), _matrix_html([[s * s, 0.0], [0.0, s * s]])])
        out += _table(["Range", "σ (px)", "R (px²)"], rows)
    return out


def _warnings_html(result: dict) -> str:
    warnings = list(result.get("warnings", []))
    if not warnings:
        return "<p>None.</p>"
    return "<ul>" + "".join(f"<li>{_e(w)}</li>" for w in warnings) + "</ul>"


def _figure_div(figures: list[dict], fig: dict) -> str:
    """Register a figure and return its placeholder div (the scripts come at the end of the page)."""
    figures.append(fig)
    return f'<div class="plot" id="fig{len(figures) - 1}"></div>'


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;max-width:1200px;
color:#222;padding:0 1em}
table{border-collapse:collapse;margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:3px 8px;font-size:.9em}
th{background:#f3f3f3}table.num td:nth-child(n+2){text-align:right;font-variant-numeric:tabular-nums}
table.matrix td{border:none;border-left:1px solid #888;border-right:1px solid #888;text-align:right}
.grid{display:grid;grid-template-columns:1fr 1fr;gap:8px}.plot{min-height:380px}
.bad{color:#b00;font-weight:bold}.formula{font-size:1.1em;background:#f7f7f7;padding:.6em}
small{color:#666;font-weight:normal}section{margin-bottom:2em}
"""


@functools.cache
def _plotly_js() -> str:
    """The installed plotly.js (~4.8 MB), read from disk once per process."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def render_report_html(result_doc: dict, title: str) -> str:
    """The whole report as one HTML string, self-contained (plotly.js inlined, no network needed)."""
    figures: list[dict] = []
    body = {
        "intrinsics": _intrinsics_html(result_doc),
        "images": _images_html(result_doc),
        "per-image-rms": _figure_div(figures, fig_image_rms(result_doc)),
        "residual-field": _figure_div(figures, fig_residual_field(result_doc)),
        "groups": "".join(_group_html(result_doc, g, figures) for g in result_doc.get("groups", []))
        or "<p>No groups.</p>",
        "range-model": _range_model_html(result_doc, figures),
        "r-of-range": _r_of_range_html(result_doc),
        "warnings": _warnings_html(result_doc),
    }
    sections = "".join(f'<section id="{key}"><h2>{SECTIONS[key]}</h2>{content}</section>'
                       for key, content in body.items())
    prov = result_doc.get("sensor_model", {}).get("provenance", {})
    meta = (f"<p><small>camsensor {_e(prov.get('software_version', ''))}, created "
            f"{_e(prov.get('created_utc', ''))}; schema {_e(result_doc.get('schema', ''))}.</small></p>")
    plots = "".join(
        f"Plotly.newPlot('fig{i}',{_script_json(f['data'])},{_script_json(f['layout'])},{_script_json(_PLOT_CONFIG)});"
        for i, f in enumerate(figures))
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{_e(title)}</title><style>{_CSS}</style>"
        f"<script>{_plotly_js()}</script></head><body>"
        f"<h1>{_e(title)}</h1>{meta}{sections}"
        f"<script>{plots}</script></body></html>\n"
    )
