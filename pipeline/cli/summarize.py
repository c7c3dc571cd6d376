"""``sunshade summarize``: statistics of one or more ``sunshade batch`` results files."""

from __future__ import annotations

import argparse
from pathlib import Path

from sunshade.app.timeseries import summarize_rows
from sunshade.cli import COMMANDS
from sunshade.errors import EXIT_OK, UnreadableFileError, UsageError
from sunshade.io.rows import dumps, read_rows
from sunshade.report.plots import plot_rows
from sunshade.report.tables import format_summary

__all__ = ["add_parser", "run"]


def add_parser(subparsers, *, name: str = "summarize", parents=()):
    p = subparsers.add_parser(
        name, parents=list(parents), help=COMMANDS[name].summary,
        description="Per-run statistics of 'sunshade batch' results: rows, failures by kind, median "
                    "solid angle, its robust spread, and the outliers.")
    p.add_argument("results", nargs="+", metavar="RESULTS", help="a .jsonl or .csv file from sunshade batch")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text")
    p.add_argument("--plot", metavar="FILE.png", default=None, help="also draw the time series")
    p.add_argument("--outlier-z", type=float, default=3.5, metavar="Z",
                   help="modified z-score above which a row is an outlier (default 3.5)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """``sunshade summarize``: per-file statistics; returns 0 (3 for a file with lines but no row)."""
    if not args.outlier_z > 0:
        raise UsageError(f"--outlier-z must be > 0, got {args.outlier_z:g}")
    summaries, all_rows = [], []
    for path in args.results:
        damaged: list[int] = []
        rows = read_rows(path, damaged=damaged)
        if damaged and not rows:  # another program's file, or garbage: not an empty run
            raise UnreadableFileError(f"not a sunshade batch results file: none of its {len(damaged)} "
                                      "line(s) is a row; give a file written by 'sunshade batch'", path=path)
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
