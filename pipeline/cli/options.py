"""The options ``solve`` and ``batch`` share, and the settings they give.

Apart from :mod:`sunshade.cli.solve` so that ``sunshade batch``'s scheduling parent builds its
parser from :mod:`sunshade.app.config` alone: the solve pipeline (numpy, the decoders) loads in
its worker processes, not in the parent as well.  Every default is None so that only the flags
actually given override the config file (:func:`settings_from_args`: defaults → config → flags).
"""

from __future__ import annotations

import argparse
from dataclasses import fields

from sunshade.app.config import SETTING_HELP, Settings, load_config, merge_settings, setting_flag

__all__ = [
    "add_solve_options",
    "settings_from_args",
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
