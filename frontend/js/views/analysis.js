// "/analyses/{id}": progress while it runs, then every result: intrinsics, per-image errors
// with the residual arrows over each image, the whole imager, the range groups with their
// tests, sigma(range) with R(range), and the downloads.
import { api } from "../api.js";
import { append, clear, field, h, notice, table } from "../dom.js";
import * as F from "../figures/index.js";
import { fmt, judgeSigma, normalityHint, plural, sig, sigmaMeaning, span, whyNotUsed } from "../format.js";
import { afterPaint, onClick, onShapeMoved, purge, render } from "../plots.js";
import { PIXEL_PARAMS, action, crumbs, executorWords, idleWhen, plotDiv, pollJob, stateBadge } from "./common.js";
import { drawPosesView } from "./poses.js";

export const FORMATS = [["json", "camsensor JSON"], ["ros", "ROS camera_info"], ["opencv", "OpenCV YAML"], ["orbslam3", "ORB-SLAM3"], ["kalibr", "Kalibr"], ["mrcal", "mrcal .cameramodel"],
  ["openvins", "OpenVINS (zip)"], ["basalt", "Basalt (zip)"], ["kimera", "Kimera-VIO (zip)"], ["vins", "VINS-Fusion (zip)"]];
// the formats whose constant noise key (or command line) takes one sigma: the working range picks it
const NOISE_KEY_FORMATS = new Set(["orbslam3", "kalibr", "mrcal", "openvins", "basalt", "kimera", "vins"]);

export async function analysisView(root, [id], _query, ctx) {
  let a = await api.analysis(id);
  // a finished analysis: its views are asked for alongside the project, not after it
  const early = a.state === "succeeded" ? resultViews(a.id) : null;
  const project = await api.project(a.project_id);
  if (!ctx.alive) return;
  const err = h("div", { "aria-live": "polite" });
  const status = h("div", { id: "analysis-status" });
  root.append(crumbs([["Projects", "/"], [project.name, `/projects/${project.id}`], [`Analysis #${a.id}`]]),
    h("h1", {}, `Analysis #${a.id}: ${project.name}`),
    h("p", { class: "lead" }, optionsText(a)), err, status);

  a = await pollJob(a, () => api.analysis(id), (job) => showProgress(status, job, err), ctx);
  if (!a) return;
  if (a.state !== "succeeded") { showEnded(status, a, err, ctx); return; }
  clear(status);
  await renderResults(root, a, err, ctx, early ?? resultViews(a.id));
}

/** Everything the result sections show, requested at once (the first group's plots are drawn
 *  too): the result and the small views first, the large residuals and the range plot apart, so
 *  the sections that need only the result are drawn while those are still on their way. */
function resultViews(analysisId) {
  prefetchGroup(analysisId, 0);
  const views = {
    first: Promise.all([api.result(analysisId), api.truth(analysisId).catch(() => ({ truth: null })), api.exportSupport(analysisId).catch(() => null)]),
    residuals: api.residuals(analysisId), rangePlot: api.rangePlot(analysisId),
  };
  for (const p of Object.values(views)) p.catch(() => {});   // handled where renderResults awaits them
  return views;
}

function optionsText(a) {
  const o = a.options;
  const bins = Array.isArray(o.range_bins) ? `edges ${o.range_bins.map((e) => +(e * 100).toFixed(1)).join(", ")} cm` : o.range_bins;
  return [`Model ${o.model}${o.fix_aspect_ratio ? " (fx = fy)" : ""} · range bins ${bins} · ${o.range_kind} range · ` +
    `${plural(a.n_images, "image")} · started `, idleWhen(a.started_utc || a.created_utc), a.rerun_of ? ` · re-run of #${a.rerun_of}` : ""];
}

function showProgress(box, a, err) {
  const cancel = h("button", { type: "button", class: "btn danger", id: "cancel-analysis" }, "Cancel");
  cancel.addEventListener("click", action(cancel, err, () => api.cancelAnalysis(a.id)));
  const pct = Math.round(a.progress * 100);
  clear(box, h("div", { class: "card progress-card" },
    h("h2", {}, "Analysing… ", stateBadge(a.state)),
    h("label", { for: "analysis-progress" }, `Stage: ${a.stage || "waiting for a worker"} — ${pct}%`),
    h("progress", { id: "analysis-progress", max: "1", value: String(a.progress) }),
    a.message ? h("p", { class: "muted" }, a.message) : null,
    h("p", { class: "muted" }, `Corner detections: ${a.detections.computed} computed, ${a.detections.cached} reused from earlier runs.`),
    h("div", { class: "row" }, cancel)));
}

/** A button that re-runs the analysis and opens the new one. */
function rerunButton(id, label, a, err, ctx) {
  const button = h("button", { type: "button", class: "btn primary", id }, label);
  button.addEventListener("click", action(button, err, async () => ctx.navigate(`/analyses/${(await api.rerunAnalysis(a.id)).id}`)));
  return button;
}

function showEnded(box, a, err, ctx) {
  const rerun = rerunButton("rerun", "Run again", a, err, ctx);
  const words = {
    failed: "The analysis failed. The reason, in the analysis' own words:",
    interrupted: "The server stopped while this analysis was running, so it has no result. Run it again:",
    cancelled: "This analysis was stopped:",
  };
  clear(box, h("div", { class: "card" }, h("h2", {}, "No result ", stateBadge(a.state)),
    notice(a.state === "cancelled" ? "info" : "error", words[a.state] || "", " ", h("strong", { class: "reason" }, a.message || "(no message)")),
    h("p", { class: "muted" }, "If images could not be used, open their session, exclude or replace them, and run again."),
    h("div", { class: "row" }, rerun)));
}

async function renderResults(root, a, err, ctx, views) {
  const [res, truthAnswer, support] = await views.first;
  if (!ctx.alive) return;
  const truth = truthAnswer.truth;
  res.truth = truth;   // the group tabs read it (no capture advice on rendered data)
  res.analysis_id = a.id;   // the trust section links to "Check a camera" with this model
  const cam = res.sensor_model.camera;
  const sizePx = cam.image_size_px;
  const rerun = rerunButton("rerun", "Re-run analysis", a, err, ctx);

  const nav = h("nav", { class: "toc", "aria-label": "Sections" },
    [["#s-summary", "Summary"], ["#s-images", "Images"], ["#s-poses", "Poses"], ["#s-imager", "Whole imager"], ["#s-groups", "Range groups"],
      ["#s-range", "σ(range)"], ["#s-trust", "Trust"], ["#s-downloads", "Downloads"]].map(([href, t]) => h("a", { href }, t)),
    res.rig ? h("a", { href: `/analyses/${a.id}/rig`, "data-link": "", id: "rig-link" }, "Rig view") : null, rerun);
  // a rig's analysis: this page is its first camera's; the rig view has the rest (views/rig.js)
  const rigNote = res.rig ? h("div", { class: "notice info", id: "rig-notice" }, `A rig of ${res.rig.cameras.map((c) => c.name).join(", ")}: this page shows ${res.rig.cameras[0].name}. `,
    h("a", { href: `/analyses/${a.id}/rig`, "data-link": "" }, "The rig view"), " has the baselines, the left/right noise, the depth noise, every camera and the rig's files.") : null;
  // the whole imager and sigma(range) wait for their own data, in sections already in place
  const waiting = (id, title) => h("section", { class: "card", id, "aria-busy": "true" }, h("h2", {}, title), h("p", { class: "muted" }, "Loading…"));
  const imagerBox = waiting("s-imager", "The whole imager"), rangeBox = waiting("s-range", "σ versus range: R(range)");
  // The summary and the images' figure first, painted before the rest of the page is built (its
  // ~6000 elements took a second of the main thread on a busy machine, before the first figure's
  // sketch could show). Plots are drawn once their divs are in the document (Plotly needs the size).
  append(root, [nav, rigNote, summarySection(res, sizePx, truth), imagesSection(res, truth, a, err, ctx)]);   // rigNote may be null
  const inspecting = drawImages(res, a, err, ctx);
  await afterPaint();
  if (!ctx.alive) return;
  root.append(posesSection(res), imagerBox, groupsSection(res, a, ctx), rangeBox, trustSection(res), downloadsSection(a, support));
  drawPoses(res);
  drawTrust(res, a, err, ctx);
  const imager = views.residuals.then((residuals) => {
    if (!ctx.alive) return;
    imagerBox.replaceWith(imagerSection(residuals));
    drawImager(residuals);
  });
  const range = views.rangePlot.then((rangePlot) => {
    if (!ctx.alive) return;
    rangeBox.replaceWith(rangeSection(rangePlot, res, truth));
    render(document.getElementById("plot-sigma-range"), F.sigmaVsRange(rangePlot, { truth }));
  });
  await Promise.all([selectGroup(res, a, 0, ctx), inspecting, imager, range]);
}

// --- summary and intrinsics ---------------------------------------------------------

/** The verdict first: ok / caution / poor, its reasons and the one next step (a result or a check). */
export function verdictBlock(doc, id = "verdict") {
  const v = F.verdictOf(doc);
  if (!v) return null;
  const css = { ok: "ok", caution: "info", poor: "warn" }[v.level] || "info";
  return h("div", { class: `notice ${css} verdict verdict-${v.level}`, id, "data-verdict": v.level },
    h("strong", {}, `Verdict: ${v.level.toUpperCase()}`),
    v.reasons.length && v.level !== "ok" ? h("ul", {}, v.reasons.map((r) => h("li", {}, r))) : h("span", {}, ` — ${v.reasons[0] || ""}`),
    h("p", { class: "next-step" }, h("strong", {}, "Next step: "), v.nextStep));
}

/**
 * A noise figure in px (the RMS, a group's σ) judged on the one scale the verdict uses (the model's
 * trust.noise_level: good up to what good corners reach, fair up to the RMS limit, high above).
 * Results from before that scale, and rendered data, keep the older resolution-scaled hint.
 */
function noiseHint(valuePx, res, sizePx, truth) {
  const scale = res.trust?.noise_level;
  if (!scale || truth?.rendered) return judgeSigma(valuePx, sizePx, { rendered: !!truth?.rendered });
  const [lo, hi] = scale.good_px;
  const level = valuePx <= hi ? "good" : valuePx <= scale.limit_px ? "fair" : "high";
  const words = { good: "is good", fair: "is usable, above what good corners reach", high: "is high" }[level];
  return { level, text: `${fmt(valuePx)} px ${words}: good corners reach about ${lo.toFixed(2)}–${hi.toFixed(2)} px at ${sizePx[0]}×${sizePx[1]}, and the checks warn above ${scale.limit_px.toFixed(2)} px.` };
}

function summarySection(res, sizePx, truth) {
  const cal = res.sensor_model.calibration;
  const cam = res.sensor_model.camera;
  const judged = noiseHint(cal.rms_px, res, sizePx, truth);
  const rejected = res.images.filter((r) => !r.used);
  const stat = (label, value, sub) => h("div", { class: "stat" }, h("div", { class: "stat-label" }, label), h("div", { class: "stat-value" }, value), sub ? h("div", { class: "stat-sub" }, sub) : null);
  const names = cam.std ? Object.keys(cam.std) : [];
  const value = (n) => (PIXEL_PARAMS.has(n) ? cam[n] : cam.distortion[n]);
  const unit = (n) => (PIXEL_PARAMS.has(n) ? "px" : "");
  const digits = (n) => (PIXEL_PARAMS.has(n) ? 2 : 5);
  const perCorner = cam.std_per_corner || cam.std;
  const intrinsics = table(["Parameter", "Value", "± std (1σ)", "per-corner std", "Unit"],
    names.map((n) => [h("span", { class: "mono" }, n), fmt(value(n), digits(n)), fmt(cam.std[n], digits(n)),
      h("span", { class: perCorner[n] && cam.std[n] > 1.5 * perCorner[n] ? "muted bad" : "muted" }, fmt(perCorner[n], digits(n))), unit(n)]),
    { class: "list intrinsics", id: "intrinsics-table" });
  const warnings = res.warnings || [];
  return h("section", { class: "card", id: "s-summary" },
    h("h2", {}, "Summary"),
    verdictBlock(res),
    h("div", { class: "stats" },
      stat("Reprojection RMS", `${fmt(cal.rms_px)} px`, "over all corners"),
      stat("σ₀ (noise scale)", `${fmt(cal.sigma0_px)} px`, "per axis, after the fit"),
      stat("Images used", `${cal.n_images_used}`, `${cal.n_images_rejected} not used`),
      stat("Image size", `${sizePx[0]}×${sizePx[1]}`, `camera model ${cam.model}`)),
    ranOn(res.sensor_model.provenance?.inputs?.executor),
    h("div", { class: `notice ${judged.level === "good" ? "ok" : judged.level === "fair" ? "info" : "warn"}`, id: "rms-hint" }, "RMS: ", judged.text),
    warnings.length ? h("div", { class: "notice warn", id: "warnings" }, h("strong", {}, "Warnings"), h("ul", {}, warnings.map((w) => h("li", {}, w)))) : null,
    truth?.rendered ? h("div", { class: "notice info", id: "rendered-note" }, h("strong", {}, "Rendered data: "),
      "these images were rendered by camsensor's generator with a known truth (σ: ", h("span", { class: "mono" }, truth.sigma_formula || "see the project notes"), `, blur ${truth.blur_px} px, image noise ${truth.image_noise_gray} gray levels). `,
      "The dashed curve on σ(range) is that truth; the detector adds its own small error on top. Capture advice (blur, lighting, focus) does not apply.") : null,
    h("div", { class: "grid2" },
      h("div", {}, h("h3", {}, "Intrinsics (like the paper's Table 3)"), intrinsics,
        h("p", { class: "help" }, "± is what holds on images the calibration was not fitted to: the per-corner std (mrcal's and OpenCV's, which takes the corners' errors as independent), or the image-clustered one where that is significantly larger. The per-corner column is kept beside it.")),
      h("div", {}, h("h3", {}, `Images not used (${rejected.length})`),
        rejected.length
          ? h("div", { class: "scroll short" }, table(["Image", "Session", "Why"], rejected.map((r) => [r.name, r.session, whyNotUsed(r)]), { class: "list", id: "rejected-table" }))
          : h("p", { class: "muted" }, "Every image was usable."))));
}

// --- per image --------------------------------------------------------------------------

const CAPTURE_ADVICE = "Images far above the others often have motion blur, a bent board or a wrong detection: inspect them, exclude them, and re-run.";
const RENDERED_ADVICE = "These images are rendered (the demo), so blur or a bent board is not the cause of a high bar: the differences are the drawn noise.";

/** The starting exclusion threshold: twice the median RMS, or just above the worst image if none is that far out. */
function defaultThreshold(used) {
  const rms = used.map((r) => r.rms_px).sort((x, y) => x - y);
  if (!rms.length) return null;
  const median = rms[Math.floor(rms.length / 2)];
  return Number(Math.min(2 * median, rms[rms.length - 1] * 1.05).toPrecision(3));
}

function imagesSection(res, truth, a, err, ctx) {
  const worst = h("input", { type: "checkbox", id: "sort-worst" });
  const used = res.images.filter((r) => typeof r.rms_px === "number");
  const pick = h("select", { id: "inspect-select" }, h("option", { value: "" }, "— choose an image —"),
    [...used].sort((x, y) => y.rms_px - x.rms_px).map((r) => h("option", { value: String(r.image_id ?? r.name) }, `${r.name} (${fmt(r.rms_px)} px)`)));
  const threshold = h("input", { type: "number", id: "rms-threshold", min: "0", step: "0.001", value: String(defaultThreshold(used) ?? "") });
  const above = h("span", { id: "threshold-count", class: "muted", "aria-live": "polite" });
  const exclude = h("button", { type: "button", class: "btn danger", id: "exclude-above" }, "Exclude the images above");
  const bulkMsg = h("span", { id: "bulk-message", "aria-live": "polite" });
  const rerun = rerunButton("bulk-rerun", "Re-run analysis", a, err, ctx);
  return h("section", { class: "card", id: "s-images" },
    h("h2", {}, "Images"),
    h("p", { class: "intro" }, "Each bar is one image's reprojection RMS. ", truth?.rendered ? RENDERED_ADVICE : CAPTURE_ADVICE),
    h("div", { class: "row wrap" }, h("span", { class: "check" }, worst, h("label", { for: "sort-worst" }, "Worst first"))),
    plotDiv("plot-per-image", "Reprojection RMS per image", "plot plot-wide"),
    h("div", { class: "form-row bulk", id: "bulk-exclude" },
      field("Exclusion threshold [px] (or click the red line on the chart and drag it)", threshold), h("div", { class: "field end" }, above),
      h("div", { class: "field end" }, exclude), h("div", { class: "field end" }, rerun), h("div", { class: "field end" }, bulkMsg)),
    h("div", { class: "form-row" }, field("Inspect an image", pick)),
    h("div", { id: "inspector" }),
    h("details", { open: true, class: "per-image" }, h("summary", {}, h("strong", {}, `Every image (${res.images.length}): sortable table`)),
      h("div", { id: "per-image-table-box" })));
}

const IMAGE_COLUMNS = [
  ["name", "Image", (r) => r.name], ["session", "Session", (r) => r.session],
  ["range_m", "Board distance [m]", (r) => r.range_m], ["rms_px", "RMS [px]", (r) => r.rms_px],
  ["n_outliers", "Outliers", (r) => (r.used ? r.n_outliers : null)], ["detector", "Detector", (r) => r.detector],
  ["used", "Used", (r) => (r.used ? 1 : 0)],
];

// one collator for the whole sort: localeCompare with options built one per comparison (~25 ms for 200 rows)
const NAME_ORDER = new Intl.Collator(undefined, { numeric: true });

/** The per-image table, sortable by any column (click its header; again to reverse). */
function perImageTable(res, sort, threshold, onSort) {
  const [key, dir] = sort;
  const col = IMAGE_COLUMNS.find((c) => c[0] === key) || IMAGE_COLUMNS[0];
  const rows = [...res.images].sort((x, y) => {
    const vx = col[2](x), vy = col[2](y);
    if (vx == null && vy == null) return 0;
    if (vx == null) return 1;
    if (vy == null) return -1;
    return (typeof vx === "string" ? NAME_ORDER.compare(vx, vy) : vx - vy) * dir;
  });
  const head = IMAGE_COLUMNS.map(([k, label]) => h("th", { scope: "col", "aria-sort": k === key ? (dir > 0 ? "ascending" : "descending") : "none", class: ["range_m", "rms_px", "n_outliers"].includes(k) ? "num" : "" },
    h("button", { type: "button", class: "sort", dataset: { sort: k }, onclick: () => onSort(k) }, label, k === key ? (dir > 0 ? " ▲" : " ▼") : "")));
  return h("table", { class: "list", id: "per-image-table" }, h("thead", {}, h("tr", {}, head)),
    h("tbody", {}, rows.map((r) => {
      const marked = r.used && threshold != null && r.rms_px > threshold;
      return h("tr", { dataset: { name: r.name }, class: marked ? "above" : "" },
        h("td", { class: "name" }, r.name), h("td", {}, r.session), h("td", { class: "num" }, r.range_m != null ? fmt(r.range_m, 3) : "—"),
        h("td", { class: "num" }, r.rms_px != null ? fmt(r.rms_px, 3) : "—"), h("td", { class: "num" }, r.used ? String(r.n_outliers) : "—"),
        h("td", {}, r.detector || "—"),
        h("td", { class: "used" }, usedCell(r, marked)));
    })));
}

// --- what the next analysis will use ----------------------------------------------------
// This result says which images it used; the buttons and boxes here change what the next run
// uses. Every view that shows that (the inspector's box, the table's Used column, the threshold's
// count and button) listens here, so one change shows everywhere at once.

/** Record that the images `ids` are (not) excluded from the next analysis, and tell the views. */
function setNextExcluded(res, ids, excluded) {
  const set = new Set(ids.map(String));
  for (const r of res.images) if (r.image_id != null && set.has(String(r.image_id))) r.next_excluded = excluded;
  for (const fn of res.onExclusion || []) fn(set, excluded);
}

/** Whether the next analysis leaves the row's image out (as this result did, unless changed here). */
const nextExcluded = (r) => r.next_excluded ?? !!r.excluded;

/** This result's use of the image, and what changed for the next run. */
function usedCell(r, marked) {
  const now = r.used ? (marked ? h("span", { class: "badge det-rejected" }, "above the threshold") : "yes") : h("span", { class: "muted" }, whyNotUsed(r));
  if (r.next_excluded === undefined || r.next_excluded === !!r.excluded) return now;
  return [now, " ", h("span", { class: `badge next-run ${r.next_excluded ? "det-rejected" : "det-found"}` },
    r.next_excluded ? "excluded from the next run" : "used in the next run")];
}

async function drawImages(res, a, err, ctx) {
  const el = document.getElementById("plot-per-image");
  const worst = document.getElementById("sort-worst");
  const input = document.getElementById("rms-threshold");
  const count = document.getElementById("threshold-count");
  const tableBox = document.getElementById("per-image-table-box");
  const used = res.images.filter((r) => typeof r.rms_px === "number");
  let sort = ["name", 1];
  const value = () => (input.value === "" ? null : Number(input.value));
  const above = () => used.filter((r) => value() != null && r.rms_px > value() && !nextExcluded(r));
  const drawTable = () => tableBox.replaceChildren(perImageTable(res, sort, value(), (k) => { sort = [k, sort[0] === k ? -sort[1] : 1]; drawTable(); }));
  let tableDrawn = false;
  const draw = (first = false) => {
    const n = above().length;
    count.textContent = value() == null ? "" : `${n} of ${plural(used.length, "image")} above ${fmt(value(), 3)} px` +
      (used.some((r) => nextExcluded(r) && r.rms_px > value()) ? " still in the next run" : "");
    document.getElementById("exclude-above").disabled = !n;
    if (!first) { tableDrawn = true; drawTable(); }
    return render(el, F.perImageBars(res.images, { worstFirst: worst.checked, threshold: value() }));
  };
  draw(true);
  // the table (a row per image, below the plot) once the first figure is painted: its elements
  // do not hold the first paint
  const table = afterPaint().then(() => { if (!tableDrawn && ctx.alive) drawTable(); });
  (res.onExclusion ||= []).push(() => draw(), (ids, excluded) => res.onInspector?.(ids, excluded));
  worst.addEventListener("change", () => draw());
  input.addEventListener("input", () => draw());
  onShapeMoved(el, (index, shape) => {
    if (!shape || shape.name !== "threshold") return;
    input.value = String(Number(((Number(shape.y0) + Number(shape.y1)) / 2).toPrecision(3)));
    draw();
  });
  const exclude = document.getElementById("exclude-above");
  const msg = document.getElementById("bulk-message");
  const excludeAbove = action(exclude, err, async () => {
    const rows = above().filter((r) => r.image_id != null);
    await api.setExcludedMany(a.project_id, rows.map((r) => r.image_id), true);   // one request: all or none
    setNextExcluded(res, rows.map((r) => r.image_id), true);
    msg.replaceChildren(h("span", { class: "ok-text" }, `${plural(rows.length, "image")} excluded from the next analysis (${rows.map((r) => r.name).join(", ")}). Re-run to apply.`));
  });
  // action() enables the button again when it ends: the count decides after it
  exclude.addEventListener("click", async (ev) => { await excludeAbove(ev); draw(); });
  const pick = document.getElementById("inspect-select");
  const open = (key) => { pick.value = String(key); openInspector(res, a, key, err, ctx); };
  onClick(el, (pt) => open(pt.customdata[0] ?? pt.customdata[1]));
  pick.addEventListener("change", () => pick.value && openInspector(res, a, pick.value, err, ctx));
  // Start with the worst image, so the arrows plot shows without a click.
  const worstRow = used.sort((x, y) => y.rms_px - x.rms_px)[0];
  return Promise.all([table, worstRow ? open(worstRow.image_id ?? worstRow.name) : null]);
}

// --- board poses --------------------------------------------------------------------------

function posesSection(res) {
  const withPose = res.images.filter((r) => Array.isArray(r.T_cam_board)).length;
  return h("section", { class: "card", id: "s-poses" },
    h("h2", {}, "Board poses"),
    h("p", { class: "intro" }, "Where each board was, seen from the camera (camera at the origin, looking along z), coloured by session. Good calibration sets spread over depths and tilts."),
    withPose ? h("div", { id: "poses-note" }) : notice("info", "This result was computed before poses were stored: re-run the analysis to see them."),
    withPose ? plotDiv("plot-poses", "Board poses in 3-D, camera-centric; drag or use the sliders to turn", "plot plot-poses") : null);
}

function drawPoses(res) {
  const el = document.getElementById("plot-poses");
  if (el) drawPosesView(el, res.images, res.board);
}

let inspectRequest = 0;   // the latest image asked for: a slower reply for an earlier one is dropped
let arrowLayer = "residual";   // what the inspector's arrows show, kept from one image to the next

async function openInspector(res, a, key, err, ctx) {
  const request = ++inspectRequest;
  const stale = () => !ctx.alive || request !== inspectRequest;
  const box = document.getElementById("inspector");
  // The image's own record (its "excluded" state) is fetched alongside its residuals.
  const known = res.images.find((r) => r.image_id != null && String(r.image_id) === String(key));
  const early = known ? api.image(known.image_id).catch(() => null) : null;
  const data = await api.residuals(a.id, key);
  if (stale()) return;
  const row = res.images.find((r) => r.name === data.image.name) || {};
  const imageId = data.image.image_id;
  const current = imageId != null ? await (known && known.image_id === imageId ? early : api.image(imageId).catch(() => null)) : null;
  if (stale()) return;
  const auto = F.autoArrowScale(data.du_px, data.dv_px, data.image.image_size_px);
  const scale = h("input", { type: "range", id: "arrow-scale", min: "0", max: "3", step: "0.05", value: String(Math.log10(auto)) });
  const scaleText = h("output", { for: "arrow-scale", id: "arrow-scale-value" }, `× ${auto}`);
  const use = h("input", { type: "checkbox", id: "use-image", checked: current ? !current.excluded : true, disabled: !current });
  const useMsg = h("span", { class: "muted", "aria-live": "polite" });
  const rerun = rerunButton("inspector-rerun", "Re-run analysis", a, err, ctx);
  const say = (included) => { useMsg.textContent = included ? "Included in the next analysis. Re-run to apply." : "Excluded from the next analysis. Re-run to apply."; };
  use.addEventListener("change", action(use, err, async () => {
    try {
      await api.setExcluded(imageId, !use.checked);
      setNextExcluded(res, [imageId], !use.checked);
      say(use.checked);
    } catch (e) { use.checked = !use.checked; throw e; }
  }));
  // the inspector shows one image at a time: the latest one listens, the earlier ones are gone
  res.onInspector = (ids, excluded) => {
    if (imageId == null || !ids.has(String(imageId)) || use.checked === !excluded) return;
    use.checked = !excluded;
    say(!excluded);
  };
  const withField = F.hasSmoothField(data);
  const layers = h("fieldset", { class: "layer-toggle", id: "arrow-layer" }, h("legend", {}, "Arrows show"),
    Object.entries(F.FIELD_LAYERS).map(([value, label]) => h("span", { class: "check" },
      h("input", { type: "radio", name: "arrow-layer", id: `arrow-layer-${value}`, value,
        checked: (withField ? arrowLayer : "residual") === value, disabled: value === "field" && !withField }),
      h("label", { for: `arrow-layer-${value}` }, label))),
    h("small", { class: "help" }, withField
      ? `The smooth field is the cubic polynomial in board coordinates fitted to this image's residuals (what is systematic); systematic share ${fmt(row.systematic_fraction, 3)}, random-only σ ${fmt(row.random_sigma_px?.[0], 3)} / ${fmt(row.random_sigma_px?.[1], 3)} px (u / v).`
      : "This result was computed before the smooth field was stored: re-run the analysis to see it."));
  const nOut = data.outlier.filter(Boolean).length;
  const rmsAll = res.images.filter((r) => typeof r.rms_px === "number").map((r) => r.rms_px).sort((x, y) => x - y);
  const median = rmsAll.length ? rmsAll[Math.floor(rmsAll.length / 2)] : null;
  const ratio = median && row.rms_px ? row.rms_px / median : null;
  const plot = plotDiv("plot-image-arrows", `Residual arrows over ${data.image.name}`, "plot plot-image");
  const previous = box.querySelector("#plot-image-arrows");
  if (previous) purge(previous);   // free its Plotly state and listeners before it is dropped
  clear(box, h("div", { class: "inspector" },
    plot,
    h("div", { class: "inspector-side" },
      h("h3", {}, data.image.name),
      h("dl", { class: "facts" },
        h("dt", {}, "Session"), h("dd", {}, row.session ?? data.image.session ?? "—"),
        h("dt", {}, "RMS"), h("dd", {}, `${fmt(row.rms_px)} px`, ratio ? h("span", { class: ratio > 1.5 ? "bad" : "muted" }, ` (${fmt(ratio, 2)}× the median image)`) : null),
        h("dt", {}, "Corners"), h("dd", {}, `${data.u_px.length}, ${nOut} flagged as outliers (red circles; kept in the fit)`),
        h("dt", {}, "Mean range"), h("dd", {}, `${fmt(row.range_m, 2)} m`)),
      h("div", { class: "field" }, h("label", { for: "arrow-scale" }, "Arrow scale (residuals are magnified)"), h("div", { class: "row" }, scale, scaleText)),
      layers,
      h("div", { class: "field" }, h("span", { class: "check" }, use, h("label", { for: "use-image" }, "Use this image in the next analysis")), useMsg),
      h("div", { class: "row" }, rerun),
      h("p", { class: "help" }, "Arrows point from each detected corner along its residual (observed − predicted). Arrows that all lean one way mean the board moved or bent; single long arrows are bad detections. Hover a corner for its residual and its 1σ axes from the image noise (what the noise alone moves the detected corner by; a residual far beyond it is more than noise)."))));
  const draw = () => {
    const s = Number((10 ** Number(scale.value)).toPrecision(2));
    scaleText.textContent = `× ${s}`;
    const layer = withField ? arrowLayer : "residual";
    plot.dataset.layer = layer;
    render(plot, F.imageArrowLayer(data, { layer, scale: s, imageUrl: imageId != null ? api.previewUrl(imageId, 0) : null }));
  };
  scale.addEventListener("input", draw);
  layers.addEventListener("change", (e) => { if (e.target.name === "arrow-layer") { arrowLayer = e.target.value; draw(); } });
  draw();
}

// --- the whole imager ----------------------------------------------------------------------

function imagerSection(residuals) {
  const auto = F.fieldArrowScale(residuals);
  const scale = h("input", { type: "range", id: "field-scale", min: "0", max: "3", step: "0.05", value: String(Math.log10(auto)) });
  const stat = h("select", { id: "region-stat" }, Object.entries(F.REGION_STATS).map(([k, v]) => h("option", { value: k }, v.label)));
  return h("section", { class: "card", id: "s-imager" },
    h("h2", {}, "The whole imager"),
    h("p", { class: "intro" }, "All corners of all used images. A pattern in the arrows (swirls, arrows pointing out at the edges) means the camera model misses some distortion; random directions are pure noise. The map shows where on the sensor the errors are larger or biased."),
    h("div", { class: "grid2" },
      h("div", {}, h("div", { class: "form-row" }, h("div", { class: "field" }, h("label", { for: "field-scale" }, "Arrow scale"), h("div", { class: "row" }, scale, h("output", { id: "field-scale-value", for: "field-scale" }, `× ${auto}`)))),
        plotDiv("plot-field", "Residual vector field over the imager")),
      h("div", {}, h("div", { class: "form-row" }, field("Map shows", stat)),
        plotDiv("plot-regions", "Regional map of residual statistics"))));
}

function drawImager(residuals) {
  const scale = document.getElementById("field-scale");
  const out = document.getElementById("field-scale-value");
  const stat = document.getElementById("region-stat");
  const drawField = () => {
    const s = Number((10 ** Number(scale.value)).toPrecision(2));
    out.textContent = `× ${s}`;
    render(document.getElementById("plot-field"), F.vectorField(residuals, { scale: s }));
  };
  const drawMap = () => render(document.getElementById("plot-regions"), F.regionalMap(residuals, { stat: stat.value }));
  scale.addEventListener("input", drawField);
  stat.addEventListener("change", drawMap);
  drawField();
  drawMap();
}

// --- range groups --------------------------------------------------------------------------

function groupsSection(res, a, ctx) {
  const tabs = res.groups.map((g, i) => h("button", {
    type: "button", role: "tab", id: `group-tab-${i}`, "aria-controls": "group-panel", "aria-selected": "false", tabindex: "-1",
    class: `tab src-${g.source}`, onclick: () => selectGroup(res, a, i, ctx),
  }, g.label, h("span", { class: "tab-sub" }, g.source === "tag" ? " session" : " measured")));
  const list = h("div", { role: "tablist", "aria-label": "Range groups", class: "tabs", id: "group-tabs" }, tabs);
  // Arrow keys move between tabs (the WAI-ARIA tabs pattern).
  list.addEventListener("keydown", (e) => {
    const i = tabs.indexOf(document.activeElement);
    if (i < 0 || !["ArrowLeft", "ArrowRight", "Home", "End"].includes(e.key)) return;
    e.preventDefault();
    const j = e.key === "Home" ? 0 : e.key === "End" ? tabs.length - 1 : (i + (e.key === "ArrowRight" ? 1 : -1) + tabs.length) % tabs.length;
    tabs[j].focus();
    selectGroup(res, a, j, ctx);
  });
  return h("section", { class: "card", id: "s-groups" },
    h("h2", {}, "Range groups: the noise R per distance"),
    h("p", { class: "intro" }, "Session groups are your range-tagged sessions; measured groups bin corners by their measured distance. For each: the residual distributions with the fitted Gaussian (the paper's Figs. 6–8), the u–v scatter with the covariance ellipse, Q-Q plots, the normality tests, and R."),
    list,
    h("div", { role: "tabpanel", id: "group-panel", "aria-labelledby": "group-tab-0", tabindex: "0" },
      h("div", { id: "group-hints" }),
      h("div", { class: "grid2" },
        plotDiv("plot-hist-u", "Histogram of u residuals with the fitted Gaussian"),
        plotDiv("plot-hist-v", "Histogram of v residuals with the fitted Gaussian"),
        plotDiv("plot-scatter", "u-v residual scatter with covariance ellipses"),
        plotDiv("plot-qq", "Normal Q-Q plot of u and v")),
      h("div", { class: "grid2" }, h("div", { id: "group-tests" }), h("div", { id: "group-R" }))));
}

const groupCache = new Map();

const groupKey = (analysisId, index) => `${analysisId}:${index}`;

/** The group's request, started once and cached. */
function prefetchGroup(analysisId, index) {
  const key = groupKey(analysisId, index);
  if (!groupCache.has(key)) {
    const request = api.group(analysisId, index);
    request.catch(() => {});   // handled where it is awaited (selectGroup); no unhandled-rejection noise
    groupCache.set(key, request);
  }
  return groupCache.get(key);
}

async function selectGroup(res, a, index, ctx) {
  let g;
  try { g = await prefetchGroup(a.id, index); } catch (e) { groupCache.delete(groupKey(a.id, index)); throw e; }
  if (!ctx.alive) return;
  document.querySelectorAll("#group-tabs [role=tab]").forEach((t, i) => {
    t.setAttribute("aria-selected", String(i === index));
    t.tabIndex = i === index ? 0 : -1;
  });
  document.getElementById("group-panel").setAttribute("aria-labelledby", `group-tab-${index}`);
  const sizePx = res.sensor_model.camera.image_size_px;
  const s = Math.sqrt((g.sigma_px[0] ** 2 + g.sigma_px[1] ** 2) / 2);
  const judged = noiseHint(s, res, sizePx, res.truth);
  const hints = ["u", "v"].map((ax) => normalityHint(g.tests[ax], g.pooling_excess_kurtosis)).filter(Boolean);
  clear(document.getElementById("group-hints"),
    h("p", { class: "group-meta" }, `${g.label}: ${groupBand(g)}, mean range ${fmt(g.mean_range_m, 3)} m · ${plural(g.n, "corner")} from ${g.n_images != null ? plural(g.n_images, "image") : "? images"} · ${g.n_outliers} flagged as outliers (kept)`),
    h("div", { class: `notice ${judged.level === "high" ? "warn" : "info"}`, id: "group-noise-hint", dataset: { level: judged.level } }, sigmaMeaning(s), " ", judged.text),
    hints.length ? h("div", { class: `notice ${(g.tests.u?.n_rejected || g.tests.v?.n_rejected) ? "warn" : "ok"}`, id: "normality-hint" },
      h("strong", {}, "Normality: "), h("span", {}, "u: ", hints[0] ?? ""), h("br"), h("span", {}, "v: ", hints[1] ?? "")) : null);
  render(document.getElementById("plot-hist-u"), F.histogram(g, "u"));
  render(document.getElementById("plot-hist-v"), F.histogram(g, "v"));
  render(document.getElementById("plot-scatter"), F.scatterEllipse(g));
  render(document.getElementById("plot-qq"), F.qqPlot(g));
  const rows = F.testRows(g.tests);
  clear(document.getElementById("group-tests"), h("h3", {}, `Normality tests (α = ${g.tests.u?.alpha ?? 0.05})`),
    h("table", { class: "list tests", id: "tests-table" },
      h("thead", {}, h("tr", {}, ["Test", "Axis", "Statistic", "Z", "p", "Verdict"].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, rows.map((r) => h("tr", { class: r.reject ? "reject" : "" },
        h("td", {}, r.test), h("td", {}, r.axis), h("td", { class: "num" }, `${r.statName} = ${sig(r.stat, 4)}`),
        h("td", { class: "num" }, sig(r.z, 3)), h("td", { class: "num" }, sig(r.p, 3)),
        h("td", {}, r.verdict, r.note ? h("span", { class: "muted" }, ` (${r.note})`) : null))))),
    h("p", { class: "help" }, "Geary's test (the paper's choice, eq. 7–8): U = √(π/2) · mean|x − x̄| / sd, which is 1 for a Gaussian; U < 1 means heavier tails, U > 1 lighter ones. Z = (U − 1)/(0.2661/√n); |Z| > 1.96 rejects normality at 5%. Skewness ", sig(g.tests.u?.skew), " / ", sig(g.tests.v?.skew), ", excess kurtosis ", sig(g.tests.u?.excess_kurtosis), " / ", sig(g.tests.v?.excess_kurtosis), " (u / v)."));
  const R = g.R_px2;
  clear(document.getElementById("group-R"), h("h3", {}, "R: the measurement noise covariance [px²]"),
    h("table", { class: "matrix", id: "R-matrix", "aria-label": "R matrix" },
      h("tbody", {}, R.map((row) => h("tr", {}, row.map((v) => h("td", { class: "num" }, sig(v, 4))))))),
    h("p", {}, `σ_u = ${fmt(g.sigma_px[0], 4)} px, σ_v = ${fmt(g.sigma_px[1], 4)} px, correlation ${fmt(g.correlation, 3)}; robust σ (from the median absolute deviation) ${fmt(g.robust_sigma_px[0], 4)} / ${fmt(g.robust_sigma_px[1], 4)} px; mean (bias) ${fmt(g.mean_px[0], 4)} / ${fmt(g.mean_px[1], 4)} px.`),
    h("p", { class: "help" }, "A filter uses R = diag(σ_u², σ_v²) for an image point at this distance. A robust σ much smaller than σ means a few large errors inflate R."));
}

// --- sigma(range) ----------------------------------------------------------------------------

function rangeSection(rp, res, truth) {
  const rm = rp.range_model || {};
  const [lo, hi] = rm.valid_range_m || [NaN, NaN];
  const ci = rm.ci95 || {};
  // The forms are ranked by QAIC (chi² over c-hat, the extra scatter the image bootstrap measured,
  // plus 2k) and the weights come from it; results from before QAIC carry plain AIC only.
  const qaic = (rp.alternatives || []).some((alt) => typeof alt.delta_qaic === "number");
  const picked = (rp.alternatives || []).some((alt) => typeof alt.selection_frequency === "number");
  const mark = rm.fit?.forced ? " (forced)" : " (chosen by QAIC)";
  const alts = (rp.alternatives || []).map((alt) => [alt.form + (alt.form === rm.form ? mark : ""),
    alt.skipped ? h("span", { class: "muted" }, alt.skipped) : h("span", { class: "mono" }, alt.formula),
    alt.skipped ? "—" : sig(qaic ? alt.delta_qaic : alt.delta_aic, 3), alt.skipped ? "—" : sig(alt.akaike_weight, 2),
    ...(picked ? [alt.skipped || typeof alt.selection_frequency !== "number" ? "—" : `${Math.round(100 * alt.selection_frequency)}%`] : []),
    alt.skipped ? "—" : sig(alt.r2, 3)]);
  const perAxis = rm.per_axis ? ["u", "v"].filter((ax) => rm.per_axis[ax]).map((ax) => h("li", {}, `${ax}: `, h("span", { class: "mono" }, rm.per_axis[ax].formula))) : [];
  return h("section", { class: "card", id: "s-range" },
    h("h2", {}, "σ versus range: R(range)"),
    h("p", { class: "intro" }, "How the pixel noise changes with the distance to the board (the paper's Fig. 10). The fit gives R(range) for the SLAM filter (eq. 21). Error bars and the band are 95% intervals."),
    h("div", { class: "range-layout" },
      plotDiv("plot-sigma-range", "sigma versus range with the fitted line", "plot plot-range"),
      h("div", { class: "formula", id: "range-formula" },
        h("h3", {}, "The model"),
        h("p", { class: "mono big" }, rm.formula || "—"),
        h("p", { id: "range-form-choice" }, `Form: ${rm.form}, ${F.formChoice(rm)}.`),
        h("p", { class: "mono" }, "R(r) = diag(σ(r)², σ(r)²)  [px²]"),
        writtenOut(rm) ? h("p", { class: "mono written", id: "R-written" }, writtenOut(rm)) : null,
        h("p", {}, `valid for r in ${fmt(lo, 2)}–${fmt(hi, 2)} m (${res.sensor_model.range_definition ?? "euclidean"} distance camera–corner); outside, σ is held at the edge values.`),
        rm.form === "linear" ? h("p", {}, `a = ${fmt(rm.a_px_per_m, 4)} px/m (95% CI ${fmt(ci.a?.[0], 4)} … ${fmt(ci.a?.[1], 4)}), b = ${fmt(rm.b_px, 4)} px (95% CI ${fmt(ci.b?.[0], 4)} … ${fmt(ci.b?.[1], 4)}), r² = ${fmt(rm.r2, 4)}`) : null,
        table(["r [m]", "σ(r) [px]", "R(r) diagonal [px²]"], F.rangeSamples(rp).map((x) => [fmt(x.range_m, 2), fmt(x.sigma_px, 4), sig(x.R_px2_diag, 4)]), { class: "list", id: "range-samples" }),
        perAxis.length ? h("div", {}, h("p", { class: "help" }, "Per axis:"), h("ul", { class: "mono small" }, perAxis)) : null,
        observationTermsTable(rm.terms),
        detectorNoiseTable(res.sensor_model.detector_noise))),
    h("h3", {}, "Alternative forms"),
    table(["Form", "Formula", qaic ? "ΔQAIC" : "ΔAIC", qaic ? "QAIC weight" : "Akaike weight",
      ...(picked ? ["picked in image resamples"] : []), "r²"], alts, { class: "list", id: "alternatives-table" }),
    F.lacksCurves(rp) ? h("p", { class: "help", id: "rerun-for-curves" }, `This result was computed before the alternatives were sampled on the server: ${F.RERUN_FOR_CURVES}.`) : null,
    h("p", { class: "help" }, qaic
      ? "ΔQAIC compares the fits (AIC with χ² divided by c-hat, how much more the group σ vary between image resamples than their corner counts imply): below 2 the forms fit about equally well; above 10 the data clearly prefer the lower one. \"Picked\" is how often each form ranks first when the images are resampled."
      : "ΔAIC compares the fits: below 2 the forms fit about equally well; above 10 the data clearly prefer the lower one."),
    // Warnings are problems to act on (a floored sigma); notes describe the fit (chi²/dof, QAIC) and are no alarm.
    (rm.warnings || []).length ? h("div", { class: "notice warn", id: "range-warnings" }, h("strong", {}, "Warnings"), h("ul", {}, rm.warnings.map((n) => h("li", {}, n)))) : null,
    (rm.notes || []).length ? h("div", { id: "range-notes" }, h("h3", {}, "Notes on the fit"), h("ul", { class: "notes-list" }, rm.notes.map((n) => h("li", {}, n)))) : null,
    truth?.sigma_curve?.range_m?.length ? h("p", { class: "help", id: "truth-note" }, "Dashed: the truth these images were rendered with, ", h("span", { class: "mono" }, truth.sigma_formula), ". The measured σ sits a little above it where the detector's own error adds.") : null);
}

/** R per observation (range_model.terms): the tilt and image-radius multipliers of σ, each kept
 * only where QAIC prefers it over range alone (docs/sensor-model.md). */
function observationTermsTable(terms) {
  if (!terms) return null;
  const rows = ["tilt", "radius"].filter((n) => terms[n]).map((n) => {
    const t = terms[n];
    if (!t.params) return [n, "no", h("span", { class: "muted" }, t.reason || "not fitted"), "", "", ""];
    const ci = t.ci95?.a || [];
    return [n, t.kept ? "yes" : "no", `${fmt(t.params.a, 3)} x ${t.params.b < 0 ? "−" : "+"} ${fmt(Math.abs(t.params.b), 3)}`,
      `${fmt(ci[0], 3)} … ${fmt(ci[1], 3)}`, `${fmt(t.valid_x[0], 3)}–${fmt(t.valid_x[1], 3)}`, fmt(t.qaic_gain, 1)];
  });
  if (!rows.length) return null;
  return h("div", { id: "observation-terms" },
    h("h3", {}, "R per observation: tilt and image radius"),
    h("p", { class: "help" }, "Sigma of a corner depends on its range, and where QAIC prefers it over range alone by more than 4, on its tilt and its place in the image: ",
      h("code", {}, "σ(r, tilt, radius) = σ_c(r) · m_tilt · m_radius"), ", each factor ", h("code", {}, "m = a x + b"),
      " with x = 1/cos(tilt) (the ray against the board normal) or x = 1 + (radius/f)² (distance from the principal point). In Python, ",
      h("code", {}, "camsensor.load_model(path).R(r, tilt_rad=..., radius_px=...)"), " evaluates it."),
    table(["Term", "Kept", "m(x)", "a 95% CI", "x range", "QAIC gain"], rows, { class: "list", id: "observation-terms-table" }));
}

/** The noise of the features SLAM front ends track, per range band, beside the corners' σ
 * (sensor_model.detector_noise: `camsensor analyze --detector-noise`, or the analysis form). */
function detectorNoiseTable(section) {
  if (!section) return null;
  if (section.skipped) return h("p", { class: "help", id: "detector-noise" }, `Front-end feature noise not measured: ${section.skipped}.`);
  const detectors = Object.entries(section.detectors || {});
  if (!detectors.length) return null;
  const edges = section.band_edges_m || [];
  const bands = edges.slice(0, -1).map((lo, b) => `${fmt(lo, 2)}–${fmt(edges[b + 1], 2)} m`);
  const rows = [];
  if (section.corner_sigma_px) rows.push(["checkerboard corners", ...section.corner_sigma_px.map((x) => fmt(x, 3)), "", ""]);
  // ≥: the errors reach the association gate, so the value is a lower bound
  const px = (row) => (row.gate_limited ? "≥" : "") + fmt(row.sigma_px, 3);
  for (const [name, d] of detectors) rows.push([name.toUpperCase(), ...(d.bands || []).map(px), px(d), String(d.n)]);
  return h("div", { id: "detector-noise" },
    h("h3", {}, "Front-end feature noise"),
    h("p", { class: "help" }, "Per-axis σ [px] of the features SLAM front ends track (ORB, FAST, Shi-Tomasi + KLT, SIFT), against the board's known geometry in these images, by range band; the corners' σ first. The estimator downloads use the feature their front end tracks."),
    table(["Feature", ...bands, "all", "n"], rows, { class: "list", id: "detector-noise-table" }),
    rows.some((r) => r.some((c) => String(c).startsWith("≥"))) ? h("p", { class: "help" }, "≥: the errors reach the gate within which a keypoint is matched to the board's feature, so the value is a lower bound (the board's features are too close together at that scale).") : null);
}

/** "R(r) = (0.6645 - 0.3836 r)² · I₂ px²" from the model's own formula string. */
function writtenOut(rm) {
  const m = /^sigma\(r\)\s*=\s*(.*?)\s*\[px.*$/.exec(rm.formula || "");
  return m ? `R(r) = (${m[1]})² · I₂  [px²], r in m` : "";
}

// --- can I trust this R? ----------------------------------------------------------------------

const RERUN_FOR_TRUST = "re-run the analysis to see them";

/** Where the analysis ran (provenance.inputs.executor), or nothing for results that do not say. */
function ranOn(executor) {
  if (!executor?.kind) return null;
  return h("p", { class: "muted ran-on", id: "ran-on" }, "Ran on: ", h("span", { class: "mono" }, executorWords(executor)));
}

function trustSection(res) {
  const parts = F.trustParts(res);
  const sm = res.sensor_model || {};
  const rm = sm.range_model || {};
  const fit = rm.fit || {};
  const missing = (what) => h("p", { class: "notice info rerun-for-trust" }, `This result was computed before ${what} were stored: ${RERUN_FOR_TRUST}.`);
  const stat = (label, value, sub, id) => h("div", { class: "stat", id }, h("div", { class: "stat-label" }, label), h("div", { class: "stat-value" }, value), sub ? h("div", { class: "stat-sub" }, sub) : null);
  if (!parts.validation && !parts.systematic && !parts.uncertainty && !parts.validationSkipped) {
    return h("section", { class: "card", id: "s-trust" }, h("h2", {}, "Can I trust this R?"),
      missing("the trust checks (cross-validation, the systematic share, the projection uncertainty)"),
      methodLine(rm, fit));
  }
  const cv = parts.validation;
  const sys = parts.systematic;
  const pu = parts.uncertainty;
  const puSummary = parts.uncertaintySummary;
  const images = cv?.images || {};
  const expected = (x, digits) => (typeof x === "number" ? `expected ${fmt(x, digits)}` : null);
  const cvBlock = cv ? [
    h("div", { class: "stats" },
      stat("Coverage of the 95% ellipse", fmt(cv.coverage95, 3), expected(cv.coverage95_expected, 3) || "held-out corners; 0.95 if R is right", "cv-coverage"),
      stat("Mean NIS", fmt(cv.mean_nis, 2), expected(cv.mean_nis_expected, 2) || "normalised squared residual; 2 if right", "cv-nis"),
      typeof images.chi2_ratio === "number" ? stat("Per image: χ² / dof", fmt(images.chi2_ratio, 2), "1 if R and the calibration's own error explain it", "cv-image-chi2") : null,
      typeof images.smooth_chi2_ratio === "number" ? stat("Smooth part: χ² / dof", fmt(images.smooth_chi2_ratio, 2), "1 if an image's corner errors are independent", "cv-smooth") : null,
      stat("Folds", `${cv.k}`, `by image, seed ${cv.seed}${cv.folds_failed?.length ? `, ${cv.folds_failed.length} failed` : ""}; ${cv.n ?? "—"} held-out corners`)),
    h("div", { class: "grid2" },
      plotDiv("plot-coverage", "Cross-validation coverage per range group", "plot"),
      h("div", {}, h("h3", {}, "Intrinsics: the std told against the spread over the folds"),
        table(["Parameter", "Per-corner std", "Image-clustered std", "Std told", "Spread over folds", "Spread / told"],
          F.intrinsicsSpreadRows(cv, sm.camera?.precision).map((r) => [
            h("span", { class: "mono" }, r.name), sig(r.per_corner_std, 3), r.clustered_std == null ? "—" : sig(r.clustered_std, 3),
            sig(r.reported_std, 3), sig(r.fold_spread, 3),
            h("span", { class: r.ratio > 2 ? "bad" : "" }, r.ratio == null ? "—" : `${fmt(r.ratio, 2)}×`)]),
        { class: "list", id: "cv-intrinsics-table" }),
        h("p", { class: "help" }, "The per-corner std (mrcal's and OpenCV's) takes the corners' errors as independent; the image-clustered one rests on how much the images disagree. The std told is the larger where significantly so. The spread over the folds is a grouped jackknife (about k − 1 degrees of freedom): near 1× the std told, the std holds."))),
    h("p", { class: "help" }, "k-fold cross-validation by image: intrinsics and R(range) are fitted without the fold's images; each held-out image gets only its pose fitted. Per corner, coverage and NIS are judged against R, beside the value expected with the fold calibration's own error (not quite 0.95 and 2). Per image, the χ² of all its residuals and of their smooth part: errors correlated within an image raise the smooth part even where R was fitted to include them."),
  ] : parts.validationSkipped ? [h("p", { class: "notice warn" }, `Cross-validation was not run: ${parts.validationSkipped}. R is not checked on held-out images.`)] : [missing("the cross-validation results")];
  const me = res.model_error || sm.model_error;
  const PART_WORDS = [["image_field", "Lens-model field (image coordinates, shared): stays in use"],
    ["board_field", "Target shape (board coordinates): absent in use"], ["square_colour", "Square colours (detector bias): absent in use"],
    ["per_image", "Each image's own smooth field"], ["noise", "Noise"]];
  const meBlock = me?.shares ? [
    table(["Part", "Share of the residual variance"], PART_WORDS.map(([k, w]) => [w, fmt(me.shares[k], 3)]), { class: "list", id: "model-error-table" }),
    h("p", { class: "help" }, `Only the target's parts inflate R for use: by ${fmt(me.r_inflation_from_target, 3)}× in σ here. The square-colour classes sit (${fmt(me.colour_offset_px?.[0], 3)}, ${fmt(me.colour_offset_px?.[1], 3)}) px apart. Shares are beyond what as many fitted columns explain on pure noise (about 0 then).`),
  ] : [];
  const fraction = sys?.fraction;
  const sysBlock = sys ? [
    h("div", { class: "stats" },
      stat("Smooth per-image share", fmt(fraction, 3), "all images, before the shared parts are taken out", "sys-fraction"),
      stat("Random-only σ", `${fmt(sys.random_sigma_px?.[0], 3)} / ${fmt(sys.random_sigma_px?.[1], 3)} px`, "u / v, with the smooth field removed"),
      stat("Field degree", `${sys.degree}`, "polynomial in board coordinates, u and v apart")),
    h("div", { class: `notice ${fraction > sys.threshold ? "info" : "ok"}`, id: "sys-verdict" }, fraction > sys.threshold
      ? `${fmt(100 * fraction, 0)}% of what looks like noise is a smooth error across each image. The model-error parts above say how much of it is the lens model's (it stays in use), the target's (R is inflated by it) or each image's own.`
      : `The residuals are mostly noise: a smooth field explains ${fmt(100 * Math.max(fraction, 0), 0)}% of their variance beyond what it explains on pure noise.`),
    plotDiv("plot-systematic", "Systematic share per image", "plot plot-wide"),
    h("p", { class: "help" }, "Definition: ", sys.definition || "", ". Click a bar to open that image in the inspector above with its smooth field."),
    h("h3", {}, "Per range group"),
    table(["Group", "Source", "Smooth share", "Random-only σ u / v [px]"], res.groups.filter((g) => typeof g.systematic_fraction === "number").map((g) => [
      g.label, g.source === "tag" ? "session" : "measured", fmt(g.systematic_fraction, 3),
      `${fmt(g.random_sigma_px?.[0], 3)} / ${fmt(g.random_sigma_px?.[1], 3)}`]), { class: "list", id: "sys-groups-table" }),
  ] : [missing("the systematic share")];
  const maps = pu ? F.uncertaintyMaps(pu) : [];
  const puPick = maps.length > 1 && (F.uncertaintyVaries(pu) || pu.sigma_at_infinity_px)
    ? h("select", { id: "pu-range" }, maps.map((m, i) => h("option", { value: String(i) }, m.label))) : null;
  const atInf = pu?.at_infinity;
  const puBlock = pu ? [h("div", { class: "grid2" },
    plotDiv("plot-projection-uncertainty", "Projection uncertainty over the imager", "plot plot-uncertainty"),
    h("div", {},
      h("div", { class: "stats three" },
        stat("Median", `${fmt(pu.median_px, 3)} px`, "over the imager, at the fitted ranges", "pu-median"),
        stat("Max", `${fmt(pu.max_px, 3)} px`, "worst cell"),
        atInf ? stat("At infinity", `${fmt(atInf.median_px, 3)} px`, "median", "pu-infinity") : stat("At the centre", `${fmt(pu.at_center_px, 3)} px`, "")),
      puPick ? h("div", { class: "form-row" }, field("At the range", puPick, "the ranges R(range) was fitted at, and infinity")) : null,
      h("p", { class: "help", id: "pu-meaning" }, pu.method
        ? "The calibration's own error of where a point lands, as mrcal defines it: the point is fixed in the calibration's reference frame and the covariance of the intrinsics and every board pose is propagated (1σ, worst direction). It is one error shared by every frame, a bias of the map, not independent noise per measurement, so it does not belong in R; the cross-validation's held-out images already include what is left of it after their own pose fit. Where it is large (the image corners the board never reached), more photos there shrink it."
        : "The 1σ error of projecting a point from the intrinsics' covariance, with the point fixed in the camera frame (an older definition: re-run the analysis for mrcal's)."),
      pu.definition ? h("p", { class: "help mono small" }, pu.definition) : null))] : puSummary && typeof puSummary.median_px === "number"
    ? [h("p", {}, `Median ${fmt(puSummary.median_px, 3)} px, max ${fmt(puSummary.max_px, 3)} px, at the centre ${fmt(puSummary.at_center_px, 3)} px.`), missing("the full map")]
    : [missing("the projection uncertainty")];
  const v = F.verdictOf(res);
  return h("section", { class: "card", id: "s-trust" },
    h("h2", {}, "Can I trust this R?"),
    verdictBlock(res, "trust-verdict"),
    v && (v.warnings.length || v.notes.length) ? h("div", { id: "trust-findings" },
      v.warnings.length ? h("ul", { class: "notes-list warn" }, v.warnings.map((w) => h("li", {}, w))) : null,
      v.notes.length ? h("ul", { class: "notes-list" }, v.notes.map((n) => h("li", { class: "muted" }, n))) : null) : null,
    h("p", { class: "intro" }, "Whether R(range) predicts the errors of corners a SLAM filter will see: does it predict images the fit never saw, is it noise or model error, and how well the camera itself is known. ",
      res.analysis_id != null ? h("a", { href: `/analyses/${res.analysis_id}/check`, "data-link": "", id: "check-link" }, "Check a camera against this model.") : null),
    h("h3", {}, "Does R(range) predict images the fit never saw?"), cvBlock,
    h("h3", {}, "Is it noise, or model error?"), meBlock, sysBlock,
    h("h3", {}, "How well is the camera itself known?"), puBlock,
    h("h3", {}, "The intervals"), methodLine(rm, fit));
}

/** How the 95% intervals and the form were obtained (range_model.ci95_method, fit.criterion, c-hat). */
function methodLine(rm, fit) {
  const items = [
    rm.ci95_method ? h("li", {}, h("strong", {}, "95% intervals: "), rm.ci95_method) : null,
    fit.criterion ? h("li", {}, h("strong", {}, fit.forced ? "Form forced; QAIC ranks them by: " : "Form chosen by: "), fit.criterion) : null,
    typeof fit.c_hat === "number" ? h("li", {}, h("strong", {}, "c-hat: "), `${fmt(fit.c_hat, 2)}`,
      h("span", { class: "muted" }, ` (how much more the photos differ than their corner counts imply${fit.c_hat_source ? `; ${fit.c_hat_source}` : ""})`)) : null,
  ].filter(Boolean);
  return items.length ? h("ul", { class: "notes-list", id: "trust-method" }, items)
    : h("p", { class: "notice info rerun-for-trust", id: "trust-method" }, `This result does not name its interval method: ${RERUN_FOR_TRUST}.`);
}

function drawTrust(res, a, err, ctx) {
  const parts = F.trustParts(res);
  const cov = document.getElementById("plot-coverage");
  if (cov) render(cov, F.coverageBars(parts.validation, { fitSource: res.fit_source }));
  const sys = document.getElementById("plot-systematic");
  if (sys) {
    render(sys, F.systematicBars(res.images, parts.systematic, { clickable: true }));
    onClick(sys, (pt) => {
      const key = pt.customdata[0] ?? pt.customdata[1];
      const pick = document.getElementById("inspect-select");
      if (pick) pick.value = String(key);
      arrowLayer = "field";
      openInspector(res, a, key, err, ctx).then(() => document.getElementById("inspector")?.scrollIntoView({ block: "start" }))
        .catch((e) => err.replaceChildren(notice("error", e.message || String(e))));
    });
  }
  const map = document.getElementById("plot-projection-uncertainty");
  if (map) {
    const pick = document.getElementById("pu-range");
    const size = res.sensor_model.camera.image_size_px;
    const draw = () => render(map, F.projectionUncertaintyMap(parts.uncertainty, { rangeIndex: pick ? Number(pick.value) : 0, imageSizePx: size }));
    if (pick) pick.addEventListener("change", draw);
    draw();
  }
}

// --- downloads ---------------------------------------------------------------------------------

const ROS_NAME = /^[A-Za-z_][A-Za-z0-9_/]*$/;   // what a ROS camera_name may be (the input's pattern too)

function downloadsSection(a, support) {
  const cameraName = h("input", { type: "text", id: "ros-camera-name", value: "camera", maxlength: 100, pattern: "[A-Za-z_][A-Za-z0-9_\\/]*" });
  const fps = h("input", { type: "number", id: "orbslam3-fps", value: "30", min: "1", max: "1000", step: "1" });
  const links = FORMATS.map(([f, label]) => {
    const reason = support ? support[f] : null;
    const link = h("a", { class: "btn", href: api.modelUrl(a.id, f), download: "", id: `download-${f}` }, `Model: ${label}`);
    if (!reason) return h("span", { class: "download" }, link);
    // a format that cannot express this camera: no link, and the reason in words next to the button
    const btn = h("button", { type: "button", class: "btn", id: `download-${f}`, disabled: true, title: reason, "aria-describedby": `why-${f}` }, `Model: ${label}`);
    return h("span", { class: "download disabled" }, btn, h("small", { class: "why", id: `why-${f}` }, reason));
  });
  const workingRange = h("input", { type: "number", id: "working-range-m", value: "", min: "0.01", step: "0.01", placeholder: "largest sigma" });
  const paramsOf = (f) => ({
    ...(f === "ros" ? { camera_name: cameraName.value.trim() } : {}),
    ...(f === "orbslam3" || f === "kimera" ? { fps: fps.value } : {}),
    ...(NOISE_KEY_FORMATS.has(f) && workingRange.value.trim() ? { working_range_m: workingRange.value.trim() } : {}),
  });
  const problems = h("div", { id: "download-problems", "aria-live": "polite" });
  // an option the file cannot hold: that link is switched off, with the reason, instead of a
  // download that fails without a word
  const invalid = {
    ros: () => (ROS_NAME.test(cameraName.value.trim()) ? null : "The ROS camera name starts with a letter or _ and holds only letters, digits, _ and /."),
    orbslam3: () => (fps.validity.valid && Number(fps.value) > 0 ? null : "The frame rate must be a whole number of frames per second from 1 to 1000."),
    kimera: () => (fps.validity.valid && Number(fps.value) > 0 ? null : "The frame rate must be a whole number of frames per second from 1 to 1000."),
  };
  const refresh = () => {
    const why = [];
    for (const [f] of FORMATS) {
      const el = document.getElementById(`download-${f}`);
      if (!el || el.tagName !== "A") continue;
      const problem = invalid[f]?.();
      if (problem) { el.removeAttribute("href"); el.setAttribute("aria-disabled", "true"); why.push(problem); continue; }
      el.removeAttribute("aria-disabled");
      el.href = api.modelUrl(a.id, f, paramsOf(f));
    }
    problems.replaceChildren(...why.map((w) => notice("warn", w)));
  };
  cameraName.addEventListener("input", refresh);
  fps.addEventListener("input", refresh);
  workingRange.addEventListener("input", refresh);
  return h("section", { class: "card", id: "s-downloads" },
    h("h2", {}, "Downloads"),
    h("p", { class: "intro" }, "The sensor model: the calibrated camera plus R(range). The JSON loads with camsensor.load_model; the YAML files are for the SLAM systems named; mrcal reads the .cameramodel; the zips hold each estimator's own files with the measured pixel noise in its own keys. The report is one HTML file with the main plots and tables that opens offline."),
    h("div", { class: "form-row" }, field("ROS camera name", cameraName, "goes into the ROS file"), field("Frame rate [fps]", fps, "the image stream's frame rate (ORB-SLAM3, Kimera)"),
      field("Working range [m]", workingRange, "where a constant noise key is evaluated; empty: the largest sigma over the measured ranges")),
    problems,
    support ? null : notice("info", "Which formats fit this camera could not be checked; a download that cannot be written answers with the reason."),
    h("div", { class: "row wrap downloads" }, links,
      h("a", { class: "btn", href: api.reportUrl(a.id), download: "", id: "download-report" }, "HTML report")));
}

// An untagged session has no band of its own: show the ranges its corners were measured at.
function groupBand(g) {
  if (g.range_m) return `${g.source === "tag" ? "session band" : "measured-range bin"} ${span(fmt(g.range_m[0], 2), fmt(g.range_m[1], 2), " m")}`;
  return `untagged session, corners measured at ${span(fmt(g.min_range_m, 2), fmt(g.max_range_m, 2), " m")}`;
}
