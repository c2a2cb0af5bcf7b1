// The whole imager: every corner's residual as a vector, and a regional map of bias / sigma.
import { UNDER_CANVAS, axis, baseLayout, legendProxy } from "./common.js";
import { autoArrowScale, outlierRows, residualArrows } from "./images.js";

/** Image size of an analysis (all images share one camera). */
export const imageSize = (res) => (res.images.find((i) => i.image_size_px) || {}).image_size_px || [640, 480];

/** The field's starting arrow scale: shorter arrows when many corners crowd the imager. */
export const fieldArrowScale = (res) => autoArrowScale(res.du_px, res.dv_px, imageSize(res), res.u_px.length > 500 ? 0.012 : 0.025);

/**
 * Every corner's residual as an arrow and every corner as a point, drawn on a 2D canvas under
 * the plot (canvas_layer.js: 30k of each in tens of ms); outliers circled in SVG on top.
 */
export function vectorField(res, { scale = 50 } = {}) {
  const [w, h] = imageSize(res);
  const n = res.u_px.length;
  const out = outlierRows(res);
  return {
    data: [
      legendProxy(`residual × ${scale} (${n} corners)`, { mode: "lines", line: { color: ARROW_COLOR, width: 1 } }),
      legendProxy("corner", { mode: "markers", marker: { size: 4, color: POINT_COLOR, symbol: "square" } }),
      { type: "scatter", mode: "markers", name: `outlier corner (${out.length})`,
        x: out.map((i) => res.u_px[i]), y: out.map((i) => res.v_px[i]),
        marker: { size: 7, symbol: "circle-open", color: "#dc2626", line: { width: 1.5 } }, hoverinfo: "skip" },
    ],
    canvas: [
      residualArrows(res, scale, { legend: 0, width: 1, color: ARROW_COLOR, opacity: 0.8 }),
      { kind: "points", legend: 1, x: res.u_px, y: res.v_px, size: n > 5000 ? 2 : 3, color: POINT_COLOR },
    ],
    layout: baseLayout("field", `Residual vector field, all images (× ${scale})`, {
      ...UNDER_CANVAS,
      xaxis: axis("u [px]", { range: [-0.5, w - 0.5], constrain: "domain" }),
      yaxis: axis("v [px]", { range: [h - 0.5, -0.5], scaleanchor: "x", scaleratio: 1, constrain: "domain" }),
      legend: { orientation: "h", x: 0, y: 1.0, yanchor: "bottom" },
      margin: { l: 56, r: 12, t: 64, b: 44 },
    }),
  };
}

const ARROW_COLOR = "#2563eb";
const POINT_COLOR = "#111827";

export const REGION_STATS = {
  mean_abs: { label: "mean |r| [px]", colorscale: "Viridis", signed: false },
  sigma: { label: "σ per axis [px]", colorscale: "Viridis", signed: false },
  bias_u: { label: "mean du (bias u) [px]", colorscale: "RdBu", signed: true },
  bias_v: { label: "mean dv (bias v) [px]", colorscale: "RdBu", signed: true },
  count: { label: "corners per cell", colorscale: "Greys", signed: false },
};

/** Per-cell statistics over an nx x ny grid of the image: {z[row][col], n[row][col], xs, ys}. */
export function regionGrid(res, stat = "mean_abs", nx = 8, ny = 6) {
  const [w, h] = imageSize(res);
  const cells = Array.from({ length: ny }, () => Array.from({ length: nx }, () => ({ n: 0, su: 0, sv: 0, suu: 0, svv: 0, sabs: 0 })));
  for (let i = 0; i < res.u_px.length; i++) {
    const cx = Math.min(nx - 1, Math.max(0, Math.floor(((res.u_px[i] + 0.5) / w) * nx)));
    const cy = Math.min(ny - 1, Math.max(0, Math.floor(((res.v_px[i] + 0.5) / h) * ny)));
    const c = cells[cy][cx], du = res.du_px[i], dv = res.dv_px[i];
    c.n++; c.su += du; c.sv += dv; c.suu += du * du; c.svv += dv * dv; c.sabs += Math.sqrt(du * du + dv * dv);
  }
  const value = (c) => {
    if (!c.n) return null;
    switch (stat) {
      case "mean_abs": return c.sabs / c.n;
      case "sigma": return Math.sqrt((c.suu + c.svv) / (2 * c.n));   // RMS per axis about zero
      case "bias_u": return c.su / c.n;
      case "bias_v": return c.sv / c.n;
      default: return c.n;
    }
  };
  return {
    z: cells.map((row) => row.map(value)),
    n: cells.map((row) => row.map((c) => c.n)),
    xs: Array.from({ length: nx }, (_, i) => ((i + 0.5) * w) / nx - 0.5),
    ys: Array.from({ length: ny }, (_, j) => ((j + 0.5) * h) / ny - 0.5),
    size: [w, h],
  };
}

export function regionalMap(res, { stat = "mean_abs", nx = 8, ny = 6 } = {}) {
  const g = regionGrid(res, stat, nx, ny);
  const spec = REGION_STATS[stat] || REGION_STATS.mean_abs;
  const flat = g.z.flat().filter((v) => v !== null);
  const maxAbs = flat.length ? Math.max(...flat.map(Math.abs)) : 1;
  const [w, h] = g.size;
  return {
    data: [{
      type: "heatmap", x: g.xs, y: g.ys, z: g.z, customdata: g.n,
      colorscale: spec.colorscale, reversescale: spec.signed,
      zmin: spec.signed ? -maxAbs : undefined, zmax: spec.signed ? maxAbs : undefined,
      colorbar: { title: { text: spec.label, side: "right" }, thickness: 14 },
      hovertemplate: `cell at u≈%{x:.0f}, v≈%{y:.0f}<br>${spec.label}: %{z:.4f}<br>%{customdata} corners<extra></extra>`,
      texttemplate: "%{z:.3f}", textfont: { size: 10 },
      xgap: 1, ygap: 1,
    }],
    layout: baseLayout("regions", `Regional map (${nx}×${ny} cells): ${spec.label}`, {
      xaxis: axis("u [px]", { range: [-0.5, w - 0.5], constrain: "domain", showgrid: false }),
      yaxis: axis("v [px]", { range: [h - 0.5, -0.5], scaleanchor: "x", scaleratio: 1, constrain: "domain", showgrid: false }),
      margin: { l: 56, r: 12, t: 40, b: 44 },
    }),
  };
}
