// Pieces several views share.
import { api } from "../api.js";
import { h, notice } from "../dom.js";
import { STATE_WORDS, TERMINAL, when } from "../format.js";

export function notFoundView(root) {
  root.append(h("h1", {}, "Page not found"),
    h("p", {}, "There is nothing at this address. ", h("a", { href: "/", "data-link": "" }, "Go to the projects.")));
}

/** Breadcrumbs: [[text, href], ..., [text]] — the last one is the current page. */
export function crumbs(items) {
  return h("nav", { class: "crumbs", "aria-label": "Breadcrumb" },
    items.map(([text, href], i) => [i ? h("span", { "aria-hidden": "true" }, " / ") : null,
      href ? h("a", { href, "data-link": "" }, text) : h("span", { "aria-current": "page" }, text)]));
}

export function stateBadge(state) {
  return h("span", { class: `badge state-${state}` }, STATE_WORDS[state] || state);
}

/**
 * when(utc) in a <time>, written once the page is idle: the browser's first date format loads
 * its locale and time-zone data (30-70 ms), which a page drawing its plots should not wait for.
 */
export function idleWhen(utc) {
  const el = h("time", { datetime: utc || "" });
  const fill = () => { el.textContent = when(utc); };
  if (typeof requestIdleCallback === "function") requestIdleCallback(fill, { timeout: 3000 });
  else setTimeout(fill, 0);
  return el;
}

/** A section with a heading and an optional one-line explanation. */
export function section(title, intro, ...children) {
  return h("section", { class: "card" }, h("h2", {}, title), intro ? h("p", { class: "intro" }, intro) : null, children);
}

/** A plot container with an id (tests look plots up by id) and an accessible name. */
export function plotDiv(id, label, cls = "plot") {
  return h("div", { id, class: cls, role: "img", "aria-label": label });
}

/** Wraps an async handler: disables the button while running, shows errors in `errBox`. */
export function action(button, errBox, fn) {
  return async (ev) => {
    if (ev) ev.preventDefault();
    button.disabled = true;
    errBox.replaceChildren();
    try {
      await fn();
    } catch (err) {
      errBox.replaceChildren(notice("error", err.message || String(err)));
    } finally {
      button.disabled = false;
    }
  };
}

/** The camera parameters in pixels (the rest are distortion coefficients). */
export const PIXEL_PARAMS = new Set(["fx", "fy", "cx", "cy"]);

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

const POLL_MS = 600;

/** Poll a job (analysis or simulation) until it ends: showProgress(job) while it runs.
 *  Resolves to the final job, or null once the user has left the page. */
export async function pollJob(job, fetchJob, showProgress, ctx) {
  while (!TERMINAL.has(job.state)) {
    showProgress(job);
    await sleep(POLL_MS);
    if (!ctx.alive) return null;
    job = await fetchJob();
  }
  return ctx.alive ? job : null;
}

/** Where jobs run, in words: "local pool, 2 workers", "Dask tcp://host:8786, 4 workers" (/api/executor),
 *  or where one analysis ran: "Dask tcp://host:8786, worker tcp://…" (its provenance). */
export function executorWords(ex) {
  if (!ex?.kind) return "";
  const where = ex.kind === "dask" ? `Dask ${ex.scheduler || "(scheduler unknown)"}` : ex.kind === "local" ? "local pool" : ex.kind;
  if (typeof ex.workers === "number") return `${where}, ${ex.workers} worker${ex.workers === 1 ? "" : "s"}`;
  return ex.worker ? `${where}, worker ${ex.worker}` : where;
}

const HEALTH_EVERY_MS = 30_000;   // a Dask cluster's workers come and go

/** The header's server line: version, executor and worker count (with the reason when there are
 *  none), refreshed while the page is open. */
export function showServerStatus(el) {
  // /api/executor (behind the token) names the scheduler; /api/health does not
  const update = () => Promise.all([api.health(), api.executor().catch(() => null)]).then(([hl, full]) => {
    const ex = full || hl.executor;
    const badge = ex ? h("span", { id: "executor-status", class: `executor ${ex.workers ? "" : "none"}`,
      dataset: { kind: ex.kind, workers: String(ex.workers) }, title: ex.message || "" },
    executorWords(ex), !ex.workers && ex.message ? `: ${ex.message}` : "") : null;
    el.replaceChildren(`server ${hl.version}`, badge ? " · " : "", badge || "");
  }).catch(() => { el.replaceChildren("server unreachable"); });
  update();
  return setInterval(update, HEALTH_EVERY_MS);
}
