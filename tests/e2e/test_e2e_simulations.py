"""The SLAM simulations page: start a short run from the form, watch it finish, and check that
every plot is drawn with data and the summary table and note are filled."""

from __future__ import annotations

import pytest

from e2e_helpers import ANALYSIS_TIMEOUT_MS, assert_plot_has_data, plot_info, wait_ready

pytestmark = pytest.mark.browser

PAPER_SETTINGS = ["accurate", "under", "over"]
VISUAL_SETTINGS = ["range_aware", "constant_mean", "under", "over"]


def _run(page, server, experiment: str, seeds: int, steps: int, particles: int | None = None, shot=None):
    page.goto(server.url + "/")
    wait_ready(page)
    page.click("nav a[href='/simulations']")
    page.wait_for_selector("#sim-form")
    wait_ready(page)
    page.select_option("#sim-experiment", experiment)
    page.fill("#sim-seeds", str(seeds))
    page.fill("#sim-steps", str(steps))
    if particles is not None:
        page.fill("#sim-particles", str(particles))
    if shot:
        shot(page, "simulations-form")
    page.click("#sim-run")
    page.wait_for_url("**/simulations/*")
    page.wait_for_selector("#s-time", timeout=ANALYSIS_TIMEOUT_MS)
    wait_ready(page, ANALYSIS_TIMEOUT_MS)
    page.wait_for_function("() => document.getElementById('plot-nees-time')?.querySelector('.plot-container')")


def _check_result_page(page, settings: list[str], n_diffs: int):
    for name in settings:
        info = assert_plot_has_data(page, f"plot-paths-{name}", min_points=10)
        by_name = {t["name"]: t["n"] for t in info["traces"]}
        assert by_name["true path"] >= 10 and by_name["estimated path"] >= 10, info
        assert by_name["true landmarks"] >= 10 and by_name["estimated landmarks"] >= 1, info
    for plot_id in ("plot-error-time", "plot-nees-time"):
        info = assert_plot_has_data(page, plot_id)
        lines = [t for t in info["traces"] if t["n"] >= 10]
        assert len(lines) >= len(settings), f"#{plot_id}: a line per setting expected: {info}"
    nees = plot_info(page, "plot-nees-time")
    assert any("95% band" in (t["name"] or "") for t in nees["traces"]), nees
    rows = page.evaluate("() => [...document.querySelectorAll('#sim-summary-table tbody tr')]"
                         ".map((tr) => [...tr.cells].map((td) => td.textContent))")
    assert len(rows) == len(settings) + n_diffs, rows
    for row in rows:   # a name, then "mean [lo, hi]" in every metric column
        assert row[0].strip() and all("[" in c and "]" in c for c in row[1:]), f"a cell is not filled: {row}"
    assert "Path error" in page.inner_text("#sim-note") and "Consistency" in page.inner_text("#sim-note")


def test_paper_table2_simulation_page(page, servers, shot):
    server = servers(False)
    _run(page, server, "paper-table2", seeds=3, steps=400, particles=20, shot=shot)
    assert page.inner_text("h1").startswith("Simulation #")
    _check_result_page(page, PAPER_SETTINGS, n_diffs=2)
    shot(page, "simulation")
    # The list shows it, finished.
    page.click(".crumbs a[href='/simulations']")
    page.wait_for_selector("#simulations-table")
    assert "finished" in page.inner_text("#simulations-table")


def test_visual_simulation_page(page, servers, shot):
    server = servers(False)
    _run(page, server, "visual", seeds=2, steps=300)
    _check_result_page(page, VISUAL_SETTINGS, n_diffs=3)
    assert "NIS" in page.inner_text("#sim-note")
    shot(page, "simulation-visual")
