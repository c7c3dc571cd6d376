"""``sunshade preview PHOTO OUT.png``: the photo on a pixel grid, to read ROI coordinates from."""

from __future__ import annotations

import argparse
import sys

from sunshade.app.config import SETTING_HELP, Settings, merge_settings, parse_roi
from sunshade.app.preview import PreviewRequest, preview
from sunshade.cli import COMMANDS
from sunshade.report.preview import write_preview_png

__all__ = [
    "add_picking_options",
    "picking_request",
    "add_parser",
    "run",
]


def add_picking_options(p: argparse.ArgumentParser) -> None:
    """How ``preview`` and ``pick`` read the photo: ``solve``'s flags and defaults."""
    d = Settings()
    p.add_argument("--max-megapixels", dest="max_megapixels", type=float, default=d.max_megapixels,
                   metavar="MP", help=SETTING_HELP["max_megapixels"])
    p.add_argument("--colourspace", "--colorspace", dest="colourspace", default=d.colourspace, metavar="NAME",
                   help=SETTING_HELP["colourspace"])
    p.add_argument("--clip-threshold", dest="clip_threshold", type=float, default=d.clip_threshold,
                   metavar="F", help=SETTING_HELP["clip_threshold"])


def picking_request(args: argparse.Namespace) -> PreviewRequest:
    """The :class:`PreviewRequest` of a parsed ``preview``/``pick`` command line (ranges checked)."""
    st = merge_settings(flags={"max_megapixels": args.max_megapixels, "colourspace": args.colourspace,
                               "clip_threshold": args.clip_threshold})
    return PreviewRequest(max_megapixels=st.max_megapixels, colourspace=st.colourspace,
                          clip_threshold=st.clip_threshold)


def add_parser(subparsers, *, name: str = "preview", parents=()):
    p = subparsers.add_parser(
        name, parents=list(parents), help=COMMANDS[name].summary,
        description="Write the photo as solve sees it: relative luminance (exposure-normalised), clipped "
                    "samples in red, and a grid in full-resolution pixel coordinates, the numbers "
                    "--lit-roi X,Y,W,H and --shadow-roi take. 'sunshade pick' makes a page to drag them on.")
    p.add_argument("photo", metavar="PHOTO", help="the photo (RAW, TIFF, EXR, JPEG ...)")
    p.add_argument("out", metavar="OUT.png", help="the picture to write")
    p.add_argument("--lit-roi", dest="lit_roi", default=None, metavar="X,Y,W,H",
                   help="outline this lit region (e.g. to check the flags before a solve)")
    p.add_argument("--shadow-roi", dest="shadow_roi", default=None, metavar="X,Y,W,H",
                   help="outline this shadow region")
    add_picking_options(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    rois = {name: parse_roi(value, name=f"--{name}-roi") for name, value in
            (("lit", args.lit_roi), ("shadow", args.shadow_roi)) if value is not None}
    pv = preview(args.photo, picking_request(args))
    out = write_preview_png(pv.frame, args.out, rois=rois)
    for w in pv.frame.warnings:
        print(f"sunshade: warning: {w}", file=sys.stderr)
    print(f"wrote {out}: {pv.frame.width_px} x {pv.frame.height_px} px, {pv.frame.orientation_note}")
    return 0
