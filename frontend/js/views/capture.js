// "/projects/{id}/capture?board=chessboard:COLSxROWS:SQUARE_MM&bands=60-90,90-120,120-150": live capture.
// The camera's preview frames go to the server at a bounded rate (one in flight, at most MAX_FPS a
// second; the workers detect them), the corners and the board's outline are drawn over the video, a
// full-resolution frame is kept when the board is still, sharp and adds information (or on Space or a
// tap), uploaded into the session of its range band, and /api/capture/plan says what to shoot next
// and when R(range) is known; then the analysis starts.
import { api, captureFrame, uploadFile } from "../api.js";
import { h, notice } from "../dom.js";
import { crumbs, section } from "./common.js";

const MAX_FPS = 5;               // preview frames per second sent at most (one in flight)
const PREVIEW_WIDTH = 640;       // frames are sent at most this wide (JPEG); kept frames at full size (PNG)
const SHARP_MIN = 12;            // gray levels per px (capture_task's sharpness) below which a frame is blurred
const SAME_SHOT_PX = 0.04;       // a frame within this share of the preview width of a kept shot (mean corner move) ...
const SAME_TILT_DEG = 8;         // ... and within this tilt adds nothing
const DEFAULT_BANDS = "60-90,90-120,120-150";
const ARROWS = { back: "⬅ step back", closer: "➡ come closer" };

function parseBands(text) {
  const bands = String(text || DEFAULT_BANDS).split(",").map((s) => s.trim()).filter(Boolean).map((s) => {
    const m = s.match(/^(\d+(?:\.\d+)?)\s*-\s*(\d+(?:\.\d+)?)$/);
    if (!m || !(+m[1] < +m[2])) throw new Error(`range band “${s}”: write it as LO-HI in cm, e.g. 60-90`);
    return [+m[1] / 100, +m[2] / 100];
  });
  if (!bands.length) throw new Error("give at least one range band, e.g. 60-90,90-120");
  return bands.sort((a, b) => a[0] - b[0]);
}

function bandOf(distanceM, bands) {
  if (distanceM == null) return null;
  const i = bands.findIndex(([lo, hi]) => distanceM >= lo && distanceM < hi);
  return i < 0 ? null : i;
}

const cmLabel = ([lo, hi]) => `${+(lo * 100).toFixed(1)}-${+(hi * 100).toFixed(1)}cm`;

/** The camera: a stream from getUserMedia (a test may stand a canvas stream in for it). */
async function openCamera(deviceId, width) {
  if (!navigator.mediaDevices || !navigator.mediaDevices.getUserMedia) {
    throw new Error("this page cannot use a camera here: the browser allows cameras only on https:// or localhost pages " +
      "(start the server with `camsensor serve --tls` and open its https:// address)");
  }
  const video = { width: { ideal: width }, facingMode: "environment" };
  if (deviceId) video.deviceId = { exact: deviceId };
  return navigator.mediaDevices.getUserMedia({ video, audio: false });
}

/** What a failed getUserMedia means for the user, and what to do about it. */
function cameraProblem(e) {
  const name = e && e.name;
  if (name === "NotFoundError" || name === "OverconstrainedError") {
    return "No camera found on this device: connect one and choose it above, or open this page on a phone with the QR code.";
  }
  if (name === "NotAllowedError") return "The browser was not allowed to use the camera: allow it for this page (the icon in the address bar), then reload.";
  if (name === "NotReadableError") return "The camera is in use by another program: close it there, then choose the camera again.";
  return (e && e.message) || String(e);
}

export async function captureView(root, [projectId], query, ctx) {
  const project = await api.project(projectId);
  if (!ctx.alive) return;
  const err = h("div", { "aria-live": "polite" });
  const boardText = query.get("board") || "chessboard:9x6:20";
  let bands;
  try { bands = parseBands(query.get("bands")); } catch (e) { bands = parseBands(DEFAULT_BANDS); err.append(notice("error", e.message)); }
  const target = Math.min(0.5, Math.max(0.02, +(query.get("target") || 0.10)));

  const video = h("video", { id: "capture-video", autoplay: true, muted: true, playsinline: true });
  const overlay = h("canvas", { id: "capture-overlay", "aria-hidden": "true" });
  const stage = h("div", { class: "capture-stage", id: "capture-stage", title: "tap to keep this frame" }, video, overlay);
  const prompt = h("p", { class: "capture-prompt", id: "capture-prompt", "aria-live": "polite" }, "Opening the camera…");
  const why = h("p", { class: "help", id: "capture-why" });
  const status = h("p", { class: "mono", id: "capture-status" }, "");
  const bandsBox = h("div", { id: "capture-bands" });
  const heldBox = h("p", { id: "capture-held-out", class: "help" });
  const cameraSelect = h("select", { id: "capture-camera", "aria-label": "Camera" }, h("option", { value: "" }, "default camera"));
  const widthSelect = h("select", { id: "capture-width", "aria-label": "Resolution" },
    [640, 1280, 1920].map((w) => h("option", { value: String(w), selected: w === 1280 }, `${w} px wide`)));
  const hfovInput = h("input", { type: "number", id: "capture-hfov", min: "10", max: "170", step: "0.1",
    value: query.get("hfov") || "60", "aria-label": "Field of view in degrees, for distances before a calibration" });
  const keepBtn = h("button", { type: "button", class: "btn", id: "capture-keep" }, "Keep frame (Space)");
  const finishBtn = h("button", { type: "button", class: "btn primary", id: "capture-finish" }, "Finish and analyse");
  const shareBox = h("p", { class: "help", id: "capture-share" });
  root.append(crumbs([["Projects", "/"], [project.name, `/projects/${projectId}`], ["Capture"]]),
    h("h1", {}, "Capture"), err,
    h("p", { class: "lead" }, `Board ${boardText}; bands ${bands.map(cmLabel).join(", ")}; stops when every band's σ is known within ±${Math.round(target * 100)}% and the held-out check passes.`),
    h("div", { class: "capture-layout" },
      h("div", {}, stage, prompt, why, status,
        h("div", { class: "row" }, cameraSelect, widthSelect, keepBtn, finishBtn),
        h("p", { class: "help" }, h("label", { for: "capture-hfov" }, "Field of view (deg) for distances until the first calibration: "),
          hfovInput, " (a webcam's is 55–70°; after an analysis of this project its camera is used)")),
      section("Range bands", "Per band: shots kept, share of the imager's 3×3 cells covered, tilt spread, and the 95% interval of the band's σ (from the spread of its shots' σ). The next shot goes where the interval is widest.",
        bandsBox, heldBox, shareBox)));
  root.dataset.captureState = "starting";

  const state = { shots: [], sessions: {}, plan: null, frameSize: null, busy: false, lastKept: 0, stopped: false,
    client: Math.random().toString(36).slice(2, 12), latencies: [], frames: 0, lastDet: null, keepNext: false, keeping: false };
  const existing = await api.sessions(projectId);
  for (const s of existing) state.sessions[s.label] = s;

  let stream = null;
  const stopStream = () => { if (stream) for (const t of stream.getTracks()) t.stop(); stream = null; };
  ctx.onCleanup(stopStream);
  async function start() {
    stopStream();
    try {
      stream = await openCamera(cameraSelect.value, +widthSelect.value);
    } catch (e) {
      prompt.textContent = "";
      err.replaceChildren(notice("error", cameraProblem(e)));
      root.dataset.captureState = "no-camera";
      return;
    }
    if (!ctx.alive) { stopStream(); return; }
    video.srcObject = stream;
    video.play().catch(() => {});   // not awaited: it resolves with the first frame, which may take a while
    root.dataset.captureState = "running";
    prompt.textContent = "Show the whole board to the camera.";
    try {
      const devices = (await navigator.mediaDevices.enumerateDevices()).filter((d) => d.kind === "videoinput");
      if (devices.length > 1 && cameraSelect.options.length === 1) {
        for (const d of devices) cameraSelect.append(h("option", { value: d.deviceId }, d.label || `camera ${cameraSelect.options.length}`));
      }
    } catch { /* no device list: the default camera only */ }
  }
  cameraSelect.addEventListener("change", start);
  widthSelect.addEventListener("change", start);

  const grab = h("canvas");
  function previewBlob() {
    const w = video.videoWidth, hgt = video.videoHeight;
    const scale = Math.min(1, PREVIEW_WIDTH / w);
    grab.width = Math.round(w * scale); grab.height = Math.round(hgt * scale);
    grab.getContext("2d").drawImage(video, 0, 0, grab.width, grab.height);
    state.frameSize = [grab.width, grab.height];
    return new Promise((resolve) => grab.toBlob(resolve, "image/jpeg", 0.9));
  }

  async function sendFrame() {
    if (state.busy || state.stopped || !video.videoWidth || !ctx.alive) return;
    state.busy = true;
    const t0 = performance.now();
    try {
      const blob = await previewBlob();
      const det = await captureFrame({ board: boardText, project: projectId, client: state.client, width: state.frameSize[0], hfov: hfovInput.value || 60 }, blob);
      if (det.busy) { await new Promise((r) => setTimeout(r, 1000 * det.retryAfterS)); return; }
      state.latencies.push(performance.now() - t0);
      if (state.latencies.length > 50) state.latencies.shift();
      state.lastDet = det;
      state.frames += 1;
      if (err.firstChild && err.textContent.startsWith("frame:")) err.replaceChildren();   // the server answers again
      drawOverlay(det);
      showStatus(det);
      if (det.found && (state.keepNext || shouldKeep(det))) await keep(det);
    } catch (e) {
      err.replaceChildren(notice("error", `frame: ${e.message || e}`));
    } finally {
      state.busy = false;
    }
  }
  const timer = setInterval(sendFrame, 1000 / MAX_FPS);
  ctx.onCleanup(() => clearInterval(timer));

  function drawOverlay(det) {
    const rect = video.getBoundingClientRect();
    overlay.width = Math.round(rect.width); overlay.height = Math.round(rect.height);
    const g = overlay.getContext("2d");
    g.clearRect(0, 0, overlay.width, overlay.height);
    if (!det.found || !state.frameSize) return;
    const s = overlay.width / state.frameSize[0];
    const px = ([u, v]) => [(u + 0.5) * s, (v + 0.5) * s];
    g.lineWidth = 3;
    g.strokeStyle = det.still ? "#2a2" : "#fa0";
    g.beginPath();
    det.outline_px.forEach((p, i) => { const [x, y] = px(p); i ? g.lineTo(x, y) : g.moveTo(x, y); });
    g.closePath(); g.stroke();
    g.fillStyle = "#0c0";
    for (const p of det.corners_px) { const [x, y] = px(p); g.fillRect(x - 2, y - 2, 4, 4); }
    const next = state.plan && state.plan.next;
    if (next) {   // the imager cell the next shot should cover
      const [cu, cv] = next.cell_centre_px;
      g.strokeStyle = "rgba(0,120,255,0.8)"; g.setLineDash([6, 4]);
      g.strokeRect((cu - state.frameSize[0] / 6) * s, (cv - state.frameSize[1] / 6) * s, state.frameSize[0] / 3 * s, state.frameSize[1] / 3 * s);
      g.setLineDash([]);
    }
    overlay.dataset.corners = String(det.corners_px.length);
  }

  function showStatus(det) {
    const lat = state.latencies.length ? state.latencies.slice().sort((a, b) => a - b)[Math.floor(state.latencies.length / 2)] : null;
    if (!det.found) {
      status.textContent = `no board: ${det.reason || "not found"}` + (lat ? ` · ${lat.toFixed(0)} ms per frame` : "");
      return;
    }
    const d = det.distance_m != null ? `${det.distance_m.toFixed(2)} m` : "?";
    status.textContent = `board at ${d} (${det.distance_basis}) · ${det.still ? "still" : "moving"} · ` +
      `sharpness ${det.sharpness.toFixed(0)}${det.sharpness < SHARP_MIN ? " (blurred)" : ""}` + (lat ? ` · ${lat.toFixed(0)} ms per frame` : "");
    status.dataset.distance = det.distance_m != null ? det.distance_m.toFixed(3) : "";
  }

  function shouldKeep(det) {
    if (!det.still || det.sharpness < SHARP_MIN || det.distance_m == null) return false;
    const b = bandOf(det.distance_m, bands);
    if (b == null) return false;
    // core/capture_guidance.py keep_reason: a band already known adds nothing, unless every band is
    // (then the held-out check wants more shots anywhere)
    const row = state.plan && state.plan.bands[b];
    if (row && row.done && !state.plan.bands.every((r) => r.done)) return false;
    const w = state.frameSize[0];
    return !state.shots.some((s) => s.band === b && s.corners_px.length === det.corners_px.length &&
      meanMove(s.corners_px, det.corners_px) < SAME_SHOT_PX * w &&
      Math.abs(s.tilt_x_deg - det.tilt_x_deg) < SAME_TILT_DEG && Math.abs(s.tilt_y_deg - det.tilt_y_deg) < SAME_TILT_DEG);
  }

  async function keep(det) {
    state.keepNext = false;
    if (state.keeping) return;
    const b = bandOf(det.distance_m, bands);
    if (b == null) { prompt.textContent = `The board is at ${det.distance_m?.toFixed(2) ?? "?"} m, outside every band: ${next_words()}`; return; }
    state.keeping = true;
    try {
      const full = h("canvas", { width: video.videoWidth, height: video.videoHeight });
      full.getContext("2d").drawImage(video, 0, 0);
      const blob = await new Promise((resolve) => full.toBlob(resolve, "image/png"));
      const session = await sessionFor(b);
      const n = state.shots.length + 1;
      const name = `capture_${String(n).padStart(3, "0")}_${det.distance_m.toFixed(3)}m.png`;
      const up = await uploadFile(session.id, new File([blob], name, { type: "image/png" }));
      if (!up || !up.stored) throw new Error(`the frame was not stored: ${JSON.stringify(up && up.items)}`);
      state.shots.push({ band: b, name, corners_px: det.corners_px, ids: det.ids, distance_m: det.distance_m,
        tilt_x_deg: det.tilt_x_deg, tilt_y_deg: det.tilt_y_deg });
      root.dataset.shots = String(state.shots.length);
      await replan(det.distance_m);
    } finally {
      state.keeping = false;
    }
  }

  async function sessionFor(b) {
    const label = `capture ${cmLabel(bands[b])}`;
    if (!state.sessions[label]) {
      state.sessions[label] = await api.createSession(projectId, { label, range_cm: [bands[b][0] * 100, bands[b][1] * 100], board: state.lastDet.board });
    }
    return state.sessions[label];
  }

  async function replan(distanceNow) {
    const plan = await api.capturePlan({ board: boardText, bands_m: bands, image_size_px: state.frameSize,
      shots: state.shots.map(({ band, ...s }) => s), target_half_width: target, distance_now_m: distanceNow ?? null });
    if (!ctx.alive) return;
    state.plan = plan;
    showPlan(plan);
    if (plan.stop && !state.stopped) await finish("R(range) is known");
  }

  const next_words = () => (state.plan && state.plan.next ? state.plan.next.words.join(", ") : "show the board in a band");

  function showPlan(plan) {
    const next = plan.next;
    if (next) {
      prompt.replaceChildren(next.arrow ? h("span", { class: "capture-arrow" }, ARROWS[next.arrow], " ") : null, next.words.join(" · "));
      Object.assign(prompt.dataset, { band: String(next.band), cell: next.cell.join(","), tilt: next.tilt,
        lo: String(next.range_m[0]), hi: String(next.range_m[1]) });
      why.textContent = `Why this pose: ${next.why}.`;
    }
    bandsBox.replaceChildren(h("table", { class: "list", id: "capture-bands-table" },
      h("thead", {}, h("tr", {}, ["Band", "Shots", "Imager", "Tilt spread", "σ ± 95%", ""].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, plan.bands.map((r) => h("tr", { class: r.done ? "done" : "" },
        h("td", {}, r.label), h("td", { class: "num" }, r.shots), h("td", { class: "num" }, `${Math.round(r.occupancy * 100)}%`),
        h("td", { class: "num" }, `${r.tilt_spread_deg.toFixed(0)}°`),
        h("td", { class: "num" }, r.sigma_px == null ? "—" : `${r.sigma_px.toFixed(3)} px` +
          (r.half_width_rel == null ? "" : ` ± ${Math.round(r.half_width_rel * 100)}%`)),
        h("td", {}, r.done ? "✓ known" : ""))))));
    const ho = plan.held_out;
    heldBox.textContent = ho.coverage == null ? "Held-out check: needs 4 shots in every band." :
      `Held-out check: ${(ho.coverage * 100).toFixed(1)}% of ${ho.n_corners} corners inside the 95% ellipses predicted from the other half of their band's shots (passes within ${ho.range[0] * 100}-${ho.range[1] * 100}%).`;
    root.dataset.captureState = plan.stop ? "known" : "running";
    root.dataset.planned = String(plan.n_shots);
  }

  async function finish(reason) {
    state.stopped = true;
    stopStream();
    const ids = Object.values(state.sessions).filter((s) => s.label.startsWith("capture ")).map((s) => s.id);
    if (!ids.length) { prompt.textContent = "Nothing was kept."; return; }
    prompt.textContent = `${reason}: ${state.shots.length} shots kept; starting the analysis…`;
    const a = await api.startAnalysis(projectId, { session_ids: ids });
    root.dataset.captureState = "analysing";
    root.dataset.analysis = String(a.id);
    prompt.replaceChildren(`${reason}: ${state.shots.length} shots kept. `, h("a", { href: `/analyses/${a.id}`, "data-link": "" }, `Open analysis #${a.id}`));
  }

  keepBtn.addEventListener("click", () => { state.keepNext = true; });
  stage.addEventListener("click", () => { state.keepNext = true; });
  const onKey = (ev) => { if (ev.code === "Space" && ev.target === document.body) { ev.preventDefault(); state.keepNext = true; } };
  document.addEventListener("keydown", onKey);
  ctx.onCleanup(() => document.removeEventListener("keydown", onKey));
  finishBtn.addEventListener("click", async () => {
    finishBtn.disabled = true;
    try { await finish("Stopped by hand"); } catch (e) { err.replaceChildren(notice("error", e.message)); finishBtn.disabled = false; }
  });
  ctx.captureState = state;   // tests read the latencies and shots
  window.__capture = state;
  api.captureShare(location.href).then((s) => {
    shareBox.replaceChildren("Open on a phone: ", h("span", { class: "mono" }, s.url), h("br"),
      h("img", { src: s.qr_svg_data_url, alt: `QR code of ${s.url}`, class: "capture-qr", width: 160, height: 160 }));
  }).catch(() => {});
  await start();
}

function meanMove(a, b) {
  let s = 0;
  for (let i = 0; i < a.length; i++) s += Math.hypot(a[i][0] - b[i][0], a[i][1] - b[i][1]);
  return s / a.length;
}
