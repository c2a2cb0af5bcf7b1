// Board poses in the camera frame (MATLAB's showExtrinsics, camera-centric), coloured by session:
// a 3-D view projected here and drawn with plain 2-D scatter traces (filled board quads, the
// camera's frustum and axes, a floor grid), so it needs neither WebGL nor plotly's 3-D traces,
// which the dashboard's slim plotly.js bundle leaves out. Rotating re-projects and redraws.
// Input: the result summary's images (T_cam_board: 3x4, board frame -> camera frame, metres) and board.
import { baseLayout, colorFor, txt } from "./common.js";

/** The view a page opens with: behind and above the camera, a little to its left. */
export const DEFAULT_VIEW = Object.freeze({ azimuth: -35, elevation: 25 });

/** The board's outline corners (metres, board frame): the inner-corner grid plus one square around. */
function outline(board) {
  const s = board.square_mm / 1000;
  const cols = board.cols ?? (board.squares_x - 1), rows = board.rows ?? (board.squares_y - 1);
  return [[-s, -s], [cols * s, -s], [cols * s, rows * s], [-s, rows * s]];
}

const apply = (T, [x, y]) => [0, 1, 2].map((i) => T[i][0] * x + T[i][1] * y + T[i][3]);

/** Rows with a pose: [{row, corners: [[x,y,z] x4] in the camera frame}]. */
export function poseQuads(images, board) {
  const quad = outline(board);
  return images.filter((r) => Array.isArray(r.T_cam_board)).map((r) => ({ row: r, corners: quad.map((p) => apply(r.T_cam_board, p)) }));
}

/** Camera frame (x right, y down, z forward) -> the plot's world: X right, Y forward (depth), Z up. */
export const toWorld = ([x, y, z]) => [x, z, -y];

/** The orthographic view matrix of MATLAB's view(az, el) (degrees): rows are the screen's right,
 * the screen's up, and the direction towards the viewer. az rotates about the up axis Z, from
 * looking along +Y (az = 0: behind the camera, looking where it looks); el lifts the eye above
 * the XY plane (el = 90: straight down, Y pointing up the screen). */
export function viewMatrix(azimuthDeg, elevationDeg) {
  const a = (azimuthDeg * Math.PI) / 180, e = (elevationDeg * Math.PI) / 180;
  const ca = Math.cos(a), sa = Math.sin(a), ce = Math.cos(e), se = Math.sin(e);
  return [[ca, sa, 0], [-se * sa, se * ca, ce], [ce * sa, -ce * ca, se]];
}

/** A world point -> [screen x, screen y, depth towards the viewer] under the view matrix M. */
export function project(M, [X, Y, Z]) {
  return [M[0][0] * X + M[0][1] * Y + M[0][2] * Z, M[1][0] * X + M[1][1] * Y + M[1][2] * Z, M[2][0] * X + M[2][1] * Y + M[2][2] * Z];
}

/** Azimuth in (-180, 180], elevation clamped to [-90, 90]. */
export function normaliseView({ azimuth, elevation }) {
  let a = ((Number(azimuth) % 360) + 360) % 360;
  if (a > 180) a -= 360;
  return { azimuth: a, elevation: Math.max(-90, Math.min(90, Number(elevation))) };
}

/** Polylines (null-separated) of world segments, projected: {x, y}. */
function lines(M, segments) {
  const x = [], y = [];
  for (const seg of segments) {
    for (const p of seg) { const [sx, sy] = project(M, p); x.push(sx); y.push(sy); }
    x.push(null); y.push(null);
  }
  return { x, y };
}

/** "#1f77b4" -> "rgba(31,119,180,0.35)": see-through fills with solid outlines, so each board shows. */
const translucent = (hex, alpha) => `rgba(${[1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16)).join(",")},${alpha})`;

const niceStep = (span) => [0.05, 0.1, 0.2, 0.25, 0.5, 1, 2, 5].find((s) => span / s <= 8) ?? 10;

/** The projected 3-D view: per session one filled trace holding all its boards (null-separated;
 * sessions drawn far to near), the camera as a frustum with its x (red), y (green) and z (blue)
 * axes, and a floor grid with depth labels. Each board trace carries meta "boards" and, per
 * vertex, the image's name in customdata. */
export function extrinsicsView(images, board, view = DEFAULT_VIEW) {
  const { azimuth, elevation } = normaliseView(view);
  const M = viewMatrix(azimuth, elevation);
  const quads = poseQuads(images, board).map((q) => ({ ...q, world: q.corners.map(toWorld) }));
  const color = colorFor(quads.map((q) => q.row.session));
  const sessions = [...new Set(quads.map((q) => q.row.session))];
  const all = quads.flatMap((q) => q.world);
  const maxY = Math.max(0.5, ...all.map((p) => p[1]));
  const xs = all.map((p) => p[0]);
  const spanX = Math.max(0.2, ...xs.map(Math.abs));
  const floorZ = Math.min(-0.05 * maxY, ...all.map((p) => p[2]));

  const boardTraces = sessions.map((session, rank) => {
    const mine = quads.filter((q) => q.row.session === session);
    const x = [], y = [], names = [];
    let depth = 0;
    for (const q of mine) {
      for (const p of [...q.world, q.world[0]]) {
        const [sx, sy, d] = project(M, p);
        x.push(sx); y.push(sy); names.push(q.row.name); depth += d;
      }
      x.push(null); y.push(null); names.push(null);
    }
    return { depth: depth / Math.max(1, x.length), trace: {
      type: "scatter", mode: "lines", name: txt(session), legendgroup: session, legendrank: rank + 1, meta: "boards",
      x, y, customdata: names, fill: "toself", fillcolor: translucent(color(session), 0.35),
      line: { color: color(session), width: 1 }, hoveron: "points+fills",
      hovertemplate: `%{customdata}<br>${txt(session)}<extra></extra>`,
    } };
  }).sort((p, q) => p.depth - q.depth).map((p) => p.trace);   // far first: nearer sessions paint over

  // the floor grid: lines along the depth and across, every `step` metres, labelled along x = 0
  const step = niceStep(Math.max(maxY, 2 * spanX));
  const x0 = -Math.ceil(spanX / step) * step, x1 = -x0, y1 = Math.ceil(maxY / step) * step;
  const grid = [];
  for (let gx = x0; gx <= x1 + 1e-9; gx += step) grid.push([[gx, 0, floorZ], [gx, y1, floorZ]]);
  for (let gy = 0; gy <= y1 + 1e-9; gy += step) grid.push([[x0, gy, floorZ], [x1, gy, floorZ]]);
  const labels = [];
  for (let gy = step; gy <= y1 + 1e-9; gy += step) labels.push([gy, project(M, [x1, gy, floorZ])]);

  // the camera: a pyramid from the optical centre to an image rectangle ahead, and its axes
  const s = maxY * 0.05, f = s * 1.6;
  const c = [[-s, -s * 0.75, f], [s, -s * 0.75, f], [s, s * 0.75, f], [-s, s * 0.75, f]].map(toWorld);
  const o = [0, 0, 0];
  const frustum = [[c[0], c[1], c[2], c[3], c[0]], [o, c[0]], [o, c[1]], [o, c[2]], [o, c[3]]];
  const ax = s * 2.2;
  const camAxes = [["x", "#dc2626", [ax, 0, 0]], ["y", "#16a34a", toWorld([0, ax, 0])], ["z", "#2563eb", toWorld([0, 0, ax])]];

  const data = [
    { type: "scatter", mode: "lines", name: "floor grid", ...lines(M, grid), line: { color: "#e5e7eb", width: 1 }, hoverinfo: "skip", showlegend: false },
    { type: "scatter", mode: "text", name: "depth", x: labels.map((l) => l[1][0]), y: labels.map((l) => l[1][1]),
      text: labels.map((l) => `${+l[0].toFixed(2)} m`), textposition: "middle right", textfont: { color: "#6b7280", size: 10 }, hoverinfo: "skip", showlegend: false },
    ...boardTraces,
    { type: "scatter", mode: "lines", name: "camera", ...lines(M, frustum), line: { color: "#111827", width: 2 }, hoverinfo: "name", showlegend: false },
    ...camAxes.map(([n, col, end]) => {
      const [p, q] = [project(M, o), project(M, end)];
      return { type: "scatter", mode: "lines+text", name: `camera ${n}`, x: [p[0], q[0]], y: [p[1], q[1]], text: ["", n],
        textposition: "top center", textfont: { color: col }, line: { color: col, width: 2 }, hoverinfo: "skip", showlegend: false };
    }),
  ];
  // the same scale at every angle: ranges hold the sphere around everything drawn
  const box = [...all, o];   // the floor grid may leave the plot at some angles; the boards and the camera never do
  const lo = [0, 1, 2].map((i) => Math.min(...box.map((p) => p[i]))), hi = [0, 1, 2].map((i) => Math.max(...box.map((p) => p[i])));
  const centre = lo.map((v, i) => (v + hi[i]) / 2);
  const radius = 1.05 * Math.max(...box.map((p) => Math.hypot(p[0] - centre[0], p[1] - centre[1], p[2] - centre[2])));
  const [cx, cy] = project(M, centre);
  const hidden = { visible: true, showgrid: false, zeroline: false, showticklabels: false, ticks: "", showline: false, fixedrange: true };
  return {
    data,
    view: { azimuth, elevation },
    layout: baseLayout("extrinsics-view", `Board poses seen from the camera (${quads.length} boards; azimuth ${Math.round(azimuth)}°, elevation ${Math.round(elevation)}°)`, {
      xaxis: { ...hidden, range: [cx - radius, cx + radius] }, yaxis: { ...hidden, range: [cy - radius, cy + radius], scaleanchor: "x", scaleratio: 1 },
      dragmode: false, showlegend: true,
      legend: { orientation: "h", x: 0, y: 1.0, yanchor: "bottom" },
      margin: { l: 8, r: 8, t: 56, b: 8 },
    }),
  };
}
