// The SLAM simulation's figures (like the paper's Figs. 1-3): true vs estimated path with
// the landmarks, per setting; position error and NEES over time for every setting.
// Input: GET /api/simulations/{id}/result (docs/slam.md). Pure: JSON in, {data, layout} out.
import { COLORS, axis, baseLayout } from "./common.js";

const SETTING_WORDS = {
  accurate: "accurate R",
  under: "under-estimated R",
  over: "over-estimated R",
  range_aware: "range-aware R(range)",
  constant_mean: "constant R at the mean σ",
};
const TRUE_COLOR = "#111827";
const TRUE_LANDMARK_COLOR = "#374151";   // truth in black and grey, estimates in the setting's color

export const settingWords = (name) => SETTING_WORDS[name] || name.replace(/_/g, " ");

/** The setting names of a result, in its order, with a stable color each. */
export function settingColors(result) {
  return Object.fromEntries(Object.keys(result.settings).map((name, i) => [name, COLORS[i % COLORS.length]]));
}

const col = (points, k) => points.map((p) => p[k]);

/** Axis ranges around the paths and the mapped landmarks, so a short run is not lost in the whole map. */
function focusRanges(paths, landmarks) {
  const xs = [], ys = [];
  for (const pts of [...paths, ...landmarks]) for (const p of pts) { xs.push(p[0]); ys.push(p[1]); }
  if (!xs.length) return {};
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const pad = 0.08 * Math.max(x1 - x0, y1 - y0, 1e-3);
  return { x: [x0 - pad, x1 + pad], y: [y0 - pad, y1 + pad] };
}

/** One setting: the true path (solid), the estimated path, true landmarks (stars), estimated ones (dots). */
export function slamPaths(result, name) {
  const tr = result.trajectories;
  const est = tr.settings[name];
  const color = settingColors(result)[name];
  const truePath = tr.true_path_m, estPath = est.est_path_m, estLm = est.landmarks_est_m || [];
  const range = focusRanges([truePath, estPath], [estLm]);
  const data = [
    { type: "scatter", mode: "lines", name: "true path", x: col(truePath, 0), y: col(truePath, 1),
      line: { color: TRUE_COLOR, width: 1.5 }, hovertemplate: "true<br>x %{x:.2f} m<br>y %{y:.2f} m<extra></extra>" },
    { type: "scatter", mode: "lines", name: "estimated path", x: col(estPath, 0), y: col(estPath, 1),
      line: { color, width: 2 }, hovertemplate: "estimated<br>x %{x:.2f} m<br>y %{y:.2f} m<extra></extra>" },
    { type: "scatter", mode: "markers", name: "true landmarks", x: col(tr.landmarks_true_m, 0), y: col(tr.landmarks_true_m, 1),
      marker: { symbol: "star", size: 10, color: TRUE_LANDMARK_COLOR, line: { color: "#ffffff", width: 0.5 } },
      hovertemplate: "true landmark<br>x %{x:.2f} m<br>y %{y:.2f} m<extra></extra>" },
    { type: "scatter", mode: "markers", name: "estimated landmarks", x: col(estLm, 0), y: col(estLm, 1),
      marker: { symbol: "circle", size: 6, color },
      hovertemplate: "estimated landmark<br>x %{x:.2f} m<br>y %{y:.2f} m<extra></extra>" },
  ];
  return {
    data,
    layout: baseLayout(`slam-paths-${name}`, `${settingWords(name)}`, {
      xaxis: axis("x [m]", range.x ? { range: range.x } : {}),
      yaxis: axis("y [m]", { scaleanchor: "x", scaleratio: 1, ...(range.y ? { range: range.y } : {}) }),
      margin: { l: 52, r: 10, t: 34, b: 96 },
      legend: { orientation: "h", x: 0, y: -0.2, yanchor: "top", font: { size: 11 } },   // below the x-axis title
      showlegend: true,
    }),
  };
}

/** Mean position error over the seeds against the control step, one line per setting. */
export function slamErrorOverTime(result) {
  const ts = result.timeseries, colors = settingColors(result);
  const data = Object.entries(ts.settings).map(([name, s]) => ({
    type: "scatter", mode: "lines", name: settingWords(name), x: ts.step, y: s.position_error_m_mean,
    line: { color: colors[name], width: 2 },
    hovertemplate: `${settingWords(name)}<br>step %{x}<br>error %{y:.3g} m<extra></extra>`,
  }));
  return {
    data,
    layout: baseLayout("slam-error-time", `Position error over time (mean over ${result.seeds.length} seeds)`, {
      xaxis: axis("control step"), yaxis: axis("position error [m]", { rangemode: "tozero" }),
      legend: { orientation: "v", x: 1.02, xanchor: "left", y: 1, traceorder: "normal" },
      margin: { l: 60, r: 8, t: 40, b: 48 },
    }),
  };
}

/** Mean pose NEES over the seeds (log scale) with the chi-square 95% band of a consistent filter. */
export function slamNeesOverTime(result) {
  const ts = result.timeseries, colors = settingColors(result);
  const data = [];
  const band = ts.nees_chi2_band95;
  const x0 = ts.step[0], x1 = ts.step[ts.step.length - 1];
  if (Array.isArray(band) && band.every((v) => typeof v === "number" && v > 0)) {
    data.push({ type: "scatter", mode: "lines", x: [x0, x1], y: [band[0], band[0]], line: { width: 0, color: "#10b981" },
      hoverinfo: "skip", showlegend: false, name: "95% band lo" });
    data.push({ type: "scatter", mode: "lines", x: [x0, x1], y: [band[1], band[1]], line: { width: 0, color: "#10b981" },
      fill: "tonexty", fillcolor: "rgba(16, 185, 129, 0.18)", name: `95% band if consistent (${band[0].toFixed(2)}–${band[1].toFixed(2)})`,
      hoverinfo: "skip" });
  }
  data.push({ type: "scatter", mode: "lines", x: [x0, x1], y: [3, 3], name: "expected (3 dof)",
    line: { color: "#047857", width: 1, dash: "dash" }, hoverinfo: "skip" });
  for (const [name, s] of Object.entries(ts.settings)) {
    // NEES is 0 (undefined) before the first observation; a log axis cannot show it.
    const y = s.nees_mean.map((v) => (typeof v === "number" && v > 0 ? v : null));
    data.push({ type: "scatter", mode: "lines", name: settingWords(name), x: ts.step, y, line: { color: colors[name], width: 2 },
      hovertemplate: `${settingWords(name)}<br>step %{x}<br>NEES %{y:.3g}<extra></extra>` });
  }
  return {
    data,
    layout: baseLayout("slam-nees-time", `Pose NEES over time (mean over ${result.seeds.length} seeds)`, {
      xaxis: axis("control step"), yaxis: axis("NEES (log scale)", { type: "log", dtick: 1 }),
      legend: { orientation: "v", x: 1.02, xanchor: "left", y: 1, traceorder: "normal" },
      margin: { l: 60, r: 8, t: 40, b: 48 },
    }),
  };
}
