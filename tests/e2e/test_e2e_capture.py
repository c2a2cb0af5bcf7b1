"""The capture page in Chromium, two ways:

- the real path: Chromium's fake camera plays a clip `camsensor clip` rendered (core.synthetic),
  through getUserMedia; the overlay's corners are the clip's drawn corners (oracle: the clip's
  truth), still frames are kept into range-tagged sessions, and the analysis of them succeeds;
- the closed loop: a canvas stream stands in for the camera, and the test renders, pose by pose,
  what the page asks for (a simulated operator, bench/capture_operator.py) until the page's stop rule
  ends the capture and starts the analysis.
"""

from __future__ import annotations

import base64
import json
import math
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]   # as tests/conftest.py
HFOV_DEG = 2 * math.degrees(math.atan(320 / 1211.787))   # the demo (paper) camera's field of view
WAIT_MS = 180_000   # deadlines on a shared 2-core machine, not timings


def _post(url: str, body: dict) -> dict:
    req = urllib.request.Request(url, data=json.dumps(body).encode(), headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


def _wait_analysis(server, analysis_id: int) -> dict:
    """The analysis once it ends (the server's answer is polled; 300 s is a deadline, not a timing)."""
    deadline = time.monotonic() + 300
    while True:
        a = server.api(f"/api/analyses/{analysis_id}")
        if a["state"] in ("succeeded", "failed", "interrupted", "cancelled") or time.monotonic() > deadline:
            return a
        time.sleep(1)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    folder = tmp_path_factory.mktemp("clip")
    out, truth = folder / "board.y4m", folder / "truth.json"
    subprocess.run([sys.executable, "-m", "camsensor", "clip", str(out), "--poses-per-band", "2", "--hold-frames", "15",
                    "--fps", "10", "--seed", "4", "--truth", str(truth)], check=True, capture_output=True)
    return out, json.loads(truth.read_text())


def test_fake_camera_to_overlay_sessions_and_analysis(servers, clip, shot):
    from playwright.sync_api import sync_playwright

    server = servers(demo=False)
    path, truth = clip
    project = _post(server.url + "/api/projects", {"name": "Capture with the fake camera"})
    args = CHROMIUM_ARGS + ["--use-fake-device-for-media-stream", "--use-fake-ui-for-media-stream",
                            f"--use-file-for-fake-video-capture={path}"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=args)
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        page.goto(f"{server.url}/projects/{project['id']}/capture?board=chessboard:9x6:20&hfov={HFOV_DEG:.2f}")
        page.wait_for_function("document.querySelector('#capture-overlay')?.dataset.corners === '54'", timeout=WAIT_MS)
        det = page.evaluate("window.__capture.lastDet")
        assert page.evaluate("window.__capture.frameSize") == [640, 480]
        # oracle: the corners the clip drew, one of its poses; the detector sees them through the browser's
        # camera path and a JPEG at quality 0.9 (the detector's own error on these frames is ~0.035 px)
        rms = min(float(np.sqrt(np.mean((np.asarray(det["corners_px"]) - np.asarray(t["corners_px"])) ** 2)))
                  for t in truth["poses"])
        assert rms < 0.1
        # distance with the true field of view: the clip's mean corner range within 5% (distortion ignored)
        assert min(abs(det["distance_m"] / t["range_m"] - 1) for t in truth["poses"]) < 0.05
        page.wait_for_function("+document.querySelector('main').dataset.shots >= 5", timeout=WAIT_MS)
        shot(page, "capture-fake-camera-1280")
        page.set_viewport_size({"width": 390, "height": 844})
        shot(page, "capture-fake-camera-390")
        width = page.evaluate("document.documentElement.scrollWidth")
        assert width <= 390, f"the capture page scrolls sideways at 390 px ({width} px wide)"
        page.click("#capture-finish")
        page.wait_for_function("document.querySelector('main').dataset.captureState === 'analysing'", timeout=WAIT_MS)
        shots = page.evaluate("window.__capture.shots")
        analysis_id = int(page.evaluate("document.querySelector('main').dataset.analysis"))
        sessions = server.api(f"/api/projects/{project['id']}/sessions")
        # every kept frame is stored in the session of the band of its measured distance
        assert sum(s["n_images"] for s in sessions) == len(shots)
        distance_of = {sh["name"]: sh["distance_m"] for sh in shots}
        for s in sessions:
            lo, hi = (v / 100 for v in s["range_cm"])
            assert s["label"] == f"capture {s['range_cm'][0]:g}-{s['range_cm'][1]:g}cm"
            names = [img["name"] for img in server.api(f"/api/sessions/{s['id']}/images")]
            assert names and all(lo <= distance_of[n] < hi for n in names)
        result = _wait_analysis(server, analysis_id)
        assert result["state"] == "succeeded", result
        browser.close()


INIT_CANVAS_CAMERA = """
(() => {
  const c = document.createElement('canvas'); c.width = 640; c.height = 480;
  const g = c.getContext('2d'); g.fillStyle = '#6e6e6e'; g.fillRect(0, 0, 640, 480);
  let current = null;
  window.__drawFrame = (url) => new Promise((resolve) => {
    const img = new Image(); img.onload = () => { current = img; g.drawImage(img, 0, 0); resolve(); }; img.src = url; });
  // repaint 10 times a second: a canvas stream carries a frame only when the canvas is painted
  setInterval(() => { if (current) g.drawImage(current, 0, 0); else g.fillRect(0, 0, 640, 480); }, 100);
  navigator.mediaDevices.getUserMedia = async () => c.captureStream(10);
})();
"""


def test_closed_loop_follows_prompts_until_the_stop_rule(servers, shot):
    import capture_operator as co
    from playwright.sync_api import sync_playwright

    from camsensor.core import capture_guidance as cg
    from camsensor.core.synthetic import encode_png, noisy_corners, project_corners, render_board_image

    server = servers(demo=False)
    project = _post(server.url + "/api/projects", {"name": "Closed-loop capture"})
    rng = np.random.default_rng(8)
    first = cg.plan([], co.BANDS_M, co.BOARD, co.CAMERA.image_size_px)["next"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        page.add_init_script(INIT_CANVAS_CAMERA)
        page.goto(f"{server.url}/projects/{project['id']}/capture?board=chessboard:9x6:20&hfov={HFOV_DEG:.2f}"
                  "&bands=60-90,90-120,120-150&target=0.2", wait_until="commit")
        page.wait_for_function("document.querySelector('main').dataset.captureState === 'running'", timeout=WAIT_MS)
        prompted_bands, kept_bands = [], []
        for _ in range(80):
            state = page.evaluate("document.querySelector('main').dataset.captureState")
            if state != "running":
                break
            plan = page.evaluate("window.__capture.plan")
            nxt = plan["next"] if plan else first
            T = co.prompted_pose(nxt, rng)
            exact, _, pts = project_corners(co.CAMERA, co.BOARD, T)
            drawn = noisy_corners(exact, np.linalg.norm(pts, axis=1), co.DEMO_SIGMA, rng)
            img = render_board_image(co.CAMERA, co.BOARD, T, rng, corner_noise_px=drawn - exact, blur_px=0.5,
                                     image_noise_gray=1.5)
            url = "data:image/png;base64," + base64.b64encode(encode_png(img)).decode()
            shots_before = page.evaluate("window.__capture.shots.length")
            frames_before = page.evaluate("window.__capture.frames")
            page.evaluate("(u) => window.__drawFrame(u)", url)
            # the page either keeps this pose (and plans again) or has seen it in 4 frames without keeping it
            page.wait_for_function(
                """([n, f]) => { const s = window.__capture, m = document.querySelector('main').dataset;
                     return m.captureState !== 'running' || (s.shots.length > n && +m.planned === s.shots.length)
                            || (s.shots.length === n && s.frames >= f + 4 && !s.keeping); }""",
                arg=[shots_before, frames_before], timeout=WAIT_MS)
            if page.evaluate("window.__capture.shots.length") > shots_before:
                prompted_bands.append(nxt["band"])
                kept_bands.append(cg.band_of(page.evaluate("window.__capture.shots.at(-1).distance_m"), co.BANDS_M))
        page.wait_for_function("document.querySelector('main').dataset.captureState === 'analysing'", timeout=WAIT_MS)
        assert "R(range) is known" in page.text_content("#capture-prompt")
        shots = page.evaluate("window.__capture.shots")
        assert 12 <= len(shots) <= 60
        # the operator follows the prompts with 5 cm distance noise: most shots land in the prompted band
        assert np.mean(np.equal(prompted_bands, kept_bands)) >= 0.7
        shot(page, "capture-closed-loop-1280")
        result = _wait_analysis(server, int(page.evaluate("document.querySelector('main').dataset.analysis")))
        assert result["state"] == "succeeded", result
        browser.close()
