"""Exposure: exposure time, f-number and ISO, and the factor that turns a
pixel value into relative scene luminance.

A raw value is proportional to scene luminance · t · S / N² (the camera
equation, ISO 12232), so ``value · N² / (t · S)`` is relative luminance that
compares across images shot at different settings.  Only the ratio of two
such numbers is used, so any constant calibration factor cancels.

The same class describes the exposure of a decoded photograph (values may be
missing) and of a synthetic one (:mod:`sunshade.synthetic`), which records
luminance · t · S / N², the reciprocal direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

__all__ = [
    "SETTING_NAMES",
    "Exposure",
    "exposure_from_exif",
    "apply_overrides",
]


_FIELDS = ("exposure_time_s", "f_number", "iso")


#: Field name -> the value's name without its unit: the key of
#: ``as_dict()["sources"]``, which the JSON has always had, and of the settings
#: that override it (:class:`sunshade.app.config.Settings`).  Only the field
#: carries the unit.
SETTING_NAMES = {"exposure_time_s": "exposure_time", "f_number": "f_number", "iso": "iso"}


@dataclass(frozen=True)
class Exposure:
    """Exposure settings of one image.

    Parameters
    ----------
    exposure_time_s
        Exposure time t [s], > 0, or None when unknown.
    f_number
        f-number N [1], > 0, or None.
    iso
        ISO speed S [1], > 0, or None.
    sources
        Where each value came from, by field name [text]: ``"exif"``,
        ``"libraw"``, ``"flag"`` or ``"missing"``.

    Raises
    ------
    ValueError
        A value that is given but not a finite number > 0.
    """

    exposure_time_s: float | None = None
    f_number: float | None = None
    iso: float | None = None
    sources: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        for name in _FIELDS:
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")

    @property
    def missing(self) -> list[str]:
        """Names of the fields that are None [text]."""
        return [name for name in _FIELDS if getattr(self, name) is None]

    def _values(self) -> tuple[float, float, float]:
        # A missing value counts as 1: the caller has warned, and assumed it
        # equal in both images, where it cancels.
        return tuple(1.0 if v is None else v for v in (self.exposure_time_s, self.f_number, self.iso))

    @property
    def scale(self) -> float:
        """N² / (t · S) [s⁻¹]: times a raw value, relative scene luminance."""
        t, n, s = self._values()
        return n * n / (t * s)

    @property
    def luminance_exposure_s(self) -> float:
        """t · S / N² [s], the reciprocal of :attr:`scale`.

        Times a scene luminance [cd m⁻²], the ISO-normalised luminance
        exposure L · t · S / N² [cd s m⁻²] a camera records: what the
        synthetic camera multiplies by (``exposure_scale_s`` in truth.json).
        Computed directly, not as ``1 / scale``, so that it is the same
        floating-point number the synthetic renderer has always used.
        """
        t, n, s = self._values()
        return t * s / n ** 2

    def as_dict(self) -> dict:
        """The JSON form [s, 1, 1, text, s⁻¹]: ``exposure_time_s``, ``f_number``, ``iso``,
        ``sources`` and ``scale``."""
        return {
            "exposure_time_s": self.exposure_time_s,
            "f_number": self.f_number,
            "iso": self.iso,
            "sources": {SETTING_NAMES[name]: self.sources.get(name, "missing") for name in _FIELDS},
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

    Parameters
    ----------
    tags
        ``{exifread tag name: values}`` [as stored], e.g. from
        :func:`sunshade.io.exif.read_metadata`.
    libraw_other
        rawpy's ``other`` (``shutter_speed`` [s], ``aperture`` [1],
        ``iso_speed`` [1]), or None.

    Returns
    -------
    Exposure
        Missing values None, with their ``sources``.
    """
    keys = {
        "exposure_time_s": ("EXIF ExposureTime", "Image ExposureTime"),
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
        fallback = {"exposure_time_s": getattr(libraw_other, "shutter_speed", None),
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
    """Flags win over metadata.

    Parameters
    ----------
    exposure
        The image's exposure.
    overrides
        Field name (``exposure_time_s``, ``f_number``, ``iso``) → value [s, 1, 1];
        see :meth:`sunshade.app.config.Settings.exposure_overrides`.

    Returns
    -------
    Exposure
        With the given values, their source ``"flag"``.
    """
    if not overrides:
        return exposure
    sources = dict(exposure.sources)
    for name in overrides:
        sources[name] = "flag"
    return replace(exposure, **overrides, sources=sources)
