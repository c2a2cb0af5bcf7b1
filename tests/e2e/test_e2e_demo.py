"""A fresh server with the demo: every plot shows before any upload. Also the project list
(create, rename, delete with confirmation), zoom that survives updates, hints, and cancel."""

from __future__ import annotations

import pytest
from e2e_helpers import ANALYSIS_PLOTS, assert_plot_has_data, demo_server, wait_for_results, wait_ready
from playwright.sync_api import TimeoutError as PlaywrightTimeoutError
from playwright.sync_api import expect

pytestmark = pytest.mark.browser
DEMO = "Demo: paper-like camera"


@pytest.fixture(scope="module")
def server(servers):
    return demo_server(servers, timeout_s=240)


def test_demo_shows_every_plot(page, server, shot):
    page.goto(server.url + "/")
    wait_ready(page)
    shot(page, "demo-projects")
    page.get_by_role("link", name=DEMO).click()
    wait_ready(page)
    expect(page.locator("#sessions-table tbody tr")).to_have_count(3)
    shot(page, "demo-project")

    page.locator("#analyses-table a").last.click()   # the demo's own analysis (other tests add newer ones)
    wait_for_results(page)
    for plot_id in ANALYSIS_PLOTS:
        assert_plot_has_data(page, plot_id)
    n_used = page.evaluate("() => document.getElementById('plot-per-image').data.reduce((n, t) => n + t.y.length, 0)")
    assert n_used == 36
    # the start time in the lead is written once the page is idle; oracle: the browser's own date format
    page.wait_for_function("() => document.querySelector('p.lead time')?.textContent")
    started = page.evaluate("""() => { const t = document.querySelector('p.lead time');
        return [t.textContent, new Date(t.getAttribute('datetime')).toLocaleString(), t.parentNode.textContent]; }""")
    assert started[0] == started[1] and f"started {started[1]}" in started[2]
    shot(page, "demo-analysis")

    # Worst first: the first category is the largest RMS.
    page.check("#sort-worst")
    order = page.evaluate("""() => { const el = document.getElementById('plot-per-image');
        const rms = new Map(el.data.flatMap((t) => t.x.map((x, i) => [x, t.y[i]])));
        return el.layout.xaxis.categoryarray.map((x) => rms.get(x)); }""")
    assert order == sorted(order, reverse=True)

    # Zoom survives an update (stable uirevision): drag-zoom with the mouse, then change the arrow scale.
    drag = page.locator("#plot-image-arrows .nsewdrag")
    drag.scroll_into_view_if_needed()
    box = drag.bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.3)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.6, box["y"] + box["height"] * 0.6, steps=8)
    page.mouse.up()
    xrange = "() => document.getElementById('plot-image-arrows')._fullLayout.xaxis.range.map(Math.round)"
    page.wait_for_function(f"() => ({xrange})()[0] > 50")
    zoomed = page.evaluate(xrange)
    page.evaluate("""() => { const s = document.getElementById('arrow-scale'); s.value = '1'; s.dispatchEvent(new Event('input')); }""")
    page.wait_for_function("() => document.getElementById('plot-image-arrows').layout.title.text.includes('× 10')")
    assert page.evaluate(xrange) == zoomed

    # Clicking a bar opens that image.
    clicked = page.evaluate("""() => { const el = document.getElementById('plot-per-image');
        const t = el.data[2]; el.emit('plotly_click', {points: [{customdata: t.customdata[0], x: t.x[0]}]});
        return t.customdata[0][1]; }""")
    assert clicked.startswith("120-150cm")
    expect(page.locator("#inspector h3")).to_have_text(clicked)

    # The regional map switches statistic.
    page.select_option("#region-stat", "sigma")
    page.wait_for_function("() => document.getElementById('plot-regions').layout.title.text.includes('σ per axis')")
    assert_plot_has_data(page, "plot-regions")

    # The far band's normality is rejected (heavy tails): the hint says why in words.
    page.locator("#group-tab-2").click()
    expect(page.locator("#normality-hint")).to_contain_text("Heavy tails")
    expect(page.locator("#tests-table tr.reject").first).to_be_visible()
    shot(page, "demo-analysis-far-group")

    # Sessions of the demo show their images with detection status.
    page.goto(server.url + "/")
    wait_ready(page)
    page.get_by_role("link", name=DEMO).click()
    wait_ready(page)
    page.locator("#sessions-table a").first.click()
    wait_ready(page)
    expect(page.locator("#images-table tbody tr")).to_have_count(12)
    expect(page.locator("#detection-summary")).to_have_text("12 images: 12 corners found.")
    shot(page, "demo-session")


def test_projects_create_rename_delete(page, server):
    page.goto(server.url + "/")
    wait_ready(page)
    page.fill("input[name=name]", "Temporary camera")
    page.get_by_role("button", name="Create project").click()
    page.wait_for_url("**/projects/*")
    expect(page.locator("h1")).to_have_text("Temporary camera")
    page.get_by_role("link", name="Projects").first.click()
    wait_ready(page)
    row = page.locator("#projects-table tr", has_text="Temporary camera")
    row.get_by_role("button", name="Rename").click()
    page.get_by_label("New name for Temporary camera").fill("Renamed camera")
    page.get_by_role("button", name="Save").click()
    row = page.locator("#projects-table tr", has_text="Renamed camera")
    expect(row).to_have_count(1)
    # Delete asks first; Cancel (or Escape) keeps the project.
    row.get_by_role("button", name="Delete").click()
    dialog = page.locator("dialog.confirm")
    expect(dialog).to_contain_text("Renamed camera")
    page.keyboard.press("Escape")
    expect(dialog).to_have_count(0)
    expect(row).to_have_count(1)
    row.get_by_role("button", name="Delete").click()
    dialog.get_by_role("button", name="Delete").click()
    expect(page.locator("#projects-table tr", has_text="Renamed camera")).to_have_count(0)
    expect(page.locator("#projects-table")).to_contain_text(DEMO)


def test_start_and_cancel(page, server, shot):
    page.problems.allow("/cancel")   # the job may end before the click lands: a 409, shown in words
    project_id = server.api("/api/projects")[-1]["id"]
    page.goto(f"{server.url}/projects/{project_id}")
    wait_ready(page)
    page.select_option("select[name=model]", "opencv5")
    page.select_option("select[name=range_bins_mode]", "count")
    page.fill("input[name=range_bins_count]", "4")
    page.get_by_role("button", name="Start analysis").click()
    page.wait_for_url("**/analyses/*")
    page.wait_for_selector("#cancel-analysis, #s-range")   # running (with its cancel button), or done already
    cancel = page.locator("#cancel-analysis")
    try:
        if not cancel.count():
            raise PlaywrightTimeoutError("done")
        with page.expect_response(lambda r: r.request.method == "POST" and r.url.endswith("/cancel")):
            cancel.click()
    except PlaywrightTimeoutError:
        pytest.skip("the analysis ended before its cancel button could be clicked (a race, not a failure)")
    page.wait_for_selector("#s-range, .state-cancelled", timeout=120_000)
    if page.locator(".state-cancelled").count():
        expect(page.locator("#analysis-status")).to_contain_text("cancelled by the user")
        expect(page.locator("#rerun")).to_be_visible()
        shot(page, "analysis-cancelled")
    else:   # the click landed after the job had finished: the server must say so, not cancel silently
        analysis_id = int(page.url.rstrip("/").rsplit("/", 1)[1])
        assert server.api(f"/api/analyses/{analysis_id}")["state"] == "succeeded"
        assert_plot_has_data(page, "plot-sigma-range")
        pytest.skip("the analysis succeeded before the cancel reached the server (a race, not a failure)")


# Every cell of a row spans the row's full height (its bottom border lines up with the others'),
# and long notes are cut to two lines inside their cell, with the full text in its tooltip.
_ROW_BOXES_JS = """() => [...document.querySelectorAll('#projects-table tbody tr')].map((tr) => {
  const r = tr.getBoundingClientRect(), notes = tr.querySelector('td.notes');
  return { cells: [...tr.cells].map((td) => { const b = td.getBoundingClientRect(); return [b.top - r.top, b.bottom - r.bottom]; }),
           display: getComputedStyle(notes).display, clampHeight: notes.firstElementChild.getBoundingClientRect().height,
           lineHeight: parseFloat(getComputedStyle(notes.firstElementChild).lineHeight), title: notes.firstElementChild.title,
           text: notes.textContent, columns: document.querySelectorAll('#projects-table thead th').length,
           numbers: [...tr.querySelectorAll('td.num')].map((td) => td.textContent) };
})"""


def test_project_rows_line_up_with_long_notes(page, server):
    page.goto(server.url + "/")
    wait_ready(page)
    rows = page.evaluate(_ROW_BOXES_JS)
    demo = next(r for r in rows if len(r["text"]) > 100)   # the demo's notes run to several lines
    for row in rows:
        assert len(row["cells"]) == row["columns"] and all(n.isdigit() for n in row["numbers"]) and len(row["numbers"]) == 2, row
        assert row["display"] == "table-cell"
        assert all(abs(top) < 1 and abs(bottom) < 1 for top, bottom in row["cells"]), row["cells"]
    assert demo["clampHeight"] <= 2 * demo["lineHeight"] + 1, demo
    assert demo["title"] == demo["text"]
