"""The noise model where estimators read it, in a real browser on the demo: an analysis started
from the form with front-end features ticked shows their sigma per range band beside the
corners' (the API's numbers), and the downloads offer each estimator's zip with the working range."""

from __future__ import annotations

import io
import time
import urllib.request
import zipfile

import pytest
from e2e_helpers import wait_for_results

pytestmark = pytest.mark.browser


def _demo_project(server) -> dict:
    deadline = time.monotonic() + 240        # the demo project is made in the background on first start
    while time.monotonic() < deadline:
        projects = server.api("/api/projects")
        if projects and server.api(f"/api/projects/{projects[0]['id']}/sessions"):
            return projects[0]
        time.sleep(0.5)
    raise AssertionError("the demo project did not appear in time")


def test_detector_noise_table_and_estimator_downloads(page, servers, shot):
    server = servers(True)
    project = _demo_project(server)
    page.goto(f"{server.url}/projects/{project['id']}")
    page.wait_for_selector("#detector-noise")
    page.check("#detector-klt")
    page.check("#detector-fast")
    page.get_by_role("button", name="Start analysis").click()
    page.wait_for_url("**/analyses/*")
    aid = int(page.url.rstrip("/").split("/")[-1])
    wait_for_results(page)
    page.wait_for_selector("#detector-noise-table", timeout=240_000)
    section = server.api(f"/api/analyses/{aid}/result")["sensor_model"]["detector_noise"]
    assert set(section["detectors"]) == {"fast", "klt"}
    rows = page.evaluate("""() => [...document.querySelectorAll('#detector-noise-table tbody tr')]
      .map((tr) => [...tr.querySelectorAll('td')].map((td) => td.textContent))""")
    assert rows[0][0] == "checkerboard corners"
    assert [r[1:-2] for r in rows[0:1]] == [[f"{s:.3f}" for s in section["corner_sigma_px"]]]
    for row in rows[1:]:
        entry = section["detectors"][row[0].lower()]
        bands = [("≥" if b.get("gate_limited") else "") + f"{b['sigma_px']:.3f}" for b in entry["bands"]]
        assert row[1:-2] == bands and row[-1] == str(entry["n"])
    # R per observation: the terms as the model file holds them
    terms = server.api(f"/api/analyses/{aid}/result")["sensor_model"]["range_model"]["terms"]
    cells = page.evaluate("""() => [...document.querySelectorAll('#observation-terms-table tbody tr')]
      .map((tr) => [...tr.querySelectorAll('td')].map((td) => td.textContent))""")
    assert [c[0] for c in cells] == ["tilt", "radius"]
    for c in cells:
        t = terms[c[0]]
        assert c[1] == ("yes" if t["kept"] else "no")
        if "params" in t:
            assert c[2].startswith(f"{t['params']['a']:.3f} x") and c[5] == f"{t['qaic_gain']:.1f}"
    page.locator("#detector-noise").scroll_into_view_if_needed()
    shot(page, "detector-noise-table")

    # the estimator downloads: the working range goes into their links, the zip holds its files
    page.fill("#working-range-m", "1.1")
    href = page.get_attribute("#download-kimera", "href")     # Kimera takes every camera model
    assert "format=kimera" in href and "working_range_m=1.1" in href
    with urllib.request.urlopen(server.url + href, timeout=30) as r:
        z = zipfile.ZipFile(io.BytesIO(r.read()))
    assert z.namelist() == ["LeftCameraParams.yaml", "BackendParams.yaml"]
    klt = section["detectors"]["klt"]["bands"]
    at = next(b for b in klt if b["range_m"][0] <= 1.1 < b["range_m"][1]) if klt[-1]["range_m"][1] > 1.1 else klt[-1]
    assert f"smartNoiseSigma: {at['sigma_px']!r}" in z.read("BackendParams.yaml").decode()
    assert "working_range_m" not in page.get_attribute("#download-ros", "href")
