"""``sunshade solve``: the sun's solid angle from a lit/shadow pair or one photo.

The options of ``solve`` are shared with ``batch`` (:func:`add_solve_options`);
every default is None so that only the flags actually given override the
config file (:func:`settings_from_args`: defaults → config → flags).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import fields
from pathlib import Path

from sunshade import report  # its submodules load on first use: --json needs none of them
from sunshade.app.config import SETTING_HELP, Settings, load_config, merge_settings, setting_flag
from sunshade.app.plan import make_plan, requested_from_args
from sunshade.app.result import read_truth
from sunshade.app.solve import solve
from sunshade.cli import COMMANDS
from sunshade.errors import EXIT_PHYSICS, RegionError, UsageError
from sunshade.io.decode import read_capture_metadata
from sunshade.io.rows import dumps

__all__ = [
    "add_solve_options",
    "settings_from_args",
    "add_parser",
    "run",
]


def add_solve_options(parser: argparse.ArgumentParser) -> None:
    """The options of ``solve``, shared by ``batch``: every default is None so
    that only the flags actually given override the config file."""
    # Each dest is the Settings field (its name carries the unit); the flag keeps the
    # name users know (setting_flag: sun_zenith_deg -> --sun-zenith).
    g = parser.add_argument_group("model")
    for name in ("sun_sky_ratio", "sun_sky_ratio_sigma", "sun_zenith_deg", "sky_view_factor"):
        g.add_argument(setting_flag(name), dest=name, type=float, default=None,
                       metavar="X", help=SETTING_HELP[name])
    g = parser.add_argument_group("regions")
    g.add_argument("--lit-roi", dest="lit_roi", default=None, metavar="X,Y,W,H", help=SETTING_HELP["lit_roi"])
    g.add_argument("--shadow-roi", dest="shadow_roi", default=None, metavar="X,Y,W,H",
                   help=SETTING_HELP["shadow_roi"])
    g.add_argument("--clip-threshold", dest="clip_threshold", type=float, default=None, metavar="F",
                   help=SETTING_HELP["clip_threshold"])
    g.add_argument("--max-clipped-fraction", dest="max_clipped_fraction", type=float, default=None,
                   metavar="F", help=SETTING_HELP["max_clipped_fraction"])
    g.add_argument("--roi-coords", dest="roi_coords", default=None, choices=("viewer", "sensor"),
                   help=SETTING_HELP["roi_coords"])
    g = parser.add_argument_group("lens falloff (vignetting; docs/physics.md)")
    g.add_argument("--no-gainmap", dest="gainmap", action="store_const", const=False, default=None,
                   help=SETTING_HELP["gainmap"])
    g.add_argument("--flat", dest="flat", default=None, metavar="FILE", help=SETTING_HELP["flat"])
    g.add_argument("--lens-profile", dest="lens_profile", default=None, metavar="auto|NAME",
                   help=SETTING_HELP["lens_profile"])
    g = parser.add_argument_group("exposure (override or supply the metadata)")
    for prefix in ("", "lit_", "shadow_"):
        for name, mv, what in (("exposure_time_s", "S", "exposure time"), ("f_number", "N", "f number"),
                               ("iso", "ISO", "iso")):
            key = prefix + name
            g.add_argument(setting_flag(key), dest=key, type=float, default=None, metavar=mv,
                           help=SETTING_HELP.get(key, f"{what} of the {prefix[:-1]} image"))
    g = parser.add_argument_group("the real sky (docs/physics.md)")
    for name, mv in (("sun_azimuth_deg", "DEG"), ("surface_tilt_deg", "DEG"), ("surface_azimuth_deg", "DEG"),
                     ("ground_albedo", "A"), ("sun_solid_angle_sr", "SR")):
        g.add_argument(setting_flag(name), dest=name, type=float, default=None, metavar=mv,
                       help=SETTING_HELP[name])
    for name, mv in (("time", "ISO8601"), ("utc_offset", "OFFSET"), ("location", "LAT,LON[,ALT]"),
                     ("sky", "NAME"), ("tone_curve", "CURVE"), ("response", "FILE")):
        g.add_argument("--" + name.replace("_", "-"), dest=name, default=None, metavar=mv,
                       help=SETTING_HELP[name])
    g.add_argument("--true-sun", dest="true_sun", action="store_true", default=None,
                   help=SETTING_HELP["true_sun"])
    g.add_argument("--colour", "--color", dest="colour", action="store_true", default=None,
                   help=SETTING_HELP["colour"])
    g = parser.add_argument_group("automatic regions (one photo without ROIs; docs/segmentation.md)")
    g.add_argument("--segment-scale", dest="segment_scale", type=int, default=None, metavar="N",
                   help=SETTING_HELP["segment_scale"])
    g.add_argument("--penumbra-margin", dest="penumbra_margin_px", type=float, default=None, metavar="PX",
                   help=SETTING_HELP["penumbra_margin_px"])
    g.add_argument("--band-width", dest="band_width_px", type=float, default=None, metavar="PX",
                   help=SETTING_HELP["band_width_px"])
    g.add_argument("--auto-regions", dest="auto_regions", action="store_const", const=True, default=None,
                   help=SETTING_HELP["auto_regions"])
    g = parser.add_argument_group("input and statistics")
    g.add_argument("--colourspace", "--colorspace", dest="colourspace", default=None, metavar="NAME",
                   help=SETTING_HELP["colourspace"])
    g.add_argument("--bootstrap", dest="bootstrap", type=int, default=None, metavar="N",
                   help=SETTING_HELP["bootstrap"])
    g.add_argument("--confidence", dest="confidence", type=float, default=None, metavar="P",
                   help=SETTING_HELP["confidence"])
    g.add_argument("--seed", dest="seed", type=int, default=None, metavar="N", help=SETTING_HELP["seed"])
    g.add_argument("--full-decode", dest="full_decode", action="store_const", const=True, default=None,
                   help=SETTING_HELP["full_decode"])
    g.add_argument("--max-megapixels", dest="max_megapixels", type=float, default=None, metavar="MP",
                   help=SETTING_HELP["max_megapixels"])
    parser.add_argument("--config", default=None, metavar="FILE",
                        help="TOML file of settings (see configs/); flags win over it")


def settings_from_args(args: argparse.Namespace) -> Settings:
    config = load_config(args.config) if getattr(args, "config", None) else {}
    flags = {f.name: getattr(args, f.name, None) for f in fields(Settings)}
    return merge_settings(config=config, flags=flags)


def add_parser(subparsers, *, name: str = "solve", parents=()):
    p = subparsers.add_parser(
        name, parents=list(parents), help=COMMANDS[name].summary,
        description="Infer the sun's solid angle from the lit/shadow illuminance ratio "
                    "(Levoy's exercise): Omega = (k V - 1) pi / (rho cos zenith).")
    p.add_argument("images", nargs="+", metavar="IMAGE",
                   help="LIT SHADOW (a pair), or one IMAGE with --lit-roi and --shadow-roi")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--allow-no-sun", action="store_true",
                   help="exit 0 when the data show no direct sun (k V <= 1; reported as 0 sr)")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="write a picture of what was measured: false-colour log-luminance with the "
                        "regions outlined, the histogram with the threshold, and the numbers")
    p.add_argument("--save-masks", dest="save_masks", metavar="DIR", default=None,
                   help="write the lit/shadow masks (detected and measured) as PNGs into DIR")
    p.add_argument("--truth", metavar="FILE", default=None,
                   help="a synthetic scene's truth.json to compare the answer with")
    p.add_argument("--explain", action="store_true",
                   help="print the plan (which stages run, which are skipped, and why) and exit "
                        "without reading any pixels")
    p.add_argument("--timing", action="store_true",
                   help="print wall time, CPU time, peak memory and the plan check on stderr")
    add_solve_options(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    if len(args.images) > 2:
        raise UsageError(f"solve takes one or two images, got {len(args.images)}; "
                         "use 'sunshade batch' for many")
    settings = settings_from_args(args)

    if getattr(args, "explain", False):
        # The header alone (no pixels) says whether the file's time and GPS place the sun.
        metadata = read_capture_metadata(args.images[0]) if Path(args.images[0]).is_file() else None
        print(make_plan(args.images, settings, requested=requested_from_args(args), metadata=metadata).explain())
        return 0
    plan = make_plan(args.images, settings, requested=requested_from_args(args))
    truth = read_truth(args.truth) if args.truth else None
    lit = args.images[0]
    shadow = args.images[1] if len(args.images) == 2 else None
    try:
        sol = solve(lit, shadow, settings, truth=truth)
    except RegionError as exc:
        # A refusal still draws the edges it rejected, by reason, for --plot.
        seg = getattr(exc, "segmentation", None)
        if seg is not None and getattr(args, "plot", None):
            report.plots.plot_refusal(seg, args.plot, why=getattr(exc, "after_tests", None))
        raise
    if getattr(args, "plot", None):
        report.plots.plot_solution(sol, args.plot)
    if getattr(args, "save_masks", None):
        report.masks.save_masks(sol, args.save_masks)
    print(dumps(sol.to_dict()) if args.json else report.tables.format_table(sol))
    if getattr(args, "timing", False):
        print(report.tables.timing_report(plan), file=sys.stderr)
    if not sol.sun.direct_sun and not args.allow_no_sun:
        # The result is printed (it says what was measured), but a script must not take
        # "no direct sun" for an answer: exit 6, as batch's error rows do.
        print(f"sunshade: error: {sol.lit.path}: no direct sun (k·V = "
              f"{sol.sun.ratio_lit_shadow * sol.sun.params.sky_view_factor:.4g} <= 1): the shadow is "
              "not darker than the sky alone explains; check the regions are the same surface in sun "
              "and in shade, or pass --allow-no-sun", file=sys.stderr)
        return EXIT_PHYSICS
    return 0
