"""``sunshade solve``: the sun's solid angle from a lit/shadow pair or one photo.

The options of ``solve`` are shared with ``batch`` (:func:`add_solve_options`, in
:mod:`sunshade.cli.options`);
every default is None so that only the flags actually given override the
config file (:func:`settings_from_args`: defaults → config → flags).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sunshade import report  # its submodules load on first use: --json needs none of them
from sunshade.app.plan import make_plan, requested_from_args
from sunshade.app.result import read_truth
from sunshade.app.solve import solve
from sunshade.cli import COMMANDS
from sunshade.cli.options import add_solve_options, settings_from_args
from sunshade.errors import EXIT_PHYSICS, RegionError, UsageError
from sunshade.io.decode import read_capture_metadata
from sunshade.io.rows import dumps

__all__ = [
    "add_solve_options",
    "settings_from_args",
    "add_parser",
    "run",
]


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
