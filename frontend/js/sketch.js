// A still SVG of a simple figure (bars, lines, markers on two linear or category axes), drawn
// while plotly.js is still being fetched and compiled (on a cold link, about a second of the
// main thread): the first screen shows its figures at once, and plots.js replaces each sketch
// in place by the interactive plot. Only the figure's own numbers are drawn (no hover, no zoom);
// figures it cannot draw faithfully (heat maps, canvas marks, many points) are left to plotly.
import { COLORS } from "./figures/common.js";

const SVG = "http://www.w3.org/2000/svg";
const MAX_POINTS = 3000;   // above this a sketch costs more than it saves
const FONT = "system-ui, -apple-system, Segoe UI, Roboto, sans-serif";

/** Whether sketchFigure can draw fig. */
export function canSketch(fig) {
  if (fig.canvas || !fig.data?.length || fig.layout?.xaxis?.visible === false) return false;
  let n = 0;
  for (const t of fig.data) {
    // one pair of plain axes; no filled shapes (the board poses' projected 3-D view)
    if (!["bar", "scatter"].includes(t.type || "scatter") || t.xaxis || t.yaxis || t.fill === "toself") return false;
    n += (t.y || []).length;
  }
  return n > 0 && n <= MAX_POINTS;
}

const el = (tag, attrs, text) => {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  if (text !== undefined) node.textContent = text;
  return node;
};

/** Round tick values over [lo, hi], about n of them. */
function ticks(lo, hi, n = 5) {
  const step0 = (hi - lo) / n || 1;
  const mag = 10 ** Math.floor(Math.log10(step0));
  const step = [1, 2, 5, 10].map((k) => k * mag).find((s) => s >= step0) || step0;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Number(v.toPrecision(12)));
  return out;
}

/** The plain text of a plotly label (its tags and entities). */
const plain = (s) => String(s ?? "").replace(/<br>/g, " ").replace(/<[^>]*>/g, "").replace(/&lt;/g, "<").replace(/&gt;/g, ">").replace(/&amp;/g, "&");

/** Draw fig (the {data, layout} given to plotly) as an SVG in box, widthPx x heightPx. -> the SVG. */
export function sketchFigure(box, fig, widthPx, heightPx) {
  const { data, layout } = fig;
  const m = { l: 60, r: 16, t: 40, b: 48, ...(layout.margin || {}) };
  const w = Math.max(widthPx - m.l - m.r, 10), hgt = Math.max(heightPx - m.t - m.b, 10);
  const categories = layout.xaxis?.type === "category"
    ? (layout.xaxis.categoryarray || [...new Set(data.flatMap((t) => t.x || []))]) : null;
  const xs = categories ? [] : data.flatMap((t) => (t.x || []).filter((v) => typeof v === "number"));
  const ys = data.flatMap((t) => {
    const e = t.error_y;
    return (t.y || []).flatMap((v, i) => (typeof v !== "number" ? [] : e?.array ? [v + (e.array[i] || 0), v - ((e.arrayminus || e.array)[i] || 0)] : [v]));
  });
  const [x0, x1] = layout.xaxis?.range || (xs.length ? [Math.min(...xs), Math.max(...xs)] : [0, 1]);
  let [y0, y1] = layout.yaxis?.range || [Math.min(...ys), Math.max(...ys)];
  if (!layout.yaxis?.range) {
    if (layout.yaxis?.rangemode === "tozero" || data.some((t) => t.type === "bar")) y0 = Math.min(0, y0);
    const pad = (y1 - y0) * 0.06 || 1;
    y1 += pad; if (y0 !== 0) y0 -= pad;
  }
  const sx = categories
    ? (v) => { const i = categories.indexOf(v); return m.l + ((i + 0.5) / categories.length) * w; }
    : (v) => m.l + ((v - x0) / (x1 - x0 || 1)) * w;
  const sy = (v) => m.t + hgt - ((v - y0) / (y1 - y0 || 1)) * hgt;
  const svg = el("svg", { class: "sketch", width: widthPx, height: heightPx, viewBox: `0 0 ${widthPx} ${heightPx}`, "aria-hidden": "true",
    "font-family": FONT, "font-size": 11, fill: "#444" });
  String(layout.title?.text || "").split("<br>").forEach((line, i) =>
    svg.append(el("text", { x: 8, y: 22 + 18 * i, "font-size": 14, fill: "#444" }, plain(line).slice(0, Math.floor(widthPx / 7)))));
  for (const v of ticks(y0, y1)) {
    svg.append(el("line", { x1: m.l, x2: m.l + w, y1: sy(v), y2: sy(v), stroke: "#e5e7eb" }));
    svg.append(el("text", { x: m.l - 6, y: sy(v) + 4, "text-anchor": "end" }, String(v)));
  }
  if (!categories) for (const v of ticks(x0, x1, Math.max(4, Math.floor(w / 80)))) svg.append(el("text", { x: sx(v), y: m.t + hgt + 16, "text-anchor": "middle" }, String(v)));
  svg.append(el("line", { x1: m.l, x2: m.l + w, y1: m.t + hgt, y2: m.t + hgt, stroke: "#9ca3af" }));
  const yTitle = plain(layout.yaxis?.title?.text);
  if (yTitle) svg.append(el("text", { transform: `translate(14 ${m.t + hgt / 2}) rotate(-90)`, "text-anchor": "middle", "font-size": 12 }, yTitle));
  const xTitle = plain(layout.xaxis?.title?.text);
  if (xTitle) svg.append(el("text", { x: m.l + w / 2, y: m.t + hgt + 36, "text-anchor": "middle", "font-size": 12 }, xTitle));
  data.forEach((t, k) => {
    if (t.visible === "legendonly" || t.visible === false) return;
    const color = typeof t.marker?.color === "string" ? t.marker.color : t.line?.color || COLORS[k % COLORS.length];
    const pts = (t.x || []).map((x, i) => [x, t.y?.[i]]).filter(([x, y]) => x != null && typeof y === "number");
    if (t.type === "bar") {
      const bw = categories ? (w / categories.length) * (1 - (layout.bargap ?? 0.2)) : 4;
      for (const [x, y] of pts) svg.append(el("rect", { x: sx(x) - bw / 2, y: Math.min(sy(y), sy(0)), width: bw, height: Math.abs(sy(0) - sy(y)), fill: color }));
      return;
    }
    const mode = t.mode || "lines+markers";
    if (mode.includes("lines") && pts.length > 1 && (t.line?.width ?? 2) > 0) {
      svg.append(el("polyline", { points: pts.map(([x, y]) => `${sx(x).toFixed(1)},${sy(y).toFixed(1)}`).join(" "), fill: "none",
        stroke: color, "stroke-width": t.line?.width ?? 2, "stroke-dasharray": t.line?.dash && t.line.dash !== "solid" ? "5 3" : "none" }));
    }
    if (mode.includes("markers")) {
      const e = t.error_y;
      pts.forEach(([x, y], i) => {
        if (e?.array) svg.append(el("line", { x1: sx(x), x2: sx(x), y1: sy(y + (e.array[i] || 0)), y2: sy(y - ((e.arrayminus || e.array)[i] || 0)), stroke: color }));
        svg.append(el("circle", { cx: sx(x), cy: sy(y), r: (t.marker?.size ?? 6) / 2, fill: t.marker?.symbol?.includes?.("open") ? "none" : color, stroke: color }));
      });
    }
  });
  box.append(svg);
  return svg;
}
