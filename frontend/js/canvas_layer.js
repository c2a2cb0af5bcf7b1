// Marks (points, line segments) drawn on a 2D canvas under a Plotly plot's SVG, in the data
// coordinates of its x and y axes. Why: tens of thousands of points are too many for SVG, and
// WebGL (scattergl) runs in software in most headless, remote and VM browsers: there 30k points
// took 0.3-0.5 s and every gap-separated arrow was its own draw call. A 2D canvas draws 30k
// arrows and 30k points in a few tens of milliseconds.
//
// A figure lists them as `canvas: [mark, ...]`, each mark one of
//   { kind: "points",   x, y, size, color, opacity?, legend? }            size: diameter in px
//   { kind: "segments", x0, y0, x1, y1, width, color, opacity?, legend?, head? }
// `head`: an arrowhead of that length in px at each (x1, y1). `legend` is the index of a
// data-less trace that stands for the mark in Plotly's legend: when that trace is hidden (legend
// click), the mark is not drawn. Axes must be linear. The canvas lies under the plot's SVG, or
// with the figure's `canvasAbove` over its plot layer (over a layout image, under the legend
// and hover labels).

/** The plot area of a drawn Plotly element and a data -> pixel map for each axis. */
function frame(el, ranges = {}) {
  const fl = el._fullLayout;
  if (!fl || !fl.xaxis || !fl.yaxis) return null;
  const [xa, ya] = [fl.xaxis, fl.yaxis];
  const [x0, x1] = (ranges.x || xa.range).map(Number);
  const [y0, y1] = (ranges.y || ya.range).map(Number);
  return {
    width: fl.width, height: fl.height,
    box: [xa._offset, ya._offset, xa._length, ya._length],
    px: (v) => xa._offset + ((v - x0) / (x1 - x0)) * xa._length,
    py: (v) => ya._offset + (1 - (v - y0) / (y1 - y0)) * ya._length,
  };
}

/** Draws every visible mark with `ctx` (already scaled to CSS pixels); returns how many were drawn. */
export function drawMarks(ctx, f, marks, hidden = () => false) {
  const [bx, by, bw, bh] = f.box;
  ctx.save();
  ctx.beginPath();
  ctx.rect(bx, by, bw, bh);
  ctx.clip();
  let n = 0;
  for (const m of marks) {
    if (m.legend != null && hidden(m.legend)) continue;
    ctx.globalAlpha = m.opacity ?? 1;
    if (m.kind === "segments") {
      ctx.strokeStyle = m.color;
      ctx.lineWidth = m.width ?? 1;
      ctx.beginPath();
      for (let i = 0; i < m.x0.length; i++) {
        ctx.moveTo(f.px(m.x0[i]), f.py(m.y0[i]));
        ctx.lineTo(f.px(m.x1[i]), f.py(m.y1[i]));
      }
      ctx.stroke();
      if (m.head) arrowheads(ctx, f, m);
      n += m.x0.length;
    } else {
      // squares: at 2-3 px they look like dots, and fillRect is far cheaper than arcs
      if (!blitPoints(ctx, f, m)) {
        ctx.fillStyle = m.color;
        const s = m.size ?? 3, r = s / 2;
        for (let i = 0; i < m.x.length; i++) ctx.fillRect(f.px(m.x[i]) - r, f.py(m.y[i]) - r, s, s);
      }
      n += m.x.length;
    }
  }
  ctx.restore();
  return n;
}

/** A filled arrowhead of m.head px at each segment's end, pointing along the segment. */
function arrowheads(ctx, f, m) {
  const len = m.head, half = len * 0.45;
  ctx.fillStyle = m.color;
  ctx.beginPath();
  for (let i = 0; i < m.x0.length; i++) {
    const ex = f.px(m.x1[i]), ey = f.py(m.y1[i]);
    const dx = ex - f.px(m.x0[i]), dy = ey - f.py(m.y0[i]), d = Math.sqrt(dx * dx + dy * dy);
    if (!(d > 0)) continue;
    const ux = dx / d, uy = dy / d, bx = ex - ux * len, by = ey - uy * len;
    ctx.moveTo(ex, ey);
    ctx.lineTo(bx - uy * half, by + ux * half);
    ctx.lineTo(bx + uy * half, by - ux * half);
    ctx.closePath();
  }
  ctx.fill();
}

const HEX = /^#([0-9a-f]{6})$/i;

/**
 * A points mark written straight into the pixels of the plot area, then drawn over the canvas at
 * once: 30k fillRect calls took ~25 ms, this ~3 ms, on every draw, zoom and pan. Squares of the
 * mark's size in device pixels (snapped to whole pixels), blended among themselves as the canvas
 * blends (source-over, one colour), clipped to the plot area. False when it cannot be done (a
 * colour other than #rrggbb, a rotated or skewed transform, no OffscreenCanvas): fillRect then.
 */
function blitPoints(ctx, f, m) {
  const hex = HEX.exec(m.color || "");
  const t = typeof ctx.getTransform === "function" ? ctx.getTransform() : null;   // CSS px -> device px
  if (!hex || !t || t.b || t.c || typeof OffscreenCanvas !== "function") return false;
  const [bx, by, bw, bh] = f.box;
  const ox = Math.max(0, Math.floor(bx * t.a + t.e)), oy = Math.max(0, Math.floor(by * t.d + t.f));
  const w = Math.min(ctx.canvas.width, Math.ceil((bx + bw) * t.a + t.e)) - ox;
  const h = Math.min(ctx.canvas.height, Math.ceil((by + bh) * t.d + t.f)) - oy;
  if (w <= 0 || h <= 0) return true;
  const size = m.size ?? 3, r = size / 2, side = Math.max(1, Math.round(size * t.a));
  const a = Math.round(255 * Math.min(1, Math.max(0, m.opacity ?? 1)));
  const alpha = new Uint8Array(w * h);
  const xs = m.x, ys = m.y;
  for (let i = 0; i < xs.length; i++) {
    const X = Math.round((f.px(xs[i]) - r) * t.a + t.e) - ox, Y = Math.round((f.py(ys[i]) - r) * t.d + t.f) - oy;
    if (!(X > -side && X < w && Y > -side && Y < h)) continue;   // outside, or not a number
    const x0 = Math.max(X, 0), x1 = Math.min(X + side, w), y1 = Math.min(Y + side, h);
    for (let y = Math.max(Y, 0); y < y1; y++) {
      for (let o = y * w + x0, end = y * w + x1; o < end; o++) alpha[o] += a - Math.round((alpha[o] * a) / 255);
    }
  }
  const rgb = parseInt(hex[1], 16);
  const colour = ((rgb & 255) << 16) | (rgb & 0xff00) | (rgb >> 16);   // RGBA bytes, little-endian
  const img = new ImageData(w, h);
  const px = new Uint32Array(img.data.buffer);
  for (let o = 0; o < alpha.length; o++) if (alpha[o]) px[o] = ((alpha[o] << 24) | colour) >>> 0;
  const layer = new OffscreenCanvas(w, h);
  layer.getContext("2d").putImageData(img, 0, 0);
  ctx.save();
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.globalAlpha = 1;
  ctx.drawImage(layer, ox, oy);
  ctx.restore();
  return true;
}

const isHidden = (el) => (i) => (el.data?.[i]?.visible === "legendonly");

/** (Re)draws el._canvasMarks on the element's own canvas, below Plotly's SVG layers. */
export function drawCanvasLayer(el, ranges) {
  const marks = el._canvasMarks;
  const container = el.querySelector(".svg-container");
  const f = frame(el, ranges);
  let canvas = container?.querySelector("canvas.marks-layer");
  if (!marks || !container || !f) {
    canvas?.remove();
    delete el.dataset.marks;
    return;
  }
  if (!canvas) {
    canvas = document.createElement("canvas");
    canvas.className = "marks-layer";
    canvas.setAttribute("aria-hidden", "true");
    canvas.style.cssText = "position:absolute;left:0;top:0;pointer-events:none";
    // under the SVG (axes, legend, hover on top), or right after its plot layer (the first SVG)
    if (el._canvasAbove) container.querySelector(".main-svg")?.after(canvas);
    else container.prepend(canvas);
  }
  const dpr = window.devicePixelRatio || 1;
  const [w, h] = [Math.round(f.width * dpr), Math.round(f.height * dpr)];
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w;
    canvas.height = h;
    canvas.style.width = `${f.width}px`;
    canvas.style.height = `${f.height}px`;
  }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, f.width, f.height);
  el.dataset.marks = String(drawMarks(ctx, f, marks, isHidden(el)));
}

/** The ranges a pan in progress has reached (plotly_relayouting), for a live redraw. */
export function rangesOf(ev) {
  const pick = (ax) => (ev[`${ax}.range[0]`] !== undefined ? [ev[`${ax}.range[0]`], ev[`${ax}.range[1]`]] : ev[`${ax}.range`]);
  return { x: pick("xaxis"), y: pick("yaxis") };
}

/** A PNG of the whole figure: `svgPngUrl` (Plotly.toImage at `scale`) over white and the marks
 * (the marks over it for a figure whose canvas lies above its plot layer). */
export async function compositePng(el, svgPngUrl, scale) {
  const img = new Image();
  img.src = svgPngUrl;
  await img.decode();
  const canvas = document.createElement("canvas");
  canvas.width = img.width;
  canvas.height = img.height;
  const ctx = canvas.getContext("2d");
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  const marks = () => {
    const f = frame(el);
    ctx.setTransform(scale, 0, 0, scale, 0, 0);
    if (f && el._canvasMarks) drawMarks(ctx, f, el._canvasMarks, isHidden(el));
    ctx.setTransform(1, 0, 0, 1, 0, 0);
  };
  if (!el._canvasAbove) marks();
  ctx.drawImage(img, 0, 0);
  if (el._canvasAbove) marks();
  return canvas.toDataURL("image/png");
}
