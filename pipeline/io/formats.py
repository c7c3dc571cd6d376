"""Which files sunshade reads, by extension: camera RAW, scene-linear or display-referred.

Kept free of numpy and the decoders so that planning (``--explain``) and a
batch's scheduling parent can classify inputs without importing them.
"""

from __future__ import annotations

from pathlib import Path

from sunshade.errors import UnreadableFileError

__all__ = ["RAW_EXTENSIONS", "LINEAR_EXTENSIONS", "DISPLAY_EXTENSIONS", "image_kind"]


RAW_EXTENSIONS = frozenset(
    ".dng .cr2 .cr3 .crw .nef .nrw .arw .srf .sr2 .raf .orf .rw2 .pef .ptx .srw .x3f "
    ".3fr .fff .iiq .erf .mos .mrw .kdc .dcr .rwl .raw .mef .gpr".split()
)


LINEAR_EXTENSIONS = frozenset(".exr .hdr .pic .pfm .tif .tiff".split())


DISPLAY_EXTENSIONS = frozenset(".jpg .jpeg .png .webp .bmp .gif".split())


def image_kind(path: str | Path) -> str:
    """``"raw"``, ``"linear"`` or ``"display"`` from the file name's extension."""
    ext = Path(path).suffix.lower()
    if ext in RAW_EXTENSIONS:
        return "raw"
    if ext in LINEAR_EXTENSIONS:
        return "linear"
    if ext in DISPLAY_EXTENSIONS:
        return "display"
    raise UnreadableFileError(
        f"unsupported file type '{ext or '(none)'}': give a camera RAW file (DNG, CR2, NEF, ARW ...), "
        "a scene-linear image (EXR, HDR, TIFF, PFM) or a JPEG/PNG", path=path)
