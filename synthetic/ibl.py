r"""Image-based lighting: a ground plane and an occluder under a real panorama's light.

A horizontal Lambertian ground (albedo :math:`a`) with black occluders (poles,
walls, boxes) is lit by an HDR panorama: every ground point :math:`p`
receives

.. math:: E(p) = \sum_s L_{sun} \tfrac{\Omega}{n}\cos\theta_s\,v(p, s)
          + \sum_b E_b\,v(p, b),

the sun as a disc of known solid angle :math:`\Omega` sampled by :math:`n`
equal-area directions :math:`s` (its energy and direction are the
panorama's sun, measured by :func:`sunshade.app.sky.measure_sky`), and the sky as
the panorama without the sun, aggregated into blocks :math:`b` whose
horizontal irradiance :math:`E_b` is the exact sum of their pixels'
:math:`L\int\cos\theta\,d\omega`.  :math:`v` is 1 when the ray from
:math:`p` toward the direction misses every occluder.  So the shadowed point
loses part of the sky too, and its sky view factor comes out of the render:
radiance-weighted, :math:`V = \sum_b E_b v / \sum_b E_b` (what the shadow
method needs under *this* sky), and geometric, the same with a uniform sky's
weights (what the seed's uniform-sky model assumes).

The ground is seen from straight above by :class:`sunshade.synthetic.camera.CameraModel`
(one image pixel per ground cell, north up), recorded as a Bayer mosaic and
written as a DNG with a ``truth.json`` sidecar.  Occluders are black and the
ground does not light itself (a plane cannot see itself), so the irradiance
above is the whole light.

References
----------
.. [1] Debevec, P. "Rendering synthetic objects into real scenes: bridging
   traditional and image-based graphics with global illumination and high
   dynamic range photography", SIGGRAPH 1998.
.. [2] Levoy, M. "How dark are outdoor shadows?", Stanford CS178 (2009).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from sunshade.app.config import Settings
from sunshade.app.sky import measure_panorama
from sunshade.app.solve import solve
from sunshade.errors import ConfigError, PhysicsError, RegionError, SunshadeError
from sunshade.image.colorimetry import SRGB_TO_XYZ
from sunshade.image.exposure import Exposure
from sunshade.physics.radiometry import true_sun_solid_angle
from sunshade.physics.skygrid import latlong_band_edges, latlong_grid
from sunshade.synthetic.camera import exposure_truth, get_camera
from sunshade.synthetic.writers import write_dng, write_json

__all__ = [
    "OCCLUDER_KINDS",
    "Occluder",
    "IBLScene",
    "load_ibl_config",
    "sky_blocks",
    "sun_disc_directions",
    "paint_sun",
    "visibility",
    "IBLRender",
    "render_ibl",
    "choose_rois",
    "write_ibl",
    "closed_loop",
    "main",
]


OCCLUDER_KINDS = ("pole", "wall", "box")


@dataclass(frozen=True)
class Occluder:
    """A black occluder standing on the ground.

    Parameters
    ----------
    kind
        ``pole`` (vertical cylinder), ``wall`` or ``box`` (an upright box;
        a wall is a long thin one).
    x, y
        Centre of the footprint [m] (x east, y north).
    height
        Height [m].
    radius
        Pole radius [m].
    length, width
        Box / wall footprint along and across its axis [m].
    yaw_deg
        Axis direction, counter-clockwise from east [°]; ``None`` for a wall
        or box: across the sun's azimuth (the widest shadow).
    """

    kind: str = "box"
    x: float = 0.0
    y: float = 0.0
    height: float = 1.5
    radius: float = 0.15
    length: float = 2.0
    width: float = 2.0
    yaw_deg: float | None = None

    def __post_init__(self):
        if self.kind not in OCCLUDER_KINDS:
            raise ValueError(f"occluder kind must be one of {', '.join(OCCLUDER_KINDS)}, got {self.kind!r}")
        for name in ("height", "radius", "length", "width"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"occluder {name} must be a positive number [m], got {v!r}")


@dataclass(frozen=True)
class IBLScene:
    """Everything the render needs besides the panorama.

    Parameters
    ----------
    occluders
        :class:`Occluder` s.
    size_px
        (width, height) of the image [px], even.
    ground_size_m
        (width, height) of the ground seen [m], centred on (0, 0).
    albedo
        Ground reflectance [1], grey.
    sun_solid_angle_sr
        Ω given to the panorama's sun [sr]; None: the true sun (1 AU).
    sun_samples
        Equal-area samples of the sun's disc.
    sky_rows
        Zenith bins of the sky above the horizon (4× as many azimuth bins).
    camera
        :data:`sunshade.synthetic.camera.CAMERAS` key.
    noise
        :data:`sunshade.synthetic.camera.NOISE_MODES` entry.
    seed
        Noise seed.
    peak_fraction
        Exposure puts the brightest lit channel at this fraction of the
        white level [1].
    roi_max_px
        Largest side of the automatic ROIs [px].
    """

    occluders: tuple = (Occluder(),)
    size_px: tuple[int, int] = (160, 160)
    ground_size_m: tuple[float, float] = (16.0, 16.0)
    albedo: float = 0.2
    sun_solid_angle_sr: float | None = None
    sun_samples: int = 61
    sky_rows: int = 24
    camera: str = "canon-eos-5d-mark-ii"
    noise: str = "none"
    seed: int = 0
    peak_fraction: float = 0.5
    roi_max_px: int = 24

    def __post_init__(self):
        w, h = (int(v) for v in self.size_px)
        if w < 16 or h < 16 or w % 2 or h % 2:
            raise ValueError(f"size_px must be two even numbers >= 16, got {self.size_px!r}")
        if not all(math.isfinite(v) and v > 0 for v in self.ground_size_m):
            raise ValueError(f"ground_size_m must be two positive numbers, got {self.ground_size_m!r}")
        if not 0 < self.albedo <= 1:
            raise ValueError(f"albedo must be in (0, 1], got {self.albedo!r}")
        if self.sun_samples < 1 or self.sky_rows < 2:
            raise ValueError("sun_samples must be >= 1 and sky_rows >= 2")
        if not 0 < self.peak_fraction < 1:
            raise ValueError(f"peak_fraction must be in (0, 1), got {self.peak_fraction!r}")
        object.__setattr__(self, "occluders", tuple(self.occluders))

    @property
    def pixel_m(self) -> tuple[float, float]:
        """Ground size of one pixel (x, y) [m]."""
        return (self.ground_size_m[0] / self.size_px[0], self.ground_size_m[1] / self.size_px[1])

    def as_dict(self) -> dict:
        d = asdict(self)
        d["occluders"] = [asdict(o) for o in self.occluders]
        return d


_SCENE_KEYS = {f for f in IBLScene.__dataclass_fields__} - {"occluders"}


_OCC_KEYS = set(Occluder.__dataclass_fields__)


def load_ibl_config(path) -> IBLScene:
    """Read an IBL scene from TOML (``[scene]`` table, ``[[occluder]]`` array).

    Raises
    ------
    sunshade.errors.ConfigError
        Unknown key, wrong type or bad value, naming the key.
    """
    import tomllib

    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read the IBL config ({exc.strerror or exc})", path=p) from None
    except UnicodeDecodeError:
        raise ConfigError("not UTF-8 text; save the IBL config as UTF-8 TOML", path=p) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML ({exc})", path=p) from None
    except RecursionError:
        raise ConfigError("not valid TOML for an IBL scene: arrays or tables nested too deeply", path=p) from None
    unknown = set(data) - {"scene", "occluder"}
    if unknown:
        raise ConfigError(f"unknown table(s) {', '.join(sorted(unknown))}; use [scene] and [[occluder]]",
                          path=p)
    scene = dict(data.get("scene", {}))
    bad = set(scene) - _SCENE_KEYS
    if bad:
        raise ConfigError(f"unknown key scene.{sorted(bad)[0]}; known: {', '.join(sorted(_SCENE_KEYS))}",
                          path=p)
    occ = []
    for i, o in enumerate(data.get("occluder", [])):
        bad = set(o) - _OCC_KEYS
        if bad:
            raise ConfigError(f"unknown key occluder[{i}].{sorted(bad)[0]}; known: "
                              f"{', '.join(sorted(_OCC_KEYS))}", path=p)
        try:
            occ.append(Occluder(**o))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"occluder[{i}]: {exc}", path=p) from None
    for key in ("size_px", "ground_size_m"):
        if key in scene:
            scene[key] = tuple(scene[key])
    try:
        return IBLScene(occluders=tuple(occ) or (Occluder(),), **scene)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"scene: {exc}", path=p) from None


def sky_blocks(rgb, grid, sun_mask, *, rows: int = 24, camera_to_xyz=None):
    """Aggregate the sky (the panorama without the sun) into direction blocks.

    Parameters
    ----------
    rgb
        (H, W, 3) linear RGB of the panorama.
    grid
        Its :class:`sunshade.physics.skygrid.SkyGrid`.
    sun_mask
        (H, W) bool: the sun's pixels, left out.
    rows
        Zenith bins over [0°, 90°]; 4·rows azimuth bins.

    Returns
    -------
    dict
        ``directions`` (M, 3) ENU unit vectors (luminance-weighted centroid of
        each block), ``irradiance_rgb`` (M, 3) the block's exact horizontal
        irradiance, ``irradiance_y`` (M,), ``cosine_weight`` (M,) [sr] (a
        uniform sky's weights), for non-empty blocks.
    """
    m = np.asarray(SRGB_TO_XYZ if camera_to_xyz is None else camera_to_xyz, dtype=np.float64)
    cw = np.asarray(grid.cosine_weight, dtype=np.float64)
    use = (cw > 0) & ~np.asarray(sun_mask, dtype=bool)
    zen = np.asarray(grid.zenith)[use]
    az = np.asarray(grid.azimuth)[use]
    w = cw[use]
    col = np.asarray(rgb, dtype=np.float64)[use]
    zi = np.clip((zen / (np.pi / 2) * rows).astype(int), 0, rows - 1)
    ai = np.clip((np.mod(az, 2 * np.pi) / (2 * np.pi) * 4 * rows).astype(int), 0, 4 * rows - 1)
    b = zi * 4 * rows + ai
    nb = rows * 4 * rows
    e_rgb = np.stack([np.bincount(b, weights=col[:, c] * w, minlength=nb) for c in range(3)], axis=1)
    e_y = e_rgb @ m[1]
    wsum = np.bincount(b, weights=w, minlength=nb)
    d = grid.directions_at(use)
    # Luminance-weighted centroid, falling back to the geometric one for a black block.
    yw = np.clip(col @ m[1], 0, None) * w
    dsum = np.stack([np.bincount(b, weights=d[:, k] * yw, minlength=nb) for k in range(3)], axis=1)
    dgeo = np.stack([np.bincount(b, weights=d[:, k] * w, minlength=nb) for k in range(3)], axis=1)
    dark = np.linalg.norm(dsum, axis=1) <= 0
    dsum[dark] = dgeo[dark]
    keep = wsum > 0
    dirs = dsum[keep] / np.linalg.norm(dsum[keep], axis=1, keepdims=True)
    return {"directions": dirs, "irradiance_rgb": e_rgb[keep], "irradiance_y": e_y[keep],
            "cosine_weight": wsum[keep]}


def sun_disc_directions(direction, solid_angle: float, n: int) -> np.ndarray:
    r"""Equal-area directions over a disc of solid angle Ω around ``direction``.

    Sunflower pattern: sample :math:`k` sits at :math:`1 - \cos\psi_k =
    (k + \tfrac12)(1-\cos\alpha)/n` and azimuth :math:`k` golden angles, with
    :math:`\Omega = 2\pi(1-\cos\alpha)`; each sample stands for Ω/n.

    Parameters
    ----------
    direction
        (3,) unit vector of the disc's centre.
    solid_angle
        Ω [sr], below 2π.
    n
        Number of samples.

    Returns
    -------
    numpy.ndarray
        (n, 3) unit vectors.
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    one_minus_cos = solid_angle / (2 * np.pi)
    k = np.arange(n) + 0.5
    omc = k / n * one_minus_cos
    cos_psi = 1.0 - omc
    sin_psi = np.sqrt(omc * (2.0 - omc))
    phi = np.arange(n) * np.pi * (3.0 - math.sqrt(5.0))
    helper = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    return (cos_psi[:, None] * d + sin_psi[:, None] * (np.cos(phi)[:, None] * u
                                                        + np.sin(phi)[:, None] * v))


def paint_sun(image, grid, *, zenith_deg: float, azimuth_deg: float, solid_angle_sr: float,
              luminance, subsamples: int = 16) -> np.ndarray:
    """Add a sun disc to a latitude-longitude panorama, conserving its energy.

    Each pixel near the sun gets ``luminance`` × (the solid angle of the disc
    inside it) / (its solid angle), the covered part counted on an
    equal-area sub-grid (uniform in cos θ and φ) and renormalised so the
    disc's pixels hold exactly ``luminance · solid_angle_sr`` of flux.

    Parameters
    ----------
    image
        (H, W) luminance or (H, W, 3) RGB panorama; a new array is returned.
    grid
        Its :class:`sunshade.physics.skygrid.SkyGrid` (``latlong``).
    zenith_deg, azimuth_deg
        The sun's centre [°].
    solid_angle_sr
        Its solid angle Ω [sr].
    luminance
        Its luminance (a number or an RGB triple) [panorama units].
    """
    if grid.projection != "latlong":
        raise ValueError("paint_sun needs a latitude-longitude grid")
    out = np.array(image, dtype=np.float64, copy=True)
    h, w = grid.shape
    zen, az = math.radians(zenith_deg), math.radians(azimuth_deg)
    centre = np.array([math.sin(zen) * math.sin(az), math.sin(zen) * math.cos(az), math.cos(zen)])
    cos_alpha = 1.0 - solid_angle_sr / (2 * np.pi)
    alpha = math.acos(cos_alpha)
    edges = latlong_band_edges(h)
    reach = alpha + 2 * math.pi / w + math.pi / h
    rows = np.nonzero((edges[1:] >= zen - reach) & (edges[:-1] <= zen + reach))[0]
    covered = {}
    q = subsamples
    diag = math.hypot(math.pi / h, 2 * math.pi / w)
    for i in rows:
        ct = np.cos(edges[i]) - (np.arange(q) + 0.5) / q * (np.cos(edges[i]) - np.cos(edges[i + 1]))
        st = np.sqrt(np.clip(1 - ct ** 2, 0, None))
        near = np.nonzero(np.arccos(np.clip(grid.directions_at(i) @ centre, -1, 1)) <= alpha + diag)[0]
        for j in near:
            az_j = float(grid.azimuth[i, j])
            offs = az_j + ((np.arange(q) + 0.5) / q - 0.5) * (2 * math.pi / w)
            x = st[:, None] * np.sin(offs)[None, :]
            y = st[:, None] * np.cos(offs)[None, :]
            z = np.broadcast_to(ct[:, None], x.shape)
            f = float(((x * centre[0] + y * centre[1] + z * centre[2]) >= cos_alpha).mean())
            if f > 0:
                covered[(i, int(j))] = f * float(grid.solid_angle[i, j])
    if not covered:
        raise ValueError("the sun disc falls between the samples; raise subsamples")
    total = sum(covered.values())
    lum = np.asarray(luminance, dtype=np.float64)
    for (i, j), om in covered.items():
        # Renormalised so the painted flux is exactly L·Ω.
        out[i, j] += lum * (om / total) * solid_angle_sr / float(grid.solid_angle[i, j])
    return out


def _hits_box(px, py, d, occ: Occluder, length, width):
    # Slab test in the box's frame, in float32 (metres: 1e-6 is far below a
    # pixel) with reciprocals, on (N, M) arrays updated in place.
    yaw = math.radians(occ.yaw_deg or 0.0)
    c, s = math.cos(yaw), math.sin(yaw)
    f32 = np.float32
    qx = ((px - occ.x) * c + (py - occ.y) * s).astype(f32)[:, None]
    qy = (-(px - occ.x) * s + (py - occ.y) * c).astype(f32)[:, None]
    dx = d[:, 0] * c + d[:, 1] * s
    dy = -d[:, 0] * s + d[:, 1] * c
    tiny = 1e-30
    ix = (1.0 / np.where(np.abs(dx) < tiny, tiny, dx)).astype(f32)[None, :]
    iy = (1.0 / np.where(np.abs(dy) < tiny, tiny, dy)).astype(f32)[None, :]
    hx, hy = f32(0.5 * length), f32(0.5 * width)
    t1 = (-hx - qx) * ix
    t2 = (hx - qx) * ix
    lo = np.minimum(t1, t2)
    hi = np.maximum(t1, t2, out=t1)
    np.multiply(-hy - qy, iy, out=t2)
    t3 = (hy - qy) * iy
    np.maximum(lo, np.minimum(t2, t3), out=lo)
    np.minimum(hi, np.maximum(t2, t3, out=t2), out=hi)
    np.minimum(hi, (occ.height / d[:, 2]).astype(f32)[None, :], out=hi)
    np.maximum(lo, f32(0.0), out=lo)
    return lo < hi


def _hits_pole(px, py, d, occ: Occluder):
    # 2-D ray/circle test on the ray's horizontal part, then the height limit;
    # float32 like the box.
    f32 = np.float32
    ox = (px - occ.x).astype(f32)[:, None]
    oy = (py - occ.y).astype(f32)[:, None]
    c = ox * ox + oy * oy - f32(occ.radius ** 2)
    horiz = np.hypot(d[:, 0], d[:, 1])
    vertical = horiz <= 1e-12
    hsafe = np.where(vertical, 1.0, horiz)
    ux = (d[:, 0] / hsafe).astype(f32)[None, :]
    uy = (d[:, 1] / hsafe).astype(f32)[None, :]
    half_b = ox * ux + oy * uy                    # unit 2-D direction: a = 1
    disc = half_b * half_b - c
    ok = disc >= 0
    sq = np.sqrt(np.maximum(disc, f32(0.0)))
    t_far = -half_b + sq
    t_near = np.maximum(-half_b - sq, f32(0.0))
    # Horizontal distance the ray travels below the top of the pole.
    reach = (occ.height * horiz / np.maximum(d[:, 2], 1e-300)).astype(f32)[None, :]
    hit = ok & (t_near < np.minimum(t_far, reach))
    if vertical.any():
        hit[:, vertical] = (c < 0)
    return hit


def _footprint(px, py, occ: Occluder):
    if occ.kind == "pole":
        return np.hypot(px - occ.x, py - occ.y) <= occ.radius
    yaw = math.radians(occ.yaw_deg or 0.0)
    c, s = math.cos(yaw), math.sin(yaw)
    qx = (px - occ.x) * c + (py - occ.y) * s
    qy = -(px - occ.x) * s + (py - occ.y) * c
    return (np.abs(qx) <= occ.length / 2) & (np.abs(qy) <= occ.width / 2)


def visibility(px, py, directions, occluders) -> np.ndarray:
    """Which directions each ground point sees past the occluders.

    Parameters
    ----------
    px, py
        (N,) ground points [m] (z = 0).
    directions
        (M, 3) ENU unit vectors with z > 0.
    occluders
        :class:`Occluder` s.

    Returns
    -------
    numpy.ndarray
        (N, M) bool, True where the ray reaches the sky.
    """
    px = np.asarray(px, dtype=np.float64)
    py = np.asarray(py, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    d = np.where(d[:, 2:3] > 1e-12, d, np.concatenate([d[:, :2], np.full((len(d), 1), 1e-12)], axis=1))
    vis = np.ones((px.size, d.shape[0]), dtype=bool)
    tan_elev = d[:, 2] / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300)
    for occ in occluders:
        # A ray rising more steeply than the occluder's top seen from the nearest
        # point of its bounding circle cannot hit it: test only the others.
        reach = occ.radius if occ.kind == "pole" else 0.5 * math.hypot(occ.length, occ.width)
        dist = np.hypot(px - occ.x, py - occ.y) - reach
        if np.any(dist <= 0):
            cols = np.arange(d.shape[0])
        else:
            cols = np.nonzero(tan_elev <= occ.height / dist.min())[0]
        if cols.size == 0:
            continue
        dc = d[cols]
        if occ.kind == "pole":
            hit = _hits_pole(px, py, dc, occ)
        else:
            hit = _hits_box(px, py, dc, occ, occ.length, occ.width)
        vis[:, cols] &= ~hit
    return vis


@dataclass
class IBLRender:
    """A rendered ground under a panorama (float fields, before the camera).

    Attributes
    ----------
    scene
        The :class:`IBLScene` (occluders with their yaw resolved).
    irradiance_rgb
        (H, W, 3) horizontal irradiance in the panorama's RGB [units × sr].
    irradiance_y
        (H, W) its luminance part.
    sun_visibility
        (H, W) fraction of the sun's disc each point sees [1].
    sky_view_factor
        (H, W) radiance-weighted V [1].
    sky_view_factor_geometric
        (H, W) V under a uniform sky [1].
    footprint
        (H, W) bool: under an occluder (not ground).
    sun_irradiance, sky_irradiance
        Unoccluded horizontal E_sun and E_sky (luminance) [units × sr].
    sun_luminance
        L_sun of the disc [units].
    """

    scene: IBLScene
    irradiance_rgb: np.ndarray
    irradiance_y: np.ndarray
    sun_visibility: np.ndarray
    sky_view_factor: np.ndarray
    sky_view_factor_geometric: np.ndarray
    footprint: np.ndarray
    sun_irradiance: float
    sky_irradiance: float
    sun_luminance: float
    sun_solid_angle_sr: float
    sun_zenith_deg: float
    sun_azimuth_deg: float
    camera_to_xyz: np.ndarray = field(repr=False)
    extra: dict = field(default_factory=dict)


def _resolve_yaw(scene: IBLScene, sun_azimuth_deg: float) -> IBLScene:
    occ = []
    for o in scene.occluders:
        if o.yaw_deg is None and o.kind != "pole":
            # Axis across the sun's horizontal direction: compass azimuth φ is the
            # direction (sin φ, cos φ); its perpendicular's angle from east is −φ.
            o = replace(o, yaw_deg=float(-sun_azimuth_deg))
        occ.append(o)
    return replace(scene, occluders=tuple(occ))


def render_ibl(rgb, grid, measurement, scene: IBLScene, *, camera_to_xyz=None,
               chunk_elements: int = 2_000_000) -> IBLRender:
    """Render the ground's irradiance under a measured panorama.

    Parameters
    ----------
    rgb
        (H, W, 3) linear RGB of the panorama.
    grid
        Its :class:`sunshade.physics.skygrid.SkyGrid`.
    measurement
        :func:`sunshade.app.sky.measure_sky` of it with ``keep_arrays=True`` and a
        sun found; the sun's pixels are replaced by a disc of
        ``scene.sun_solid_angle_sr`` with the same energy and direction.
    scene
        :class:`IBLScene`.

    Returns
    -------
    IBLRender
    """
    m = np.asarray(SRGB_TO_XYZ if camera_to_xyz is None else camera_to_xyz, dtype=np.float64)
    if not measurement.sun_found or measurement.sun_mask is None:
        raise PhysicsError("the panorama has no sun (or was measured without keep_arrays=True): "
                           "an IBL shadow render needs one")
    omega = float(scene.sun_solid_angle_sr or true_sun_solid_angle())
    scene = _resolve_yaw(scene, measurement.sun_azimuth_deg)
    # The sun's pixels hold the sky behind it too (the measurement's background): that
    # part is sky, the excess is the sun, as in sunshade.app.sky.
    mask = measurement.sun_mask
    behind = np.asarray(measurement.sun_background_rgb if measurement.sun_background_rgb is not None
                        else np.zeros(3), dtype=np.float64)
    sky_rgb = np.array(rgb, dtype=np.float64)
    sky_rgb[mask] = behind
    sky = sky_blocks(sky_rgb, grid, np.zeros(mask.shape, dtype=bool), rows=scene.sky_rows, camera_to_xyz=m)
    # The sun: its pixels' RGB flux normal to its direction, spread over a disc of Ω.
    d_sun = np.asarray(measurement.sun_direction_enu)
    dirs_pix = grid.directions_at(mask)
    cosg = np.clip(dirs_pix @ d_sun, 0, 1)
    e_sun_n_rgb = ((np.asarray(rgb, dtype=np.float64)[mask] - behind)
                   * (np.asarray(grid.solid_angle)[mask] * cosg)[:, None]).sum(axis=0)
    l_sun_rgb = e_sun_n_rgb / omega
    s_dirs = sun_disc_directions(d_sun, omega, scene.sun_samples)
    s_w = np.clip(s_dirs[:, 2], 0, None) * omega / scene.sun_samples
    s_rgb = s_w[:, None] * l_sun_rgb[None, :]
    dirs = np.concatenate([s_dirs, sky["directions"]])
    e_rgb = np.concatenate([s_rgb, sky["irradiance_rgb"]])
    e_y = e_rgb @ m[1]
    n_sun = len(s_dirs)
    w_geo = sky["cosine_weight"]
    e_sky_y = float(e_y[n_sun:].sum())

    W, H = scene.size_px
    pxm, pym = scene.pixel_m
    xs = (np.arange(W) + 0.5) * pxm - scene.ground_size_m[0] / 2
    ys = scene.ground_size_m[1] / 2 - (np.arange(H) + 0.5) * pym
    X, Y = np.meshgrid(xs, ys)
    px, py = X.ravel(), Y.ravel()
    foot = np.zeros(px.size, dtype=bool)
    for o in scene.occluders:
        foot |= _footprint(px, py, o)
    E = np.zeros((px.size, 3))
    sun_vis = np.zeros(px.size)
    V = np.zeros(px.size)
    Vg = np.zeros(px.size)
    # Square tiles, so a tile far from the occluders tests only low rays.
    side = max(2, int(math.sqrt(max(1, chunk_elements // len(dirs)))))
    index = np.arange(px.size).reshape(H, W)
    tiles = [index[i:i + side, j:j + side].ravel() for i in range(0, H, side) for j in range(0, W, side)]
    # One product per tile gives E (RGB), V (radiance-weighted), V (geometric)
    # and the visible share of the sun's disc.
    cols = np.zeros((len(dirs), 6))
    cols[:, :3] = e_rgb
    cols[n_sun:, 3] = e_y[n_sun:] / e_sky_y
    cols[n_sun:, 4] = w_geo / w_geo.sum()
    cols[:n_sun, 5] = 1.0  # a count, divided after: full sun is exactly 1
    for sl in tiles:
        out = visibility(px[sl], py[sl], dirs, scene.occluders).astype(np.float64) @ cols
        E[sl] = out[:, :3]
        V[sl], Vg[sl], sun_vis[sl] = out[:, 3], out[:, 4], out[:, 5] / n_sun
    E[foot] = 0.0
    shape = (H, W)
    ey = E @ m[1]
    return IBLRender(
        scene=scene, irradiance_rgb=E.reshape(H, W, 3), irradiance_y=ey.reshape(shape),
        sun_visibility=sun_vis.reshape(shape), sky_view_factor=V.reshape(shape),
        sky_view_factor_geometric=Vg.reshape(shape), footprint=foot.reshape(shape),
        sun_irradiance=float(e_y[:n_sun].sum()), sky_irradiance=e_sky_y,
        sun_luminance=float(l_sun_rgb @ m[1]), sun_solid_angle_sr=omega,
        sun_zenith_deg=float(measurement.sun_zenith_deg),
        sun_azimuth_deg=float(measurement.sun_azimuth_deg), camera_to_xyz=m,
        extra={"sky_blocks": int(len(w_geo)), "sun_samples": int(n_sun)})


def choose_rois(render: IBLRender, *, max_px: int | None = None):
    """Lit and shadow rectangles (x, y, w, h) [px], even-aligned for a Bayer CFA.

    The shadow ROI is the square deepest inside the umbra (no sun sample
    visible); the lit ROI is a square of the same size in full sun where the
    sky view factor is highest (farthest from the occluders' sky shadow).

    Raises
    ------
    sunshade.errors.RegionError
        The umbra is too small for a 2x2-pixel region at this resolution.
    """
    from scipy import ndimage

    max_px = max_px or render.scene.roi_max_px
    umbra = (render.sun_visibility == 0) & ~render.footprint
    lit = (render.sun_visibility == 1) & ~render.footprint
    # Keep off the image border so the distance transform sees it as an edge.
    for msk in (umbra, lit):
        msk[0, :] = msk[-1, :] = msk[:, 0] = msk[:, -1] = False
    du = ndimage.distance_transform_cdt(umbra, metric="chessboard")
    # Chessboard distance d: every pixel within d - 1 of the centre is umbra.
    r = int(min(du.max() - 1, max_px // 2))
    if r < 2:
        raise RegionError(f"the occluder's umbra is at most {int(du.max())} px from its edge: too "
                          "small for a shadow ROI; raise size_px or the occluder's size")
    i, j = np.unravel_index(np.argmax(du), du.shape)
    shadow = _even_square(i, j, r)
    dl = ndimage.distance_transform_cdt(lit, metric="chessboard")
    ok = dl > r + 1
    if not ok.any():
        raise RegionError("no fully lit area large enough for a lit ROI; enlarge ground_size_m")
    score = np.where(ok, render.sky_view_factor, -1.0)
    i, j = np.unravel_index(np.argmax(score), score.shape)
    lit_roi = _even_square(i, j, r)
    return lit_roi, shadow


def _even_square(i, j, r):
    # Round inward to even coordinates, so the square stays inside [i-r, i+r].
    x0 = -(-(j - r) // 2) * 2
    y0 = -(-(i - r) // 2) * 2
    side = min((j + r + 1 - x0), (i + r + 1 - y0)) // 2 * 2
    return (int(x0), int(y0), int(side), int(side))


def _roi_mean(a, roi):
    x, y, w, h = roi
    return float(np.mean(a[y:y + h, x:x + w]))


def write_ibl(outdir, render: IBLRender, *, stem: str = "render", lit_roi=None, shadow_roi=None,
              panorama: str | None = None, measurement=None) -> dict:
    """Record the render through the camera model to ``<stem>.dng`` and ``truth.json``.

    Returns
    -------
    dict
        The truth: ROIs, k from the float irradiances, the radiance-weighted
        and geometric sky view factors of both ROIs, ρ (both ways), Ω, the
        zenith, the exposure and the camera.
    """
    scene = render.scene
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    if lit_roi is None or shadow_roi is None:
        lit_roi, shadow_roi = choose_rois(render)
    cam = get_camera(scene.camera)
    rgb_to_xyz = render.camera_to_xyz
    xyz = (render.irradiance_rgb @ rgb_to_xyz.T) * (scene.albedo / math.pi)  # reflected radiance
    native = xyz @ cam.matrix.T
    peak = float(native[~render.footprint].max())
    if not peak > 0:
        raise PhysicsError("the rendered ground is black: the panorama gives no light")
    # Exposure puts the brightest channel at peak_fraction of the white level.
    scale = scene.peak_fraction * cam.saturation_luminance_exposure / peak
    f_number, iso = 8.0, 100.0
    exposure = Exposure(exposure_time_s=scale * f_number ** 2 / iso, f_number=f_number, iso=iso)
    rng = np.random.default_rng(scene.seed)
    native = np.clip(native, 0, None)
    # Optical low-pass filter as a 2x2 box over the CFA tile: the three channels
    # of a superpixel see the same ground, so a shadow's gradient (V changes
    # with the distance to the occluder) does not bias Y through the sites'
    # half-pixel offsets.
    h2, w2 = native.shape[0] // 2, native.shape[1] // 2
    olpf = native[:2 * h2, :2 * w2].reshape(h2, 2, w2, 2, 3).mean(axis=(1, 3))
    mosaic = cam.expose(lambda dy, dx, ch: olpf[..., ch], exposure, noise=scene.noise,
                        rng=rng if scene.noise != "none" else None)
    white_xyz = render.irradiance_rgb[lit_roi[1]:lit_roi[1] + lit_roi[3],
                                      lit_roi[0]:lit_roi[0] + lit_roi[2]].reshape(-1, 3).mean(0) @ rgb_to_xyz.T
    dng = write_dng(outdir / f"{stem}.dng", mosaic, cam, exposure, as_shot_neutral=cam.neutral(white_xyz))
    e_lit = _roi_mean(render.irradiance_y, lit_roi)
    e_sh = _roi_mean(render.irradiance_y, shadow_roi)
    v_sh = _roi_mean(render.sky_view_factor, shadow_roi)
    v_lit = _roi_mean(render.sky_view_factor, lit_roi)
    k = e_lit / e_sh
    l_eq = render.sky_irradiance / math.pi
    rho_eq = render.sun_luminance / l_eq
    cosz = math.cos(math.radians(render.sun_zenith_deg))
    truth = {
        "kind": "ibl",
        "panorama": panorama,
        "files": {"dng": dng.name},
        "lit_roi": list(lit_roi),
        "shadow_roi": list(shadow_roi),
        "sun_solid_angle_sr": render.sun_solid_angle_sr,
        "sun_zenith_deg": render.sun_zenith_deg,
        "sun_azimuth_deg": render.sun_azimuth_deg,
        "sun_luminance": render.sun_luminance,
        "sun_irradiance_horizontal": render.sun_irradiance,
        "sky_irradiance_horizontal": render.sky_irradiance,
        "ratio_lit_shadow": k,
        "sky_view_factor": v_sh,
        "sky_view_factor_geometric": _roi_mean(render.sky_view_factor_geometric, shadow_roi),
        "lit_sky_view_factor": v_lit,
        "lit_sky_view_factor_geometric": _roi_mean(render.sky_view_factor_geometric, lit_roi),
        "lit_sun_visibility": _roi_mean(render.sun_visibility, lit_roi),
        "shadow_sun_visibility": _roi_mean(render.sun_visibility, shadow_roi),
        "sun_sky_luminance_ratio": rho_eq,
        "sun_sky_luminance_ratio_note": "L_sun / (E_sky/pi): with sky_view_factor it makes "
                                        "Omega = (k V - 1) pi / (rho cos zenith) exact when the lit "
                                        "ROI sees the whole sky",
        "omega_from_render_sr": (k * v_sh - 1) * math.pi / (rho_eq * cosz),
        "scene": scene.as_dict(),
        "camera": cam.as_dict(),
        "exposure": exposure_truth(exposure),
        "noise": scene.noise,
        "seed": scene.seed,
        "sky_blocks": render.extra.get("sky_blocks"),
        "sun_samples": render.extra.get("sun_samples"),
    }
    if measurement is not None:
        truth["sun_sky_luminance_ratio_mean_sky"] = measurement.sun_sky_luminance_ratio
        truth["sky_mean_luminance"] = measurement.sky_mean_luminance
    write_json(outdir / "truth.json", truth)
    return truth


def closed_loop(panorama, outdir, *, scene: IBLScene | None = None, bootstrap: int = 200,
                threshold: float = 1000.0, colourspace: str = "sRGB", rotate_deg: float = 0.0,
                measured=None) -> dict:
    """Render under a panorama, then run ``solve`` on the DNG with ρ from ``sky``.

    Models for ``solve``: the seed (ρ = 300000, V = 1), the uniform sky
    (ρ = L_sun / mean sky luminance — ``sky``'s ``sun_sky_luminance_ratio`` —
    and the geometric V of the render), and the panorama's own sky
    distribution (ρ = L_sun / (E_sky/π) — ``sun_sky_luminance_ratio_equivalent``
    — and the render's radiance-weighted V), and each half of that correction
    alone (``rho_equivalent_V_geometric``, ``rho_mean_V_radiance``); the
    uniform sky with V = 1 (``uniform_sky_v1``) is the seed's model with a
    measured ρ.

    Parameters
    ----------
    panorama
        Path of a latitude-longitude panorama with a visible sun.
    outdir
        Where the DNG and ``truth.json`` go.
    scene
        :class:`IBLScene` (default: a 2 m x 2 m x 1.5 m box).
    measured
        Optional ``(measurement, rgb, camera_to_xyz)`` from
        ``measure_panorama(panorama, keep_arrays=True, return_rgb=True)``, to
        render several scenes under one panorama without reading it again.

    Returns
    -------
    dict
        ``truth``, the ``sky`` measurement's key numbers and, per model,
        ``rho``, ``V``, ``omega_sr`` and ``error_percent`` against the Ω the
        sun was given.
    """
    scene = scene or IBLScene()
    if measured is None:
        measured = measure_panorama(panorama, threshold=threshold, colourspace=colourspace,
                                    rotate_deg=rotate_deg, keep_arrays=True, return_rgb=True)
    meas, rgb, m = measured
    grid = latlong_grid(*rgb.shape[:2], rotate_deg=meas.rotate_deg)
    render = render_ibl(rgb, grid, meas, scene, camera_to_xyz=m)
    truth = write_ibl(outdir, render, panorama=str(panorama), measurement=meas)
    omega_given = truth["sun_solid_angle_sr"]
    # ρ from sky with the true Ω; rescaled when the scene gave the sun another Ω.
    scale = meas.true_sun_solid_angle_sr / omega_given
    models = {
        "seed": (300_000.0, 1.0),
        "uniform_sky": (meas.sun_sky_luminance_ratio * scale, truth["sky_view_factor_geometric"]),
        "uniform_sky_v1": (meas.sun_sky_luminance_ratio * scale, 1.0),
        "sky_distribution": (meas.sun_sky_luminance_ratio_equivalent * scale, truth["sky_view_factor"]),
        # The two halves of the correction, one at a time.
        "rho_equivalent_V_geometric": (meas.sun_sky_luminance_ratio_equivalent * scale,
                                       truth["sky_view_factor_geometric"]),
        "rho_mean_V_radiance": (meas.sun_sky_luminance_ratio * scale, truth["sky_view_factor"]),
    }
    out = {"panorama": str(panorama), "truth": truth, "omega_given_sr": omega_given,
           "sky": {"sun_zenith_deg": meas.sun_zenith_deg, "sun_azimuth_deg": meas.sun_azimuth_deg,
                   "sun_fraction": meas.sun_fraction, "sun_clipped": meas.sun_clipped,
                   "sun_sky_luminance_ratio": meas.sun_sky_luminance_ratio,
                   "sun_sky_luminance_ratio_equivalent": meas.sun_sky_luminance_ratio_equivalent,
                   "sky_mean_luminance": meas.sky_mean_luminance,
                   "sky_equivalent_luminance": meas.sky_equivalent_luminance},
           "models": {}}
    dng = Path(outdir) / truth["files"]["dng"]
    for name, (rho, v) in models.items():
        st = Settings(lit_roi=tuple(truth["lit_roi"]), shadow_roi=tuple(truth["shadow_roi"]),
                      sun_sky_ratio=float(rho), sun_zenith_deg=float(meas.sun_zenith_deg),
                      sky_view_factor=float(min(v, 1.0)), bootstrap=bootstrap)
        sol = solve(dng, None, st)
        om = sol.sun.sun_solid_angle_sr
        out["models"][name] = {"rho": float(rho), "V": float(v), "k": sol.sun.ratio_lit_shadow,
                               "omega_sr": om, "omega_ci95_sr": list(sol.sun.sun_solid_angle_ci_sr),
                               "error_percent": 100 * (om / omega_given - 1)}
    return out


def main(argv=None) -> int:
    """``python -m sunshade.synthetic.ibl PANORAMA OUTDIR [--config FILE]``: render and close the loop.

    Writes ``OUTDIR/render.dng`` and ``OUTDIR/truth.json`` and prints the Ω
    error of each sky model as JSON.  Errors print one line and return the
    :mod:`sunshade.errors` exit code.
    """
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(prog="python -m sunshade.synthetic.ibl",
                                 description="Render a ground and an occluder under an HDR panorama "
                                             "to a DNG with truth.json, then solve it with rho from "
                                             "'sunshade sky'.")
    ap.add_argument("panorama")
    ap.add_argument("outdir")
    ap.add_argument("--config", default=None, help="IBL scene TOML (configs/ibl-*.toml)")
    ap.add_argument("--rotate", type=float, default=0.0, help="azimuth of the centre column [deg]")
    args = ap.parse_args(argv)
    try:
        scene = load_ibl_config(args.config) if args.config else IBLScene()
        out = closed_loop(args.panorama, args.outdir, scene=scene, rotate_deg=args.rotate)
    except SunshadeError as exc:
        print(f"sunshade.synthetic.ibl: error: {exc}", file=sys.stderr)
        return exc.exit_code
    summary = {"panorama": out["panorama"], "omega_given_sr": out["omega_given_sr"],
               "sky": out["sky"], "models": out["models"],
               "truth": str(Path(args.outdir) / "truth.json")}
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
