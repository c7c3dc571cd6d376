"""``sunshade solve``: decode → exposure → luminance → regions → sun → report.

Two ways in:

* a pair ``sunshade solve LIT SHADOW``: the same target photographed in sun
  and in shadow (whole frames by default, ``--lit-roi``/``--shadow-roi`` to
  crop each);
* one image with ``--lit-roi X,Y,W,H --shadow-roi X,Y,W,H``.

Each image is decoded, measured and released before the next is read, so a
pair of 24 MP frames never holds more than one frame's buffers.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from pipeline.config import SETTING_HELP, Settings, load_config, merge_settings
from pipeline.errors import UsageError

__all__ = ["Solution", "solve", "add_parser", "run", "settings_from_args"]


@dataclass
class Solution:
    """Everything ``solve`` measured and inferred."""

    lit: Any
    shadow: Any
    sun: Any
    kinds: tuple[str, str]
    matrix_sources: tuple[str, str]
    warnings: list[str]
    settings: Settings
    truth: dict | None = None
    extra: dict = field(default_factory=dict)
    extra_rows: list = field(default_factory=list)
    #: In-memory outputs for plots and mask files (never in the JSON), e.g. the
    #: :class:`pipeline.segment.Segmentation` of automatic regions.
    artifacts: dict = field(default_factory=dict, repr=False)


def _reconcile_exposures(lit_exp, shadow_exp, lit_path, shadow_path, warnings):
    """A value missing in either image is dropped from both, with a warning.

    Using it on one side only would scale one image by, say, its ISO and the
    other by 1.  Dropping it assumes the missing setting was equal in both —
    which the warning says.
    """
    from pipeline.exposure import Exposure

    names = {"exposure_time": ("exposure time", "--exposure-time"),
             "f_number": ("f-number", "--f-number"), "iso": ("ISO", "--iso")}
    same_file = lit_path == shadow_path
    lit_vals = {n: getattr(lit_exp, n) for n in names}
    sh_vals = {n: getattr(shadow_exp, n) for n in names}
    dropped: dict[tuple[str, ...], list[str]] = {}
    for n in names:
        if lit_vals[n] is None or sh_vals[n] is None:
            which = tuple(str(p) for p, v in ((lit_path, lit_vals[n]), (shadow_path, sh_vals[n]))
                          if v is None)
            dropped.setdefault(which, []).append(n)
            lit_vals[n] = sh_vals[n] = None
    if not same_file:
        for which, missing in dropped.items():
            labels = ", ".join(names[n][0] for n in missing)
            flags = "/".join(names[n][1] for n in missing)
            warnings.append(f"{' and '.join(which)}: no {labels} in the metadata and no {flags}: "
                            "assumed equal in both images")
    lit_new = Exposure(**lit_vals, sources=dict(lit_exp.sources))
    sh_new = Exposure(**sh_vals, sources=dict(shadow_exp.sources))
    return lit_new, sh_new


def solve(lit_path, shadow_path=None, settings: Settings | None = None, *,
          truth: dict | None = None, parallel_decode: bool = True) -> Solution:
    """Run the pipeline on a pair or on one image with two ROIs.

    Parameters
    ----------
    lit_path
        The lit image (or the single image).
    shadow_path
        The shadow image, or None for a single image.
    settings
        :class:`pipeline.config.Settings`; defaults if None.
    truth
        Optional ground-truth dict (a synthetic ``truth.json``) to compare with.
    parallel_decode
        Decode the shadow image of a pair on a second thread while the lit
        one is measured; a batch worker turns it off so that ``--jobs N``
        means N cores.

    Returns
    -------
    Solution

    Raises
    ------
    pipeline.errors.SunshadeError
        Any problem with the input, with a one-line message.
    """
    from pipeline.decode import read_image
    from pipeline.regions import measure

    st = settings or Settings()
    warnings: list[str] = []
    single = shadow_path is None
    if single and (st.lit_roi is None or st.shadow_roi is None):
        try:
            from pipeline import segment  # automatic regions (single photo)
        except ModuleNotFoundError:
            raise UsageError("one image needs --lit-roi X,Y,W,H and --shadow-roi X,Y,W,H "
                             "(or give a LIT SHADOW pair)") from None
        return segment.solve_auto(lit_path, st, truth=truth)
    if not single and st.auto_regions and st.lit_roi is None and st.shadow_roi is None:
        from pipeline import segment

        return segment.solve_auto_pair(lit_path, shadow_path, st, truth=truth)

    # Imported while LibRaw unpacks the first file.
    read_opts = {"preload": ("numpy.random", "pipeline.sun", "pipeline.skymodel")}
    if st.tone_curve is not None or st.response is not None:
        from pipeline.tone import parse_tone_curve

        read_opts["tone_curve"] = parse_tone_curve(st.tone_curve, response=st.response)

    def read(path):
        return read_image(path, max_megapixels=st.max_megapixels, colourspace=st.colourspace,
                          **read_opts)

    def load(path, pending=None):
        img = pending.result() if pending is not None else read(path)
        warnings.extend(img.warnings)
        return img

    def stats(img, name, roi, exposure):
        r = measure(img, name=name, roi=roi, exposure=exposure, clip_threshold=st.clip_threshold,
                    max_clipped_fraction=st.max_clipped_fraction)
        warnings.extend(r.warnings)
        return r

    if single:
        return _finish(load(lit_path), None, st, warnings, stats, load, truth)
    if not parallel_decode:
        # The shadow image is read only after the lit one is measured: one core, one frame.
        return _finish(load(lit_path), _Deferred(read, shadow_path), st, warnings, stats, load,
                       truth, shadow_path)
    # LibRaw's unpack releases the GIL: the shadow file decodes on the other core
    # while the lit one is read and measured.  The pool's exit waits for it, so an
    # error in the lit image never leaves a decoder running.
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="sunshade-decode") as pool:
        pending = pool.submit(read, shadow_path)
        try:
            lit_img = load(lit_path)
            return _finish(lit_img, pending, st, warnings, stats, load, truth, shadow_path)
        finally:
            pending.cancel()


class _Deferred:
    """A read that happens when its result is asked for (the serial twin of a Future)."""

    def __init__(self, fn, *args):
        self._fn, self._args = fn, args

    def result(self):
        return self._fn(*self._args)


def _finish(lit_img, pending, st, warnings, stats, load, truth, shadow_path=None) -> Solution:
    """Everything after the lit image is decoded (``pending``: the shadow image's read)."""
    from pipeline.exposure import apply_overrides
    from pipeline.skymodel import prepare_run, report_run
    from pipeline.sun import SunParams, infer

    single = pending is None

    # Before any pixels are measured: a sun below the horizon fails fast.
    real_sky = prepare_run(st, getattr(lit_img, "metadata", None), path=lit_img.path)
    lit_exp = apply_overrides(lit_img.exposure, st.exposure_overrides("lit"))
    if single:
        sh_exp = lit_exp
        lit = stats(lit_img, "lit", st.lit_roi, lit_exp)
        shadow = stats(lit_img, "shadow", st.shadow_roi, sh_exp)
        sh_img = lit_img  # one image: its exposure cancels in the ratio
    else:
        lit_pre = stats(lit_img, "lit", st.lit_roi, lit_exp)
        kinds0, src0 = lit_img.kind, lit_img.matrix_source
        lit_img.release()
        sh_img = load(shadow_path, pending)
        sh_exp = apply_overrides(sh_img.exposure, st.exposure_overrides("shadow"))
        lit_exp2, sh_exp2 = _reconcile_exposures(lit_exp, sh_exp, lit_img.path, sh_img.path, warnings)
        shadow = stats(sh_img, "shadow", st.shadow_roi, sh_exp2)
        lit = replace(lit_pre, exposure=lit_exp2,
                      mean_luminance=lit_pre.mean_value * lit_exp2.scale,
                      mean_xyz=tuple(v / lit_exp.scale * lit_exp2.scale for v in lit_pre.mean_xyz))
        if kinds0 != sh_img.kind:
            warnings.append(f"the lit image is {kinds0} and the shadow image {sh_img.kind}: their "
                            "units differ unless both were calibrated alike")
        lit_img_kind, lit_src = kinds0, src0
        sh_img.release()
    params = SunParams(sun_sky_ratio=st.sun_sky_ratio, sun_sky_ratio_sigma=st.sun_sky_ratio_sigma,
                       sky_view_factor=st.sky_view_factor,
                       bootstrap=st.bootstrap, confidence=st.confidence, seed=st.seed,
                       **real_sky.sun_params())
    sun = infer(lit, shadow, params)
    warnings.extend(sun.warnings)
    if single:
        lit_img_kind, lit_src = lit_img.kind, lit_img.matrix_source
    sol = Solution(lit=lit, shadow=shadow, sun=sun, kinds=(lit_img_kind, sh_img.kind),
                   matrix_sources=(lit_src, sh_img.matrix_source), warnings=warnings, settings=st)
    extra, rows, notes = report_run(st, real_sky, sun, lit, shadow, kinds=sol.kinds)
    sol.extra.update(extra)
    sol.extra_rows.extend(rows)
    sol.warnings.extend(notes)
    if truth is not None:
        sol.truth = compare_with_truth(sol, truth)
    return sol


def compare_with_truth(sol: Solution, truth: dict) -> dict:
    """Errors of the result against a synthetic scene's ``truth.json``."""
    out = {k: truth[k] for k in ("sun_solid_angle_sr", "ratio_lit_shadow", "sun_sky_luminance_ratio",
                                 "sun_zenith_deg", "sky_view_factor") if k in truth}
    om = truth.get("sun_solid_angle_sr")
    if om:
        out["sun_solid_angle_error_percent"] = 100 * (sol.sun.sun_solid_angle_sr / om - 1)
        lo, hi = sol.sun.sun_solid_angle_ci_sr
        out["truth_inside_ci95"] = bool(lo <= om <= hi) if math.isfinite(lo) else None
    k = truth.get("ratio_lit_shadow")
    if k:
        out["ratio_lit_shadow_error_percent"] = 100 * (sol.sun.ratio_lit_shadow / k - 1)
    return out


# --------------------------------------------------------------------------- CLI

_FLAG_TYPES = {f.name: f.type for f in fields(Settings)}


def add_solve_options(parser: argparse.ArgumentParser) -> None:
    """The options of ``solve``, shared by ``batch``: every default is None so
    that only the flags actually given override the config file."""
    g = parser.add_argument_group("model")
    for name in ("sun_sky_ratio", "sun_sky_ratio_sigma", "sun_zenith", "sky_view_factor"):
        g.add_argument("--" + name.replace("_", "-"), dest=name, type=float, default=None,
                       metavar="X", help=SETTING_HELP[name])
    g = parser.add_argument_group("regions")
    g.add_argument("--lit-roi", dest="lit_roi", default=None, metavar="X,Y,W,H", help=SETTING_HELP["lit_roi"])
    g.add_argument("--shadow-roi", dest="shadow_roi", default=None, metavar="X,Y,W,H",
                   help=SETTING_HELP["shadow_roi"])
    g.add_argument("--clip-threshold", dest="clip_threshold", type=float, default=None, metavar="F",
                   help=SETTING_HELP["clip_threshold"])
    g.add_argument("--max-clipped-fraction", dest="max_clipped_fraction", type=float, default=None,
                   metavar="F", help=SETTING_HELP["max_clipped_fraction"])
    g = parser.add_argument_group("exposure (override or supply the metadata)")
    for prefix in ("", "lit_", "shadow_"):
        for name, mv in (("exposure_time", "S"), ("f_number", "N"), ("iso", "ISO")):
            key = prefix + name
            g.add_argument("--" + key.replace("_", "-"), dest=key, type=float, default=None, metavar=mv,
                           help=SETTING_HELP.get(key, f"{name.replace('_', ' ')} of the {prefix[:-1]} image"))
    g = parser.add_argument_group("the real sky (docs/physics.md)")
    for name, mv in (("sun_azimuth", "DEG"), ("surface_tilt", "DEG"), ("surface_azimuth", "DEG"),
                     ("ground_albedo", "A"), ("sun_solid_angle", "SR")):
        g.add_argument("--" + name.replace("_", "-"), dest=name, type=float, default=None, metavar=mv,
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
    g.add_argument("--penumbra-margin", dest="penumbra_margin", type=float, default=None, metavar="PX",
                   help=SETTING_HELP["penumbra_margin"])
    g.add_argument("--band-width", dest="band_width", type=float, default=None, metavar="PX",
                   help=SETTING_HELP["band_width"])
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
        name, parents=list(parents), help="infer the sun's solid angle from a lit/shadow pair or one photo",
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
    from pipeline.report import dumps, format_table, solution_to_dict

    if len(args.images) > 2:
        raise UsageError(f"solve takes one or two images, got {len(args.images)}; "
                         "use 'sunshade batch' for many")
    settings = settings_from_args(args)
    from pipeline.plan import make_plan, requested_from_args

    plan = make_plan(args.images, settings, requested=requested_from_args(args))
    if getattr(args, "explain", False):
        print(plan.explain())
        return 0
    truth = None
    if args.truth:
        try:
            truth = json.loads(Path(args.truth).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise UsageError(f"{args.truth}: cannot read the truth file ({exc})") from None
    lit = args.images[0]
    shadow = args.images[1] if len(args.images) == 2 else None
    sol = solve(lit, shadow, settings, truth=truth)
    if getattr(args, "plot", None):
        from pipeline.plot import plot_solution

        plot_solution(sol, args.plot)
    if getattr(args, "save_masks", None):
        from pipeline.segment import save_masks

        save_masks(sol, args.save_masks)
    print(dumps(solution_to_dict(sol)) if args.json else format_table(sol))
    if getattr(args, "timing", False):
        import sys

        from pipeline.plan import timing_report

        print(timing_report(plan), file=sys.stderr)
    if not sol.sun.direct_sun and not args.allow_no_sun:
        # The result is printed (it says what was measured), but a script must not take
        # "no direct sun" for an answer: exit 6, as batch's error rows do.
        import sys

        from pipeline.errors import EXIT_PHYSICS

        print(f"sunshade: error: {sol.lit.path}: no direct sun (k·V = "
              f"{sol.sun.ratio_lit_shadow * sol.sun.params.sky_view_factor:.4g} <= 1): the shadow is "
              "not darker than the sky alone explains; check the regions are the same surface in sun "
              "and in shade, or pass --allow-no-sun", file=sys.stderr)
        return EXIT_PHYSICS
    return 0
