// The only module that calls Plotly. plotly.js (the 1.2 MB slim bundle, or the full 4.8 MB one:
// camsensor/vendor.py) loads as an async classic script, so the app's API calls run and its
// tables are built while the browser evaluates it; every call here waits for it.
// Plotly.react updates in place; the figures' layout.uirevision keeps zoom and pan. A figure's
// `canvas` marks (canvas_layer.js) are drawn under the plot and redrawn on zoom, pan, resize
// and legend clicks; its PNG button then saves plot and marks together.
import { compositePng, drawCanvasLayer, rangesOf } from "./canvas_layer.js";
import { canSketch, sketchFigure } from "./sketch.js";

const CONFIG = { responsive: true, displaylogo: false, scrollZoom: false,
  modeBarButtonsToRemove: ["select2d", "lasso2d"], toImageButtonOptions: { format: "png", scale: 2 } };

const plotlyReady = window.Plotly ? Promise.resolve(window.Plotly) : new Promise((resolve, reject) => {
  const tag = document.querySelector('script[src$="plotly.min.js"]');
  const failed = () => reject(new Error("plotly.js did not load (/static/vendor/plotly.min.js)"));
  if (!tag) return failed();
  tag.addEventListener("load", () => (window.Plotly ? resolve(window.Plotly) : failed()));
  tag.addEventListener("error", failed);
});

const rendered = new Set();
const drawn = new WeakMap();   // element -> promise of its latest Plotly.react

// Plots are drawn one per task, the ones on screen first, then the rest in page order, each
// right after the other without waiting for a scroll: between two plots the browser paints
// and handles input, so the first screen shows (and answers) while the rest is drawn, and no
// task holds the page for all plots at once. A figure given again for a plot still waiting
// replaces the waiting one (a slider dragged before plotly.js arrived draws once).
const queue = new Map();       // element -> {fig, waiters: [[resolve, reject]]}
let pumping = false;

export function render(el, fig) {
  rendered.add(el);
  watcher?.observe(el);
  crossed?.observe(el);
  el._sketchFig = window.Plotly ? null : fig;   // sketched when it comes on screen before plotly.js runs
  if (!window.Plotly || !firstTried) sketchFirst(el, fig);
  el._canvasMarks = fig.canvas || null;
  el._canvasAbove = !!fig.canvasAbove;
  let job = queue.get(el);
  if (job) job.fig = fig;
  else queue.set(el, (job = { fig, waiters: [] }));
  const done = new Promise((resolve, reject) => job.waiters.push([resolve, reject]));
  drawn.set(el, done);
  pump();
  return done;
}

// Which plot divs are on screen, as an IntersectionObserver last saw them: asking each div for
// its box before every plot made the browser lay the page out again each time.
const seen = new WeakSet();
const watcher = typeof IntersectionObserver === "function"
  ? new IntersectionObserver((entries) => {
    for (const e of entries) {
      if (!e.isIntersecting) { seen.delete(e.target); continue; }
      seen.add(e.target);
      if (e.target._sketchFig && !window.Plotly) sketchAt(e.target, e.target._sketchFig, e.boundingClientRect);
    }
  })
  : null;
const onScreen = watcher ? (el) => seen.has(el) : (el) => {
  const r = el.getBoundingClientRect();
  return r.bottom > 0 && r.top < window.innerHeight && r.width > 0;
};

/** The next plot to draw: the top-most one on screen, else the first in page order. */
function nextPlot() {
  let best = null, bestVisible = false;
  for (const el of queue.keys()) {
    const visible = el.isConnected && onScreen(el);
    if (!best || (visible && !bestVisible) || (visible === bestVisible && (best.compareDocumentPosition(el) & Node.DOCUMENT_POSITION_PRECEDING))) {
      best = el; bestVisible = visible;
    }
  }
  return best;
}

// Between two plots, a task of ordinary priority: the network replies that bring a plot's data
// (the inspector's image) and input get their turn. Not scheduler.yield(): its continuation
// runs before every waiting task, so a reply that came in had to wait for all the plots.
// Not setTimeout either: nested timers wait at least 4 ms each.
const yieldToBrowser = globalThis.scheduler?.postTask
  ? () => globalThis.scheduler.postTask(() => {}, { priority: "user-visible" })
  : () => new Promise((resolve) => { const ch = new MessageChannel(); ch.port1.onmessage = () => resolve(); ch.port2.postMessage(null); });

async function pump() {
  if (pumping) return;
  pumping = true;
  try {
    let Plotly;
    try {
      Plotly = await plotlyReady;
    } catch (e) {
      for (const job of queue.values()) for (const [, reject] of job.waiters) reject(e);
      queue.clear();
      return;
    }
    // a sketch just drawn is painted before plotly's first draw, which holds the main thread (a
    // second on a busy machine)
    if (sketchUnpainted) { await afterPaint(); sketchUnpainted = false; }
    while (queue.size) {
      const el = nextPlot();
      const { fig, waiters } = queue.get(el);
      queue.delete(el);
      // not awaited: react's work is done when it returns; its promise may wait for an image
      draw(Plotly, el, fig).then(() => waiters.forEach(([resolve]) => resolve()), (e) => waiters.forEach(([, reject]) => reject(e)));
      if (queue.size) await yieldToBrowser();
    }
  } finally {
    pumping = false;
  }
}

// A plot narrower than NARROW_PX (a phone: about 350 px at 390 px) keeps its drawing area: the
// legend goes under the plot (where it costs height, not width), long titles wrap onto lines of
// their own instead of running under the legend or off the edge, and the side margins shrink.
// Wider plots are drawn as their figure says. Crossing the width again redraws (see below).
const NARROW_PX = 480;
const TITLE_CHAR_PX = 7.2;   // a 14 px system-ui character, on average
const LEGEND_CHAR_PX = 6.6;  // a 12 px one
const LEGEND_ROW_PX = 24;
const TITLE_LINE_PX = 18;

/** How many rows the figure's legend takes in a horizontal legend availablePx wide (0: no
 *  legend). plotly puts the entries on one line when they fit, else in columns as wide as the
 *  widest entry. */
function legendRows(data, availablePx) {
  const seen = new Set();
  const items = data.filter((t) => t.showlegend !== false && t.name && (!t.legendgroup || !seen.has(t.legendgroup)) && (seen.add(t.legendgroup), true));
  if (items.length < 2 && !items.some((t) => t.showlegend === true)) return 0;
  const widths = items.map((t) => 50 + String(t.name).replace(/<[^>]*>|&\w+;/g, "x").length * LEGEND_CHAR_PX);
  if (widths.reduce((a, b) => a + b, 0) <= availablePx) return 1;
  return Math.ceil(items.length / Math.max(1, Math.floor(availablePx / Math.max(...widths))));
}

/** The figure's layout fitted to a plot widthPx x heightPx (pure: a new layout, the figure's untouched).
 *  At any width a legend between the title and the plot gets the room both need; narrower than
 *  NARROW_PX the rest of the fitting above applies. */
export function fitLayout({ data = [], layout }, widthPx, heightPx) {
  if (!widthPx || !heightPx) return layout;
  const narrow = widthPx < NARROW_PX;
  const above = layout.showlegend !== false && layout.legend?.orientation === "h" && (layout.legend?.y ?? 0) >= 1;
  if (!narrow && !above) return layout;
  const out = { ...layout };
  const m = layout.margin || {};
  out.margin = narrow ? { ...m, l: Math.min(m.l ?? 60, 46), r: Math.min(m.r ?? 16, 10) } : { ...m };
  const perLine = narrow ? Math.max(20, Math.floor((widthPx - 12) / TITLE_CHAR_PX)) : Infinity;
  const lines = wrapWords(layout.title?.text || "", perLine);
  const titlePx = lines.length * TITLE_LINE_PX;
  const rows = layout.showlegend === false ? 0 : legendRows(data, widthPx - out.margin.l - 4);
  const legendPx = rows * LEGEND_ROW_PX;
  // a legend above the plot: its rows (plotly pads each to about 29 px) and its 2% lift over the plot
  const abovePx = above && rows ? legendPx + 6 * rows + 4 + 0.02 * heightPx : 0;
  if (narrow || abovePx) out.margin.t = Math.max(narrow ? 0 : m.t ?? 0, Math.ceil(10 + titlePx + abovePx));
  if (lines.length) {
    // plotly places a title of several lines by its first line, the others below it: that line's
    // bottom one line below the figure's top
    out.title = { ...layout.title, text: lines.join("<br>"), yref: "container", y: 1 - (4 + TITLE_LINE_PX) / heightPx, yanchor: "bottom", pad: { b: 0, t: 0 } };
  }
  if (narrow && rows && !above) {
    // under the x axis's ticks and title, in a bottom margin grown by its rows (in fixed pixels:
    // a legend that grows the margin itself is placed before it, over the axis title)
    const axisPx = m.b ?? 48;
    out.margin.b = axisPx + legendPx + 8;
    const plotH = Math.max(heightPx - out.margin.t - out.margin.b, 60);
    out.legend = { ...(layout.legend || {}), orientation: "h", x: 0, xanchor: "left", y: -(axisPx + 4) / plotH, yanchor: "top" };
  }
  return out;
}

/** The words of text on lines of at most perLine characters (a longer word on a line of its own). */
function wrapWords(text, perLine) {
  if (perLine === Infinity) return text ? [text] : [];
  const lines = [];
  for (const word of text.split(" ").filter(Boolean)) {
    const last = lines[lines.length - 1];
    if (last !== undefined && `${last} ${word}`.replace(/&\w+;/g, "x").length <= perLine) lines[lines.length - 1] = `${last} ${word}`;
    else lines.push(word);
  }
  return lines;
}

/** A figure drawn as a still SVG (sketch.js) until plotly.js draws it: a view's first figure at
 *  once (painted before plotly's first draw, the longest, even when plotly.js is running); while
 *  plotly.js is not running yet, the others as they come on screen (the watcher above, which knows
 *  their boxes without a layout of the page). Measuring each plot as it was given cost a layout
 *  of the page per plot, and sketching every one SVG work plotly.js then did again, before anyone
 *  scrolled there. */
let firstTried = false;   // the view's first figure was given (since the last purgeAll)
let sketchUnpainted = false;

/** Resolves once the browser has painted what is in the page now (at once in a hidden tab, which
 *  paints nothing). */
export function afterPaint() {
  if (document.visibilityState === "hidden") return Promise.resolve();
  return new Promise((resolve) => requestAnimationFrame(() => setTimeout(resolve, 0)));
}

function sketchFirst(el, fig) {
  if (firstTried && watcher && !el.dataset.sketch) return;   // a sketch shown is redrawn with the new figure
  firstTried = true;
  if (!el.querySelector(".plot-container") && canSketch(fig)) sketchAt(el, fig, el.getBoundingClientRect());
}

function sketchAt(el, fig, r) {
  el._sketchFig = null;
  if (el.querySelector(".plot-container") || !canSketch(fig) || !r.width || !r.height) return;
  sketchUnpainted = true;
  const t0 = performance.now();
  el.querySelector("svg.sketch")?.remove();
  sketchFigure(el, { data: fig.data, layout: fitLayout(fig, r.width, r.height) }, r.width, r.height);
  el.dataset.sketch = "true";
  performance.measure(`sketch ${el.id}`, { start: t0 });   // the bench reads these
}

async function draw(Plotly, el, fig) {
  const t0 = performance.now();
  el._sketchFig = null;
  el.querySelector("svg.sketch")?.remove();   // the interactive plot takes the sketch's place
  delete el.dataset.sketch;
  el._fig = fig;
  el._narrow = el.clientWidth < NARROW_PX;
  const layout = fitLayout(fig, el.clientWidth, el.clientHeight);
  el._fittedPx = layout !== fig.layout ? el.clientWidth : null;   // a layout fitted to this width
  await Plotly.react(el, fig.data, layout, fig.canvas ? marksConfig(Plotly) : CONFIG);
  if (fig.canvas && !el._marksBound) {
    el._marksBound = true;
    const redraw = () => drawCanvasLayer(el);
    for (const ev of ["plotly_afterplot", "plotly_relayout", "plotly_restyle"]) el.on(ev, redraw);
    el.on("plotly_relayouting", (ev) => drawCanvasLayer(el, rangesOf(ev)));
  }
  drawCanvasLayer(el);
  performance.measure(`plot ${el.id}`, { start: t0 });   // the bench and the profiler read these
}

let withMarksPng = null;   // built once: Plotly.react redraws from scratch when the config changes

/** CONFIG with the PNG button replaced by one that includes the canvas marks. */
function marksConfig(Plotly) {
  if (withMarksPng) return withMarksPng;
  const scale = CONFIG.toImageButtonOptions.scale;
  const save = async (el) => {
    // at the element's own size: toImage would otherwise lay the figure out at 700 x 450 px
    const { width, height } = el._fullLayout;
    const url = await compositePng(el, await Plotly.toImage(el, { format: "png", scale, width, height }), scale);
    const a = Object.assign(document.createElement("a"), { href: url, download: `${el.id || "plot"}.png` });
    a.click();
  };
  withMarksPng = { ...CONFIG, modeBarButtonsToRemove: [...CONFIG.modeBarButtonsToRemove, "toImage"],
    modeBarButtonsToAdd: [{ name: "Download plot as a png", icon: Plotly.Icons.camera, click: save }] };
  return withMarksPng;
}

/** Call fn(point) when a data point is clicked (bound once per element, once it is drawn). */
export function onClick(el, fn) {
  (drawn.get(el) || plotlyReady).then(() => {
    if (el._csClick) el.removeListener("plotly_click", el._csClick);
    el._csClick = (ev) => { if (ev.points && ev.points.length) fn(ev.points[0]); };
    el.on("plotly_click", el._csClick);
  });
}

// A plot that crossed NARROW_PX (a phone turned, a window resized), or whose layout was fitted to
// another width, is drawn again with its layout fitted to the new width; plotly's own resize keeps
// the rest.
const crossed = typeof ResizeObserver === "function" ? new ResizeObserver((entries) => {
  for (const { target: el } of entries) {
    if (!el._fig || el._narrow === undefined || queue.has(el)) continue;
    // a layout fitted to another width (the page grew a scroll bar as its sections came in)
    const refit = el._fittedPx != null && Math.abs(el.clientWidth - el._fittedPx) >= 1;
    if ((el.clientWidth < NARROW_PX) !== el._narrow || refit) render(el, el._fig);
  }
}) : null;

/** Free the WebGL contexts and listeners of every plot (on navigation). */
export function purgeAll() {
  firstTried = false;
  for (const job of queue.values()) for (const [resolve] of job.waiters) resolve();   // a view that ended draws nothing more
  queue.clear();
  for (const el of rendered) {
    try { window.Plotly?.purge(el); } catch { /* already gone */ }
    el._marksBound = false;
    watcher?.unobserve(el);
    crossed?.unobserve(el);
  }
  rendered.clear();
}

export function purge(el) {
  queue.get(el)?.waiters.forEach(([resolve]) => resolve());
  queue.delete(el);
  if (rendered.delete(el)) window.Plotly?.purge(el);
  el._marksBound = false;
  watcher?.unobserve(el);
  crossed?.unobserve(el);
}

/** Call fn(shapeIndex, shape) when the user drags an editable shape (e.g. a threshold line). */
export function onShapeMoved(el, fn) {
  (drawn.get(el) || plotlyReady).then(() => {
    if (el._csShape) el.removeListener("plotly_relayout", el._csShape);
    el._csShape = (ev) => {
      const keys = Object.keys(ev || {}).filter((k) => k.startsWith("shapes["));
      if (!keys.length) return;
      const index = Number(/^shapes\[(\d+)\]/.exec(keys[0])[1]);
      fn(index, (el.layout.shapes || [])[index]);
    };
    el.on("plotly_relayout", el._csShape);
  });
}
