"""Synthetic sky brackets with known answers: a fisheye camera under a CIE sky and the sun.

A fisheye (any :data:`sunshade.physics.skygrid.PROJECTIONS` lens but
latlong) looks up, or tilted, at a CIE general sky (type 12 clear, type 5
uniform, any type 1-15) with the sun's disc of the true solar solid angle,
spread by the lens's point-spread function (a Gaussian of ``psf_px``) and
conserved exactly in flux.  Below the horizon is a grey ground.  Each frame
of the bracket is recorded through :class:`sunshade.synthetic.camera.CameraModel`
(its colour matrix, black and white levels, shot and read noise, clipping)
and written as a DNG with its exposure; the shortest frames can carry an ND
filter, and the lens's falloff with the GainMaps that undo it.

The truth is integrated independently of the measurement's lens grid: the
sky on a fine latitude-longitude grid (exact band integrals), the sun as
:math:`L_{sun}\\Omega_{sun}\\cos\\theta_z`.

References
----------
.. [1] CIE S 011/E:2003, Spatial distribution of daylight — CIE standard
   general sky (:func:`sunshade.physics.skymodel.cie_relative_luminance`).
.. [2] Stumpfel, J. et al. "Direct HDR capture of the sun and sky",
   Afrigraph 2004 (a bracket with ND filters on the shortest frames).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sunshade.image.exposure import Exposure
from sunshade.physics.radiometry import true_sun_solid_angle
from sunshade.physics.skygrid import camera_rotation, latlong_grid, lens_directions
from sunshade.physics.skymodel import cie_relative_luminance
from sunshade.synthetic import writers
from sunshade.synthetic.camera import SATURATION_LUMINANCE_EXPOSURE, get_camera
from sunshade.synthetic.lens import phone_gain_maps, relative_illumination
from sunshade.synthetic.scene import CCT_to_xy, xy_to_XYZ

__all__ = [
    "FASTEST_SHUTTER_S",
    "SkyBracketSpec",
    "render_sky_bracket",
    "sky_truth",
]

#: The shortest exposure a camera's shutter gives [s].
FASTEST_SHUTTER_S = 1.0 / 8000

_SKY_XY = (0.2800, 0.2950)   # a blue sky
_SUN_XY = (0.3330, 0.3450)   # the direct sun, near 5500 K
_GROUND_XY = (0.3300, 0.3400)


@dataclass(frozen=True)
class SkyBracketSpec:
    """What a synthetic sky bracket shows and how it is shot.

    Attributes
    ----------
    width, height
        Frame size [px] (even); the image circle is inscribed, centred.
    projection, fov_deg
        Lens projection and field of view across the circle [text, °].
    sun_zenith_deg, sun_azimuth_deg
        The sun [°] (azimuth clockwise from north; the top of the frame is north).
    sky_type
        CIE general sky type [1] (12 clear, 5 uniform).
    zenith_luminance
        The sky's zenith luminance [cd m⁻²].
    sun_luminance
        The sun's disc luminance [cd m⁻²].
    ground_luminance
        The ground below the horizon [cd m⁻²].
    frames, stops
        Frames in the bracket and the spacing between them [1, EV].
    sky_level
        Longest frame: the zenith at this fraction of full scale [1] (more when the
        shortest frame would need a shutter faster than 1/8000 s).
    nd_stops
        ND filter on the shortest frame [EV]; None: enough for the sun's peak
        at about half of full scale (0 when it already is).
    f_number, iso
        Aperture and ISO of every frame [1].
    psf_px
        Gaussian sigma of the lens's spread of the sun [px].
    noise
        ``"none"`` or ``"iso"`` (shot and read noise).
    camera
        Camera preset name.
    falloff_corner
        Relative illumination at the frame's corners, with GainMaps that
        undo it written in each DNG; None for a lens without falloff [1].
    tilt_deg, tilt_azimuth_deg
        Camera tilt from the zenith and its azimuth [°].
    sun_cct_k, sky_cct_k
        Daylight-locus CCT of the sun and of the sky [K]; None: the fixed
        chromaticities of a blue sky and a 5500 K-like sun (x, y) below.
    seed
        Random seed.
    """

    width: int = 768
    height: int = 512
    projection: str = "equisolid"
    fov_deg: float = 180.0
    sun_zenith_deg: float = 35.0
    sun_azimuth_deg: float = 135.0
    sky_type: int = 12
    zenith_luminance: float = 5000.0
    sun_luminance: float = 1.6e9
    ground_luminance: float = 3000.0
    frames: int = 3
    stops: float = 3.0
    sky_level: float = 0.25
    nd_stops: float | None = None
    f_number: float = 8.0
    iso: float = 100.0
    psf_px: float = 1.5
    noise: str = "iso"
    camera: str = "canon-eos-5d-mark-ii"
    falloff_corner: float | None = None
    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0
    sun_cct_k: float | None = None
    sky_cct_k: float | None = None
    seed: int = 0

    def sun_chromaticity(self) -> tuple[float, float]:
        """The sun's chromaticity [1]."""
        return _SUN_XY if self.sun_cct_k is None else CCT_to_xy(self.sun_cct_k)

    def sky_chromaticity(self) -> tuple[float, float]:
        """The sky's chromaticity [1] (the whole sky one colour)."""
        return _SKY_XY if self.sky_cct_k is None else CCT_to_xy(self.sky_cct_k)

    def exposure_times_s(self) -> list[float]:
        """Longest first [s]: the zenith at ``sky_level`` in the longest frame, unless that
        puts the shortest below a shutter's 1/8000 s; then the shortest is 1/8000 s."""
        t0 = self.sky_level * SATURATION_LUMINANCE_EXPOSURE * self.f_number ** 2 / (
            self.iso * self.zenith_luminance)
        t0 = max(t0, FASTEST_SHUTTER_S * 2.0 ** (self.stops * (self.frames - 1)))
        return [t0 * 2.0 ** (-self.stops * i) for i in range(self.frames)]

    def nd(self) -> float:
        """ND filter on the shortest frame [EV]."""
        if self.nd_stops is not None:
            return float(self.nd_stops)
        t = self.exposure_times_s()[-1]
        # The spread sun's peak is well below the disc's luminance: the PSF's peak share.
        peak = self.sun_luminance * _psf_peak_fraction(self)
        level = peak * t * self.iso / self.f_number ** 2 / SATURATION_LUMINANCE_EXPOSURE
        return max(0.0, math.ceil(math.log2(level / 0.5))) if level > 0.5 else 0.0


def _psf_peak_fraction(spec) -> float:
    """Peak luminance of the spread sun over the disc's [1] (about: the disc's area over the blur's)."""
    r_disc_rad = math.acos(1 - float(true_sun_solid_angle()) / (2 * math.pi))
    R = min(spec.width, spec.height) / 2
    px_rad = math.radians(spec.fov_deg) / (2 * R)
    r_px = r_disc_rad / px_rad
    s2 = spec.psf_px ** 2 + (r_px / 2) ** 2
    return min(1.0, math.pi * r_px ** 2 / (2 * math.pi * s2))


def sky_truth(spec: SkyBracketSpec, *, rows: int = 2048) -> dict:
    """The known answers: the sun's direction, E_sun, E_sky, the sun's share and ρ [cd m⁻², lx, 1]."""
    g = latlong_grid(rows, 2 * rows)
    zen, az = g.zenith[:rows // 2, :], g.azimuth[:rows // 2, :]
    rel = cie_relative_luminance(zen, az, math.radians(spec.sun_zenith_deg),
                                 math.radians(spec.sun_azimuth_deg), spec.sky_type)
    lum = spec.zenith_luminance * rel
    e_sky = float(np.sum(lum * g.cosine_weight[:rows // 2, :]))
    l_mean = float(np.sum(lum * g.solid_angle[:rows // 2, :]) / (2 * math.pi))
    omega = float(true_sun_solid_angle())
    e_sun = spec.sun_luminance * omega * math.cos(math.radians(spec.sun_zenith_deg))
    return {"sun_zenith_deg": spec.sun_zenith_deg, "sun_azimuth_deg": spec.sun_azimuth_deg,
            "sun_irradiance_horizontal": e_sun, "sky_irradiance_horizontal": e_sky,
            "sun_fraction": e_sun / (e_sun + e_sky), "sky_mean_luminance": l_mean,
            "sun_sky_luminance_ratio": spec.sun_luminance / l_mean,
            "sun_sky_luminance_ratio_equivalent": spec.sun_luminance / (e_sky / math.pi),
            "sun_xy": list(spec.sun_chromaticity()), "sky_xy": list(spec.sky_chromaticity()),
            "sun_cct_k": spec.sun_cct_k, "sky_cct_k": spec.sky_cct_k,
            "exposure_times_s": spec.exposure_times_s(), "nd_stops_shortest": spec.nd(),
            "spec": asdict(spec)}


def _lens(spec):
    R = min(spec.width, spec.height) / 2.0
    tilt = camera_rotation(spec.tilt_deg, spec.tilt_azimuth_deg) if spec.tilt_deg else None
    return R, math.radians(spec.fov_deg) / 2, tilt


def _sun_image_xy(spec, R, half, tilt):
    """Image offset (x, y) [px] of the sun's direction, by a fine search of the lens map."""
    sz, sa = math.radians(spec.sun_zenith_deg), math.radians(spec.sun_azimuth_deg)
    target = np.array([math.sin(sz) * math.sin(sa), math.sin(sz) * math.cos(sa), math.cos(sz)])
    best = (0.0, 0.0)
    span = R
    for _ in range(8):
        u = np.linspace(-span, span, 81)
        X, Y = np.meshgrid(best[0] + u, best[1] + u)
        _, zw, aw, _ = lens_directions(X, Y, spec.projection, R, half, 0.0, tilt)
        d = np.stack([np.sin(zw) * np.sin(aw), np.sin(zw) * np.cos(aw), np.cos(zw)], axis=-1)
        k = np.unravel_index(np.argmax(d @ target), X.shape)
        best = (float(X[k]), float(Y[k]))
        span = span / 20
    return best


def _radiance_xyz(spec, R, half, tilt, sun_xy):
    """f(rows, cols) -> (X, Y, Z) [cd m⁻²] of the frame's pixels at full-resolution coordinates."""
    cx, cy = spec.width / 2.0, spec.height / 2.0
    sky_xyz = xy_to_XYZ(spec.sky_chromaticity())
    sun_xyz = xy_to_XYZ(spec.sun_chromaticity())
    ground_xyz = xy_to_XYZ(_GROUND_XY) * spec.ground_luminance
    sz, sa = math.radians(spec.sun_zenith_deg), math.radians(spec.sun_azimuth_deg)
    # The sun's flux (normal irradiance) spread over the pixels by the PSF, conserved exactly.
    r_disc_rad = math.acos(1 - float(true_sun_solid_angle()) / (2 * math.pi))
    sx, sy = sun_xy
    box = int(math.ceil(6 * spec.psf_px + 4))
    bx = np.arange(math.floor(cx + sx) - box, math.floor(cx + sx) + box + 1)
    by = np.arange(math.floor(cy + sy) - box, math.floor(cy + sy) + box + 1)
    BX, BY = np.meshgrid(bx + 0.5 - cx, by + 0.5 - cy)
    _, _, _, jac = lens_directions(BX, BY, spec.projection, R, half, 0.0, tilt)
    r_px = r_disc_rad / (math.radians(spec.fov_deg) / (2 * R))
    s2 = spec.psf_px ** 2 + (r_px / 2) ** 2
    w = np.exp(-((BX - sx) ** 2 + (BY - sy) ** 2) / (2 * s2))
    flux = spec.sun_luminance * float(true_sun_solid_angle())
    sun_l = flux * w / float(np.sum(w * jac))  # Σ L Ω = flux with Ω = jac · 1 px²

    def at(rows, cols):
        X, Y = np.meshgrid(cols + 0.5 - cx, rows + 0.5 - cy)
        _, zw, aw, _ = lens_directions(X, Y, spec.projection, R, half, 0.0, tilt)
        inside = np.hypot(X, Y) <= R if spec.projection != "rectilinear" else np.ones(X.shape, bool)
        up = inside & (zw < math.pi / 2)
        rel = np.where(up, cie_relative_luminance(np.where(up, zw, 0.0), np.where(up, aw, 0.0), sz, sa,
                                                  spec.sky_type), 0.0)
        L = spec.zenith_luminance * rel
        xyz = L[..., None] * sky_xyz
        xyz += np.where(inside & ~up, 1.0, 0.0)[..., None] * ground_xyz
        # Add the sun where this sub-grid meets its box.
        ri = np.searchsorted(by, rows)
        ci = np.searchsorted(bx, cols)
        rin = (ri < by.size) & (by[np.minimum(ri, by.size - 1)] == rows)
        cin = (ci < bx.size) & (bx[np.minimum(ci, bx.size - 1)] == cols)
        if rin.any() and cin.any():
            sub = sun_l[np.ix_(ri[rin], ci[cin])]
            block = np.ix_(np.nonzero(rin)[0], np.nonzero(cin)[0])
            xyz[block] += sub[..., None] * sun_xyz
        return xyz

    return at


def render_sky_bracket(spec: SkyBracketSpec, outdir) -> tuple[list[Path], dict]:
    """Write the bracket's DNGs (longest first) and ``truth.json``.

    Parameters
    ----------
    spec
        The scene and the bracket.
    outdir
        Folder to write into (created).

    Returns
    -------
    tuple
        (the DNG paths, the truth dict with ``nd`` = {file name: stops}).
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    cam = get_camera(spec.camera)
    m = cam.matrix
    R, half, tilt = _lens(spec)
    sun_xy = _sun_image_xy(spec, R, half, tilt)
    at = _radiance_xyz(spec, R, half, tilt, sun_xy)
    h, w = spec.height, spec.width
    cache = {}
    for dy in (0, 1):
        for dx in (0, 1):
            rows, cols = np.arange(dy, h, 2), np.arange(dx, w, 2)
            xyz = at(rows, cols)
            if spec.falloff_corner is not None:
                xyz = xyz * relative_illumination((h, w), spec.falloff_corner, rows=rows, cols=cols)[..., None]
            cache[(dy, dx)] = xyz @ m.T  # camera-native signal, all three channels
    rng = np.random.default_rng(spec.seed)
    ops = None
    if spec.falloff_corner is not None:
        ops = {2: writers.gain_map_opcodes(phone_gain_maps((h, w), spec.falloff_corner))}
    paths, nd = [], {}
    times = spec.exposure_times_s()
    for i, t in enumerate(times):
        stops_nd = spec.nd() if i == len(times) - 1 else 0.0
        ex = Exposure(exposure_time_s=t, f_number=spec.f_number, iso=spec.iso)
        att = 2.0 ** (-stops_nd)
        mosaic = cam.expose(lambda dy, dx, ch, att=att: cache[(dy, dx)][..., ch] * att, ex, noise=spec.noise,
                            rng=rng)
        path = writers.write_dng(outdir / f"sky_{i}.dng", mosaic, cam, ex, opcode_lists=ops)
        paths.append(path)
        if stops_nd:
            nd[path.name] = stops_nd
    truth = sky_truth(spec)
    truth["nd"] = nd
    truth["files"] = [p.name for p in paths]
    truth["sun_image_px"] = [spec.width / 2 + sun_xy[0], spec.height / 2 + sun_xy[1]]
    writers.write_json(outdir / "truth.json", truth)
    return paths, truth
