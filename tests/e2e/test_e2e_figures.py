"""The pure figure and hint functions, run as the browser loads them (ES modules from /static)."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.browser

CHECKS = """async () => {
  const F = await import('/static/js/figures/index.js');
  const fmt = await import('/static/js/format.js');
  const out = {};
  // A covariance with sd 2 along x and 1 along y: the 1-sigma ellipse has those half-axes.
  const e = F.ellipsePoints([[4, 0], [0, 1]], [1, -1], 1, 8);
  out.ellipse = { xmax: Math.max(...e.x), xmin: Math.min(...e.x), ymax: Math.max(...e.y), ymin: Math.min(...e.y) };
  // A rotated one: eigenvalues of [[2,1],[1,2]] are 3 and 1 along the diagonals.
  const r = F.ellipsePoints([[2, 1], [1, 2]], [0, 0], 1, 360);
  out.rotated = Math.max(...r.x.map((x, i) => Math.hypot(x, r.y[i])));
  // Four corners in four cells of a 2x2 grid over a 100x100 image.
  const res = { images: [{ image_size_px: [100, 100] }], u_px: [10, 90, 10, 90], v_px: [10, 10, 90, 90],
                du_px: [0.1, -0.1, 0.3, 0], dv_px: [0, 0, 0.4, 0.2], outlier: [false, false, true, false] };
  out.grid = F.regionGrid(res, 'mean_abs', 2, 2).z;
  out.field = F.vectorField(res, { scale: 10 }).data.map((t) => [t.type, t.x.length]);
  out.linear = fmt.evalForm('linear', { a_px_per_m: -0.4, b_px: 0.8 }, 1.5);
  out.inverse = fmt.evalForm('inverse', { c0_px: 0.1, c1_px_m: 0.2 }, 2);
  out.vga = fmt.judgeSigma(0.15, [640, 480]).level;
  out.hd = fmt.goodSigmaRange([1280, 960]);
  out.high = fmt.judgeSigma(1.0, [640, 480]).level;
  out.hint = fmt.normalityHint({ summary: 'normality rejected by 3 of 4 tests: heavy tails', n_rejected: 3, excess_kurtosis: 0.9, n: 600 }, 0.5);
  out.sorted = F.perImageBars([{ name: 'a', session: 's', rms_px: 0.1, image_id: 1 }, { name: 'b', session: 's', rms_px: 0.3, image_id: 2 }],
                              { worstFirst: true }).layout.xaxis.categoryarray;
  return out;
}"""


def test_pure_functions(page, servers):
    server = servers(False)
    page.goto(server.url + "/")
    page.wait_for_selector("main[data-ready=true]")
    out = page.evaluate(CHECKS)
    e = out["ellipse"]
    assert e["xmax"] == pytest.approx(3) and e["xmin"] == pytest.approx(-1)
    assert e["ymax"] == pytest.approx(0, abs=1e-9) and e["ymin"] == pytest.approx(-2, abs=1e-9)
    assert out["rotated"] == pytest.approx(3 ** 0.5, rel=1e-3)
    assert out["grid"] == [[pytest.approx(0.1), pytest.approx(0.1)], [pytest.approx(0.5), pytest.approx(0.2)]]
    assert out["field"] == [["scattergl", 12], ["scattergl", 4], ["scattergl", 1]]
    assert out["linear"] == pytest.approx(0.2) and out["inverse"] == pytest.approx(0.2)
    assert out["vga"] == "good" and out["high"] == "high"
    assert out["hd"] == [pytest.approx(0.2), pytest.approx(0.4)]
    assert "Heavy tails" in out["hint"] and "Pooling" in out["hint"]
    assert out["sorted"] == ["b", "a"]
