"""The HTML report: one self-contained file, every section, user text escaped, figures right.

The result document is built here by hand in the shape of docs/core-contracts.md ("The result
document"), with statistics from the core's own normality and range-model functions; it has no
range_plot.curves, like a result stored before they existed. A second one comes from the real
pipeline. The figures are drawn by the dashboard's JS builders, so they are checked in headless
Chromium with the report opened from file://.
"""

import base64
import html
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from camsensor.core.normality import bivariate_normality, normality_tests, qq_data
from camsensor.core.range_model import GroupSigma, fit_range_model
from camsensor.report import _fmt, _script_json, module_sources, render_report_html, trust_figures
from camsensor.vendor import plotly_bundle

sys.path.insert(0, str(Path(__file__).resolve().parent / "core"))
from pipeline_helpers import pipeline_inputs  # noqa: E402

TRUST_FIGURES = {"coverage", "systematic", "projection-uncertainty"}

REPO = Path(__file__).resolve().parents[1]
EVIL = "<img src=x onerror=alert(1)>"
BANDS = [("60-90cm", (0.6, 0.9)), (EVIL, (0.9, 1.2)), ("120-150cm", (1.2, 1.5))]


def _group(label, source, range_m, du, dv, r):
    res = np.column_stack([du, dv])
    R = np.cov(res.T, bias=True)
    sigma = np.sqrt(np.diag(R))
    hist = {}
    for axis, x in zip("uv", (du, dv)):
        counts, edges = np.histogram(x, bins=20)
        hist[axis] = {"edges": edges.tolist(), "counts": counts.tolist(), "mean": float(x.mean()),
                      "sigma": float(x.std())}
    return {"label": label, "source": source, "range_m": list(range_m), "mean_range_m": float(r.mean()),
            "n": int(len(du)), "n_outliers": 0, "mean_px": res.mean(axis=0).tolist(), "R_px2": R.tolist(),
            "sigma_px": sigma.tolist(), "robust_sigma_px": sigma.tolist(),
            "correlation": float(R[0, 1] / (sigma[0] * sigma[1])),
            "tests": {"u": normality_tests(du), "v": normality_tests(dv), "bivariate": bivariate_normality(res)},
            "qq": {"u": qq_data(du), "v": qq_data(dv)}, "hist": hist,
            "scatter": {"du_px": du[::2].tolist(), "dv_px": dv[::2].tolist(), "step": 2}}


def make_result(seed=7):
    rng = np.random.default_rng(seed)
    images, cols = [], {k: [] for k in ("image", "id", "u_px", "v_px", "du_px", "dv_px", "range_m", "outlier")}
    for label, (lo, hi) in BANDS:
        for k in range(3):
            i = len(images)
            rm = rng.uniform(lo, hi)
            sigma = 0.76 - 0.45 * rm
            u, v = np.meshgrid(100 + 40 * np.arange(9), 100 + 40 * np.arange(6))
            n = u.size
            cols["image"] += [i] * n
            cols["id"] += list(range(n))
            cols["u_px"] += u.ravel().tolist()
            cols["v_px"] += v.ravel().tolist()
            cols["du_px"] += (sigma * rng.standard_normal(n)).tolist()
            cols["dv_px"] += (sigma * rng.standard_normal(n)).tolist()
            cols["range_m"] += (rm + 0.01 * rng.standard_normal(n)).tolist()
            cols["outlier"] += [j == 0 for j in range(n)]
            images.append({"name": f"{label}_{k}.png", "session": label, "found": True, "reason": None,
                           "used": True, "excluded": False, "rms_px": float(sigma * math.sqrt(2)),
                           "range_m": rm, "n_corners": n, "n_outliers": 1, "detector": "sb",
                           "image_size_px": [640, 480]})
    images.append({"name": "blurry.png", "session": "60-90cm", "found": False, "reason": "no board found",
                   "used": False, "excluded": False, "rms_px": None, "range_m": None, "n_corners": 0,
                   "n_outliers": 0, "detector": None})
    arr = {k: np.asarray(v) for k, v in cols.items()}
    sessions = np.array([images[i]["session"] for i in arr["image"]])
    groups = [_group(label, "tag", band, arr["du_px"][sessions == label], arr["dv_px"][sessions == label],
                     arr["range_m"][sessions == label]) for label, band in BANDS]
    edges = [float(arr["range_m"].min()), 1.05, float(arr["range_m"].max())]
    for lo, hi, last in ((edges[0], edges[1], False), (edges[1], edges[2], True)):
        m = (arr["range_m"] >= lo) & ((arr["range_m"] <= hi) if last else (arr["range_m"] < hi))
        groups.append(_group(f"{lo * 100:.0f}-{hi * 100:.0f}cm", "measured", (lo, hi),
                             arr["du_px"][m], arr["dv_px"][m], arr["range_m"][m]))
    tag = [g for g in groups if g["source"] == "tag"]
    model = fit_range_model([GroupSigma(g["label"], g["mean_range_m"], float(np.mean(g["sigma_px"])),
                                        0.02, g["n"], *g["range_m"]) for g in tag])
    grid = np.linspace(*model.valid_range_m, 50)
    band_lo, band_hi = model.band95(grid)
    points = [{"label": g["label"], "source": g["source"], "range_m": g["mean_range_m"],
               "sigma_px": float(np.mean(g["sigma_px"])), "sigma_lo": float(np.mean(g["sigma_px"])) - 0.03,
               "sigma_hi": float(np.mean(g["sigma_px"])) + 0.04, "used_in_fit": g["source"] == "tag"}
              for g in groups]
    sensor_model = {
        "schema": "camsensor.sensor_model/1",
        "camera": {"model": "paper", "image_size_px": [640, 480], "fx": 534.07, "fy": 534.11, "cx": 341.5,
                   "cy": 232.9, "distortion": {"k1": -0.2846},
                   "std": {"fx": 1.23, "fy": 1.2, "cx": 0.98, "cy": 0.87, "k1": 0.0031}},
        "calibration": {"rms_px": 0.42, "sigma0_px": 0.3, "n_images_used": 9, "n_images_rejected": 1},
        "groups": groups, "range_model": model.to_dict(), "range_definition": "euclidean",
        "provenance": {"software_version": "0.1.0", "created_utc": "2024-01-01T00:00:00Z", "inputs": {}},
    }
    return {
        "schema": "camsensor.analysis/1", "options": {"model": "paper"}, "board": {},
        "sensor_model": sensor_model, "images": images,
        "corners": {k: v.tolist() for k, v in arr.items()}, "groups": groups,
        "range_plot": {"points": points,
                       "line": {"range_m": grid.tolist(), "sigma_px": model.sigma_px(grid).tolist(),
                                "lo": band_lo.tolist(), "hi": band_hi.tolist()},
                       "alternatives": model.to_dict()["alternatives"], "form": model.form},
        "warnings": [f"session {EVIL}: measured ranges outside its tag"],
    }


@pytest.fixture(scope="module")
def result():
    return make_result()


@pytest.fixture(scope="module")
def page(result):
    return render_report_html(result, f"Report for {EVIL}")


def _import_map(page: str) -> dict:
    m = re.search(r'<script type="importmap">(.*?)</script>', page, re.S)
    assert m, "no import map"
    return json.loads(m.group(1))


def _decoded_modules(page: str) -> dict[str, str]:
    prefix = "data:text/javascript;base64,"
    imports = _import_map(page)["imports"]
    assert all(url.startswith(prefix) for url in imports.values())
    return {spec: base64.b64decode(url[len(prefix):]).decode() for spec, url in imports.items()}


def test_one_self_contained_html_file(page):
    assert page.startswith("<!DOCTYPE html>") and page.count("<html") == 1 and page.rstrip().endswith("</html>")
    assert "<script src=" not in page and '<script src="http' not in page
    assert not re.search(r"<link[^>]+href=[\"']?https?:", page)
    # plotly.js inlined: the bundle the dashboard serves (the slim one when setup.sh built it)
    assert plotly_bundle(REPO / "frontend").path.read_text() in page
    modules = _decoded_modules(page)
    # oracle: the files on disk. Every module the report entry reaches is inlined, and nothing in
    # them still points at a relative path (file:// would refuse to load it)
    js = REPO / "frontend" / "js"
    for spec, src in modules.items():
        original = (js / spec.removeprefix("@camsensor/")).read_text()
        specifiers = r'"(?:@camsensor/|\.\.?/)[^"]+"'   # only the specifiers may differ
        body = src[:src.rindex("\n//# sourceURL=")]
        assert re.sub(specifiers, '""', body) == re.sub(specifiers, '""', original), spec
        assert not re.search(r"""\bfrom\s*["']\.""", src), spec
        assert not re.search(r"""\bimport\s*\(\s*["'`]\.""", src), f"{spec}: a dynamic import is not inlined"
        for imported in re.findall(r'from "(@camsensor/[^"]+)"', src):
            assert imported in modules, f"{spec} imports {imported}, which is not inlined"
    assert {"@camsensor/report.js", "@camsensor/plots.js", "@camsensor/canvas_layer.js",
            "@camsensor/figures/index.js", "@camsensor/figures/range.js"} <= set(modules)
    # no WebGL traces: with a dozen plots the browser would drop the oldest contexts (blank plots)
    assert not any('"scattergl"' in src for src in modules.values())


def test_module_rewriting_keeps_every_other_character(tmp_path):
    """Oracle: the hand-written expected output. Relative imports (named, namespace, re-export,
    bare, ../) become bare specifiers; a string that only looks like one stays as it is."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "entry.js").write_text(
        'import { a } from "./sub/a.js";\nimport * as B from "./sub/b.js";\nimport "./sub/c.js";\n'
        'export { a as z } from "./sub/a.js";\nconst s = "from ./sub/a.js";\n')
    (tmp_path / "sub" / "a.js").write_text('import { c } from "../sub/c.js";\nexport const a = c;\n')
    (tmp_path / "sub" / "b.js").write_text("export const b = 2;\n")
    (tmp_path / "sub" / "c.js").write_text("export const c = 3;\n")
    out = module_sources(tmp_path, "entry.js")
    assert set(out) == {"@camsensor/entry.js", "@camsensor/sub/a.js", "@camsensor/sub/b.js", "@camsensor/sub/c.js"}
    assert out["@camsensor/entry.js"] == (
        'import { a } from "@camsensor/sub/a.js";\nimport * as B from "@camsensor/sub/b.js";\n'
        'import "@camsensor/sub/c.js";\nexport { a as z } from "@camsensor/sub/a.js";\n'
        'const s = "from ./sub/a.js";\n\n//# sourceURL=@camsensor/entry.js\n')
    assert out["@camsensor/sub/a.js"].startswith('import { c } from "@camsensor/sub/c.js";\n')
    (tmp_path / "sub" / "b.js").write_text('import { x } from "./missing.js";\n')
    with pytest.raises(FileNotFoundError, match="missing.js"):
        module_sources(tmp_path, "entry.js")


# What a report must show, in page order: written out here, not read from report.py, so a
# section dropped from the code fails the test.
HEADINGS = ["Camera intrinsics", "Images", "Per-image RMS", "Residual vector field", "Range groups",
            "Noise versus range", "R(range)", "Can I trust this R?", "Warnings"]


def test_every_section_and_group(page, result):
    positions = [page.find(f"<h2>{heading}</h2>") for heading in HEADINGS]
    assert -1 not in positions and positions == sorted(positions), dict(zip(HEADINGS, positions))
    for heading in HEADINGS:
        assert f"<h2>{heading}</h2>" in page
    assert page.count("<h3>Group ") == len(result["groups"])
    for word in ("Geary", "Shapiro-Wilk", "D'Agostino", "Anderson-Darling", "Mardia skewness",
                 "Mardia kurtosis", "eq. 21", "± 1.23", "no board found", "rejected"):
        assert word in page, word


def test_user_text_is_escaped_everywhere(page):
    assert EVIL not in page
    assert "&lt;img src=x onerror=alert(1)&gt;" in page          # tables, headings, title, warnings
    # four scripts (plotly.js, the plot data, the import map, the entry): nothing in the data
    # closed one early or opened another
    assert page.count("<script") == 4 and page.count("</script>") == 4


def test_figure_json_cannot_close_the_script_and_round_trips():
    obj = {"name": "</script><script>alert(1)</script>", "x": [1.5, None], "t": EVIL + " & more"}
    text = _script_json(obj)
    assert "<" not in text and ">" not in text and "&" not in text
    assert json.loads(text) == obj


def _report_js_figures() -> set[str]:
    """The figure names report.js can draw (its FIGURES table): the oracle for the page's divs."""
    src = (REPO / "frontend" / "js" / "report.js").read_text()
    table = src[src.index("const FIGURES = {"):src.index("\n};", src.index("const FIGURES = {"))]
    return set(re.findall(r'^\s*"?([\w-]+)"?:\s*\(', table, re.M))


def test_every_plot_div_names_a_figure_report_js_draws(page, result):
    divs = re.findall(r'<div class="plot[^"]*" id="([^"]+)" data-figure="([^"]+)"(?: data-group="(\d+)")?></div>', page)
    assert len(divs) == 2 + 4 * 5 + 1 + len(trust_figures(result))  # rms, field, 4 per group x 5 groups, range, trust
    assert len({d[0] for d in divs}) == len(divs)  # ids unique
    base = {"per-image", "field", "hist-u", "hist-v", "scatter", "qq", "sigma-range"}
    assert {d[1] for d in divs} == base | set(trust_figures(result))
    assert _report_js_figures() == base | TRUST_FIGURES
    groups = sorted({int(d[2]) for d in divs if d[2]})
    assert groups == list(range(len(result["groups"])))
    data = json.loads(re.search(r'<script type="application/json" id="report-data">(.*?)</script>', page, re.S).group(1))
    assert [g["index"] for g in data["groups"]] == groups
    assert data["groups"][1]["label"] == EVIL  # escaped in the page, the original text once parsed
    assert data["range_plot"]["range_model"] == result["sensor_model"]["range_model"]


def test_report_renders_without_a_range_model_and_with_skipped_tests(result):
    doc = json.loads(json.dumps(result))
    doc["sensor_model"]["range_model"] = None
    doc["range_plot"] = {"points": [], "line": {}, "alternatives": []}
    doc["groups"][0]["tests"]["bivariate"] = {"n": 5, "skipped": "needs n >= 8 (have 5)"}
    page = render_report_html(doc, "t")
    assert "No range model was fitted" in page and "skipped: needs n &gt;= 8 (have 5)" in page


def test_without_the_frontend_the_tables_remain_and_the_page_says_why(result, tmp_path):
    page = render_report_html(result, "t", frontend_dir=tmp_path)
    assert all(f"<h2>{h}</h2>" in page for h in HEADINGS)
    assert "The plots are missing" in page and "importmap" not in page


def test_r_of_range_table_is_the_models_own_sigma(page, result):
    # oracle: the linear fit's parameters by hand, sigma = b + a r at the valid range's edges
    rm = result["sensor_model"]["range_model"]
    lo, hi = rm["valid_range_m"]
    section = page[page.index('<section id="r-of-range">'):page.index('<section id="warnings">')]
    for r in (lo, hi):
        sigma = rm["params"]["b_px"] + rm["params"]["a_px_per_m"] * r
        assert f"<td>{r * 100:.0f} cm</td><td>{sigma:.4g}</td>" in section


# ------------------------------------------------------------------ sampled sigma(range) curves


def _real_result(bands=BANDS, form="linear"):
    """A result document from the real pipeline: exact synthetic corners + noise of known sigma(range)."""
    from camsensor.core.analysis import AnalysisOptions, run_analysis

    board, sessions, images = pipeline_inputs("paper", seed=3, per_band=6, bands=bands)
    return run_analysis(board, sessions, images, AnalysisOptions(model="paper", range_form=form))


@pytest.fixture(scope="module")
def real_result():
    return _real_result()


def test_the_trust_section_shows_what_the_result_holds(real_result):
    """The numbers in "Can I trust this R?" are the result's own, printed as the report promises.
    Oracle: the result document (validation, systematic share, the projection map's size)."""
    page = render_report_html(real_result, "trust")
    section = page[page.index('<section id="trust">'):page.index('<section id="warnings">')]
    val = real_result["sensor_model"]["validation"]
    assert f"<b>{100 * val['coverage95']:.0f}%</b> of held-out corners" in section
    assert f"<b>{100 * real_result['systematic']['fraction']:.0f}%</b> of the residual variance" in section
    for g in val["groups"]:
        assert f"<td>{html.escape(g['label'])}</td>" in section   # escaped: labels are user text
    for name in val["intrinsics"]:
        assert f"<td>{name}</td>" in section
    pu = real_result["projection_uncertainty"]
    heat = section[section.index("<tbody>", section.index('class="num heat"')):]
    assert heat.count("<tr><th>") == len(pu["v_px"]) and heat.count("rgba(176,0,0,") == len(pu["u_px"]) * len(pu["v_px"])
    assert real_result["sensor_model"]["range_model"]["ci95_method"] in section


# sigma(r) of each form written out here (an oracle independent of range_model.py's design matrices)
FORM_SIGMA = {
    "constant": lambda p, r: p["c0_px"] + 0 * r,
    "linear": lambda p, r: p["b_px"] + p["a_px_per_m"] * r,
    "inverse": lambda p, r: p["c0_px"] + p["c1_px_m"] / r,
    "quadratic": lambda p, r: np.polyval([p["c2_px_per_m2"], p["c1_px_per_m"], p["c0_px"]], r),
}


def _check_curves(result):
    rp, rm = result["range_plot"], result["sensor_model"]["range_model"]
    alts = {a["form"]: a for a in rm["alternatives"] if "skipped" not in a}
    curves = rp["curves"]
    assert [c["form"] for c in curves][0] == rm["form"] and curves[0]["chosen"]
    assert {c["form"] for c in curves} == set(alts) and sum(c["chosen"] for c in curves) == 1
    for c in curves:
        # labelled with the delta the forms are ranked by (QAIC; AIC for a fit without it)
        delta = alts[c["form"]].get("delta_qaic")
        if delta is not None:
            assert c["label"] == f"{c['form']} (ΔQAIC {delta:.1f})" and c["delta_qaic"] == delta
        r = np.asarray(c["range_m"])
        p = alts[c["form"]]["params"]
        # the model's rule: sigma floored at floor_px, never <= 0
        assert np.allclose(c["sigma_px"], np.maximum(FORM_SIGMA[c["form"]](p, r), rm["floor_px"]), rtol=1e-12)
        # band: q * sd of sigma(r) under the parameter covariance; the gradient by finite differences
        names, cov = list(p), np.asarray(alts[c["form"]]["cov"])
        grad = np.stack([(FORM_SIGMA[c["form"]]({**p, n: p[n] + 1e-6}, r) - FORM_SIGMA[c["form"]](p, r)) / 1e-6
                         for n in names], axis=-1)
        half = alts[c["form"]]["ci_quantile"] * np.sqrt(np.einsum("ri,ij,rj->r", grad, cov, grad))
        centre = FORM_SIGMA[c["form"]](p, r)
        assert np.allclose(c["band95_hi"], centre + half, rtol=1e-5, atol=1e-9)
        assert np.allclose(c["band95_lo"], np.maximum(centre - half, 0), rtol=1e-5, atol=1e-9)
    # the chosen curve is the older `line` key's curve (kept for readers of older results)
    assert curves[0]["sigma_px"] == rp["line"]["sigma_px"] and curves[0]["band95_lo"] == rp["line"]["lo"]
    s = rp["samples"]
    lo, hi = rm["valid_range_m"]
    assert s["range_m"] == pytest.approx([lo, (lo + hi) / 2, hi])
    chosen = np.maximum(FORM_SIGMA[rm["form"]](rm["params"], np.asarray(s["range_m"])), rm["floor_px"])
    assert np.allclose(s["sigma_px"], chosen, rtol=1e-12)
    assert np.allclose(s["R_px2"], [np.diag([x * x, x * x]) for x in chosen], rtol=1e-12)  # eq. 21
    return curves


def test_every_fitted_form_is_sampled_on_the_server(real_result):
    curves = _check_curves(real_result)
    assert {c["form"] for c in curves} == {"linear", "constant", "inverse"}  # quadratic needs 4 groups


def test_the_quadratic_alternative_is_sampled_like_the_others():
    bands = [("55-75cm", (0.55, 0.75)), ("75-95cm", (0.75, 0.95)), ("95-115cm", (0.95, 1.15)),
             ("115-135cm", (1.15, 1.35))]
    curves = _check_curves(_real_result(bands, form="auto"))
    assert "quadratic" in {c["form"] for c in curves}


def test_report_of_a_real_analysis(real_result):
    page = render_report_html(real_result, "real")
    # the report opens with the verdict and the one next step, as the file carries them
    trust = real_result["sensor_model"]["trust"]
    first = page[page.index("<section"):page.index("</section>")]
    assert first.startswith('<section id="verdict"><h2>Verdict</h2>') and f"<b>{trust['verdict'].upper()}</b>" in first
    assert f"<b>Next step:</b> {html.escape(trust['next_step'])}" in first
    # the forced form says so where the forms are compared, and the chosen one's row is marked
    rm = real_result["sensor_model"]["range_model"]
    assert (f"<td>{rm['form']} <b>(forced)</b></td>" if rm["fit"]["forced"] else f"<td>{rm['form']} <b>(chosen)</b></td>") in page
    assert EVIL not in page and all(f"<h2>{h}</h2>" in page for h in HEADINGS)
    assert set(trust_figures(real_result)) == TRUST_FIGURES   # a result of today has all three
    # the alternatives ranked as the fit ranks them: by QAIC, each form's own value in its row
    assert "lower QAIC fits better" in page
    fitted = [a for a in real_result["sensor_model"]["range_model"]["alternatives"] if a.get("qaic") is not None]
    assert fitted
    for alt in fitted:
        row = re.search(rf"<tr><td>{alt['form']}(?: <b>\((?:chosen|forced)\)</b>)?</td>.*?</tr>", page)
        assert row, alt["form"]
        assert f">{_fmt(alt['qaic'])}</td>" in row.group(0), (alt["form"], row.group(0))
    assert len(re.findall(r'data-figure="', page)) == 2 + 4 * len(real_result["groups"]) + 1 + len(TRUST_FIGURES)


# ------------------------------------------------------------------ the figures, drawn in Chromium

# Per plot div: what Plotly drew (SVG layers, full traces) and what plots.js put on the canvas.
PROBE = """() => Object.fromEntries([...document.querySelectorAll('div[data-figure]')].map((el) => [el.id, {
  figure: el.dataset.figure, group: el.dataset.group === undefined ? null : Number(el.dataset.group),
  svg: el.querySelectorAll('.main-svg').length, types: (el._fullData || []).map((t) => t.type),
  data: el.data || [], marks: el.dataset.marks === undefined ? null : Number(el.dataset.marks),
  canvas: (el._canvasMarks || []).map((m) => (m.x0 || m.x).length),
  title: el.layout?.title?.text ?? null, annotations: (el.layout?.annotations || []).map((a) => a.text) }]))"""


def _open_report(browser, doc, path: Path):
    """Writes the report, opens it from file://; returns (probe, console errors, non-file requests, page)."""
    path.write_text(render_report_html(doc, f"Report for {EVIL}"))
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors, foreign = [], []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: foreign.append(r.url) if not r.url.startswith(("file://", "data:")) else None)
    page.goto(path.as_uri())
    page.wait_for_selector("body[data-plots]", timeout=90_000)
    assert page.evaluate("document.body.dataset.plots") == "drawn"
    return page.evaluate(PROBE), errors, foreign, page


def _check_drawn(probe, doc, errors, foreign):
    assert not errors and not foreign, (errors, foreign)
    assert len(probe) == 2 + 4 * len(doc["groups"]) + 1 + len(trust_figures(doc))
    for div, p in probe.items():
        # Plotly draws 2-3 .main-svg layers per plot; _fullData: the traces it laid out
        assert p["svg"] >= 2 and p["types"], div
        assert "scattergl" not in p["types"], div


def _gaussian_checks(p, group, axis):
    bars, curve = p["data"][0], p["data"][1]
    hist = group["hist"][axis]
    assert bars["y"] == hist["counts"]
    n, edges = sum(hist["counts"]), np.asarray(hist["edges"])
    w, mu, sd = float(np.mean(np.diff(edges))), hist["mean"], hist["sigma"]
    x, y = np.asarray(curve["x"]), np.asarray(curve["y"])
    # oracle: scipy's normal cdf; the curve is n * bin width * pdf over the bars' span (trapezoid error ~1e-4)
    area = float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x)))
    expected = n * w * (stats.norm.cdf(x[-1], mu, sd) - stats.norm.cdf(x[0], mu, sd))
    assert area == pytest.approx(expected, rel=1e-3)
    assert max(y) == pytest.approx(n * w / (sd * math.sqrt(2 * math.pi)), rel=2e-3)  # peak at the mean


def _group_checks(probe, doc):
    for i, g in enumerate(doc["groups"]):
        _gaussian_checks(probe[f"fig-hist-u-{i}"], g, "u")
        _gaussian_checks(probe[f"fig-hist-v-{i}"], g, "v")
        sc = probe[f"fig-scatter-{i}"]
        assert sc["marks"] == len(g["scatter"]["du_px"]) > 0   # every thinned corner on the canvas
        two = next(t for t in sc["data"] if t["name"].startswith("2σ"))
        d = np.column_stack([two["x"], two["y"]]) - g["mean_px"]
        m = np.einsum("ni,ij,nj->n", d, np.linalg.inv(g["R_px2"]), d)
        assert np.allclose(np.sqrt(m), 2.0, rtol=1e-9)        # identity: Mahalanobis distance 2 under R
        qq = probe[f"fig-qq-{i}"]["data"]
        assert qq[0]["x"] == g["qq"]["u"]["theoretical"] and qq[1]["y"] == g["qq"]["v"]["sample"]
        assert EVIL not in probe[f"fig-hist-u-{i}"]["title"]  # Plotly reads tags: labels go in as entities


def _image_checks(probe, doc):
    bars = probe["fig-per-image"]
    assert sum(len(t["x"]) for t in bars["data"]) == sum(1 for i in doc["images"] if i["used"])
    assert "click" not in bars["title"]                      # nothing to click in a file
    field = probe["fig-field"]
    n = len(doc["corners"]["u_px"])
    assert field["canvas"] == [n, n] and field["marks"] == 2 * n  # an arrow and a point per corner
    scale = float(re.search(r"× ([\d.]+)", field["title"]).group(1))
    c = doc["corners"]
    median = float(np.median(np.hypot(c["du_px"], c["dv_px"])))
    target = (0.012 if n > 500 else 0.025) * math.hypot(640, 480)
    # a 1-2-5 factor within the 2.5x step of those of the median arrow the dashboard aims for
    assert scale / 10 ** math.floor(math.log10(scale)) in (1, 2, 5)
    assert 1 / 2.5 <= scale * median / target <= 2.5


def _range_traces(probe):
    return {t.get("name"): t for t in probe["fig-sigma-range"]["data"]}


def test_the_report_of_an_older_result_draws_every_figure_offline(browser, result, tmp_path):
    probe, errors, foreign, page = _open_report(browser, result, tmp_path / "old.html")
    _check_drawn(probe, result, errors, foreign)
    _group_checks(probe, result)
    _image_checks(probe, result)
    assert any("&lt;img" in t["name"] for t in probe["fig-per-image"]["data"])
    traces = _range_traces(probe)
    rp = result["range_plot"]
    used = [p for p in rp["points"] if p["used_in_fit"]]
    fit = traces["groups in the fit"]
    assert np.allclose(fit["error_y"]["array"], [p["sigma_hi"] - p["sigma_px"] for p in used])
    assert np.allclose(fit["error_y"]["arrayminus"], [p["sigma_px"] - p["sigma_lo"] for p in used])
    assert traces["95% band of the fit"]["y"] == rp["line"]["hi"] and traces["fit: linear"]["y"] == rp["line"]["sigma_px"]
    # no sampled alternatives in this result: none drawn, and the plot says how to get them
    assert not [n for n in traces if n.startswith("alt:")]
    assert probe["fig-sigma-range"]["annotations"] == ["re-run the analysis to see the alternative fits"]
    # the dashboard's R(r) table falls back to the line's own points (first, middle, last)
    samples = page.evaluate("async (rp) => (await import('@camsensor/figures/index.js')).rangeSamples(rp)", rp)
    line = rp["line"]
    assert [s["range_m"] for s in samples] == [line["range_m"][i] for i in (0, 24, 49)]
    assert [s["R_px2_diag"] for s in samples] == pytest.approx([line["sigma_px"][i] ** 2 for i in (0, 24, 49)])
    page.close()


def test_the_report_of_a_real_analysis_draws_the_servers_curves(browser, real_result, tmp_path):
    probe, errors, foreign, page = _open_report(browser, real_result, tmp_path / "real.html")
    _check_drawn(probe, real_result, errors, foreign)
    _group_checks(probe, real_result)
    _image_checks(probe, real_result)
    traces = _range_traces(probe)
    curves = real_result["range_plot"]["curves"]
    chosen = curves[0]
    assert traces[f"fit: {chosen['form']}"]["y"] == chosen["sigma_px"]
    assert traces["95% band of the fit"]["y"] == chosen["band95_hi"]
    # every alternative drawn exactly as the server sampled it
    alts = {n: t for n, t in traces.items() if n.startswith("alt:")}
    assert sorted(alts) == sorted(f"alt: {c['label']}" for c in curves[1:]) and len(alts) == 2
    for c in curves[1:]:
        assert alts[f"alt: {c['label']}"]["y"] == c["sigma_px"]
    assert probe["fig-sigma-range"]["annotations"] == []
    # the trust figures: a coverage bar per group, a systematic bar per used image, the 12 x 16 map
    val = real_result["sensor_model"]["validation"]
    cov = [y for t in probe["fig-coverage"]["data"] for y in t["y"]]
    assert sorted(cov) == sorted(g["coverage95"] for g in val["groups"])
    used = {html.escape(r["name"], quote=False): r["systematic_fraction"] for r in real_result["images"] if r["used"]}
    bars = {x: y for t in probe["fig-systematic"]["data"] for x, y in zip(t["x"], t["y"])}
    assert bars == used
    heat = probe["fig-projection-uncertainty"]["data"][0]
    assert heat["type"] == "heatmap" and heat["z"] == real_result["projection_uncertainty"]["sigma_px"][0]
    assert len(heat["z"]) == 12 and {len(row) for row in heat["z"]} == {16}
    samples = page.evaluate("async (rp) => (await import('@camsensor/figures/index.js')).rangeSamples(rp)",
                            real_result["range_plot"])
    assert [s["sigma_px"] for s in samples] == real_result["range_plot"]["samples"]["sigma_px"]
    page.close()


def test_names_with_bidi_and_line_separators_are_shown_as_one_plain_line(result):
    """A label stored before names were checked ("\u202egnp.thgie" reads "eight.png") is shown
    without its controls. Oracle: the characters themselves, which must not reach the page."""
    doc = json.loads(json.dumps(result))
    doc["images"][0]["name"] = "\u202egnp.thgie\u2028injected"
    page = render_report_html(doc, "bidi \u202e\x1b[31m title")
    for ch in ("\u202e", "\u2028", "\x1b"):
        assert ch not in page
    assert "gnp.thgie injected" in page
