// "/sessions/{id}": upload images (drag and drop, picker, zip) with per-file progress and
// result, and the session's images with their detection status and exclusion toggle.
import { api, uploadFile } from "../api.js";
import { clear, confirmDialog, field, h, notice } from "../dom.js";
import { bytes, failureText, plural, rangeCm } from "../format.js";
import { action, crumbs, section } from "./common.js";
import { coverageCard, drawCoverage } from "./coverage.js";

const PARALLEL_UPLOADS = 3;
const ACCEPT = ".png,.jpg,.jpeg,.tif,.tiff,.bmp,.zip,image/png,image/jpeg,image/tiff,image/bmp,application/zip";

export async function sessionView(root, [id], _query, ctx) {
  const session = await api.session(id);
  const project = await api.project(session.project_id);
  if (!ctx.alive) return;
  const err = h("div", { "aria-live": "polite" });
  const imagesBox = h("div", { id: "images-box" });
  const coverageBox = h("div", { id: "session-coverage" });
  const queue = h("tbody", {});
  const summary = h("p", { class: "muted", id: "upload-summary", "aria-live": "polite" });
  const queueTable = h("table", { class: "list", id: "upload-table", hidden: true },
    h("thead", {}, h("tr", {}, ["File", "Size", "Upload", "Result"].map((c) => h("th", { scope: "col" }, c)))), queue);

  let refreshTimer = null, inFlight = null, again = false;
  const refreshImages = () => {
    // One request at a time (a call during one asks for another after it); corner detection
    // runs in the background after upload, so poll until no image is pending.
    if (inFlight) { again = true; return inFlight; }
    clearTimeout(refreshTimer);
    inFlight = Promise.all([api.images(id), api.sessionCoverage(id).catch(() => null), api.duplicates(session.project_id).catch(() => ({}))]).then(([images, cov, dups]) => {
      if (!ctx.alive) return;
      renderImages(imagesBox, images, err, cov, dups, refreshImages);
      renderCoverage(coverageBox, session, cov, err, refreshImages);
      showDetections(images);
      if (images.some((im) => im.detection.status === "pending")) refreshTimer = setTimeout(refreshImages, 1200);
    }).catch((e) => err.replaceChildren(notice("error", e.message))).finally(() => {
      inFlight = null;
      if (again && ctx.alive) { again = false; refreshImages(); }
    });
    return inFlight;
  };
  ctx.onCleanup(() => clearTimeout(refreshTimer));

  const input = h("input", { type: "file", id: "file-input", multiple: true, accept: ACCEPT, class: "visually-hidden" });
  const pick = h("label", { for: "file-input", class: "btn primary" }, "Choose images or a zip…");
  const drop = h("div", { class: "dropzone", id: "dropzone", tabindex: "0", role: "button", "aria-label": "Drop images or a zip here, or press Enter to choose files" },
    h("p", { class: "strong" }, "Drop images or a zip here"),
    h("p", { class: "muted" }, "PNG, JPEG, TIFF, BMP or PGM/PPM photos of the board, or one zip of them. Each file is uploaded separately, so you see its progress and result."),
    pick, input);
  const start = (files) => {
    if (!files.length) return;
    queueTable.hidden = false;
    uploadAll(id, [...files], queue, summary, ctx, refreshImages).then(refreshImages).catch((e) => err.replaceChildren(notice("error", e.message)));
  };
  input.addEventListener("change", () => { start(input.files); input.value = ""; });
  drop.addEventListener("keydown", (e) => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); input.click(); } });
  for (const ev of ["dragenter", "dragover"]) drop.addEventListener(ev, (e) => { e.preventDefault(); drop.classList.add("over"); });
  for (const ev of ["dragleave", "drop"]) drop.addEventListener(ev, (e) => { e.preventDefault(); drop.classList.remove("over"); });
  drop.addEventListener("drop", (e) => start(e.dataTransfer.files));

  const b = session.board;
  root.append(crumbs([["Projects", "/"], [project.name, `/projects/${project.id}`], [session.label]]),
    h("h1", {}, session.label),
    h("p", { class: "lead" }, `Range ${rangeCm(session.range_cm)} · board ${session.board_text}`,
      b.type === "chessboard" ? ` (${b.cols}×${b.rows} inner corners, ${b.square_mm} mm squares)` : ""),
    err,
    section("Upload", null, drop, summary, queueTable),
    section("Images", "Corners are found in the background right after upload; the thumbnails show them in green. Excluded images stay out of the next analysis.",
      imagesBox),
    section("Coverage and distances", "How the boards spread over the image and how far away they were, measured from the detected corners.", coverageBox),
    h("p", {}, h("a", { href: `/projects/${project.id}`, "data-link": "", class: "btn" }, "← Back to the project to analyse")));
  await refreshImages();
}

async function uploadAll(sessionId, files, queue, summary, ctx, refresh) {
  const totals = { stored: 0, duplicate: 0, rejected: 0, failed: 0 };
  const items = files.map((file) => {
    const bar = h("progress", { max: "1", value: "0", "aria-label": `upload progress of ${file.name}` });
    const result = h("td", { class: "result" }, "waiting");
    const row = h("tr", { class: "upload-row" }, h("td", { class: "name" }, file.name), h("td", { class: "num" }, bytes(file.size)), h("td", {}, bar), result);
    queue.append(row);
    return { file, bar, result, row };
  });
  const show = () => {
    summary.textContent = `This batch: ${totals.stored} stored, ${totals.duplicate} duplicate, ${totals.rejected + totals.failed} rejected` +
      ` — ${items.filter((i) => i.done).length} of ${plural(items.length, "file")} done`;
  };
  let next = 0;
  const worker = async () => {
    while (next < items.length && ctx.alive) {
      const item = items[next++];
      item.result.textContent = "uploading…";
      try {
        const res = await uploadFile(sessionId, item.file, (f) => { item.bar.value = f; });
        item.bar.value = 1;
        // A zip answers with one result per member; a plain image with one.
        clear(item.result, res.results.map((r) => resultLine(r, res.results.length > 1)));
        for (const r of res.results) if (r.status === "stored" && r.image_id != null) watchDetection(r.image_id, item.result);
        for (const r of res.results) totals[r.status]++;
        item.row.dataset.status = res.results.length === 1 ? res.results[0].status : "zip";
      } catch (e) {
        totals.failed++;
        clear(item.result, h("span", { class: "badge status-rejected" }, "failed"), " ", e.message);
        item.row.dataset.status = "failed";
      }
      item.done = true;
      show();
      if (items.filter((i) => i.done).length % 8 === 0) refresh();   // show detections as they come
    }
  };
  show();
  await Promise.all(Array.from({ length: PARALLEL_UPLOADS }, worker));
}

// Upload results learn their detection status when the image list refreshes.
const detectionCells = new Map();   // image id -> the upload row's result cell
function watchDetection(imageId, cell) {
  const badge = h("span", { class: "badge det-pending", dataset: { detection: imageId } }, DETECTION_WORDS.pending);
  cell.append(" ", badge);
  detectionCells.set(imageId, badge);
}
function showDetections(images) {
  for (const im of images) {
    const badge = detectionCells.get(im.id);
    if (!badge) continue;
    badge.className = `badge det-${detectionKind(im.detection)}`;
    badge.textContent = detectionWords(im.detection);
    if (im.detection.status !== "pending") {
      if (im.detection.reason) badge.after(h("span", { class: "muted" }, ` ${im.detection.reason}`));
      detectionCells.delete(im.id);
    }
  }
}

function resultLine(r, showName) {
  const elsewhere = (r.also_in || [])[0];
  // a rejected file: its kind in the words every table and the CLI use (r.phrase), then the detail
  const why = r.status === "rejected" ? failureText(r.phrase, r.reason) : r.reason || r.message;
  return h("div", { class: "result-line" }, h("span", { class: `badge status-${r.status}` }, r.status),
    showName ? ` ${r.name}` : null, r.status !== "stored" ? ` — ${why}` : null,
    elsewhere ? h("span", { class: "badge status-duplicate also-in" }, `also in session “${elsewhere.session}” as ${elsewhere.name}`) : null,
    elsewhere ? h("span", { class: "muted" }, " — the analysis uses one copy; choose which in the images table below") : null);
}

const DETECTION_WORDS = { pending: "finding corners…", found: "corners found" };

/** found | pending | not_found (no board) | rejected (a board, but unusable; or the file) — by the server's kind. */
export function detectionKind(d) {
  if (d.status !== "not_found") return d.status;
  return d.kind === "no_board" || !d.kind ? "not_found" : "rejected";
}

/** The detection's badge text: the server's phrase for a failure (core/failure_kinds.py). */
const detectionWords = (d) => DETECTION_WORDS[d.status] || d.phrase || "no board found";

function renderImages(box, images, err, cov, dups, refresh) {
  if (!images.length) { clear(box, notice("info", "No images yet.")); return; }
  const counts = { found: 0, not_found: 0, rejected: 0, pending: 0 };
  for (const im of images) counts[detectionKind(im.detection)]++;
  const distance = new Map((cov?.images || []).map((r) => [r.image_id, r.distance_m]));
  const sorted = [...images].sort((x, y) => x.name.localeCompare(y.name, undefined, { numeric: true }));
  clear(box,
    h("p", { id: "detection-summary", dataset: { pending: String(counts.pending) } }, `${plural(images.length, "image")}: `, [[counts.found, "corners found"], [counts.not_found, "no board found"],
      [counts.rejected, "not usable (see why below)"], [counts.pending, "finding corners"]].filter(([n]) => n).map(([n, w]) => `${n} ${w}`).join(", "), "."),
    h("table", { class: "list", id: "images-table" },
      h("thead", {}, h("tr", {}, ["", "Image", "Size", "Detection", "Corners", "Distance", "Use"].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, sorted.map((im) => imageRow(im, err, distance.get(im.id), dups[String(im.id)], refresh)))));
}

function imageRow(im, err, distanceM, copies, refresh) {
  const d = im.detection;
  const kind = detectionKind(d);
  const failed = kind === "not_found" || kind === "rejected";
  // a failed image cannot be used: its box is unticked and disabled, and says so
  const toggle = h("input", { type: "checkbox", checked: !im.excluded && !failed, disabled: failed, id: `use-${im.id}` });
  toggle.addEventListener("change", action(toggle, err, async () => {
    try { await api.setExcluded(im.id, !toggle.checked); } catch (e) { toggle.checked = !toggle.checked; throw e; }
    refresh();
  }));
  const remove = h("button", { type: "button", class: "btn small danger", id: `delete-image-${im.id}`, "aria-label": `Delete ${im.name}` }, "Delete");
  remove.addEventListener("click", action(remove, err, async () => {
    if (!(await confirmDialog(`Delete the image “${im.name}” from this session?`))) return;
    await api.deleteImage(im.id);
    refresh();   // the list, the counts and the coverage without it
  }));
  const mine = (copies || []).find((c) => c.image_id === im.id);
  const others = (copies || []).filter((c) => c.image_id !== im.id);
  let dupCell = null;
  if (others.length) {
    const use = h("button", { type: "button", class: "btn small", id: `use-this-copy-${im.id}` }, "Use this copy");
    use.addEventListener("click", action(use, err, async () => {
      await api.setExcluded(im.id, false);
      for (const c of others) if (!c.excluded) await api.setExcluded(c.image_id, true);
      refresh();
    }));
    dupCell = h("div", { class: "dup-note", dataset: { counts: String(!!mine?.counts) } },
      h("span", { class: "badge status-duplicate" }, "same photo"), ` also in session “${others[0].session}” as ${others[0].name}. `,
      mine?.counts ? h("span", { class: "strong" }, "This copy counts. ") : h("span", { class: "muted" }, "The other copy counts. "),
      mine?.counts ? null : use);
  }
  const thumb = d.status === "pending" ? h("span", { class: "thumb placeholder" }, "…")
    : h("a", { href: api.previewUrl(im.id, 0, true), target: "_blank", rel: "noopener", class: "thumb-link", "aria-label": `${im.name} with its corners, full size` },
      h("img", { class: "thumb", src: api.previewUrl(im.id, 160, true), alt: `${im.name}${d.status === "found" ? " with its detected corners" : ""}`, loading: "lazy", width: "160", height: String(Math.round(160 * im.height_px / Math.max(im.width_px, 1))) }));
  return h("tr", { dataset: { imageId: im.id, kind } },
    h("td", { class: "thumb-cell" }, thumb),
    h("td", { class: "name" }, h("a", { href: api.imageFileUrl(im.id), target: "_blank", rel: "noopener" }, im.name), dupCell),
    h("td", { class: "muted" }, `${im.width_px}×${im.height_px}, ${bytes(im.size_bytes)}`),
    h("td", {}, h("span", { class: `badge det-${kind}` }, detectionWords(d)), d.reason ? h("div", { class: "muted reason" }, d.reason) : null),
    h("td", { class: "num" }, d.status === "found" ? d.n_corners : "—"),
    h("td", { class: "num distance" }, distanceM != null ? `${distanceM.toFixed(2)} m` : "—"),
    h("td", {}, h("span", { class: "check" }, toggle, h("label", { for: toggle.id }, failed ? "not usable" : "use")), " ", remove));
}

function renderCoverage(box, session, cov, err, refresh) {
  if (!cov || !cov.images) { clear(box, h("p", { class: "muted" }, "No coverage yet.")); return; }
  const parts = [h("p", { class: "help", id: "distance-basis" }, cov.distance_basis.text)];
  const clusters = cov.clusters || [];
  if (clusters.length) {
    parts.push(h("div", { class: "notice info", id: "tag-suggestion" }, h("strong", {}, "Measured distances: "),
      h("ul", {}, clusters.map((c) => h("li", {}, `${c.text} (tag ${c.band_cm[0]}–${c.band_cm[1]} cm)`)))));
  }
  if (!session.range_cm && clusters.length) {
    const edges = h("input", { type: "text", id: "split-edges", placeholder: "e.g. 90, 120" });
    const split = h("button", { type: "button", class: "btn primary", id: "split-session" },
      clusters.length > 1 ? `Split into ${clusters.length} range sessions` : "Split into range sessions");
    split.addEventListener("click", action(split, err, async () => {
      const cm = edges.value.split(/[,;\s]+/).filter(Boolean).map(Number);
      if (cm.some((x) => !Number.isFinite(x) || x <= 0)) throw new Error("split at: give distances in cm separated by commas, e.g. 90, 120");
      if (!cm.length && clusters.length < 2) throw new Error("the distances have no gap to split at: give the distances to split at in cm, e.g. 90, 120");
      const answer = await api.splitSession(session.id, cm.length ? { edges_cm: cm } : {});
      const made = answer.sessions;
      // the images moved: list what stays here, then say where the others went (the list and the
      // coverage are redrawn, so the message goes above them, in the page's message box)
      await refresh();
      err.replaceChildren(notice("ok", `Created ${plural(made.length, "session")} from the distances (${answer.distance_basis?.text ?? "measured distances"}): `,
        made.map((s, i) => [i ? ", " : "", h("a", { href: `/sessions/${s.id}`, "data-link": "" }, `${s.label} (${plural(s.n_images, "image")})`)]),
        answer.kept ? `; ${plural(answer.kept, "image")} without a distance ${answer.kept === 1 ? "stays" : "stay"} here.` : "."));
      err.firstChild.id = "split-message";
    }));
    parts.push(h("div", { class: "form-row", id: "split-form" },
      field("Split at [cm] (empty: at the gaps)", edges, "An untagged session becomes one tagged session per distance band; images move, their corners are kept."),
      h("div", { class: "field end" }, split)));
  }
  const entry = { ...cov, session_id: session.id, label: session.label, range_cm: session.range_cm };
  parts.push(coverageCard(entry));
  clear(box, parts);
  drawCoverage(entry);
}
