"""The first figure before plotly.js, in a real browser on the demo: a direct link to a finished
analysis draws its per-image bars as a still sketch from the data the HTML carried (no request for
it) while plotly.js is held back, and plotly's plot takes the sketch's place once plotly.js
arrives; a later in-app visit asks the server again."""

from __future__ import annotations

from urllib.parse import urlparse

import pytest
from e2e_helpers import demo_analysis_id, demo_server, wait_ready

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def server(servers):
    return demo_server(servers)


def test_the_first_figure_is_drawn_before_plotly_js(page, server):
    project = next(p for p in server.api("/api/projects") if p["name"].startswith("Demo"))
    analysis_id = demo_analysis_id(server)
    used = [r for r in server.api(f"/api/analyses/{analysis_id}/result")["images"] if isinstance(r.get("rms_px"), (int, float))]
    held, api_paths = [], []
    page.route("**/static/vendor/plotly.min.js", held.append)   # answered only when the test says so
    page.on("request", lambda r: api_paths.append(urlparse(r.url).path) if "/api/" in r.url else None)

    page.goto(f"{server.url}/analyses/{analysis_id}", wait_until="commit")
    page.wait_for_selector("#plot-per-image svg.sketch")
    assert held and page.evaluate("() => window.Plotly === undefined")
    # one bar per image with an RMS, each drawn with its height
    heights = page.eval_on_selector_all("#plot-per-image svg.sketch rect", "(rs) => rs.map((r) => Number(r.getAttribute('height')))")
    assert len(heights) == len(used) and min(heights) > 0
    # what the HTML carried was not asked for again
    base = f"/api/analyses/{analysis_id}"
    carried = {base, base + "/result", base + "/truth", base + "/export-support", f"/api/projects/{project['id']}"}
    assert not carried & set(api_paths), sorted(carried & set(api_paths))

    held[0].continue_()
    page.wait_for_function("""() => { const el = document.getElementById('plot-per-image');
        return el.querySelector('.plot-container') && !el.querySelector('svg.sketch') && el.data.flatMap((t) => t.y).length; }""")
    assert page.evaluate("() => document.getElementById('plot-per-image').data.flatMap((t) => t.y).length") == len(used)
    wait_ready(page)

    # the page's data serves the first view only: coming back in the app asks the server
    page.click(f"nav.crumbs a[href='/projects/{project['id']}']")
    wait_ready(page)
    api_paths.clear()
    page.go_back()
    page.wait_for_selector("#plot-per-image .plot-container")
    assert base + "/result" in api_paths
