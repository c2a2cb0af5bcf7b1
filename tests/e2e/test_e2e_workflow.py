"""The whole user journey through the UI on a server without the demo: create a project and
three range-tagged sessions, upload rendered synthetic images, analyse, inspect every plot,
download and validate the model, exclude an image and re-run, compare the two analyses.
A label with HTML in it must show as text everywhere."""

from __future__ import annotations

import io
import json
import re
import zipfile

import pytest
from e2e_helpers import ANALYSIS_PLOTS, assert_plot_has_data, plot_info, wait_for_results, wait_ready, write_demo_images
from playwright.sync_api import expect

XSS = "<img src=x onerror=alert(1)>"

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    return write_demo_images(tmp_path_factory.mktemp("images"))


@pytest.fixture(scope="module")
def server(servers):
    return servers(False)


def create_session(page, label, lo, hi):
    page.fill("input[name=label]", label)
    page.fill("input[name=range_lo]", str(lo))
    page.fill("input[name=range_hi]", str(hi))
    page.select_option("select[name=board_type]", "chessboard")
    page.fill("input[name=cols]", "9")
    page.fill("input[name=rows]", "6")
    page.fill("input[name=square_mm]", "20")
    page.get_by_role("button", name="Create session").click()
    page.wait_for_url(re.compile(r"/sessions/\d+$"))
    wait_ready(page)


def upload_and_wait(page, files, expected_rows):
    page.set_input_files("#file-input", [str(f) for f in files])
    page.wait_for_function(
        "(n) => { const r = [...document.querySelectorAll('#upload-table tr.upload-row')];"
        " return r.length === n && r.every((x) => x.dataset.status); }", arg=expected_rows, timeout=60_000)
    # Detection runs in the background; the list polls until nothing is pending.
    page.wait_for_selector("#detection-summary[data-pending='0']", timeout=60_000)


def test_full_workflow(page, server, images, tmp_path, shot):
    from camsensor import load_model

    # --- a project whose name is HTML: it must show as text --------------------------------
    page.goto(server.url + "/")
    wait_ready(page)
    page.fill("input[name=name]", f"E2E {XSS}")
    page.fill("input[name=notes]", f"notes {XSS}")
    page.get_by_role("button", name="Create project").click()
    page.wait_for_url(re.compile(r"/projects/\d+$"))
    wait_ready(page)
    project_url = page.url
    expect(page.locator("h1")).to_have_text(f"E2E {XSS}")
    assert page.locator("main img").count() == 0

    # A wrong range is refused with the server's words, and nothing is created.
    page.fill("input[name=label]", "bad")
    page.fill("input[name=range_lo]", "90")
    page.fill("input[name=range_hi]", "60")
    page.get_by_role("button", name="Create session").click()
    expect(page.locator(".notice.error")).to_contain_text("must be greater than 0 and smaller than the end")
    expect(page.locator("#sessions-table")).to_have_count(0)

    # --- three sessions; the first has the HTML label; the third is uploaded as one zip ----
    labels = [XSS, images[1]["label"], images[2]["label"]]
    for i, (label, s) in enumerate(zip(labels, images)):
        page.goto(project_url)
        wait_ready(page)
        create_session(page, label, *s["range_cm"])
        expect(page.locator("h1")).to_have_text(label)
        if i == 2:
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w") as z:
                for f in s["files"]:
                    z.write(f, f"photos/{f.name}")
            zip_path = tmp_path / "far.zip"
            zip_path.write_bytes(buf.getvalue())
            upload_and_wait(page, [zip_path], 1)
            expect(page.locator("#upload-table tr.upload-row .result")).to_contain_text("stored")
        else:
            upload_and_wait(page, s["files"], len(s["files"]))
            statuses = page.eval_on_selector_all("#upload-table tr.upload-row", "rs => rs.map(r => r.dataset.status)")
            assert statuses == ["stored"] * len(s["files"])
        if i == 0:
            # A duplicate and a file that is no image: each gets its own result with a reason.
            bad = tmp_path / "notes.txt"
            bad.write_text("not an image")
            upload_and_wait(page, [s["files"][0], bad], len(s["files"]) + 2)
            rows = page.locator("#upload-table tr.upload-row")
            expect(rows.nth(len(s["files"]))).to_have_attribute("data-status", "duplicate")
            expect(rows.nth(len(s["files"]) + 1)).to_have_attribute("data-status", "rejected")
            expect(rows.nth(len(s["files"]) + 1).locator(".result")).not_to_be_empty()
            shot(page, "session-upload")
        expect(page.locator("#images-table tbody tr")).to_have_count(len(s["files"]))

    # --- analyse ----------------------------------------------------------------------------
    page.goto(project_url)
    wait_ready(page)
    expect(page.locator("#sessions-table")).to_contain_text(XSS)
    shot(page, "project")
    page.select_option("select[name=model]", "paper")
    page.get_by_role("button", name="Start analysis").click()
    page.wait_for_url(re.compile(r"/analyses/\d+$"))
    first_url = page.url
    page.wait_for_selector("#analysis-progress, #s-range")   # the progress view is short-lived: shot if it shows
    if page.locator("#analysis-progress").count():
        shot(page, "analysis-progress")
    wait_for_results(page)
    check_analysis_view(page)
    expect(page.locator("#group-tabs")).to_contain_text(XSS)
    shot(page, "analysis")

    # Another range group: the group plots follow.
    page.locator("#group-tab-2").click()
    expect(page.locator("#group-tab-2")).to_have_attribute("aria-selected", "true")
    page.wait_for_function("() => (document.getElementById('plot-hist-u').layout.title.text || '').includes('120-150cm')")
    assert_plot_has_data(page, "plot-scatter")

    # Keyboard: arrow keys move between the tabs.
    page.locator("#group-tab-2").focus()
    page.keyboard.press("ArrowRight")
    expect(page.locator("#group-tab-3")).to_have_attribute("aria-selected", "true")

    # --- downloads ---------------------------------------------------------------------------
    with page.expect_download() as dl:
        page.click("#download-json")
    path = tmp_path / dl.value.suggested_filename
    dl.value.save_as(path)
    assert path.suffix == ".json"
    model = load_model(json.loads(path.read_text()))
    assert model.camera.model == "paper"
    assert model.R(1.0).shape == (2, 2)
    for fmt in ("ros", "opencv", "orbslam3", "kalibr"):
        href = page.get_attribute(f"#download-{fmt}", "href")
        r = page.request.get(server.url + href)
        assert r.status == 200, (fmt, r.text())
        assert r.body(), fmt
    r = page.request.get(server.url + page.get_attribute("#download-report", "href"))
    assert r.status == 200 and b"<html" in r.body().lower()

    # --- exclude the inspected (worst) image and re-run ------------------------------------
    excluded_name = page.locator("#inspector h3").inner_text()
    page.uncheck("#use-image")
    expect(page.locator("#inspector")).to_contain_text("Excluded from the next analysis")
    page.click("#inspector-rerun")
    page.wait_for_url(lambda url: url.startswith(server.url + "/analyses/") and url != first_url)
    wait_for_results(page)
    expect(page.locator("#rejected-table")).to_contain_text(excluded_name)
    expect(page.locator("#rejected-table")).to_contain_text("excluded by you")
    assert_plot_has_data(page, "plot-sigma-range")
    second_id = page.url.rsplit("/", 1)[1]

    # --- compare the two analyses --------------------------------------------------------------
    page.goto(project_url)
    wait_ready(page)
    page.get_by_role("button", name="Compare").click()
    page.wait_for_url(re.compile(r"/compare\?a=\d+&b=\d+$"))
    wait_ready(page)
    expect(page.locator("#compare-intrinsics tbody tr")).to_have_count(5)   # fx fy cx cy k1
    info = assert_plot_has_data(page, "plot-compare-range")
    assert len(info["traces"]) >= 6
    assert second_id in page.url
    shot(page, "compare")

    # Reload a deep link: the server serves the app for it.
    page.goto(first_url)
    wait_for_results(page)
    assert_plot_has_data(page, "plot-per-image")

    # --- the HTML label is text everywhere it appears ---------------------------------------
    page.goto(server.url + "/")
    wait_ready(page)
    expect(page.locator("#projects-table")).to_contain_text(f"E2E {XSS}")
    assert page.locator("main img").count() == 0
    shot(page, "projects")


def check_analysis_view(page):
    for plot_id in ANALYSIS_PLOTS:
        assert_plot_has_data(page, plot_id)
    arrows = plot_info(page, "plot-image-arrows")
    assert arrows["images"] == 1, "the inspected image is drawn under its residual arrows"
    # the arrows' canvas lies over the plot layer (the image), under the legend and hover layer
    layered = page.evaluate("""() => { const el = document.getElementById('plot-image-arrows');
      const c = el.querySelector('canvas.marks-layer'), svgs = [...el.querySelectorAll('.svg-container > svg.main-svg')];
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let painted = 0;
      for (let i = 3; i < d.length; i += 4) if (d[i]) painted++;
      const after = (a, b) => !!(a.compareDocumentPosition(b) & Node.DOCUMENT_POSITION_FOLLOWING);   // b after a
      const layer = (sel) => svgs.find((s) => s.querySelector(sel));
      return { over: after(layer('.cartesianlayer .scatterlayer'), c), under: after(c, layer('.legend')) && after(c, layer('.hoverlayer')),
               painted, marks: Number(el.dataset.marks) }; }""")
    assert layered["over"] and layered["under"], layered
    assert layered["marks"] == arrows["traces"][1]["n"] and layered["painted"] > 10 * layered["marks"], layered
    check_canvas_marks(page)
    expect(page.locator("#intrinsics-table tbody tr")).to_have_count(5)
    expect(page.locator("#tests-table")).to_contain_text("Geary")
    expect(page.locator("#tests-table")).to_contain_text("Henze-Zirkler")
    expect(page.locator("#R-matrix td")).to_have_count(4)
    expect(page.locator("#range-formula")).to_contain_text("sigma(r) =")
    expect(page.locator("#R-written")).to_contain_text("R(r) =")
    expect(page.locator("#rms-hint")).not_to_be_empty()
    expect(page.locator("#alternatives-table")).to_contain_text("constant")
    # ranked as the fit ranks them (QAIC), each form's delta and bootstrap pick rate from the API
    alts = page.request.get(page.url.replace("/analyses/", "/api/analyses/") + "/range-plot").json()["alternatives"]
    head = page.locator("#alternatives-table thead").text_content()   # (innerText is empty off screen: content-visibility)
    assert "ΔQAIC" in head and "QAIC weight" in head and "picked in image resamples" in head, head
    for alt in (a for a in alts if "skipped" not in a):
        cells = page.locator("#alternatives-table tbody tr", has_text=alt["formula"]).locator("td").all_text_contents()
        assert float(cells[2]) == pytest.approx(alt["delta_qaic"], rel=5e-3, abs=5e-4), (alt["form"], cells)
        assert cells[4] == f"{round(100 * alt['selection_frequency'])}%", (alt["form"], cells)
    # The image really loads (not a broken <image> under the arrows).
    src = page.evaluate("() => document.getElementById('plot-image-arrows').layout.images[0].source")
    assert page.request.get(page.url.split("/analyses/")[0] + src).status == 200


def check_canvas_marks(page):
    """The whole-imager field draws an arrow and a point per corner on its canvas, the u-v scatter
    a point per corner the group sends; the legend entries switch them off and on."""
    api = "() => location.pathname.replace('/analyses/', '/api/analyses/')"
    n_corners = page.evaluate(f"async () => (await (await fetch(({api})() + '/residuals')).json()).u_px.length")
    n_scatter = page.evaluate(f"async () => (await (await fetch(({api})() + '/groups/0')).json()).scatter.du_px.length")
    assert n_corners > 0 and n_scatter > 0
    # oracle: the API's own counts (segments + points for the field)
    assert plot_info(page, "plot-field")["marks"] == 2 * n_corners
    assert plot_info(page, "plot-scatter")["marks"] == n_scatter
    assert all(t["type"] != "scattergl" for t in plot_info(page, "plot-field")["traces"] + plot_info(page, "plot-scatter")["traces"])
    corner_entry = page.locator("#plot-field .legend .traces").nth(1)
    corner_entry.click()
    page.wait_for_function(f"() => document.getElementById('plot-field').dataset.marks === String({n_corners})")
    corner_entry.click()
    page.wait_for_function(f"() => document.getElementById('plot-field').dataset.marks === String({2 * n_corners})")
