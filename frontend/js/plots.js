// The only module that calls Plotly. plotly.js (the 1.2 MB slim bundle, or the full 4.8 MB one:
// camsensor/vendor.py) loads as an async classic script, so the app's API calls run and its
// tables are built while the browser evaluates it; every call here waits for it.
// Plotly.react updates in place; the figures' layout.uirevision keeps zoom and pan. A figure's
// `canvas` marks (canvas_layer.js) are drawn under the plot and redrawn on zoom, pan, resize
// and legend clicks; its PNG button then saves plot and marks together.
import { compositePng, drawCanvasLayer, rangesOf } from "./canvas_layer.js";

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
  ? new IntersectionObserver((entries) => { for (const e of entries) (e.isIntersecting ? seen.add(e.target) : seen.delete(e.target)); })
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

async function draw(Plotly, el, fig) {
  const t0 = performance.now();
  await Plotly.react(el, fig.data, fig.layout, fig.canvas ? marksConfig(Plotly) : CONFIG);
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

/** Free the WebGL contexts and listeners of every plot (on navigation). */
export function purgeAll() {
  for (const job of queue.values()) for (const [resolve] of job.waiters) resolve();   // a view that ended draws nothing more
  queue.clear();
  for (const el of rendered) {
    try { window.Plotly?.purge(el); } catch { /* already gone */ }
    el._marksBound = false;
    watcher?.unobserve(el);
  }
  rendered.clear();
}

export function purge(el) {
  queue.get(el)?.waiters.forEach(([resolve]) => resolve());
  queue.delete(el);
  if (rendered.delete(el)) window.Plotly?.purge(el);
  el._marksBound = false;
  watcher?.unobserve(el);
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
