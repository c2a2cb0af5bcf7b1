"""The HTML report: one self-contained file, every section, user text escaped, figures right.

The result document is built here by hand in the shape of docs/core-contracts.md ("The result
document"), with statistics from the core's own normality and range-model functions.
"""

import json
import math
import re

import numpy as np
import pytest
from plotly.offline import get_plotlyjs

from camsensor.core.normality import bivariate_normality, normality_tests, qq_data
from camsensor.core.range_model import GroupSigma, fit_range_model
from camsensor.report import (_script_json, arrow_scale, covariance_ellipse, fig_histogram, fig_image_rms,
                              fig_qq, fig_range_model, fig_residual_field, fig_scatter, gaussian_curve,
                              group_residuals, render_report_html, residual_segments)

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
            "qq": {"u": qq_data(du), "v": qq_data(dv)}, "hist": hist}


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
                           "range_m": rm, "n_corners": n, "n_outliers": 1, "detector": "sb"})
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
               "sigma_hi": float(np.mean(g["sigma_px"])) + 0.04} for g in groups]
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


def test_one_self_contained_html_file(page):
    assert page.startswith("<!DOCTYPE html>") and page.count("<html") == 1 and page.rstrip().endswith("</html>")
    assert "<script src=" not in page and '<script src="http' not in page
    assert not re.search(r"<link[^>]+href=[\"']?https?:", page)
    assert get_plotlyjs() in page  # plotly.js inlined from the installed package
    # no WebGL traces: with a dozen plots the browser would drop the oldest contexts (blank plots)
    assert page.replace(get_plotlyjs(), "").count('"scattergl"') == 0


# What a report must show, in page order: written out here, not read from report.py, so a
# section dropped from the code fails the test.
HEADINGS = ["Camera intrinsics", "Images", "Per-image RMS", "Residual vector field", "Range groups",
            "Noise versus range", "R(range)", "Warnings"]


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
    # two scripts (plotly.js, the plots): nothing in the data closed one early or opened another
    assert page.count("<script>") == 2 and page.count("</script>") == 2


def test_figure_json_cannot_close_the_script_and_round_trips():
    obj = {"name": "</script><script>alert(1)</script>", "x": [1.5, None], "t": EVIL + " & more"}
    text = _script_json(obj)
    assert "<" not in text and ">" not in text and "&" not in text
    assert json.loads(text) == obj


def test_plot_divs_match_plot_calls(page):
    divs = re.findall(r'<div class="plot" id="(fig\d+)"></div>', page)
    calls = re.findall(r"Plotly\.newPlot\('(fig\d+)'", page)
    assert divs == calls and len(divs) == 2 + 4 * 5 + 1  # rms, field, 4 per group x 5 groups, range


def test_report_renders_without_a_range_model_and_with_skipped_tests(result):
    doc = json.loads(json.dumps(result))
    doc["sensor_model"]["range_model"] = None
    doc["range_plot"] = {"points": [], "line": {}, "alternatives": []}
    doc["groups"][0]["tests"]["bivariate"] = {"n": 5, "skipped": "needs n >= 8 (have 5)"}
    page = render_report_html(doc, "t")
    assert "No range model was fitted" in page and "skipped: needs n &gt;= 8 (have 5)" in page


# ------------------------------------------------------------------ figure builders


def test_gaussian_curve_integrates_to_the_histogram_count():
    # oracle: the normal pdf integrates to 1; +-4 sigma holds 0.999937 of it; trapezoid error ~1e-4
    x, y = gaussian_curve(0.1, 0.3, n=500, bin_width=0.05)
    x, y = np.asarray(x), np.asarray(y)
    area = float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x)))  # trapezoid rule (np.trapz was renamed in numpy 2)
    assert area == pytest.approx(500 * 0.05 * 0.999937, rel=1e-3)


def test_histogram_figure_uses_the_group_fit(result):
    g = result["groups"][0]
    fig = fig_histogram(g, "v")
    bars, curve = fig["data"]
    assert bars["y"] == g["hist"]["v"]["counts"]
    assert max(curve["y"]) == pytest.approx(  # peak of n * w * pdf at the mean (identity)
        sum(g["hist"]["v"]["counts"]) * np.mean(np.diff(g["hist"]["v"]["edges"]))
        / (g["hist"]["v"]["sigma"] * math.sqrt(2 * math.pi)), rel=1e-3)


def test_covariance_ellipse_is_at_mahalanobis_distance_two():
    mean, R = [0.1, -0.2], [[0.18, 0.05], [0.05, 0.09]]
    x, y = covariance_ellipse(mean, R, k=2.0)
    d = np.column_stack([x, y]) - mean
    m = np.einsum("ni,ij,nj->n", d, np.linalg.inv(R), d)
    assert np.allclose(np.sqrt(m), 2.0, rtol=1e-12)  # identity oracle


def test_residual_segments_start_at_the_corner_and_scale_the_residual():
    xs, ys = residual_segments([10, 20], [5, 6], [0.1, -0.2], [0.3, 0.0], scale=100)
    assert xs == [10, 20.0, None, 20, 0.0, None] and ys == [5, 35.0, None, 6, 6.0, None]


def test_residual_field_covers_every_corner_or_says_it_thinned(result):
    n = len(result["corners"]["u_px"])
    fig = fig_residual_field(result)
    # SVG only: browsers keep ~16 WebGL contexts and blank the oldest, and a report has a dozen plots
    assert all(t["type"] == "scatter" for t in fig["data"])
    segs = [t for t in fig["data"] if t["mode"] == "lines"]
    assert sum(len(t["x"]) for t in segs) == 3 * n
    thin = fig_residual_field(result, max_arrows=100)
    assert thin["meta"]["step"] == math.ceil(n / 100) and "every" in thin["layout"]["title"]["text"]


def test_group_residuals_select_the_groups_corners(result):
    # oracle: the fixture formed each group from exactly these corners, so the counts and the
    # covariance recomputed from the selection equal the group's
    for g in result["groups"]:
        du, dv = group_residuals(result, g)
        assert du.size == g["n"]
        assert np.allclose(np.cov(np.vstack([du, dv]), bias=True), g["R_px2"], rtol=1e-12)


def test_scatter_and_qq(result):
    g = result["groups"][1]
    sc = fig_scatter(result, g)
    assert len(sc["data"][0]["x"]) == g["n"] and sc["data"][1]["name"].startswith("2-sigma")
    qq = fig_qq(g)
    assert qq["data"][0]["x"] == g["qq"]["u"]["theoretical"] and qq["data"][1]["y"] == g["qq"]["v"]["sample"]
    assert "&lt;img" in sc["layout"]["title"]["text"]  # labels are escaped inside figures too


def test_range_model_figure_error_bars_band_and_alternatives(result):
    fig = fig_range_model(result)
    tag = next(t for t in fig["data"] if t.get("name") == "groups by tag")
    pts = [p for p in result["range_plot"]["points"] if p["source"] == "tag"]
    assert np.allclose(tag["error_y"]["array"], [p["sigma_hi"] - p["sigma_px"] for p in pts])
    assert np.allclose(tag["error_y"]["arrayminus"], [p["sigma_px"] - p["sigma_lo"] for p in pts])
    band = next(t for t in fig["data"] if t.get("fill") == "tonexty")
    assert band["y"] == result["range_plot"]["line"]["lo"]
    fit = next(t for t in fig["data"] if str(t.get("name", "")).startswith("fit:"))
    assert "sigma(r) =" in fit["name"]
    # alternatives that were fitted (not skipped, not the chosen form) are drawn
    drawn = {t["name"].split(" ")[0] for t in fig["data"] if t.get("line", {}).get("dash") == "dot"}
    fitted = {a["form"] for a in result["range_plot"]["alternatives"] if "skipped" not in a}
    assert drawn == fitted - {result["range_plot"]["form"]}


def test_image_rms_bars(result):
    fig = fig_image_rms(result)
    assert sum(len(t["x"]) for t in fig["data"]) == sum(1 for i in result["images"] if i["used"])
    assert any("&lt;img" in t["name"] for t in fig["data"])


def test_arrow_scale_is_a_1_2_5_factor_giving_readable_arrows():
    for median in (0.013, 0.3, 2.7):
        s = arrow_scale([median], [0.0], 640)
        assert s / 10 ** math.floor(math.log10(s)) in (1, 2, 5)
        assert 0.015 * 640 / 2.5 <= s * median <= 0.015 * 640 * (1 + 1e-12)  # within 2.5x of 1.5% of w


def _real_result():
    """A result document from the real pipeline: exact synthetic corners + noise of known sigma(range)."""
    from camsensor.core import synthetic as syn
    from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
    from camsensor.core.board import BoardSpec
    from camsensor.core.detection import Detection

    rng = np.random.default_rng(3)
    board, cam = BoardSpec.parse("chessboard:9x6:20"), syn.default_camera("paper")
    sigma = syn.SigmaModel.linear(-0.45, 0.76)
    sessions, images = [], []
    for label, band in BANDS:
        sessions.append(SessionInput(label, band))
        for i, T in enumerate(syn.random_poses(board, cam, band, 6, rng)):
            px, ids, pc = syn.project_corners(cam, board, T)
            noisy = syn.noisy_corners(px, np.linalg.norm(pc, axis=1), sigma, rng)
            name = f"{label}_{i}"
            images.append(ImageInput(name, label, Detection(name, True, None, cam.image_size_px, noisy, ids, "given")))
    return run_analysis(board, sessions, images, AnalysisOptions(model="paper"))


def test_report_of_a_real_analysis():
    result = _real_result()
    page = render_report_html(result, "real")
    assert EVIL not in page and all(f"<h2>{h}</h2>" in page for h in HEADINGS)
    assert len(re.findall(r"Plotly\.newPlot\(", page)) == 2 + 4 * len(result["groups"]) + 1
    # the corner selection per group agrees with the producer's grouping (counts; covariance up to
    # the 1e-6 px rounding of the corner columns)
    for g in result["groups"]:
        du, dv = group_residuals(result, g)
        assert du.size == g["n"]
        assert np.allclose(np.cov(np.vstack([du, dv]), bias=True), g["R_px2"], rtol=0, atol=1e-7)
