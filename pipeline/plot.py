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

import numpy as np

from pipeline.errors import UsageError

__all__ = ["plot_solution", "summary_lines"]

#: Longest side of the displayed image [display cells]; masks are thinned to it.
_MAX_DISPLAY = 900


def _g(x, digits=4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def summary_lines(sol) -> list[str]:
    """The numbers printed on the plot, one short line each.

    Parameters
    ----------
    sol
        A :class:`pipeline.solve.Solution`.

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
        f"k = E_lit / E_shadow = {_g(s.ratio_lit_shadow, 5)}   {conf} [{_g(k0, 5)}, {_g(k1, 5)}]",
        f"sun share of the lit light = {100 * s.sun_fraction:.1f} %",
        f"sun solid angle = {_g(s.sun_solid_angle_sr)} sr   {conf} [{_g(o0)}, {_g(o1)}] (data)",
    ]
    if s.sun_solid_angle_ci_rho_sr:
        r0, r1 = s.sun_solid_angle_ci_rho_sr
        t0, t1 = s.sun_solid_angle_ci_total_sr
        lines.append(f"   rho sigma {100 * p.sun_sky_ratio_sigma:g} %: [{_g(r0)}, {_g(r1)}] sr;"
                     f" combined [{_g(t0)}, {_g(t1)}] sr")
    lines += [
        f"angular diameter = {s.sun_angular_diameter_deg:.4f} deg   [{_g(d0)}, {_g(d1)}] deg",
        f"true sun: {_g(s.true_sun_solid_angle_sr)} sr, {s.true_sun_angular_diameter_deg:.3f} deg;"
        f" measured / true = {_g(s.sun_solid_angle_sr / s.true_sun_solid_angle_sr, 3)}",
        f"rho = {_g(p.sun_sky_ratio)}, zenith {p.zenith_deg:.4g} deg, V = {p.sky_view_factor:g}",
    ]
    if sol.truth and sol.truth.get("sun_solid_angle_sr"):
        t = sol.truth
        lines.append(f"ground truth: {_g(t['sun_solid_angle_sr'])} sr; error "
                     f"{t.get('sun_solid_angle_error_percent', float('nan')):+.2f} %")
    seg = (sol.extra or {}).get("segmentation")
    if seg:
        ex = seg["samples_excluded"]
        lines += [
            "",
            f"Otsu threshold log10 L = {seg['threshold_log10_luminance']:.3f}; classes "
            f"x{seg['class_contrast']:.2f} apart",
            f"penumbra 10-90 % = {_g(seg['penumbra_width_10_90_px'], 3)} px ({seg['penumbra_margin_source']}"
            " margins)",
            f"margins {seg['penumbra_margin_px']:.1f} px lit / {seg['penumbra_margin_shadow_px']:.1f} px "
            f"shadow; bands {seg['band_px']:g} px deep",
            f"{seg['pairs']} edge pairs ({seg['tile_px']:g}-px tiles), "
            f"{seg['pairs_rejected_outliers']} outliers, {ex.get('pairs_dropped_clipped', 0)} clipped",
            f"interval widened x{seg.get('interval_inflation') or 1:.2f} for texture between pairs",
            "excluded samples: " + ", ".join(
                f"{v} {k.replace('_', ' ')}" for k, v in ex.items()
                if v and k in ("border", "specular", "clipped", "floor", "nonfinite")),
        ]
        if seg.get("global_means_ratio"):
            lines.append(f"global means would give k = {_g(seg['global_means_ratio'], 5)}")
    colours = (sol.extra or {}).get("colours")
    if colours:  # --colour: the CCT of each illumination (pipeline.colours)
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
    h, w = seg.shadow.shape
    u = seg.unit
    extent = (0, w * u, h * u, 0)
    logl = seg.log_luminance
    st = _stride(logl.shape)
    _show_log(ax, logl[::st, ::st], extent)
    ms = _stride(seg.shadow.shape)
    handles = [
        _outline(ax, seg.shadow[::ms, ::ms], extent, "#00e5ff", "shadow edge (detected)", width=1.0,
                 style="dashed"),
        _outline(ax, seg.lit_band[::ms, ::ms], extent, "#b6ff3b", "lit band (measured)"),
        _outline(ax, seg.shadow_band[::ms, ::ms], extent, "#3b8bff", "shadow band (measured)"),
    ]
    if seg.border_px > 0:
        from matplotlib.patches import Rectangle

        b = seg.border_px
        ax.add_patch(Rectangle((b, b), w * u - 2 * b, h * u - 2 * b, fill=False, ec="white", lw=0.6,
                               ls=":"))
    ax.legend(handles=[x for x in handles if x is not None], loc="lower right", fontsize=7.5,
              framealpha=0.7)
    ax.set_title(f"{Path(seg.path).name}: log-luminance, regions measured", fontsize=10)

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


def _read_log(path, settings):
    """log10 camera luminance on the sample grid of one image, and the sample side [px]."""
    from pipeline.decode import read_image
    from pipeline.luminance import camera_to_luminance, samples

    img = read_image(path, max_megapixels=settings.max_megapixels, colourspace=settings.colourspace)
    s = samples(img, None, clip_threshold=settings.clip_threshold)
    y = camera_to_luminance(s.rgb, img.camera_to_xyz.astype(np.float32))
    positive = y > 0
    logl = np.where(positive, np.log10(np.where(positive, y, 1.0)), np.nan).astype(np.float32)
    img.release()
    return logl, s.unit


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
            cache[reg.path] = _read_log(reg.path, sol.settings)
        logl, u = cache[reg.path]
        h, w = logl.shape
        extent = (0, w * u, h * u, 0)
        col = 0 if same else i
        if col not in image_axes:
            ax = fig.add_subplot(gs[:, col])
            st = _stride(logl.shape)
            _show_log(ax, logl[::st, ::st], extent)
            ax.set_title(Path(reg.path).name + ("" if same else f" ({name})"), fontsize=10)
            image_axes[col] = ax
        ax = image_axes[col]
        if mask is not None:
            ms = _stride(mask.shape)
            handle = _outline(ax, mask[::ms, ::ms], extent, colours[name], f"{name} (auto region)")
            if handle is not None:
                ax.add_line(handle)
        else:
            x, y, rw, rh = reg.roi if reg.roi is not None else (0, 0, w * u, h * u)
            ax.add_patch(Rectangle((x, y), rw, rh, fill=False, ec=colours[name], lw=2.0,
                                   label=name + ("" if reg.roi is not None else " (whole frame)")))
            mask = _rect_mask(logl.shape, reg.roi, u)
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


def plot_solution(sol, path) -> Path:
    """Write the picture of a :class:`pipeline.solve.Solution` as a PNG.

    Parameters
    ----------
    sol
        The solution; automatic regions carry their
        :class:`pipeline.segment.Segmentation` in ``sol.artifacts``.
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

    out = Path(path)
    if out.suffix.lower() != ".png":
        raise UsageError(f"--plot {path}: give a file name ending in .png")
    if not out.parent.exists():
        raise UsageError(f"--plot {path}: folder {out.parent} does not exist; create it first")
    fig = Figure(figsize=(15, 8.6), dpi=110)
    FigureCanvasAgg(fig)
    art = getattr(sol, "artifacts", None) or {}
    seg = art.get("segmentation")
    if seg is not None:
        _plot_auto(fig, sol, seg)
    else:
        _plot_regions(fig, sol)
    fig.suptitle("sunshade: the sun's solid angle from a shadow", fontsize=12)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        fig.savefig(tmp, format="png")
        os.replace(tmp, out)
    except OSError as exc:
        raise UsageError(f"--plot {path}: cannot write ({exc.strerror})") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return out
