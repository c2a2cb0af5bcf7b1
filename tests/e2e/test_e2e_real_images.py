"""Real photographs in an untagged session: the analysis page shows every plot (found on a newcomer walk:
an untagged session's group has no band, and the page used to fail on it)."""

import json
import re
import time
import urllib.request
import uuid
from pathlib import Path

from playwright.sync_api import expect

from e2e_helpers import ANALYSIS_PLOTS, assert_plot_has_data, wait_for_results

LEFT = sorted((Path(__file__).parents[1] / "data" / "opencv_left_right").glob("left*.jpg"))


def _post(server, path, body=None, files=None):
    if files is None:
        data, ctype = json.dumps(body).encode(), "application/json"
    else:
        boundary = uuid.uuid4().hex
        parts = []
        for f in files:
            parts.append(f"--{boundary}\r\nContent-Disposition: form-data; name=\"files\"; filename=\"{f.name}\"\r\n"
                         "Content-Type: application/octet-stream\r\n\r\n".encode() + f.read_bytes() + b"\r\n")
        data, ctype = b"".join(parts) + f"--{boundary}--\r\n".encode(), f"multipart/form-data; boundary={boundary}"
    req = urllib.request.Request(server.url + path, data=data, headers={"Content-Type": ctype}, method="POST")
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def test_untagged_session_of_real_photos_shows_every_plot(page, servers, shot):
    server = servers(False)
    project = _post(server, "/api/projects", {"name": "OpenCV left camera"})
    session = _post(server, f"/api/projects/{project['id']}/sessions",
                    {"label": "desk", "range_cm": None,
                     "board": {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 25}})
    upload = _post(server, f"/api/sessions/{session['id']}/images", files=LEFT)
    assert upload["stored"] == len(LEFT)
    analysis = _post(server, f"/api/projects/{project['id']}/analyses", {"model": "opencv5", "fix_aspect_ratio": True})
    deadline = time.monotonic() + 120
    while server.api(f"/api/analyses/{analysis['id']}")["state"] in ("queued", "running"):
        assert time.monotonic() < deadline, "the analysis did not finish in 2 minutes"
        time.sleep(0.5)
    assert server.api(f"/api/analyses/{analysis['id']}")["state"] == "succeeded"

    page.goto(f"{server.url}/analyses/{analysis['id']}")
    wait_for_results(page)
    for plot_id in ANALYSIS_PLOTS:
        assert_plot_has_data(page, plot_id)
    # the untagged group says where its corners were measured instead of a band
    expect(page.locator(".group-meta").first).to_contain_text(re.compile(r"untagged session, corners measured at 0\.\d\d"))
    expect(page.locator("#intrinsics-table tbody tr")).to_have_count(9)   # fx fy cx cy + 5 distortion
    shot(page, "analysis-real-untagged")
