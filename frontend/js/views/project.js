// "/projects/{id}": sessions (create), the analysis form, the analyses list, compare.
import { api } from "../api.js";
import { confirmDialog, field, h, notice } from "../dom.js";
import { TERMINAL, plural, rangeCm, when } from "../format.js";
import { action, crumbs, section, stateBadge } from "./common.js";
import { coverageCard, drawCoverage } from "./coverage.js";

export const DICTIONARIES = ["DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_4X4_1000", "DICT_5X5_50", "DICT_5X5_100",
  "DICT_5X5_250", "DICT_5X5_1000", "DICT_6X6_50", "DICT_6X6_100", "DICT_6X6_250", "DICT_6X6_1000", "DICT_7X7_250",
  "DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11"];

export async function projectView(root, [id], _query, ctx) {
  const [project, sessions, analyses] = await Promise.all([api.project(id), api.sessions(id), api.analyses(id)]);
  if (!ctx.alive) return;
  const err = h("div", { "aria-live": "polite" });
  root.append(crumbs([["Projects", "/"], [project.name]]),
    h("h1", {}, project.name),
    h("p", {}, h("a", { href: `/projects/${id}/capture` + (sessions[0] ? `?board=${encodeURIComponent(sessions[0].board_text)}` : ""),
      "data-link": "", class: "btn", id: "capture-link" }, "Capture with a camera (guided by range)")),
    project.notes ? h("p", { class: "lead notes-full" }, project.notes) : null,
    err,
    h("div", { class: "grid2 top" },
      section("Sessions", "One session = photos of the board shot within one distance band (e.g. 60–90 cm). Three or more bands give σ(range).",
        sessionsTable(sessions, err, ctx), newSessionForm(project, sessions, err, ctx),
        h("p", {}, h("a", { href: `/projects/${project.id}/rig-sessions/new`, "data-link": "", id: "new-rig-session" },
          "New rig session: a stereo pair or a multi-camera rig, its cameras' images uploaded as one"))),
      section("Analyse", "Calibrates the camera from all sessions' usable images, then measures the pixel noise per range group.",
        analyseForm(project, sessions, err, ctx))),
    section("Analyses", null, analysesTable(analyses), compareForm(analyses, ctx)),
    h("section", { class: "card", id: "s-coverage" }, h("h2", {}, "Coverage"),
      h("p", { class: "intro" }, "Per session: how far the boards spread across the image (X, Y), how big they get (Size) and how much they tilt (Skew), as ROS's ", h("span", { class: "mono" }, "camera_calibration"), " shows them; and where on the imager the corners fell. Suggestions say what to shoot next."),
      h("div", { id: "coverage-box" }, h("p", { class: "muted" }, "Loading coverage…"))));
  api.projectCoverage(id).then((cov) => {
    if (!ctx.alive) return;
    const box = document.getElementById("coverage-box");
    const entries = cov.sessions.filter((e) => e.n_images);
    box.replaceChildren(h("p", { class: "help", id: "distance-basis" }, cov.distance_basis.text),
      entries.length ? h("div", { class: "cov-grid" }, entries.map(coverageCard)) : notice("info", "No images yet."));
    entries.forEach(drawCoverage);
  }).catch((e) => { const box = document.getElementById("coverage-box"); if (box) box.replaceChildren(notice("error", e.message)); });
  // Keep running analyses' states fresh without a reload.
  if (analyses.some((a) => !TERMINAL.has(a.state))) {
    const timer = setInterval(async () => {
      try {
        const fresh = await api.analyses(id);
        if (!ctx.alive) return;
        const box = document.getElementById("analyses-table");
        if (box) box.replaceWith(analysesTable(fresh));
        if (!fresh.some((a) => !TERMINAL.has(a.state))) clearInterval(timer);
      } catch { clearInterval(timer); }
    }, 1500);
    ctx.onCleanup(() => clearInterval(timer));
  }
}

function sessionsTable(sessions, err, ctx) {
  if (!sessions.length) return notice("info", "No sessions yet: create one below, then upload its images.");
  return h("table", { class: "list", id: "sessions-table" },
    h("thead", {}, h("tr", {}, ["Label", "Range", "Board", "Images", ""].map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, sessions.map((s) => {
      const del = h("button", { type: "button", class: "btn small danger", "aria-label": `Delete session ${s.label}` }, "Delete");
      del.addEventListener("click", action(del, err, async () => {
        if (!(await confirmDialog(`Delete the session “${s.label}” and its ${plural(s.n_images, "image")}?`))) return;
        await api.deleteSession(s.id);
        ctx.navigate(location.pathname, { replace: true });
      }));
      return h("tr", {},
        h("td", {}, h("a", { href: `/sessions/${s.id}`, "data-link": "", class: "strong" }, s.label)),
        h("td", {}, rangeCm(s.range_cm)), h("td", { class: "mono" }, s.board_text),
        h("td", { class: "num" }, s.n_images, s.n_excluded ? h("span", { class: "muted" }, ` (${s.n_excluded} excluded)`) : null),
        h("td", { class: "actions" }, del));
    })));
}

/** The board fields; returns {el, value()} where value() gives the API's board object. */
export function boardFields(initial) {
  const b = initial || { type: "chessboard", cols: 9, rows: 6, square_mm: 25 };
  const type = h("select", { name: "board_type" },
    h("option", { value: "chessboard", selected: b.type === "chessboard" }, "chessboard"),
    h("option", { value: "charuco", selected: b.type === "charuco" }, "ChArUco"));
  const num = (name, value, step = "1", min = "1") => h("input", { type: "number", name, value: value ?? "", step, min, required: true });
  const cols = num("cols", b.type === "chessboard" ? b.cols : 9);
  const rows = num("rows", b.type === "chessboard" ? b.rows : 6);
  const sqx = num("squares_x", b.type === "charuco" ? b.squares_x ?? b.cols + 1 : 10);
  const sqy = num("squares_y", b.type === "charuco" ? b.squares_y ?? b.rows + 1 : 7);
  const square = num("square_mm", b.square_mm ?? 25, "any", "0");
  const marker = num("marker_mm", b.marker_mm ?? 15, "any", "0");
  const dict = h("select", { name: "dictionary" }, DICTIONARIES.map((d) => h("option", { value: d, selected: d === (b.dictionary || "DICT_4X4_250") }, d)));
  const chess = h("div", { class: "form-row" }, field("Inner corners across", cols), field("Inner corners down", rows));
  const charuco = h("div", { class: "form-row" }, field("Squares across", sqx), field("Squares down", sqy),
    field("Marker size [mm]", marker), field("Dictionary", dict));
  const sync = () => {
    const isChess = type.value === "chessboard";
    chess.hidden = !isChess;
    charuco.hidden = isChess;
    for (const el of [cols, rows]) el.disabled = !isChess;           // hidden inputs must not block submit
    for (const el of [sqx, sqy, marker, dict]) el.disabled = isChess;
  };
  type.addEventListener("change", sync);
  sync();
  const el = h("fieldset", { class: "board" }, h("legend", {}, "Board"),
    h("div", { class: "form-row" }, field("Type", type), field("Square size [mm]", square)), chess, charuco,
    h("small", { class: "help" }, "Chessboard: count the inner corners (where four squares meet), e.g. 9×6 for a 10×7-square board. ChArUco: count squares."));
  const value = () => (type.value === "chessboard"
    ? { type: "chessboard", cols: +cols.value, rows: +rows.value, square_mm: +square.value }
    : { type: "charuco", squares_x: +sqx.value, squares_y: +sqy.value, square_mm: +square.value, marker_mm: +marker.value, dictionary: dict.value });
  return { el, value };
}

function newSessionForm(project, sessions, err, ctx) {
  const label = h("input", { type: "text", name: "label", required: true, maxlength: 100, placeholder: "e.g. 60-90cm" });
  const lo = h("input", { type: "number", name: "range_lo", step: "any", min: "0", placeholder: "60" });
  const hi = h("input", { type: "number", name: "range_hi", step: "any", min: "0", placeholder: "90" });
  const board = boardFields(sessions.length ? sessions[sessions.length - 1].board : null);
  const submit = h("button", { type: "submit", class: "btn primary" }, "Create session");
  const form = h("form", { class: "subform", "aria-label": "New session" },
    h("h3", {}, "New session"),
    h("div", { class: "form-row" }, field("Label", label),
      field("Range from [cm]", lo), field("to [cm]", hi)),
    h("small", { class: "help" }, "The distance band from the camera to the board in this session's photos. Leave both empty for an untagged session (groups then come from the measured ranges)."),
    board.el, h("div", { class: "row" }, submit));
  form.addEventListener("submit", action(submit, err, async () => {
    const range = lo.value === "" && hi.value === "" ? null : [Number(lo.value), Number(hi.value)];
    // Checked here too, so the user gets the words without a round trip (the server checks again).
    if (range && (lo.value === "" || hi.value === "")) throw new Error("Range: give both ends in cm, or leave both empty for an untagged session.");
    if (range && !(range[0] > 0 && range[0] < range[1])) throw new Error(`Range: the start (${lo.value} cm) must be greater than 0 and smaller than the end (${hi.value} cm).`);
    const s = await api.createSession(project.id, { label: label.value, range_cm: range, board: board.value() });
    ctx.navigate(`/sessions/${s.id}`);
  }));
  return form;
}

function analyseForm(project, sessions, err, ctx) {
  const model = h("select", { name: "model" },
    [["paper", "paper: pinhole + k1 (the paper's eq. 4–5)"], ["radtan", "radtan: k1 k2 p1 p2 (Kalibr's radtan)"], ["opencv5", "opencv5: k1 k2 p1 p2 k3"],
      ["rational", "rational: 8 coefficients (wide angle)"], ["fisheye", "fisheye: equidistant k1–k4"]]
      .map(([v, t]) => h("option", { value: v, selected: v === "opencv5" }, t)));
  const fixAspect = h("input", { type: "checkbox", name: "fix_aspect_ratio", id: "fix-aspect" });
  const binMode = h("select", { name: "range_bins_mode" },
    h("option", { value: "auto" }, "auto"), h("option", { value: "count" }, "a number of bins"), h("option", { value: "edges" }, "bin edges"));
  const binCount = h("input", { type: "number", name: "range_bins_count", min: "1", max: "50", step: "1", value: "6" });
  const binEdges = h("input", { type: "text", name: "range_bins_edges", placeholder: "60, 80, 100, 120, 150" });
  const countField = field("Bins", binCount);
  const edgesField = field("Edges [cm], comma separated", binEdges);
  const fitGroups = h("select", { name: "fit_groups" },
    h("option", { value: "auto" }, "auto (session bands if ≥ 2, else measured bins)"),
    h("option", { value: "tag" }, "session bands"), h("option", { value: "measured" }, "measured-range bins"));
  const syncBins = () => { countField.hidden = binMode.value !== "count"; edgesField.hidden = binMode.value !== "edges"; };
  binMode.addEventListener("change", syncBins);
  syncBins();
  // the σ(range) form: QAIC's choice by default, or one forced (the result says it was forced)
  const rangeForm = h("select", { name: "range_form", id: "range-form" },
    h("option", { value: "auto" }, "chosen by QAIC (default)"),
    ...["constant", "inverse", "linear", "quadratic"].map((f) => h("option", { value: f }, `${f} (forced)`)));
  // Parameters held fixed (sent only when one is ticked, so the form works with servers without the option).
  const FIX = [["k3", "k3"], ["k2", "k2"], ["tangential", "tangential (p1, p2)"], ["principal_point", "principal point"]];
  const fixes = FIX.map(([v]) => h("input", { type: "checkbox", value: v, id: `fix-${v}`, name: "fix" }));
  const boardWarp = h("input", { type: "checkbox", name: "board_warp", id: "board-warp" });
  // the noise of the features SLAM front ends track, measured on the same images (sent only when ticked)
  const DETECTORS = [["orb", "ORB (per pyramid level)"], ["fast", "FAST"], ["klt", "Shi-Tomasi + KLT"], ["sift", "SIFT"]];
  const detectors = DETECTORS.map(([v]) => h("input", { type: "checkbox", value: v, id: `detector-${v}`, name: "detector_noise" }));
  const picks = sessions.map((s) => h("input", { type: "checkbox", checked: true, value: String(s.id), id: `pick-${s.id}` }));
  const submit = h("button", { type: "submit", class: "btn primary", disabled: !sessions.length }, "Start analysis");
  const form = h("form", { "aria-label": "Analysis options" },
    h("div", { class: "form-row" }, field("Camera model", model)),
    h("div", { class: "check" }, fixAspect, h("label", { for: "fix-aspect" }, "Fix the aspect ratio (fx = fy; square pixels)")),
    h("fieldset", { class: "picks", id: "fix-params" }, h("legend", {}, "Hold fixed (not estimated)"),
      FIX.map(([v, label], i) => h("span", { class: "check" }, fixes[i], h("label", { for: fixes[i].id }, label))),
      h("small", { class: "help" }, "Fixed coefficients stay at 0; a fixed principal point stays at the image centre. Fewer parameters help with few images.")),
    h("div", { class: "check" }, boardWarp, h("label", { for: "board-warp" }, "Estimate the board's warp (a board that is not quite flat)")),
    h("fieldset", { class: "picks", id: "detector-noise" }, h("legend", {}, "Also measure the noise of front-end features"),
      DETECTORS.map(([v, label], i) => h("span", { class: "check" }, detectors[i], h("label", { for: detectors[i].id }, label))),
      h("small", { class: "help" }, "Each feature's pixel error against the board's known geometry, per range band, beside the corners' σ; the estimator downloads then use it. Takes a few seconds per image.")),
    h("div", { class: "form-row" }, field("Measured-range bins", binMode, "Corners are also grouped by their measured distance."), countField, edgesField),
    h("div", { class: "form-row" }, field("σ(range) is fitted to", fitGroups),
      field("σ(range) form", rangeForm, "The others are reported as alternatives either way.")),
    sessions.length ? h("fieldset", { class: "picks" }, h("legend", {}, "Sessions"),
      sessions.map((s, i) => h("span", { class: "check" }, picks[i], h("label", { for: picks[i].id }, `${s.label} (${s.n_images})`)))) : null,
    h("div", { class: "row" }, submit));
  form.addEventListener("submit", action(submit, err, async () => {
    let bins = "auto";
    if (binMode.value === "count") bins = Number(binCount.value);
    if (binMode.value === "edges") {
      const cm = binEdges.value.split(/[,;\s]+/).filter(Boolean).map(Number);
      if (cm.some((x) => !Number.isFinite(x))) throw new Error("bin edges: give numbers in cm separated by commas, e.g. 60, 90, 120");
      bins = cm.map((x) => x / 100);
    }
    const chosen = picks.filter((p) => p.checked).map((p) => Number(p.value));
    if (!chosen.length) throw new Error("pick at least one session to analyse");
    const body = {
      model: model.value, fix_aspect_ratio: fixAspect.checked, range_bins: bins, fit_groups: fitGroups.value,
      session_ids: chosen.length === sessions.length ? null : chosen,
    };
    const fix = fixes.filter((f) => f.checked).map((f) => f.value);
    if (fix.length) body.fix = fix;
    if (boardWarp.checked) body.board_warp = true;
    if (rangeForm.value !== "auto") body.range_form = rangeForm.value;
    const measure = detectors.filter((d) => d.checked).map((d) => d.value);
    if (measure.length) body.detector_noise = measure;
    const a = await api.startAnalysis(project.id, body);
    ctx.navigate(`/analyses/${a.id}`);
  }));
  return form;
}

function analysesTable(analyses) {
  if (!analyses.length) return h("div", { id: "analyses-table" }, notice("info", "No analyses yet."));
  return h("table", { class: "list", id: "analyses-table" },
    h("thead", {}, h("tr", {}, ["#", "State", "Model", "Images", "Result", "Started"].map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, analyses.map((a) => h("tr", {},
      h("td", {}, h("a", { href: `/analyses/${a.id}`, "data-link": "", class: "strong" }, `#${a.id}`)),
      h("td", {}, stateBadge(a.state), a.state === "running" ? ` ${Math.round(a.progress * 100)}%` : null),
      h("td", {}, a.options.model, a.options.fix_aspect_ratio ? ", fx = fy" : ""),
      h("td", { class: "num" }, a.n_images),
      h("td", { class: "msg" }, a.message, a.rerun_of ? h("span", { class: "muted" }, ` (re-run of #${a.rerun_of})`) : null),
      h("td", { class: "muted" }, when(a.started_utc || a.created_utc))))));
}

function compareForm(analyses, ctx) {
  const done = analyses.filter((a) => a.state === "succeeded");
  if (done.length < 2) return h("p", { class: "muted" }, "Two finished analyses can be compared side by side.");
  const opt = (a, sel) => h("option", { value: String(a.id), selected: sel }, `#${a.id} ${a.options.model} — ${a.message}`);
  const a = h("select", { name: "a" }, done.map((x, i) => opt(x, i === 1)));
  const b = h("select", { name: "b" }, done.map((x, i) => opt(x, i === 0)));
  const submit = h("button", { type: "submit", class: "btn" }, "Compare");
  const form = h("form", { class: "form-row", "aria-label": "Compare analyses" }, field("Compare", a), field("with", b), h("div", { class: "field end" }, submit));
  form.addEventListener("submit", (e) => { e.preventDefault(); ctx.navigate(`/compare?a=${a.value}&b=${b.value}`); });
  return form;
}
