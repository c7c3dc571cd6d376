"""Lens falloff from lensfun's database (lensfunpy): a strict camera and lens lookup, never a guess.

``--lens-profile auto`` looks the camera up by its EXIF Make and Model and
the lens by its EXIF LensModel; ``--lens-profile NAME`` names the lens.  The
camera lookup is strict (lensfun's loose search maps a GoPro HERO6 to a
HERO4 and an iPhone 12 to an iPhone XS); a lens that is not found, or whose
profile has no vignetting calibration, is an error that says so, and the
camera, lens, focal length, f-number and distance used are reported in the
result.  The model is lensfun's ``pa``: gain ``1 / (1 + k1 r² + k2 r⁴ + k3 r⁶)``
with r = 1 at half the diagonal (:class:`sunshade.image.falloff.RadialGain`),
which matches lensfun's own modifier to 1e-4 at any aspect ratio.

References
----------
.. [1] lensfun 0.3.4 (database and ``mod-color.cpp``); lensfunpy 1.18.
"""

from __future__ import annotations

from typing import Any

from sunshade.errors import MetadataError
from sunshade.image.falloff import GainComponent, GainField, RadialGain

__all__ = [
    "DEFAULT_DISTANCE_M",
    "lens_gain_field",
]


#: Focus distance when EXIF has none [m]: vignetting depends on it only weakly.
DEFAULT_DISTANCE_M = 1000.0


_HINT = "; give --flat FILE (a flat-field frame) instead, or omit --lens-profile"


def _name(maker: str, model: str) -> str:
    """lensfun's models often begin with the maker already ("Canon EF 24-70mm")."""
    return model if str(model).lower().startswith(str(maker).lower()) else f"{maker} {model}"


def _camera(db, image):
    make, model = image.metadata.get("make"), image.metadata.get("model")
    if not make or not model:
        raise MetadataError(f"no camera Make/Model in the metadata: lensfun cannot be searched{_HINT}",
                            path=image.path)
    cams = db.find_cameras(make, model)  # strict: never loose_search
    if not cams:
        raise MetadataError(f"lensfun has no camera '{make}' / '{model}'{_HINT}", path=image.path)
    return cams[0]


def _lens(db, cam, image, name: str):
    query = image.metadata.get("lens_model") if name == "auto" else name
    if not query:
        raise MetadataError("no LensModel in the EXIF: give --lens-profile 'LENS NAME' (as lensfun names "
                            f"it){_HINT}", path=image.path)
    lenses = db.find_lenses(cam, None, query)
    if not lenses:
        raise MetadataError(f"lensfun has no lens matching '{query}' for the {_name(cam.maker, cam.model)}"
                            f"{_HINT}", path=image.path)
    best = lenses[0]
    tied = [_name(x.maker, x.model) for x in lenses[1:] if x.score == best.score and x.model != best.model]
    if tied:
        raise MetadataError(f"lensfun matches '{query}' to several lenses equally "
                            f"({_name(best.maker, best.model)}; {'; '.join(tied[:3])}): give --lens-profile with the exact "
                            "name", path=image.path)
    return query, best


def lens_gain_field(image, name: str = "auto") -> tuple[GainField, dict[str, Any]]:
    """The falloff correction of lensfun's profile of the lens the photo was taken with.

    Parameters
    ----------
    image
        A :class:`sunshade.io.decode.Image` (make, model, lens, focal length,
        f-number and the frame size).
    name
        ``"auto"`` (the EXIF LensModel) or a lens name as lensfun knows it [text].

    Returns
    -------
    field : GainField
    info : dict
        Camera, lens, the query and lensfun's match score, focal length [mm],
        f-number [1], distance [m], the model's terms, lensfun's version.

    Raises
    ------
    MetadataError
        The camera or lens is not in the database, the match is ambiguous,
        the profile has no vignetting calibration, or the focal length or
        f-number is unknown.
    """
    import lensfunpy

    db = lensfunpy.Database()
    cam = _camera(db, image)
    query, lens = _lens(db, cam, image, name)
    label = _name(lens.maker, lens.model)
    if not lens.calib_vignetting:
        raise MetadataError(f"lensfun's profile of the {label} has no vignetting calibration{_HINT}",
                            path=image.path)
    focal = image.metadata.get("focal_length_mm")
    fnum = image.exposure.f_number
    if not focal or not fnum:
        raise MetadataError(f"the {label}'s vignetting depends on the focal length and f-number, and the "
                            f"metadata lack {'the focal length' if not focal else 'the f-number (give --f-number)'}"
                            f"{_HINT}", path=image.path)
    distance = image.metadata.get("subject_distance_m") or DEFAULT_DISTANCE_M
    v = lens.interpolate_vignetting(float(focal), float(fnum), float(distance))
    if v is None:
        raise MetadataError(f"lensfun cannot interpolate the {label}'s vignetting at {focal:g} mm f/{fnum:g}"
                            f"{_HINT}", path=image.path)
    terms = tuple(float(t) for t in v.terms)
    scale = float(lens.crop_factor) / float(cam.crop_factor) if cam.crop_factor else 1.0
    shape = (image.height, image.width)
    gain = RadialGain("lensfun", terms, r_scale=scale)
    fld = GainField("lensfun", (GainComponent(gain, (0, 0), shape),), f"lensfun profile of the {label}",
                    cfa=image.kind == "raw")
    corner = float(gain.gain([0], [0], shape)[0, 0])
    info = {"camera": _name(cam.maker, cam.model), "lens": label, "query": query,
            "match_score": int(lens.score), "focal_length_mm": float(focal), "f_number": float(fnum),
            "distance_m": float(distance), "distance_source": "EXIF SubjectDistance"
            if image.metadata.get("subject_distance_m") else "default (far)",
            "model": "pa", "terms": list(terms), "radius_scale": scale, "corner_gain": corner,
            "lensfun_version": ".".join(str(x) for x in lensfunpy.lensfun_version[:3])}
    return fld, info
