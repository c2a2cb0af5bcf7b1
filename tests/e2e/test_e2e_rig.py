"""A stereo rig through the dashboard: a rig session made and uploaded as one (each camera's folder
of the OpenCV left/right sample pairs), analysed, and its rig view: the rig and its board poses,
the baseline with its interval, the left/right correlation, the rectified corners, the depth
noise, every camera's residual views and the rig's files."""

from __future__ import annotations

import re
import urllib.request
from pathlib import Path

import yaml
from playwright.sync_api import expect

from e2e_helpers import ANALYSIS_TIMEOUT_MS, assert_plot_has_data, wait_for_results, wait_ready

DATA = Path(__file__).parents[1] / "data" / "opencv_left_right"
LEFT, RIGHT = sorted(DATA.glob("left*.jpg")), sorted(DATA.glob("right*.jpg"))
RIG_PLOTS = ["plot-rig-view", "plot-rig-baseline", "plot-rig-correlation-0", "plot-rig-epipolar-0", "plot-rig-depth-0",
             "plot-rig-camera-bars", "plot-rig-camera-field", "plot-rig-camera-range"]


def test_a_stereo_rig_from_upload_to_its_files(page, servers, shot):
    server = servers(False)
    page.goto(server.url + "/")
    wait_ready(page)
    page.locator("form[aria-label='New project'] input").first.fill("Stereo pair")
    page.locator("form[aria-label='New project'] button[type=submit]").click()
    page.wait_for_url(re.compile(r"/projects/\d+$"))
    wait_ready(page)
    page.click("#new-rig-session")
    wait_ready(page)
    page.fill("#rig-label", "desk")
    page.fill("#rig-cameras", "left, right")
    page.fill("#rig-expected-baseline", "83.6")
    expect(page.locator("form[aria-label='New rig session'] [name=square_mm]")).to_have_value("25")   # 9x6, 25 mm
    page.click("#rig-create")
    page.wait_for_selector("#rig-files-left")
    page.set_input_files("#rig-files-left", [str(p) for p in LEFT])
    page.set_input_files("#rig-files-right", [str(p) for p in RIGHT])
    page.click("#rig-upload")
    expect(page.locator("#rig-counts")).to_have_text("Images so far: left 13, right 13", timeout=120_000)
    expect(page.locator("#rig-upload-results li.stored")).to_have_count(26)
    page.select_option("#rig-model", "radtan")
    page.click("#rig-analyse")
    page.wait_for_url(re.compile(r"/analyses/\d+$"))
    wait_for_results(page)
    expect(page.locator("#rig-notice")).to_contain_text("A rig of left, right: this page shows left")
    shot(page, "rig-analysis-page")

    page.click("#rig-link")
    page.wait_for_selector("#rig-downloads", timeout=ANALYSIS_TIMEOUT_MS)
    wait_ready(page)
    for plot_id in RIG_PLOTS:
        page.wait_for_function(f"() => document.getElementById('{plot_id}')?.querySelector('.plot-container')")
        assert_plot_has_data(page, plot_id)
    expect(page.locator("#rig-baselines-table tbody tr")).to_have_count(1)
    expect(page.locator("#rig-baselines-table")).to_contain_text("T_right_left")
    expect(page.locator("#rig-warnings")).to_contain_text("the datasheet says 83.6 mm")
    expect(page.locator("#rig-cameras-table tbody tr")).to_have_count(2)
    # the baseline interval figure shows the datasheet's value beside the measured one
    names = page.evaluate("() => document.getElementById('plot-rig-baseline').data.map((t) => t.name)")
    assert any(n.startswith("datasheet 83.6 mm") for n in names), names
    # each camera's residual views: switching camera redraws them with that camera's images
    page.select_option("#rig-camera-select", "right")
    page.wait_for_function("() => document.getElementById('rig-camera').dataset.camera === 'right'")
    page.wait_for_function("() => (document.getElementById('plot-rig-camera-bars').data || [])"
                           ".some((t) => (t.x || []).some((x) => String(x).includes('right')))")
    shot(page, "rig-view")

    # the rig's files: the ROS right camera_info has the rectified P with P[0,3] = -f' B
    href = page.get_attribute("#rig-download-ros-right", "href")
    with urllib.request.urlopen(server.url + href, timeout=30) as r:
        right = yaml.safe_load(r.read().decode())
    P = right["projection_matrix"]["data"]
    assert right["camera_name"] == "right" and P[3] < 0 and abs(P[3] / P[0] + 0.0832) < 0.001
    expect(page.locator("#rig-download-kalibr-camchain")).to_be_visible()
