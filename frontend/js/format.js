// Pure formatting and plain-language hints (no DOM), shared by views and figures.

export function fmt(x, digits = 3) {
  if (x === null || x === undefined || Number.isNaN(x)) return "—";
  if (typeof x !== "number") return String(x);
  // small values in exponent form, except at 0 digits (whole percents): there 0.4 is just "0"
  if (x !== 0 && (Math.abs(x) >= 1e5 || (digits > 0 && Math.abs(x) < 10 ** -digits))) return x.toExponential(Math.max(digits - 1, 0));
  return x.toFixed(digits);
}

/** Significant digits, for p-values and test statistics. */
export function sig(x, digits = 3) {
  if (x === null || x === undefined || Number.isNaN(x)) return "—";
  if (typeof x !== "number") return String(x);
  if (x === 0) return "0";
  if (Math.abs(x) < 1e-4 || Math.abs(x) >= 1e6) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

export function rangeCm(range) {
  if (!range) return "untagged";
  return span(+range[0].toFixed(1), +range[1].toFixed(1), " cm");
}

/** "no board found: no chessboard of 9x6 ..." — the server's phrase for a kind of failure
 *  (core/failure_kinds.py, the same in every table and the CLI), then its detail. */
export const failureText = (phrase, reason) => (phrase && reason && !reason.toLowerCase().startsWith(phrase) ? `${phrase}: ${reason}` : reason || phrase || "");

/** Why an analysis left an image out, in those words. */
export const whyNotUsed = (row) => (row.excluded ? "excluded by you" : failureText(row.phrase, row.reason) || "not used");

/** "1 image", "2 images" (nouns with a plain -s plural). */
export const plural = (n, noun) => `${n} ${noun}${n === 1 ? "" : "s"}`;

/** "63–71 cm", or "63 cm" when both ends print the same: a range is printed once when equal. */
export function span(lo, hi, unit = "") {
  const a = String(lo), b = String(hi);
  return a === b ? `${a}${unit}` : `${a}–${b}${unit}`;
}

export function when(utc) {
  if (!utc) return "—";
  const d = new Date(utc);
  return Number.isNaN(d.getTime()) ? utc : d.toLocaleString();
}

export function bytes(n) {
  if (n < 1024) return `${n} B`;
  if (n < 1024 ** 2) return `${(n / 1024).toFixed(0)} kB`;
  return `${(n / 1024 ** 2).toFixed(1)} MB`;
}

export const STATE_WORDS = {
  queued: "queued", running: "running", succeeded: "finished", failed: "failed",
  interrupted: "interrupted (server stopped)", cancelled: "cancelled",
};
export const TERMINAL = new Set(["succeeded", "failed", "interrupted", "cancelled"]);

// --- hints -------------------------------------------------------------------------

/** Good corners on VGA (diagonal 800 px) reach ~0.1-0.2 px; scale that by the image diagonal. */
export function goodSigmaRange(imageSizePx) {
  const [w, h] = imageSizePx || [640, 480];
  const scale = Math.hypot(w, h) / 800;
  return [0.1 * scale, 0.2 * scale];
}

/** {level: "good"|"fair"|"high", text} for a sigma or RMS in px at this resolution. */
/** How good sigmaPx is for this resolution, with capture advice; `rendered` (the demo's drawn noise): no advice. */
export function judgeSigma(sigmaPx, imageSizePx, { rendered = false } = {}) {
  const [lo, hi] = goodSigmaRange(imageSizePx);
  if (rendered) {
    const [w, h] = imageSizePx || [640, 480];
    const level = sigmaPx <= hi ? "good" : sigmaPx <= 2.5 * hi ? "fair" : "high";
    return { level: level === "good" ? "good" : "fair", text: `${fmt(sigmaPx)} px (good real photos reach about ${lo.toFixed(2)}–${hi.toFixed(2)} px at ${w}×${h}). These images are rendered with noise drawn on purpose, so focus, blur and lighting advice does not apply.` };
  }
  const [w, h] = imageSizePx || [640, 480];
  const ref = `good corners reach about ${lo.toFixed(2)}–${hi.toFixed(2)} px at ${w}×${h} (0.1–0.2 px on VGA, scaled by the image diagonal)`;
  if (sigmaPx <= hi) return { level: "good", text: `${fmt(sigmaPx)} px is good: ${ref}.` };
  if (sigmaPx <= 2.5 * hi) return { level: "fair", text: `${fmt(sigmaPx)} px is usable but above the best case: ${ref}. Sharper focus, less motion blur, more light or a flatter board can bring it down.` };
  return { level: "high", text: `${fmt(sigmaPx)} px is high: ${ref}. Check focus and motion blur, board flatness and printing, and look for images with large errors below (exclude them and re-run).` };
}

export function sigmaMeaning(sigmaPx) {
  return `σ = ${fmt(sigmaPx)} px: a detected corner typically lies within ±${fmt(sigmaPx)} px of where the calibrated camera predicts it (about 68% of corners), and within ±${fmt(2 * sigmaPx)} px for 95%. A SLAM filter uses σ² as the measurement noise R of each image point.`;
}

/** Why normality was rejected, in words, from the tests' own summary plus context. */
export function normalityHint(axisTests, poolingKurtosis) {
  if (!axisTests) return "";
  const parts = [];
  if (axisTests.summary) parts.push(capitalize(axisTests.summary) + ".");
  if (axisTests.n_rejected > 0) {
    const k = axisTests.excess_kurtosis;
    if (k !== undefined && k > 0.3) parts.push("Heavy tails mean more large errors than a Gaussian predicts: usually a few blurred, low-contrast or edge corners, or images with a worse pose.");
    else if (Math.abs(axisTests.skew ?? 0) > 0.3) parts.push("The errors are skewed: one side has more large errors, which hints at a systematic effect (distortion the model misses, lighting gradients).");
    if (poolingKurtosis !== undefined && poolingKurtosis > 0.2) parts.push(`Pooling corners with different σ (near and far) alone adds excess kurtosis ≈ ${fmt(poolingKurtosis, 2)}, so some tail weight is expected.`);
    if ((axisTests.n ?? 0) > 2000) parts.push("With this many corners the tests detect even tiny departures; the Gaussian can still be an adequate R for a filter.");
  }
  return parts.join(" ");
}

const capitalize = (s) => (s ? s[0].toUpperCase() + s.slice(1) : s);
