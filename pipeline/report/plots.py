"""``--plot FILE.png``: a picture of what ``solve`` measured.

For automatic regions: the false-colour log-luminance of the photo with the
shadow edge and the measured lit and shadow bands outlined, the histogram of
log-luminance with Otsu's threshold, the luminance profile across the edge
with the penumbra margin, and the numbers (k, sun share, Ω with its interval,
angular diameter against the true sun).  For ROIs or a pair: each image with
its rectangle (or whole frame) outlined and the histogram of each region.

matplotlib (Agg, no display needed) is imported only here, only when a plot
is asked for; the file is written to a temporary name and renamed, so a
reader never sees half a PNG.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sunshade.app.timeseries import latest_rows, row_times
from sunshade.errors import UnreadableFileError as _UE
from sunshade.errors import UsageError
from sunshade.image.orient import ORIENTATION_NAMES, sensor_to_viewer_rect, to_viewer
from sunshade.image.viewer import viewer_frame
from sunshade.io.atomic import atomic_path
from sunshade.io.decode import read_image
from sunshade.io.rows import finite_number
from sunshade.physics.radiometry import true_sun_solid_angle
from sunshade.report.format import g

if TYPE_CHECKING:  # annotations only: importing app.sky costs a solve's start-up ~25 ms
    from sunshade.app.sky import SkyMeasurement

__all__ = [
    "summary_lines",
    "plot_solution",
    "plot_refusal",
    "plot_measurement",
    "plot_rows",
]


#: Longest side of the displayed image [display cells]; masks are thinned to it.
_MAX_DISPLAY = 900




def summary_lines(sol) -> list[str]:
    """The numbers printed on the plot, one short line each.

    Parameters
    ----------
    sol
        A :class:`sunshade.app.result.Solution`.

    Returns
    -------
    list of str
    """
    s = sol.sun
    p = s.params
    conf = f"{100 * p.confidence:g} %"
    k0, k1 = s.ratio_lit_shadow_ci
    o0, o1 = s.sun_solid_angle_ci_sr
    d0, d1 = s.sun_angular_diameter_ci_deg
    lines = [
        f"k = E_lit / E_shadow = {g(s.ratio_lit_shadow, 5)}   {conf} [{g(k0, 5)}, {g(k1, 5)}]",
        f"sun share of the lit light = {100 * s.sun_fraction:.1f} %",
        f"sun solid angle = {g(s.sun_solid_angle_sr)} sr   {conf} [{g(o0)}, {g(o1)}] (data)",
    ]
    if s.sun_solid_angle_ci_rho_sr:
        r0, r1 = s.sun_solid_angle_ci_rho_sr
        t0, t1 = s.sun_solid_angle_ci_total_sr
        lines.append(f"   rho sigma {100 * p.sun_sky_ratio_sigma:g} %: [{g(r0)}, {g(r1)}] sr;"
                     f" combined [{g(t0)}, {g(t1)}] sr")
    lines += [
        f"angular diameter = {s.sun_angular_diameter_deg:.4f} deg   [{g(d0)}, {g(d1)}] deg",
        f"true sun: {g(s.true_sun_solid_angle_sr)} sr, {s.true_sun_angular_diameter_deg:.3f} deg;"
        f" measured / true = {g(s.sun_solid_angle_sr / s.true_sun_solid_angle_sr, 3)}",
        f"rho = {g(p.sun_sky_ratio)}, zenith {p.zenith_deg:.4g} deg, V = {p.sky_view_factor:g}",
    ]
    if sol.truth and sol.truth.get("sun_solid_angle_sr"):
        t = sol.truth
        lines.append(f"ground truth: {g(t['sun_solid_angle_sr'])} sr; error "
                     f"{t.get('sun_solid_angle_error_percent', float('nan')):+.2f} %")
    seg = (sol.extra or {}).get("segmentation")
    if seg:
        ex = seg["samples_excluded"]
        lines += [
            "",
            f"Otsu threshold log10 L = {seg['threshold_log10_luminance']:.3f}; classes "
            f"x{seg['class_contrast']:.2f} apart",
            f"penumbra 10-90 % = {g(seg['penumbra_width_10_90_px'], 3)} px ({seg['penumbra_margin_source']}"
            " margins)",
            f"margins {seg['penumbra_margin_px']:.1f} px lit / {seg['penumbra_margin_shadow_px']:.1f} px "
            f"shadow; bands {seg['band_px']:g} px deep",
            f"{seg['pairs']} edge pairs ({seg['tile_px']:g}-px tiles), "
            f"{seg['pairs_rejected_outliers']} outliers, {ex.get('pairs_dropped_clipped', 0)} clipped",
            f"interval widened x{seg.get('interval_inflation') or 1:.2f} for correlated texture",
            "excluded samples: " + ", ".join(
                f"{v} {k.replace('_', ' ')}" for k, v in ex.items()
                if v and k in ("border", "specular", "clipped", "floor", "nonfinite")),
        ]
        if seg.get("global_means_ratio"):
            lines.append(f"global means would give k = {g(seg['global_means_ratio'], 5)}")
    colours = (sol.extra or {}).get("colours")
    if colours:  # --colour: the CCT of each illumination (sunshade.physics.colours)
        parts = [f"{name} {colours[name]['cct_k']:.0f} K" for name in ("lit", "shadow", "sky", "sun")
                 if isinstance(colours.get(name), dict) and colours[name].get("cct_k")]
        if parts:
            warm = colours.get("sun_warmer_than_sky")
            lines += ["", "colour temperature: " + ", ".join(parts[:2]),
                      "   " + ", ".join(parts[2:])
                      + ("" if warm is None else "; sun warmer than sky" if warm else
                         "; sun NOT warmer than sky: check the regions")]
    return lines


def _stride(shape) -> int:
    return max(1, int(math.ceil(max(shape) / _MAX_DISPLAY)))


def _show_log(ax, logl, extent, *, label="log10 luminance"):
    finite = np.isfinite(logl)
    if finite.any():
        lo, hi = np.percentile(logl[finite], [0.5, 99.5])
    else:
        lo, hi = 0.0, 1.0
    im = ax.imshow(np.where(finite, logl, lo), cmap="magma", vmin=lo, vmax=hi, extent=extent,
                   interpolation="nearest")
    cb = ax.figure.colorbar(im, ax=ax, fraction=0.035, pad=0.01)
    cb.set_label(label)
    ax.set_xlabel("x [px]")
    ax.set_ylabel("y [px]")


def _outline(ax, mask, extent, colour, label, *, width=1.2, style="solid"):
    m = np.asarray(mask, dtype=float)
    if not (m > 0).any() or (m > 0).all():
        return None
    h, w = m.shape
    x0, x1, y1, y0 = extent
    xs = x0 + (np.arange(w) + 0.5) * (x1 - x0) / w
    ys = y0 + (np.arange(h) + 0.5) * (y1 - y0) / h
    ax.contour(xs, ys, m, levels=[0.5], colors=[colour], linewidths=width, linestyles=style)
    from matplotlib.lines import Line2D

    return Line2D([0], [0], color=colour, lw=width, ls=style, label=label)


def _text_panel(ax, lines):
    ax.axis("off")
    ax.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", family="monospace", fontsize=8.2,
            transform=ax.transAxes)


def _plot_auto(fig, sol, seg):
    from matplotlib.gridspec import GridSpec

    gs = GridSpec(3, 2, figure=fig, width_ratios=[1.7, 1.0], height_ratios=[1.0, 1.0, 1.25],
                  wspace=0.3, hspace=0.45)
    ax = fig.add_subplot(gs[:, 0])
    # Shown as an image viewer shows the photo (its EXIF Orientation applied).
    o = ((getattr(sol, "artifacts", None) or {}).get("orientation") or (1, 1))[0]
    shadow, lit_band, shadow_band = (to_viewer(m, o) for m in (seg.shadow, seg.lit_band, seg.shadow_band))
    h, w = shadow.shape
    u = seg.unit
    extent = (0, w * u, h * u, 0)
    logl = to_viewer(seg.log_luminance, o)
    st = _stride(logl.shape)
    _show_log(ax, logl[::st, ::st], extent)
    ms = _stride(shadow.shape)
    handles = [
        _outline(ax, shadow[::ms, ::ms], extent, "#00e5ff", "shadow edge (detected)", width=1.0,
                 style="dashed"),
        _outline(ax, lit_band[::ms, ::ms], extent, "#b6ff3b", "lit band (measured)"),
        _outline(ax, shadow_band[::ms, ::ms], extent, "#3b8bff", "shadow band (measured)"),
    ]
    if seg.border_px > 0:
        from matplotlib.patches import Rectangle

        b = seg.border_px
        ax.add_patch(Rectangle((b, b), w * u - 2 * b, h * u - 2 * b, fill=False, ec="white", lw=0.6,
                               ls=":"))
    handles += _ground_outlines(ax, seg, extent, o)
    handles += _evidence_markers(ax, seg.evidence)
    ax.legend(handles=[x for x in handles if x is not None], loc="lower right", fontsize=7.5,
              framealpha=0.7)
    weak = seg.evidence is not None and bool(seg.evidence.weak)
    resolved = getattr(getattr(sol, "sun", None), "resolved", True)
    ax.set_title(f"{Path(seg.path).name}: log-luminance, regions measured{_turned(o)}"
                 + ("\nWEAK shadow evidence: the sun is not resolved (see the warnings)" if weak or not resolved
                    else ""), fontsize=10, color="#c00000" if weak or not resolved else "black")

    axh = fig.add_subplot(gs[0, 1])
    counts, edges = seg.histogram
    centres = 0.5 * (edges[1:] + edges[:-1])
    axh.bar(centres, counts, width=edges[1] - edges[0], color="0.55")
    below = centres < seg.threshold_log10
    axh.bar(centres[below], counts[below], width=edges[1] - edges[0], color="#3b8bff", label="shadow class")
    axh.bar(centres[~below], counts[~below], width=edges[1] - edges[0], color="#e8a33b", label="lit class")
    axh.axvline(seg.threshold_log10, color="k", lw=1.2, label=f"Otsu {seg.threshold_log10:.3f}")
    axh.set_xlabel("log10 luminance (smoothed)")
    axh.set_ylabel("cells")
    axh.legend(fontsize=7)
    axh.set_title("histogram and threshold", fontsize=9)

    axp = fig.add_subplot(gs[1, 1])
    if seg.profile:
        d, pnorm = seg.profile
        axp.plot(d, pnorm, ".-", color="0.2", ms=3, lw=0.8)
    axp.axvspan(seg.margin_px, seg.margin_px + seg.band_px, color="#b6ff3b", alpha=0.35, label="lit band")
    axp.axvspan(-seg.shadow_margin_px - seg.band_px, -seg.shadow_margin_px, color="#3b8bff", alpha=0.35,
                label="shadow band")
    axp.axvspan(-seg.shadow_margin_px, seg.margin_px, color="0.85", alpha=0.6, label="penumbra margin")
    axp.axhline(0, color="0.6", lw=0.6)
    axp.axhline(1, color="0.6", lw=0.6)
    axp.set_xlabel("signed distance to the shadow edge [px] (shadow < 0)")
    axp.set_ylabel("median L, 0 shade .. 1 sun")
    axp.legend(fontsize=7, loc="upper left")
    axp.set_title("edge profile and measured bands", fontsize=9)

    _text_panel(fig.add_subplot(gs[2, 1]), summary_lines(sol))


def _turned(orientation: int) -> str:
    """A title's note that the picture is turned as a viewer turns it (EXIF Orientation 2–8)."""
    return "" if orientation == 1 else f"\n(as a viewer shows it: {ORIENTATION_NAMES[orientation]})"


def _read_log(path, *, max_megapixels: float, colourspace: str, clip_threshold: float, falloff=None):
    """log10 luminance on the sample grid of one image as a viewer shows it, the sample side [px],
    the EXIF Orientation and the stored frame's (height, width) [px].

    ``max_megapixels`` [MP], ``colourspace`` [text], ``clip_threshold`` [1] and the
    lens-falloff correction (:class:`sunshade.image.falloff.GainField` or None) are
    the run's, so the picture is of what was measured.
    """
    img = read_image(path, max_megapixels=max_megapixels, colourspace=colourspace)
    img.falloff = falloff
    vf = viewer_frame(img, clip_threshold=clip_threshold)
    y = vf.luminance
    positive = y > 0
    logl = np.where(positive, np.log10(np.where(positive, y, 1.0)), np.nan).astype(np.float32)
    img.release()
    return logl, vf.unit, vf.orientation, vf.sensor_shape


def _rect_mask(shape, roi, unit):
    m = np.zeros(shape, dtype=bool)
    if roi is None:
        m[:] = True
    else:
        x, y, w, h = roi
        m[y // unit:(y + h) // unit, x // unit:(x + w) // unit] = True
    return m


def _plot_regions(fig, sol):
    from matplotlib.gridspec import GridSpec
    from matplotlib.patches import Rectangle

    same = sol.lit.path == sol.shadow.path
    art = getattr(sol, "artifacts", None) or {}
    masks = art.get("pair_masks", (None, None))
    ncol = 1 if same else 2
    if not same:
        fig.set_size_inches(20, 8.6)  # two images side by side need the room
    gs = GridSpec(2, ncol + 1, figure=fig, width_ratios=[1.4] * ncol + [1.15], wspace=0.32 if same else 0.4,
                  hspace=0.3)
    axh = fig.add_subplot(gs[0, ncol])
    colours = {"lit": "#e8a33b", "shadow": "#3b8bff"}
    cache: dict = {}
    image_axes: dict = {}
    for i, (name, reg, mask) in enumerate((("lit", sol.lit, masks[0]), ("shadow", sol.shadow, masks[1]))):
        if reg.path not in cache:
            run = sol.settings
            cache[reg.path] = _read_log(reg.path, max_megapixels=run.max_megapixels,
                                        colourspace=run.colourspace, clip_threshold=run.clip_threshold,
                                        falloff=art.get("falloff_fields", {}).get(reg.path))
        logl, u, orient, sensor_shape = cache[reg.path]
        h, w = logl.shape
        extent = (0, w * u, h * u, 0)
        col = 0 if same else i
        if col not in image_axes:
            ax = fig.add_subplot(gs[:, col])
            st = _stride(logl.shape)
            _show_log(ax, logl[::st, ::st], extent)
            ax.set_title(Path(reg.path).name + ("" if same else f" ({name})") + _turned(orient), fontsize=10)
            image_axes[col] = ax
        ax = image_axes[col]
        if mask is not None:
            mask = to_viewer(mask, orient)
            ms = _stride(mask.shape)
            handle = _outline(ax, mask[::ms, ::ms], extent, colours[name], f"{name} (auto region)")
            if handle is not None:
                ax.add_line(handle)
        else:
            roi = None if reg.roi is None else sensor_to_viewer_rect(reg.roi, orient, sensor_shape)
            x, y, rw, rh = roi if roi is not None else (0, 0, w * u, h * u)
            ax.add_patch(Rectangle((x, y), rw, rh, fill=False, ec=colours[name], lw=2.0,
                                   label=name + ("" if roi is not None else " (whole frame)")))
            mask = _rect_mask(logl.shape, roi, u)
        vals = logl[mask & np.isfinite(logl)]
        if vals.size:
            axh.hist(vals, bins=100, histtype="stepfilled", alpha=0.55, color=colours[name], label=name)
    for ax in image_axes.values():
        handles, _ = ax.get_legend_handles_labels()
        if handles:
            ax.legend(loc="lower right", fontsize=7.5, framealpha=0.7)
    axh.set_xlabel("log10 luminance (camera units)")
    axh.set_ylabel("samples")
    axh.legend(fontsize=7)
    axh.set_title("region histograms", fontsize=9)
    _text_panel(fig.add_subplot(gs[1, ncol]), summary_lines(sol))


#: Marker colour of each edge verdict (the keys of sunshade.image.segment.evidence.REASONS).
_REASON_COLOURS = {"accepted": "#b6ff3b", "not_ground": "#ffffff", "implausible": "#ff3bf5",
                   "no_direct_sun": "#9e9e9e", "flat": "#ff8a00", "lit_bluer": "#00b3ff",
                   "not_daylight": "#ffd400", "sharp": "#ff2d2d", "not_monotone": "#a0522d",
                   "disagree": "#8a2be2", "too_small": "#00ffb3", "too_thin": "#5c5c5c",
                   "other_shadow": "#2e8b57"}


def _evidence_markers(ax, evidence, *, accepted_label: str = "accepted") -> list:
    """One marker per edge segment at its centre, coloured by its verdict; the legend handles.

    ``accepted_label`` names the segments that passed the edge tests (a refusal
    that came after them says they were not enough).
    """
    if evidence is None or not len(evidence.reasons):
        return []
    handles = []
    reasons = np.asarray(evidence.reasons, dtype=object)
    c = np.asarray(evidence.centres_px)
    for key, colour in _REASON_COLOURS.items():
        m = reasons == key
        if m.any():
            name = accepted_label if key == "accepted" else key.replace("_", " ")
            handles.append(ax.scatter(c[m, 0], c[m, 1], s=14 if key == "accepted" else 10, c=colour,
                                      marker="o" if key == "accepted" else "x", linewidths=0.9,
                                      label=f"{name} ({int(m.sum())})"))
    return handles


def _ground_outlines(ax, seg, extent, orient: int = 1) -> list:
    """The sky and the outside of a fisheye's image circle, outlined: what is not ground."""
    g = getattr(seg, "ground", None)
    if g is None:
        return []
    out = []
    for m, colour, label in ((g.sky, "#ffffff", "sky (not ground)"),
                             (g.outside_circle, "#ff3bf5", "outside the image circle")):
        if m is not None and m.any():
            mv = to_viewer(m, orient)
            ms = _stride(mv.shape)
            out.append(_outline(ax, mv[::ms, ::ms], extent, colour, label, width=1.0, style="dotted"))
    return out


def plot_refusal(seg, path, *, why: str | None = None) -> Path:
    """The picture of a refused frame: its log-luminance and every edge segment by why it was rejected.

    Parameters
    ----------
    seg
        The :class:`sunshade.image.segment.core.Segmentation` the refusal carries.
    path
        Destination ``.png``; written atomically.
    why
        When the segments that passed the edge tests were refused after them
        (their pairs disagree): what refused them, for their legend entry.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = _checked_png(path)
    fig = Figure(figsize=(11, 8), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    h, w = seg.shadow.shape
    u = seg.unit
    extent = (0, w * u, h * u, 0)
    st = _stride(seg.log_luminance.shape)
    _show_log(ax, seg.log_luminance[::st, ::st], extent)
    ms = _stride(seg.shadow.shape)
    handles = [_outline(ax, seg.shadow[::ms, ::ms], extent, "#00e5ff", "dark class (not verified)", width=0.8,
                        style="dashed")]
    handles += _ground_outlines(ax, seg, extent)
    handles += _evidence_markers(ax, seg.evidence, accepted_label="passed the edge tests, then refused: "
                                 + (why or "not enough"))
    ax.legend(handles=[x for x in handles if x is not None], loc="lower right", fontsize=7.5, framealpha=0.7)
    ax.set_title(f"{Path(seg.path).name}: no verified cast shadow; edge segments by why they were rejected",
                 fontsize=10)
    _save(fig, out, path)
    return out


def _checked_png(path) -> Path:
    out = Path(path)
    if out.suffix.lower() != ".png":
        raise UsageError(f"--plot {path}: give a file name ending in .png")
    if not out.parent.exists():
        raise UsageError(f"--plot {path}: folder {out.parent} does not exist; create it first")
    return out


def _save(fig, out: Path, path) -> None:
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        fig.savefig(tmp, format="png")
        os.replace(tmp, out)
    except OSError as exc:
        raise UsageError(f"--plot {path}: cannot write ({exc.strerror})") from None
    finally:
        if tmp.exists():
            tmp.unlink()


def plot_solution(sol, path) -> Path:
    """Write the picture of a :class:`sunshade.app.result.Solution` as a PNG.

    Parameters
    ----------
    sol
        The solution; automatic regions carry their
        :class:`sunshade.image.segment.core.Segmentation` in ``sol.artifacts``.
    path
        Destination ``.png``; written atomically.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    UsageError
        The destination is not a ``.png`` or its folder cannot be written.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = _checked_png(path)
    fig = Figure(figsize=(15, 8.6), dpi=110)
    FigureCanvasAgg(fig)
    art = getattr(sol, "artifacts", None) or {}
    seg = art.get("segmentation")
    if seg is not None:
        _plot_auto(fig, sol, seg)
    else:
        _plot_regions(fig, sol)
    fig.suptitle("sunshade: the sun's solid angle from a shadow", fontsize=12)
    _save(fig, out, path)
    return out


def _tone_mapped(rgb, sky_median_luminance: float) -> np.ndarray:
    """Display RGB in [0, 1]: the sky's median at 0.25 before a Reinhard curve and a 2.2 gamma."""
    x = np.clip(np.asarray(rgb, dtype=np.float64) * (0.25 / sky_median_luminance), 0, None)
    x = x / (1.0 + x)  # Reinhard: the sun stays white, the sky keeps detail
    return np.clip(x, 0, 1) ** (1 / 2.2)


def _sky_title(m: SkyMeasurement) -> str:
    title = f"{Path(m.path).name if m.path else 'panorama'}: "
    if not m.sun_found:
        return title + "no sun found"
    title += (f"sun share {100 * m.sun_fraction:.1f} %, rho = {m.sun_sky_luminance_ratio:.4g} "
              f"(true Omega), {m.sun_sky_luminance_ratio_apparent:.4g} (apparent)")
    return title + ("  [sun clipped]" if m.sun_clipped else "")


def _panorama_panel(fig, m: SkyMeasurement, disp) -> None:
    """The whole panorama: the horizon and compass lines (or the fisheye's circle) and the sun."""
    from matplotlib.patches import Circle

    h, w = m.shape
    ax = fig.add_axes([0.04, 0.33, 0.92, 0.6])
    ax.imshow(disp, interpolation="bilinear")
    if m.projection == "latlong":
        ax.axhline(h / 2, color="w", lw=0.8, ls="--", alpha=0.7)
        ax.text(4, h / 2 - 4, "horizon", color="w", fontsize=8, va="bottom")
        for deg in (0, 90, 180, 270):
            col = (np.mod(deg - m.rotate_deg + 180, 360) / 360) * w
            ax.axvline(col, color="w", lw=0.5, ls=":", alpha=0.5)
            ax.text(col + 3, h - 6, f"az {deg}°", color="w", fontsize=7)
    else:
        ax.add_patch(Circle((w / 2, h / 2), min(w, h) / 2, fill=False, ec="w", lw=0.8, ls="--"))
    if m.sun_found:
        cx, cy = m.sun_centroid_px
        ax.contour(m.sun_mask.astype(float), levels=[0.5], colors="red", linewidths=1.0)
        r = max(4.0, 0.03 * w)
        ax.add_patch(Circle((cx, cy), r, fill=False, ec="red", lw=1.5))
        ax.plot([cx - 2 * r, cx - r], [cy, cy], "r-", [cx + r, cx + 2 * r], [cy, cy], "r-", lw=1)
        ax.plot([cx, cx], [cy - 2 * r, cy - r], "r-", [cx, cx], [cy + r, cy + 2 * r], "r-", lw=1)
        ax.annotate(f"sun: elevation {90 - m.sun_zenith_deg:.1f}°, azimuth {m.sun_azimuth_deg:.1f}°",
                    (cx, cy), xytext=(cx + 2.5 * r, cy - 2.5 * r), color="yellow", fontsize=10,
                    ha="left" if cx < 0.7 * w else "right", arrowprops=dict(arrowstyle="-", color="yellow"))
    ax.set_title(_sky_title(m), fontsize=11)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_xticks([])
    ax.set_yticks([])


def _sun_zoom_panel(fig, m: SkyMeasurement, sky_median_luminance: float) -> None:
    """Zoom on the sun in log luminance, where the pixels and the threshold show."""
    ax2 = fig.add_axes([0.06, 0.04, 0.25, 0.25])
    if m.sun_found:
        h, w = m.shape
        cx, cy = m.sun_centroid_px
        half = 12
        ci, cj = int(cy), int(cx)
        rows_ = np.clip(np.arange(ci - half, ci + half + 1), 0, h - 1)
        cols_ = np.arange(cj - half, cj + half + 1)
        cols_ = np.mod(cols_, w) if m.projection == "latlong" else np.clip(cols_, 0, w - 1)
        crop = m.luminance[np.ix_(rows_, cols_)]
        im = ax2.imshow(np.log10(np.clip(crop, sky_median_luminance * 1e-2, None)), cmap="magma",
                        interpolation="nearest")
        ax2.contour(m.sun_mask[np.ix_(rows_, cols_)].astype(float), levels=[0.5], colors="cyan",
                    linewidths=1.0)
        fig.colorbar(im, ax=ax2, fraction=0.046, pad=0.02, label="log10 luminance")
        ax2.set_title(f"sun region ({m.sun_pixels} px > {m.threshold:g} x sky median)", fontsize=9)
    else:
        ax2.axis("off")
    ax2.set_xticks([])
    ax2.set_yticks([])


def _sky_numbers_panel(fig, m: SkyMeasurement) -> None:
    ax3 = fig.add_axes([0.40, 0.04, 0.56, 0.25])
    ax3.axis("off")
    lines = [
        f"E_sun (horizontal) = {g(m.sun_irradiance_horizontal)}   E_sun (normal) = {g(m.sun_irradiance_normal)}",
        f"E_sky (horizontal) = {g(m.sky_irradiance_horizontal)}   total = {g(m.total_irradiance_horizontal)}",
        f"mean sky luminance = {g(m.sky_mean_luminance)}   E_sky/pi = {g(m.sky_equivalent_luminance)}",
        f"apparent sun = {g(m.sun_apparent_solid_angle_sr)} sr (upper bound; true 6.79e-5 sr)",
        f"rho: {g(m.sun_sky_luminance_ratio)} (true Omega)   {g(m.sun_sky_luminance_ratio_apparent)} "
        f"(apparent)   {g(m.sun_sky_luminance_ratio_equivalent)} (E_sky/pi, for solve)",
    ]
    if m.sun_clipped:
        lines.append("clipped: " + "; ".join(m.clip_reasons))
    ax3.text(0, 1, "\n".join(lines), va="top", fontsize=9.5, family="monospace")


def plot_measurement(m: SkyMeasurement, rgb, path, *, camera_to_xyz=None) -> Path:
    """Write a PNG: the tone-mapped panorama with the sun found, and a zoom on it.

    Parameters
    ----------
    m
        A measurement made with ``keep_arrays=True``.
    rgb
        (H, W, 3) linear RGB of the panorama [panorama units].
    path
        Destination ``.png``.
    camera_to_xyz
        Unused [-] (the panorama is shown in its own RGB).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = max(m.sky_reference_luminance, 1e-12)
    fig = plt.figure(figsize=(12, 7.2), dpi=100)
    _panorama_panel(fig, m, _tone_mapped(rgb, ref))
    _sun_zoom_panel(fig, m, ref)
    _sky_numbers_panel(fig, m)
    path = Path(path)
    try:
        # Atomic: an interrupted run must not leave half a PNG over the last good plot.
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    except OSError as exc:
        raise _UE(f"cannot write the plot ({exc.strerror or exc})", path=path) from None
    finally:
        plt.close(fig)
    return path


def plot_rows(rows, path, *, title: str = "sunshade batch") -> Path:
    """Draw Ω with its interval, the sun's share and the solar zenith over the capture time.

    The x axis is the capture time where every good row has one (UTC where
    the files record their UTC offset), the input number otherwise.  The
    zenith panel shows the zenith computed from the EXIF time and GPS where
    known, else the zenith each row was solved with.

    Parameters
    ----------
    rows
        Rows from :func:`sunshade.io.rows.read_rows`.
    path
        PNG to write (atomically).
    title
        Figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    flat = latest_rows(rows)
    good = [r for r in flat if r.get("ok") and finite_number(r.get("sun_solid_angle_sr")) is not None]
    times = row_times(good)
    if times is not None:
        order = sorted(range(len(good)), key=lambda i: times[i])
    else:
        order = sorted(range(len(good)), key=lambda i: (good[i].get("index") is None, good[i].get("index") or 0))
    good = [good[i] for i in order]
    x = [times[i] for i in order] if times is not None else list(range(1, len(good) + 1))

    def col(name):
        return np.array([np.nan if finite_number(r.get(name)) is None else finite_number(r.get(name)) for r in good], dtype=float)

    fig = Figure(figsize=(9, 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    failed = len(flat) - sum(1 for r in flat if r.get("ok"))
    fig.suptitle(f"{title}: {len(good)} good rows" + (f", {failed} failed" if failed else ""))
    om, lo, hi = col("sun_solid_angle_sr"), col("sun_solid_angle_ci95_lo_sr"), col("sun_solid_angle_ci95_hi_sr")
    ax = axes[0]
    if good:
        yerr = np.vstack([np.where(np.isfinite(lo), om - lo, 0), np.where(np.isfinite(hi), hi - om, 0)])
        ax.errorbar(x, om, yerr=np.clip(yerr, 0, None), fmt="o", ms=3, lw=0.8, capsize=2,
                    label="measured, 95 % interval")
    ax.axhline(float(true_sun_solid_angle()), color="tab:orange", ls="--", lw=1, label="true sun (1 au)")
    ax.set_ylabel("sun solid angle Ω [sr]")
    ax.legend(loc="best", fontsize="small")
    ax = axes[1]
    ax.plot(x, 100 * col("sun_fraction"), "o-", ms=3, lw=0.8, color="tab:green")
    ax.set_ylabel("sun's share of lit [%]")
    ax = axes[2]
    zen_exif = col("exif_solar_zenith_deg")
    if good and np.isfinite(zen_exif).any():
        ax.plot(x, zen_exif, "o-", ms=3, lw=0.8, color="tab:red", label="from EXIF time and GPS")
    if good:
        ax.plot(x, col("sun_zenith_deg"), ".", ms=3, color="tab:gray", label="used in the solve")
        ax.legend(loc="best", fontsize="small")
    ax.set_ylabel("solar zenith [°]")
    ax.set_xlabel("capture time (UTC)" if times is not None and times and times[0].tzinfo is not None
                  else "capture time" if times is not None else "input")
    if not good:
        axes[0].text(0.5, 0.5, "no good rows", transform=axes[0].transAxes, ha="center", va="center")
    if times is not None:
        fig.autofmt_xdate()
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path
