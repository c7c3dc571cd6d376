"""``sunshade batch``: a folder, glob or manifest of photos solved into one table (docs/batch.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sunshade import report  # its submodules load on first use: only --plot needs one (numpy)
from sunshade.app import batch as batch_app  # its submodules load on first use: a run needs no explain
from sunshade.app.batch.run import run_batch
from sunshade.cli import COMMANDS
from sunshade.cli.options import add_solve_options, settings_from_args
from sunshade.errors import EXIT_OK, SunshadeError, UsageError, one_line
from sunshade.io.rows import FORMATS, output_format, read_rows

__all__ = [
    "add_parser",
    "run",
]


def add_parser(subparsers, *, name: str = "batch", parents=()):
    p = subparsers.add_parser(
        name, parents=list(parents), help=COMMANDS[name].summary,
        description="Solve many lit/shadow pairs or single frames in parallel, appending one row per input "
                    "to a JSON-lines or CSV file as each finishes. Bad files become error rows; --resume "
                    "continues a stopped run. Pairs in folders: NAME_lit.EXT with NAME_shadow.EXT, or "
                    "lit.EXT with shadow.EXT. Exit status: 0 all rows fine, 1 some rows failed, 2 usage "
                    "error (or a --plot that cannot be written after a run whose rows are all fine), "
                    "130 interrupted.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="folders, glob patterns, image files, or a manifest .csv (lit,shadow[,lit_roi,...])")
    p.add_argument("--out", "-o", default=None, metavar="FILE",
                   help="results file, .jsonl or .csv (required unless --explain)")
    p.add_argument("--explain", action="store_true",
                   help="print how each input would be read (the ROIs' strips or tiles, or a full LibRaw "
                        "decode) and exit without reading any pixels")
    p.add_argument("--format", dest="fmt", choices=FORMATS, default=None,
                   help="output format (default: from the --out extension)")
    g = p.add_argument_group("running")
    g.add_argument("--jobs", "-j", type=int, default=None, metavar="N",
                   help="worker processes (default: the number of cores)")
    g.add_argument("--resume", action="store_true",
                   help="skip inputs already in --out (same path, size and modification time)")
    g.add_argument("--retry-failed", action="store_true", help="with --resume, redo inputs whose row is an error")
    g.add_argument("--overwrite", action="store_true", help="start --out again if it exists")
    g.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="give up on an input after S seconds (an error row)")
    g.add_argument("--allow-no-sun", action="store_true",
                   help="keep results without direct sun (k*V <= 1) as good rows, Omega = 0")
    g.add_argument("--no-recursive", dest="recursive", action="store_false",
                   help="do not descend into sub-folders of folder inputs")
    g.add_argument("--progress", choices=("auto", "bar", "log", "none"), default="auto",
                   help="a progress bar on a terminal, log lines otherwise (default auto)")
    g.add_argument("--quiet", "-q", action="store_true", help="no progress, only the summary")
    g.add_argument("--start-method", choices=("forkserver", "spawn"), default=None,
                   help="how worker processes start (default forkserver where available)")
    g.add_argument("--plot", metavar="FILE.png", default=None,
                   help="draw Omega (with its interval), the sun's share and the solar zenith over time")
    d = g.add_mutually_exclusive_group()
    d.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run on this Dask distributed scheduler (pip install 'sunshade[dask]')")
    d.add_argument("--dask", choices=("local",), default=None,
                   help="run on a Dask LocalCluster of --jobs worker processes")
    add_solve_options(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """``sunshade batch``: returns 0, 1 (some rows failed) or 130 (interrupted)."""
    settings = settings_from_args(args)
    if args.explain:
        print(batch_app.explain.explain_batch(args.inputs, settings=settings, recursive=args.recursive,
                            allow_no_sun=args.allow_no_sun))
        return 0
    if args.out is None:
        raise UsageError("batch needs --out FILE (a .jsonl or .csv results file)")
    scheduler = "local" if args.dask == "local" else args.scheduler
    if scheduler and args.timeout:
        raise UsageError("--timeout works with the local process pool only; on Dask, set the cluster's "
                         "own limits")
    summary = run_batch(args.inputs, out=args.out, fmt=args.fmt, settings=settings, jobs=args.jobs,
                        resume=args.resume, retry_failed=args.retry_failed, overwrite=args.overwrite,
                        scheduler=scheduler, progress="none" if args.quiet else args.progress,
                        timeout=args.timeout, allow_no_sun=args.allow_no_sun, recursive=args.recursive,
                        start_method=args.start_method, also_writes=[args.plot] if args.plot else [])
    plot_error = None
    if args.plot and not summary.interrupted:
        out = Path(args.out)
        try:
            report.plots.plot_rows(read_rows(out, output_format(out, args.fmt)), args.plot,
                      title=f"sunshade batch: {out.name}")
        except SunshadeError as exc:  # after the run: the rows are written whatever happens here
            plot_error = exc
    print(summary.format(), file=sys.stderr, flush=True)
    if plot_error is None:
        return summary.exit_code
    # The rows' status wins (1 rows failed, 130 interrupted); a plot that cannot be written
    # is then a warning, and exit 2 only after a run whose every row is fine.
    if summary.exit_code != EXIT_OK:
        print(f"sunshade: warning: no plot: {one_line(plot_error)}", file=sys.stderr)
        return summary.exit_code
    print(f"sunshade: error: {one_line(plot_error)}", file=sys.stderr)
    return plot_error.exit_code
