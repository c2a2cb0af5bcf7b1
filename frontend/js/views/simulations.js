// "/simulations": start a SLAM sensitivity simulation (docs/slam.md) and list earlier ones;
// "/simulations/{id}": its progress, then true vs estimated paths with landmarks per R
// setting (like the paper's Figs. 1-3), error and NEES over time, and the summary table.
import { api } from "../api.js";
import { clear, field, h, notice, table } from "../dom.js";
import * as F from "../figures/index.js";
import { plural, sig, when } from "../format.js";
import { render } from "../plots.js";
import { action, crumbs, plotDiv, pollJob, section, stateBadge } from "./common.js";

const DEFAULT_STEPS = 8225;
const EXPERIMENT_WORDS = {
  "paper-table2": "paper Table 2: FastSLAM 2.0 with accurate, under- and over-estimated R",
  visual: "visual: a camera's R(range) against constant R",
};
const REFERENCE = { "paper-table2": "accurate", visual: "range_aware" };

// Metrics of the summary table: key, column header (with unit), how to show a value.
const PERCENT = (v) => (typeof v === "number" ? `${sig(Math.abs(v) < 1e-9 ? 0 : 100 * v, 3)}%` : "—");
const NUMBER = (v) => sig(v, 3);
const METRICS = [
  ["path_error_accum_m", "accumulated path error [m]", NUMBER],
  ["path_error_rms_m", "path RMS error [m]", NUMBER],
  ["landmark_error_rms_m", "landmark RMS error [m]", NUMBER],
  ["nees", "pose NEES (3 if consistent)", NUMBER],
  ["nees_in_95_fraction", "steps with NEES < 7.81 (95% if consistent)", PERCENT],
  ["nis", "NIS (3 if R is right)", NUMBER],
  ["diverged_fraction", "runs diverged", PERCENT],
];

// --- /simulations ------------------------------------------------------------------------

export async function simulationsView(root, _params, _query, ctx) {
  const err = h("div", { "aria-live": "polite" });
  const listBox = h("div", {});
  root.append(h("h1", {}, "SLAM simulations"),
    h("p", { class: "lead" }, "Does the measurement-noise model R matter for SLAM? Each run simulates a vehicle with the same noise for every R setting (paired seeds) and reports path error, map error and consistency (NEES) with 95% intervals over the seeds. ",
      h("code", {}, "paper-table2"), " reruns the paper's FastSLAM 2.0 study (sec. 2.2); ", h("code", {}, "visual"),
      " puts a calibrated camera with a range-dependent σ(range) on the vehicle and compares R(range) with constant R."),
    err);
  const form = await startForm(ctx, err);
  if (!ctx.alive) return;
  root.append(form, section("Earlier simulations", null, listBox));
  await refreshList(listBox, ctx);
}

async function succeededAnalyses() {
  const projects = await api.projects();
  const lists = await Promise.all(projects.map((p) => api.analyses(p.id).then((as) => as.map((a) => ({ ...a, project: p })))));
  return lists.flat().filter((a) => a.state === "succeeded");
}

async function startForm(ctx, err) {
  const analyses = await succeededAnalyses();
  const experiment = h("select", { id: "sim-experiment", name: "experiment" },
    h("option", { value: "paper-table2" }, "paper-table2 (FastSLAM 2.0)"), h("option", { value: "visual" }, "visual (camera R(range))"));
  const seeds = h("input", { type: "number", id: "sim-seeds", min: "1", max: "50", step: "1", value: "10", required: true });
  const steps = h("input", { type: "number", id: "sim-steps", min: "1", max: "20000", step: "1", value: String(DEFAULT_STEPS), required: true });
  const particles = h("input", { type: "number", id: "sim-particles", min: "1", max: "1000", step: "1", placeholder: "100" });
  const association = h("select", { id: "sim-association" }, h("option", { value: "" }, "known (default)"), h("option", { value: "unknown" }, "unknown (gated)"));
  const source = h("select", { id: "sim-model" },
    h("optgroup", { label: "Built-in σ(range)" },
      h("option", { value: "builtin:paper-bands" }, "paper-bands: the paper's per-band σ, 0.50 px at 0.6 m → 0.08 px at 1.5 m"),
      h("option", { value: "builtin:increasing" }, "increasing: made-up far blur, 0.2 px at 1 m → 1.0 px at 30 m")),
    analyses.length
      ? h("optgroup", { label: "This analysis's fitted model" },
        analyses.map((a) => h("option", { value: `analysis:${a.id}` }, `${a.project.name}: analysis #${a.id} (${a.options.model}, ${plural(a.n_images, "image")})`)))
      : null);
  const paperOnly = h("div", { class: "form-row", id: "sim-paper-options" },
    field("Particles", particles, "FastSLAM particles (default 100, Table 1)"),
    field("Data association", association));
  const visualOnly = h("div", { class: "form-row", id: "sim-visual-options" },
    field("Camera R(range) source", source, analyses.length ? "a built-in model, or the fitted sensor model of a finished analysis" : "finish an analysis to use its fitted model here"));
  const experimentHelp = h("small", { class: "help" });
  const showOptions = () => {
    paperOnly.hidden = experiment.value !== "paper-table2";
    visualOnly.hidden = experiment.value !== "visual";
    experimentHelp.textContent = EXPERIMENT_WORDS[experiment.value];
  };
  experiment.addEventListener("change", showOptions);
  showOptions();
  const submit = h("button", { type: "submit", class: "btn primary", id: "sim-run" }, "Run simulation");
  const form = h("form", { class: "card sim-form", "aria-label": "New simulation", id: "sim-form" },
    h("h2", {}, "New simulation"),
    h("div", { class: "form-row" },
      h("div", { class: "field" }, h("label", { for: "sim-experiment" }, "Experiment"), experiment, experimentHelp),
      field("Seeds", seeds, "1–50 paired runs"),
      field("Steps per run", steps, "the paper's run: 8225 steps; at full length a run takes minutes, 300–1000 steps take seconds")),
    paperOnly, visualOnly,
    h("div", { class: "row" }, submit));
  form.addEventListener("submit", action(submit, err, async () => {
    const body = { experiment: experiment.value, seeds: Number(seeds.value), steps: Number(steps.value) };
    if (body.experiment === "paper-table2") {
      if (particles.value !== "") body.particles = Number(particles.value);
      if (association.value) body.association = association.value;
    } else {
      const [kind, value] = source.value.split(":");
      if (kind === "analysis") body.analysis_id = Number(value);
      else body.builtin_model = value;
    }
    const sim = await api.startSimulation(body);
    ctx.navigate(`/simulations/${sim.id}`);
  }));
  return form;
}

function requestText(s) {
  const parts = [`${s.seeds} seed${s.seeds === 1 ? "" : "s"} × ${s.steps} steps`];
  if (s.particles != null) parts.push(`${s.particles} particles`);
  if (s.association) parts.push(`${s.association} association`);
  if (s.model_source) parts.push(`R(range) from ${s.model_source}`);
  return parts.join(" · ");
}

async function refreshList(box, ctx) {
  const sims = await api.simulations();
  if (!ctx.alive) return;
  if (!sims.length) {
    clear(box, notice("info", "No simulations yet. Start one above: a few seeds and a few hundred steps take seconds."));
    return;
  }
  clear(box, table(["#", "Experiment", "Settings", "State", "Started", "Result"],
    sims.map((s) => [h("a", { href: `/simulations/${s.id}`, "data-link": "" }, `#${s.id}`), s.experiment, requestText(s),
      stateBadge(s.state), h("span", { class: "muted" }, when(s.started_utc || s.created_utc)), h("span", { class: "small" }, s.message)]),
    { class: "list", id: "simulations-table" }));
}

// --- /simulations/{id} -------------------------------------------------------------------

export async function simulationView(root, [id], _query, ctx) {
  let s = await api.simulation(id);
  if (!ctx.alive) return;
  const err = h("div", { "aria-live": "polite" });
  const status = h("div", { id: "simulation-status" });
  root.append(crumbs([["Simulations", "/simulations"], [`Simulation #${s.id}`]]),
    h("h1", {}, `Simulation #${s.id}: ${s.experiment}`),
    h("p", { class: "lead" }, `${EXPERIMENT_WORDS[s.experiment]} · ${requestText(s)} · started ${when(s.started_utc || s.created_utc)}`,
      s.analysis_id != null ? [" · ", h("a", { href: `/analyses/${s.analysis_id}`, "data-link": "" }, `analysis #${s.analysis_id}`)] : null),
    err, status);
  s = await pollJob(s, () => api.simulation(id), (job) => showProgress(status, job, err), ctx);
  if (!s) return;
  if (s.state !== "succeeded") { showEnded(status, s); return; }
  clear(status);
  const result = await api.simulationResult(id);
  if (!ctx.alive) return;
  renderResult(root, s, result);
}

function showProgress(box, s, err) {
  const cancel = h("button", { type: "button", class: "btn danger", id: "cancel-simulation" }, "Cancel");
  cancel.addEventListener("click", action(cancel, err, () => api.cancelSimulation(s.id)));
  const pct = Math.round(s.progress * 100);
  clear(box, h("div", { class: "card progress-card" },
    h("h2", {}, "Simulating… ", stateBadge(s.state)),
    h("label", { for: "simulation-progress" }, `${s.state === "queued" ? "waiting for a worker" : s.stage} — ${pct}%`),
    h("progress", { id: "simulation-progress", max: "1", value: String(s.progress) }),
    h("p", { class: "muted" }, "Every seed runs every R setting on the same simulated world; the paper's full 8225 steps take minutes."),
    h("div", { class: "row" }, cancel)));
}

function showEnded(box, s) {
  const words = {
    failed: "The simulation failed:",
    interrupted: "The server stopped while this simulation was running, so it has no result:",
    cancelled: "This simulation was stopped:",
  };
  clear(box, h("div", { class: "card" }, h("h2", {}, "No result ", stateBadge(s.state)),
    notice(s.state === "cancelled" ? "info" : "error", words[s.state] || "", " ", h("strong", { class: "reason" }, s.message || "(no message)")),
    h("p", {}, h("a", { href: "/simulations", "data-link": "", class: "btn primary" }, "Start a new simulation"))));
}

// --- the result ------------------------------------------------------------------------------

/** "mean [lo, hi]" with a sign for differences; a share's interval is cut to 0..100%. */
function ciText(m, show, signed = false) {
  if (!m || typeof m.mean !== "number") return ["—", ""];
  const plus = (v) => (signed && typeof v === "number" && v > 0 ? "+" : "");
  let [lo, hi] = m.ci95 || [null, null];
  if (show === PERCENT && !signed) [lo, hi] = [lo, hi].map((v) => (typeof v === "number" ? Math.min(Math.max(v, 0), 1) : v));
  return [`${plus(m.mean)}${show(m.mean)}`, `[${show(lo)}, ${show(hi)}]`];
}

/** A table cell: the mean, and its 95% interval below it. */
function ciCell(m, show, signed = false) {
  const [mean, ci] = ciText(m, show, signed);
  return h("span", { class: signed && m && !includesZero(m) && ci ? "strong" : "" }, mean, " ", h("span", { class: "ci" }, ci));
}

const includesZero = (m) => m && Array.isArray(m.ci95) && typeof m.ci95[0] === "number" && m.ci95[0] <= 0 && m.ci95[1] >= 0;

function renderResult(root, s, result) {
  const names = Object.keys(result.settings);
  const metrics = METRICS.filter(([k]) => names.some((n) => result.settings[n].metrics[k]));
  const diffRows = Object.entries(result.paired_differences).map(([key, d]) =>
    [h("span", { class: "strong" }, key.split("_minus_").map(F.settingWords).join(" − ")),
      ...metrics.map(([k, , show]) => (k in d ? ciCell(d[k], show, true) : "—"))]);
  const rows = names.map((n) => [h("span", { class: "strong" }, F.settingWords(n)), ...metrics.map(([k, , show]) => ciCell(result.settings[n].metrics[k], show))]);
  const perSetting = names.length === 4 ? "paths-grid four" : "paths-grid";
  root.append(
    section("What this run says", null, h("div", { id: "sim-note" }, resultNote(s, result))),
    h("section", { class: "card", id: "s-table" },
      h("h2", {}, "Summary: mean [95% interval] over the seeds"),
      h("div", { class: "scroll-x" }, table(["R setting", ...metrics.map(([, label]) => label)], [...rows, ...diffRows], { class: "list sim-table", id: "sim-summary-table" })),
      h("p", { class: "help" }, `Intervals are Student-t over ${result.seeds.length} seeds (${result.seeds.join(", ")}); the rows “a − b” are paired differences, per seed, so the world noise both settings share cancels. A difference in bold has an interval that excludes 0. NEES is the time-averaged normalised pose error; a consistent filter gives 3 (x, y, heading).`)),
    h("section", { class: "card", id: "s-paths" },
      h("h2", {}, "True and estimated paths with landmarks"),
      h("p", { class: "intro" }, `Seed ${result.trajectories.seed}, the run with the median error of the ${F.settingWords(REFERENCE[s.experiment] || names[0])} setting (like the paper's Figs. 1–3). Stars are true landmarks, dots the estimated map; double-click a plot to see the whole map.`),
      h("div", { class: perSetting }, names.map((n) => plotDiv(`plot-paths-${n}`, `True and estimated path, ${F.settingWords(n)}`, "plot plot-path")))),
    h("section", { class: "card", id: "s-time" },
      h("h2", {}, "Error and consistency over time"),
      h("div", { class: "grid2" },
        plotDiv("plot-error-time", "Position error over time per setting"),
        plotDiv("plot-nees-time", "NEES over time per setting"))));
  for (const n of names) render(document.getElementById(`plot-paths-${n}`), F.slamPaths(result, n));
  render(document.getElementById("plot-error-time"), F.slamErrorOverTime(result));
  render(document.getElementById("plot-nees-time"), F.slamNeesOverTime(result));
}

/** A few plain sentences: does path error separate the settings, and which setting is consistent. */
function resultNote(s, result) {
  const items = [];
  const n = result.seeds.length;
  const ref = REFERENCE[s.experiment] || Object.keys(result.settings)[0];
  const refPath = result.settings[ref].metrics.path_error_accum_m?.mean;
  for (const [key, d] of Object.entries(result.paired_differences)) {
    const name = key.split("_minus_")[0];
    const m = d.path_error_accum_m;
    if (!m || typeof m.mean !== "number") continue;
    const rel = typeof refPath === "number" && refPath ? ` (${m.mean > 0 ? "+" : ""}${sig(100 * m.mean / refPath, 2)}%)` : "";
    const diff = `${m.mean > 0 ? "+" : ""}${sig(m.mean, 3)} m${rel}, 95% interval [${sig(m.ci95?.[0], 3)}, ${sig(m.ci95?.[1], 3)}] m`;
    items.push(h("li", {}, `Path error, ${F.settingWords(name)} − ${F.settingWords(ref)}: ${diff}. `,
      includesZero(m) ? "The interval includes 0: over these seeds the two cannot be told apart by path error."
        : typeof m.ci95?.[0] !== "number" ? "Too few seeds for an interval."
          : m.mean > 0 ? `The interval excludes 0: ${F.settingWords(name)} is measurably less accurate.`
            : `The interval excludes 0: ${F.settingWords(name)} is measurably more accurate.`));
  }
  const nees = Object.entries(result.settings).map(([name, st]) => `${F.settingWords(name)} ${sig(st.metrics.nees?.mean, 3)} (${PERCENT(st.metrics.nees_in_95_fraction?.mean)} of steps inside the 95% bound)`);
  items.push(h("li", {}, `Consistency: pose NEES ${nees.join("; ")}. A consistent filter gives 3 with 95% of steps inside; far above 3 means the filter is overconfident, below 3 that it is too cautious.`));
  if (s.experiment === "visual") {
    const bands = (result.config.nis_bands_m || []).map(([lo, hi], i) => ({ lo, hi, i }));
    const nis = (name) => bands.map((b) => sig(result.settings[name].metrics[`nis_band${b.i}`]?.mean, 2)).join(", ");
    if (bands.length && result.settings.constant_mean) {
      items.push(h("li", {}, `Innovations per range band (${bands.map((b) => `${sig(b.lo, 2)}–${sig(b.hi, 2)} m`).join(", ")}): NIS range-aware ${nis("range_aware")}, constant ${nis("constant_mean")}. 3 in every band means R is right at every range.`));
    }
  }
  if (n < 5) items.push(h("li", { class: "muted" }, `Only ${n} seed${n === 1 ? "" : "s"}: intervals are wide. The study in docs/slam.md uses 20 seeds and 8225 steps.`));
  return h("ul", { class: "notes-list" }, items);
}
