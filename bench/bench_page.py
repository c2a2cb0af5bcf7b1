"""The dashboard at scale: time from navigation to every plot of /analyses/{id} drawn, in
headless Chromium, for an analysis of 200 images x 150 corners (30k residuals).

    python bench/bench_page.py [--images 200] [--loads 3] [--cold-runs 5] [--keep DIR]

The analysis: exact synthetic corners of a 15x10 chessboard (12 mm squares) seen by the
paper's camera (640x480, camsensor.core.synthetic) from random poses in three range bands
(60-90, 90-120, 120-150 cm), plus Gaussian noise sigma(range) = 0.76 - 0.45 r px, run through
the real pipeline (run_analysis). It is written into a fresh data dir the way a finished job
writes it (store.repo: project, sessions, images with small PNG files, create_analysis,
start_analysis, finish_analysis), then the real server (`camsensor serve`, in a subprocess)
serves it and Playwright drives Debian's /usr/bin/chromium.

Timed: from the start of navigation (performance.timeOrigin) until every plot div of the
analysis view (the 10 plots, the board poses included) has plotly's .plot-container and non-empty data, or for the plots that draw
their points on a canvas under the plot (canvas_layer.js), has drawn them (the e2e tests'
criterion), checked on every animation frame; plots are drawn one per task, the first screen's
first, and all of them without a scroll or any other action, so this is when the whole page is
drawn. Also: when plotly.js is ready (window.Plotly exists), when the numbers and tables are in
the page, and when the first screen's plots (those in the viewport at the top) are drawn. --cold-runs browser contexts each start with an empty cache (a cold load); the first
also reloads --loads - 1 times (warm loads) and its first load has the server parse the result
from SQLite. Then the way a visitor usually arrives, in one more new context: the projects page
first, then a link to the analysis (no reload: plotly.js is already running), timed from the
click, against a restarted server. Printed with each API call's payload: decoded (raw) size
and bytes on the wire (gzip, from the Resource Timing API), and the API's gzip level 5 against
level 9 on the residuals payload.

A direct link carries the first screen's data in its HTML (camsensor/api/page_data.py); the
table's last line is that HTML, on the wire and decoded.

Baselines, interleaved with the cold loads (each in a new context too, the same repeat policy,
the three sides in a rotating order from run 2 on: the page goes first in run 1, whose figures
the baselines draw):
"plotly.js alone", a bare HTML page (served by a plain static server in this process) that
loads the same plotly.js from the same server and draws the page's own 10 figures (their data
and layout as the page drew them, taken from the first load) into divs of the same sizes, one
per task, with their canvas points drawn by the dashboard's own canvas_layer.js, and nothing
else: no app, no API calls, no tables. Its time is what plotly.js needs on this machine at this
moment to start and draw these figures; the ratio page / plotly.js alone is what the dashboard
adds. And "the first figure alone": the same bare page with only the figure the dashboard showed
first. The page's first plot is the first figure on screen, plotly's or the still sketch
plots.js draws until plotly.js has drawn it (sketch.js).
Goals: the first plot at most 1.2x the first figure alone; all plots at most 1.1x plotly.js alone.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import gzip
import http.server
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
import zlib
from pathlib import Path

import numpy as np
from machine import cpu_model, reference_loop_s  # noqa: E402  (bench/ is the script folder)

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
PLOTS = ["plot-per-image", "plot-image-arrows", "plot-poses", "plot-field", "plot-regions", "plot-hist-u", "plot-hist-v",
         "plot-scatter", "plot-qq", "plot-sigma-range"]
TABLES = ["#intrinsics-table", "#per-image-table", "#tests-table", "#range-samples", "#alternatives-table"]
BANDS = (("60-90cm", (60, 90)), ("90-120cm", (90, 120)), ("120-150cm", (120, 150)))

# True once every plot is drawn with data; returns the time since navigation start (ms).
_ALL_DRAWN_JS = """(ids) => {
  const count = (a) => Array.isArray(a) ? a.flat(Infinity).filter((v) => v !== null && v !== undefined).length
                                        : (a && a.length) || 0;
  for (const id of ids) {
    const el = document.getElementById(id);
    if (!el || !el.querySelector('.plot-container') || !(el.data || []).length) return false;
    if (el._canvasMarks) { if (!(Number(el.dataset.marks) > 0)) return false; continue; }   // marks drawn on its canvas
    const t = el.data[0];
    if (!count(t.type === 'heatmap' ? t.z : (t.y ?? t.x))) return false;
  }
  return performance.now();
}"""




# When the numbers and tables (summary, per-image table, normality tests, sigma(range) samples)
# are all in the page; and, per plot, when plots.js finished drawing it (its "plot <id>" measure)
# and whether it is on the first screen (the viewport at the top of the page).
_TABLES_JS = """(sels) => sels.every((s) => document.querySelector(s)) ? performance.now() : false"""
_PER_PLOT_JS = """(ids) => ids.map((id) => {
  const el = document.getElementById(id), r = el.getBoundingClientRect();
  const m = performance.getEntriesByName(`plot ${id}`, 'measure')[0];
  return [id, r.top + window.scrollY < window.innerHeight, m ? m.startTime + m.duration : null];
})"""


# Every resource the page fetched, with its sizes and times (Resource Timing).
_RESOURCES_JS = """() => performance.getEntriesByType('resource').concat(performance.getEntriesByType('navigation'))
    .map((e) => ({name: e.name, transfer: e.transferSize, encoded: e.encodedBodySize, decoded: e.decodedBodySize,
                  start: e.startTime, end: e.responseEnd}))"""

# The page's figures as plotly.js holds them, with each plot div's size: the baseline's input.
_FIGURES_JS = """(ids) => ids.map((id) => { const el = document.getElementById(id);
  return {id, data: el.data, layout: el.layout, width: el.clientWidth, height: el.clientHeight,
          canvas: el._canvasMarks || null, canvasAbove: !!el._canvasAbove}; })"""

# The first plot of the page on screen: a figure drawn (plotly's, or the still sketch plots.js
# draws while plotly.js starts) -> [ms since navigation start, its id].
_FIRST_DRAWN_JS = """(ids) => { for (const id of ids) { const el = document.getElementById(id);
    if (el && (el.querySelector('svg.sketch') || (el.querySelector('.plot-container') && (el.data || []).length))) return [performance.now(), id]; }
  return false; }"""

# The baseline's criterion: every plot div drawn by plotly.js with its data, and the figures with
# canvas marks with their marks drawn (the page's criterion).
_ALONE_DRAWN_JS = """(ids) => ids.every((id) => { const el = document.getElementById(id);
  return el && el.querySelector('.plot-container') && (el.data || []).length && (!el._canvasMarks || Number(el.dataset.marks) > 0); })
  ? performance.now() : false"""


def plotly_alone_html(figures: list[dict], plotly_url: str, origin: str = "") -> str:
    """A page that loads plotly.js (async, as the dashboard does) and draws `figures` one per task,
    with the dashboard's plot config, and the canvas marks of those that have them (`canvas`,
    drawn by the dashboard's own canvas_layer.js, served beside this page), and nothing else.
    Layout images with a server-relative source (the inspector's photo) are fetched from
    `origin`, as the page fetches them."""
    figures = [{**f, "layout": {**f["layout"], "images": [
        {**im, "source": origin + im["source"]} if str(im.get("source", "")).startswith("/") else im
        for im in f["layout"]["images"]]}} if f["layout"].get("images") else f for f in figures]
    divs = "\n".join(f'<div id="{f["id"]}" style="width:{f["width"]}px;height:{f["height"]}px"></div>' for f in figures)
    figures_json = json.dumps(figures).replace("</", "<\\/")
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>plotly.js alone</title>
<link rel="icon" href="data:,"><script async src="{plotly_url}"></script>
<style>div {{ position: relative; }}</style></head><body>
{divs}
<script id="figures" type="application/json">{figures_json}</script>
<script type="module">
import {{ drawCanvasLayer }} from "./canvas_layer.js";
const figures = JSON.parse(document.getElementById("figures").textContent);
const config = {{responsive: true, displaylogo: false, scrollZoom: false, modeBarButtonsToRemove: ["select2d", "lasso2d"]}};
const nextTask = () => new Promise((resolve) => {{ const ch = new MessageChannel(); ch.port1.onmessage = () => resolve(); ch.port2.postMessage(null); }});
(async () => {{
  while (!window.Plotly) await new Promise((resolve) => setTimeout(resolve, 2));
  for (const f of figures) {{
    const el = document.getElementById(f.id);
    el._canvasMarks = f.canvas || null;
    el._canvasAbove = !!f.canvasAbove;
    await Plotly.react(el, f.data, f.layout, config);
    if (f.canvas) drawCanvasLayer(el);
    await nextTask();
  }}
}})();
</script></body></html>"""


def write_alone_page(directory: Path, name: str, figures: list[dict], plotly_url: str, origin: str) -> None:
    """plotly_alone_html(...) as directory/name, with the dashboard's canvas_layer.js beside it."""
    (directory / name).write_text(plotly_alone_html(figures, plotly_url, origin))
    shutil.copy(REPO / "frontend" / "js" / "canvas_layer.js", directory / "canvas_layer.js")


def static_server(directory: Path):
    """A plain HTTP server for the baseline page, in a thread of this process -> (server, url)."""
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(directory)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}"


# Records when window.Plotly first exists (ms since navigation start): the script has been
# fetched, compiled and run.
_PLOTLY_READY_JS = """window.__plotlyReadyMs = null;
(function tick() { if (window.Plotly) window.__plotlyReadyMs = performance.now(); else requestAnimationFrame(tick); })();"""


def build_analysis(n_images: int, seed: int = 0):
    """-> (board, [(label, range_cm, [(name, Detection)])], result document)."""
    from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
    from camsensor.core.board import BoardSpec
    from camsensor.core.detection import Detection
    from camsensor.core.synthetic import SigmaModel, default_camera, noisy_corners, project_corners, random_poses

    rng = np.random.default_rng(seed)
    board = BoardSpec.chessboard(15, 10, 12)
    camera = default_camera("paper")
    sigma = SigmaModel.linear(a_px_per_m=-0.45, b_px=0.76)
    sessions, images, per_session = [], [], []
    counts = [n_images // 3 + (1 if k < n_images % 3 else 0) for k in range(3)]
    for (label, band_cm), n in zip(BANDS, counts):
        band_m = (band_cm[0] / 100, band_cm[1] / 100)
        sessions.append(SessionInput(label, band_m))
        mine = []
        for i, T in enumerate(random_poses(board, camera, band_m, n, rng)):
            exact_px, ids, points_cam_m = project_corners(camera, board, T)
            noisy_px = noisy_corners(exact_px, np.linalg.norm(points_cam_m, axis=1), sigma, rng)
            name = f"{label}_{i:03d}.png"
            det = Detection(name=name, found=True, reason=None, image_size_px=camera.image_size_px,
                            corners_px=noisy_px, ids=ids, detector="given", square_px=None)
            images.append(ImageInput(name, label, det))
            mine.append((name, det))
        per_session.append((label, band_cm, mine))
    result = run_analysis(board, sessions, images, AnalysisOptions(model="paper"),
                          inputs={"board": board.to_dict(), "command": "bench_page"})
    return board, per_session, result


def write_store(data_dir: Path, board, per_session, result) -> int:
    """The analysis as a finished job leaves it; returns its id."""
    import cv2

    from camsensor.service.jobs.analysis_task import summary as _summary
    from camsensor.service.jobs.channel import json_safe
    from camsensor.store import Store, repo

    store = Store(data_dir)
    store.initialise()
    png = cv2.imencode(".png", np.full((480, 640), 128, np.uint8))[1].tobytes()
    with store.connect() as conn:
        project = repo.create_project(conn, "Bench: 200 images x 150 corners")
        for label, band_cm, mine in per_session:
            session = repo.create_session(conn, project["id"], label, band_cm, board)
            for k, (name, det) in enumerate(mine):
                file_name = f"{label.replace('-', '')}{k:04d}".ljust(8, "0") + ".png"
                path = store.files.path(file_name)
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(png)
                _, image = repo.add_image(conn, session["id"], name=name, file_name=file_name,
                                          sha256=hashlib.sha256(f"{label}-{k}".encode()).hexdigest(), fmt="png",
                                          width_px=640, height_px=480, size_bytes=len(png))
                repo.save_detection(conn, image["id"], repo.board_key(board), det.to_dict())
        analysis = repo.create_analysis(conn, project["id"], {"model": "paper"})
        assert repo.start_analysis(conn, analysis["id"])
        assert repo.finish_analysis(conn, analysis["id"], json_safe(result), _summary(result))
    store.close()
    return analysis["id"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(data_dir: Path, log_path: Path):
    port = free_port()
    code = ("from camsensor.api.serve import serve; "
            f"serve(host='127.0.0.1', port={port}, data_dir={str(data_dir)!r}, demo=False, workers=1, "
            "log_level='warning')")
    log = open(log_path, "w")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=log, stderr=subprocess.STDOUT, cwd=str(REPO))
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            with urllib.request.urlopen(url + "/api/health", timeout=2) as r:
                if r.status == 200:
                    return proc, log, url
        except OSError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            stop_server(proc, log)
            raise SystemExit(f"the server did not start; its log:\n{log_path.read_text()}")
        time.sleep(0.2)


def stop_server(proc, log) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    log.close()


def payload_sizes(url: str, paths: list[str]) -> list[tuple[str, int, int]]:
    """(path, raw bytes, gzip bytes as the server sends them) per API path."""
    out = []
    for path in paths:
        req = urllib.request.Request(url + path, headers={"Accept-Encoding": "gzip"})
        with urllib.request.urlopen(req, timeout=30) as r:
            body = r.read()
            gz = r.headers.get("Content-Encoding") == "gzip"
        raw = gzip.decompress(body) if gz else body
        out.append((path, len(raw), len(body) if gz else len(gzip.compress(raw))))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=200)
    parser.add_argument("--loads", type=int, default=3, help="page loads in the first browser context (the first is cold)")
    parser.add_argument("--cold-runs", type=int, default=5, help="cold loads, each in a new browser context")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for one page")
    parser.add_argument("--keep", type=Path, help="build the data dir here and keep it")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    version = subprocess.run([CHROMIUM, "--version"], capture_output=True, text=True).stdout.strip()
    print(f"load average {os.getloadavg()[0]:.1f} (other processes share the cores); machine: nproc={os.cpu_count()}, cpu={cpu_model()}, {version}; "
          f"reference loop {reference_loop_s():.2f} s (machine.py: about 0.4 s on a quiet host)", flush=True)
    t0 = time.perf_counter()
    board, per_session, result = build_analysis(args.images)
    n_corners = len(result["corners"]["image"])
    print(f"analysis: {len(result['images'])} images, {n_corners} corners, {len(result['groups'])} groups "
          f"(built in {time.perf_counter() - t0:.1f} s)")
    tmp = None
    if args.keep:
        data_dir = args.keep
        shutil.rmtree(data_dir, ignore_errors=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="camsensor-bench-page-")
        data_dir = Path(tmp.name) / "data"
    analysis_id = write_store(data_dir, board, per_session, result)
    proc, log, url = start_server(data_dir, data_dir.parent / "bench-page-server.log")
    with urllib.request.urlopen(url + "/static/vendor/plotly.min.js", timeout=30) as r:
        print(f"plotly.js served: {r.headers.get('X-Plotly-Bundle') or 'the plotly wheel (no X-Plotly-Bundle header)'}, "
              f"{len(r.read()) / 1e6:.1f} MB")
    times, api_calls, document = [], {}, []     # times: warm loads; document: the page's HTML
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            errors, cold, plotly_ready, tables, first_screen = [], [], [], [], []
            first_plot, first_ids, first_alone = [], [], []
            alone, alone_ready, alone_dir = [], [], Path(tempfile.mkdtemp(prefix="camsensor-bench-alone-"))
            alone_server, alone_url = static_server(alone_dir)
            def page_load(run):
                context = browser.new_context(viewport={"width": 1280, "height": 800})
                context.add_init_script(_PLOTLY_READY_JS)
                page = context.new_page()
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                for load in range(args.loads if run == 0 else 1):
                    page.goto("about:blank")
                    page.goto(f"{url}/analyses/{analysis_id}", wait_until="commit")
                    first_ms, first_id = page.wait_for_function(_FIRST_DRAWN_JS, arg=PLOTS, polling="raf",
                                                                timeout=args.timeout * 1000).json_value()
                    tables_ms = page.wait_for_function(_TABLES_JS, arg=TABLES, polling="raf",
                                                       timeout=args.timeout * 1000).json_value()
                    ms = page.wait_for_function(_ALL_DRAWN_JS, arg=PLOTS, polling="raf",
                                                timeout=args.timeout * 1000).json_value()
                    ready_ms = page.evaluate("window.__plotlyReadyMs")
                    per_plot = page.evaluate(_PER_PLOT_JS, PLOTS)
                    top = [t for _, on_top, t in per_plot if on_top]
                    top_ms = max(top) if top and None not in top else None
                    if run == 0 and load == 0:
                        entries = page.evaluate(_RESOURCES_JS)
                        for e in entries:
                            path = e["name"].removeprefix(url)
                            if path.startswith("/api/"):
                                api_calls.setdefault(path, []).append(e)
                            elif path.startswith("/analyses/"):
                                document.append(e)
                    (cold if load == 0 else times).append(ms / 1000)
                    if load == 0:
                        first_plot.append(first_ms / 1000)
                        first_ids.append(first_id)
                        plotly_ready.append(ready_ms / 1000)
                        tables.append(tables_ms / 1000)
                        if top_ms is not None:
                            first_screen.append(top_ms / 1000)
                    kind = "cold" if load == 0 else "warm"
                    shown = (f"first screen's {len(top)} plots {top_ms / 1000:.2f} s, " if top_ms is not None
                             else "" if top else "no plot on the first screen, ")
                    print(f"run {run + 1} load {load + 1} ({kind}): first plot ({first_id}) {first_ms / 1000:.2f} s, "
                          f"tables {tables_ms / 1000:.2f} s, plotly.js ready "
                          f"{ready_ms / 1000:.2f} s, {shown}all {len(PLOTS)} plots drawn {ms / 1000:.2f} s after navigation "
                          f"start (load average {os.getloadavg()[0]:.1f})", flush=True)
                if run == 0:
                    figures = page.evaluate(_FIGURES_JS, PLOTS)
                    plotly_url = f"{url}/static/vendor/plotly.min.js"
                    write_alone_page(alone_dir, "alone.html", figures, plotly_url, url)
                    # the page's first plot, alone: the same figure, the same plotly.js
                    first_figure = next(f for f in figures if f["id"] == first_ids[0])
                    write_alone_page(alone_dir, "first.html", [first_figure], plotly_url, url)
                context.close()

            def first_alone_load(run):
                # the first figure alone, cold, in a new context of its own
                context = browser.new_context(viewport={"width": 1280, "height": 800})
                page = context.new_page()
                page.on("pageerror", lambda e: errors.append(f"first figure alone: {e}"))
                page.goto(f"{alone_url}/first.html", wait_until="commit")
                ms = page.wait_for_function(_ALONE_DRAWN_JS, arg=[first_ids[0]], polling="raf", timeout=args.timeout * 1000).json_value()
                first_alone.append(ms / 1000)
                print(f"run {run + 1} the first figure alone (cold, {first_ids[0]}): drawn {ms / 1000:.2f} s after navigation "
                      f"start", flush=True)
                context.close()

            def alone_load(run):
                # the baseline in a new context of its own
                context = browser.new_context(viewport={"width": 1280, "height": 800})
                context.add_init_script(_PLOTLY_READY_JS)
                page = context.new_page()
                page.on("pageerror", lambda e: errors.append(f"plotly.js alone: {e}"))
                page.goto(f"{alone_url}/alone.html", wait_until="commit")
                ms = page.wait_for_function(_ALONE_DRAWN_JS, arg=PLOTS, polling="raf", timeout=args.timeout * 1000).json_value()
                alone.append(ms / 1000)
                alone_ready.append(page.evaluate("window.__plotlyReadyMs") / 1000)
                print(f"run {run + 1} plotly.js alone (cold): plotly.js ready {alone_ready[-1]:.2f} s, the same {len(PLOTS)} "
                      f"figures and canvas points drawn {ms / 1000:.2f} s after navigation start", flush=True)
                context.close()

            # The three sides take turns in a rotating order (the page first in run 1: the baselines
            # draw its figures), so none always runs right after another's leftovers.
            sides = [page_load, first_alone_load, alone_load]
            for run in range(args.cold_runs):        # a new context each: an empty browser cache
                for side in (sides[run % 3:] + sides[:run % 3]) if run else sides:
                    side(run)
                print(f"run {run + 1}: the page's first plot / the first figure alone {first_plot[-1] / first_alone[-1]:.2f}x, "
                      f"the page / plotly.js alone {cold[-1] / alone[-1]:.2f}x", flush=True)
            alone_server.shutdown()
            shutil.rmtree(alone_dir, ignore_errors=True)
            # The usual way in: a new visitor opens the projects page, then follows a link to the
            # analysis (the dashboard navigates without a reload, plotly.js already running).
            stop_server(proc, log)         # a fresh server too: the result is not parsed yet
            proc, log, url = start_server(data_dir, data_dir.parent / "bench-page-server.log")
            fresh = browser.new_context(viewport={"width": 1280, "height": 800})
            page = fresh.new_page()
            page.goto(f"{url}/", wait_until="load")
            page.wait_for_function("() => window.Plotly && document.querySelector('main[data-ready=true]')",
                                   timeout=args.timeout * 1000)
            t0 = page.evaluate("""(href) => { const a = document.createElement('a'); a.href = href;
                a.setAttribute('data-link', ''); document.body.append(a); const t = performance.now(); a.click(); return t; }""",
                               f"/analyses/{analysis_id}")
            in_app = (page.wait_for_function(_ALL_DRAWN_JS, arg=PLOTS, polling="raf",
                                             timeout=args.timeout * 1000).json_value() - t0) / 1000
            print(f"in-app link from the projects page (new visitor): all {len(PLOTS)} plots drawn "
                  f"{in_app:.2f} s after the click", flush=True)
            browser.close()
        sizes = payload_sizes(url, sorted(api_calls))
        with urllib.request.urlopen(f"{url}/api/analyses/{analysis_id}/residuals", timeout=30) as r:
            residuals_raw = r.read()
    finally:
        stop_server(proc, log)
        if tmp is not None:
            tmp.cleanup()
    if errors:
        print("page errors:", *errors[:5], sep="\n  ")
    print(f"\n{'API call (first load)':58s} {'raw KB':>8s} {'gzip KB':>8s} {'fetch ms':>9s}")
    total_raw = total_gz = 0
    for path, raw, gz in sizes:
        first = api_calls[path][0]
        print(f"{path:58s} {raw / 1024:8.1f} {gz / 1024:8.1f} {first['end'] - first['start']:9.0f}")
        total_raw, total_gz = total_raw + raw, total_gz + gz
    print(f"{'total':58s} {total_raw / 1024:8.1f} {total_gz / 1024:8.1f}")
    for e in document[:1]:   # the first screen's data comes inside it (api/page_data.py)
        print(f"{'the page itself (HTML with the first screen data)':58s} {e['decoded'] / 1024:8.1f} "
              f"{e['transfer'] / 1024:8.1f} {e['end'] - e['start']:9.0f}")
    # The API's gzip level (app.py) against the default level 9, on the largest payload
    for level in (5, 9):
        t0 = time.perf_counter()
        packed = zlib.compress(residuals_raw, level)
        print(f"gzip level {level} of the residuals payload: {1000 * (time.perf_counter() - t0):.0f} ms, "
              f"{len(packed) / 1024:.0f} KB")
    print(f"\ncold (direct link, empty browser cache; run 1 also has the server parse the result): "
          f"{', '.join(f'{t:.2f}' for t in cold)} s, median {float(np.median(cold)):.2f} s; plotly.js ready "
          f"(fetched, compiled, started) at median {float(np.median(plotly_ready)):.2f} s; tables and numbers at "
          f"median {float(np.median(tables)):.2f} s"
          + (f"; the first screen's plots at median {float(np.median(first_screen)):.2f} s" if first_screen else ""))
    ratio_first = float(np.median(first_plot)) / float(np.median(first_alone))
    print(f"first plot (cold direct link): page median {float(np.median(first_plot)):.2f} s ({', '.join(sorted(set(first_ids)))}), "
          f"the same first figure alone with the same plotly.js median {float(np.median(first_alone)):.2f} s: "
          f"{ratio_first:.2f}x (per run {', '.join(f'{a / b:.2f}' for a, b in zip(first_plot, first_alone))}x; goal at most 1.2x)")
    print(f"baseline, plotly.js alone drawing the same {len(PLOTS)} figures and canvas points (cold, interleaved): "
          f"{', '.join(f'{t:.2f}' for t in alone)} s, median {float(np.median(alone)):.2f} s; plotly.js ready at median "
          f"{float(np.median(alone_ready)):.2f} s; the page / plotly.js alone: {float(np.median(cold)) / float(np.median(alone)):.2f}x "
          f"(medians; per run {', '.join(f'{c / a:.2f}' for c, a in zip(cold, alone))}x; goal at most 1.1x)")
    print(f"all {len(PLOTS)} plots drawn: cold median {float(np.median(cold)):.2f} s, warm median "
          f"{float(np.median(times or cold)):.2f} s, in-app link {in_app:.2f} s (goal: a cold direct link under 1.5 s)")
    print(f"load average at the end {os.getloadavg()[0]:.1f}; reference loop {reference_loop_s():.2f} s")


if __name__ == "__main__":
    main()
