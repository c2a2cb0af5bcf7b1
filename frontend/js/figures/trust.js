// "Can I trust this R?": cross-validation coverage per group, the systematic share per image,
// the projection-uncertainty map, and the smooth per-image field over an image. Pure builders of
// what the analysis computed (core/validation.py, systematic.py, projection_uncertainty.py):
// they draw the stored numbers, never recompute them.
import { plural } from "../format.js";
import { axis, baseLayout, colorFor, txt } from "./common.js";
import { imageArrows } from "./images.js";

export const COVERAGE_TARGET = 0.95;
// where a right R lands on Gaussian truth (docs/trust.md: every group within 0.93-0.97); results
// since the expected coverage was stored carry their own expected value and band
export const COVERAGE_BAND = [0.93, 0.97];

/** The verdict a result or a check carries: {level, reasons, nextStep}, or null for older results. */
export function verdictOf(doc) {
  const t = doc?.sensor_model?.trust || doc?.trust || (doc?.verdict ? doc : null);
  if (!t || !t.verdict) return null;
  return { level: t.verdict, reasons: t.reasons || [], nextStep: t.next_step || "", warnings: t.warnings || [], notes: t.notes || [] };
}

/** How the σ(range) form was decided, in words: "chosen by QAIC" or "forced (…); QAIC prefers …". */
export function formChoice(rm) {
  const fit = rm?.fit || {};
  if (fit.forced) return `forced${fit.preferred_form && fit.preferred_form !== rm.form ? `; QAIC prefers ${fit.preferred_form}` : ""}`;
  return fit.form_choice === "QAIC" ? "chosen by QAIC" : "chosen";
}

const SOURCE_WORDS = { tag: "session groups", measured: "measured-range groups" };
const SOURCE_COLORS = { tag: "#2563eb", measured: "#9ca3af" };

/** The trust keys of a result, or null for each one it lacks (results from before they existed). */
export function trustParts(res) {
  const sm = res?.sensor_model || {};
  const validation = res?.validation || sm.validation || null;
  const cv = validation && Array.isArray(validation.groups) ? validation : null;
  const pu = res?.projection_uncertainty;
  const map = pu && Array.isArray(pu.sigma_px) && pu.sigma_px.length && pu.u_px?.length && pu.v_px?.length ? pu : null;
  const systematic = res?.systematic && typeof res.systematic.fraction === "number" ? res.systematic : null;
  return { validation: cv, validationSkipped: validation && !cv ? validation.skipped || "not run" : null,
    systematic, uncertainty: map, uncertaintySummary: pu || sm.projection_uncertainty || null };
}

/** A category per group: its label, with the source added where two sources share a label. */
function groupCategories(groups) {
  const count = new Map();
  for (const g of groups) count.set(g.label, (count.get(g.label) || 0) + 1);
  return groups.map((g) => txt(count.get(g.label) > 1 ? `${g.label} (${g.source})` : g.label));
}

/** Held-out coverage of the 95% ellipse per group (one bar each), the 0.95 target and its 0.93-0.97 band. */
export function coverageBars(validation, { fitSource = null } = {}) {
  const groups = validation.groups || [];
  const cats = groupCategories(groups);
  const sources = [...new Set(groups.map((g) => g.source))];
  const data = sources.map((src) => {
    const idx = groups.map((g, i) => (g.source === src ? i : -1)).filter((i) => i >= 0);
    return {
      type: "bar", name: `${SOURCE_WORDS[src] || txt(src)}${src === fitSource ? " (R fitted to these)" : ""}`,
      x: idx.map((i) => cats[i]), y: idx.map((i) => groups[i].coverage95),
      customdata: idx.map((i) => [groups[i].n, groups[i].mean_nis]),
      marker: { color: SOURCE_COLORS[src] || "#6b7280", line: { width: 0 } },
      hovertemplate: "%{x}<br>coverage %{y:.3f}<br>%{customdata[0]} held-out corners, mean NIS %{customdata[1]:.2f}<extra></extra>",
    };
  });
  const values = groups.map((g) => g.coverage95).filter((v) => typeof v === "number");
  const lo = Math.min(0.85, ...values.map((v) => v - 0.03));
  const own = Array.isArray(validation.coverage95_band) && typeof validation.coverage95_expected === "number";
  const [b0, b1] = own ? validation.coverage95_band.map((x) => Number(x.toFixed(3))) : COVERAGE_BAND;
  const target = own ? Number(validation.coverage95_expected.toFixed(4)) : COVERAGE_TARGET;
  return {
    data,
    layout: withTopLegend(baseLayout("coverage", `Held-out coverage, 95% ellipse (all ${fmtN(validation.coverage95)})`, {
      barmode: "group",
      bargap: 0.25,
      xaxis: axis("", { type: "category", categoryorder: "array", categoryarray: cats, tickangle: cats.length > 6 ? -40 : 0, automargin: true }),
      yaxis: axis("coverage", { range: [Math.max(0, lo), 1.0], tickformat: ".2f" }),
      shapes: [
        { type: "rect", xref: "paper", x0: 0, x1: 1, y0: b0, y1: b1, fillcolor: "rgba(16,185,129,0.13)", line: { width: 0 }, layer: "below" },
        { type: "line", xref: "paper", x0: 0, x1: 1, y0: target, y1: target, line: { color: "#047857", width: 2, dash: "dash" } },
      ],
      annotations: [{ xref: "paper", x: 1, y: Math.min(b1, 1), xanchor: "right", yanchor: "bottom", showarrow: false,
        text: `${own ? "expected" : "target"} ${target.toFixed(3)} (band ${b0.toFixed(3)}–${b1.toFixed(3)})`, font: { size: 11, color: "#047857" }, bgcolor: "rgba(255,255,255,0.8)" }],
      margin: { l: 56, r: 16, t: 64, b: 40 },
    })),
  };
}

/** Title at the very top and the legend under it, so a legend that wraps on a phone never covers the title. */
function withTopLegend(layout) {
  layout.title = { ...layout.title, y: 0.985, yanchor: "top" };
  layout.legend = { orientation: "h", x: 0, y: 1.0, yanchor: "bottom", xanchor: "left" };
  layout.margin = { ...layout.margin, t: 84 };
  return layout;
}

/** Rows of the intrinsics check: the std told, the per-corner and image-clustered ones, the spread over
 * the folds and its ratio to the std told (about 1 when the std holds). Older results: the reported std. */
export function intrinsicsSpreadRows(validation, precision = null) {
  return Object.entries(validation?.intrinsics || {}).map(([name, v]) => {
    const p = precision?.[name] || {};
    const told = typeof p.std === "number" ? p.std : v.reported_std;
    return {
      name, reported_std: told, per_corner_std: p.std_per_corner ?? v.reported_std, clustered_std: p.std_image_clustered ?? null,
      fold_spread: v.fold_spread, ratio: told > 0 && typeof v.fold_spread === "number" ? v.fold_spread / told : null,
    };
  });
}

/** Per used image: the share of its residual variance that is a smooth field, with the warning threshold. */
export function systematicBars(images, systematic, { clickable = false } = {}) {
  const rows = images.filter((r) => r.used && typeof r.systematic_fraction === "number");
  const sessions = [...new Set(rows.map((r) => r.session))];
  const color = colorFor(sessions);
  const t = systematic?.threshold ?? 0.3;
  const data = sessions.map((s) => {
    const mine = rows.filter((r) => r.session === s);
    return {
      type: "bar", name: txt(s),
      x: mine.map((r) => txt(r.name)), y: mine.map((r) => r.systematic_fraction),
      customdata: mine.map((r) => [r.image_id, r.name, ...(r.random_sigma_px || [null, null])]),
      marker: { color: color(s), line: { color: mine.map((r) => (r.systematic_fraction > t ? "#dc2626" : color(s))),
        width: mine.map((r) => (r.systematic_fraction > t ? 2 : 0)) } },
      hovertemplate: "%{x}<br>systematic share %{y:.3f}<br>random-only σ %{customdata[2]:.3f} / %{customdata[3]:.3f} px (u / v)<extra>%{fullData.name}</extra>",
    };
  });
  const values = rows.map((r) => r.systematic_fraction);
  const above = values.filter((v) => v > t).length;
  return {
    data,
    layout: withTopLegend(baseLayout("systematic", `Systematic share per image${clickable ? " (click a bar)" : ""}`, {
      barmode: "overlay",
      bargap: 0.15,
      xaxis: axis("", { type: "category", categoryorder: "array", categoryarray: rows.map((r) => txt(r.name)),
        showticklabels: rows.length <= 40, tickangle: -60, automargin: rows.length <= 40 }),
      yaxis: axis("systematic share", { range: [Math.min(-0.1, ...values) - 0.02, Math.max(t + 0.1, ...values) + 0.02], zeroline: true, zerolinecolor: "#9ca3af" }),
      shapes: [
        { type: "line", name: "threshold", xref: "paper", x0: 0, x1: 1, y0: t, y1: t, line: { color: "#dc2626", width: 2, dash: "dash" } },
      ],
      annotations: [
        { xref: "paper", x: 0, y: t, xanchor: "left", yanchor: "bottom", showarrow: false, font: { size: 11, color: "#b91c1c" },
          bgcolor: "rgba(255,255,255,0.8)", text: `warning above ${t}: ${above} of ${plural(rows.length, "image")}` },
      ],
      margin: { l: 60, r: 16, t: 64, b: 40 },
    })),
  };
}

/** Whether the projection-uncertainty map differs between the fitted ranges (older results held the
 * point in the camera frame: the same map at every range). */
export const uncertaintyVaries = (pu) => pu.sigma_px.some((m) => JSON.stringify(m) !== JSON.stringify(pu.sigma_px[0]));

/** The maps a result has: one per fitted range, then infinity when it was computed. */
export function uncertaintyMaps(pu) {
  const maps = pu.sigma_px.map((z, i) => ({ z, label: `${(pu.range_m?.[i] ?? NaN).toFixed(2)} m`, range_m: pu.range_m?.[i] }));
  if (Array.isArray(pu.sigma_at_infinity_px)) maps.push({ z: pu.sigma_at_infinity_px, label: "infinity", range_m: Infinity });
  return maps;
}

/** The 1-sigma projection error over the imager (16 x 12 cells) at one of the fitted ranges (or, after
 * them, at infinity), in px: mrcal's definition, the point fixed in the calibration's reference frame. */
export function projectionUncertaintyMap(pu, { rangeIndex = 0, imageSizePx = null } = {}) {
  const maps = uncertaintyMaps(pu);
  const i = Math.min(Math.max(0, rangeIndex), maps.length - 1);
  const z = maps[i].z;
  const du = pu.u_px.length > 1 ? pu.u_px[1] - pu.u_px[0] : 1;
  const dv = pu.v_px.length > 1 ? pu.v_px[1] - pu.v_px[0] : 1;
  const [w, h] = imageSizePx || [pu.u_px[pu.u_px.length - 1] + du / 2, pu.v_px[pu.v_px.length - 1] + dv / 2];
  const r = maps[i].range_m === Infinity ? "infinity" : uncertaintyVaries(pu) || pu.sigma_at_infinity_px ? maps[i].range_m : null;
  const flat = z.flat().filter((x) => typeof x === "number");
  const span = flat.length ? `colours span ${Math.min(...flat).toFixed(3)}–${Math.max(...flat).toFixed(3)} px` : "";
  return {
    data: [{
      type: "heatmap", x: pu.u_px, y: pu.v_px, z, colorscale: "YlOrRd", reversescale: true,   // dark red: least known
      colorbar: { title: { text: "σ [px]", side: "right" }, thickness: 14 },
      hovertemplate: "u≈%{x:.0f}, v≈%{y:.0f} px<br>1σ projection error %{z:.3f} px<extra></extra>",
      xgap: 1, ygap: 1,
    }],
    layout: baseLayout("projection-uncertainty", `1σ projection error${typeof r === "number" ? ` at ${r.toFixed(2)} m` : r ? ` at ${r}` : ""}<br><span style="font-size:11px">${pu.method ? "intrinsics and board poses (mrcal's definition)" : "from the intrinsics"}, worst direction${span ? `; ${span}` : ""}</span>`, {
      xaxis: axis("u [px]", { range: [-0.5, w - 0.5], constrain: "domain", showgrid: false }),
      yaxis: axis("v [px]", { range: [h - 0.5, -0.5], scaleanchor: "x", scaleratio: 1, constrain: "domain", showgrid: false }),
      margin: { l: 56, r: 12, t: 56, b: 44 },
    }),
  };
}

const FIELD_COLOR = "#ff3ec8";

export const FIELD_LAYERS = { residual: "residual", field: "smooth field" };

/** Whether an image's residuals came with the fitted smooth field (results since it was stored). */
export const hasSmoothField = (res) => Array.isArray(res?.field_du_px) && res.field_du_px.length === (res.du_px || []).length;

/** imageArrows with the layer chosen: the residuals, or the smooth field fitted to them (same scale). */
export function imageArrowLayer(res, { layer = "residual", scale = 50, imageUrl = null } = {}) {
  if (layer !== "field" || !hasSmoothField(res)) return imageArrows(res, { scale, imageUrl });
  const fig = imageArrows({ ...res, du_px: res.field_du_px, dv_px: res.field_dv_px }, { scale, imageUrl });
  fig.data[0].name = `smooth field × ${scale}`;
  fig.data[0].line = { color: FIELD_COLOR, width: 2.5 };
  fig.canvas[0].color = FIELD_COLOR;
  fig.canvas[0].width = 2.5;
  fig.data[1].hovertemplate = fig.data[1].hovertemplate.replace("residual (", "smooth field (");
  fig.layout.title.text = `Smooth field on ${txt(res.image.name)} (arrows × ${scale})`;
  fig.layout.uirevision = `arrows-${res.image.image_id ?? res.image.name}`;
  return fig;
}

const fmtN = (x) => (typeof x === "number" ? x.toFixed(3) : "—");
