// sigma versus range (Fig. 10, eq. 21): group points with 95% error bars, the fitted line
// with its 95% band, and the alternative forms. Input: GET /api/analyses/{id}/range-plot.
import { COLORS, axis, baseLayout, txt } from "./common.js";
import { evalForm } from "../format.js";

const ALT_DASH = { constant: "dot", inverse: "dashdot", quadratic: "longdash", linear: "dash" };

function pointTrace(points, name, color, symbol, extra = {}) {
  return {
    type: "scatter", mode: "markers", name,
    x: points.map((p) => p.range_m), y: points.map((p) => p.sigma_px),
    text: points.map((p) => txt(p.label)),
    error_y: { type: "data", symmetric: false, array: points.map((p) => p.sigma_hi - p.sigma_px),
      arrayminus: points.map((p) => p.sigma_px - p.sigma_lo), color, thickness: 1.5, width: 4 },
    marker: { color, size: 9, symbol, line: { color: "#ffffff", width: 1 } },
    hovertemplate: "%{text}<br>range %{x:.3f} m<br>σ %{y:.4f} px<extra>%{fullData.name}</extra>",
    ...extra,
  };
}

/** The traces of one analysis; `tag` prefixes names and `color` sets the main color (for compare). */
export function rangeTraces(rp, { tag = "", color = COLORS[0], alternatives = true, perAxis = true } = {}) {
  const pre = tag ? `${tag}: ` : "";
  const used = rp.points.filter((p) => p.used_in_fit);
  const other = rp.points.filter((p) => !p.used_in_fit);
  const data = [];
  const line = rp.line || { range_m: [] };
  if (line.range_m.length) {
    // The band: lower edge, then upper edge filled down to it.
    data.push({ type: "scatter", mode: "lines", x: line.range_m, y: line.lo, line: { width: 0, color }, hoverinfo: "skip", showlegend: false, name: `${pre}95% band lo` });
    data.push({ type: "scatter", mode: "lines", x: line.range_m, y: line.hi, line: { width: 0, color }, fill: "tonexty",
      fillcolor: hexAlpha(color, 0.15), hoverinfo: "skip", name: `${pre}95% band of the fit` });
    data.push({ type: "scatter", mode: "lines", x: line.range_m, y: line.sigma_px, line: { color, width: 2.5 },
      name: `${pre}fit: ${rp.range_model?.form ?? "linear"}`, hovertemplate: "range %{x:.3f} m<br>σ %{y:.4f} px<extra>fit</extra>" });
  }
  if (used.length) data.push(pointTrace(used, `${pre}groups in the fit`, color, "circle"));
  if (other.length) data.push(pointTrace(other, `${pre}other groups (${other[0].source})`, tag ? color : "#6b7280", "diamond-open", { opacity: 0.8 }));
  if (perAxis && used.length && used[0].sigma_u_px !== undefined) {
    for (const [ax, sym] of [["u", "triangle-right"], ["v", "triangle-up"]]) {
      data.push({ type: "scatter", mode: "markers", name: `${pre}σ_${ax} (fit groups)`, visible: "legendonly",
        x: used.map((p) => p.range_m), y: used.map((p) => p[`sigma_${ax}_px`]), marker: { symbol: sym, size: 8, color } });
    }
  }
  if (alternatives && line.range_m.length) {
    for (const alt of rp.alternatives || []) {
      if (alt.skipped || !alt.params || alt.form === rp.range_model?.form) continue;
      data.push({ type: "scatter", mode: "lines", name: `${pre}alt: ${alt.form} (ΔAIC ${alt.delta_aic?.toFixed(1) ?? "?"})`,
        x: line.range_m, y: line.range_m.map((r) => evalForm(alt.form, alt.params, r)),
        line: { dash: ALT_DASH[alt.form] || "dot", width: 1.5, color: tag ? color : "#6b7280" }, opacity: 0.85,
        hovertemplate: `${alt.form}<br>range %{x:.3f} m<br>σ %{y:.4f} px<extra></extra>` });
    }
  }
  return data;
}

export function sigmaVsRange(rp) {
  return {
    data: rangeTraces(rp),
    layout: baseLayout("sigma-range", "σ versus range: groups (95% error bars), fit with 95% band, alternatives", {
      xaxis: axis("range [m]"),
      yaxis: axis("σ [px]", { rangemode: "tozero" }),
      legend: { orientation: "v", x: 1.02, y: 1, xanchor: "left", traceorder: "normal" },
      margin: { l: 60, r: 8, t: 40, b: 48 },
    }),
  };
}

export function sigmaVsRangeCompare(rpA, rpB, labelA, labelB) {
  return {
    data: [...rangeTraces(rpA, { tag: labelA, color: COLORS[0], alternatives: false, perAxis: false }),
      ...rangeTraces(rpB, { tag: labelB, color: COLORS[1], alternatives: false, perAxis: false })],
    layout: baseLayout("compare-range", "σ versus range, both analyses", {
      xaxis: axis("range [m]"),
      yaxis: axis("σ [px]", { rangemode: "tozero" }),
      legend: { orientation: "v", x: 1.02, y: 1, xanchor: "left", traceorder: "normal" },
      margin: { l: 60, r: 8, t: 40, b: 48 },
    }),
  };
}

function hexAlpha(hex, a) {
  const n = parseInt(hex.slice(1), 16);
  return `rgba(${(n >> 16) & 255}, ${(n >> 8) & 255}, ${n & 255}, ${a})`;
}
