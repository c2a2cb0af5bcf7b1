"""The board-poses view's projection (figures/poses.js), run as the browser loads the module:
a known point at a known azimuth and elevation lands where the matrix of MATLAB's view(az, el) puts it."""

from __future__ import annotations

import math

import pytest
from e2e_helpers import run_on_dashboard

pytestmark = pytest.mark.browser

CHECKS = """async () => {
  const F = await import('/static/js/figures/index.js');
  const out = {};
  out.p = F.project(F.viewMatrix(30, 45), [1, 2, 3]);
  out.front = [[1, 0, 0], [0, 0, 1], [0, 1, 0]].map((p) => F.project(F.viewMatrix(0, 0), p));
  out.side = [[1, 0, 0], [0, 1, 0]].map((p) => F.project(F.viewMatrix(90, 0), p));
  out.top = F.project(F.viewMatrix(0, 90), [0, 1, 0]);
  const M = F.viewMatrix(-35, 25);
  out.gram = M.map((r) => M.map((q) => r[0] * q[0] + r[1] * q[1] + r[2] * q[2]));
  out.world = F.toWorld([1, 2, 3]);
  out.norm = [F.normaliseView({ azimuth: 190, elevation: 120 }), F.normaliseView({ azimuth: -540, elevation: -95 })];
  // one 3x3-inner-corner board (10 mm squares) 1 m ahead of the camera, facing it
  const board = { cols: 3, rows: 3, square_mm: 10 };
  const T = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1]];
  const images = [{ name: 'a.png', session: 's1', T_cam_board: T }, { name: 'b.png', session: 's2', T_cam_board: T },
                  { name: 'c.png', session: 's1', T_cam_board: null }];
  const fig = F.extrinsicsView(images, board, { azimuth: 30, elevation: 45 });
  const boards = fig.data.filter((t) => t.meta === 'boards');
  out.boards = boards.map((t) => [t.legendgroup, t.fillcolor, t.type, [...new Set(t.customdata.filter(Boolean))]]);
  out.first = [boards[0].x[0], boards[0].y[0]];   // the outline's first corner: board (-s, -s) -> camera (-0.01, -0.01, 1)
  out.expected = F.project(F.viewMatrix(30, 45), F.toWorld([-0.01, -0.01, 1]));
  out.types = [...new Set(fig.data.map((t) => t.type))];
  out.view = fig.view;
  return out;
}"""


def test_projection_and_figure(page, servers):
    out = run_on_dashboard(page, servers, CHECKS)
    r = math.sqrt(0.5)
    # by hand: screen x = cos az X + sin az Y; screen y = -sin el sin az X + sin el cos az Y + cos el Z;
    # depth = cos el sin az X - cos el cos az Y + sin el Z
    c30, s30 = math.sqrt(3) / 2, 0.5
    assert out["p"] == pytest.approx([c30 + 2 * s30, r * (-s30 + 2 * c30 + 3), r * (s30 - 2 * c30 + 3)])
    assert out["front"] == [pytest.approx([1, 0, 0]), pytest.approx([0, 1, 0]), pytest.approx([0, 0, -1])]
    assert out["side"] == [pytest.approx([0, 0, 1], abs=1e-12), pytest.approx([1, 0, 0], abs=1e-12)]
    assert out["top"] == pytest.approx([0, 1, 0], abs=1e-12)   # from above, forward points up the screen
    for i, row in enumerate(out["gram"]):
        assert row == pytest.approx([1.0 if j == i else 0.0 for j in range(3)], abs=1e-12)
    assert out["world"] == [1, 3, -2]   # camera x right, y down, z forward -> X right, Y forward, Z up
    assert out["norm"] == [{"azimuth": -170, "elevation": 90}, {"azimuth": 180, "elevation": -90}]
    assert out["boards"] == [["s1", "rgba(31,119,180,0.35)", "scatter", ["a.png"]],
                             ["s2", "rgba(255,127,14,0.35)", "scatter", ["b.png"]]]
    assert out["first"] == pytest.approx(out["expected"][:2])
    assert out["types"] == ["scatter"]   # nothing 3-D: the slim plotly.js bundle draws it
    assert out["view"] == {"azimuth": 30, "elevation": 45}
