// sigma versus range (Fig. 10, eq. 21): group points with 95% error bars, the fitted curve
// with its 95% band, and the alternative forms. Input: GET /api/analyses/{id}/range-plot.
// Every curve comes sampled from the server (range_plot.curves, evaluated by the RangeModel):
// nothing here evaluates a form.
import { COLORS, axis, baseLayout, txt } from "./common.js";

const ALT_DASH = { constant: "dot", inverse: "dashdot", quadratic: "longdash", linear: "dash" };
/** Shown when a result predates range_plot.curves (its alternatives cannot be drawn). */
export const RERUN_FOR_CURVES = "re-run the analysis to see the alternative fits";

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

/** The chosen fit as a curve: from `curves` when the result has them, else from the older `line`. */
function chosenCurve(rp) {
  const c = (rp.curves || []).find((k) => k.chosen);
  if (c) return c;
  const line = rp.line || {};
  if (!line.range_m?.length) return null;
  return { form: rp.range_model?.form ?? rp.form ?? "linear", range_m: line.range_m, sigma_px: line.sigma_px,
    band95_lo: line.lo, band95_hi: line.hi };
}

/** The traces of one analysis; `tag` prefixes names and `color` sets the main color (for compare). */
export function rangeTraces(rp, { tag = "", color = COLORS[0], alternatives = true, perAxis = true } = {}) {
  const pre = tag ? `${tag}: ` : "";
  const points = rp.points || [];
  const used = points.filter((p) => p.used_in_fit);
  const other = points.filter((p) => !p.used_in_fit);
  const data = [];
  const fit = chosenCurve(rp);
  if (fit) {
    if (fit.band95_lo?.length && fit.band95_hi?.length) {
      // The band: lower edge, then upper edge filled down to it.
      data.push({ type: "scatter", mode: "lines", x: fit.range_m, y: fit.band95_lo, line: { width: 0, color }, hoverinfo: "skip", showlegend: false, name: `${pre}95% band lo` });
      data.push({ type: "scatter", mode: "lines", x: fit.range_m, y: fit.band95_hi, line: { width: 0, color }, fill: "tonexty",
        fillcolor: hexAlpha(color, 0.15), hoverinfo: "skip", name: `${pre}95% band of the fit` });
    }
    data.push({ type: "scatter", mode: "lines", x: fit.range_m, y: fit.sigma_px, line: { color, width: 2.5 },
      name: `${pre}fit: ${fit.form}`, hovertemplate: "range %{x:.3f} m<br>σ %{y:.4f} px<extra>fit</extra>" });
  }
  if (used.length) data.push(pointTrace(used, `${pre}groups in the fit`, color, "circle"));
  if (other.length) data.push(pointTrace(other, `${pre}${other[0].source === "tag" ? "session" : "measured"} groups, not in the fit`, tag ? color : "#6b7280", "diamond-open", { opacity: 0.8 }));
  if (perAxis && used.length && used[0].sigma_u_px !== undefined) {
    for (const [ax, sym] of [["u", "triangle-right"], ["v", "triangle-up"]]) {
      data.push({ type: "scatter", mode: "markers", name: `${pre}σ_${ax} (fit groups)`, visible: "legendonly",
        x: used.map((p) => p.range_m), y: used.map((p) => p[`sigma_${ax}_px`]), marker: { symbol: sym, size: 8, color } });
    }
  }
  if (alternatives) {
    for (const c of (rp.curves || []).filter((k) => !k.chosen)) {
      data.push({ type: "scatter", mode: "lines", name: `${pre}alt: ${c.label ?? c.form}`,
        x: c.range_m, y: c.sigma_px,
        line: { dash: ALT_DASH[c.form] || "dot", width: 1.5, color: tag ? color : "#6b7280" }, opacity: 0.85,
        hovertemplate: `${c.form}<br>range %{x:.3f} m<br>σ %{y:.4f} px<extra></extra>` });
    }
  }
  return data;
}

/**
 * [{range_m, sigma_px, R_px2_diag}] of R(r) at the edges and middle of the valid range, as the server
 * evaluated them (range_plot.samples); an older result without them gives the first, middle and last
 * points of the fitted line (also the server's numbers, at the line's own ranges).
 */
export function rangeSamples(rp) {
  const s = rp.samples;
  if (s?.range_m?.length) return s.range_m.map((r, i) => ({ range_m: r, sigma_px: s.sigma_px[i], R_px2_diag: s.R_px2[i][0][0] }));
  const line = rp.line || {};
  const n = line.range_m?.length || 0;
  if (!n) return [];
  return [...new Set([0, Math.floor((n - 1) / 2), n - 1])].map((i) => ({ range_m: line.range_m[i], sigma_px: line.sigma_px[i], R_px2_diag: line.sigma_px[i] ** 2 }));
}

/** True when the result lists fitted alternatives but not their sampled curves (an older result). */
export const lacksCurves = (rp) => !rp.curves && (rp.alternatives || []).some((a) => !a.skipped && a.form !== (rp.range_model?.form ?? rp.form));

/** The dashed curve of a rendered project's known sigma(range) (truth.sigma_curve, sampled by the server). */
export function truthTrace(truth) {
  const c = truth?.sigma_curve;
  if (!c?.range_m?.length) return null;
  return { type: "scatter", mode: "lines", name: "truth (rendered)", x: c.range_m, y: c.sigma_px,
    line: { color: "#111827", dash: "dash", width: 2 }, hovertemplate: "truth<br>range %{x:.3f} m<br>σ %{y:.4f} px<extra></extra>" };
}

export function sigmaVsRange(rp, { truth = null } = {}) {
  const truthLine = truthTrace(truth);
  const note = lacksCurves(rp) ? [{ xref: "paper", yref: "paper", x: 0.99, y: 0.99, xanchor: "right", yanchor: "top",
    text: RERUN_FOR_CURVES, showarrow: false, font: { size: 11, color: "#6b7280" } }] : [];
  return {
    data: truthLine ? [...rangeTraces(rp), truthLine] : rangeTraces(rp),
    layout: baseLayout("sigma-range", "σ versus range: groups (95% error bars), fit with 95% band, alternatives", {
      xaxis: axis("range [m]"),
      yaxis: axis("σ [px]", { rangemode: "tozero" }),
      legend: { orientation: "v", x: 1.02, y: 1, xanchor: "left", traceorder: "normal" },
      margin: { l: 60, r: 8, t: 40, b: 48 },
      annotations: note,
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
