"""'Can I trust this R?' on the analysis page, in a real browser on the demo: the cross-validation
coverage per group, the systematic share per image, the projection-uncertainty map, the smooth
per-image field as a second arrow layer in the inspector, the executor in the header on every page,
and an older result without these keys (the section asks for a re-run instead of breaking)."""

from __future__ import annotations

import json
import math
import re

import pytest
from e2e_helpers import demo_analysis_id, demo_server, wait_for_results, wait_ready
from playwright.sync_api import expect

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def server(servers):
    return demo_server(servers, timeout_s=240)


def _wait_plot(page, plot_id):
    page.wait_for_function(f"() => document.getElementById('{plot_id}')?.querySelector('.plot-container') "
                           f"&& (document.getElementById('{plot_id}').data || []).length", timeout=30_000)


_BARS_JS = """(id) => (document.getElementById(id).data || []).filter((t) => t.type === 'bar')
  .flatMap((t) => t.x.map((x, i) => [x, t.y[i], t.name]))"""


def test_trust_section_draws_the_api_numbers(page, server, shot):
    aid = demo_analysis_id(server)
    res = server.api(f"/api/analyses/{aid}/result")
    page.goto(f"{server.url}/analyses/{aid}")
    wait_for_results(page)
    section = page.locator("#s-trust")
    expect(section.locator("h2")).to_have_text("Can I trust this R?")
    for plot_id in ("plot-coverage", "plot-systematic", "plot-projection-uncertainty"):
        _wait_plot(page, plot_id)

    # one coverage bar per group, with the API's values; the target line and its band
    groups = res["validation"]["groups"]
    bars = page.evaluate(_BARS_JS, "plot-coverage")
    assert len(bars) == len(groups)
    assert sorted(round(y, 9) for _x, y, _n in bars) == sorted(round(g["coverage95"], 9) for g in groups)
    labels = {x for x, _y, _n in bars}
    assert labels == {g["label"] for g in groups}   # one bar per group, named by its label
    # the expected coverage (the fold calibration's own error included) and its band, as the API has them
    v = res["validation"]
    shapes = page.evaluate("document.getElementById('plot-coverage').layout.shapes")
    assert any(s["type"] == "line" and s["y0"] == round(v["coverage95_expected"], 4) == s["y1"] for s in shapes)
    assert any(s["type"] == "rect" and (s["y0"], s["y1"]) == tuple(round(x, 3) for x in v["coverage95_band"])
               for s in shapes)
    expect(page.locator("#cv-coverage .stat-value")).to_have_text(f"{v['coverage95']:.3f}")
    expect(page.locator("#cv-coverage .stat-sub")).to_have_text(f"expected {v['coverage95_expected']:.3f}")
    expect(page.locator("#cv-smooth .stat-value")).to_have_text(f"{v['images']['smooth_chi2_ratio']:.2f}")
    # the intrinsics: the std told against the spread over the folds, one row each
    expect(page.locator("#cv-intrinsics-table tbody tr")).to_have_count(len(v["intrinsics"]))
    # the verdict opens the summary and the trust section, with the one next step
    trust = res["sensor_model"]["trust"]
    for where in ("#verdict", "#trust-verdict"):
        expect(page.locator(where)).to_have_attribute("data-verdict", trust["verdict"])
        expect(page.locator(f"{where} .next-step")).to_have_text(f"Next step: {trust['next_step']}")
    assert page.evaluate("document.querySelector('#s-summary h2').nextElementSibling.id") == "verdict"
    expect(page.locator("#model-error-table tbody tr")).to_have_count(5)

    # the systematic share: one bar per used image, the API's values, the threshold line
    used = [r for r in res["images"] if r["used"]]
    bars = page.evaluate(_BARS_JS, "plot-systematic")
    assert len(bars) == len(used)
    by_name = {r["name"]: r["systematic_fraction"] for r in used}
    assert all(math.isclose(y, by_name[x], abs_tol=1e-12) for x, y, _n in bars)
    shapes = page.evaluate("document.getElementById('plot-systematic').layout.shapes")
    assert [s["y0"] for s in shapes if s.get("name") == "threshold"] == [res["systematic"]["threshold"]]
    expect(page.locator("#sys-groups-table tbody tr")).to_have_count(len(res["groups"]))

    # the projection-uncertainty map: 12 x 16 cells, the API's numbers, a colour bar in px
    pu = res["projection_uncertainty"]
    heat = page.evaluate("""() => { const t = document.getElementById('plot-projection-uncertainty').data[0];
      return { type: t.type, z: t.z, x: t.x, y: t.y, bar: t.colorbar.title.text }; }""")
    assert heat["type"] == "heatmap" and len(heat["z"]) == 12 and all(len(row) == 16 for row in heat["z"])
    assert heat["z"] == pu["sigma_px"][0] and heat["x"] == pu["u_px"] and heat["y"] == pu["v_px"]
    assert "px" in heat["bar"]
    # drawn as SVG (no WebGL: headless and virtual machines draw it too)
    assert page.locator("#plot-projection-uncertainty .heatmaplayer image, #plot-projection-uncertainty .hm").count() >= 1

    # the intervals' method line
    rm = res["sensor_model"]["range_model"]
    expect(page.locator("#trust-method")).to_contain_text(rm["ci95_method"])
    expect(page.locator("#trust-method")).to_contain_text(rm["fit"]["criterion"])
    expect(page.locator("#trust-method")).to_contain_text(f"{rm['fit']['c_hat']:.2f}")
    section.scroll_into_view_if_needed()
    shot(page, "trust-section")


# the arrows are drawn on the plot's canvas (canvas_layer.js): mark 0, its tips (x1, y1); data[0] is their legend entry
_ARROWS_JS = """() => { const el = document.getElementById('plot-image-arrows'); const m = el._canvasMarks[0];
  return { name: el.data[0].name, x: Array.from(m.x1.slice(0, 6)), y: Array.from(m.y1.slice(0, 6)), drawn: Number(el.dataset.marks),
           color: m.color, layer: el.dataset.layer, title: el.layout.title.text }; }"""


def test_inspector_toggles_the_smooth_field(page, server, shot):
    aid = demo_analysis_id(server)
    page.goto(f"{server.url}/analyses/{aid}")
    wait_for_results(page)
    image = page.evaluate("document.getElementById('plot-image-arrows').layout.title.text")
    residual = page.evaluate(_ARROWS_JS)
    assert residual["name"].startswith("residual") and residual["layer"] == "residual"
    name = page.locator(".inspector-side h3").text_content()
    data = server.api(f"/api/analyses/{aid}/residuals?image={name}")
    assert len(data["field_du_px"]) == len(data["du_px"]) > 0
    scale = float(residual["name"].split("×")[1])

    page.check("#arrow-layer-field")
    page.wait_for_function("() => document.getElementById('plot-image-arrows').data[0].name.startsWith('smooth field')")
    field = page.evaluate(_ARROWS_JS)
    assert field["layer"] == "field" and field["title"].startswith("Smooth field")
    assert field["x"] != residual["x"] and field["color"] != residual["color"]
    assert residual["drawn"] == field["drawn"] == len(data["du_px"])   # an arrow per corner on the canvas
    # the first arrow ends at the corner plus the scaled field the API serves (not a recomputed one)
    assert math.isclose(field["x"][0], data["u_px"][0] + scale * data["field_du_px"][0], abs_tol=1e-6)
    assert math.isclose(field["y"][0], data["v_px"][0] + scale * data["field_dv_px"][0], abs_tol=1e-6)
    assert math.isclose(residual["x"][0], data["u_px"][0] + scale * data["du_px"][0], abs_tol=1e-6)
    page.locator("#inspector").scroll_into_view_if_needed()
    shot(page, "trust-inspector-field")

    page.check("#arrow-layer-residual")
    page.wait_for_function("() => document.getElementById('plot-image-arrows').data[0].name.startsWith('residual')")
    assert page.evaluate(_ARROWS_JS)["x"] == residual["x"]

    # a bar of the systematic chart opens that image with its smooth field
    _wait_plot(page, "plot-systematic")
    page.locator("#plot-systematic").scroll_into_view_if_needed()
    # a section scrolled into view is rendered (and hit-tested) from the next frame on
    # (content-visibility: auto); plotly's drag layer over the bars needs the forced click
    page.evaluate("() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")
    page.locator("#plot-systematic .bars .point path").last.click(force=True)
    page.wait_for_function(f"() => document.getElementById('plot-image-arrows')?.layout?.title?.text !== {json.dumps(image)}"
                           " && document.getElementById('plot-image-arrows').dataset.layer === 'field'")
    expect(page.locator("#arrow-layer-field")).to_be_checked()


def test_check_a_camera_view(page, server, shot):
    """The demo's own photos checked against its analysis: the page shows the API's verdict first."""
    aid = demo_analysis_id(server)
    project = server.api("/api/projects")[0]
    session = server.api(f"/api/projects/{project['id']}/sessions")[0]
    doc = server.api(f"/api/analyses/{aid}/check?session={session['id']}")
    page.goto(f"{server.url}/analyses/{aid}")
    wait_for_results(page)
    page.locator("#check-link").click()
    page.wait_for_url(f"**/analyses/{aid}/check")
    page.select_option("#check-session", str(session["id"]))
    page.get_by_role("button", name="Check").click()
    expect(page.locator("#check-verdict")).to_have_attribute("data-verdict", doc["verdict"])
    expect(page.locator("#check-verdict .next-step")).to_have_text(f"Next step: {doc['next_step']}")
    expect(page.locator("#check-coverage .stat-value")).to_have_text(f"{doc['held_out']['coverage95']:.3f}")
    expect(page.locator("#check-images-table tbody tr")).to_have_count(len(doc["images"]))
    assert page.url.endswith(f"/analyses/{aid}/check?session={session['id']}")
    if "chi2" in doc["drift"]:
        expect(page.locator("#check-drift-table tbody tr")).to_have_count(len(doc["drift"]["parameters"]))
    shot(page, "check-a-camera")


def test_header_shows_the_executor_on_every_page(page, server):
    aid = demo_analysis_id(server)
    health = server.api("/api/health")
    ex = health["executor"]
    assert ex["kind"] == "local"
    res = server.api(f"/api/analyses/{aid}/result")
    for path in ("/", f"/analyses/{aid}", "/simulations", "/no/such/page"):
        page.goto(server.url + path)
        wait_ready(page)
        badge = page.locator("#executor-status")
        expect(badge).to_contain_text("local")
        expect(badge).to_contain_text(f"{ex['workers']} worker")
        assert badge.get_attribute("data-workers") == str(ex["workers"])
        assert badge.get_attribute("data-kind") == "local"
    # where this analysis ran (its provenance)
    page.goto(f"{server.url}/analyses/{aid}")
    wait_for_results(page)
    assert res["sensor_model"]["provenance"]["inputs"]["executor"]["kind"] == "local"
    expect(page.locator("#ran-on")).to_contain_text("local pool")


def test_an_older_result_asks_for_a_rerun(page, server, shot):
    """A result from before the trust checks: the keys are stripped on the way to the page."""
    aid = demo_analysis_id(server)

    def strip(body):
        for key in ("validation", "systematic", "projection_uncertainty", "model_error", "trust", "precision"):
            body.pop(key, None)
            body["sensor_model"].pop(key, None)
        rm = body["sensor_model"]["range_model"]
        rm.pop("ci95_method", None)
        rm.pop("fit", None)
        for row in body["images"] + body["groups"]:
            row.pop("systematic_fraction", None)
            row.pop("random_sigma_px", None)
        return body

    def strip_result(route):
        route.fulfill(status=200, content_type="application/json", body=json.dumps(strip(route.fetch().json())))

    def strip_page_data(route):
        # a direct link carries the result in its HTML (api/page_data.py): strip it there too
        html = route.fetch().text()
        found = re.search(r'(<script type="application/json" id="page-data">)(.*?)(</script>)', html, re.S)
        data = json.loads(found.group(2))
        data[f"/api/analyses/{aid}/result"] = strip(data[f"/api/analyses/{aid}/result"])
        html = html[:found.start(2)] + json.dumps(data).replace("<", "\\u003c") + html[found.end(2):]
        route.fulfill(status=200, content_type="text/html; charset=utf-8", body=html)

    def strip_residuals(route):
        body = route.fetch().json()
        body.pop("field_du_px", None)
        body.pop("field_dv_px", None)
        route.fulfill(status=200, content_type="application/json", body=json.dumps(body))

    page.route(f"**/api/analyses/{aid}/result", strip_result)
    page.route(f"{server.url}/analyses/{aid}", strip_page_data)
    page.route(f"**/api/analyses/{aid}/residuals?image=*", strip_residuals)
    page.goto(f"{server.url}/analyses/{aid}")
    wait_for_results(page)
    expect(page.locator("#s-trust")).to_contain_text("re-run the analysis to see them")
    assert page.locator("#plot-coverage, #plot-systematic, #plot-projection-uncertainty").count() == 0
    expect(page.locator("#arrow-layer-field")).to_be_disabled()
    expect(page.locator("#arrow-layer-residual")).to_be_checked()
    page.locator("#s-trust").scroll_into_view_if_needed()
    shot(page, "trust-older-result")
