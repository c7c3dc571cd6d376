"""``sunshade lab``: the radiometry lab's exercises, closed form beside numerical integration."""

from __future__ import annotations

import json
import math

from sunshade.app.lab import EXERCISES, MAX_QMC_SAMPLES, LabSettings, evaluate, parse_params, run_table
from sunshade.cli import COMMANDS
from sunshade.errors import EXIT_ROWS_FAILED, UsageError
from sunshade.report.tables import format_lab_table

__all__ = [
    "add_parser",
    "run",
]


def add_parser(subparsers, name="lab", parents=()):
    """Register ``sunshade lab`` on an argparse sub-parser set."""
    p = subparsers.add_parser(
        name, parents=list(parents),
        help=COMMANDS[name].summary,
        description="Evaluate every exercise of the radiometry lab (or one, with EXERCISE and "
                    "--param) in closed form and by numerical integration (adaptive cubature "
                    "and quasi-Monte Carlo). Exercise ids: " + ", ".join(EXERCISES) + ".")
    p.add_argument("exercise", nargs="?", metavar="EXERCISE",
                   help="one exercise id (a sunshade.physics.radiometry function name); default: the table")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="parameter of EXERCISE (repeatable); VALUE may be 1e-9, pi/3, 2pi")
    p.add_argument("--json", action="store_true", help="print a JSON list of row objects")
    p.add_argument("--rtol", type=float, default=LabSettings.rtol,
                   help="quadrature relative tolerance (default %(default)g)")
    p.add_argument("--qmc-samples", type=int, default=LabSettings.qmc_n,
                   help="QMC points per replicate (default %(default)d)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """``sunshade lab``: print the table (or one row); exit 1 if a row disagrees."""
    if not (args.rtol > 0 and math.isfinite(args.rtol)):
        raise UsageError(f"--rtol must be > 0, got {args.rtol!r}")
    if not 2 <= args.qmc_samples <= MAX_QMC_SAMPLES:  # more would not fit in memory (2**37 took 2 TiB)
        raise UsageError(f"--qmc-samples must be in [2, {MAX_QMC_SAMPLES}], got {args.qmc_samples!r}")
    settings = LabSettings(rtol=args.rtol, qmc_n=args.qmc_samples)
    if args.exercise is None:
        if args.param:
            raise UsageError("--param needs an EXERCISE; valid exercises: " + ", ".join(EXERCISES))
        rows = run_table(settings=settings)
    else:
        params = parse_params(args.param, args.exercise)
        rows = [evaluate(args.exercise, params, settings)]
    if args.json:
        print(json.dumps([r.to_dict() for r in rows], indent=2, allow_nan=False))
    else:
        print(format_lab_table(rows))
    bad = [r.id for r in rows if not r.agrees]
    if bad:
        import sys

        print(f"sunshade: error: closed form and numerical integration disagree for: "
              f"{', '.join(bad)}", file=sys.stderr)
        return EXIT_ROWS_FAILED
    return 0
