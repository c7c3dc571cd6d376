"""The plot of a measured RAW bracket: the merged HDR, the image circle, the horizon and the sun.

matplotlib is imported only when a plot is drawn.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sunshade.app.sky import SkyMeasurement
from sunshade.errors import UnreadableFileError
from sunshade.io.atomic import atomic_path
from sunshade.io.hdrout import camera_to_rec709
from sunshade.report.format import g

__all__ = [
    "plot_bracket",
]


def _display(rgb, camera_to_xyz, ref: float) -> np.ndarray:
    x = np.clip(camera_to_rec709(rgb, camera_to_xyz) * np.float32(0.25 / max(ref, 1e-12)), 0, None)
    x = x / (1.0 + x)  # Reinhard: the sun stays white, the sky keeps its detail
    return np.clip(x, 0, 1) ** (1 / 2.2)


def _overlays(ax, m: SkyMeasurement, grid) -> None:
    from matplotlib.patches import Circle

    circle = (m.bracket or {}).get("circle") or {}
    tile = float((m.bracket or {}).get("tile_px", 1))
    if "cx_px" in circle:
        ax.add_patch(Circle((circle["cx_px"] / tile, circle["cy_px"] / tile), circle["radius_px"] / tile,
                            fill=False, ec="cyan", lw=1.0, ls="--"))
        ax.text(2, 2, f"image circle ({circle['source']})", color="cyan", fontsize=8, va="top")
    zen = np.where(np.isfinite(grid.zenith), grid.zenith, np.nan)
    if np.nanmax(zen) > np.pi / 2 - 1e-3:
        ax.contour(np.rad2deg(zen), levels=[90.0], colors="orange", linewidths=1.2)
        ax.text(2, 14, "horizon (ground beyond it excluded)", color="orange", fontsize=8, va="top")
    if m.sun_found:
        cx, cy = m.sun_centroid_px
        ax.contour(m.sun_mask.astype(float), levels=[0.5], colors="red", linewidths=1.0)
        r = max(4.0, 0.03 * m.shape[1])
        ax.add_patch(Circle((cx, cy), r, fill=False, ec="red", lw=1.5))
        ax.annotate(f"sun: elevation {90 - m.sun_zenith_deg:.2f}°, azimuth {m.sun_azimuth_deg:.2f}°"
                    + ("  [clipped]" if m.sun_clipped else ""), (cx, cy), xytext=(cx + 2 * r, cy - 2 * r),
                    color="yellow", fontsize=9, arrowprops=dict(arrowstyle="-", color="yellow"))


def _numbers(m: SkyMeasurement) -> str:
    lines = [f"E_sun (horizontal) = {g(m.sun_irradiance_horizontal)} lx   "
             f"E_sky = {g(m.sky_irradiance_horizontal)} lx   sun share = {g(m.sun_fraction)}",
             f"rho = {g(m.sun_sky_luminance_ratio)} (true Omega)   {g(m.sun_sky_luminance_ratio_equivalent)} "
             "(E_sky/pi, for solve)" + ("   LOWER BOUND: sun clipped in every frame"
                                        if m.sun_clipped and m.sun_fill_factor is None else "")]
    for i, f in enumerate((m.bracket or {}).get("frames", [])):
        ex = f["exposure"]
        lines.append(f"frame {i}: {Path(f['path']).name}  t = {g(ex['exposure_time_s'])} s  ND {g(f['nd_stops'])}  "
                     f"clipped {100 * f['clipped_fraction']:.2f} %  near black {100 * f['near_black_fraction']:.1f} %"
                     f"  used {100 * f['used_fraction']:.1f} %  energy {100 * f['energy_share']:.1f} %")
    lines += [f"not the sun: {w}" for w in m.not_sun]
    return "\n".join(lines)


def plot_bracket(m: SkyMeasurement, rgb, grid, path, *, camera_to_xyz) -> Path:
    """Write a PNG of a measured bracket: merged HDR (tone-mapped), circle, horizon, sun, frames.

    Parameters
    ----------
    m
        The measurement, made with ``keep_arrays=True``.
    rgb
        (H, W, 3) merged camera RGB [cd m⁻²].
    grid
        Its :class:`sunshade.physics.skygrid.SkyGrid`.
    path
        Destination ``.png``.
    camera_to_xyz
        (3, 3) camera RGB → XYZ [1].
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = m.shape
    fig = plt.figure(figsize=(11, 9.5), dpi=100)
    ax = fig.add_axes([0.03, 0.3, 0.94, 0.66])
    ax.imshow(_display(rgb, camera_to_xyz, m.sky_reference_luminance), interpolation="bilinear")
    _overlays(ax, m, grid)
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"{Path(m.path).name if m.path else 'bracket'}: merged HDR ({m.projection}, "
                 f"{m.fov_deg:g}°)", fontsize=10)
    ax3 = fig.add_axes([0.03, 0.01, 0.94, 0.27])
    ax3.axis("off")
    ax3.text(0, 1, _numbers(m), va="top", fontsize=8.5, family="monospace")
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    except OSError as exc:
        raise UnreadableFileError(f"cannot write the plot ({exc.strerror or exc})", path=path) from None
    finally:
        plt.close(fig)
    return path
