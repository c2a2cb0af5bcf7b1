"""The pure figure and hint functions, run as the browser loads them (ES modules from /static)."""

from __future__ import annotations

from pathlib import Path

import pytest
from e2e_helpers import run_on_dashboard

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
  const field = F.vectorField(res, { scale: 10 });
  out.field = { data: field.data.map((t) => [t.type, t.x.filter((v) => v !== null).length]),
                canvas: field.canvas.map((m) => [m.kind, m.legend, (m.x0 || m.x).length]), tip: [field.canvas[0].x1[2], field.canvas[0].y1[2]] };
  out.vga = fmt.judgeSigma(0.15, [640, 480]).level;
  out.hd = fmt.goodSigmaRange([1280, 960]);
  out.high = fmt.judgeSigma(1.0, [640, 480]).level;
  out.hint = fmt.normalityHint({ summary: 'normality rejected by 3 of 4 tests: heavy tails', n_rejected: 3, excess_kurtosis: 0.9, n: 600 }, 0.5);
  out.sorted = F.perImageBars([{ name: 'a', session: 's', rms_px: 0.1, image_id: 1 }, { name: 'b', session: 's', rms_px: 0.3, image_id: 2 }],
                              { worstFirst: true }).layout.xaxis.categoryarray;
  // A name stored before names were checked: the bidi override and the line separator are not shown.
  out.fmt0 = [fmt.fmt(0.4, 0), fmt.fmt(37.6, 0), fmt.fmt(0.0004, 3), fmt.fmt(2e5, 0)];
  out.label = F.perImageBars([{ name: '\u202egnp.thgie\u2028<b>', session: 's', rms_px: 0.1, image_id: 1 }]).data[0].x[0];
  // the selection against a full sort, on ties and odd and even lengths
  let seed = 7; const rnd = () => ((seed = (seed * 16807) % 2147483647) / 2147483647);
  out.nth = [];
  for (let t = 0; t < 300; t++) {
    const a = Float64Array.from({ length: 1 + (t % 37) }, () => Math.round(rnd() * (t % 2 ? 5 : 1000)));
    const k = Math.floor(rnd() * a.length);
    out.nth.push(F.nthSmallest(Float64Array.from(a), k) === Float64Array.from(a).sort()[k]);
  }
  // one image's arrows: on the canvas (corner -> corner + 10 x residual, with heads), the corners in SVG
  const one = F.imageArrows({ ...res, id: [0, 1, 2, 3], image: { name: 'x', image_size_px: [100, 100] } }, { scale: 10 });
  out.arrows = { data: one.data.map((t) => [t.name, t.x.filter((v) => v !== null).length]), above: one.canvasAbove,
                 canvas: one.canvas.map((m) => [m.kind, m.legend, m.x0.length, m.head > 0]), tip: [one.canvas[0].x1[2], one.canvas[0].y1[2]] };
  return out;
}"""


def test_pure_functions(page, servers):
    out = run_on_dashboard(page, servers, CHECKS)
    e = out["ellipse"]
    assert e["xmax"] == pytest.approx(3) and e["xmin"] == pytest.approx(-1)
    assert e["ymax"] == pytest.approx(0, abs=1e-9) and e["ymin"] == pytest.approx(-2, abs=1e-9)
    assert out["rotated"] == pytest.approx(3 ** 0.5, rel=1e-3)
    assert out["grid"] == [[pytest.approx(0.1), pytest.approx(0.1)], [pytest.approx(0.5), pytest.approx(0.2)]]
    # every corner: an arrow (corner -> corner + 10 x residual) and a point on the canvas; the outlier in SVG
    assert out["field"]["data"] == [["scatter", 0], ["scatter", 0], ["scatter", 1]]
    assert out["field"]["canvas"] == [["segments", 0, 4], ["points", 1, 4]]
    assert out["field"]["tip"] == [pytest.approx(13), pytest.approx(94)]
    assert out["vga"] == "good" and out["high"] == "high"
    assert out["hd"] == [pytest.approx(0.2), pytest.approx(0.4)]
    assert "Heavy tails" in out["hint"] and "Pooling" in out["hint"]
    assert out["sorted"] == ["b", "a"]
    assert out["label"] == "gnp.thgie &lt;b&gt;"   # U+202E goes, U+2028 is a break: one space
    assert len(out["nth"]) == 300 and all(out["nth"])
    assert out["arrows"]["data"] == [["residual × 10", 0], ["corner", 4], ["outlier corner", 1]]
    assert out["arrows"]["canvas"] == [["segments", 0, 4, True]] and out["arrows"]["above"] is True
    assert out["arrows"]["tip"] == [pytest.approx(13), pytest.approx(94)]
    # whole percents of a small share (the trust section's "0% systematic") must not throw
    assert out["fmt0"] == ["0", "38", "4.00e-4", "2e+5"]


# A figure with one SVG marker (Plotly's own placement) and the same point as a canvas mark, on a
# reversed y axis with scaleanchor like the imager plots; then a zoom, a legend click, the PNG.
CANVAS = """async () => {
  const { render } = await import('/static/js/plots.js');
  const F = await import('/static/js/figures/index.js');
  const el = document.createElement('div');
  el.id = 'canvas-check';
  el.style.cssText = 'width: 600px; height: 400px';
  document.querySelector('main').append(el);
  const fig = {
    data: [F.legendProxy('canvas point', { mode: 'markers' }),
           { type: 'scatter', mode: 'markers', x: [300], y: [120], marker: { size: 16, symbol: 'circle-open', color: '#00ff00', line: { width: 2 } }, showlegend: false }],
    canvas: [{ kind: 'points', legend: 0, x: [300], y: [120], size: 6, color: '#ff0000' },
             { kind: 'points', legend: 0, x: [5000], y: [120], size: 6, color: '#ff0000' }],   // outside: clipped
    layout: { xaxis: { range: [-0.5, 639.5] }, yaxis: { range: [479.5, -0.5], scaleanchor: 'x' },
              paper_bgcolor: 'rgba(0,0,0,0)', plot_bgcolor: 'rgba(0,0,0,0)', showlegend: true },
  };
  await render(el, fig);
  const marker = el.querySelector('.scatterlayer .trace:nth-child(2) .point').getBoundingClientRect();
  const canvas = el.querySelector('canvas.marks-layer');
  const box = canvas.getBoundingClientRect();
  const dpr = window.devicePixelRatio || 1;
  const pixel = (x, y) => Array.from(canvas.getContext('2d').getImageData(Math.round(x * dpr), Math.round(y * dpr), 1, 1).data);
  const svgAt = [marker.left + marker.width / 2 - box.left, marker.top + marker.height / 2 - box.top];
  const out = { marks: el.dataset.marks, red: pixel(...svgAt), away: pixel(svgAt[0] + 20, svgAt[1] + 20) };
  await Plotly.relayout(el, { 'xaxis.range': [250, 350], 'yaxis.range': [170, 70] });   // zoom in around the point
  const m2 = el.querySelector('.scatterlayer .trace:nth-child(2) .point').getBoundingClientRect();
  out.zoomed = pixel(m2.left + m2.width / 2 - box.left, m2.top + m2.height / 2 - box.top);
  await Plotly.restyle(el, { visible: 'legendonly' }, [0]);
  out.hidden = [el.dataset.marks, pixel(m2.left + m2.width / 2 - box.left, m2.top + m2.height / 2 - box.top)];
  await Plotly.restyle(el, { visible: true }, [0]);
  return out;
}"""


def test_canvas_marks_sit_where_plotly_puts_the_same_point(page, servers):
    """Oracle: Plotly's own SVG marker for the same data point; tolerance: the canvas pixel under
    its centre is the mark's colour (a mark 6 px wide, so within 3 px), before and after a zoom."""
    out = run_on_dashboard(page, servers, CANVAS)
    assert out["marks"] == "2"                      # both drawn; the one outside the axes is clipped away
    assert out["red"] == [255, 0, 0, 255]
    assert out["away"][3] == 0                      # transparent 20 px off
    assert out["zoomed"] == [255, 0, 0, 255]
    assert out["hidden"][0] == "0" and out["hidden"][1][3] == 0   # legend entry off: mark gone
    with page.expect_download() as dl:
        page.locator("#canvas-check .modebar-btn[data-title='Download plot as a png']").click()
    png = Path(dl.value.path()).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    import cv2
    import numpy as np

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR).astype(int)
    # the saved PNG holds the canvas mark too, inside Plotly's ring for the same point (centres within 2 px)
    b, g, r = img[:, :, 0], img[:, :, 1], img[:, :, 2]
    red = np.argwhere((r > 200) & (g < 60) & (b < 60))
    green = np.argwhere((g > 200) & (r < 60) & (b < 60))
    assert len(red) > 20 and len(green) > 20 and (img[0, 0] == 255).all()
    assert np.abs(red.mean(axis=0) - green.mean(axis=0)).max() < 2


# Points written into pixels (canvas_layer.js blitPoints) against the canvas' own fillRect with the
# same globalAlpha: whole-pixel squares, so fillRect has no anti-aliasing and is an exact oracle.
BLIT = """async () => {
  const { drawMarks } = await import('/static/js/canvas_layer.js');
  const f = { box: [0, 0, 20, 20], px: (v) => v, py: (v) => v };
  const pts = { kind: 'points', x: [5, 6, 15, 25, NaN], y: [5, 5, 15, 5, 8], size: 2, color: '#0000ff', opacity: 0.5 };
  const out = {};
  for (const scale of [1, 2]) {
    const [mine, theirs] = [0, 1].map(() => { const c = document.createElement('canvas'); c.width = c.height = 20 * scale; return c; });
    const ctx = mine.getContext('2d');
    ctx.setTransform(scale, 0, 0, scale, 0, 0);
    const n = drawMarks(ctx, f, [pts]);
    const o = theirs.getContext('2d');
    o.setTransform(scale, 0, 0, scale, 0, 0);
    o.fillStyle = pts.color; o.globalAlpha = pts.opacity;
    for (const [x, y] of [[5, 5], [6, 5], [15, 15]]) o.fillRect(x - 1, y - 1, 2, 2);   // 25 is outside the box
    const a = mine.getContext('2d').getImageData(0, 0, 20 * scale, 20 * scale).data;
    const b = o.getImageData(0, 0, 20 * scale, 20 * scale).data;
    let worst = 0;
    for (let i = 0; i < a.length; i++) worst = Math.max(worst, Math.abs(a[i] - b[i]));
    out[scale] = { n, worst, overlap: a[(4 * scale * 20 * scale + 5 * scale) * 4 + 3], single: a[(4 * scale * 20 * scale + 4 * scale) * 4 + 3] };
  }
  return out;
}"""


def test_canvas_points_blend_as_the_canvas_would(page, servers):
    out = run_on_dashboard(page, servers, BLIT)
    for scale in ("1", "2"):
        assert out[scale]["n"] == 5                          # every point counted, as before
        assert out[scale]["worst"] <= 1, out                 # same pixels as fillRect (rounding of alpha)
        assert abs(out[scale]["single"] - 128) <= 1 and abs(out[scale]["overlap"] - 191) <= 1   # 0.5, then 0.75 where two overlap
