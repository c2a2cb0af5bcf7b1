// "/analyses/{id}/rig": a rig analysis — the rig with its cameras and board poses, the baselines with
// their intervals, the left/right noise correlation, the rectified corners, the depth noise, each
// camera's residual views and the rig's files. "/projects/{id}/rig-sessions/new": a rig session,
// created and uploaded as one (a folder of images per camera, or one zip with a folder per camera).
import { api, uploadFile } from "../api.js";
import { clear, field, h, notice, table } from "../dom.js";
import * as F from "../figures/index.js";
import * as R from "../figures/rig.js";
import { fmt, plural } from "../format.js";
import { render } from "../plots.js";
import { action, crumbs, plotDiv, section } from "./common.js";
import { boardFields } from "./project.js";

const FORMAT_WORDS = { kalibr: "Kalibr camchain", ros: "ROS camera_info", orbslam3: "ORB-SLAM3 stereo", opencv: "OpenCV stereo YAML",
  mrcal: "mrcal .cameramodel", json: "camsensor JSON" };
const ci = (pair, digits = 2) => (pair ? `[${fmt(pair[0], digits)}, ${fmt(pair[1], digits)}]` : "—");

export async function rigView(root, [id], _query, ctx) {
  const a = await api.analysis(id);
  const project = await api.project(a.project_id);
  if (!ctx.alive) return;
  root.append(crumbs([["Projects", "/"], [project.name, `/projects/${project.id}`], [`Analysis #${a.id}`, `/analyses/${a.id}`], ["Rig"]]));
  if (a.state !== "succeeded") {
    root.append(h("h1", {}, `Rig of analysis #${a.id}`),
      notice("info", "This analysis has no result yet: ", h("a", { href: `/analyses/${a.id}`, "data-link": "" }, "follow it on its page"), "."));
    return;
  }
  const rr = await api.rig(id);
  if (!ctx.alive) return;
  const { rig } = rr;
  const board = (await api.result(id)).board;
  if (!ctx.alive) return;
  root.append(h("h1", {}, `Rig of analysis #${a.id}: ${rig.cameras.map((c) => c.name).join(", ")}`),
    h("p", { class: "lead" }, rig.convention),
    summarySection(rig, a),
    section("The rig", "Every frame's board pose in camera " + rig.cameras[0].name + "'s frame, and each camera at its pose.",
      plotDiv("plot-rig-view", "The rig and the board poses", "plot plot-wide")),
    section("Baseline", "The distance between the camera centres with its 95% interval, under the noise as measured (each camera's σ and the pairs' correlation); the grey bar assumes independent noise, as the solve alone does.",
      plotDiv("plot-rig-baseline", "Baseline with its interval", "plot plot-short")),
    noiseSection(rig), rectificationSection(rig, rr.plots), cameraSection(rig), downloadsSection(a, rr));

  const view = h("input", { type: "range", id: "rig-azimuth", min: "-180", max: "180", step: "1", value: String(F.DEFAULT_VIEW.azimuth) });
  const viewEl = document.getElementById("plot-rig-view");
  viewEl.before(h("div", { class: "form-row" }, field("Turn the view (azimuth)", view)));
  const drawRig = () => render(viewEl, R.rigView(rr, board, { azimuth: Number(view.value), elevation: F.DEFAULT_VIEW.elevation }));
  view.addEventListener("input", drawRig);
  const draws = [drawRig(), render(document.getElementById("plot-rig-baseline"), R.baselineInterval(rig))];
  rig.pair_noise.forEach((pn, i) => draws.push(render(document.getElementById(`plot-rig-correlation-${i}`), R.pairCorrelation(pn))));
  (rr.plots.pairs || []).forEach((pp, i) => {
    const ep = R.epipolarResiduals(pp), dn = R.depthNoise(pp);
    if (ep) draws.push(render(document.getElementById(`plot-rig-epipolar-${i}`), ep));
    if (dn) draws.push(render(document.getElementById(`plot-rig-depth-${i}`), dn));
  });
  draws.push(showCamera(a.id, rig.cameras[0].name, ctx));
  await Promise.all(draws);
}

function summarySection(rig, a) {
  const jc = rig.joint_calibration;
  const cams = table(["Camera", "Model", "RMS in the joint solve [px]", "Images used", "Noise σ(range)"],
    rig.cameras.map((c) => [h("span", { class: "mono" }, c.name), c.camera.model, fmt(jc.per_camera_rms_px[c.name], 4),
      String(c.calibration.n_images_used), c.range_model.formula || c.range_model.form]), { class: "list", id: "rig-cameras-table" });
  const bl = table(["Transform", "Baseline [mm]", "± std", "Rotation [deg]", "± std", "t [m]"],
    rig.baselines.map((b) => [h("span", { class: "mono" }, b.transform), fmt(1e3 * b.baseline_m, 3), fmt(1e3 * b.baseline_std_m, 3),
      fmt(b.rotation_deg, 3), fmt(b.rotation_std_deg, 3), b.translation_m.map((v) => fmt(v, 5)).join(", ")]), { class: "list", id: "rig-baselines-table" });
  const unpaired = rig.pairing.unpaired || [];
  return h("section", { class: "card", id: "rig-summary" }, h("h2", {}, "Summary"),
    h("p", {}, `Joint solve: RMS ${fmt(jc.rms_px, 4)} px over ${jc.n_frames} frames, ${jc.iterations} iterations`
      + (jc.fixed_intrinsics ? " (each camera's intrinsics held at its own calibration)" : " (every camera's intrinsics, the extrinsics and the board poses together)") + ". ",
      h("a", { href: `/analyses/${a.id}`, "data-link": "" }, `The analysis page shows ${rig.cameras[0].name} as a single camera.`)),
    rig.warnings.length ? h("div", { class: "notice warn", id: "rig-warnings" }, h("strong", {}, "Warnings"), h("ul", {}, rig.warnings.map((w) => h("li", {}, w)))) : null,
    h("h3", {}, "Cameras"), cams, h("h3", {}, "Extrinsics (1σ)"), bl,
    h("details", { id: "rig-pairing" }, h("summary", {}, `Pairing: ${Object.entries(rig.pairing.rule).map(([s, r]) => `${s}: by ${r}`).join(", ") || "—"}; `
      + `${rig.pairing.n_frames} frames, ${unpaired.length ? `${plural(unpaired.length, "image")} paired with nothing` : "every image paired"}`),
      unpaired.length ? table(["Camera", "Image", "Why"], unpaired.map((u) => [u.camera, u.name, u.reason]), { class: "list", id: "rig-unpaired" })
        : h("p", { class: "muted" }, "Every image found its partner.")));
}

function noiseSection(rig) {
  return section("Left/right noise", "The correlation of the same corner's noise in both cameras (the fit's own correlation removed), the disparity noise and the depth noise per range group, with 95% intervals from resampling frames.",
    rig.pair_noise.map((pn, i) => [
      plotDiv(`plot-rig-correlation-${i}`, `Left/right correlation ${pn.pair.join("–")}`),
      table(["Group", "Pairs", "ρ u [95%]", "ρ v [95%]", "σ_d [px]", "σ_Z predicted [mm]", "σ_Z triangulated [mm]", "at depth [m]"],
        pn.groups.map((g) => [g.label, String(g.n_pairs), `${fmt(g.correlation_uv[0])} ${ci(g.correlation_ci95_uv[0])}`,
          `${fmt(g.correlation_uv[1])} ${ci(g.correlation_ci95_uv[1])}`, fmt(g.disparity_sigma_px, 3),
          g.depth_sigma_m == null ? "—" : `${fmt(1e3 * g.depth_sigma_m, 3)} ${ci(g.depth_sigma_ci95_m && g.depth_sigma_ci95_m.map((v) => 1e3 * v), 3)}`,
          g.triangulation_sigma_m == null ? "—" : `${fmt(1e3 * g.triangulation_sigma_m, 3)} ${ci(g.triangulation_sigma_ci95_m && g.triangulation_sigma_ci95_m.map((v) => 1e3 * v), 3)}`,
          fmt(g.mean_depth_m, 3)]), { class: "list", id: `rig-noise-table-${i}` })]));
}

function rectificationSection(rig, plots) {
  return section("Rectified corners and depth noise", "After cv2.stereoRectify the same corner sits on the same row of both images: what is left is noise, or an extrinsics error. The depth noise follows σ_Z = Z² σ_d / (f B); the diamonds are the measured scatter of the triangulated board corners.",
    rig.rectification.map((r, i) => (r.skipped
      ? notice("info", `${r.pair.join("–")}: ${r.skipped}`)
      : [h("p", { class: "mono", id: `rig-rect-${i}` }, `${r.pair.join("–")}: f' ${fmt(r.f_px, 2)} px, P2[0,3] = ${fmt(r.Tx_px_m, 3)} px·m (−f'·B); `
          + `corners off their epipolar lines ${fmt(r.epipolar.rms_px, 3)} px RMS (their noise explains ${fmt(r.predicted_across_rms_px, 3)}), max ${fmt(r.epipolar.max_px, 3)} px`),
        (plots.pairs || [])[i]?.across_px ? plotDiv(`plot-rig-epipolar-${i}`, `Disparity across the epipolar lines ${r.pair.join("–")}`) : null,
        (plots.pairs || [])[i]?.depth_noise ? plotDiv(`plot-rig-depth-${i}`, `Depth noise ${r.pair.join("–")}`) : null])));
}

function cameraSection(rig) {
  const pick = h("select", { id: "rig-camera-select" }, rig.cameras.map((c) => h("option", { value: c.name }, c.name)));
  return h("section", { class: "card", id: "rig-camera" }, h("h2", {}, "Each camera"),
    h("p", { class: "intro" }, "Each camera's residuals and σ(range) as the analysis page shows a single camera's, on the rig's joint solve."),
    h("div", { class: "form-row" }, field("Camera", pick)),
    plotDiv("plot-rig-camera-bars", "Reprojection RMS per image", "plot plot-wide"),
    h("div", { class: "grid2" }, plotDiv("plot-rig-camera-field", "Residual vector field"), plotDiv("plot-rig-camera-range", "σ(range)")));
}

async function showCamera(analysisId, camera, ctx) {
  const pick = document.getElementById("rig-camera-select");
  if (!pick.dataset.wired) {
    pick.dataset.wired = "1";
    pick.addEventListener("change", () => showCamera(analysisId, pick.value, ctx));
  }
  const [res, residuals, rangePlot] = await Promise.all([api.rigCameraResult(analysisId, camera),
    api.rigCameraResiduals(analysisId, camera), api.rigCameraRangePlot(analysisId, camera)]);
  if (!ctx.alive) return;
  document.getElementById("rig-camera").dataset.camera = camera;
  await Promise.all([render(document.getElementById("plot-rig-camera-bars"), F.perImageBars(res.images, { clickable: false })),
    render(document.getElementById("plot-rig-camera-field"), F.vectorField(residuals)),
    render(document.getElementById("plot-rig-camera-range"), F.sigmaVsRange(rangePlot))]);
}

function downloadsSection(a, rr) {
  const rows = Object.entries(rr.files).map(([fmtName, files]) => {
    const reason = rr.export_support[fmtName];
    const label = FORMAT_WORDS[fmtName] || fmtName;
    if (reason) {
      return h("div", { class: "download disabled" }, h("button", { type: "button", class: "btn", disabled: true, id: `rig-download-${fmtName}`, title: reason }, label),
        h("small", { class: "why" }, reason));
    }
    return h("div", { class: "download" }, files.map((f) => h("a", { class: "btn", download: "", id: `rig-download-${fmtName}-${f}`,
      href: api.rigModelUrl(a.id, fmtName, files.length > 1 ? f : null) }, files.length > 1 ? `${label}: ${f}` : label)));
  });
  return h("section", { class: "card", id: "rig-downloads" }, h("h2", {}, "The rig's files"),
    h("p", { class: "intro" }, "Each in its consumer's own convention: Kalibr's T_cn_cnm1, ORB-SLAM3's T_c1_c2 (camera 2 into camera 1) with ThDepth in baselines, ROS's rectified P with P[0,3] = −f'·B."),
    rows);
}

// --- a new rig session: create it, upload each camera's images, analyse ---------------------

export async function newRigSessionView(root, [projectId], query, ctx) {
  const project = await api.project(projectId);
  if (!ctx.alive) return;
  const err = h("div", { "aria-live": "polite" });
  const box = h("div", { id: "rig-new" });
  root.append(crumbs([["Projects", "/"], [project.name, `/projects/${project.id}`], ["New rig session"]]),
    h("h1", {}, "New rig session"),
    h("p", { class: "lead" }, "A stereo pair or a multi-camera rig: the cameras' images of the board at the same instants, paired by name, by the number in the name (left01.jpg with right01.jpg) or by time stamp."),
    err, box);
  const existing = query.get("session");
  if (existing) { await uploadStep(box, project, await api.rigSession(existing), err, ctx); return; }
  const label = h("input", { type: "text", id: "rig-label", required: true, maxlength: 100, placeholder: "e.g. 60-90cm or stereo" });
  const lo = h("input", { type: "number", id: "rig-range-lo", step: "any", min: "0", placeholder: "60" });
  const hi = h("input", { type: "number", id: "rig-range-hi", step: "any", min: "0", placeholder: "90" });
  const cameras = h("input", { type: "text", id: "rig-cameras", value: "cam0, cam1", required: true });
  const pairBy = h("select", { id: "rig-pair-by" }, ["auto", "name", "digits", "timestamp"].map((v) => h("option", { value: v }, v)));
  const baseline = h("input", { type: "number", id: "rig-expected-baseline", step: "any", min: "0", placeholder: "e.g. 120" });
  const board = boardFields(null);
  const submit = h("button", { type: "submit", class: "btn primary", id: "rig-create" }, "Create the rig session");
  const form = h("form", { class: "subform", "aria-label": "New rig session" },
    h("div", { class: "form-row" }, field("Label", label), field("Range from [cm]", lo), field("to [cm]", hi)),
    h("div", { class: "form-row" }, field("Cameras, in rig order (the first is the reference)", cameras, "e.g. left, right"),
      field("Pair images by", pairBy), field("Datasheet baseline [mm] (optional)", baseline, "compared with the measured one")),
    board.el, h("div", { class: "row" }, submit));
  form.addEventListener("submit", action(submit, err, async () => {
    const range = lo.value === "" && hi.value === "" ? null : [Number(lo.value), Number(hi.value)];
    const body = { label: label.value, range_cm: range, board: board.value(), pair_by: pairBy.value,
      cameras: cameras.value.split(",").map((c) => c.trim()).filter(Boolean) };
    if (baseline.value !== "") body.expected_baseline_mm = Number(baseline.value);
    const rs = await api.createRigSession(project.id, body);
    history.replaceState({}, "", `${location.pathname}?session=${rs.session.id}`);
    await uploadStep(box, project, rs, err, ctx);
  }));
  box.append(form);
}

async function uploadStep(box, project, rs, err, ctx) {
  const cams = rs.rig.cameras;
  const inputs = cams.map((c) => h("input", { type: "file", multiple: true, accept: "image/*", id: `rig-files-${c}`, "data-camera": c }));
  const zip = h("input", { type: "file", accept: ".zip,application/zip", id: "rig-zip" });
  const progress = h("progress", { id: "rig-upload-progress", max: "1", value: "0" });
  const log = h("ul", { id: "rig-upload-results", class: "scroll short" });
  const counts = h("p", { id: "rig-counts" }, countsText(rs));
  const upload = h("button", { type: "button", class: "btn primary", id: "rig-upload" }, "Upload");
  const model = h("select", { id: "rig-model" }, [["radtan", "radtan: k1 k2 p1 p2 (Kalibr, ORB-SLAM3, ROS read it exactly)"], ["opencv5", "opencv5: k1 k2 p1 p2 k3"],
    ["fisheye", "fisheye: equidistant k1–k4"], ["rational", "rational: 8 coefficients"]].map(([v, t]) => h("option", { value: v }, t)));
  const analyse = h("button", { type: "button", class: "btn primary", id: "rig-analyse" }, "Analyse the rig");
  upload.addEventListener("click", action(upload, err, async () => {
    const jobs = inputs.flatMap((inp) => [...inp.files].map((f) => [f, inp.dataset.camera])).concat([...zip.files].map((f) => [f, null]));
    if (!jobs.length) throw new Error("Choose each camera's images (or one zip with a folder per camera) first.");
    for (const [i, [file, camera]] of jobs.entries()) {
      const out = await uploadFile(rs.session.id, file, (f) => { progress.value = (i + f) / jobs.length; }, { rig: true, camera });
      for (const r of out.results) log.append(h("li", { class: r.status }, `${r.camera ? `${r.camera}: ` : ""}${r.name}: ${r.message}`));
      if (!ctx.alive) return;
    }
    progress.value = 1;
    counts.textContent = countsText(await api.rigSession(rs.session.id));
  }));
  analyse.addEventListener("click", action(analyse, err, async () => {
    const a = await api.startAnalysis(project.id, { session_ids: [rs.session.id], model: model.value });
    ctx.navigate(`/analyses/${a.id}`);
  }));
  clear(box, h("section", { class: "card" }, h("h2", {}, `Rig session “${rs.session.label}”: upload`),
    h("p", { class: "intro" }, "Each camera's images, or one zip whose folders are named after the cameras (", cams.join("/, "), "/)."),
    h("div", { class: "form-row" }, inputs.map((inp, i) => field(`Images of ${cams[i]}`, inp)), field("Or one zip", zip)),
    h("div", { class: "row" }, upload, progress), counts, log),
    h("section", { class: "card" }, h("h2", {}, "Analyse"), h("div", { class: "form-row" }, field("Camera model (every camera)", model)),
      h("div", { class: "row" }, analyse)));
}

function countsText(rs) {
  return "Images so far: " + Object.entries(rs.images_per_camera).map(([c, n]) => `${c} ${n}`).join(", ");
}
