"""``sunshade synth``: write a synthetic scene with a known answer.

Only the standard library is imported at module level so that building the
``sunshade`` parser stays fast; numpy, tifffile, OpenImageIO and
colour-science load inside :func:`run`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from sunshade.app.config import EXPOSURE_RANGES
from sunshade.cli import COMMANDS
from sunshade.errors import UsageError, quote
from sunshade.image.exposure import Exposure
from sunshade.synthetic.make import make_pair, make_single
from sunshade.synthetic.skybracket import SkyBracketSpec
from sunshade.synthetic.skyday import render_sky_day

__all__ = [
    "add_parser",
    "run",
]


_CAMERA_NAMES = ("canon-eos-5d-mark-ii", "nikon-d3", "gopro-hero6", "generic-16bit")


#: SceneParams field -> the flag that sets it, so validation errors name the flag.
_FIELD_FLAGS = {
    "size": "--size",
    "sun_solid_angle_sr": "--sun-solid-angle",
    "sun_sky_luminance_ratio": "--sun-sky-ratio",
    "sun_zenith_deg": "--sun-zenith",
    "sky_luminance_cd_m2": "--sky-luminance",
    "sun_cct_k": "--sun-cct",
    "sky_cct_k": "--sky-cct",
    "sky_view_factor_lit": "--sky-view-factor-lit",
    "sky_view_factor": "--sky-view-factor",
    "albedo_gradient": "--albedo-gradient",
    "albedo_tint": "--albedo-tint",
    "albedo": "--albedo",
    "texture_amplitude": "--texture",
    "patch_albedo_factor": "--patch",
    "occluder": "--occluder",
    "penumbra_px": "--penumbra",
    "exposure_time_s": "--exposure-time",
    "f_number": "--f-number",
    "iso": "--iso",
}


def add_parser(subparsers, name: str = "synth", parents=()):
    """Register ``sunshade synth`` on ``subparsers``; returns the sub-parser."""
    p = subparsers.add_parser(
        name, parents=list(parents),
        help=COMMANDS[name].summary,
        description="Render a textured Lambertian ground under a sun and a uniform sky through "
                    "a model RAW camera, and write DNG/EXR/TIFF/JPEG files plus truth.json with "
                    "the known answer (k, the sun's solid angle, and what a green-channel method "
                    "would measure instead).",
    )
    p.add_argument("outdir", metavar="OUTDIR", help="output folder (created)")
    g = p.add_argument_group("output")
    g.add_argument("--kind", default="pair", metavar="pair|single|day",
                   help="pair: lit.* and shadow.* of the same target; single: frame.* with a "
                        "cast shadow and truth masks; day: a fisheye RAW sky bracket (sky/) and a "
                        "pair (ground/) under that same CIE sky and sun, for 'sunshade sky' then "
                        "'sunshade solve' (default: pair)")
    g.add_argument("--formats", default="dng", metavar="LIST",
                   help="comma-separated: dng, exr, exr-half, tiff, tiff-float, jpeg (default: dng)")
    g.add_argument("--size", default="640x480", metavar="WxH",
                   help="image size in pixels, both even (default: 640x480; 6000x4000 is 24 MP)")
    g.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default: 0)")
    g.add_argument("--dng-tile", type=int, default=None, metavar="PX",
                   help="write the DNG in square tiles of PX pixels (a multiple of 16) instead of one strip")
    g.add_argument("--dng-compression", default=None, choices=("jpeg",),
                   help="jpeg: lossless-JPEG (SOF3) DNG data, as cameras write them (default: uncompressed)")
    c = p.add_argument_group("camera")
    c.add_argument("--camera", default="canon-eos-5d-mark-ii", metavar="NAME",
                   help="camera preset: " + ", ".join(_CAMERA_NAMES) + " (default: canon-eos-5d-mark-ii)")
    c.add_argument("--cfa", default=None, metavar="RGGB",
                   help="CFA layout RGGB, BGGR, GRBG or GBRG (default: the camera's)")
    c.add_argument("--bits", type=int, default=None, metavar="N",
                   help="bit depth 12, 14 or 16 (default: the camera's)")
    c.add_argument("--noise", default="iso", metavar="none|low|iso",
                   help="none: exact; low: shot+read noise at base-ISO gain; iso: gain follows ISO "
                        "(default: iso)")
    c.add_argument("--exposure-time", type=float, default=1 / 500, metavar="S",
                   help="lit (or single) image shutter time [s] (default: 1/500)")
    c.add_argument("--f-number", type=float, default=8.0, metavar="N", help="f-number (default: 8)")
    c.add_argument("--iso", type=float, default=100.0, metavar="N", help="ISO (default: 100)")
    c.add_argument("--shadow-exposure-time", type=float, default=None, metavar="S",
                   help="shadow image shutter time [s] (default: as the lit image)")
    c.add_argument("--shadow-f-number", type=float, default=None, metavar="N")
    c.add_argument("--shadow-iso", type=float, default=None, metavar="N")
    c.add_argument("--datetime", default="2024-06-21 12:00:00", metavar="'YYYY-MM-DD HH:MM:SS'",
                   help="DateTimeOriginal (default: 2024-06-21 12:00:00)")
    c.add_argument("--utc-offset", default="+00:00", metavar="+HH:MM|none",
                   help="OffsetTimeOriginal (default: +00:00); 'none' writes none, as many cameras do")
    c.add_argument("--gps", default=None, metavar="LAT,LON[,ALT]",
                   help="write a GPS IFD (degrees north/east, metres)")
    c.add_argument("--gps-time", default=None, metavar="'YYYY-MM-DD HH:MM:SS'",
                   help="with --gps: the GPS receiver's UTC time, written as GPSDateStamp and "
                        "GPSTimeStamp (default: none written)")
    s = p.add_argument_group("scene")
    s.add_argument("--sun-solid-angle", type=float, default=None, metavar="SR",
                   help="sun's solid angle [sr] (default: the true sun, 6.79e-5)")
    s.add_argument("--sun-sky-ratio", type=float, default=300000.0, metavar="R",
                   help="L_sun / L_sky (default: 300000)")
    s.add_argument("--sun-zenith", type=float, default=0.0, metavar="DEG",
                   help="solar zenith angle [deg] (default: 0, the sun overhead as in the seed exercise; `sunshade solve` assumes 0 unless told)")
    s.add_argument("--sky-view-factor", type=float, default=1.0, metavar="V",
                   help="sky view factor in the shadow (default: 1)")
    s.add_argument("--sky-view-factor-lit", type=float, default=1.0, metavar="V",
                   help="sky view factor at lit points (default: 1)")
    s.add_argument("--sky-luminance", type=float, default=5000.0, metavar="CD_M2",
                   help="sky luminance [cd/m2] (default: 5000)")
    s.add_argument("--sun-cct", type=float, default=5500.0, metavar="K", help="sun CCT [K] (default: 5500)")
    s.add_argument("--sky-cct", type=float, default=12000.0, metavar="K", help="sky CCT [K] (default: 12000)")
    s.add_argument("--albedo", type=float, default=0.18, metavar="A", help="mean albedo (default: 0.18)")
    s.add_argument("--albedo-tint", default=None, metavar="X,Z",
                   help="albedo X and Z multipliers relative to Y (default: 1,1 = grey)")
    s.add_argument("--texture", type=float, default=0.12, metavar="X",
                   help="relative std of the albedo texture (default: 0.12)")
    s.add_argument("--albedo-gradient", type=float, default=0.1, metavar="X",
                   help="relative albedo change across the frame (default: 0.1)")
    s.add_argument("--patch", type=float, default=None, metavar="FACTOR",
                   help="add a darker material patch with this albedo factor, e.g. 0.5 (single)")
    s.add_argument("--occluder", default="blob", metavar="blob|pole|edge",
                   help="shadow caster for --kind single (default: blob)")
    s.add_argument("--penumbra", type=float, default=8.0, metavar="PX",
                   help="penumbra width [px] for --kind single (default: 8)")
    d = p.add_argument_group("day (--kind day: the sky's bracket; --size is the ground's photos)")
    d.add_argument("--sky-type", default="clear", metavar="clear|uniform|N",
                   help="CIE general sky type: clear (12), uniform (5) or 1-15 (default: clear); "
                        "--sky-luminance is its zenith luminance and --sun-sky-ratio the sun's "
                        "luminance over it")
    d.add_argument("--sun-azimuth", type=float, default=135.0, metavar="DEG",
                   help="sun azimuth, clockwise from north (the top of the fisheye frame) [deg] "
                        "(default: 135)")
    d.add_argument("--sky-size", default="768x512", metavar="WxH",
                   help="the sky frames' size, the image circle inscribed (default: 768x512)")
    d.add_argument("--projection", default="equisolid", choices=("equisolid", "equidistant", "stereographic"),
                   help="the fisheye's projection (default: equisolid)")
    d.add_argument("--fov", type=float, default=180.0, metavar="DEG",
                   help="the fisheye's field of view across the circle [deg] (default: 180)")
    d.add_argument("--bracket-frames", type=int, default=3, metavar="N",
                   help="frames in the bracket, 1-9 (default: 3)")
    d.add_argument("--bracket-stops", type=float, default=3.0, metavar="EV",
                   help="spacing of the bracket's frames [EV] (default: 3); the shortest frame has "
                        "an ND filter that keeps the sun unclipped")
    p.set_defaults(func=run)
    return p


#: ``--sky-type`` names → CIE general sky types.
_SKY_TYPES = {"clear": 12, "uniform": 5}


def _size(text: str, flag: str = "--size") -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", str(text))
    if not m:
        raise UsageError(f"{flag} must look like 640x480 (width x height), got {quote(text)}")
    w, h = int(m.group(1)), int(m.group(2))
    if w < 32 or h < 32 or w % 2 or h % 2 or w * h > 120_000_000:
        raise UsageError(f"{flag} must be even width and height >= 32 and at most 120 MP, got {quote(text)}")
    return w, h


def _floats(text, flag, n_min, n_max):
    try:
        values = [float(v) for v in str(text).split(",")]
    except ValueError:
        raise UsageError(f"{flag} must be comma-separated numbers, got {quote(text)}") from None
    if not n_min <= len(values) <= n_max:
        raise UsageError(f"{flag} needs {n_min}–{n_max} numbers, got {quote(text)}")
    return values


def _flagged(exc: Exception) -> UsageError:
    """Turn a library ValueError into a UsageError that names the flag."""
    msg = str(exc)
    for field_name, flag in _FIELD_FLAGS.items():
        if re.match(rf"{field_name}\b", msg):
            return UsageError(f"{flag}: {msg[len(field_name):].strip()}")
    return UsageError(msg)


def _options(args) -> dict:
    kind = str(args.kind).lower()
    if kind not in ("pair", "single", "day"):
        raise UsageError(f"--kind must be pair, single or day, got {quote(args.kind)}")
    noise = str(args.noise).lower()
    if noise not in ("none", "low", "iso"):
        raise UsageError(f"--noise must be none, low or iso, got {quote(args.noise)}")
    cfa = None if args.cfa is None else str(args.cfa).upper()
    if cfa is not None and cfa not in ("RGGB", "BGGR", "GRBG", "GBRG"):
        raise UsageError(f"--cfa must be RGGB, BGGR, GRBG or GBRG, got {quote(args.cfa)}")
    if args.seed < 0:
        raise UsageError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.bits is not None and args.bits not in (12, 14, 16):
        raise UsageError(f"--bits must be 12, 14 or 16, got {args.bits!r}")
    camera = str(args.camera).lower()
    if camera not in _CAMERA_NAMES:
        raise UsageError(f"--camera must be one of {', '.join(_CAMERA_NAMES)}, got {quote(args.camera)}")
    occluder = str(args.occluder).lower()
    if occluder not in ("blob", "pole", "edge"):
        raise UsageError(f"--occluder must be blob, pole or edge, got {quote(args.occluder)}")
    gps = None
    if args.gps is not None:
        v = _floats(args.gps, "--gps", 2, 3)
        if not (-90 <= v[0] <= 90 and -180 <= v[1] <= 180):
            raise UsageError(f"--gps latitude must be in [-90, 90] and longitude in [-180, 180], got {quote(args.gps)}")
        gps = {"latitude": v[0], "longitude": v[1], "altitude": v[2] if len(v) > 2 else 0.0}
    if args.gps_time is not None:
        if gps is None:
            raise UsageError("--gps-time needs --gps (the time stamps live in the GPS IFD)")
        if not re.fullmatch(r"\d{4}-\d\d-\d\d[ T]\d\d:\d\d:\d\d", str(args.gps_time).strip()):
            raise UsageError(f"--gps-time must look like '2024-06-21 19:30:00' (UTC), got {quote(args.gps_time)}")
        gps["utc"] = str(args.gps_time).strip()
    offset = None if str(args.utc_offset).lower() == "none" else str(args.utc_offset)
    if offset is not None and not re.fullmatch(r"[+-]\d\d:\d\d", offset):
        raise UsageError(f"--utc-offset must look like +02:00 (or 'none'), got {quote(args.utc_offset)}")
    if not re.fullmatch(r"\d{4}[-:]\d\d[-:]\d\d[ T]\d\d:\d\d:\d\d", str(args.datetime).strip()):
        raise UsageError(f"--datetime must look like '2024-06-21 12:00:00', got {quote(args.datetime)}")
    formats = [f for f in str(args.formats).replace(" ", "").lower().split(",") if f]
    known = ("dng", "exr", "exr-half", "tiff", "tiff-float", "jpeg", "jpg", "tif")
    bad = [f for f in formats if f not in known]
    if bad or not formats:
        raise UsageError(f"--formats: unknown format {', '.join(bad) or '(none given)'}; "
                         "choose from dng, exr, exr-half, tiff, tiff-float, jpeg")
    for flag, field, value in (
            ("--exposure-time", "exposure_time_s", args.exposure_time),
            ("--f-number", "f_number", args.f_number), ("--iso", "iso", args.iso),
            ("--shadow-exposure-time", "exposure_time_s", args.shadow_exposure_time),
            ("--shadow-f-number", "f_number", args.shadow_f_number),
            ("--shadow-iso", "iso", args.shadow_iso)):
        # The ranges 'solve' takes: a DNG's EXIF rationals cannot hold 1e308 s.
        lo, hi, _ = EXPOSURE_RANGES[field]
        if value is not None and not lo <= value <= hi:
            raise UsageError(f"{flag} must be in [{lo:g}, {hi:g}], got {quote(value)}")
    scene = {
        "sun_sky_luminance_ratio": args.sun_sky_ratio,
        "sun_zenith_deg": args.sun_zenith,
        "sky_view_factor": args.sky_view_factor,
        "sky_view_factor_lit": args.sky_view_factor_lit,
        "sky_luminance_cd_m2": args.sky_luminance,
        "sun_cct_k": args.sun_cct,
        "sky_cct_k": args.sky_cct,
        "albedo": args.albedo,
        "texture_amplitude": args.texture,
        "albedo_gradient": args.albedo_gradient,
        "patch_albedo_factor": args.patch,
        "occluder": occluder,
        "penumbra_px": args.penumbra,
    }
    if args.sun_solid_angle is not None:
        scene["sun_solid_angle_sr"] = args.sun_solid_angle
    if args.albedo_tint is not None:
        scene["albedo_tint"] = tuple(_floats(args.albedo_tint, "--albedo-tint", 2, 2))
    exposure = Exposure(exposure_time_s=args.exposure_time, f_number=args.f_number, iso=args.iso)
    shadow = Exposure(
        exposure_time_s=args.shadow_exposure_time if args.shadow_exposure_time is not None
        else args.exposure_time,
        f_number=args.shadow_f_number if args.shadow_f_number is not None else args.f_number,
        iso=args.shadow_iso if args.shadow_iso is not None else args.iso,
    )
    if kind == "single" and shadow != exposure:
        raise UsageError("--shadow-exposure-time/--shadow-f-number/--shadow-iso apply to --kind pair only")
    common = dict(formats=",".join(formats), camera=camera, cfa=cfa, bits=args.bits,
                  size=_size(args.size), noise=noise, seed=args.seed,
                  datetime_original=str(args.datetime).strip(), offset_time=offset,
                  gps=gps, exposure=exposure, dng_tile=args.dng_tile, dng_compression=args.dng_compression,
                  **scene)
    if args.dng_tile is not None and (args.dng_tile < 16 or args.dng_tile % 16):
        raise UsageError(f"--dng-tile must be a multiple of 16 pixels, got {args.dng_tile}")
    if kind in ("pair", "day"):
        common["shadow_exposure"] = shadow
    return kind, common


def _day_spec(args, options: dict):
    """The :class:`SkyBracketSpec` of ``--kind day`` and the ground's remaining options."""
    for flag, value in (("--cfa", args.cfa), ("--bits", args.bits), ("--sun-solid-angle", args.sun_solid_angle),
                        ("--dng-tile", args.dng_tile), ("--dng-compression", args.dng_compression)):
        if value is not None:
            raise UsageError(f"{flag} is not for --kind day: the day is the true sun, shot by the "
                             "camera preset's own sensor")
    text = str(args.sky_type).lower()
    sky_type = _SKY_TYPES.get(text)
    if sky_type is None:
        try:
            sky_type = int(text)
        except ValueError:
            sky_type = None
        if sky_type is None or not 1 <= sky_type <= 15:
            raise UsageError(f"--sky-type must be clear, uniform or a CIE type 1-15, got {quote(args.sky_type)}")
    if not 1 <= args.bracket_frames <= 9:
        raise UsageError(f"--bracket-frames must be 1-9, got {args.bracket_frames}")
    if not 0 < args.bracket_stops <= 8:
        raise UsageError(f"--bracket-stops must be in (0, 8] EV, got {args.bracket_stops:g}")
    if not 0 <= args.sun_zenith < 85:
        # The bracket's sun must clear the horizon by more than the lens's spread.
        raise UsageError(f"--sun-zenith must be in [0, 85) degrees for --kind day, got {args.sun_zenith:g}")
    if not math.isfinite(args.sun_azimuth):
        raise UsageError(f"--sun-azimuth must be a finite number of degrees, got {args.sun_azimuth:g}")
    if not 90 <= args.fov <= 230:
        raise UsageError(f"--fov must be in [90, 230] degrees for the day's fisheye, got {args.fov:g}")
    sw, sh = _size(args.sky_size, "--sky-size")
    if sw * sh > 60_000_000:
        raise UsageError(f"--sky-size must be at most 60 MP, got {quote(args.sky_size)}")
    for flag, value in (("--sky-luminance", args.sky_luminance), ("--sun-sky-ratio", args.sun_sky_ratio)):
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"{flag} must be a positive number, got {value:g}")
    spec = SkyBracketSpec(width=sw, height=sh, projection=args.projection, fov_deg=args.fov,
                          sun_zenith_deg=args.sun_zenith, sun_azimuth_deg=args.sun_azimuth % 360.0,
                          sky_type=sky_type, zenith_luminance=args.sky_luminance,
                          sun_luminance=args.sun_sky_ratio * args.sky_luminance, frames=args.bracket_frames,
                          stops=args.bracket_stops, noise=options["noise"], camera=options["camera"],
                          sun_cct_k=args.sun_cct, sky_cct_k=args.sky_cct, seed=args.seed)
    pair = {k: v for k, v in options.items()
            if k not in ("camera", "cfa", "bits", "noise", "seed", "size", "dng_tile", "dng_compression",
                         "sun_sky_luminance_ratio", "sky_luminance_cd_m2", "sun_zenith_deg", "sun_cct_k",
                         "sky_cct_k", "sky_view_factor", "sun_solid_angle_sr")}
    return spec, pair


def _run_day(args, options, outdir: Path) -> int:
    spec, pair = _day_spec(args, options)
    try:
        truth = render_sky_day(outdir, spec, size=options["size"], sky_view_factor=args.sky_view_factor, **pair)
    except ValueError as exc:
        raise _flagged(exc) from None
    except OSError as exc:
        raise UsageError(f"OUTDIR {outdir}: cannot write: {exc}") from None
    sky = [str(outdir / f) for f in truth["sky_files"]]
    nd = " ".join(f"--nd {Path(k).name}={v:g}" for k, v in truth["nd"].items())
    print(f"sunshade synth: wrote a day to {outdir}/: {len(sky)} sky frames in sky/, lit and shadow in ground/")
    print(f"truth: Omega = {truth['sun_solid_angle_sr']:.4e} sr, zenith {truth['sun_zenith_deg']:g} deg, "
          f"CIE sky type {truth['sky_type']} (E_sky / (pi mean L_sky) = {truth['sky_uniformity']:.3f}), "
          f"k = {truth['ratio_lit_shadow']:.4f}, V = {truth['sky_view_factor']:g}")
    print(f"       rho for solve ({truth['rho_key']}) = {truth['rho_for_solve']:.6g}; "
          f"the mean-sky rho = {truth['rho_mean_sky']:.6g}")
    print("measure the sky, then give its rho to solve:")
    print(f"  sunshade sky {' '.join(sky)} --projection {truth['projection']} --fov {truth['fov_deg']:g} {nd} --json")
    print(f"  sunshade solve {outdir / truth['lit']} {outdir / truth['shadow']} --sun-sky-ratio "
          f"<its {truth['rho_key']}> --sun-zenith <its sun_zenith_deg>"
          + (f" --sky-view-factor {truth['sky_view_factor']:g}" if truth["sky_view_factor"] != 1 else ""))
    return 0


def _fmt_exposure(d: dict) -> str:
    t = d["exposure_time_s"]
    ts = f"1/{round(1 / t):g}" if t < 1 and abs(1 / t - round(1 / t)) < 1e-6 else f"{t:g}"
    return f"{ts} s, f/{d['f_number']:g}, ISO {d['iso']:g}"


def run(args) -> int:
    """Write the scene described by ``args``; print files and the key truth numbers."""
    kind, options = _options(args)
    outdir = Path(args.outdir)
    if outdir.exists() and not outdir.is_dir():
        raise UsageError(f"OUTDIR {outdir} exists and is not a folder")

    if kind == "day":
        return _run_day(args, options, outdir)

    import numpy as np

    try:
        # An overflow is the flags' (a sun-sky ratio of 1e308), said once, not as numpy warnings.
        with np.errstate(over="raise", invalid="raise"):
            truth = (make_pair if kind == "pair" else make_single)(outdir, **options)
    except FloatingPointError as exc:
        raise UsageError(f"the scene's light overflows a float ({exc}); give values nearer the defaults "
                         "(--sun-sky-ratio, --sky-luminance, --exposure-time, --iso)") from None
    except ValueError as exc:
        raise _flagged(exc) from None
    except OSError as exc:
        raise UsageError(f"OUTDIR {outdir}: cannot write: {exc}") from None

    print(f"sunshade synth: wrote {len(truth['files'])} files to {outdir}/:")
    for name in truth["files"]:
        print(f"  {outdir / name}")
    k, kg = truth["ratio_lit_shadow"], truth["ratio_lit_shadow_green"]
    print(f"truth: k = E_lit/E_shadow = {k:.4f}  (green channel would give {kg:.4f}, "
          f"{100 * (kg / k - 1):+.1f} %)")
    print(f"       Omega = {truth['sun_solid_angle_sr']:.4e} sr, rho = {truth['sun_sky_luminance_ratio']:g}, "
          f"zenith = {truth['sun_zenith_deg']:g} deg, V = {truth['sky_view_factor']:g}, "
          f"sun fraction = {truth['sun_fraction']:.3f}")
    print(f"       sun {truth['sun_cct_k']:g} K, sky {truth['sky_cct_k']:g} K; camera "
          f"{truth['camera']['name']} {truth['camera']['cfa']} {truth['camera']['bits']}-bit, "
          f"noise {truth['noise']['mode']}, seed {truth['seed']}")
    for name, img in truth["images"].items():
        clip = f", {100 * img['clipped_fraction']:.2f} % clipped" if img["clipped_fraction"] else ""
        print(f"       {name}: {_fmt_exposure(img)}{clip}")
    if kind == "single":
        print(f"       umbra {100 * truth['umbra_fraction']:.1f} %, lit {100 * truth['lit_fraction']:.1f} % "
              f"of the frame, penumbra {truth['penumbra_px']:g} px ({truth['occluder']})")
    return 0
