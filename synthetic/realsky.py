"""Scenes under the real sky: a sun anywhere, a tilted surface, a CIE sky, coloured light, a tone-mapped JPEG.

The same textured grey target as :func:`sunshade.synthetic.scene.render_pair`, fully
lit and fully shadowed, but the illuminances come from the general model of
:mod:`sunshade.physics.skymodel` (the same integrals the solver uses, so a round trip
tests the pipeline, not the quadrature)::

    E_lit    = L_sun Omega (cos i + g cos z) + Lbar (D_sky + g D_h)
    E_shadow = L_sun Omega g cos z           + Lbar (V D_sky + g D_h)

with Lbar the sky's mean luminance and rho = L_sun / Lbar.  The direct sun has
the chromaticity of ``sun_cct_k``, the sky light ``sky_cct_k``, and light
reflected by the grey ground the colour of the global horizontal light.

For display-referred output the linear BT.709 frame is encoded with a
camera-like tone curve (:func:`sunshade.physics.tone.filmic_encode`: exposure gain,
shoulder, sRGB) instead of the plain sRGB curve that a naive decoder assumes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sunshade.image.exposure import Exposure
from sunshade.physics import radiometry
from sunshade.physics.skymodel import diffuse_factors
from sunshade.physics.tone import srgb_encode
from sunshade.synthetic import writers
from sunshade.synthetic.camera import exposure_truth, get_camera
from sunshade.synthetic.scene import (
    CCT_to_xy,
    Frame,
    Illumination,
    SceneParams,
    albedo_map,
    xy_to_XYZ,
)

__all__ = [
    "write_tone_mapped_jpeg",
    "write_response_file",
    "render_realsky_pair",
]


def write_tone_mapped_jpeg(path, rgb, *, encode, quality: int = 98, attributes: dict | None = None) -> Path:
    """Write 8-bit JPEG from linear RGB [1] through the code-value curve ``encode``."""
    import OpenImageIO as oiio

    rgb = np.asarray(rgb, dtype=np.float64)
    pixels = np.rint(np.clip(encode(np.maximum(rgb, 0.0)), 0.0, 1.0) * 255.0).astype(np.uint8)
    attrs = {"Compression": f"jpeg:{int(quality)}", "oiio:ColorSpace": "sRGB"}
    attrs.update(attributes or {})
    return writers.oiio_write(Path(path), pixels, "jpeg", oiio.UINT8, attrs)


def write_response_file(path, encode, *, n: int = 256) -> Path:
    """Tabulate a curve as a measured response would be: code value 0-255, linear value.

    The code value of each linear level is measured through ``encode``
    (as a grey-step chart would), so the file holds what a user could measure.
    """
    lin = np.geomspace(1e-4, 1.0, n)
    lin = np.concatenate([[0.0], lin])
    codes = np.clip(encode(lin), 0.0, 1.0) * 255.0
    keep = np.concatenate([[True], np.diff(codes) > 1e-9])
    lines = ["# code_value linear_value (synthetic camera, sunshade tests)"]
    lines += [f"{c:.6f} {v:.9g}" for c, v in zip(codes[keep], lin[keep])]
    p = Path(path)
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def render_realsky_pair(outdir, *, sun_zenith_deg: float, sun_azimuth_deg: float = 180.0,
                        surface_tilt_deg: float = 0.0, surface_azimuth_deg: float = 180.0,
                        sky: str = "uniform", sky_view_factor: float = 1.0, ground_albedo: float = 0.2,
                        sun_sky_luminance_ratio: float = 300_000.0, sun_solid_angle_sr: float | None = None,
                        sky_mean_luminance_cd_m2: float = 5000.0, sun_cct_k: float = 5500.0,
                        sky_cct_k: float = 12000.0, size=(160, 120), noise: str = "low", seed: int = 0,
                        formats=("dng",), jpeg_encode=None, target_level: float = 0.35,
                        texture_amplitude: float = 0.05, camera="canon-eos-5d-mark-ii") -> dict:
    """Render and write a lit/shadow pair under the general model; return its truth.

    Parameters
    ----------
    outdir
        Output folder (created); files ``lit.dng``/``shadow.dng`` and/or
        ``lit.jpg``/``shadow.jpg``.
    sun_zenith_deg, sun_azimuth_deg
        Solar position [°] (azimuth clockwise from north).
    surface_tilt_deg, surface_azimuth_deg
        Surface tilt [°] and the azimuth it faces [°].
    sky
        ``"uniform"`` or a CIE type name (``"cie-12"``, ``"cie-clear"`` ...).
    sky_view_factor
        :math:`V` of the shadowed point [1].
    ground_albedo
        Albedo of the ground the tilted surface sees [1].
    sun_sky_luminance_ratio
        :math:`\\rho = L_{sun}/\\bar L` [1].
    sun_solid_angle_sr
        :math:`\\Omega` [sr]; default the true sun at 1 AU.
    sky_mean_luminance_cd_m2
        :math:`\\bar L` [cd m⁻²].
    sun_cct_k, sky_cct_k
        CIE daylight CCT of the direct sun and of the sky light [K].
    size
        (width, height) [px].
    noise, seed
        Camera noise mode and random seed.
    formats
        Any of ``"dng"`` and ``"jpeg"``.
    jpeg_encode
        Code-value curve for the JPEG (linear [1] → code [1]); default sRGB.
    target_level
        Lit mean as a fraction of the white level [1] (sets one exposure for both).
    texture_amplitude
        Relative albedo texture [1].
    camera
        Camera preset name.

    Returns
    -------
    dict
        Truth: ``ratio_lit_shadow``, ``sun_solid_angle_sr``,
        ``sun_sky_luminance_ratio``, ``incidence_deg``, ``geometry`` and the
        illuminances and colours of every component.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    omega = float(radiometry.true_sun_solid_angle(1.0)) if sun_solid_angle_sr is None else float(sun_solid_angle_sr)
    g = diffuse_factors(sun_zenith_deg, sun_azimuth_deg, sky=sky, surface_tilt_deg=surface_tilt_deg,
                        surface_azimuth_deg=surface_azimuth_deg, sky_view_factor=sky_view_factor,
                        ground_albedo=ground_albedo)
    lbar = float(sky_mean_luminance_cd_m2)
    l_sun = sun_sky_luminance_ratio * lbar
    cos_z = math.cos(math.radians(sun_zenith_deg))
    sun_xy, sky_xy = CCT_to_xy(sun_cct_k), CCT_to_xy(sky_cct_k)
    sun_direct = xy_to_XYZ(sun_xy, l_sun * omega * g.cos_incidence)
    sky_on_surface = xy_to_XYZ(sky_xy, lbar * g.sky_diffuse_tilted)
    # The grey ground reflects the global horizontal light, with its colour.
    global_h = xy_to_XYZ(sun_xy, l_sun * omega * cos_z) + xy_to_XYZ(sky_xy, lbar * g.sky_diffuse_horizontal)
    ground = g.ground_factor * global_h
    diffuse_lit = sky_on_surface + ground
    diffuse_shadow = sky_view_factor * sky_on_surface + ground
    params = SceneParams(size=tuple(size), texture_amplitude=texture_amplitude, albedo_gradient=0.0,
                         sun_cct_k=sun_cct_k, sky_cct_k=sky_cct_k)
    rng = np.random.default_rng(seed)
    g_tex, g_lit, g_sh = rng.spawn(3)
    albedo, _, _ = albedo_map(params, g_tex)
    cam = get_camera(camera)
    tint = np.ones(3)
    l_lit = float(np.max(albedo)) * float(sun_direct[1] + diffuse_lit[1]) / math.pi
    exposure = Exposure(exposure_time_s=target_level * cam.saturation_luminance_exposure / (l_lit * 100 / 64),
                        f_number=8.0, iso=100.0)

    def light(direct, diffuse):
        return Illumination(sun_xy, sky_xy, float(direct[1]), float(diffuse[1]), direct, diffuse)

    lit = Frame(albedo, 1.0, 1.0, tint, light(sun_direct, diffuse_lit), exposure)
    shadow = Frame(albedo, 0.0, 1.0, tint, light(np.zeros(3), diffuse_shadow), exposure)
    files = []
    for name, frame, gen in (("lit", lit, g_lit), ("shadow", shadow, g_sh)):
        if "dng" in formats:
            frame.expose(cam, noise=noise, rng=gen)
            neutral = cam.neutral(frame.light.E_sun_XYZ + frame.light.E_sky_XYZ)
            writers.write_dng(outdir / f"{name}.dng", frame.mosaic, cam, exposure, as_shot_neutral=neutral)
            files.append(f"{name}.dng")
        if "jpeg" in formats:
            attrs = writers.exposure_attributes(exposure)
            write_tone_mapped_jpeg(outdir / f"{name}.jpg", frame.rgb(cam),
                                   encode=jpeg_encode or srgb_encode, attributes=attrs)
            files.append(f"{name}.jpg")
    E_lit = float(sun_direct[1] + diffuse_lit[1])
    E_sh = float(diffuse_shadow[1])
    sky_xyz = diffuse_lit
    return {
        "files": files,
        "ratio_lit_shadow": E_lit / E_sh,
        "sun_solid_angle_sr": omega,
        "sun_sky_luminance_ratio": float(sun_sky_luminance_ratio),
        "sun_zenith_deg": float(sun_zenith_deg),
        "sun_azimuth_deg": float(sun_azimuth_deg),
        "incidence_deg": g.incidence_deg,
        "geometry": g.as_dict(),
        "illuminance_lit_lx": E_lit,
        "illuminance_shadow_lx": E_sh,
        "illuminance_direct_sun_lx": float(sun_direct[1]),
        "sun_cct_k": float(sun_cct_k),
        "sky_cct_k": float(sky_cct_k),
        "sun_xy": list(sun_xy),
        "sky_xy": list(sky_xy),
        "lit_XYZ": [float(v) for v in sun_direct + diffuse_lit],
        "shadow_XYZ": [float(v) for v in diffuse_shadow],
        "sky_on_lit_XYZ": [float(v) for v in sky_xyz],
        "exposure": exposure_truth(exposure),
    }
