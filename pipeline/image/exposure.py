"""Exposure: exposure time, f-number and ISO, and the factor that turns a
pixel value into relative scene luminance.

A raw value is proportional to scene luminance · t · S / N² (the camera
equation, ISO 12232), so ``value · N² / (t · S)`` is relative luminance that
compares across images shot at different settings.  Only the ratio of two
such numbers is used, so any constant calibration factor cancels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

__all__ = [
    "Exposure",
    "exposure_from_exif",
    "apply_overrides",
]


_FIELDS = ("exposure_time", "f_number", "iso")


@dataclass(frozen=True)
class Exposure:
    """Exposure settings of one image.

    Attributes
    ----------
    exposure_time
        Exposure time t [s], or None when unknown.
    f_number
        f-number N [1], or None.
    iso
        ISO speed S [1], or None.
    sources
        Where each value came from: ``"exif"``, ``"libraw"``, ``"flag"`` or
        ``"missing"``.
    """

    exposure_time: float | None = None
    f_number: float | None = None
    iso: float | None = None
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def missing(self) -> list[str]:
        return [name for name in _FIELDS if getattr(self, name) is None]

    @property
    def scale(self) -> float:
        """N² / (t · S) [s⁻¹]; a missing value counts as 1 (the caller warns)."""
        t = self.exposure_time if self.exposure_time is not None else 1.0
        n = self.f_number if self.f_number is not None else 1.0
        s = self.iso if self.iso is not None else 1.0
        return n * n / (t * s)

    def as_dict(self) -> dict:
        return {
            "exposure_time_s": self.exposure_time,
            "f_number": self.f_number,
            "iso": self.iso,
            "sources": {name: self.sources.get(name, "missing") for name in _FIELDS},
            "scale": self.scale,
        }


def _positive(v) -> float | None:
    try:
        x = float(v[0] if isinstance(v, (list, tuple)) else v)
    except (TypeError, ValueError, ZeroDivisionError, IndexError):
        return None
    return x if math.isfinite(x) and x > 0 else None


def exposure_from_exif(tags: dict, *, libraw_other=None) -> Exposure:
    """Read t, N, ISO from exifread-style tags, then from LibRaw's ``other``.

    DNG files may carry the EXIF tags in IFD0 (``Image ExposureTime``) or in
    the EXIF IFD (``EXIF ExposureTime``); ISO may be ``ISOSpeedRatings`` or its
    EXIF 2.3 name ``PhotographicSensitivity``.  LibRaw reports an unknown ISO as
    0, which is treated as missing, not as a value.
    """
    keys = {
        "exposure_time": ("EXIF ExposureTime", "Image ExposureTime"),
        "f_number": ("EXIF FNumber", "Image FNumber"),
        "iso": ("EXIF ISOSpeedRatings", "EXIF PhotographicSensitivity", "Image ISOSpeedRatings",
                "Image PhotographicSensitivity", "EXIF RecommendedExposureIndex"),
    }
    values: dict[str, float | None] = {}
    sources: dict[str, str] = {}
    for name, candidates in keys.items():
        for key in candidates:
            if key in tags:
                v = _positive(tags[key])
                if v is not None:
                    values[name] = v
                    sources[name] = "exif"
                    break
    if libraw_other is not None:
        fallback = {"exposure_time": getattr(libraw_other, "shutter_speed", None),
                    "f_number": getattr(libraw_other, "aperture", None),
                    "iso": getattr(libraw_other, "iso_speed", None)}
        for name, v in fallback.items():
            if name not in values:
                v = _positive(v)
                if v is not None:
                    values[name] = v
                    sources[name] = "libraw"
    for name in _FIELDS:
        sources.setdefault(name, "missing")
    return Exposure(**{n: values.get(n) for n in _FIELDS}, sources=sources)


def apply_overrides(exposure: Exposure, overrides: dict[str, float]) -> Exposure:
    """Flags win over metadata; ``overrides`` maps field name → value."""
    if not overrides:
        return exposure
    sources = dict(exposure.sources)
    for name in overrides:
        sources[name] = "flag"
    return replace(exposure, **overrides, sources=sources)
