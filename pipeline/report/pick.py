"""``sunshade pick PHOTO OUT.html``: one self-contained page to drag the lit and shadow rectangles on.

The page holds everything it needs and fetches nothing (a Content-Security-
Policy forbids it): the picture of :func:`sunshade.report.preview.display_image`
as a PNG data URI, the statistics grid of :func:`sunshade.app.preview.stats_grid`
(per-cell sums, base64 little-endian arrays), a few lines of CSS and
JavaScript, no fonts.  Dragging draws a rectangle that snaps to the grid's
cells, so the mean relative luminance and the clipped fraction shown are exact
for the rectangle the printed ``--lit-roi X,Y,W,H --shadow-roi X,Y,W,H`` flags
name: the same samples and exclusions as ``solve``.

Every text from the file (its name, EXIF make, model and time) reaches the page
as JSON inside a ``<script type="application/json">`` element with ``<``,
``>`` and ``&`` escaped, and is put into the page with ``textContent``, so it
is shown as text and never parsed as markup; the ``<title>`` is HTML-escaped.
"""

from __future__ import annotations

import base64
import html
import json
import re
import struct
import zlib
from pathlib import Path

import numpy as np

from sunshade.errors import UsageError
from sunshade.io.atomic import atomic_path
from sunshade.report.preview import CLIPPED_RGB, display_image

__all__ = [
    "png_bytes",
    "page_data",
    "pick_page",
    "write_pick_page",
]


def png_bytes(rgb: np.ndarray, *, level: int = 6) -> bytes:
    """An 8-bit RGB PNG of ``rgb`` ((H, W, 3) uint8), with the standard library's zlib.

    Parameters
    ----------
    rgb
        (H, W, 3) uint8 pixels.
    level
        zlib compression level [1].

    References
    ----------
    .. [1] W3C, Portable Network Graphics (PNG) Specification (Third Edition), 2025.
    """
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, _ = rgb.shape
    rows = np.concatenate([np.zeros((h, 1), np.uint8), rgb.reshape(h, w * 3)], axis=1)  # filter 0 per row

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + chunk(b"IEND", b""))


def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def page_data(pv, *, block_px: int, max_clipped_fraction: float = 0.02) -> dict:
    """What the page's script reads: the frame, the grid, the text about the photo.

    Parameters
    ----------
    pv
        :class:`sunshade.app.preview.Preview`.
    block_px
        Side of a pixel of the embedded picture [full-resolution px].
    max_clipped_fraction
        ``solve``'s limit on a region's clipped fraction [1], for the page's warning.
    """
    f, g = pv.frame, pv.grid
    rows, cols = g.shape
    return {
        "width": f.width_px, "height": f.height_px, "unit": f.unit, "block": int(block_px),
        "cell": g.cell_px, "rows": rows, "cols": cols,
        "sum": _b64(g.sum_luminance, "<f8"), "used": _b64(g.used, "<u4"),
        "clipped": _b64(g.clipped, "<u4"), "total": _b64(g.total, "<u4"),
        "max_clipped_fraction": float(max_clipped_fraction),
        "info": {k: v for k, v in f.info.items() if v is not None},
        "orientation": f.orientation_note,
        "warnings": list(f.warnings),
        "clipped_rgb": list(CLIPPED_RGB),
    }


def _json_for_script(obj) -> str:
    """JSON that cannot end its ``<script>`` element or open a comment, whatever its strings hold."""
    text = json.dumps(obj, ensure_ascii=False, allow_nan=False)
    for ch, esc in (("&", "\\u0026"), ("<", "\\u003c"), (">", "\\u003e"),
                    ("\u2028", "\\u2028"), ("\u2029", "\\u2029")):
        text = text.replace(ch, esc)
    return text


def pick_page(pv, *, max_clipped_fraction: float = 0.02) -> str:
    """The page's HTML text.

    Parameters
    ----------
    pv
        :class:`sunshade.app.preview.Preview`.
    max_clipped_fraction
        ``solve``'s limit on a region's clipped fraction [1].
    """
    disp = display_image(pv.frame)
    image = base64.b64encode(png_bytes(disp.rgb)).decode("ascii")
    data = _json_for_script(page_data(pv, block_px=disp.block_px, max_clipped_fraction=max_clipped_fraction))
    title = html.escape(f"sunshade pick: {pv.frame.info.get('file', '')}")
    parts = {"TITLE": title, "IMAGE": image, "DATA": data, "SCRIPT": _SCRIPT, "STYLE": _STYLE}
    # One pass over the template: a placeholder inside a filled-in text (a file named "@DATA@.dng")
    # stays text.
    return re.sub(r"@(TITLE|IMAGE|DATA|SCRIPT|STYLE)@", lambda m: parts[m.group(1)], _PAGE)


def write_pick_page(pv, path, *, max_clipped_fraction: float = 0.02) -> Path:
    """Write the page atomically (never over the photo).

    Parameters
    ----------
    pv
        :class:`sunshade.app.preview.Preview`.
    path
        Destination ``.html`` [file path].
    max_clipped_fraction
        ``solve``'s limit on a region's clipped fraction [1].

    Returns
    -------
    pathlib.Path
    """
    out = Path(path)
    if out.suffix.lower() not in (".html", ".htm"):
        raise UsageError(f"{path}: the page is HTML; give a file name ending in .html")
    text = pick_page(pv, max_clipped_fraction=max_clipped_fraction)
    with atomic_path(out, inputs=(pv.frame.path,)) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return out


_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy"
      content="default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@TITLE@</title>
<style>@STYLE@</style>
</head>
<body>
<header>
<h1>sunshade pick: <span id="file"></span></h1>
<p id="about"></p>
<p id="orientation"></p>
<ul id="warnings"></ul>
</header>
<div id="controls">
<span>drag the</span>
<label><input type="radio" name="which" value="lit" checked> <b class="lit">lit</b> rectangle</label>
<label><input type="radio" name="which" value="shadow"> <b class="shadow">shadow</b> rectangle</label>
<span id="cursor"></span>
</div>
<div id="stage"><img id="photo" alt="the photo's relative luminance; red: clipped"
src="data:image/png;base64,@IMAGE@"><canvas id="overlay"></canvas></div>
<table id="stats">
<tr><th></th><th>ROI X,Y,W,H [px]</th><th>mean relative luminance</th><th>clipped</th><th>samples used</th></tr>
<tr id="row-lit"><th class="lit">lit</th><td class="roi">-</td><td class="mean">-</td><td class="clip">-</td>
<td class="used">-</td></tr>
<tr id="row-shadow"><th class="shadow">shadow</th><td class="roi">-</td><td class="mean">-</td><td class="clip">-</td>
<td class="used">-</td></tr>
</table>
<p>k = E_lit / E_shadow: <b id="ratio">-</b></p>
<p>flags: <code id="flags">(drag a rectangle)</code> <button id="copy" type="button">copy</button></p>
<p id="grid-note" class="note"></p>
<script type="application/json" id="data">@DATA@</script>
<script>@SCRIPT@</script>
</body>
</html>
"""


_STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 12px 16px; color: #1b1b1b; background: #f4f4f2; }
h1 { font-size: 18px; margin: 0 0 4px; }
header p { margin: 2px 0; }
#warnings { color: #8a3b00; margin: 4px 0; }
#controls { margin: 8px 0; display: flex; gap: 16px; align-items: center; }
#cursor { font-family: monospace; color: #444; }
#stage { position: relative; display: inline-block; padding: 24px 28px 12px 56px; user-select: none; }
#photo { display: block; image-rendering: pixelated; }
#overlay { position: absolute; left: 0; top: 0; cursor: crosshair; touch-action: none; }
table { border-collapse: collapse; margin-top: 10px; }
th, td { padding: 3px 10px; border-bottom: 1px solid #ccc; text-align: left; }
td { font-family: monospace; }
.lit { color: #b07800; } .shadow { color: #1f5fd0; }
.bad { color: #b00020; font-weight: bold; }
code { background: #fff; padding: 3px 6px; border: 1px solid #bbb; user-select: all; }
.note { color: #555; font-size: 12px; }
"""


_SCRIPT = r"""
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("data").textContent);
  const img = document.getElementById("photo"), cv = document.getElementById("overlay");
  const ctx = cv.getContext("2d");
  const M = { left: 56, top: 24, right: 28, bottom: 12 };
  const colours = { lit: "#ffb000", shadow: "#2f7dff" };
  const rects = { lit: null, shadow: null };
  let drag = null;

  function decode(b64, kind) {
    const bin = atob(b64), n = bin.length, bytes = new Uint8Array(n);
    for (let i = 0; i < n; i++) bytes[i] = bin.charCodeAt(i);
    const view = new DataView(bytes.buffer), size = kind === "f8" ? 8 : 4, out = new Float64Array(n / size);
    for (let i = 0; i < out.length; i++) {
      out[i] = kind === "f8" ? view.getFloat64(i * size, true) : view.getUint32(i * size, true);
    }
    return out;
  }
  const G = { sum: decode(D.sum, "f8"), used: decode(D.used, "u4"), clipped: decode(D.clipped, "u4"),
              total: decode(D.total, "u4") };

  function text(id, value) { document.getElementById(id).textContent = value; }
  const info = D.info;
  text("file", info.file || "");
  const about = [D.width + " x " + D.height + " px"];
  for (const key of ["make", "model", "time"]) if (info[key]) about.push(info[key]);
  if (info.exposure) about.push("exposure " + info.exposure);
  text("about", about.join(", "));
  text("orientation", "Coordinates: " + D.orientation + ". Red: clipped samples.");
  for (const w of D.warnings) {
    const li = document.createElement("li"); li.textContent = w;
    document.getElementById("warnings").appendChild(li);
  }
  text("grid-note", "Rectangles snap to the statistics grid: " + D.cols + " x " + D.rows + " cells of " +
       D.cell + " px (the last row and column may be smaller), so each mean is exact for the rectangle " +
       "the flags name: the mean relative luminance (exposure-normalised) of its unclipped samples, " +
       "as sunshade solve measures it; solve refuses a region more than " +
       (100 * D.max_clipped_fraction) + " % clipped.");

  function scale() { return img.clientWidth / (img.naturalWidth * D.block); }
  function fit() {
    const room = Math.max(200, window.innerWidth - M.left - M.right - 40);
    img.style.width = Math.min(room, img.naturalWidth * Math.max(1, Math.floor(room / img.naturalWidth))) + "px";
    cv.width = img.clientWidth + M.left + M.right; cv.height = img.clientHeight + M.top + M.bottom;
    draw();
  }
  function step(span, pixels) {
    const raw = span / Math.max(2, pixels / 90);
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    for (const m of [1, 2, 2.5, 5, 10]) if (m * p >= raw) return m * p;
    return 10 * p;
  }
  function snapStart(v, edge) { return Math.max(0, Math.min(edge, Math.floor(v / D.cell) * D.cell)); }
  function snapEnd(v, edge) { return Math.max(0, Math.min(edge, Math.ceil(v / D.cell) * D.cell)); }
  function toPx(ev) {
    const r = cv.getBoundingClientRect(), s = scale();
    return { x: (ev.clientX - r.left - M.left) / s, y: (ev.clientY - r.top - M.top) / s };
  }
  function rectFrom(a, b) {
    const x0 = snapStart(Math.min(a.x, b.x), D.width), y0 = snapStart(Math.min(a.y, b.y), D.height);
    let x1 = snapEnd(Math.max(a.x, b.x), D.width), y1 = snapEnd(Math.max(a.y, b.y), D.height);
    if (x1 <= x0) x1 = Math.min(D.width, x0 + D.cell);
    if (y1 <= y0) y1 = Math.min(D.height, y0 + D.cell);
    return { x: x0, y: y0, w: x1 - x0, h: y1 - y0 };
  }
  function stats(r) {
    const c0 = r.x / D.cell, c1 = Math.ceil((r.x + r.w) / D.cell);
    const r0 = r.y / D.cell, r1 = Math.ceil((r.y + r.h) / D.cell);
    let sum = 0, used = 0, clipped = 0, total = 0;
    for (let i = r0; i < r1; i++) {
      for (let j = c0; j < c1; j++) {
        const k = i * D.cols + j;
        sum += G.sum[k]; used += G.used[k]; clipped += G.clipped[k]; total += G.total[k];
      }
    }
    return { mean: used > 0 ? sum / used : null, clipped: total > 0 ? clipped / total : 0, used, total };
  }
  function fmt(v) { return v === null ? "none used" : v.toPrecision(5); }
  function report() {
    const flags = [], means = {};
    for (const name of ["lit", "shadow"]) {
      const row = document.getElementById("row-" + name), r = rects[name];
      const cell = (cls, value) => { row.querySelector("." + cls).textContent = value; };
      if (!r) { for (const cls of ["roi", "mean", "clip", "used"]) cell(cls, "-"); continue; }
      const s = stats(r), roi = r.x + "," + r.y + "," + r.w + "," + r.h;
      means[name] = s.mean;
      flags.push("--" + name + "-roi " + roi);
      cell("roi", roi); cell("mean", fmt(s.mean));
      cell("clip", (100 * s.clipped).toFixed(2) + " %"); cell("used", s.used + " of " + s.total);
      row.querySelector(".clip").className = "clip" + (s.clipped > D.max_clipped_fraction ? " bad" : "");
    }
    const k = (means.lit && means.shadow) ? means.lit / means.shadow : null;
    text("ratio", k === null ? "-" : k.toPrecision(5));
    text("flags", flags.length ? flags.join(" ") : "(drag a rectangle)");
    document.body.dataset.flags = flags.join(" ");
  }
  function draw() {
    const s = scale(), W = D.width, H = D.height;
    ctx.clearRect(0, 0, cv.width, cv.height);
    ctx.font = "11px sans-serif"; ctx.fillStyle = "#333"; ctx.strokeStyle = "rgba(64,192,255,0.45)";
    ctx.lineWidth = 1;
    const sx = step(W, W * s), sy = step(H, H * s);
    ctx.textAlign = "center"; ctx.textBaseline = "bottom";
    for (let x = 0; x <= W; x += sx) {
      const X = M.left + x * s;
      ctx.beginPath(); ctx.moveTo(X + 0.5, M.top - 4); ctx.lineTo(X + 0.5, M.top + H * s); ctx.stroke();
      ctx.fillText(String(Math.round(x)), X, M.top - 5);
    }
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (let y = 0; y <= H; y += sy) {
      const Y = M.top + y * s;
      ctx.beginPath(); ctx.moveTo(M.left - 4, Y + 0.5); ctx.lineTo(M.left + W * s, Y + 0.5); ctx.stroke();
      ctx.fillText(String(Math.round(y)), M.left - 6, Y);
    }
    for (const name of ["lit", "shadow"]) {
      const r = rects[name];
      if (!r) continue;
      ctx.strokeStyle = colours[name]; ctx.lineWidth = 2;
      ctx.strokeRect(M.left + r.x * s, M.top + r.y * s, r.w * s, r.h * s);
      ctx.fillStyle = colours[name]; ctx.textAlign = "left"; ctx.textBaseline = "top";
      ctx.fillText(name, M.left + r.x * s + 3, M.top + r.y * s + 3);
    }
  }
  function which() { return document.querySelector("input[name=which]:checked").value; }
  cv.addEventListener("pointerdown", (ev) => {
    const p = toPx(ev);
    if (p.x < 0 || p.y < 0 || p.x > D.width || p.y > D.height) return;
    drag = { name: which(), start: p };
    try { cv.setPointerCapture(ev.pointerId); } catch (e) { /* a synthetic pointer */ }
    rects[drag.name] = rectFrom(p, p); draw(); report();
  });
  cv.addEventListener("pointermove", (ev) => {
    const p = toPx(ev);
    const inside = p.x >= 0 && p.y >= 0 && p.x <= D.width && p.y <= D.height;
    text("cursor", inside ? "x " + Math.floor(p.x) + ", y " + Math.floor(p.y) + " px" : "");
    if (!drag) return;
    rects[drag.name] = rectFrom(drag.start, p); draw(); report();
  });
  cv.addEventListener("pointerup", (ev) => {
    if (!drag) return;
    rects[drag.name] = rectFrom(drag.start, toPx(ev));
    const next = drag.name === "lit" ? "shadow" : "lit";
    if (!rects[next]) document.querySelector("input[value=" + next + "]").checked = true;
    drag = null; draw(); report();
  });
  document.getElementById("copy").addEventListener("click", () => {
    const t = document.getElementById("flags").textContent;
    if (navigator.clipboard) navigator.clipboard.writeText(t).catch(() => {});
    const range = document.createRange(); range.selectNodeContents(document.getElementById("flags"));
    const sel = window.getSelection(); sel.removeAllRanges(); sel.addRange(range);
  });
  window.addEventListener("resize", fit);
  function ready() { fit(); report(); document.body.dataset.ready = "1"; }
  if (img.complete && img.naturalWidth) ready(); else img.addEventListener("load", ready);
})();
"""
