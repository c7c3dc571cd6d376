"""``sunshade pick PHOTO OUT.html``: a page to drag the lit and shadow rectangles on, offline."""

from __future__ import annotations

import argparse
import sys

from sunshade.app.config import Settings
from sunshade.app.preview import preview
from sunshade.cli import COMMANDS
from sunshade.cli.preview import add_picking_options, picking_request
from sunshade.report.pick import write_pick_page

__all__ = [
    "add_parser",
    "run",
]


def add_parser(subparsers, *, name: str = "pick", parents=()):
    p = subparsers.add_parser(
        name, parents=list(parents), help=COMMANDS[name].summary,
        description="Write one self-contained HTML page (no network, no external files) with the photo as "
                    "solve sees it: drag the lit and the shadow rectangles, read each one's mean relative "
                    "luminance and clipped fraction, and copy the --lit-roi/--shadow-roi flags.")
    p.add_argument("photo", metavar="PHOTO", help="the photo (RAW, TIFF, EXR, JPEG ...)")
    p.add_argument("out", metavar="OUT.html", help="the page to write")
    add_picking_options(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    pv = preview(args.photo, picking_request(args))
    out = write_pick_page(pv, args.out, max_clipped_fraction=Settings().max_clipped_fraction)
    for w in pv.frame.warnings:
        print(f"sunshade: warning: {w}", file=sys.stderr)
    rows, cols = pv.grid.shape
    print(f"wrote {out}: open it in a browser; rectangles snap to {cols} x {rows} cells of "
          f"{pv.grid.cell_px} px; {pv.frame.orientation_note}")
    return 0
