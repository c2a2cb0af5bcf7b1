"""Helpers for the browser tests: what a plot holds, waiting for views, synthetic images."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ANALYSIS_TIMEOUT_MS = 240_000   # a deadline on a shared 2-core machine, not a timing assertion

# Every plot of the analysis view, by element id.
ANALYSIS_PLOTS = ["plot-per-image", "plot-image-arrows", "plot-field", "plot-regions", "plot-hist-u", "plot-hist-v",
                  "plot-scatter", "plot-qq", "plot-sigma-range"]

_PLOT_JS = """(id) => {
  const el = document.getElementById(id);
  if (!el) return null;
  const count = (a) => Array.isArray(a) ? a.flat(Infinity).filter((v) => v !== null && v !== undefined).length : 0;
  const traces = (el.data || []).map((t) => ({ type: t.type, name: t.name, n: count(t.type === "heatmap" ? t.z : t.y ?? t.x) }));
  return { container: !!el.querySelector(".plot-container"), traces,
           canvas: !!el._canvasMarks, marks: Number(el.dataset.marks || 0),
           images: ((el.layout || {}).images || []).length, title: ((el.layout || {}).title || {}).text || "" };
}"""


def plot_info(page, plot_id: str) -> dict | None:
    return page.evaluate(_PLOT_JS, plot_id)


def assert_plot_has_data(page, plot_id: str, min_points: int = 1) -> dict:
    info = plot_info(page, plot_id)
    assert info is not None, f"#{plot_id} is not on the page"
    assert info["container"], f"#{plot_id} was not drawn by plotly (no .plot-container)"
    assert info["traces"], f"#{plot_id} has no traces"
    if info["canvas"]:   # its marks are drawn on a canvas in the plot (frontend/js/canvas_layer.js)
        assert info["marks"] >= min_points, f"#{plot_id} drew {info['marks']} marks on its canvas: {info}"
    else:
        assert info["traces"][0]["n"] >= min_points, f"#{plot_id}'s first trace has {info['traces'][0]['n']} points: {info}"
    return info


def wait_ready(page, timeout: int = 30_000):
    page.wait_for_selector("main[data-ready=true]", timeout=timeout)


def run_on_dashboard(page, servers, script: str):
    """The result of `script` (an async function) run on the projects page of a fresh server,
    where the app's modules load from /static as the dashboard loads them."""
    page.goto(servers(False).url + "/")
    wait_ready(page)
    return page.evaluate(script)


def wait_for_results(page):
    """On /analyses/{id}: until the result sections are drawn (the analysis may still be running)."""
    page.wait_for_selector("#s-range", timeout=ANALYSIS_TIMEOUT_MS)
    wait_ready(page, ANALYSIS_TIMEOUT_MS)
    page.wait_for_function("() => document.getElementById('plot-image-arrows')?.querySelector('.plot-container')",
                           timeout=30_000)


def write_demo_images(folder: Path, n_per_session: int = 4, seed: int = 11) -> list[dict]:
    """Rendered synthetic board images at three ranges: [{"label", "range_cm", "files": [Path]}]."""
    from camsensor.core.synthetic import demo_sessions

    sessions, _truth = demo_sessions(np.random.default_rng(seed), n_per_session=n_per_session)
    out = []
    for s in sessions:
        d = folder / s["label"]
        d.mkdir(parents=True, exist_ok=True)
        files = []
        for name, data in s["images"]:
            (d / name).write_bytes(data)
            files.append(d / name)
        out.append({"label": s["label"], "range_cm": s["range_cm"], "files": files, "board": s["board"]})
    return out


def demo_server(servers, timeout_s: float = 300):
    """The demo server once the demo project has a succeeded analysis. The server is shared by the
    tests of a session: others add analyses to the demo project and cancel some, so its latest
    analysis need not be the demo's own (`demo_analysis_id` gives the demo's own)."""
    import time

    server = servers(True)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        project = _demo_project(server)          # None until the demo is seeded
        states = [a["state"] for a in server.api(f"/api/projects/{project['id']}/analyses")] if project else []
        if "succeeded" in states:
            return server
        assert states[-1:] != ["failed"], "the demo analysis failed"   # newest first: the last is the demo's own
        time.sleep(0.5)
    raise AssertionError("the demo analysis did not finish in time")


def _demo_project(server) -> dict | None:
    return next((p for p in server.api("/api/projects") if p["name"].startswith("Demo")), None)


def demo_analysis_id(server) -> int:
    """The demo project's oldest succeeded analysis (the list is newest first): the demo's own."""
    analyses = server.api(f"/api/projects/{_demo_project(server)['id']}/analyses")
    return [a for a in analyses if a["state"] == "succeeded"][-1]["id"]
