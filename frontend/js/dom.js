// DOM helpers. Every string child becomes a text node, so user text (labels, file
// names, notes, server messages) can never be parsed as HTML. Nothing here uses innerHTML.

const PROPS = new Set(["value", "checked", "disabled", "selected", "multiple", "hidden", "indeterminate"]);

/** h("a", {href: "/x", class: "btn", onclick: fn}, "text", child, [more]) -> Element */
export function h(tag, props, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(props || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (key === "class") el.className = value;
    else if (key === "dataset") Object.assign(el.dataset, value);
    else if (key.startsWith("on") && typeof value === "function") el.addEventListener(key.slice(2), value);
    else if (PROPS.has(key)) el[key] = value;
    else el.setAttribute(key, value === true ? "" : String(value));
  }
  append(el, children);
  return el;
}

export function append(el, children) {
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

/** Replace all children of el. */
export function clear(el, ...children) {
  el.replaceChildren();
  return append(el, children);
}

let nextId = 0;
/** A unique id for label/input pairs. */
export const uid = (prefix = "f") => `${prefix}-${++nextId}`;

/** A labelled form field: label above the control; returns the wrapper. */
export function field(labelText, control, help) {
  if (!control.id) control.id = uid();
  const parts = [h("label", { for: control.id }, labelText), control];
  if (help) {
    const helpId = uid("help");
    control.setAttribute("aria-describedby", helpId);
    parts.push(h("small", { id: helpId, class: "help" }, help));
  }
  return h("div", { class: "field" }, parts);
}

/** A table from column headers and rows of cells (strings, numbers or Nodes). */
export function table(headers, rows, props = {}) {
  return h("table", props,
    h("thead", {}, h("tr", {}, headers.map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, rows.map((r) => (r instanceof Node ? r : h("tr", {}, r.map((c) => h("td", {}, c)))))));
}

/** A message box; kind: "error" | "info" | "ok" | "warn". */
export function notice(kind, ...children) {
  return h("div", { class: `notice ${kind}`, role: kind === "error" ? "alert" : "status" }, children);
}

/** A modal confirmation (native <dialog>: Escape cancels, focus is trapped). Resolves true/false. */
export function confirmDialog(message, confirmLabel = "Delete") {
  return new Promise((resolve) => {
    const dlg = h("dialog", { class: "confirm", "aria-label": "Confirm" },
      h("p", {}, message),
      h("div", { class: "row" },
        h("button", { type: "button", class: "btn danger", value: "yes", onclick: () => dlg.close("yes") }, confirmLabel),
        h("button", { type: "button", class: "btn", onclick: () => dlg.close("no") }, "Cancel")));
    dlg.addEventListener("close", () => { dlg.remove(); resolve(dlg.returnValue === "yes"); });
    document.body.append(dlg);
    dlg.showModal();
    dlg.querySelector("button:last-child").focus();   // the safe choice has the focus
  });
}
