"""Scenes with a known answer: a Lambertian ground under a sun and a uniform sky.

Physics (horizontal surface, CIE Y illuminance)::

    E_sky  = pi * L_sky                      (unoccluded uniform sky)
    E_sun  = rho * L_sky * Omega * cos(theta_z),   rho = L_sun / L_sky
    E(x)   = s(x) * E_sun + V(x) * E_sky      s: sun visibility, V: sky view factor
    XYZ(x) = albedo(x) * tint * E_XYZ(x) / pi  (Lambertian radiance [cd m-2])

An illuminant of illuminance Y and chromaticity (x, y) has tristimulus
values Y * (x/y, 1, (1-x-y)/y).  Sun (CIE daylight ~5500 K) and sky (~12000 K)
differ in colour, so lit and shadowed points differ in chromaticity and a
method that takes the camera's green channel for luminance measures a ratio
that is off by several per cent; the truth records that ratio too.

At a shadowed point the sky view factor is the parameter ``V``; a lit point
sees ``V_lit`` (1 unless set); the penumbra blends both with the sun
visibility, so the truth masks (``s == 0`` and ``s == 1``) see exactly
``V`` and ``V_lit``.  The penumbra is the sun disc's: across a straight
edge the visible fraction of a disc of diameter ``w`` [px] is
``F(u) = 1/2 + (u sqrt(1-u^2) + arcsin u) / pi`` with ``u = d / (w/2)``
and ``d`` the signed distance to the geometric shadow edge.

References
----------
.. [1] CIE 015:2018, Colorimetry, 4th ed. (daylight locus, Section 4.1.2).
.. [2] Levoy, M. "How dark are outdoor shadows?", Stanford CS178 (2009).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from sunshade.image.exposure import Exposure
from sunshade.physics.colours import daylight_xy
from sunshade.physics.colours import xy_to_XYZ as physics_xy_to_XYZ
from sunshade.physics.radiometry import true_sun_solid_angle
from sunshade.synthetic.camera import DEFAULT_EXPOSURE

__all__ = [
    "OCCLUDERS",
    "CCT_to_xy",
    "xy_to_XYZ",
    "XYZ_to_xy",
    "XYZ_to_RGB_BT709",
    "SceneParams",
    "Illumination",
    "illumination",
    "Frame",
    "PairRender",
    "SingleRender",
    "albedo_map",
    "occluder_polygon",
    "rasterize_polygon",
    "sun_visibility",
    "physics_truth",
    "render_pair",
    "render_single",
]


#: Occluder shapes for :func:`render_single` ("none": no cast shadow at all, for the traps).
OCCLUDERS = ("blob", "pole", "edge", "none")


#: Albedo tints (X, Z multipliers) of the trap materials besides the ground's:
#: a standing object's brown, and the neutral of the sky's own radiance.
OBJECT_TINT = (1.05, 0.8)
_NEUTRAL_TINT = (1.0, 1.0)


def CCT_to_xy(CCT: float) -> tuple[float, float]:
    """CIE daylight chromaticity of a correlated colour temperature.

    Parameters
    ----------
    CCT
        Correlated colour temperature [K], 4000–25000 (the CIE D-series range).

    Returns
    -------
    tuple of float
        CIE 1931 chromaticity (x, y) [1].

    Examples
    --------
    >>> [round(v, 4) for v in CCT_to_xy(6504)]
    [0.3127, 0.3291]
    """
    if not 4000 <= float(CCT) <= 25000:
        raise ValueError(f"CCT must be in [4000, 25000] K (CIE daylight locus), got {CCT!r}")
    xy = daylight_xy(float(CCT))
    return float(xy[0]), float(xy[1])


def xy_to_XYZ(xy, Y: float = 1.0) -> np.ndarray:
    """Tristimulus values Y (x/y, 1, (1-x-y)/y) of chromaticity ``xy`` [1] at luminance ``Y``."""
    return physics_xy_to_XYZ([float(v) for v in xy], float(Y))


def XYZ_to_xy(XYZ) -> tuple[float, float]:
    """Chromaticity (x, y) [1] of tristimulus values ``XYZ``."""
    XYZ = np.asarray(XYZ, dtype=np.float64)
    s = XYZ.sum()
    return float(XYZ[0] / s), float(XYZ[1] / s)


def XYZ_to_RGB_BT709() -> np.ndarray:
    """CIE XYZ -> linear ITU-R BT.709 RGB (D65, no chromatic adaptation), (3, 3)."""
    import colour

    return np.array(colour.models.RGB_COLOURSPACE_BT709.matrix_XYZ_to_RGB, dtype=np.float64)


def _default_sun_solid_angle() -> float:
    return float(true_sun_solid_angle(1.0))


@dataclass(frozen=True, kw_only=True)
class SceneParams:
    """Everything about the scene; the camera and exposure are separate.

    Parameters
    ----------
    size
        Image (width, height) [px]; both even (one 2x2 CFA tile per superpixel) and >= 32.
    sun_solid_angle_sr
        Sun's solid angle :math:`\\Omega` [sr]; default the true sun at 1 au.
    sun_sky_luminance_ratio
        :math:`\\rho = L_{sun}/L_{sky}` [1].
    sun_zenith_deg
        Solar zenith angle :math:`\\theta_z` [°], in [0, 90).
    sky_luminance_cd_m2
        Uniform sky luminance :math:`L_{sky}` [cd m-2].
    sun_cct_k, sky_cct_k
        Daylight-locus CCT of sun and sky [K]; they must differ.
    sky_view_factor
        Sky view factor :math:`V` at a fully shadowed point [1], in (0, 1].
    sky_view_factor_lit
        Sky view factor at a fully lit point [1], in (0, 1].
    albedo
        Mean Lambertian albedo of the ground [1], in (0, 1).
    albedo_tint
        X and Z multipliers of the albedo relative to Y [1], (1, 1) for grey;
        a mildly coloured surface is e.g. (1.02, 0.9).
    texture_amplitude
        Relative standard deviation of the albedo texture [1], in [0, 0.5].
    albedo_gradient
        Relative albedo change across the frame [1] (0.2: -10 % to +10 %), in [0, 1].
    patch_albedo_factor
        Albedo multiplier of a darker material patch [1] in (0, 1), or None
        for no patch.
    occluder
        Shadow caster of a single frame, one of :data:`OCCLUDERS`.
    penumbra_px
        Full width of the penumbra (sun disc's image) [px], >= 0.
    penumbra_sigma_px
        Gaussian blur of the penumbra [px], >= 0: the disc-edge profile
        convolved with a Gaussian of this sigma, an erf profile when
        ``penumbra_px`` is 0 (the long tails the sun's aureole and lens glare
        give real shadows).
    penumbra_end_px
        Penumbra width at the far end of the shadow [px] (the pole's tip, the
        far end of the edge, the blob's far side), growing linearly from
        ``penumbra_px`` at its base; None keeps it constant.
    stripes
        Number of parallel material stripes (paint) crossing the ground [1],
        0–8: sharp material edges, in sun and in the cast shadow alike.
    stripe_albedo_factor
        Albedo multiplier of the stripes [1], in (0, 4], with the ground's texture.
    stripe_tint
        X and Z multipliers of the stripes' albedo [1] (their hue).
    stripe_width_px
        Stripe width [px]; None: 6 % of the short side.
    sky_fraction
        Fraction of the frame's height showing sky at the top [1], in [0, 0.7]:
        the sky's own radiance and colour above a slightly tilted horizon.
    image_circle
        Radius of a fisheye's image circle as a fraction of half the short
        side [1], in (0.3, 2], or None for none: outside it only veiling glare
        (:attr:`image_circle_glare`).
    image_circle_glare
        Signal outside the image circle as a fraction of the lit ground's [1], in [0, 0.5].
    standing_object
        Draw an object standing in the frame (a brown post, partly sunlit)
        over the ground at the base of the occluder's shadow.
    """

    size: tuple[int, int] = (640, 480)
    sun_solid_angle_sr: float = field(default_factory=_default_sun_solid_angle)
    sun_sky_luminance_ratio: float = 300_000.0
    sun_zenith_deg: float = 0.0
    sky_luminance_cd_m2: float = 5000.0
    sun_cct_k: float = 5500.0
    sky_cct_k: float = 12000.0
    sky_view_factor: float = 1.0
    sky_view_factor_lit: float = 1.0
    albedo: float = 0.18
    albedo_tint: tuple[float, float] = (1.0, 1.0)
    texture_amplitude: float = 0.12
    albedo_gradient: float = 0.1
    patch_albedo_factor: float | None = None
    occluder: str = "blob"
    penumbra_px: float = 8.0
    penumbra_sigma_px: float = 0.0
    penumbra_end_px: float | None = None
    stripes: int = 0
    stripe_albedo_factor: float = 0.5
    stripe_tint: tuple[float, float] = (1.0, 1.0)
    stripe_width_px: float | None = None
    sky_fraction: float = 0.0
    image_circle: float | None = None
    image_circle_glare: float = 0.03
    standing_object: bool = False

    def __post_init__(self):
        w, h = (int(v) for v in self.size)
        # LibRaw refuses frames under 22 px on a side; 32 keeps every DNG readable.
        if (w, h) != tuple(self.size) or w < 32 or h < 32 or w % 2 or h % 2:
            raise ValueError(f"size must be two even integers >= 32 (width, height), got {self.size!r}")
        object.__setattr__(self, "size", (w, h))

        def need(name, ok, what):
            value = getattr(self, name)
            try:
                good = value is not None and np.isfinite(value) and ok(value)
            except TypeError:
                good = False
            if not good:
                raise ValueError(f"{name} must be {what}, got {value!r}")

        need("sun_solid_angle_sr", lambda v: 0 < v < 2 * np.pi, "in (0, 2 pi) sr")
        need("sun_sky_luminance_ratio", lambda v: v > 0, "> 0")
        need("sun_zenith_deg", lambda v: 0 <= v < 90, "in [0, 90) degrees")
        need("sky_luminance_cd_m2", lambda v: v > 0, "> 0 cd/m2")
        need("sun_cct_k", lambda v: 4000 <= v <= 25000, "in [4000, 25000] K")
        need("sky_cct_k", lambda v: 4000 <= v <= 25000, "in [4000, 25000] K")
        need("sky_view_factor", lambda v: 0 < v <= 1, "in (0, 1]")
        need("sky_view_factor_lit", lambda v: 0 < v <= 1, "in (0, 1]")
        need("albedo", lambda v: 0 < v < 1, "in (0, 1)")
        need("texture_amplitude", lambda v: 0 <= v <= 0.5, "in [0, 0.5]")
        need("albedo_gradient", lambda v: 0 <= v <= 1, "in [0, 1]")
        need("penumbra_px", lambda v: 0 <= v <= 500, "in [0, 500] px")
        if self.patch_albedo_factor is not None:
            need("patch_albedo_factor", lambda v: 0 < v < 1, "in (0, 1) or None")
        need("penumbra_sigma_px", lambda v: 0 <= v <= 200, "in [0, 200] px")
        if self.penumbra_end_px is not None:
            need("penumbra_end_px", lambda v: 0 <= v <= 500, "in [0, 500] px or None")
        if not (isinstance(self.stripes, (int, np.integer)) and 0 <= self.stripes <= 8):
            raise ValueError(f"stripes must be an integer in [0, 8], got {self.stripes!r}")
        need("stripe_albedo_factor", lambda v: 0 < v <= 4, "in (0, 4]")
        if self.stripe_width_px is not None:
            need("stripe_width_px", lambda v: 2 <= v <= 10000, "in [2, 10000] px or None")
        need("sky_fraction", lambda v: 0 <= v <= 0.7, "in [0, 0.7]")
        if self.image_circle is not None:
            need("image_circle", lambda v: 0.3 < v <= 2, "in (0.3, 2] or None")
        need("image_circle_glare", lambda v: 0 <= v <= 0.5, "in [0, 0.5]")
        for name in ("albedo_tint", "stripe_tint"):
            tint = tuple(float(v) for v in getattr(self, name))
            if len(tint) != 2 or not all(0.5 <= v <= 2 for v in tint):
                raise ValueError(f"{name} must be two multipliers in [0.5, 2], got {getattr(self, name)!r}")
            object.__setattr__(self, name, tint)
        object.__setattr__(self, "standing_object", bool(self.standing_object))
        if self.occluder not in OCCLUDERS:
            raise ValueError(f"occluder must be one of {', '.join(OCCLUDERS)}, got {self.occluder!r}")
        if self.sun_cct_k == self.sky_cct_k:
            raise ValueError("sun_cct_k and sky_cct_k must differ: the test of green-channel "
                             "methods needs sun and sky of different colour")

    @property
    def width(self) -> int:
        return self.size[0]

    @property
    def height(self) -> int:
        return self.size[1]

    def as_dict(self) -> dict:
        d = asdict(self)
        d["size"] = list(self.size)
        d["albedo_tint"] = list(self.albedo_tint)
        d["stripe_tint"] = list(self.stripe_tint)
        return d


@dataclass(frozen=True)
class Illumination:
    """Sun and sky illuminants of a scene (horizontal plane).

    Attributes
    ----------
    sun_xy, sky_xy
        Chromaticities [1].
    E_sun_lx
        Direct-sun illuminance :math:`\\rho L_{sky} \\Omega \\cos\\theta_z` [lx].
    E_sky_lx
        Unoccluded sky illuminance :math:`\\pi L_{sky}` [lx].
    E_sun_XYZ, E_sky_XYZ
        Tristimulus values of the two illuminances [lx] (Y = the illuminance).
    """

    sun_xy: tuple[float, float]
    sky_xy: tuple[float, float]
    E_sun_lx: float
    E_sky_lx: float
    E_sun_XYZ: np.ndarray
    E_sky_XYZ: np.ndarray


def illumination(params: SceneParams) -> Illumination:
    """Sun and sky illuminance and colour for ``params``."""
    L_sky = params.sky_luminance_cd_m2
    E_sky = np.pi * L_sky
    E_sun = (params.sun_sky_luminance_ratio * L_sky * params.sun_solid_angle_sr
             * np.cos(np.deg2rad(params.sun_zenith_deg)))
    sun_xy, sky_xy = CCT_to_xy(params.sun_cct_k), CCT_to_xy(params.sky_cct_k)
    return Illumination(sun_xy, sky_xy, float(E_sun), float(E_sky),
                        xy_to_XYZ(sun_xy, E_sun), xy_to_XYZ(sky_xy, E_sky))


@dataclass
class Frame:
    """One rendered image: scene maps, illuminants and (once exposed) the mosaic.

    Camera-native signal [cd m-2] of channel ``c`` at a pixel::

        albedo / pi * (s * S_sun[c] + V * S_sky[c]),   S = M @ (tint * E_XYZ)

    so the RAW is formed per CFA site without building full XYZ images.

    Attributes
    ----------
    albedo
        (H, W) float32 albedo [1] (texture, gradient and patch included).
    sun_visibility
        (H, W) float32 map or a scalar [1].
    sky_view
        (H, W) float32 map or a scalar [1].
    tint
        (3,) XYZ multipliers of the albedo [1].
    light
        :class:`Illumination`.
    exposure
        :class:`sunshade.image.exposure.Exposure` of this image.
    mosaic
        (H, W) uint16 CFA mosaic [DN], set by :func:`render_pair` /
        :func:`render_single`.
    material
        (H, W) uint8 index into ``tints`` of each pixel's material, or None
        (every pixel the ground, tinted ``tint``).
    tints
        (n, 3) XYZ multipliers of each material [1]; row 0 is ``tint``.
    """

    albedo: np.ndarray
    sun_visibility: np.ndarray | float
    sky_view: np.ndarray | float
    tint: np.ndarray
    light: Illumination
    exposure: Exposure
    mosaic: np.ndarray | None = None
    material: np.ndarray | None = None
    tints: np.ndarray | None = None

    def _plane(self, a, dy=None, dx=None):
        if np.ndim(a) == 0:
            return np.float32(a)
        return a if dy is None else a[dy::2, dx::2]

    def _signal(self, weights_sun, weights_sky, dy=None, dx=None):
        """Signal of one channel: ``weights_*`` are scalars, or (n,) per material [cd m-2 per albedo]."""
        alb = self._plane(self.albedo, dy, dx)
        s = self._plane(self.sun_visibility, dy, dx)
        v = self._plane(self.sky_view, dy, dx)
        if np.ndim(weights_sun) == 0:
            k_sun = np.float32(weights_sun / np.pi)
            k_sky = np.float32(weights_sky / np.pi)
        else:
            mat = self._plane(self.material, dy, dx)
            k_sun = (np.asarray(weights_sun) / np.pi).astype(np.float32)[mat]
            k_sky = (np.asarray(weights_sky) / np.pi).astype(np.float32)[mat]
        return alb * (s * k_sun + v * k_sky)

    def _weights(self, to_channels):
        """Per-channel sun and sky weights: (3,) for one material, (3, n) for several."""
        if self.material is None or self.tints is None or len(self.tints) == 1:
            return (to_channels @ (self.tint * self.light.E_sun_XYZ),
                    to_channels @ (self.tint * self.light.E_sky_XYZ))
        return (to_channels @ (self.tints * self.light.E_sun_XYZ).T,
                to_channels @ (self.tints * self.light.E_sky_XYZ).T)

    def site_signal(self, camera):
        """Callable for :meth:`sunshade.synthetic.camera.CameraModel.expose`."""
        S_sun, S_sky = self._weights(camera.matrix)
        return lambda dy, dx, ch: self._signal(S_sun[ch], S_sky[ch], dy, dx)

    def rgb(self, camera) -> np.ndarray:
        """(H, W, 3) float32 linear BT.709 RGB scaled like the RAW.

        Value = radiance RGB [cd m-2] * t S / N^2 / H_sat, so 1.0 is the
        white level of a camera-native channel at this image's exposure and
        values stay proportional to luminance * t * ISO / N^2.
        """
        f = self.exposure.luminance_exposure_s / camera.saturation_luminance_exposure
        sun, sky = self._weights(XYZ_to_RGB_BT709())
        return np.stack([self._signal(f * sun[i], f * sky[i]) for i in range(3)], axis=-1)

    def expose(self, camera, *, noise="none", rng=None) -> np.ndarray:
        """Form, store and return the CFA mosaic (see :meth:`CameraModel.expose`)."""
        self.mosaic = camera.expose(self.site_signal(camera), self.exposure, noise=noise, rng=rng)
        return self.mosaic


@dataclass
class PairRender:
    """Result of :func:`render_pair`: ``lit`` and ``shadow`` frames and the physics truth."""

    lit: Frame
    shadow: Frame
    truth: dict


@dataclass
class SingleRender:
    """Result of :func:`render_single`.

    Attributes
    ----------
    frame
        The image.
    umbra_mask, lit_mask
        (H, W) bool: sun visibility exactly 0 / exactly 1.
    patch_mask
        (H, W) bool of the darker material, or None.
    polygon
        (n, 2) occluder shadow polygon [px] (x right, y down).
    truth
        Physics truth (see :func:`physics_truth`).
    """

    frame: Frame
    umbra_mask: np.ndarray
    lit_mask: np.ndarray
    patch_mask: np.ndarray | None
    polygon: np.ndarray
    truth: dict


# --------------------------------------------------------------------------- albedo
def _bspline_matrix(n: int, cell: float, rng_len: int) -> np.ndarray:
    """(n, rng_len) cubic B-spline weights from a coarse grid of spacing ``cell`` [px]."""
    t = (np.arange(n) + 0.5) / cell + 1.5  # 1.5 cells of margin so every pixel has 4 knots
    i0 = np.floor(t).astype(int)
    f = t - i0
    w = np.stack([(1 - f) ** 3 / 6, (3 * f ** 3 - 6 * f ** 2 + 4) / 6,
                  (-3 * f ** 3 + 3 * f ** 2 + 3 * f + 1) / 6, f ** 3 / 6], axis=1)
    a = np.zeros((n, rng_len), dtype=np.float32)
    rows = np.arange(n)
    for j in range(4):
        a[rows, np.clip(i0 - 1 + j, 0, rng_len - 1)] += w[:, j]
    return a


def _smooth_noise(rng, h: int, w: int, cell: float) -> np.ndarray:
    """Unit-variance band-limited noise with feature size ``cell`` [px], float32."""
    cell = max(float(cell), 1.5)
    hc, wc = int(np.ceil(h / cell)) + 4, int(np.ceil(w / cell)) + 4
    coarse = rng.standard_normal((hc, wc), dtype=np.float32)
    # Separable interpolation as two small matrix products: far cheaper than
    # ndimage.zoom at 24 MP, and C2-smooth.
    field = _bspline_matrix(h, cell, hc) @ coarse @ _bspline_matrix(w, cell, wc).T
    field -= field.mean()
    field /= max(float(field.std()), 1e-12)
    return field


def albedo_map(params: SceneParams, rng: np.random.Generator):
    """Albedo of the ground: mean x texture x gradient (x patch).

    Parameters
    ----------
    params
        Scene parameters (size, albedo, texture_amplitude, albedo_gradient,
        patch_albedo_factor).
    rng
        Random generator for the texture, gradient direction and patch place.

    Returns
    -------
    albedo : numpy.ndarray
        (H, W) float32 [1].
    patch_mask : numpy.ndarray or None
        (H, W) bool of the darker patch, or None.
    info : dict
        Gradient angle [°], patch geometry, statistics.
    """
    w, h = params.size
    base = min(w, h)
    tex = np.zeros((h, w), dtype=np.float32)
    # Mottling at three scales plus per-pixel grain, like concrete or a worn card.
    for cell, weight in ((base / 3.0, 0.5), (base / 12.0, 0.45), (base / 48.0, 0.4)):
        tex += np.float32(weight) * _smooth_noise(rng, h, w, cell)
    tex += np.float32(0.45) * rng.standard_normal((h, w), dtype=np.float32)
    tex *= np.float32(params.texture_amplitude / max(float(tex.std()), 1e-12))
    tex += np.float32(1.0)
    np.clip(tex, 0.2, None, out=tex)

    angle = float(rng.uniform(0.0, 360.0))
    c, s = np.cos(np.deg2rad(angle)), np.sin(np.deg2rad(angle))
    extent = abs(w * c) + abs(h * s)
    x = ((np.arange(w, dtype=np.float32) + 0.5 - w / 2) * np.float32(c / extent))
    y = ((np.arange(h, dtype=np.float32) + 0.5 - h / 2) * np.float32(s / extent))
    g = np.float32(params.albedo_gradient)
    albedo = tex
    albedo *= (1 + g * (y[:, None] + x[None, :])) * np.float32(params.albedo)

    info = {"gradient_angle_deg": angle}
    patch = None
    cx, cy = rng.uniform(0.25, 0.75) * w, rng.uniform(0.25, 0.75) * h
    ax, ay = 0.14 * base, 0.09 * base
    if params.patch_albedo_factor is not None:
        yy = ((np.arange(h) + 0.5 - cy) / ay) ** 2
        xx = ((np.arange(w) + 0.5 - cx) / ax) ** 2
        patch = (yy[:, None] + xx[None, :]) <= 1.0
        albedo[patch] *= np.float32(params.patch_albedo_factor)
        info["patch"] = {"center_px": [cx, cy], "semi_axes_px": [ax, ay],
                         "albedo_factor": params.patch_albedo_factor}
    np.clip(albedo, 1e-4, 0.99, out=albedo)
    info["albedo_mean"] = float(albedo.mean(dtype=np.float64))
    info["albedo_min"] = float(albedo.min())
    info["albedo_max"] = float(albedo.max())
    return albedo, patch, info


# --------------------------------------------------------------------------- shadows
def occluder_polygon(kind: str, size, rng: np.random.Generator, *, penumbra_px: float = 0.0) -> np.ndarray:
    """Geometric (sharp) shadow outline of an occluder, in pixel coordinates.

    Parameters
    ----------
    kind
        ``"blob"`` (irregular star-shaped polygon, e.g. a tree crown),
        ``"pole"`` (a long band entering from the frame's edge) or
        ``"edge"`` (a straight shadow edge across the frame, e.g. a wall).
    size
        (width, height) [px].
    rng
        Random generator for the shape.
    penumbra_px
        Penumbra width [px]; the pole is made wider than it so that an umbra exists.

    Returns
    -------
    numpy.ndarray
        (n, 2) float64 vertices (x, y) [px], x right and y down, closed implicitly.
    """
    w, h = size
    base = min(w, h)
    if kind == "blob":
        cx, cy = rng.uniform(0.4, 0.6) * w, rng.uniform(0.4, 0.6) * h
        r0 = 0.3 * base
        theta = np.linspace(0.0, 2 * np.pi, 160, endpoint=False)
        r = np.ones_like(theta)
        for k in range(2, 8):
            r += rng.uniform(0.0, 0.16) / np.sqrt(k) * np.cos(k * theta + rng.uniform(0, 2 * np.pi))
        r = r0 * np.clip(r, 0.45, None)
        return np.column_stack([cx + r * np.cos(theta), cy + r * np.sin(theta)])
    if kind == "pole":
        width = max(0.12 * base, 2.5 * penumbra_px + 6.0)
        x0 = rng.uniform(0.2, 0.45) * w
        # The base starts below the frame by half its width (its corners) and 0.18 of the frame's
        # side (its end's penumbra): a wide pole's shadow still crosses the frame.
        start = np.array([x0, h + 0.5 * width + 0.18 * base])
        ang = np.deg2rad(rng.uniform(-70.0, -35.0))  # towards the upper right
        length = rng.uniform(0.7, 0.9) * np.hypot(w, h)
        d = np.array([np.cos(ang), np.sin(ang)])
        n = np.array([-d[1], d[0]]) * width / 2
        end = start + d * length
        return np.array([start - n, end - n, end + n, start + n])
    if kind == "edge":
        ang = np.deg2rad(rng.uniform(20.0, 70.0) + 90.0 * rng.integers(0, 4))
        p = np.array([rng.uniform(0.4, 0.6) * w, rng.uniform(0.4, 0.6) * h])
        d = np.array([np.cos(ang), np.sin(ang)])
        n = np.array([-d[1], d[0]])
        far = 4.0 * (w + h)
        return np.array([p - far * d, p + far * d, p + far * d + far * n, p - far * d + far * n])
    if kind == "none":
        return np.zeros((0, 2))
    raise ValueError(f"occluder must be one of {', '.join(OCCLUDERS)}, got {kind!r}")


def rasterize_polygon(polygon, size) -> np.ndarray:
    """Pixels whose centre lies inside ``polygon`` (even-odd rule).

    Parameters
    ----------
    polygon
        (n, 2) vertices (x, y) [px].
    size
        (width, height) [px].

    Returns
    -------
    numpy.ndarray
        (H, W) bool.
    """
    w, h = size
    p = np.asarray(polygon, dtype=np.float64)
    x0, y0 = p[:, 0], p[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    yc = np.arange(h) + 0.5
    # Half-open rule on y so a vertex on a scanline is counted once.
    lo, hi = np.minimum(y0, y1), np.maximum(y0, y1)
    crosses = (yc[:, None] >= lo[None, :]) & (yc[:, None] < hi[None, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (yc[:, None] - y0[None, :]) / (y1 - y0)[None, :]
    xc = x0[None, :] + t * (x1 - x0)[None, :]
    rows, edges = np.nonzero(crosses)
    # First pixel whose centre is right of the crossing.
    cols = np.clip(np.ceil(xc[rows, edges] - 0.5), 0, w).astype(np.int64)
    toggles = np.zeros((h, w + 1), dtype=np.uint8)
    np.add.at(toggles, (rows, cols), 1)
    toggles &= 1
    return np.bitwise_xor.accumulate(toggles, axis=1)[:, :w].astype(bool)


def _segment_distance(px, py, polygon, *, cutoff=np.inf, tile=64, chunk=32768) -> np.ndarray:
    """Euclidean distance [px] from points to the polygon's outline.

    Points are grouped in ``tile`` x ``tile`` px tiles and each tile is
    compared only with the segments whose bounding box, grown by ``cutoff``
    [px], reaches it; every point must lie within ``cutoff`` of the outline
    (true for the penumbra band), which keeps 24 MP blobs fast.
    """
    p = np.asarray(polygon, dtype=np.float64)
    a, b = p, np.roll(p, -1, axis=0)
    out = np.empty(px.shape, dtype=np.float64)
    if px.size == 0:
        return out
    lo = np.minimum(a, b) - cutoff
    hi = np.maximum(a, b) + cutoff
    tx, ty = (px // tile).astype(np.int64), (py // tile).astype(np.int64)
    key = ty * (int(tx.max()) + 1) + tx
    order = np.argsort(key, kind="stable")
    _, starts = np.unique(key[order], return_index=True)
    bounds = np.append(starts, order.size)
    for s0, s1 in zip(bounds[:-1], bounds[1:]):
        idx = order[s0:s1]
        x0, y0 = px[idx].min(), py[idx].min()
        x1, y1 = px[idx].max(), py[idx].max()
        near = (lo[:, 0] <= x1) & (hi[:, 0] >= x0) & (lo[:, 1] <= y1) & (hi[:, 1] >= y0)
        if not near.any():
            near[:] = True
        sa, sb = a[near], b[near]
        ab = sb - sa
        ab2 = np.maximum((ab ** 2).sum(axis=1), 1e-12)
        for c0 in range(0, idx.size, chunk):
            sub = idx[c0:c0 + chunk]
            qx, qy = px[sub, None], py[sub, None]
            t = np.clip(((qx - sa[:, 0]) * ab[:, 0] + (qy - sa[:, 1]) * ab[:, 1]) / ab2, 0.0, 1.0)
            dx = qx - (sa[:, 0] + t * ab[:, 0])
            dy = qy - (sa[:, 1] + t * ab[:, 1])
            out[sub] = np.sqrt((dx * dx + dy * dy).min(axis=1))
    return out


def _disc_edge_fraction(u):
    """Visible fraction of a unit disc whose centre is at signed distance ``u`` outside an edge."""
    u = np.clip(u, -1.0, 1.0)
    return 0.5 + (u * np.sqrt(1.0 - u * u) + np.arcsin(u)) / np.pi


#: The Gaussian tail of a blurred penumbra is computed out to this many sigma
#: (1 - Phi(6) = 1e-9: far below any camera's quantisation).
_TAIL_SIGMAS = 6.0


def _blurred_edge_fraction(signed, width, sigma):
    """Disc-edge visibility of penumbra width ``width`` [px] blurred by a Gaussian of ``sigma`` [px].

    ``signed`` is the distance to the geometric edge [px] (+ outside the
    shadow); ``width`` a scalar or an array like it.  Gauss–Hermite
    quadrature of the convolution (48 nodes: exact to 1e-6 for the disc's
    square-root edges); a plain erf when ``width`` is 0.
    """
    from scipy.special import erf

    if np.all(np.asarray(width) <= 0):
        return 0.5 * (1.0 + erf(signed / (sigma * np.sqrt(2.0))))
    x, wq = np.polynomial.hermite.hermgauss(48)
    half = np.maximum(np.asarray(width, dtype=np.float64) / 2.0, 1e-9)
    out = np.zeros(np.shape(signed))
    for xk, wk in zip(x, wq):
        out += wk * _disc_edge_fraction((signed - np.sqrt(2.0) * sigma * xk) / half)
    return out / np.sqrt(np.pi)


def sun_visibility(polygon, size, penumbra_px: float, *, sigma_px: float = 0.0,
                   width_at=None, max_width_px: float | None = None) -> np.ndarray:
    """Fraction of the sun disc visible from each pixel [1], float32 (H, W).

    Inside ``polygon`` is the geometric shadow.  Only pixels within reach of
    the outline (half the widest penumbra and six sigma of the blur) are
    computed exactly (signed distance to the polygon, disc-edge profile,
    blurred); the rest are 0 or 1, which keeps 24 MP frames fast and the
    truth masks exact.

    Parameters
    ----------
    polygon
        (n, 2) vertices [px]; no vertex: no shadow.
    size
        (width, height) [px].
    penumbra_px
        Full penumbra width [px]; 0 gives a hard shadow (or a pure erf with ``sigma_px``).
    sigma_px
        Gaussian blur of the penumbra profile [px] (long tails), >= 0.
    width_at
        Callable (x, y) [px] -> local penumbra width [px], for a penumbra
        that widens along the edge; None: ``penumbra_px`` everywhere.
    max_width_px
        Largest width ``width_at`` returns [px] (it sets the reach).
    """
    from scipy import ndimage

    inside = rasterize_polygon(polygon, size)
    vis = (~inside).astype(np.float32)
    widest = max(float(penumbra_px), float(max_width_px or 0.0))
    r = widest / 2.0 + _TAIL_SIGMAS * float(sigma_px)
    if r <= 0 or len(polygon) == 0:
        return vis
    reach = int(np.ceil(r)) + 1
    u8 = inside.view(np.uint8)
    band = ndimage.maximum_filter(u8, size=2 * reach + 1) != ndimage.minimum_filter(u8, size=2 * reach + 1)
    rows, cols = np.nonzero(band)
    if rows.size == 0:
        return vis
    d = _segment_distance(cols + 0.5, rows + 0.5, polygon, cutoff=2.0 * reach + 2.0)
    signed = np.where(inside[rows, cols], -d, d)
    width = penumbra_px if width_at is None else width_at(cols + 0.5, rows + 0.5)
    if sigma_px > 0:
        vis[rows, cols] = _blurred_edge_fraction(signed, width, float(sigma_px)).astype(np.float32)
    else:
        vis[rows, cols] = _disc_edge_fraction(signed / np.maximum(np.asarray(width) / 2.0, 1e-9)
                                              ).astype(np.float32)
    return vis


def _widening_width(params: SceneParams, polygon):
    """Callable (x, y) [px] -> penumbra width [px], linear from ``penumbra_px`` at the shadow's base
    to ``penumbra_end_px`` at its far end, or None for a constant width.

    The base is where a pole stands (its shadow's start), one end of a wall's
    straight edge across the frame, the left side of a blob.
    """
    if params.penumbra_end_px is None or len(polygon) == 0:
        return None
    w, h = params.size
    p = np.asarray(polygon, dtype=np.float64)
    if params.occluder == "pole":
        base, tip = 0.5 * (p[0] + p[3]), 0.5 * (p[1] + p[2])
        axis = tip - base
        length = float(np.hypot(*axis))
        axis = axis / length
        t0, t1 = 0.0, length
    else:
        if params.occluder == "edge":
            axis = p[1] - p[0]
            axis = axis / float(np.hypot(*axis))
        else:
            axis = np.array([1.0, 0.0])
        base = np.zeros(2)
        corners = np.array([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]]) if params.occluder == "edge" else p
        proj = corners @ axis
        t0, t1 = float(proj.min()), float(proj.max())
    w0, w1 = float(params.penumbra_px), float(params.penumbra_end_px)

    def width_at(x, y):
        t = ((x - base[0]) * axis[0] + (y - base[1]) * axis[1] - t0) / max(t1 - t0, 1e-9)
        return w0 + (w1 - w0) * np.clip(t, 0.0, 1.0)

    return width_at


def _stripes(params: SceneParams, rng: np.random.Generator) -> tuple[np.ndarray | None, dict]:
    """(H, W) mask of ``params.stripes`` parallel paint stripes, and their geometry."""
    if not params.stripes:
        return None, {}
    w, h = params.size
    width = params.stripe_width_px or 0.06 * min(w, h)
    ang = float(rng.uniform(0.0, 180.0))
    n = np.array([np.cos(np.deg2rad(ang)), np.sin(np.deg2rad(ang))])
    corners = np.array([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]]) @ n
    lo, hi = float(corners.min()), float(corners.max())
    centres = np.sort(rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), params.stripes))
    proj = (np.arange(w) + 0.5)[None, :] * n[0] + (np.arange(h) + 0.5)[:, None] * n[1]
    mask = np.zeros((h, w), dtype=bool)
    for c in centres:
        mask |= np.abs(proj - c) < width / 2
    return mask, {"angle_deg": ang, "width_px": float(width), "centres_px": [float(c) for c in centres],
                  "albedo_factor": params.stripe_albedo_factor, "tint_XZ": list(params.stripe_tint)}


def _object_base(params: SceneParams, polygon) -> np.ndarray:
    """Where an object standing in the frame has its foot [px]: at its shadow's base."""
    w, h = params.size
    p = np.asarray(polygon, dtype=np.float64)
    if params.occluder == "pole":
        base, tip = 0.5 * (p[0] + p[3]), 0.5 * (p[1] + p[2])
        d = tip - base
        t = (h - 2.0 - base[1]) / d[1]
        return base + t * d
    if params.occluder == "edge":
        return 0.5 * (p[0] + p[1])
    if params.occluder == "blob":
        return p.mean(axis=0)
    return np.array([w / 2.0, h / 2.0])


def _trap_layers(params: SceneParams, rng: np.random.Generator, albedo, vis, sky_view, polygon):
    """Paint stripes, a standing object, the sky and a fisheye's image circle over the ground.

    Returns
    -------
    albedo, vis, sky_view : numpy.ndarray
        The maps with the traps drawn [1] (``vis`` and ``sky_view`` act as the
        sun's and the sky's weights of each pixel's radiance).
    material : numpy.ndarray or None
        (H, W) uint8 index into ``tints`` (0 ground, 1 stripes, 2 object, 3 neutral).
    tints : numpy.ndarray
        (4, 3) XYZ multipliers of the materials [1].
    ground : numpy.ndarray
        (H, W) pixels that show the ground (not sky, object or outside the circle).
    info : dict
        The traps' geometry, for the truth.
    """
    w, h = params.size
    traps = (params.stripes, params.standing_object, params.sky_fraction > 0, params.image_circle is not None)
    ground = np.ones((h, w), dtype=bool)
    if not any(traps):
        return albedo, vis, sky_view, None, None, ground, {}
    tint = [params.albedo_tint[0], 1.0, params.albedo_tint[1]]
    tints = np.array([tint, [params.stripe_tint[0], 1.0, params.stripe_tint[1]],
                      [OBJECT_TINT[0], 1.0, OBJECT_TINT[1]], [1.0, 1.0, 1.0]])
    material = np.zeros((h, w), dtype=np.uint8)
    vis = np.array(np.broadcast_to(vis, (h, w)), dtype=np.float32)
    sky_view = np.array(np.broadcast_to(sky_view, (h, w)), dtype=np.float32)
    info: dict = {}
    mean_albedo = float(albedo.mean(dtype=np.float64))
    stripes, info_s = _stripes(params, rng)
    if stripes is not None:
        albedo[stripes] = np.clip(albedo[stripes] * np.float32(params.stripe_albedo_factor), 1e-4, 0.99)
        material[stripes] = 1
        info["stripes"] = info_s
    yy, xx = np.mgrid[:h, :w].astype(np.float32) + np.float32(0.5)
    if params.standing_object:
        bx, by = _object_base(params, polygon)
        half = max(0.025 * min(w, h), 3.0)
        obj = (np.abs(xx - bx) < half) & (yy <= by) & (yy >= by - 0.35 * h)
        albedo[obj], vis[obj], sky_view[obj], material[obj] = 0.3, 0.35, 0.5, 2
        ground &= ~obj
        info["standing_object"] = {"base_px": [float(bx), float(by)], "width_px": 2 * half,
                                   "height_px": 0.35 * h}
    if params.sky_fraction > 0:
        tilt = np.tan(np.deg2rad(float(rng.uniform(-3.0, 3.0))))
        horizon = params.sky_fraction * h + tilt * (xx - w / 2)
        sky = yy < horizon
        # The sky's own radiance (pi L_sky * g / pi, g brighter toward the horizon), its own colour.
        albedo[sky] = (1.0 + 0.25 * np.clip(yy / np.maximum(horizon, 1.0), 0, 1))[sky]
        vis[sky], sky_view[sky], material[sky] = 0.0, 1.0, 3
        ground &= ~sky
        info["sky"] = {"fraction": params.sky_fraction, "tilt": float(tilt)}
    if params.image_circle is not None:
        radius = params.image_circle * min(w, h) / 2
        r = np.hypot(xx - w / 2, yy - h / 2)
        inside = np.clip(radius - r + 0.5, 0.0, 1.0).astype(np.float32)
        glare = np.float32(params.image_circle_glare * mean_albedo)
        albedo[...] = inside * albedo + (1 - inside) * glare
        vis[...] = inside * vis + (1 - inside)
        sky_view[...] = inside * sky_view + (1 - inside)
        material[inside < 1] = np.where(inside[inside < 1] > 0, material[inside < 1], 0)
        ground &= r < radius - 1.0
        info["image_circle"] = {"radius_px": float(radius), "centre_px": [w / 2, h / 2],
                                "glare": params.image_circle_glare}
    return albedo, vis, sky_view, material, tints, ground, info


# --------------------------------------------------------------------------- truth
def physics_truth(params: SceneParams, light: Illumination, camera, *, sky_view_shadow: float,
                  sky_view_lit: float) -> dict:
    """The known answer: illuminances, ratios and what a green-only method measures.

    The green (and R, B) ratios are those of the same material in the lit
    and the fully shadowed state after exposure normalisation: since the
    tint is uniform, the scalar albedo cancels and only the illuminants and
    the camera's colour matrix matter.
    """
    tint = np.array([params.albedo_tint[0], 1.0, params.albedo_tint[1]])
    E_lit_XYZ = light.E_sun_XYZ + sky_view_lit * light.E_sky_XYZ
    E_sh_XYZ = sky_view_shadow * light.E_sky_XYZ
    E_lit = light.E_sun_lx + sky_view_lit * light.E_sky_lx
    E_sh = sky_view_shadow * light.E_sky_lx
    k = E_lit / E_sh
    m = camera.matrix
    cam_lit = m @ (tint * E_lit_XYZ)
    cam_sh = m @ (tint * E_sh_XYZ)
    k_rgb = cam_lit / cam_sh
    cos_z = np.cos(np.deg2rad(params.sun_zenith_deg))
    rho, v = params.sun_sky_luminance_ratio, sky_view_shadow

    def omega(kk):
        return float((kk * v - 1.0) * np.pi / (rho * cos_z))

    lit_xy = XYZ_to_xy(E_lit_XYZ)
    return {
        "sun_solid_angle_sr": params.sun_solid_angle_sr,
        "sun_sky_luminance_ratio": params.sun_sky_luminance_ratio,
        "sun_zenith_deg": params.sun_zenith_deg,
        "sky_view_factor": sky_view_shadow,
        "sky_view_factor_lit": sky_view_lit,
        "sky_luminance_cd_m2": params.sky_luminance_cd_m2,
        "sun_luminance_cd_m2": params.sun_sky_luminance_ratio * params.sky_luminance_cd_m2,
        "illuminance_sun_lx": light.E_sun_lx,
        "illuminance_sky_lx": light.E_sky_lx,
        "illuminance_lit_lx": E_lit,
        "illuminance_shadow_lx": E_sh,
        "ratio_lit_shadow": k,
        "ratio_lit_shadow_green": float(k_rgb[1]),
        "ratio_lit_shadow_camera_rgb": [float(v_) for v_ in k_rgb],
        "green_ratio_relative_error": float(k_rgb[1] / k - 1.0),
        "sun_solid_angle_from_green_sr": omega(k_rgb[1]),
        "sun_fraction": light.E_sun_lx / E_lit,
        "sun_to_sky_irradiance": light.E_sun_lx / light.E_sky_lx,
        "sun_xy": list(light.sun_xy),
        "sun_cct_k": params.sun_cct_k,
        "sky_xy": list(light.sky_xy),
        "sky_cct_k": params.sky_cct_k,
        "lit_xy": list(lit_xy),
        "lit_neutral_camera": [float(c) for c in camera.neutral(E_lit_XYZ)],
        "shadow_neutral_camera": [float(c) for c in camera.neutral(light.E_sky_XYZ)],
    }


def _as_exposure(exposure) -> Exposure:
    """A complete exposure: the values not given are :data:`DEFAULT_EXPOSURE`'s.

    ``exposure`` is None, an :class:`~sunshade.image.exposure.Exposure` or a
    dict of its fields (t [s], N [1], S [1]).
    """
    if exposure is None:
        return DEFAULT_EXPOSURE
    given = exposure if isinstance(exposure, Exposure) else Exposure(**dict(exposure))
    if not given.missing:
        return given
    return replace(given, **{name: getattr(DEFAULT_EXPOSURE, name) for name in given.missing})


def _generators(rng, n):
    if rng is None or isinstance(rng, (int, np.integer)):
        rng = np.random.default_rng(rng)
    # Independent streams: the texture does not change when noise is switched on.
    return rng.spawn(n)


def render_pair(params: SceneParams, camera, rng=None, *, exposure=None, shadow_exposure=None,
                noise: str = "none") -> PairRender:
    """The same textured target fully lit and fully shadowed.

    Parameters
    ----------
    params
        Scene; the occluder and penumbra are unused (the whole frame is lit
        in ``lit`` and in umbra in ``shadow``).
    camera
        :class:`sunshade.synthetic.camera.CameraModel`.
    rng
        numpy Generator or integer seed; results are deterministic given it.
    exposure, shadow_exposure
        :class:`sunshade.image.exposure.Exposure` (or dict) of the lit and shadow
        image; ``shadow_exposure`` defaults to ``exposure``.
    noise
        One of :data:`sunshade.synthetic.camera.NOISE_MODES`.

    Returns
    -------
    PairRender
        Frames with mosaics and the physics truth.
    """
    g_tex, g_lit, g_sh = _generators(rng, 3)
    exposure = _as_exposure(exposure)
    shadow_exposure = exposure if shadow_exposure is None else _as_exposure(shadow_exposure)
    albedo, _, info = albedo_map(params, g_tex)
    light = illumination(params)
    tint = np.array([params.albedo_tint[0], 1.0, params.albedo_tint[1]])
    lit = Frame(albedo, 1.0, params.sky_view_factor_lit, tint, light, exposure)
    shadow = Frame(albedo, 0.0, params.sky_view_factor, tint, light, shadow_exposure)
    lit.expose(camera, noise=noise, rng=g_lit)
    shadow.expose(camera, noise=noise, rng=g_sh)
    truth = physics_truth(params, light, camera, sky_view_shadow=params.sky_view_factor,
                          sky_view_lit=params.sky_view_factor_lit)
    truth["albedo"] = {"mean": params.albedo, "tint_XZ": list(params.albedo_tint),
                       "texture_amplitude": params.texture_amplitude,
                       "gradient": params.albedo_gradient, **info}
    return PairRender(lit, shadow, truth)


def render_single(params: SceneParams, camera, rng=None, *, exposure=None,
                  noise: str = "none") -> SingleRender:
    """One frame with a shadow cast on the textured ground.

    Parameters
    ----------
    params
        Scene, including ``occluder``, ``penumbra_px``, ``albedo_gradient``
        and ``patch_albedo_factor``.
    camera
        :class:`sunshade.synthetic.camera.CameraModel`.
    rng
        numpy Generator or integer seed.
    exposure
        :class:`sunshade.image.exposure.Exposure` (or dict).
    noise
        One of :data:`sunshade.synthetic.camera.NOISE_MODES`.

    Returns
    -------
    SingleRender
        Frame with mosaic, the umbra/lit masks and the physics truth.
    """
    g_tex, g_geo, g_noise, g_trap = _generators(rng, 4)
    exposure = _as_exposure(exposure)
    albedo, patch, info = albedo_map(params, g_tex)
    # The pole is made wider than its penumbra so that it keeps an umbra: an erf tail reaches
    # about 3 sigma each side (1 - Phi(3) = 0.13 %), so it counts as a penumbra of 6 sigma.
    polygon = occluder_polygon(params.occluder, params.size, g_geo,
                               penumbra_px=max(params.penumbra_px, params.penumbra_end_px or 0.0,
                                               6.0 * params.penumbra_sigma_px))
    vis = sun_visibility(polygon, params.size, params.penumbra_px, sigma_px=params.penumbra_sigma_px,
                         width_at=_widening_width(params, polygon), max_width_px=params.penumbra_end_px)
    v, v_lit = np.float32(params.sky_view_factor), np.float32(params.sky_view_factor_lit)
    sky = v + (v_lit - v) * vis if v != v_lit else v
    light = illumination(params)
    tint = np.array([params.albedo_tint[0], 1.0, params.albedo_tint[1]])
    umbra = vis == 0.0
    lit = vis == 1.0
    albedo, vis, sky, material, tints, ground, trap_info = _trap_layers(params, g_trap, albedo, vis, sky,
                                                                        polygon)
    frame = Frame(albedo, vis, sky, tint, light, exposure, material=material, tints=tints)
    frame.expose(camera, noise=noise, rng=g_noise)
    umbra &= ground
    lit &= ground
    truth = physics_truth(params, light, camera, sky_view_shadow=params.sky_view_factor,
                          sky_view_lit=params.sky_view_factor_lit)
    n = umbra.size
    truth["albedo"] = {"mean": params.albedo, "tint_XZ": list(params.albedo_tint),
                       "texture_amplitude": params.texture_amplitude,
                       "gradient": params.albedo_gradient, **info,
                       "mean_in_umbra": float(albedo[umbra].mean(dtype=np.float64)) if umbra.any() else None,
                       "mean_in_lit": float(albedo[lit].mean(dtype=np.float64)) if lit.any() else None}
    truth["occluder"] = params.occluder
    truth["penumbra_px"] = params.penumbra_px
    truth["penumbra_sigma_px"] = params.penumbra_sigma_px
    truth["penumbra_end_px"] = params.penumbra_end_px
    truth["cast_shadow"] = bool(umbra.any())
    truth["traps"] = trap_info
    truth["ground_fraction"] = float(ground.mean())
    truth["umbra_fraction"] = float(umbra.sum()) / n
    truth["lit_fraction"] = float(lit.sum()) / n
    truth["penumbra_fraction"] = 1.0 - truth["umbra_fraction"] - truth["lit_fraction"]
    return SingleRender(frame, umbra, lit, patch, polygon, truth)
