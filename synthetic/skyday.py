r"""A synthetic day: a sky bracket and a shadow pair under the same sun and sky.

The closed loop of the shadow method with nothing assumed: a fisheye RAW
bracket of the sky (:func:`sunshade.synthetic.skybracket.render_sky_bracket`,
a CIE general sky and the true solar disc) and a lit/shadow pair of grey
ground (:func:`sunshade.synthetic.make.make_pair`) lit by that same sky,
both through the same :class:`sunshade.synthetic.camera.CameraModel`.
``sunshade sky`` measures ρ from the bracket and ``sunshade solve`` turns
the pair's :math:`k` and that ρ into Ω, to compare with the true sun's.

The ground is Lambertian and horizontal, so it does not see how the sky's
radiance is spread over the hemisphere, only its horizontal irradiance:
:math:`E_{lit} = L_{sun}\Omega\cos\theta_z + E_{sky}` and
:math:`E_{shadow} = V E_{sky}`, with :math:`E_{sky}` the CIE sky's whole
irradiance (:func:`sunshade.synthetic.skybracket.sky_truth`, integrated on a
fine latitude-longitude grid).  The pair is therefore rendered exactly by
the uniform sky of the same irradiance, :math:`L_{eq} = E_{sky}/\pi`, and
the sun's luminance over it, :math:`\rho_{eq} = L_{sun}/L_{eq}` — the
``sun_sky_luminance_ratio_equivalent`` that ``sunshade sky`` reports, the ρ
for which ``solve``'s :math:`\Omega = (kV - 1)\pi/(\rho\cos\theta_z)` is
exact.  The mean-luminance ρ (``sun_sky_luminance_ratio``) is the seed's
uniform-sky quantity; under a clear CIE sky it differs from
:math:`\rho_{eq}` by the sky's uniformity :math:`E_{sky}/(\pi\bar L)` and
gives Ω that much off.  ``V`` here is the shadow's share of the sky's
irradiance (the radiance-weighted view factor; 1 for a shadow that hides
only the sun).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from sunshade.physics.colours import SKY_CCT_K, SUN_CCT_K
from sunshade.physics.radiometry import true_sun_solid_angle
from sunshade.synthetic import writers
from sunshade.synthetic.make import make_pair, parse_formats
from sunshade.synthetic.skybracket import SkyBracketSpec, render_sky_bracket

__all__ = [
    "RHO_KEY",
    "render_sky_day",
]

#: The key of ``sunshade sky --json`` to give ``sunshade solve --sun-sky-ratio`` (module docstring).
RHO_KEY = "sun_sky_luminance_ratio_equivalent"


def render_sky_day(outdir, sky: SkyBracketSpec | None = None, *, size=(640, 480),
                   sky_view_factor: float = 1.0, **pair_options) -> dict:
    """Write ``sky/`` (the bracket), ``ground/`` (lit and shadow) and ``truth.json``.

    Parameters
    ----------
    outdir
        Folder to write into (created).
    sky
        The sky and its bracket; its camera, noise and seed shoot the ground
        too.  A None CCT becomes the pipeline's nominal sun and sky colour
        (5500 K, 12000 K), which the pair needs on the daylight locus.
    size
        The ground photos' (width, height) [px].
    sky_view_factor
        The shadow's share of the sky's irradiance [1], in (0, 1].
    **pair_options
        Other arguments of :func:`sunshade.synthetic.make.make_pair` for the
        ground (``exposure``, ``shadow_exposure``, ``formats``, ``albedo``,
        ``texture_amplitude`` …); the light, the camera, the noise and the seed
        are the sky's.

    Returns
    -------
    dict
        The day's truth (as written): the true Ω, the ρ to give ``solve``
        (``rho_for_solve``, the sky's ``sun_sky_luminance_ratio_equivalent``)
        and the mean-luminance ρ beside it, the sun's zenith, the pair's
        :math:`k`, and the paths.

    Raises
    ------
    ValueError
        A scene option that sets the light (it is the sky's), or one out of range.
    """
    sky = SkyBracketSpec() if sky is None else sky
    sky = replace(sky, sun_cct_k=SUN_CCT_K if sky.sun_cct_k is None else sky.sun_cct_k,
                  sky_cct_k=SKY_CCT_K if sky.sky_cct_k is None else sky.sky_cct_k)
    light = {"sun_sky_luminance_ratio", "sky_luminance_cd_m2", "sun_zenith_deg", "sun_solid_angle_sr",
             "sun_cct_k", "sky_cct_k", "sky_view_factor", "camera", "noise", "seed", "params"} & set(pair_options)
    if light:
        raise ValueError(f"{', '.join(sorted(light))}: a day's light, camera and seed are its sky's (set "
                         "them in the SkyBracketSpec)")
    formats = pair_options.pop("formats", ("dng",))
    outdir = Path(outdir)
    paths, sky_truth = render_sky_bracket(sky, outdir / "sky")
    e_sky = sky_truth["sky_irradiance_horizontal"]
    omega = float(true_sun_solid_angle())
    # The uniform sky of the same horizontal irradiance lights a horizontal ground exactly alike.
    ground = make_pair(outdir / "ground", formats=formats, camera=sky.camera, size=size,
                       noise=sky.noise, seed=sky.seed + 1, sun_solid_angle_sr=omega,
                       sun_sky_luminance_ratio=sky_truth["sun_sky_luminance_ratio_equivalent"],
                       sky_luminance_cd_m2=e_sky / math.pi, sun_zenith_deg=sky.sun_zenith_deg,
                       sun_cct_k=sky.sun_cct_k, sky_cct_k=sky.sky_cct_k, sky_view_factor=sky_view_factor,
                       **pair_options)
    lit = ground["images"]["lit"]["files"]
    shadow = ground["images"]["shadow"]["files"]
    first = parse_formats(formats)[0]
    truth = {
        "kind": "day",
        "sun_solid_angle_sr": omega,
        "sun_zenith_deg": sky.sun_zenith_deg,
        "sun_azimuth_deg": sky.sun_azimuth_deg,
        "sky_type": sky.sky_type,
        "rho_key": RHO_KEY,
        "rho_for_solve": sky_truth["sun_sky_luminance_ratio_equivalent"],
        "rho_mean_sky": sky_truth["sun_sky_luminance_ratio"],
        "sky_uniformity": sky_truth["sun_sky_luminance_ratio"] / sky_truth["sun_sky_luminance_ratio_equivalent"],
        "sky_view_factor": sky_view_factor,
        "ratio_lit_shadow": ground["ratio_lit_shadow"],
        "sun_cct_k": sky.sun_cct_k,
        "sky_cct_k": sky.sky_cct_k,
        "sky_files": [f"sky/{p.name}" for p in paths],
        "nd": {f"sky/{k}": v for k, v in sky_truth["nd"].items()},
        "lit": f"ground/{lit[first]}",
        "shadow": f"ground/{shadow[first]}",
        "projection": sky.projection,
        "fov_deg": sky.fov_deg,
        "sky": sky_truth,
        "files": ["sky/", "ground/", "truth.json"],
    }
    writers.write_json(outdir / "truth.json", truth)
    return truth
