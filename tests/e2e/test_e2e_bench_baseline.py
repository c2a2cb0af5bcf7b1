"""bench/bench_page.py's baseline page ("plotly.js alone") draws exactly the figures it is given.

Oracle: the figures themselves. Each div must end up drawn by plotly.js with the given traces
(names and values) and at the given size, including a trace name that holds "</script>", which
must not end the page's embedded JSON early. A layout image with a server-relative source (the
inspector's photo) is fetched from the given origin: a missing one would be a console error.
"""

from __future__ import annotations

import base64

import pytest

import bench_page   # bench/bench_page.py

pytestmark = pytest.mark.browser

PIXEL_PNG = ("data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==")
HOSTILE = 'u </script><script>window.__injected = 1</script> residuals'
FIGURES = [
    {"id": "plot-a", "width": 400, "height": 300,
     "data": [{"type": "bar", "name": HOSTILE, "x": [1, 2, 3], "y": [5, 7, 2]}],
     "layout": {"title": {"text": "bars"}}},
    {"id": "plot-b", "width": 500, "height": 250,
     "data": [{"type": "scatter", "mode": "lines", "name": "fit", "x": [0, 1], "y": [0.25, 0.75]},
              {"type": "heatmap", "z": [[1, 2], [3, 4]]}],
     "layout": {"images": [{"source": "/photo.png", "xref": "x", "yref": "y", "x": 0, "y": 1, "sizex": 1, "sizey": 1},
                           {"source": PIXEL_PNG, "xref": "paper", "yref": "paper", "x": 0, "y": 1, "sizex": 0.1, "sizey": 0.1}]}},
    # points drawn on a canvas under the plot (canvas_layer.js), as the residual field draws its 30k
    {"id": "plot-c", "width": 300, "height": 300, "data": [{"type": "scatter", "mode": "markers", "name": "points", "x": [None], "y": [None]}],
     "layout": {"xaxis": {"range": [0, 10]}, "yaxis": {"range": [0, 10]}},
     "canvas": [{"kind": "points", "x": [1, 2, 3, 4], "y": [1, 4, 9, 2], "size": 4, "color": "#1f77b4"}]},
]
DRAWN_JS = """(ids) => ids.map((id) => { const el = document.getElementById(id);
  return {names: el.data.map((t) => t.name ?? null), y: el.data[0].y, z: el.data[1]?.z ?? null,
          size: [el._fullLayout.width, el._fullLayout.height], injected: window.__injected ?? null,
          images: [...el.querySelectorAll('.layer-below image, .layer-above image')].map((im) => im.getAttribute('href'))}; })"""


def test_the_plotly_alone_page_draws_the_given_figures(page, servers, tmp_path):
    url = servers(False).url
    (tmp_path / "photo.png").write_bytes(base64.b64decode(PIXEL_PNG.split(",", 1)[1]))
    server, alone_url = bench_page.static_server(tmp_path)
    bench_page.write_alone_page(tmp_path, "alone.html", FIGURES, f"{url}/static/vendor/plotly.min.js", alone_url)
    try:
        page.goto(f"{alone_url}/alone.html")
        ids = [f["id"] for f in FIGURES]
        page.wait_for_function(bench_page._ALONE_DRAWN_JS, arg=ids, polling="raf", timeout=60_000)
        a, b, _c = page.evaluate(DRAWN_JS, ids)
        marks = page.evaluate("() => Number(document.getElementById('plot-c').dataset.marks)")
    finally:
        server.shutdown()
    assert a["names"] == [HOSTILE] and a["y"] == [5, 7, 2] and a["size"] == [400, 300]
    assert a["injected"] is None
    assert b["names"] == ["fit", None] and b["y"] == [0.25, 0.75] and b["z"] == [[1, 2], [3, 4]]
    assert b["size"] == [500, 250]
    assert sorted(b["images"]) == sorted([f"{alone_url}/photo.png", PIXEL_PNG])
    assert FIGURES[1]["layout"]["images"][0]["source"] == "/photo.png"   # the caller's figures are not changed
    assert marks == 4   # the canvas points are drawn too, as the page draws them
