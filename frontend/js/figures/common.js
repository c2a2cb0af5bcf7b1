// Shared figure pieces. Figures are pure: API JSON in, {data, layout} out (plus `canvas`, the marks
// canvas_layer.js draws under the plot, where a figure has many points); no DOM.

export const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
  "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
export const U_COLOR = "#1f77b4";
export const V_COLOR = "#d62728";

/** A layout with a stable uirevision, so Plotly.react keeps the user's zoom across updates. */
export function baseLayout(uirevision, titleText, extra = {}) {
  return {
    uirevision,
    title: { text: titleText, x: 0.01, xanchor: "left", font: { size: 14 } },
    margin: { l: 60, r: 16, t: 40, b: 48 },
    font: { family: "system-ui, -apple-system, Segoe UI, Roboto, sans-serif", size: 12 },
    paper_bgcolor: "#ffffff",
    plot_bgcolor: "#ffffff",
    hovermode: "closest",
    legend: { orientation: "h", x: 0, y: -0.18 },
    ...extra,
  };
}

export const axis = (titleText, extra = {}) => ({
  title: { text: titleText }, zeroline: false, gridcolor: "#e5e7eb", linecolor: "#9ca3af", ...extra,
});

/** A data-less trace: the legend entry (and on/off switch) of a canvas mark. */
export const legendProxy = (name, style) => ({ type: "scatter", x: [null], y: [null], name, hoverinfo: "skip", ...style });

/** Backgrounds for a figure with 2D-canvas marks (canvas_layer.js) under it: they must be see-through. */
export const UNDER_CANVAS = { paper_bgcolor: "rgba(0,0,0,0)", plot_bgcolor: "rgba(0,0,0,0)" };

/** A stable color per label (session names, group labels). */
export function colorFor(labels) {
  const map = new Map();
  for (const l of labels) if (!map.has(l)) map.set(l, COLORS[map.size % COLORS.length]);
  return (l) => map.get(l) || COLORS[0];
}

/** 2 -> "2nd", 3 -> "3rd", 11 -> "11th", 21 -> "21st". */
export function ordinal(n) {
  const tens = n % 100, last = n % 10;
  const suffix = tens >= 11 && tens <= 13 ? "th" : last === 1 ? "st" : last === 2 ? "nd" : last === 3 ? "rd" : "th";
  return `${n}${suffix}`;
}

export const linspace = (a, b, n) => Array.from({ length: n }, (_, i) => a + ((b - a) * i) / (n - 1));

/** Points of the ellipse {x: x^T C^-1 x = k^2} around (mx, my), C a 2x2 covariance. */
export function ellipsePoints(cov, mean, k, n = 100) {
  const [[a, b], [, d]] = cov;
  const tr = a + d, det = a * d - b * b;
  const disc = Math.sqrt(Math.max((tr * tr) / 4 - det, 0));
  const l1 = tr / 2 + disc, l2 = Math.max(tr / 2 - disc, 0);
  const theta = Math.abs(b) < 1e-18 ? (a >= d ? 0 : Math.PI / 2) : Math.atan2(l1 - a, b);
  const [c, s] = [Math.cos(theta), Math.sin(theta)];
  const x = [], y = [];
  for (let i = 0; i <= n; i++) {
    const t = (2 * Math.PI * i) / n;
    const ex = k * Math.sqrt(l1) * Math.cos(t), ey = k * Math.sqrt(l2) * Math.sin(t);
    x.push(mean[0] + c * ex - s * ey);
    y.push(mean[1] + s * ex + c * ey);
  }
  return { x, y };
}

// User text in plots follows backend/camsensor/core/text_policy.py's one_line: breaks (controls, line
// and paragraph separators) become one space; invisible characters go (bidirectional controls: U+202E
// makes "gnp.thgie" read "eight.png"; zero-width characters, private use ...); runs of spaces become one.
// The two classes are text_policy.py's BREAK_RANGES and INVISIBLE_RANGES (tests/core/test_text_policy.py).
const BREAKS = /[\u0000-\u001f\u007f-\u009f\u2028-\u2029]/gu;
const INVISIBLE = /[\u00ad\u034f\u0600-\u0605\u061c\u06dd\u070f\u0890-\u0891\u08e2\u115f-\u1160\u17b4-\u17b5\u180e\u200b-\u200f\u202a-\u202e\u2060-\u2064\u2066-\u206f\u3164\ud800-\udfff\ue000-\uf8ff\ufdd0-\ufdef\ufeff\uffa0\ufff0-\ufffb\ufffe-\uffff\u{110bd}\u{110cd}\u{13430}-\u{1343f}\u{1bca0}-\u{1bca3}\u{1d173}-\u{1d17a}\u{e0000}-\u{e00ff}\u{e01f0}-\u{e0fff}\u{f0000}-\u{10ffff}\u{1fffe}-\u{1ffff}\u{2fffe}-\u{2ffff}\u{3fffe}-\u{3ffff}\u{4fffe}-\u{4ffff}\u{5fffe}-\u{5ffff}\u{6fffe}-\u{6ffff}\u{7fffe}-\u{7ffff}\u{8fffe}-\u{8ffff}\u{9fffe}-\u{9ffff}\u{afffe}-\u{affff}\u{bfffe}-\u{bffff}\u{cfffe}-\u{cffff}\u{dfffe}-\u{dffff}\u{efffe}-\u{effff}]/gu;
export const oneLine = (s) => String(s ?? "").replace(BREAKS, " ").replace(INVISIBLE, "").replace(/\s+/g, " ").trim();
/** User text for plotly: it reads a few HTML-like tags (<b>, <br>) in names and labels; entities keep them literal. */
export const txt = (s) => oneLine(s).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;");

export const gaussPdf = (x, mu, sigma) => Math.exp(-0.5 * ((x - mu) / sigma) ** 2) / (sigma * Math.sqrt(2 * Math.PI));
