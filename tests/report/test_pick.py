"""sunshade.report.pick: the self-contained page, driven in headless Chromium.

The page is opened as a file (no server), a small script appended to a copy of it drags the lit and
the shadow rectangles with pointer events and writes what the page shows into the DOM, and
Chromium's ``--dump-dom`` returns it.  Chromium is Debian's ``chromium`` (``.ci/run`` installs it
when it is missing and CI runs as root); without it these tests skip and say why.
"""

from __future__ import annotations

import dataclasses
import html
import json
import re
import shutil
import subprocess
import zlib

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.app.preview import PreviewRequest, preview, rect_stats
from sunshade.report.pick import png_bytes, write_pick_page
from sunshade.synthetic.camera import get_camera

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="headless Chromium not found (Debian: apt-get install chromium; .ci/run "
                             "installs it when run as root)")

#: A name no file system refuses that would run as markup if it were not escaped (and holds the page
#: template's placeholders, which must not be filled inside it).
HOSTILE = "<script>alert('x')<!-- & \"q\" <img src=x onerror=alert(2)> @DATA@ @SCRIPT@.dng"

#: The drag: pointer events at pixel positions, then what the page shows, into <pre id="test-out">.
DRIVE = """
<script>
(function () {
  function go() {
    if (document.body.dataset.ready !== "1") { setTimeout(go, 20); return; }
    const D = JSON.parse(document.getElementById("data").textContent);
    const img = document.getElementById("photo"), cv = document.getElementById("overlay");
    const box = img.getBoundingClientRect(), s = box.width / (img.naturalWidth * D.block);
    function at(kind, x, y) {
      cv.dispatchEvent(new PointerEvent(kind, {clientX: box.left + x * s, clientY: box.top + y * s,
                                               bubbles: true, pointerId: 1, isPrimary: true}));
    }
    for (const [x0, y0, x1, y1] of DRAGS) {
      at("pointerdown", x0, y0); at("pointermove", (x0 + x1) / 2, (y0 + y1) / 2); at("pointerup", x1, y1);
    }
    const cells = (name) => Array.from(document.querySelectorAll("#row-" + name + " td")).map((td) => td.textContent);
    const out = {flags: document.getElementById("flags").textContent, lit: cells("lit"), shadow: cells("shadow"),
                 ratio: document.getElementById("ratio").textContent,
                 file: document.getElementById("file").textContent, about: document.getElementById("about").textContent,
                 title: document.title, scripts: document.scripts.length, images: document.images.length,
                 photo: [img.naturalWidth, img.naturalHeight]};
    const pre = document.createElement("pre"); pre.id = "test-out"; pre.textContent = JSON.stringify(out);
    document.body.appendChild(pre);
  }
  go();
})();
</script>
"""


def _drive(page, tmp_path, drags) -> dict:
    driven = tmp_path / "driven.html"
    text = page.read_text(encoding="utf-8")
    driven.write_text(text.replace("</body>", DRIVE.replace("DRAGS", json.dumps(drags)) + "</body>"),
                      encoding="utf-8")
    r = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                        "--disable-background-networking", "--disable-component-update", "--disable-sync",
                        f"--user-data-dir={tmp_path / 'chromium-profile'}", "--window-size=1200,900",
                        "--virtual-time-budget=20000", "--dump-dom", driven.as_uri()],
                       capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="test-out">(.*?)</pre>', r.stdout, re.S)
    assert m, (r.returncode, r.stderr[-2000:])
    return json.loads(html.unescape(m.group(1)))


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """A frame whose file name and EXIF make are markup, and its preview."""
    d = tmp_path_factory.mktemp("pick")
    cam = dataclasses.replace(get_camera("canon-eos-5d-mark-ii"), make="</script><b id=pwned>Canon</b>")
    synthetic.make_single(d, seed=3, size=(320, 240), camera=cam, noise="iso",
                          exposure={"exposure_time_s": 1 / 125, "f_number": 8, "iso": 100}, texture_amplitude=0.3)
    path = d / HOSTILE
    (d / "frame.dng").rename(path)
    return path, preview(path, PreviewRequest(stats_max_cells=40))


def test_page_is_self_contained_and_escapes_what_it_embeds(hostile, tmp_path):
    path, pv = hostile
    page = write_pick_page(pv, tmp_path / "pick.html")
    text = page.read_text(encoding="utf-8")
    assert "Content-Security-Policy" in text and "default-src 'none'" in text
    for external in ("http://", "https://", "<link", "@import", "url(", "@font-face", " href="):
        assert external not in text, external
    assert text.count("<script") == 2 and text.count("</script>") == 2  # the data and the code, nothing else
    assert "<b id=pwned>" not in text and "<img src=x" not in text
    data = json.loads(re.search(r'<script type="application/json" id="data">(.*?)</script>', text, re.S).group(1))
    assert data["info"]["file"] == HOSTILE and data["info"]["make"].startswith("</script>")
    assert html.escape(HOSTILE) in text.split("</title>")[0]
    # The embedded picture is a valid PNG of the display image.
    b64 = re.search(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text).group(1)
    import base64

    png = base64.b64decode(b64)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    w, h = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert (w, h) == (160, 120)


def test_png_bytes_round_trip(tmp_path):
    import matplotlib.image as mpimg

    rgb = (np.arange(7 * 5 * 3).reshape(7, 5, 3) * 5 % 256).astype(np.uint8)
    p = tmp_path / "x.png"
    p.write_bytes(png_bytes(rgb))
    back = (mpimg.imread(p)[..., :3] * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(back, rgb)
    assert zlib.crc32(b"IEND") == int.from_bytes(png_bytes(rgb)[-4:], "big")


@needs_chromium
def test_dragging_in_chromium_gives_the_flags_and_exact_means(hostile, tmp_path):
    path, pv = hostile
    page = write_pick_page(pv, tmp_path / "pick.html")
    c = pv.grid.cell_px
    # Mid-cell positions: the lit drag covers cells 1..5 x 1..4, the shadow drag is made right to left.
    drags = [[1.5 * c, 1.5 * c, 5.5 * c, 4.5 * c], [9.5 * c, 6.5 * c, 7.5 * c, 8.5 * c]]
    out = _drive(page, tmp_path, drags)
    lit_roi, shadow_roi = (c, c, 5 * c, 4 * c), (7 * c, 6 * c, 3 * c, 3 * c)
    assert out["flags"] == (f"--lit-roi {','.join(map(str, lit_roi))} "
                            f"--shadow-roi {','.join(map(str, shadow_roi))}")
    lit, shadow = rect_stats(pv.grid, lit_roi), rect_stats(pv.grid, shadow_roi)
    for shown, ref in ((out["lit"], lit), (out["shadow"], shadow)):
        roi, mean, clip, used = shown
        assert roi == ",".join(map(str, ref.roi))
        assert float(mean) == pytest.approx(ref.mean_luminance, rel=1e-4)  # shown to 5 digits
        assert clip == f"{100 * ref.clipped_fraction:.2f} %" and used == f"{ref.used} of {ref.total}"
    assert float(out["ratio"]) == pytest.approx(lit.mean_luminance / shadow.mean_luminance, rel=1e-4)
    # What the file says is text on the page; no element came from it.
    assert out["file"] == HOSTILE and out["title"] == f"sunshade pick: {HOSTILE}"
    assert "</script><b id=pwned>Canon</b>" in out["about"]
    assert out["scripts"] == 3 and out["images"] == 1  # the page's two, the test's one; the photo
    assert out["photo"] == [160, 120]


@needs_chromium
def test_dragging_past_the_edge_clamps_to_the_frame(hostile, tmp_path):
    path, pv = hostile
    page = write_pick_page(pv, tmp_path / "pick.html")
    c, W, H = pv.grid.cell_px, pv.frame.width_px, pv.frame.height_px
    out = _drive(page, tmp_path, [[W - 1.5 * c, H - 1.5 * c, W + 40, H + 40]])
    x0, y0 = int((W - 1.5 * c) // c * c), int((H - 1.5 * c) // c * c)  # the cell the drag starts in
    assert out["flags"] == f"--lit-roi {x0},{y0},{W - x0},{H - y0}"
    ref = rect_stats(pv.grid, (x0, y0, W - x0, H - y0))
    assert out["lit"][3] == f"{ref.used} of {ref.total}"
