// Bootstrap and the router: history API, one view per route, links marked data-link.
import { dropPageData, getToken, setToken } from "./api.js";
import { clear, h, notice } from "./dom.js";
import { purgeAll } from "./plots.js";
import { projectsView } from "./views/projects.js";
import { projectView } from "./views/project.js";
import { sessionView } from "./views/session.js";
import { analysisView } from "./views/analysis.js";
import { checkView } from "./views/check.js";
import { newRigSessionView, rigView } from "./views/rig.js";
import { compareView } from "./views/compare.js";
import { simulationView, simulationsView } from "./views/simulations.js";
import { captureView } from "./views/capture.js";
import { notFoundView, showServerStatus } from "./views/common.js";

const ROUTES = [
  [/^\/$/, projectsView],
  [/^\/projects\/(\d+)\/?$/, projectView],
  [/^\/projects\/(\d+)\/capture\/?$/, captureView],
  [/^\/sessions\/(\d+)\/?$/, sessionView],
  [/^\/analyses\/(\d+)\/?$/, analysisView],
  [/^\/analyses\/(\d+)\/rig\/?$/, rigView],
  [/^\/projects\/(\d+)\/rig-sessions\/new\/?$/, newRigSessionView],
  [/^\/analyses\/(\d+)\/check\/?$/, checkView],
  [/^\/compare\/?$/, compareView],
  [/^\/simulations\/?$/, simulationsView],
  [/^\/simulations\/(\d+)\/?$/, simulationView],
];

const main = document.getElementById("main");
let current = null;   // the running view's context

/** What a view gets: alive until navigation; cleanup functions run when it ends. */
function makeContext() {
  const cleanups = [];
  return {
    alive: true,
    onCleanup: (fn) => cleanups.push(fn),
    end() {
      this.alive = false;
      for (const fn of cleanups.splice(0)) { try { fn(); } catch (e) { console.warn(e); } }
    },
    navigate,
  };
}

export function navigate(path, { replace = false } = {}) {
  if (replace) history.replaceState({}, "", path);
  else history.pushState({}, "", path);
  route();
}

async function route() {
  if (current) { current.end(); dropPageData(); }
  purgeAll();
  const ctx = (current = makeContext());
  const url = new URL(location.href);
  let view = notFoundView, params = [];
  for (const [re, fn] of ROUTES) {
    const m = url.pathname.match(re);
    if (m) { view = fn; params = m.slice(1); break; }
  }
  clear(main);
  window.scrollTo(0, 0);
  main.dataset.view = view.name;
  main.dataset.ready = "false";
  try {
    await view(main, params, url.searchParams, ctx);
  } catch (err) {
    if (!ctx.alive) return;
    clear(main, h("h1", {}, "Something went wrong"), notice("error", String(err.message || err)),
      h("p", {}, h("a", { href: "/", "data-link": "" }, "Back to the projects")));
  }
  if (ctx.alive) {
    main.dataset.ready = "true";
    const h1 = main.querySelector("h1");
    if (h1) document.title = `${h1.textContent} — camsensor`;
  }
}

// Same-origin links marked data-link navigate without a reload (modifier keys still open tabs).
document.addEventListener("click", (ev) => {
  const a = ev.target.closest("a[data-link]");
  if (!a || ev.defaultPrevented || ev.button !== 0 || ev.metaKey || ev.ctrlKey || ev.shiftKey || ev.altKey) return;
  const url = new URL(a.href, location.href);
  if (url.origin !== location.origin) return;
  ev.preventDefault();
  if (url.pathname + url.search !== location.pathname + location.search) navigate(url.pathname + url.search);
});
window.addEventListener("popstate", route);

// The optional API token: asked for once when the server answers 401, kept in localStorage.
window.addEventListener("camsensor:unauthorized", () => {
  const box = document.getElementById("auth");
  if (!box.hidden) return;
  const input = h("input", { type: "password", id: "token-input", autocomplete: "off", required: true });
  const form = h("form", { class: "row", onsubmit: (e) => { e.preventDefault(); setToken(input.value.trim()); box.hidden = true; route(); } },
    h("label", { for: "token-input" }, "This server needs an API token (CAMSENSOR_API_TOKEN):"), input,
    h("button", { class: "btn primary", type: "submit" }, "Use token"));
  clear(box, h("div", { class: "notice warn" }, getToken() ? "The saved token was refused. " : "", form));
  box.hidden = false;
  input.focus();
});

showServerStatus(document.getElementById("server-status"));

route();

// Narrow screens show tables as label/value lists (app.css): each cell carries its column's header.
function labelCells(table) {
  const heads = [...table.querySelectorAll("thead th")].map((th) => th.textContent.replace(/[▲▼]/g, "").trim());
  for (const tr of table.querySelectorAll("tbody tr")) {
    [...tr.children].forEach((td, i) => { if (!td.hasAttribute("data-label")) td.setAttribute("data-label", heads[i] ?? ""); });
  }
}
// Only the tables that came with the added nodes: the page's other mutations (plotly's SVG, a
// plot at a time) are many, and walking every table's rows for each of them cost ~25 ms a page.
new MutationObserver((records) => {
  const tables = new Set();
  for (const r of records) {
    for (const node of r.addedNodes) {
      if (node.nodeType !== Node.ELEMENT_NODE || node instanceof SVGElement) continue;
      const within = node.closest("table.list");
      if (within) tables.add(within);
      else for (const t of node.querySelectorAll("table.list")) tables.add(t);
    }
  }
  for (const t of tables) labelCells(t);
}).observe(main, { childList: true, subtree: true });
