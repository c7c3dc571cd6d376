"""Which reader each input of a run goes through: a partial read of the regions, or LibRaw.

A solve with known ROIs needs only their pixels.  For a DNG whose layout
:mod:`sunshade.io.partial` reproduces exactly (uncompressed, or lossless-JPEG
tiles) the regions are read straight from the file; anything else, a whole
frame, or ``--full-decode`` goes through LibRaw.  :func:`choose_readers` is
the one place that decides, for the planner (``--explain``), ``solve`` and
``batch`` alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sunshade.app.config import Settings
from sunshade.errors import SunshadeError
from sunshade.image.regions import place_roi
from sunshade.io.formats import image_kind
from sunshade.io.partial import FullDecodeNeeded, RawLayout, Touched, open_layout

__all__ = [
    "COMPRESSED_MAX_FRACTION",
    "ReadChoice",
    "choose_reader",
    "choose_readers",
    "regions_by_path",
]


#: Largest share of a compressed file's bytes (whole tiles) a partial read
#: touches; past it LibRaw's one pass over the file is chosen.  Each touched
#: tile is decoded whole; ``benchmarks/bench_partial.py`` measured imagecodecs
#: 4x faster than LibRaw at 2/3 of a 24 MP file's lossless-JPEG tiles and
#: about as fast at all of them.
COMPRESSED_MAX_FRACTION = 0.75


#: Layouts read by this process, by (path, size, modification time): the plan
#: and the solve of one command read each header once.
_LAYOUTS: dict[tuple[str, int, int], RawLayout] = {}
_LAYOUTS_KEPT = 8


def _layout(path: str) -> RawLayout:
    st = Path(path).stat()
    key = (str(Path(path).resolve()), st.st_size, st.st_mtime_ns)
    layout = _LAYOUTS.get(key)
    if layout is None:
        layout = open_layout(path)
        if len(_LAYOUTS) >= _LAYOUTS_KEPT:
            _LAYOUTS.pop(next(iter(_LAYOUTS)))
        _LAYOUTS[key] = layout
    return layout


@dataclass(frozen=True)
class ReadChoice:
    """How one input is read.

    Attributes
    ----------
    path
        The file.
    partial
        True: only the regions are read (:func:`sunshade.io.decode.read_raw_regions`).
    reason
        One line for the plan: what is read, or why LibRaw decodes the file.
    regions
        ((name, (x, y, w, h)), ...) the ROIs read from this file [px].
    layout
        The file's :class:`sunshade.io.partial.RawLayout` (partial reads only).
    touched
        What the partial read costs (:class:`sunshade.io.partial.Touched`), or None.
    """

    path: str
    partial: bool
    reason: str
    regions: tuple = ()
    layout: RawLayout | None = None
    touched: Touched | None = None


@dataclass(frozen=True)
class _Frame:
    """What :func:`sunshade.image.regions.place_roi` needs of an image."""

    path: Path
    width: int
    height: int
    unit: int
    orientation: int


def regions_by_path(settings: Settings, lit_path, shadow_path=None) -> dict[str, tuple]:
    """The ROIs a solve measures in each file (only files whose every region is an ROI).

    Parameters
    ----------
    settings
        Its ``lit_roi`` and ``shadow_roi`` [px].
    lit_path, shadow_path
        The image(s) [file path].

    Returns
    -------
    dict
        ``{path: ((name, roi), ...)}``; a file measured whole is absent.
    """
    lit, shadow = settings.lit_roi, settings.shadow_roi
    if shadow_path is None:
        if lit is None or shadow is None:
            return {}
        return {str(lit_path): (("lit", lit), ("shadow", shadow))}
    out: dict[str, tuple] = {}
    whole: set[str] = set()
    for path, name, roi in ((lit_path, "lit", lit), (shadow_path, "shadow", shadow)):
        if roi is None:
            whole.add(str(path))
        else:
            out[str(path)] = out.get(str(path), ()) + ((name, roi),)
    return {k: v for k, v in out.items() if k not in whole}


def choose_reader(path, regions, *, coords: str = "viewer", full_decode: bool = False) -> ReadChoice:
    """Decide how one file is read (:class:`ReadChoice`); reads its header only.

    Parameters
    ----------
    path
        The file [file path].
    regions
        ((name, (x, y, w, h)), ...) its ROIs [px], or empty for a whole frame.
    coords
        What the ROIs are in, "viewer" or "sensor".
    full_decode
        ``--full-decode``: always LibRaw.
    """
    p = str(path)
    if full_decode:
        return ReadChoice(p, False, "--full-decode: LibRaw unpacks the whole frame")
    if not regions:
        return ReadChoice(p, False, "whole frame measured: LibRaw unpacks it")
    if image_kind(p) != "raw" or Path(p).suffix.lower() != ".dng":
        return ReadChoice(p, False, "not a DNG: no partial reader")
    try:
        layout = _layout(p)
    except FullDecodeNeeded as exc:
        return ReadChoice(p, False, f"LibRaw decodes the whole frame: {exc}")
    except OSError as exc:
        return ReadChoice(p, False, f"header unreadable ({type(exc).__name__}): LibRaw decides")
    info = layout.info
    orientation = info.orientation if info is not None and 1 <= info.orientation <= 8 else 1
    frame = _Frame(Path(p), layout.shape[1], layout.shape[0], 2, orientation)
    try:
        rects = [place_roi(roi, frame, name=name, coords=coords).sensor for name, roi in regions]
    except (SunshadeError, ValueError):
        return ReadChoice(p, False, "an ROI does not fit the frame: the full decode reports it")
    touched = layout.touched(rects)
    what = touched.describe()
    if layout.compression != 1 and touched.fraction > COMPRESSED_MAX_FRACTION:
        return ReadChoice(p, False, f"LibRaw decodes the whole frame: a partial read {what}, over "
                          f"{COMPRESSED_MAX_FRACTION:.0%} of the compressed data")
    how = "memory map" if layout.compression == 1 else "lossless-JPEG tiles through imagecodecs"
    return ReadChoice(p, True, f"{what}; {how}", tuple(regions), layout, touched)


def choose_readers(settings: Settings, lit_path, shadow_path=None) -> dict[str, ReadChoice]:
    """:func:`choose_reader` for every input of a run, ``{path: ReadChoice}``.

    Parameters
    ----------
    settings
        The run's :class:`sunshade.app.config.Settings` (ROIs, ``roi_coords``, ``full_decode``).
    lit_path, shadow_path
        The image(s) [file path].
    """
    regions = regions_by_path(settings, lit_path, shadow_path)
    paths = [str(lit_path)] + ([str(shadow_path)] if shadow_path is not None else [])
    return {p: choose_reader(p, regions.get(p, ()), coords=settings.roi_coords,
                             full_decode=settings.full_decode) for p in dict.fromkeys(paths)}
