// Per-image figures: the error bar chart and one image with its residual arrows (Fig. 5).
import { plural } from "../format.js";
import { axis, baseLayout, colorFor, legendProxy, txt } from "./common.js";

const ARROW_COLOR = "#facc15";

/** RMS per used image; one trace per session; customdata = [image_id, name]. `clickable`: the page
 * opens an image on a bar click (the dashboard; the offline report does not). */
export function perImageBars(images, { worstFirst = false, clickable = true, threshold = null } = {}) {
  const rows = images.filter((r) => typeof r.rms_px === "number");
  const order = worstFirst ? [...rows].sort((a, b) => b.rms_px - a.rms_px) : rows;
  const sessions = [...new Set(rows.map((r) => r.session))];
  const color = colorFor(sessions);
  const data = sessions.map((s) => {
    const mine = order.filter((r) => r.session === s);
    return {
      type: "bar", name: txt(s),
      x: mine.map((r) => txt(r.name)), y: mine.map((r) => r.rms_px),
      customdata: mine.map((r) => [r.image_id, r.name]),
      marker: threshold == null ? { color: color(s) } : {
        color: color(s), opacity: mine.map((r) => (r.rms_px > threshold ? 0.35 : 1)),
        line: { color: mine.map((r) => (r.rms_px > threshold ? "#dc2626" : color(s))), width: mine.map((r) => (r.rms_px > threshold ? 2 : 0)) },
      },
      hovertemplate: "%{x}<br>RMS %{y:.3f} px<extra>%{fullData.name}</extra>",
    };
  });
  const mean = rows.length ? Math.sqrt(rows.reduce((acc, r) => acc + r.rms_px ** 2, 0) / rows.length) : 0;
  return {
    data,
    layout: baseLayout("per-image", `Reprojection RMS per image${worstFirst ? " (worst first)" : ""}${clickable ? " — click a bar to inspect" : ""}`, {
      barmode: "overlay",
      bargap: 0.15,
      xaxis: axis("", { type: "category", categoryorder: "array", categoryarray: order.map((r) => txt(r.name)), showgrid: false, showticklabels: order.length <= 40, tickangle: -60, automargin: order.length <= 40 }),
      yaxis: axis("RMS [px]", { rangemode: "tozero" }),
      shapes: rows.length ? [{ type: "line", xref: "paper", x0: 0, x1: 1, y0: mean, y1: mean, line: { color: "#374151", dash: "dot", width: 1 } },
        ...(threshold == null ? [] : [perImageThresholdShape(threshold)])] : [],
      annotations: rows.length ? [{ xref: "paper", x: 1, y: mean, xanchor: "right", yanchor: "bottom", text: `overall ${mean.toFixed(3)} px`, showarrow: false, font: { size: 11, color: "#374151" } },
        ...(threshold == null ? [] : [{ xref: "paper", x: 0, y: threshold, xanchor: "left", yanchor: "bottom", showarrow: false,
          text: `exclusion threshold ${threshold.toFixed(3)} px: ${plural(rows.filter((r) => r.rms_px > threshold).length, "image")} above (click the red line, then drag it)`,
          font: { size: 11, color: "#b91c1c" }, bgcolor: "rgba(255,255,255,0.8)" }])] : [],
      // the legend between the title and the bars, with room for both (they never overlap)
      legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", xanchor: "left" },
      margin: { l: 60, r: 16, t: 76, b: 40 },
    }),
  };
}

/** The draggable threshold line of perImageBars (shapes[1]): plotly lets the user move it (editable). */
export function perImageThresholdShape(y) {
  return { type: "line", name: "threshold", editable: true, xref: "paper", x0: 0, x1: 1, y0: y, y1: y,
    line: { color: "#dc2626", width: 3 } };
}

/** A scale that makes the median residual `fraction` of the image diagonal (readable arrows). */
export function autoArrowScale(du, dv, imageSizePx, fraction = 0.03) {
  // typed and sqrt (not Math.hypot, which is several times slower): 30k residuals in ~1 ms
  const all = new Float64Array(du.length);
  let n = 0;
  for (let i = 0; i < du.length; i++) {
    const m = Math.sqrt(du[i] * du[i] + dv[i] * dv[i]);
    if (m > 0) all[n++] = m;
  }
  if (!n) return 50;
  const median = nthSmallest(all.subarray(0, n), Math.floor(n / 2));   // what sort()[n / 2] gives
  const [w, h] = imageSizePx || [640, 480];
  const raw = (fraction * Math.hypot(w, h)) / median;
  const nice = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000];
  return nice.reduce((best, s) => (Math.abs(Math.log(s / raw)) < Math.abs(Math.log(best / raw)) ? s : best), nice[0]);
}

/** The k-th smallest value of `a` (0-based), reordering `a` (Hoare's selection): linear time,
 * where sorting 30k magnitudes took ~20 ms on a page's first run. */
export function nthSmallest(a, k) {
  let lo = 0, hi = a.length - 1;
  while (lo < hi) {
    const pivot = a[(lo + hi) >> 1];
    let i = lo, j = hi;
    while (i <= j) {
      while (a[i] < pivot) i++;
      while (a[j] > pivot) j--;
      if (i <= j) { const t = a[i]; a[i] = a[j]; a[j] = t; i++; j--; }
    }
    if (k <= j) hi = j;
    else if (k >= i) lo = i;
    else return a[k];
  }
  return a[k];
}

/** A canvas "segments" mark (canvas_layer.js): each corner (u, v) to corner + scale * residual. */
export function residualArrows(res, scale, style) {
  const n = res.u_px.length;
  const x1 = new Float64Array(n), y1 = new Float64Array(n);
  for (let i = 0; i < n; i++) { x1[i] = res.u_px[i] + scale * res.du_px[i]; y1[i] = res.v_px[i] + scale * res.dv_px[i]; }
  return { kind: "segments", x0: res.u_px, y0: res.v_px, x1, y1, ...style };
}

/** Each corner's 1-sigma axes [major, minor] px of its covariance from the image noise
 * (res.cov_uu_px2, cov_uv_px2, cov_vv_px2: the detector's, core/corner_uncertainty.py), or null
 * when the result has none (older results, given corners). */
export function cornerSigmas(res) {
  if (!res.cov_uu_px2) return null;
  return res.cov_uu_px2.map((uu, i) => {
    const uv = res.cov_uv_px2[i], vv = res.cov_vv_px2[i];
    if (uu == null || uv == null || vv == null) return [null, null];
    const mid = (uu + vv) / 2, r = Math.hypot((uu - vv) / 2, uv);
    return [Math.sqrt(mid + r), Math.sqrt(Math.max(mid - r, 0))];
  });
}

/** The rows of res flagged as outliers. */
export const outlierRows = (res) => res.outlier.map((o, i) => (o ? i : -1)).filter((i) => i >= 0);

/**
 * One image with its residual arrows drawn over it (observed corner -> observed + scale * residual),
 * outlier corners circled. res = GET /api/analyses/{id}/residuals?image=...
 */
export function imageArrows(res, { scale = 50, imageUrl = null } = {}) {
  const [w, h] = res.image.image_size_px || [640, 480];
  const out = outlierRows(res);
  const sigma = cornerSigmas(res);
  const data = [
    legendProxy(`residual × ${scale}`, { mode: "lines", line: { color: ARROW_COLOR, width: 2 } }),
    {
      type: "scatter", mode: "markers", name: "corner",
      x: res.u_px, y: res.v_px,
      customdata: res.du_px.map((d, i) => [d, res.dv_px[i], res.id[i], ...(sigma ? sigma[i] : [])]),
      marker: { size: 5, color: "#22d3ee", line: { color: "#0e7490", width: 1 } },
      hovertemplate: "corner %{customdata[2]}<br>u %{x:.1f}, v %{y:.1f} px<br>residual (%{customdata[0]:.3f}, %{customdata[1]:.3f}) px"
        + (sigma ? "<br>σ from image noise %{customdata[3]:.4f} × %{customdata[4]:.4f} px" : "") + "<extra></extra>",
    },
    {
      type: "scatter", mode: "markers", name: "outlier corner",
      x: out.map((i) => res.u_px[i]), y: out.map((i) => res.v_px[i]),
      marker: { size: 16, symbol: "circle-open", color: "#ef4444", line: { width: 2.5 } },
      hoverinfo: "skip",
    },
  ];
  // The arrows on a canvas over the image (canvas_layer.js): as SVG markers they were most of
  // this plot's drawing time.
  const canvas = [residualArrows(res, scale, { legend: 0, width: 2, head: 8, color: ARROW_COLOR })];
  const layout = baseLayout(`arrows-${res.image.image_id ?? res.image.name}`, `Residuals on ${txt(res.image.name)} (arrows × ${scale})`, {
    xaxis: axis("u [px]", { range: [-0.5, w - 0.5], showgrid: false, constrain: "domain" }),
    yaxis: axis("v [px]", { range: [h - 0.5, -0.5], showgrid: false, scaleanchor: "x", scaleratio: 1, constrain: "domain" }),
    plot_bgcolor: "#111827",
    legend: { orientation: "h", x: 0, y: 1.0, yanchor: "bottom", bgcolor: "rgba(255,255,255,0.8)" },
    margin: { l: 56, r: 12, t: 64, b: 44 },
    images: imageUrl ? [{
      source: imageUrl, xref: "x", yref: "y", x: -0.5, y: -0.5, sizex: w, sizey: h,
      xanchor: "left", yanchor: "top", sizing: "stretch", layer: "below", opacity: 1,
    }] : [],
  });
  layout.title.y = 0.98;
  return { data, canvas, canvasAbove: true, layout };
}
