// "/analyses/{id}/check[?session=ID]": Check a camera. Fresh photos of the board, uploaded as a
// session of the project, judged against this analysis' sensor model (core/health_check.py):
// the verdict first, then the held-out coverage under the model's R, the per-image chi2 and the
// intrinsics' drift.
import { ApiError, api } from "../api.js";
import { clear, field, h, notice, table } from "../dom.js";
import { fmt, sig } from "../format.js";
import { action, crumbs } from "./common.js";
import { verdictBlock } from "./analysis.js";

const RETRY_MS = 1000;   // while the session's photos are still being detected (the server says 409)

export async function checkView(root, [id], query, ctx) {
  const a = await api.analysis(id);
  const [project, sessions] = await Promise.all([api.project(a.project_id), api.sessions(a.project_id)]);
  if (!ctx.alive) return;
  root.append(crumbs([["Projects", "/"], [project.name, `/projects/${project.id}`], [`Analysis #${a.id}`, `/analyses/${a.id}`], ["Check a camera"]]),
    h("h1", {}, `Check a camera against analysis #${a.id}`),
    h("p", { class: "lead" }, "Upload fresh photos of the board as a session of this project (its session page takes them), then check them here against this analysis' model: do their corners fall where the stored camera puts them, as tightly as the stored R says, and have the intrinsics moved?"));
  if (a.state !== "succeeded") {
    root.append(notice("error", `Analysis #${a.id} has no result (${a.state}): a check needs its sensor model.`));
    return;
  }
  const err = h("div", { "aria-live": "polite" });
  const out = h("div", { id: "check-result" });
  const pick = h("select", { id: "check-session", name: "session" },
    sessions.map((s) => h("option", { value: String(s.id), selected: String(s.id) === query.get("session") }, `${s.label} (${s.n_images} photos)`)));
  const submit = h("button", { type: "submit", class: "btn primary", disabled: !sessions.length }, "Check");
  const form = h("form", { class: "form-row", "aria-label": "Check a camera" }, field("Photos of the session", pick), h("div", { class: "field end" }, submit));
  root.append(sessions.length ? form : notice("info", "This project has no session yet: create one with the fresh photos first."), err, out);
  const run = async () => {
    clear(out, h("p", { class: "muted", id: "check-waiting" }, "Checking …"));
    for (;;) {
      try {
        const doc = await api.check(a.id, pick.value);
        if (!ctx.alive) return;
        clear(out, ...checkResult(doc));
        history.replaceState({}, "", `/analyses/${a.id}/check?session=${pick.value}`);
        return;
      } catch (e) {
        if (!(e instanceof ApiError && e.status === 409 && /still being detected/.test(e.message)) || !ctx.alive) throw e;
        clear(out, h("p", { class: "muted", id: "check-waiting" }, e.message));
        await new Promise((r) => setTimeout(r, RETRY_MS));
      }
    }
  };
  form.addEventListener("submit", action(submit, err, run));
  if (query.get("session") && sessions.length) await action(submit, err, run)();
}

/** The check document as the page shows it: the verdict first. */
export function checkResult(doc) {
  const hOut = doc.held_out, d = doc.drift, im = hOut.images || {};
  const stat = (label, value, sub, id) => h("div", { class: "stat", id }, h("div", { class: "stat-label" }, label), h("div", { class: "stat-value" }, value), sub ? h("div", { class: "stat-sub" }, sub) : null);
  const drift = d.chi2 != null
    ? [h("h3", {}, "Have the intrinsics moved?"),
      h("p", {}, `χ² ${fmt(d.chi2, 1)} on ${d.dof} degrees of freedom (p = ${sig(d.p_value_chi2 ?? d.p_value, 2)}), from ${d.n_images} photos recalibrated on their own; z is the change over the combined std.`),
      d.focal_scale && d.focal_scale.z != null
        ? h("p", { id: "check-focal" }, `Focal length: ${fmt(100 * d.focal_scale.change, 2)}% ± ${fmt(100 * d.focal_scale.std, 2)}% (z ${fmt(d.focal_scale.z, 1)}; p = ${sig(d.p_value, 2)} with the χ² above). These photos show a focal change of ${fmt(100 * d.focal_scale.smallest_focal_change, 2)}% or more.`)
        : null,
      table(["Parameter", "Stored", "Fresh", "Change", "z"], Object.entries(d.parameters).map(([n, v]) => [h("span", { class: "mono" }, n),
        sig(v.stored, 6), sig(v.fresh, 6), sig(v.change, 3), h("span", { class: Math.abs(v.z ?? 0) > 3 ? "bad" : "" }, v.z == null ? "—" : fmt(v.z, 1))]),
      { class: "list", id: "check-drift-table" })]
    : [h("p", { class: "notice info", id: "check-drift-skipped" }, `The intrinsics' drift was not checked: ${d.skipped}.`)];
  return [
    verdictBlock(doc, "check-verdict"),
    h("div", { class: "stats" },
      stat("Coverage of R's 95% ellipse", fmt(hOut.coverage95, 3), `expected ${fmt(hOut.coverage95_expected, 3)}, band ${fmt(hOut.coverage95_band[0], 3)}–${fmt(hOut.coverage95_band[1], 3)}`, "check-coverage"),
      stat("Mean NIS", fmt(hOut.mean_nis, 2), `expected ${fmt(hOut.mean_nis_expected, 2)}`, "check-nis"),
      stat("Per image: χ² / dof", fmt(im.chi2_ratio, 2), "1 if R and the stored calibration's error explain it", "check-chi2"),
      stat("Smooth part: χ² / dof", fmt(im.smooth_chi2_ratio, 2), "errors correlated within an image", "check-smooth")),
    ...drift,
    h("h3", {}, "The photos"),
    table(["Photo", "Used", "χ² / dof", "p", "Why not"], doc.images.map((r) => [r.name, r.used ? "yes" : "no",
      r.dof ? fmt(r.chi2 / r.dof, 2) : "—", r.p_value == null ? "—" : sig(r.p_value, 2), r.used ? "" : r.reason || ""]),
    { class: "list", id: "check-images-table" }),
    doc.warnings.length ? h("div", { class: "notice warn" }, h("strong", {}, "Warnings"), h("ul", {}, doc.warnings.map((w) => h("li", {}, w)))) : null,
    doc.notes.length ? h("ul", { class: "notes-list" }, doc.notes.map((n) => h("li", { class: "muted" }, n))) : null,
  ];
}
