"""``sunshade sky``: the sun and the sky measured from an HDR panorama (docs/sky.md)."""

from __future__ import annotations

import argparse

from sunshade.app.sky import measure_panorama
from sunshade.cli import COMMANDS
from sunshade.errors import UsageError, quote
from sunshade.io.rows import dumps
from sunshade.physics.skygrid import PROJECTIONS
from sunshade.report.plots import plot_measurement
from sunshade.report.tables import format_measurement

__all__ = [
    "add_parser",
    "run",
]


def add_parser(subparsers, *, name: str = "sky", parents=()):
    p = subparsers.add_parser(
        name, parents=list(parents),
        help=COMMANDS[name].summary,
        description="Measure the sun and sky from a calibrated HDR panorama: the sun's direction, "
                    "E_sun and E_sky on a horizontal plane with exact per-pixel solid angles, and "
                    "rho = L_sun/L_sky for 'sunshade solve --sun-sky-ratio'.")
    p.add_argument("panorama", metavar="PANORAMA", help="latitude-longitude HDR/EXR, or a fisheye image")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="write the panorama with the sun found")
    p.add_argument("--projection", choices=PROJECTIONS, default="latlong",
                   help="latlong (default) or a zenith-looking fisheye projection")
    p.add_argument("--fov", dest="fov", type=float, default=180.0, metavar="DEG",
                   help="fisheye field of view across the image circle [deg] (default 180)")
    p.add_argument("--up", choices=("y", "z"), default=None,
                   help="up axis of the file's frame for sun_direction_file (default: the file's "
                        "oiio:updirection, else y)")
    p.add_argument("--rotate", type=float, default=0.0, metavar="DEG",
                   help="azimuth of the panorama's centre column (fisheye: top of the frame) [deg]; "
                        "its compass bearing gives compass azimuths (default 0)")
    p.add_argument("--colourspace", "--colorspace", dest="colourspace", default="sRGB", metavar="NAME",
                   help="RGB colourspace of the file (default sRGB/BT.709; e.g. ACEScg)")
    p.add_argument("--threshold", type=float, default=1000.0, metavar="F",
                   help="sun pixels exceed F x the sky's median luminance (default 1000)")
    p.add_argument("--max-sun-radius", dest="max_sun_radius", type=float, default=5.0, metavar="DEG",
                   help="the sun region must fit within this angle of its centre [deg] (default 5)")
    p.add_argument("--measured-illuminance", dest="measured_illuminance", type=float, default=None,
                   metavar="LUX", help="horizontal illuminance measured at the camera [lx]: fill a "
                                       "clipped sun's disc to match it (panorama in cd/m^2)")
    p.add_argument("--max-megapixels", dest="max_megapixels", type=float, default=400.0, metavar="MP",
                   help="refuse larger frames (default 400)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    if args.plot and not str(args.plot).lower().endswith(".png"):
        raise UsageError(f"--plot writes a PNG; give a file name ending in .png, got {quote(args.plot)}")
    meas, rgb, m = measure_panorama(
        args.panorama, projection=args.projection, fov_deg=args.fov, up=args.up,
        rotate_deg=args.rotate, colourspace=args.colourspace, threshold=args.threshold,
        max_sun_radius_deg=args.max_sun_radius, measured_illuminance=args.measured_illuminance,
        max_megapixels=args.max_megapixels, keep_arrays=bool(args.plot), return_rgb=True)
    if args.plot:
        plot_measurement(meas, rgb, args.plot, camera_to_xyz=m)
    print(dumps(meas.to_dict()) if args.json else format_measurement(meas))
    return 0
