"""``sunshade sky``: the sun and the sky measured from an HDR panorama or a RAW bracket (docs/sky.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from sunshade.app.falloff import FalloffRequest
from sunshade.app.sky import measure_panorama
from sunshade.app.skyraw import BracketRequest, measure_bracket
from sunshade.cli import COMMANDS
from sunshade.errors import UsageError, quote
from sunshade.io.formats import image_kind
from sunshade.io.hdrout import write_sky_exr
from sunshade.io.rows import dumps
from sunshade.physics.skygrid import PROJECTIONS
from sunshade.report.plots import plot_measurement
from sunshade.report.skyplot import plot_bracket
from sunshade.report.tables import format_measurement

__all__ = [
    "add_parser",
    "check_bracket_tables",
    "parse_assignments",
    "run",
]


def add_parser(subparsers, *, name: str = "sky", parents=()):
    p = subparsers.add_parser(
        name, parents=list(parents),
        help=COMMANDS[name].summary,
        description="Measure the sun and sky from a calibrated HDR panorama, or from a bracket of RAW "
                    "frames (fisheye or any lens) merged per CFA site: the sun's direction, E_sun and "
                    "E_sky on a horizontal plane with exact per-pixel solid angles, and "
                    "rho = L_sun/L_sky for 'sunshade solve --sun-sky-ratio'.")
    p.add_argument("panorama", metavar="FILE", nargs="+",
                   help="one latitude-longitude HDR/EXR or fisheye image, or the RAW frames of one bracket "
                        "(or a single RAW frame)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="write the panorama (or merged bracket) with the sun, circle and horizon found")
    p.add_argument("--projection", choices=PROJECTIONS, default=None,
                   help="latlong (the default for a panorama) or the lens's projection (needed for RAW)")
    p.add_argument("--fov", dest="fov", type=float, default=180.0, metavar="DEG",
                   help="lens field of view across the image circle [deg] (default 180)")
    p.add_argument("--up", choices=("y", "z"), default=None,
                   help="up axis of the file's frame for sun_direction_file (default: the file's "
                        "oiio:updirection, else y)")
    p.add_argument("--rotate", type=float, default=0.0, metavar="DEG",
                   help="azimuth of the panorama's centre column (lens: top of the level frame) [deg]; "
                        "its compass bearing gives compass azimuths (default 0)")
    p.add_argument("--colourspace", "--colorspace", dest="colourspace", default="sRGB", metavar="NAME",
                   help="RGB colourspace of the file (default sRGB/BT.709; e.g. ACEScg)")
    p.add_argument("--threshold", type=float, default=1000.0, metavar="F",
                   help="sun pixels exceed F x the sky's median luminance (default 1000)")
    p.add_argument("--max-sun-radius", dest="max_sun_radius", type=float, default=5.0, metavar="DEG",
                   help="the sun region must fit within this angle of its centre [deg] (default 5)")
    p.add_argument("--lens-spread", dest="lens_spread", type=float, default=1.0, metavar="DEG",
                   help="how far the lens spreads the sun's disc [deg]; a larger 'sun' is flagged as "
                        "not the sun (default 1)")
    p.add_argument("--measured-illuminance", dest="measured_illuminance", type=float, default=None,
                   metavar="LUX", help="horizontal illuminance measured at the camera [lx]: fill a "
                                       "clipped sun's disc to match it (panorama in cd/m^2)")
    p.add_argument("--colour", "--color", dest="colour", action="store_true",
                   help="also report the chromaticity and CCT of the sun's and the sky's light "
                        "(RAW: from the merged CFA sites through the camera's colour matrix)")
    p.add_argument("--max-megapixels", dest="max_megapixels", type=float, default=400.0, metavar="MP",
                   help="refuse larger frames (default 400)")
    raw = p.add_argument_group("RAW brackets")
    raw.add_argument("--circle", default=None, metavar="CX,CY,R",
                     help="the fisheye's image circle in viewer pixels (default: detected)")
    raw.add_argument("--camera-tilt", dest="camera_tilt", type=float, default=0.0, metavar="DEG",
                     help="angle of the optical axis from the zenith [deg] (default 0: looking up)")
    raw.add_argument("--camera-azimuth", dest="camera_azimuth", type=float, default=0.0, metavar="DEG",
                     help="compass azimuth the camera tilts toward [deg] (default 0)")
    raw.add_argument("--nd", action="append", default=[], metavar="FILE=STOPS",
                     help="a frame shot through a neutral-density filter of STOPS (repeat per frame)")
    raw.add_argument("--exposure", action="append", default=[], metavar="FILE=SECONDS",
                     help="a frame's exposure time, replacing its EXIF one (e.g. sky_3.dng=1/8000)")
    raw.add_argument("--flat", default=None, metavar="FILE",
                     help="flat-field frame of the same lens and camera for the falloff correction")
    raw.add_argument("--lens-profile", dest="lens_profile", default=None, metavar="auto|NAME",
                     help="correct the falloff with lensfun's profile of the lens")
    raw.add_argument("--no-gainmap", dest="gainmap", action="store_false",
                     help="do not apply the DNG's GainMap opcodes")
    raw.add_argument("--hdr-out", dest="hdr_out", default=None, metavar="FILE.exr",
                     help="write the merged scene-linear HDR (linear BT.709, cd/m^2) with the "
                          "projection in its metadata")
    p.set_defaults(func=run)
    return p


def _number(text: str, flag: str) -> float:
    try:
        if "/" in text:
            a, b = text.split("/", 1)
            return float(a) / float(b)
        return float(text)
    except (ValueError, ZeroDivisionError):
        raise UsageError(f"{flag}: {text!r} is not a number") from None


def parse_assignments(items, flag: str, *, positive: bool = True, allow_zero: bool = False) -> dict:
    """``FILE=VALUE`` strings → {FILE: value}."""
    out = {}
    for item in items:
        name, sep, value = str(item).rpartition("=")
        if not sep or not name:
            raise UsageError(f"{flag} takes FILE=VALUE, got {item!r}")
        v = _number(value, flag)
        if not (v > 0 or (allow_zero and v == 0)) and positive:
            raise UsageError(f"{flag} {item}: the value must be {'>= 0' if allow_zero else 'positive'}")
        out[name] = v
    return out


def _circle(text):
    if text is None:
        return None
    parts = text.split(",")
    if len(parts) != 3:
        raise UsageError(f"--circle takes CX,CY,R in pixels, got {text!r}")
    cx, cy, r = (_number(v, "--circle") for v in parts)
    if not r > 0:
        raise UsageError(f"--circle: the radius must be positive, got {r:g}")
    return cx, cy, r


def check_bracket_tables(files, nd: dict, exposure: dict, *, flat=None, lens_profile=None) -> None:
    """Every ``--nd``/``--exposure`` names a frame given, and one falloff source at most (CLI and API)."""
    names = {str(f) for f in files} | {Path(f).name for f in files}
    for flag, table in (("--nd", nd), ("--exposure", exposure)):
        for key in table:
            if key not in names:
                raise UsageError(f"{flag} {key}: not one of the frames given")
    if flat is not None and lens_profile is not None:
        raise UsageError("give one of --flat and --lens-profile: both correct the same falloff")


def _bracket(args):
    files = [str(f) for f in args.panorama]
    if args.projection is None:
        raise UsageError(f"{quote(files[0])}: a RAW frame is shot through a lens, not a panorama: give "
                         "--projection equisolid|equidistant|stereographic|rectilinear and --fov DEG")
    nd = parse_assignments(args.nd, "--nd", allow_zero=True)
    ex = parse_assignments(args.exposure, "--exposure")
    check_bracket_tables(files, nd, ex, flat=args.flat, lens_profile=args.lens_profile)
    req = BracketRequest(
        projection=args.projection, fov_deg=args.fov, circle=_circle(args.circle), rotate_deg=args.rotate,
        camera_tilt_deg=args.camera_tilt, camera_azimuth_deg=args.camera_azimuth, nd_stops=nd,
        exposure_time_s=ex, threshold=args.threshold, max_sun_radius_deg=args.max_sun_radius,
        lens_spread_deg=args.lens_spread, measured_illuminance=args.measured_illuminance,
        falloff=FalloffRequest(gainmap=args.gainmap, flat=args.flat, lens_profile=args.lens_profile,
                               max_megapixels=args.max_megapixels),
        max_megapixels=args.max_megapixels, colour=args.colour)
    return measure_bracket(files, req, keep_arrays=bool(args.plot), return_rgb=True)


def run(args: argparse.Namespace) -> int:
    if args.plot and not str(args.plot).lower().endswith(".png"):
        raise UsageError(f"--plot writes a PNG; give a file name ending in .png, got {quote(args.plot)}")
    if args.hdr_out and not str(args.hdr_out).lower().endswith(".exr"):
        raise UsageError(f"--hdr-out writes OpenEXR; give a file name ending in .exr, got {quote(args.hdr_out)}")
    kinds = [image_kind(f) for f in args.panorama]
    if "raw" in kinds:
        if set(kinds) != {"raw"}:
            raise UsageError("a bracket is merged from RAW frames only: give either RAW files or one "
                             "HDR panorama")
        meas, rgb, m, grid = _bracket(args)
        if args.hdr_out:
            write_sky_exr(args.hdr_out, rgb, m, meas)
        if args.plot:
            plot_bracket(meas, rgb, grid, args.plot, camera_to_xyz=m)
    else:
        if len(args.panorama) > 1:
            raise UsageError(f"{len(args.panorama)} files given: a bracket is merged from RAW frames; "
                             "an HDR panorama is measured on its own")
        for flag, value in (("--circle", args.circle), ("--nd", args.nd), ("--exposure", args.exposure),
                            ("--hdr-out", args.hdr_out), ("--flat", args.flat),
                            ("--lens-profile", args.lens_profile)):
            if value:
                raise UsageError(f"{flag} is for RAW brackets; {quote(args.panorama[0])} is a merged panorama")
        if args.camera_tilt:
            raise UsageError("--camera-tilt is for RAW brackets; a panorama is level")
        meas, rgb, m = measure_panorama(
            args.panorama[0], projection=args.projection or "latlong", fov_deg=args.fov, up=args.up,
            rotate_deg=args.rotate, colourspace=args.colourspace, threshold=args.threshold,
            max_sun_radius_deg=args.max_sun_radius, measured_illuminance=args.measured_illuminance,
            max_megapixels=args.max_megapixels, keep_arrays=bool(args.plot), return_rgb=True,
            lens_spread_deg=args.lens_spread, colour=args.colour)
        if args.plot:
            plot_measurement(meas, rgb, args.plot, camera_to_xyz=m)
    print(dumps(meas.to_dict()) if args.json else format_measurement(meas))
    return 0
