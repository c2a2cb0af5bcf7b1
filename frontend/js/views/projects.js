// "/": the projects: list, create, rename, delete.
import { api } from "../api.js";
import { clear, confirmDialog, field, h, notice } from "../dom.js";
import { plural, when } from "../format.js";
import { action, section, stateBadge } from "./common.js";

export async function projectsView(root, _params, _query, ctx) {
  const err = h("div", { "aria-live": "polite" });
  const listBox = h("div", {});
  root.append(h("h1", {}, "Projects"),
    h("p", { class: "lead" }, "A project is one camera. Add sessions of checkerboard photos shot at known distances, analyse them, and download a calibrated camera with its pixel-noise model R(range)."),
    err, createForm(ctx, err), section("Your projects", null, listBox));
  await refresh(listBox, err, ctx);
}

function createForm(ctx, err) {
  const name = h("input", { type: "text", name: "name", required: true, maxlength: 200, placeholder: "e.g. Lab camera, March" });
  const notes = h("input", { type: "text", name: "notes", maxlength: 10000, placeholder: "optional" });
  const submit = h("button", { type: "submit", class: "btn primary" }, "Create project");
  const form = h("form", { class: "card form-row", "aria-label": "New project" },
    h("h2", {}, "New project"), field("Name", name), field("Notes", notes), h("div", { class: "field end" }, submit));
  form.addEventListener("submit", action(submit, err, async () => {
    const p = await api.createProject(name.value, notes.value);
    ctx.navigate(`/projects/${p.id}`);
  }));
  return form;
}

async function refresh(box, err, ctx) {
  const projects = await api.projects();
  if (!ctx.alive) return;
  if (!projects.length) {
    const { demo_creating: creating } = await api.health().catch(() => ({}));
    if (!ctx.alive) return;
    clear(box, notice("info", creating
      ? "The demo project is being created: its photos are rendered on this first start (about a minute). It appears here by itself."
      : "No projects yet. Create one above."));
    if (creating) setTimeout(() => { if (ctx.alive) refresh(box, err, ctx).catch(() => {}); }, 3000);
    return;
  }
  const rows = projects.map((p) => projectRow(p, box, err, ctx));
  clear(box, h("table", { class: "list", id: "projects-table" },
    h("thead", {}, h("tr", {}, ["Name", "Notes", "Sessions", "Images", "Latest analysis", "Updated", ""].map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, rows)));
}

function projectRow(p, box, err, ctx) {
  const nameCell = h("td", {}, h("a", { href: `/projects/${p.id}`, "data-link": "", class: "strong" }, p.name));
  const latest = p.latest_analysis
    ? h("a", { href: `/analyses/${p.latest_analysis.id}`, "data-link": "" }, `#${p.latest_analysis.id} `, stateBadge(p.latest_analysis.state))
    : h("span", { class: "muted" }, "none");
  const renameBtn = h("button", { type: "button", class: "btn small" }, "Rename");
  const deleteBtn = h("button", { type: "button", class: "btn small danger" }, "Delete");
  renameBtn.addEventListener("click", () => {
    const input = h("input", { type: "text", value: p.name, maxlength: 200, "aria-label": `New name for ${p.name}`, required: true });
    const save = h("button", { type: "submit", class: "btn small primary" }, "Save");
    const cancel = h("button", { type: "button", class: "btn small", onclick: () => refresh(box, err, ctx) }, "Cancel");
    const form = h("form", { class: "inline" }, input, save, cancel);
    form.addEventListener("submit", action(save, err, async () => {
      await api.updateProject(p.id, { name: input.value });
      await refresh(box, err, ctx);
    }));
    clear(nameCell, form);
    input.focus();
    input.select();
  });
  deleteBtn.addEventListener("click", action(deleteBtn, err, async () => {
    const ok = await confirmDialog(`Delete the project “${p.name}” with its ${plural(p.n_sessions, "session")}, ${plural(p.n_images, "image")} and all analyses? This cannot be undone.`);
    if (!ok) return;
    await api.deleteProject(p.id);
    await refresh(box, err, ctx);
  }));
  // the notes are clamped to two lines inside their cell: a clamped td is no longer a table cell
  return h("tr", { dataset: { projectId: p.id } }, nameCell,
    h("td", { class: "notes" }, h("div", { class: "clamp", title: p.notes || "" }, p.notes)), h("td", { class: "num" }, p.n_sessions), h("td", { class: "num" }, p.n_images),
    h("td", {}, latest), h("td", { class: "muted" }, when(p.updated_utc)), h("td", { class: "actions" }, renameBtn, deleteBtn));
}
