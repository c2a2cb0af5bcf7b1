// "/sessions/{id}": upload images (drag and drop, picker, zip) with per-file progress and
// result, and the session's images with their detection status and exclusion toggle.
import { api, uploadFile } from "../api.js";
import { clear, h, notice } from "../dom.js";
import { bytes, rangeCm } from "../format.js";
import { action, crumbs, section } from "./common.js";

const PARALLEL_UPLOADS = 3;
const ACCEPT = ".png,.jpg,.jpeg,.tif,.tiff,.bmp,.zip,image/png,image/jpeg,image/tiff,image/bmp,application/zip";

export async function sessionView(root, [id], _query, ctx) {
  const session = await api.session(id);
  const project = await api.project(session.project_id);
  if (!ctx.alive) return;
  const err = h("div", { "aria-live": "polite" });
  const imagesBox = h("div", { id: "images-box" });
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
    inFlight = api.images(id).then((images) => {
      if (!ctx.alive) return;
      renderImages(imagesBox, images, err);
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
    h("p", { class: "muted" }, "PNG, JPEG, TIFF or BMP photos of the board, or one zip of them. Each file is uploaded separately, so you see its progress and result."),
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
    section("Images", "Corners are found in the background right after upload. Excluded images stay out of the next analysis.",
      imagesBox),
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
      ` — ${items.filter((i) => i.done).length} of ${items.length} files done`;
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
    badge.className = `badge det-${im.detection.status}`;
    badge.textContent = DETECTION_WORDS[im.detection.status] || im.detection.status;
    if (im.detection.status !== "pending") {
      if (im.detection.reason) badge.after(h("span", { class: "muted" }, ` ${im.detection.reason}`));
      detectionCells.delete(im.id);
    }
  }
}

function resultLine(r, showName) {
  return h("div", { class: "result-line" }, h("span", { class: `badge status-${r.status}` }, r.status),
    showName ? ` ${r.name}` : null, r.status !== "stored" ? ` — ${r.reason || r.message}` : null);
}

const DETECTION_WORDS = { pending: "finding corners…", found: "corners found", not_found: "no board found" };

function renderImages(box, images, err) {
  if (!images.length) { clear(box, notice("info", "No images yet.")); return; }
  const counts = { found: 0, not_found: 0, pending: 0 };
  for (const im of images) counts[im.detection.status]++;
  clear(box,
    h("p", { id: "detection-summary" }, `${images.length} images: ${counts.found} with the board found, ${counts.not_found} without, ${counts.pending} pending.`),
    h("div", { class: "scroll" }, h("table", { class: "list", id: "images-table" },
      h("thead", {}, h("tr", {}, ["Image", "Size", "Detection", "Corners", "Use"].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, images.map((im) => imageRow(im, err))))));
}

function imageRow(im, err) {
  const d = im.detection;
  const toggle = h("input", { type: "checkbox", checked: !im.excluded, id: `use-${im.id}` });
  toggle.addEventListener("change", action(toggle, err, async () => {
    try { await api.setExcluded(im.id, !toggle.checked); } catch (e) { toggle.checked = !toggle.checked; throw e; }
  }));
  return h("tr", { dataset: { imageId: im.id } },
    h("td", {}, h("a", { href: api.imageFileUrl(im.id), target: "_blank", rel: "noopener" }, im.name)),
    h("td", { class: "muted" }, `${im.width_px}×${im.height_px}, ${bytes(im.size_bytes)}`),
    h("td", {}, h("span", { class: `badge det-${d.status}` }, DETECTION_WORDS[d.status] || d.status), d.reason ? h("span", { class: "muted" }, ` ${d.reason}`) : null),
    h("td", { class: "num" }, d.status === "found" ? d.n_corners : "—"),
    h("td", {}, h("span", { class: "check" }, toggle, h("label", { for: toggle.id }, "use"))));
}
