// The only module that calls Plotly (loaded as a classic script: window.Plotly).
// Plotly.react updates in place; the figures' layout.uirevision keeps zoom and pan.

const CONFIG = { responsive: true, displaylogo: false, scrollZoom: false,
  modeBarButtonsToRemove: ["select2d", "lasso2d"], toImageButtonOptions: { format: "png", scale: 2 } };

const rendered = new Set();

export function render(el, fig) {
  if (!window.Plotly) throw new Error("plotly.js did not load (/static/vendor/plotly.min.js)");
  rendered.add(el);
  return window.Plotly.react(el, fig.data, fig.layout, CONFIG);
}

/** Call fn(point) when a data point is clicked (bound once per element). */
export function onClick(el, fn) {
  if (el._csClick) el.removeListener("plotly_click", el._csClick);
  el._csClick = (ev) => { if (ev.points && ev.points.length) fn(ev.points[0]); };
  el.on("plotly_click", el._csClick);
}

/** Free the WebGL contexts and listeners of every plot (on navigation). */
export function purgeAll() {
  for (const el of rendered) {
    try { window.Plotly.purge(el); } catch { /* already gone */ }
  }
  rendered.clear();
}

export function purge(el) {
  if (rendered.delete(el)) window.Plotly.purge(el);
}
