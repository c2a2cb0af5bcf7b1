// The only module that calls Plotly. plotly.js (4.8 MB) loads as an async classic script, so the
// app's API calls run while the browser evaluates it; every call here waits for it.
// Plotly.react updates in place; the figures' layout.uirevision keeps zoom and pan.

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

export function render(el, fig) {
  rendered.add(el);
  const done = plotlyReady.then((Plotly) => Plotly.react(el, fig.data, fig.layout, CONFIG));
  drawn.set(el, done);
  return done;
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
  for (const el of rendered) {
    try { window.Plotly?.purge(el); } catch { /* already gone */ }
  }
  rendered.clear();
}

export function purge(el) {
  if (rendered.delete(el)) window.Plotly?.purge(el);
}
