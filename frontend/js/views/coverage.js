// Coverage pieces the project and session pages share: ROS-style X / Y / size / skew bars, the
// occupancy map of the imager, and the server's suggestions in words.
import { h } from "../dom.js";
import { plural } from "../format.js";
import * as F from "../figures/index.js";
import { render } from "../plots.js";
import { plotDiv } from "./common.js";

const BAR_WORDS = { x: ["X", "board centre, left to right"], y: ["Y", "board centre, top to bottom"],
  size: ["Size", "how much of the image the board fills"], skew: ["Skew", "board tilt"] };

/** ROS camera_calibration's four bars: the spread of the session's boards, each 0..1. */
export function coverageBars(bars, id) {
  return h("div", { class: "cov-bars", id },
    Object.entries(BAR_WORDS).map(([k, [label, help]]) => {
      const fill = bars[k]?.fill ?? 0;
      return h("div", { class: "cov-bar", dataset: { key: k, fill: fill.toFixed(3) } },
        h("span", { class: "cov-label", title: help }, label),
        h("meter", { min: "0", max: "1", low: "0.4", high: "0.6", optimum: "1", value: String(fill), "aria-label": `${label}: ${help}` }),
        h("span", { class: "cov-value" }, `${Math.round(fill * 100)}%`));
    }));
}

/** One session's coverage card: bars, suggestions, the occupancy plot (drawn by drawCoverage). */
export function coverageCard(entry) {
  const band = entry.range_cm ? `${entry.range_cm[0]}–${entry.range_cm[1]} cm` : "untagged";
  return h("div", { class: "cov-card", id: `coverage-${entry.session_id}` },
    h("h3", {}, `${entry.label} `, h("span", { class: "muted" }, `(${band}; ${entry.n_found} of ${plural(entry.n_images, "image")} with the board)`)),
    entry.n_found ? coverageBars(entry.bars, `bars-${entry.session_id}`) : h("p", { class: "muted" }, "No detected board yet."),
    entry.suggestions.length ? h("ul", { class: "suggestions", id: `suggestions-${entry.session_id}` }, entry.suggestions.map((t) => h("li", {}, t[0].toUpperCase() + t.slice(1) + ".")))
      : entry.n_found ? h("p", { class: "ok-text" }, "The boards cover the image well.") : null,
    entry.tag_note ? h("div", { class: "notice warn" }, entry.tag_note) : null,
    entry.n_found ? plotDiv(`plot-occupancy-${entry.session_id}`, `Where the corners of ${entry.label} fell on the imager`, "plot plot-occupancy") : null);
}

export function drawCoverage(entry) {
  const el = document.getElementById(`plot-occupancy-${entry.session_id}`);
  if (el) render(el, F.occupancyMap(entry));
}
