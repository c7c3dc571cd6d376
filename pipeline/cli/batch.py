"""sunshade.cli.batch."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sunshade.app.batch.run import run_batch
from sunshade.app.timeseries import summarize_rows
from sunshade.cli.solve import add_solve_options, settings_from_args
from sunshade.errors import EXIT_OK, UsageError
from sunshade.io.rows import FORMATS, dumps, output_format, read_rows
from sunshade.report.plots import plot_rows
from sunshade.report.tables import format_summary

__all__ = [
    "add_parser",
    "run",
    "run_summarize",
]


def add_parser(subparsers, *, name: str = "batch", parents=()):
    """Add ``batch`` or ``summarize`` (the CLI registers this module under both names)."""
    if name == "summarize":
        p = subparsers.add_parser(
            name, parents=list(parents), help="statistics of a batch results file",
            description="Per-run statistics of 'sunshade batch' results: rows, failures by kind, median "
                        "solid angle, its robust spread, and the outliers.")
        p.add_argument("results", nargs="+", metavar="RESULTS", help="a .jsonl or .csv file from sunshade batch")
        p.add_argument("--json", action="store_true", help="print one JSON object instead of the text")
        p.add_argument("--plot", metavar="FILE.png", default=None, help="also draw the time series")
        p.add_argument("--outlier-z", type=float, default=3.5, metavar="Z",
                       help="modified z-score above which a row is an outlier (default 3.5)")
        p.set_defaults(func=run_summarize)
        return p

    p = subparsers.add_parser(
        name, parents=list(parents), help="solve a folder, glob or manifest of photos into a table",
        description="Solve many lit/shadow pairs or single frames in parallel, appending one row per input "
                    "to a JSON-lines or CSV file as each finishes. Bad files become error rows; --resume "
                    "continues a stopped run. Pairs in folders: NAME_lit.EXT with NAME_shadow.EXT, or "
                    "lit.EXT with shadow.EXT. Exit status: 0 all rows fine, 1 some rows failed, 2 usage "
                    "error, 130 interrupted.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="folders, glob patterns, image files, or a manifest .csv (lit,shadow[,lit_roi,...])")
    p.add_argument("--out", "-o", required=True, metavar="FILE", help="results file, .jsonl or .csv")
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
    scheduler = "local" if args.dask == "local" else args.scheduler
    if scheduler and args.timeout:
        raise UsageError("--timeout works with the local process pool only; on Dask, set the cluster's "
                         "own limits")
    summary = run_batch(args.inputs, out=args.out, fmt=args.fmt, settings=settings, jobs=args.jobs,
                        resume=args.resume, retry_failed=args.retry_failed, overwrite=args.overwrite,
                        scheduler=scheduler, progress="none" if args.quiet else args.progress,
                        timeout=args.timeout, allow_no_sun=args.allow_no_sun, recursive=args.recursive,
                        start_method=args.start_method, also_writes=[args.plot] if args.plot else [])
    if args.plot and not summary.interrupted:
        out = Path(args.out)
        plot_rows(read_rows(out, output_format(out, args.fmt)), args.plot,
                  title=f"sunshade batch: {out.name}")
    print(summary.format(), file=sys.stderr, flush=True)
    return summary.exit_code


def run_summarize(args: argparse.Namespace) -> int:
    """``sunshade summarize``: per-file statistics; returns 0."""
    if not args.outlier_z > 0:
        raise UsageError(f"--outlier-z must be > 0, got {args.outlier_z:g}")
    summaries, all_rows = [], []
    for path in args.results:
        damaged: list[int] = []
        rows = read_rows(path, damaged=damaged)
        all_rows.extend(rows)
        s = summarize_rows(rows, outlier_z=args.outlier_z)
        s["file"] = str(path)
        s["damaged_lines"] = len(damaged)
        summaries.append(s)
    if args.json:
        print(dumps(summaries[0] if len(summaries) == 1 else summaries))
    else:
        print("\n\n".join(format_summary(s) for s in summaries))
    if args.plot:
        plot_rows(all_rows, args.plot, title="sunshade: " + ", ".join(Path(p).name for p in args.results))
    return EXIT_OK
