// The rig's figures: the rig with its cameras and board poses, the baseline with its interval, the
// left/right noise correlation per range group, the corners' disparity across the epipolar lines
// after rectification, and the depth noise against depth. Input: GET /api/analyses/{id}/rig
// ({rig, plots}); pure, as every figure module (API JSON in, {data, layout} out).
import { COLORS, axis, baseLayout, colorFor, txt } from "./common.js";
import { DEFAULT_VIEW, extrinsicsView, normaliseView, project, toWorld, viewMatrix } from "./poses.js";

/** A camera at T_cam_cam0 (camera 0's points into it): its frustum's segments in camera 0's frame. */
function frustumSegments(T, size) {
  // camera c's point X_c is at R^T (X_c - t) in camera 0's frame
  const R = T.map((row) => row.slice(0, 3)), t = T.map((row) => row[3]);
  const toCam0 = (p) => [0, 1, 2].map((i) => R[0][i] * (p[0] - t[0]) + R[1][i] * (p[1] - t[1]) + R[2][i] * (p[2] - t[2]));
  const f = size * 1.6;
  const c = [[-size, -size * 0.75, f], [size, -size * 0.75, f], [size, size * 0.75, f], [-size, size * 0.75, f]].map(toCam0);
  const o = toCam0([0, 0, 0]);
  return { centre: o, segments: [[c[0], c[1], c[2], c[3], c[0]], [o, c[0]], [o, c[1]], [o, c[2]], [o, c[3]]] };
}

/** The rig seen from a view: the board poses of every frame (camera 0's frame, coloured by session)
 * as extrinsicsView draws them, every other camera's frustum in its own colour at its pose, and a
 * line between the camera centres labelled with the baseline. */
export function rigView(rigResult, board, view = DEFAULT_VIEW) {
  const { rig, plots } = rigResult;
  const frames = (plots.frames || []).map((f) => ({ T_cam_board: f.T_cam0_board, session: f.session ?? "frames", name: `frame ${f.frame}` }));
  const fig = extrinsicsView(frames, board, view);
  const M = viewMatrix(fig.view.azimuth, fig.view.elevation);
  const depth = Math.max(0.5, ...frames.map((f) => f.T_cam_board[2][3]));
  const size = depth * 0.05;
  const extra = [];
  rig.cameras.forEach((cam, i) => {
    if (i === 0) return;
    const { centre, segments } = frustumSegments(cam.T_cam_cam0, size);
    const x = [], y = [];
    for (const seg of segments) {
      for (const p of seg) { const [sx, sy] = project(M, toWorld(p)); x.push(sx); y.push(sy); }
      x.push(null); y.push(null);
    }
    extra.push({ type: "scatter", mode: "lines", name: txt(cam.name), x, y, line: { color: COLORS[(i + 2) % COLORS.length], width: 2 },
      hoverinfo: "name" });
    const b = rig.baselines[i - 1];
    const [p, q] = [project(M, toWorld([0, 0, 0])), project(M, toWorld(centre))];
    extra.push({ type: "scatter", mode: "lines+text", name: `baseline ${txt(rig.cameras[0].name)}–${txt(cam.name)}`,
      x: [p[0], q[0]], y: [p[1], q[1]], text: ["", b ? `${(1e3 * b.baseline_m).toFixed(2)} mm` : ""],
      textposition: "top center", line: { color: "#111827", width: 1, dash: "dot" }, hoverinfo: "name", showlegend: false });
  });
  fig.data.push(...extra);
  fig.layout.title.text = `The rig: ${rig.cameras.map((c) => txt(c.name)).join(", ")} and ${frames.length} board poses `
    + `(camera ${txt(rig.cameras[0].name)}'s frame; azimuth ${Math.round(fig.view.azimuth)}°, elevation ${Math.round(fig.view.elevation)}°)`;
  fig.layout.uirevision = "rig-view";
  return fig;
}

export { normaliseView };

/** A legend under the x axis's title, placed in pixels (the shared layout's paper-relative place
 * lands on the axis title in a short plot), with the bottom margin it needs for `rows` rows. */
function legendBelow(rows = 1) {
  return { legend: { orientation: "h", x: 0, y: 0, yref: "container", yanchor: "bottom" },
    margin: { l: 60, r: 16, t: 40, b: 60 + 22 * rows } };
}

/** Each pair's baseline with its 95% interval (±1.96 σ under the measured noise, and the solve's own
 * independent-noise interval beside it), and the datasheet's value when one was given. */
export function baselineInterval(rig) {
  const rows = rig.baselines || [];
  const label = (b) => `${txt(b.pair[0])}–${txt(b.pair[1])}`;
  const mm = (v) => 1e3 * v;
  const data = [
    { type: "scatter", mode: "markers", name: "measured, 95% interval (measured noise)",
      x: rows.map((b) => mm(b.baseline_m)), y: rows.map(label),
      error_x: { type: "data", array: rows.map((b) => 1.96 * mm(b.baseline_std_m)), color: COLORS[0], thickness: 2, width: 8 },
      marker: { color: COLORS[0], size: 10 }, hovertemplate: "%{x:.3f} mm ± %{error_x.array:.3f}<extra>%{y}</extra>" },
    { type: "scatter", mode: "markers", name: "95% interval (independent noise)",
      x: rows.map((b) => mm(b.baseline_m)), y: rows.map(label),
      error_x: { type: "data", array: rows.map((b) => 1.96 * mm(b.baseline_std_independent_m ?? b.baseline_std_m)), color: "#9ca3af", thickness: 1, width: 14 },
      marker: { symbol: "line-ew", size: 14, line: { color: "#9ca3af", width: 2 } }, hoverinfo: "skip" },
  ];
  const exp = rig.checks?.expected_baseline;
  if (exp) {
    data.push({ type: "scatter", mode: "markers", name: `datasheet ${exp.expected_mm} mm (${exp.difference_sigmas.toFixed(1)} σ away)`,
      x: [exp.expected_mm], y: [label({ pair: exp.pair })], marker: { symbol: "x", size: 12, color: "#dc2626" },
      hovertemplate: "datasheet %{x} mm<extra></extra>" });
  }
  return {
    data,
    layout: baseLayout("rig-baseline", "Baseline with its 95% interval", {
      xaxis: axis("baseline [mm]"), yaxis: axis("", { type: "category", automargin: true }),
      ...legendBelow(), height: 150 + 60 * rows.length,
    }),
  };
}

/** The left/right correlation of a corner's noise per range group (u and v), with 95% intervals. */
export function pairCorrelation(pairNoise) {
  const groups = (pairNoise.groups || []).filter((g) => g.source !== "all");
  const all = (pairNoise.groups || []).find((g) => g.source === "all");
  const x = groups.map((g) => g.mean_depth_m ?? (g.range_m ? (g.range_m[0] + g.range_m[1]) / 2 : null));
  const trace = (k, name, color, dx) => ({
    type: "scatter", mode: "markers", name, x: x.map((v) => (v == null ? v : v + dx)), y: groups.map((g) => g.correlation_uv[k]),
    text: groups.map((g) => `${txt(g.label)} (${g.source}, ${g.n_pairs} pairs)`),
    error_y: { type: "data", symmetric: false, color, thickness: 1.5, width: 4,
      array: groups.map((g) => (g.correlation_ci95_uv[k] ? g.correlation_ci95_uv[k][1] - g.correlation_uv[k] : 0)),
      arrayminus: groups.map((g) => (g.correlation_ci95_uv[k] ? g.correlation_uv[k] - g.correlation_ci95_uv[k][0] : 0)) },
    marker: { color, size: 9 }, hovertemplate: "%{text}<br>ρ %{y:.3f}<extra>%{fullData.name}</extra>",
  });
  const data = [trace(0, "ρ u", COLORS[0], -0.002), trace(1, "ρ v", COLORS[3], 0.002)];
  const shapes = [{ type: "line", xref: "paper", x0: 0, x1: 1, y0: 0, y1: 0, line: { color: "#9ca3af", width: 1 } }];
  if (all && all.correlation != null) {
    shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, y0: all.correlation, y1: all.correlation, line: { color: "#111827", dash: "dot", width: 1 } });
  }
  return {
    data,
    layout: baseLayout("rig-correlation", `Left/right noise correlation, ${txt(pairNoise.pair[0])}–${txt(pairNoise.pair[1])}`
      + (all && all.correlation != null ? ` (all corners: ${all.correlation.toFixed(3)})` : ""), {
      xaxis: axis("depth from camera 0 [m]"), yaxis: axis("correlation ρ", { range: [-1.05, 1.05] }), shapes, ...legendBelow(),
    }),
  };
}

/** The board corners after rectification: their disparity across the epipolar lines against where
 * they are along them (0 for a perfect rig and noise-free corners), coloured by frame. */
export function epipolarResiduals(pairPlot) {
  if (!pairPlot.across_px) return null;
  const frames = [...new Set(pairPlot.frame)];
  const color = colorFor(frames.map(String));
  const along = pairPlot.horizontal ? pairPlot.rect_u_px : pairPlot.rect_v_px;
  const data = frames.map((f) => {
    const idx = pairPlot.frame.map((v, i) => (v === f ? i : -1)).filter((i) => i >= 0);
    return { type: "scatter", mode: "markers", name: `frame ${f}`, x: idx.map((i) => along[i]), y: idx.map((i) => pairPlot.across_px[i]),
      marker: { size: 4, color: color(String(f)) }, hovertemplate: `frame ${f}<br>%{y:.3f} px<extra></extra>` };
  });
  return {
    data,
    layout: baseLayout("rig-epipolar", `After rectification: each corner's ${pairPlot.horizontal ? "vertical" : "horizontal"} disparity `
      + `(${txt(pairPlot.pair[0])} − ${txt(pairPlot.pair[1])})`, {
      xaxis: axis(`rectified ${pairPlot.horizontal ? "u" : "v"} in ${txt(pairPlot.pair[0])} [px]`),
      yaxis: axis(`${pairPlot.horizontal ? "vertical" : "horizontal"} disparity [px]`), showlegend: frames.length <= 20,
      ...legendBelow(Math.ceil(frames.length / 10)),
    }),
  };
}

/** sigma_Z against depth: the curve Z² σ_d / (f B) with its 95% band (σ_d's interval), the groups'
 * predicted σ_Z and the measured triangulation scatter, both with 95% intervals. */
export function depthNoise(pairPlot) {
  const d = pairPlot.depth_noise;
  if (!d) return null;
  const mm = (a) => a.map((v) => 1e3 * v);
  const pts = d.points || [];
  const err = (key, ci) => ({ type: "data", symmetric: false, thickness: 1.5, width: 4,
    array: pts.map((p) => (p[ci] ? 1e3 * (p[ci][1] - p[key]) : 0)), arrayminus: pts.map((p) => (p[ci] ? 1e3 * (p[key] - p[ci][0]) : 0)) });
  return {
    data: [
      { type: "scatter", mode: "lines", x: d.depth_m, y: mm(d.hi_m), line: { width: 0 }, hoverinfo: "skip", showlegend: false },
      { type: "scatter", mode: "lines", name: "95% band", x: d.depth_m, y: mm(d.lo_m), fill: "tonexty", fillcolor: "rgba(31,119,180,0.15)",
        line: { width: 0 }, hoverinfo: "skip" },
      { type: "scatter", mode: "lines", name: `σ_Z = Z² σ_d / (f B), σ_d ${d.disparity_sigma_px.toFixed(3)} px`, x: d.depth_m, y: mm(d.sigma_m),
        line: { color: COLORS[0], width: 2 }, hovertemplate: "Z %{x:.3f} m<br>σ_Z %{y:.3f} mm<extra></extra>" },
      { type: "scatter", mode: "markers", name: "predicted per group", x: pts.map((p) => p.mean_depth_m), y: pts.map((p) => 1e3 * p.depth_sigma_m),
        text: pts.map((p) => txt(p.label)), error_y: { ...err("depth_sigma_m", "depth_sigma_ci95_m"), color: COLORS[0] },
        marker: { color: COLORS[0], size: 9 }, hovertemplate: "%{text}<br>predicted %{y:.3f} mm<extra></extra>" },
      { type: "scatter", mode: "markers", name: "triangulated scatter", x: pts.map((p) => p.mean_depth_m + 0.003),
        y: pts.map((p) => 1e3 * p.triangulation_sigma_m), text: pts.map((p) => txt(p.label)),
        error_y: { ...err("triangulation_sigma_m", "triangulation_sigma_ci95_m"), color: COLORS[1] },
        marker: { color: COLORS[1], size: 9, symbol: "diamond" }, hovertemplate: "%{text}<br>measured %{y:.3f} mm<extra></extra>" },
    ],
    layout: baseLayout("rig-depth", `Depth noise of ${txt(pairPlot.pair[0])}–${txt(pairPlot.pair[1])} (f ${d.f_px.toFixed(1)} px, B ${(1e3 * d.baseline_m).toFixed(2)} mm)`, {
      xaxis: axis("depth Z [m]"), yaxis: axis("σ_Z [mm]", { rangemode: "tozero" }), ...legendBelow(),
    }),
  };
}
