"""The dashboard's third round, in a real browser on the demo: every plot keeps its drawing area at
390 px (measured from plotly's own layout), titles never run under legends; no stale view after
exclude, include, use this copy, split, delete and re-run; plain words on every rendered page."""

from __future__ import annotations

import re

import pytest
from camsensor.core.board import BoardSpec
from e2e_helpers import demo_server, wait_for_results, wait_ready, write_demo_images
from playwright.sync_api import expect

pytestmark = pytest.mark.browser

# Each plot's drawing area (plotly's _fullLayout._size, the axes' box) and the boxes of its title
# and legend, in page pixels.
_PLOT_BOXES_JS = """() => [...document.querySelectorAll('main .js-plotly-plot')].filter((el) => el._fullLayout).map((el) => {
  const box = (sel) => { const n = el.querySelector(sel); if (!n) return null; const r = n.getBoundingClientRect();
    return r.width > 0 ? {left: r.left, right: r.right, top: r.top, bottom: r.bottom} : null; };
  const s = el._fullLayout._size, r = el.getBoundingClientRect();
  return {id: el.id, divW: r.width, w: s.w, h: s.h,
          area: {left: r.left + s.l, right: r.left + s.l + s.w, top: r.top + s.t, bottom: r.top + s.t + s.h},
          title: box('.gtitle'), legend: box('.legend .bg') || box('.legend')};
})"""


def _overlap(a, b, slack=1.0) -> bool:
    return bool(a and b and a["left"] < b["right"] - slack and b["left"] < a["right"] - slack
                and a["top"] < b["bottom"] - slack and b["top"] < a["bottom"] - slack)


@pytest.fixture(scope="module")
def server(servers):
    return demo_server(servers)


def _demo(server):
    project = next(p for p in server.api("/api/projects") if p["name"].startswith("Demo"))
    done = [a for a in server.api(f"/api/projects/{project['id']}/analyses") if a["state"] == "succeeded"]
    return project["id"], done[0]["id"]


@pytest.mark.parametrize("width", [390, 1280])
def test_every_plot_keeps_its_drawing_area(browser, server, shot, width):
    _project_id, analysis_id = _demo(server)
    context = browser.new_context(viewport={"width": width, "height": 844 if width < 500 else 800})
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(f"{server.url}/analyses/{analysis_id}")
        wait_for_results(page)
        # every plot of the page drawn by plotly (the trust section's too)
        page.wait_for_function("""() => [...document.querySelectorAll('main .plot')].every((el) => el._fullLayout)""", timeout=120_000)
        plots = {p["id"]: p for p in page.evaluate(_PLOT_BOXES_JS)}
        assert len(plots) >= 12, sorted(plots)
        for pid, p in plots.items():
            assert not _overlap(p["title"], p["legend"]), f"{pid} at {width} px: the title runs under the legend {p}"
            assert not _overlap(p["legend"], p["area"], slack=3), f"{pid} at {width} px: the legend covers the drawing area {p}"
            # the drawing area keeps most of the plot's width (heat maps keep their aspect ratio; on
            # a wide screen a legend beside the plot may take its side)
            share = 0.55 if width > 500 or pid in ("plot-regions", "plot-projection-uncertainty") else 0.75
            assert p["w"] >= share * p["divW"], f"{pid} at {width} px: drawing area {p['w']:.0f} of {p['divW']:.0f} px"
        key = plots["plot-sigma-range"]
        assert key["w"] >= 300 and key["h"] >= 250, f"sigma(range) at {width} px: {key['w']:.0f} x {key['h']:.0f} px"
        page.locator("#plot-sigma-range").scroll_into_view_if_needed()
        shot(page, f"plots-{width}")
    finally:
        context.close()
    assert not errors, errors


def test_exclude_and_include_update_every_view(page, server, shot):
    project_id, analysis_id = _demo(server)
    page.goto(f"{server.url}/analyses/{analysis_id}")
    wait_for_results(page)
    # the inspector opens on the worst image; a threshold just below it puts that one image above
    worst = page.text_content("#inspector h3")
    rms = page.evaluate("() => document.getElementById('plot-per-image').data.flatMap((t) => t.y)")
    page.fill("#rms-threshold", f"{max(rms) * 0.999:.4f}")
    n = len(rms)   # the analysis' images (the shared demo project may have been re-run by other tests)
    expect(page.locator("#threshold-count")).to_contain_text(f"1 of {n} images above")
    expect(page.locator("#use-image")).to_be_checked()
    with page.expect_response(lambda r: r.request.method == "PATCH" and r.url.endswith("/images")) as answer:
        page.click("#exclude-above")
    assert answer.value.ok
    excluded_ids = [im["id"] for im in answer.value.json()]
    try:
        # the inspector's box, the table's row and the threshold's count follow without a reload
        expect(page.locator("#use-image")).not_to_be_checked()
        row = page.locator(f"#per-image-table tr[data-name='{worst}'] td.used")
        expect(row).to_contain_text("excluded from the next run")
        expect(page.locator("#threshold-count")).to_contain_text(f"0 of {n} images above")
        expect(page.locator("#exclude-above")).to_be_disabled()
        shot(page, "exclude-updates-inspector")
        # include it again from the inspector: the table follows
        with page.expect_response(lambda r: r.request.method == "PATCH" and "/api/images/" in r.url):
            page.check("#use-image")
        expect(row).not_to_contain_text("excluded from the next run")
        expect(page.locator("#threshold-count")).to_contain_text(f"1 of {n} images above")
        assert server.api(f"/api/images/{excluded_ids[0]}")["excluded"] is False
    finally:
        page.evaluate(f"""() => fetch('/api/projects/{project_id}/images', {{method: 'PATCH',
            headers: {{'Content-Type': 'application/json'}}, body: JSON.stringify({{image_ids: {excluded_ids}, excluded: false}})}})""")


def test_copy_split_delete_update_every_view(page, server, shot, tmp_path):
    sets = write_demo_images(tmp_path / "images", n_per_session=4, seed=23)
    near, far = sets[0], sets[2]
    page.goto(server.url + "/")
    wait_ready(page)
    page.fill("input[name=name]", "Stale views")
    page.click("form button[type=submit]")
    page.wait_for_url(re.compile(r"/projects/\d+$"))
    wait_ready(page)
    project_id = int(page.url.rsplit("/", 1)[1])

    def new_session(label, tagged):
        page.goto(f"{server.url}/projects/{project_id}")
        wait_ready(page)
        page.fill("input[name=label]", label)
        if tagged:
            page.fill("input[name=range_lo]", "60")
            page.fill("input[name=range_hi]", "90")
        board = BoardSpec.parse(near["board"]) if isinstance(near["board"], str) else BoardSpec.from_dict(near["board"])
        page.fill("input[name=cols]", str(board.cols))
        page.fill("input[name=rows]", str(board.rows))
        page.fill("input[name=square_mm]", f"{board.square_mm:g}")
        page.get_by_role("button", name="Create session").click()
        page.wait_for_url(re.compile(r"/sessions/\d+$"))
        wait_ready(page)
        return int(page.url.rsplit("/", 1)[1])

    def upload(files, n):
        page.set_input_files("#file-input", [str(f) for f in files])
        page.wait_for_function("(n) => [...document.querySelectorAll('#upload-table tr.upload-row')].filter((r) => r.dataset.status).length === n", arg=n)
        page.wait_for_selector("#detection-summary[data-pending='0']")

    try:
        _stale_views_walk(page, server, shot, project_id, new_session, upload, near, far)
    finally:   # the other tests see the demo project alone
        page.evaluate(f"() => fetch('/api/projects/{project_id}', {{method: 'DELETE'}}).then((r) => r.status)")


def _stale_views_walk(page, server, shot, project_id, new_session, upload, near, far):
    mixed = new_session("mixed", tagged=False)
    upload(near["files"] + far["files"], 8)
    expect(page.locator("#images-table tbody tr")).to_have_count(8)
    expect(page.locator("#detection-summary")).to_have_text("8 images: 8 corners found.")
    expect(page.locator("#split-session")).to_be_visible()

    # the same photo in a second session: "use this copy" moves the count without a reload
    again = new_session("again", tagged=True)
    upload(near["files"][:1], 1)
    expect(page.locator("#upload-table .also-in")).to_contain_text("also in session “mixed”")
    use = page.locator("button[id^=use-this-copy-]")
    expect(use).to_have_count(1)
    use.click()
    expect(page.locator("#images-table .dup-note")).to_contain_text("This copy counts.")
    shot(page, "use-this-copy")

    # delete that image: the list and the summary follow
    page.click("button[id^=delete-image-]")
    page.click("dialog.confirm button[value=yes]")
    expect(page.locator("#images-box")).to_contain_text("No images yet.")

    # split the untagged session: it lists what stays (nothing), the message names the new sessions
    page.goto(f"{server.url}/sessions/{mixed}")
    wait_ready(page)
    expect(page.locator("#split-session")).to_be_visible()
    page.click("#split-session")
    message = page.locator("#split-message")
    expect(message).to_contain_text("Created 2 sessions from the distances")
    expect(message).to_contain_text("4 images)")
    expect(page.locator("#images-box")).to_contain_text("No images yet.")
    expect(page.locator("#split-session")).to_have_count(0)
    shot(page, "after-split")
    # the project page lists the new sessions; deleting one updates its table and its coverage
    page.goto(f"{server.url}/projects/{project_id}")
    wait_ready(page)
    expect(page.locator("#sessions-table tbody tr")).to_have_count(4)
    expect(page.locator("#coverage-box .cov-card")).to_have_count(2)
    page.click("#sessions-table button[aria-label='Delete session again']")
    page.click("dialog.confirm button[value=yes]")
    expect(page.locator("#sessions-table tbody tr")).to_have_count(3)
    assert again not in [s["id"] for s in server.api(f"/api/projects/{project_id}/sessions")]


# snake_case words (field names), and words no sentence should hold
_FIELD_RE = re.compile(r"(?<![\w./-])[a-z][a-z0-9]*(?:_[a-z0-9]+)+(?![\w/-]|\.\w)")
_BAD_RE = re.compile(r"\b(null|undefined|NaN|\[object Object\])\b|\(s\)|\b1 (images|sessions|corners|files)\b")
_SAME_RANGE_RE = re.compile(r"(?<![\d.])(\d+(?:\.\d+)?)\s?[-–]\s?\1(?![\d.])\s?(cm|m)\b")
# the page's plain text: without code-like elements (formulas, parameter names), inputs and plots
_TEXT_JS = """() => { const main = document.querySelector('main').cloneNode(true);
  main.querySelectorAll('.mono, code, pre, input, select, textarea, .js-plotly-plot, .plot, script, style').forEach((n) => n.remove());
  return main.innerText; }"""


def test_rendered_pages_speak_plain_words(page, server):
    project_id, analysis_id = _demo(server)
    session_id = server.api(f"/api/projects/{project_id}/sessions")[0]["id"]
    names = {im["name"] for s in server.api(f"/api/projects/{project_id}/sessions") for im in server.api(f"/api/sessions/{s['id']}/images")}
    routes = ["/", f"/projects/{project_id}", f"/sessions/{session_id}", f"/analyses/{analysis_id}",
              f"/analyses/{analysis_id}/check", "/simulations"]
    for path in routes:
        page.goto(server.url + path)
        wait_ready(page, 120_000)
        if path.startswith("/analyses/") and not path.endswith("check"):
            wait_for_results(page)
        text = page.evaluate(_TEXT_JS)
        for name in names:
            text = text.replace(name, "")
        fields = sorted(set(_FIELD_RE.findall(text)))
        assert not fields, f"{path}: raw field names in the page's words: {fields}"
        bad = sorted({m.group(0) for m in _BAD_RE.finditer(text)})
        assert not bad, f"{path}: {bad}"
        same = [m.group(0) for m in _SAME_RANGE_RE.finditer(text)]
        assert not same, f"{path}: a range printed with equal ends: {same}"
