"""The dashboard's second round, in a real browser on the demo: every route at 390 px without sideways
scroll; thumbnails with corners; the per-image table and the draggable exclusion threshold; board
poses; coverage; honest figures (truth, shared histogram range, every scatter point inside the axes);
export buttons with their options; the analysis form's new options."""

from __future__ import annotations

import time

import pytest
from e2e_helpers import assert_plot_has_data, demo_server, wait_for_results, wait_ready
from playwright.sync_api import TimeoutError as PlaywrightTimeoutError
from playwright.sync_api import expect

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def server(servers):
    return demo_server(servers)


def _ids(server):
    project = server.api("/api/projects")[0]
    analyses = server.api(f"/api/projects/{project['id']}/analyses")
    done = [a for a in analyses if a["state"] == "succeeded"]
    sessions = server.api(f"/api/projects/{project['id']}/sessions")
    return project["id"], done[-1]["id"], sessions[0]["id"], done


def test_every_route_fits_390_px(browser, server, shot):
    import json
    import urllib.request

    project_id, analysis_id, session_id, done = _ids(server)
    if len(done) < 2:   # the compare page needs two analyses
        req = urllib.request.Request(f"{server.url}/api/analyses/{analysis_id}/rerun", data=b"{}", method="POST",
                                     headers={"Content-Type": "application/json"})
        second = json.loads(urllib.request.urlopen(req, timeout=10).read())["id"]
        deadline = time.monotonic() + 240
        while server.api(f"/api/analyses/{second}")["state"] not in ("succeeded", "failed") and time.monotonic() < deadline:
            time.sleep(0.5)
        done = [server.api(f"/api/analyses/{analysis_id}"), server.api(f"/api/analyses/{second}")]
    routes = {"projects": "/", "project": f"/projects/{project_id}", "session": f"/sessions/{session_id}",
              "analysis": f"/analyses/{analysis_id}", "compare": f"/compare?a={done[0]['id']}&b={done[1]['id']}",
              "simulations": "/simulations", "not-found": "/no/such/page"}
    context = browser.new_context(viewport={"width": 390, "height": 844})
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        for name, path in routes.items():
            page.goto(server.url + path)
            wait_ready(page, 120_000)
            if name == "analysis":
                wait_for_results(page)
            try:   # plots resize after their first draw: wait until the page fits (or the deadline)
                page.wait_for_function("() => document.scrollingElement.scrollWidth <= 391", timeout=30_000)
            except PlaywrightTimeoutError:
                pass   # the assertion below says by how much
            width = page.evaluate("document.scrollingElement.scrollWidth")
            assert width <= 391, f"{path} scrolls sideways at 390 px: scrollWidth {width}"
            # table cells never wrap one letter per line: every visible cell is at least 3 rem wide
            narrow = page.evaluate("""() => [...document.querySelectorAll('main td')].filter((td) => {
                const r = td.getBoundingClientRect(); return r.width > 0 && r.width < 42 && td.textContent.trim().length > 3; }).length""")
            assert narrow == 0, f"{path}: {narrow} table cells squeezed below 42 px"
            shot(page, f"narrow-390-{name}")
        # the plots shrank to the screen
        page.goto(server.url + routes["analysis"])
        wait_for_results(page)
        plot_width = page.evaluate("document.getElementById('plot-per-image').getBoundingClientRect().width")
        assert 250 < plot_width <= 390
    finally:
        context.close()
    assert not errors, errors


def test_session_page_thumbnails_order_and_badges(page, server, shot):
    _project_id, _analysis_id, session_id, _ = _ids(server)
    page.goto(f"{server.url}/sessions/{session_id}")
    wait_ready(page)
    rows = page.locator("#images-table tbody tr")
    expect(rows).to_have_count(12)
    names = page.locator("#images-table tbody td.name > a").all_text_contents()
    assert names == sorted(names) and len(names) == 12
    # every thumbnail loads (a JPEG preview rendered in a worker, corners drawn)
    page.wait_for_function("() => [...document.querySelectorAll('#images-table img.thumb')].every((i) => i.complete && i.naturalWidth > 0)",
                           timeout=60_000)
    sizes = page.evaluate("() => [...document.querySelectorAll('#images-table img.thumb')].map((i) => [i.naturalWidth, i.naturalHeight])")
    assert sizes == [[160, 120]] * 12
    # no nested scroll box: the 12th row is inside the page, not cut by an inner scroll area
    assert page.evaluate("() => !document.querySelector('#images-box .scroll')")
    distances = page.locator("#images-table td.distance").all_text_contents()
    assert all(d.endswith(" m") and 0.55 <= float(d[:-2]) <= 0.95 for d in distances), distances
    # coverage: four bars and an occupancy map with all 12 x 54 corners
    expect(page.locator(f"#bars-{session_id} .cov-bar")).to_have_count(4)
    info = assert_plot_has_data(page, f"plot-occupancy-{session_id}")
    total = page.evaluate(f"() => document.getElementById('plot-occupancy-{session_id}').data[0].z.flat().reduce((a, b) => a + b, 0)")
    assert total == 12 * 54, info
    shot(page, "session-thumbnails")


def test_per_image_table_threshold_drag_exclude_and_rerun(page, server, shot):
    _project_id, analysis_id, _session_id, _ = _ids(server)
    page.goto(f"{server.url}/analyses/{analysis_id}")
    wait_for_results(page)
    table = page.locator("#per-image-table tbody tr")
    expect(table).to_have_count(36)
    # sort by RMS (descending on the second click)
    page.click("#per-image-table th button[data-sort=rms_px]")
    page.click("#per-image-table th button[data-sort=rms_px]")
    rms = [float(t) for t in page.locator("#per-image-table tbody td:nth-child(4)").all_text_contents()]
    assert rms == sorted(rms, reverse=True)
    start = float(page.input_value("#rms-threshold"))
    assert start >= max(rms)   # the demo has no outlying image: nothing above at first
    # drag the red threshold line down to about the middle of the bars
    line = page.locator("#plot-per-image .shapelayer path[data-index='1']")
    line.scroll_into_view_if_needed()
    box = line.bounding_box()
    x, y = box["x"] + box["width"] * 0.5, box["y"] + box["height"] / 2
    page.mouse.click(x, y)   # a click activates the editable line, then it drags
    page.wait_for_function("() => document.getElementById('plot-per-image')._fullLayout._activeShapeIndex === 1")
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x, y + 40, steps=5)
    page.mouse.move(x, y + 80, steps=5)
    page.mouse.up()
    page.wait_for_function(f"() => Number(document.getElementById('rms-threshold').value) < {start * 0.9}")
    value = float(page.input_value("#rms-threshold"))
    n_above = sum(r > value for r in rms)
    assert 0 < n_above < 36
    expect(page.locator("#threshold-count")).to_contain_text(f"{n_above} of 36 images above")
    expect(page.locator("#per-image-table tbody tr.above")).to_have_count(n_above)
    shot(page, "per-image-threshold")
    with page.expect_response(lambda r: r.request.method == "PATCH" and r.url.endswith("/images")) as answer:
        page.click("#exclude-above")   # one request for all of them (PATCH /api/projects/{id}/images)
    assert answer.value.ok, answer.value.text()
    excluded = [im["id"] for im in answer.value.json()]
    assert len(excluded) == n_above and all(im["excluded"] for im in answer.value.json())
    expect(page.locator("#bulk-message")).to_contain_text(f"{n_above} image")
    page.click("#bulk-rerun")
    page.wait_for_url(lambda url: f"/analyses/{analysis_id}" not in url, timeout=30_000)
    wait_for_results(page)
    used = page.evaluate("() => document.getElementById('plot-per-image').data.reduce((n, t) => n + t.y.length, 0)")
    assert used == 36 - n_above
    # put them back for the other tests (one request; evaluate waits for its answer)
    status = page.evaluate(f"""() => fetch('/api/projects/{_project_id}/images', {{method: 'PATCH',
        headers: {{'Content-Type': 'application/json'}}, body: JSON.stringify({{image_ids: {excluded}, excluded: false}})}})
        .then((r) => r.status)""")
    assert status == 200


def test_poses_truth_honest_axes_downloads(page, server, shot):
    _project_id, analysis_id, _session_id, _ = _ids(server)
    page.goto(f"{server.url}/analyses/{analysis_id}")
    wait_for_results(page)
    # poses: 36 boards, one per used image, coloured by session, in a projected 3-D view (plain
    # scatter traces: no WebGL, no plotly 3-D traces) that the sliders turn
    page.wait_for_function("() => document.getElementById('plot-poses')?.querySelector('.plot-container')")
    assert page.get_attribute("#plot-poses", "data-view") == "projected"
    poses = """() => document.getElementById('plot-poses').data.filter((t) => t.meta === 'boards')
        .map((t) => ({ session: t.legendgroup, color: t.fillcolor, x: t.x, names: [...new Set(t.customdata.filter((n) => n))] }))"""
    traces = page.evaluate(poses)
    res = page.evaluate(f"() => fetch('/api/analyses/{analysis_id}/result').then((r) => r.json())")
    used = sorted(r["name"] for r in res["images"] if r.get("T_cam_board"))
    assert len(used) == 36 and sorted(n for t in traces for n in t["names"]) == used
    session_of = {r["name"]: r["session"] for r in res["images"]}
    assert all(session_of[n] == t["session"] for t in traces for n in t["names"])
    assert len({t["session"] for t in traces}) == len(traces) == len({t["color"] for t in traces}) > 1
    assert not page.evaluate("() => document.querySelector('#plot-poses canvas.gl-canvas, #plot-poses .gl-container canvas')")
    page.fill("#poses-azimuth", "90")
    page.dispatch_event("#poses-azimuth", "input")
    page.wait_for_function("() => document.getElementById('plot-poses').dataset.azimuth === '90'")
    page.wait_for_function("(x) => JSON.stringify(document.getElementById('plot-poses').data.find((t) => t.meta === 'boards').x) !== JSON.stringify(x)",
                           arg=traces[0]["x"])
    page.locator("#s-poses").scroll_into_view_if_needed()
    shot(page, "poses")
    # truth dashed on sigma(range), the rendered-data note, no capture advice
    truth = page.evaluate("() => document.getElementById('plot-sigma-range').data.find((t) => t.name === 'truth (rendered)')")
    assert truth and truth["line"]["dash"] == "dash" and len(truth["x"]) > 10
    assert abs(truth["y"][0] - (0.76 - 0.45 * truth["x"][0])) < 1e-6
    expect(page.locator("#rendered-note")).to_be_visible()
    assert "blur" not in page.text_content("#rms-hint").replace("focus, blur and lighting advice does not apply", "")
    assert "motion blur" not in page.text_content("#s-images .intro")
    # notes about the fit are not shown as warnings
    assert page.locator("#range-warnings").count() == 0 or "chi2/dof" not in page.text_content("#range-warnings")
    # u and v histograms share their x range; the scatter's axes hold every plotted point
    ru = page.evaluate("() => document.getElementById('plot-hist-u').layout.xaxis.range")
    rv = page.evaluate("() => document.getElementById('plot-hist-v').layout.xaxis.range")
    assert ru == rv
    inside = page.evaluate("""() => { const el = document.getElementById('plot-scatter'); const m = el._canvasMarks[0];
        const [x0, x1] = el.layout.xaxis.range, [y0, y1] = el.layout.yaxis.range;
        return m.x.every((x, i) => x >= x0 && x <= x1 && m.y[i] >= Math.min(y0, y1) && m.y[i] <= Math.max(y0, y1)); }""")
    assert inside
    # downloads: six formats incl. mrcal; ROS camera name and ORB-SLAM3 fps go into the links
    for fmt in ("json", "ros", "opencv", "orbslam3", "kalibr", "mrcal"):
        expect(page.locator(f"#download-{fmt}")).to_be_visible()
    page.fill("#ros-camera-name", "left_cam")
    page.fill("#orbslam3-fps", "20")
    assert "camera_name=left_cam" in page.get_attribute("#download-ros", "href")
    assert "fps=20" in page.get_attribute("#download-orbslam3", "href")
    with page.expect_download() as dl:
        page.click("#download-ros")
    assert "camera_name: left_cam" in open(dl.value.path()).read()
    page.locator("#s-downloads").scroll_into_view_if_needed()
    shot(page, "downloads")


def test_project_form_options_and_coverage(page, server, shot):
    project_id, _analysis_id, _session_id, _ = _ids(server)
    page.goto(f"{server.url}/projects/{project_id}")
    wait_ready(page)
    assert "radtan" in page.locator("select[name=model] option").all_text_contents()[1]
    for v in ("k3", "k2", "tangential", "principal_point"):
        expect(page.locator(f"#fix-{v}")).to_be_visible()
    expect(page.locator("#board-warp")).to_be_visible()
    # the request carries fix and board_warp only when set
    sent = []
    page.on("request", lambda r: sent.append(r.post_data_json) if r.method == "POST" and r.url.endswith("/analyses") else None)
    page.route("**/api/projects/*/analyses", lambda route: route.fulfill(status=422, content_type="application/json",
                                                                        body='{"detail": "stubbed"}') if route.request.method == "POST" else route.continue_())
    page.problems.allow("/analyses")
    page.click("form[aria-label='Analysis options'] button[type=submit]")
    expect(page.locator(".notice.error")).to_contain_text("stubbed")
    page.check("#fix-k3")
    page.check("#board-warp")
    with page.expect_request(lambda r: r.method == "POST" and r.url.endswith("/analyses")):
        page.click("form[aria-label='Analysis options'] button[type=submit]")
    assert "fix" not in sent[0] and "board_warp" not in sent[0]
    assert sent[1]["fix"] == ["k3"] and sent[1]["board_warp"] is True
    # coverage: three sessions with four bars each and a suggestion list or an all-good line
    expect(page.locator("#coverage-box .cov-card")).to_have_count(3)
    expect(page.locator("#coverage-box .cov-bar")).to_have_count(12)
    assert "distances use the calibrated camera of analysis" in page.text_content("#distance-basis")
    page.locator("#s-coverage").scroll_into_view_if_needed()
    shot(page, "project-coverage")
