"""Which lens-falloff correction a run applies, and what it did to k.

In order: ``--flat FILE`` (a flat-field frame), ``--lens-profile auto|NAME``
(lensfun), the DNG's own GainMap opcodes (unless ``--no-gainmap``), or none.
The chosen :class:`sunshade.image.falloff.GainField` is attached to each
decoded image (``Image.falloff``) before any region is measured, so every
sample — the ROIs, the automatic regions' cells, the plots — is corrected
alike.  After the measurement :func:`falloff_report` says what the
correction did to each region and warns when the regions sit at clearly
different falloff with nothing to correct it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sunshade.app.config import Settings
from sunshade.errors import RegionError, UsageError
from sunshade.image.falloff import flat_field, mask_radius, rect_radius, typical_relative_illumination
from sunshade.image.orient import ORIENTATION_NAMES
from sunshade.io.decode import read_image

__all__ = [
    "FALLOFF_WARN_FRACTION",
    "FalloffRequest",
    "FalloffRun",
    "Place",
    "report_rows",
]


#: Warn when the regions' falloff differs by more than this and nothing corrects it [1].
FALLOFF_WARN_FRACTION = 0.02


@dataclass(frozen=True)
class FalloffRequest:
    """What the falloff correction uses of the settings.

    Attributes
    ----------
    gainmap
        Apply the DNG's GainMap opcodes.
    flat
        Flat-field frame [file path], or None.
    lens_profile
        ``"auto"`` or a lens name for lensfun, or None.
    clip_threshold, max_megapixels, colourspace
        How the flat is decoded and judged [1, MP, text].
    """

    gainmap: bool = True
    flat: str | None = None
    lens_profile: str | None = None
    clip_threshold: float = 0.98
    max_megapixels: float = 400.0
    colourspace: str = "sRGB"

    @classmethod
    def from_settings(cls, st: Settings) -> FalloffRequest:
        if st.flat is not None and st.lens_profile is not None:
            raise UsageError("give one of --flat and --lens-profile: both correct the same falloff")
        return cls(st.gainmap, st.flat, st.lens_profile, st.clip_threshold, st.max_megapixels, st.colourspace)


@dataclass(frozen=True)
class Place:
    """Where a region sits in its frame, for the falloff comparison.

    Attributes
    ----------
    rect
        (x, y, w, h) in the stored frame [px], or None (a mask, or the whole frame).
    mask, unit
        The region's mask on a grid of ``unit``-px samples (cells), or None.
    shape
        (height, width) of the stored frame [px].
    """

    rect: tuple[int, int, int, int] | None
    shape: tuple[int, int]
    mask: np.ndarray | None = None
    unit: int = 1

    def radius(self) -> float:
        if self.mask is not None:
            r = mask_radius(self.mask, self.unit, self.shape)
            return 0.0 if r is None else r
        return rect_radius(self.rect, self.shape)

    def points(self, limit: int = 400) -> tuple[np.ndarray, np.ndarray]:
        """Sensor coordinates (rows, cols) [px] of up to about ``limit`` points of the region."""
        if self.mask is not None:
            rows, cols = np.nonzero(self.mask)
            step = max(1, rows.size // limit)
            return ((rows[::step] * self.unit + self.unit // 2) // 2 * 2,
                    (cols[::step] * self.unit + self.unit // 2) // 2 * 2)
        h, w = self.shape
        x, y, rw, rh = self.rect if self.rect is not None else (0, 0, w, h)
        n = int(np.sqrt(limit))
        r = (y + (np.arange(n) + 0.5) * rh / n).astype(np.int64) // 2 * 2
        c = (x + (np.arange(n) + 0.5) * rw / n).astype(np.int64) // 2 * 2
        rr, cc = np.meshgrid(r, c, indexing="ij")
        return rr.ravel(), cc.ravel()


def _point_gain(fld, rows, cols) -> float:
    """Mean gain of a field at the points (rows[i], cols[i]) [1]."""
    plane = 0 if fld.cfa else 1
    # One evaluation on the grid of the distinct rows and columns, not one per point.
    ur, ri = np.unique(np.asarray(rows), return_inverse=True)
    uc, ci = np.unique(np.asarray(cols), return_inverse=True)
    return float(np.mean(fld.gain(ur, uc, plane=plane, colour=1)[ri, ci]))


@dataclass
class FalloffRun:
    """The falloff correction of one run: chosen once, attached to each image as it is decoded.

    Attributes
    ----------
    request
        The settings.
    images
        Per image path, what was done: source, description, the opcodes, the
        flat's or the lens's description [-].
    """

    request: FalloffRequest
    images: dict[str, dict[str, Any]] = field(default_factory=dict)
    _flat: Any = None
    _available: dict[str, Any] = field(default_factory=dict)

    def prepare(self, image, warnings: list[str]) -> None:
        """Choose and attach the correction of one decoded image; note its opcodes.

        Raises
        ------
        UsageError
            The flat does not fit the image, or cannot be used.
        sunshade.errors.MetadataError
            ``--lens-profile`` finds no usable profile.
        """
        req = self.request
        name = image.path.name
        info: dict[str, Any] = {"source": "none"}
        ops = image.opcodes
        if ops is not None:
            info["opcodes"] = ops.as_dict()
            for line in ops.not_applied:
                warnings.append(f"{name}: {line} is not applied: it can change a region's mean, so the "
                                "result may be off by what it corrects")
        gm = ops.field if ops is not None else None
        self._available[str(image.path)] = gm
        if req.flat is not None:
            fld, finfo = self._flat_for(image, warnings)
            image.falloff = fld
            info.update(source="flat", flat=finfo)
        elif req.lens_profile is not None:
            from sunshade.io.lensprofile import lens_gain_field  # lazy: lensfunpy only with --lens-profile

            fld, linfo = lens_gain_field(image, req.lens_profile)
            image.falloff = fld
            info.update(source="lensfun", lens=linfo)
        elif gm is not None and req.gainmap:
            image.falloff = gm
            info.update(source="gainmap")
        if gm is not None and info["source"] not in ("gainmap", "none"):
            warnings.append(f"{name}: the file's GainMap opcodes are not applied: the {info['source']} "
                            "correction replaces them")
        if image.falloff is not None:
            info["description"] = image.falloff.description
        self.images[str(image.path)] = info

    def _flat_for(self, image, warnings):
        req = self.request
        if self._flat is None:
            try:
                flat = read_image(req.flat, max_megapixels=req.max_megapixels, colourspace=req.colourspace)
            except UsageError:
                raise
            except Exception as exc:  # an unreadable flat is the flag's problem, exit 2
                raise UsageError(f"--flat {req.flat}: {getattr(exc, 'message', exc)}") from None
            try:
                fld, finfo = flat_field(flat, clip_threshold=req.clip_threshold)
            except RegionError as exc:
                raise UsageError(f"--flat {req.flat}: {exc.message}") from None
            finfo = dict(finfo, path=str(req.flat), kind=flat.kind, shape=[flat.height, flat.width],
                         f_number=flat.exposure.f_number, focal_length_mm=flat.metadata.get("focal_length_mm"))
            flat.release()
            self._flat = (fld, finfo)
        fld, finfo = self._flat
        if (image.kind == "raw") != (finfo["kind"] == "raw") or [image.height, image.width] != finfo["shape"]:
            raise UsageError(f"--flat {req.flat}: a {finfo['kind']} frame of {finfo['shape'][1]}x"
                             f"{finfo['shape'][0]} px cannot correct {image.path.name}, a {image.kind} frame "
                             f"of {image.width}x{image.height} px: shoot the flat with the same camera "
                             "and format")
        name = Path(req.flat).name
        if finfo["roughness"] > 0.02:
            warnings.append(f"{name}: the flat field is not smooth (blocks differ from their neighbours by "
                            f"{100 * finfo['roughness']:.1f} %): texture or dust in it is copied into the "
                            "correction; use a diffuser or an evenly overcast sky")
        if finfo["level_fraction"] is not None and finfo["level_fraction"] < 0.1:
            warnings.append(f"{name}: the flat field peaks at {100 * finfo['level_fraction']:.1f} % of full "
                            "scale: expose it to about half of full scale for a cleaner correction")
        for key, label in (("f_number", "f-number"), ("focal_length_mm", "focal length")):
            a = finfo.get(key)
            b = image.exposure.f_number if key == "f_number" else image.metadata.get(key)
            if a and b and abs(a / b - 1) > 0.02:
                warnings.append(f"{name}: the flat's {label} ({a:g}) differs from {image.path.name}'s "
                                f"({b:g}): falloff changes with both; shoot the flat at the photo's settings")
        return fld, finfo

    def report(self, lit, shadow, places: tuple[Place, Place], paths: tuple[str, str],
               warnings: list[str]) -> dict[str, Any]:
        """The run's ``falloff`` JSON object, and a warning where an uncorrected falloff differs.

        Parameters
        ----------
        lit, shadow
            The regions' :class:`sunshade.image.regions.RegionStats`.
        places
            Where each region sits (:class:`Place`).
        paths
            The lit and the shadow image [file paths].
        warnings
            List the warning is appended to [text].
        """
        infos = [self.images.get(str(p), {"source": "none"}) for p in paths]
        out: dict[str, Any] = {
            "source": infos[0]["source"] if infos[0]["source"] == infos[1]["source"]
            else f"{infos[0]['source']}/{infos[1]['source']}",
            "lit_gain": lit.falloff_gain, "shadow_gain": shadow.falloff_gain,
            "ratio_factor": lit.falloff_gain / shadow.falloff_gain if shadow.falloff_gain else None,
            "lit": infos[0], "shadow": infos[1] if paths[1] != paths[0] else "same image as lit",
        }
        if lit.falloff_source != "none" and shadow.falloff_source != "none":
            return out
        self._warn_uncorrected(places, paths, warnings, out)
        return out

    def _warn_uncorrected(self, places, paths, warnings, out) -> None:
        fields = [self._available.get(str(p)) for p in paths]
        if all(f is not None for f in fields) and not self.request.gainmap:
            est = [_point_gain(f, *pl.points()) for f, pl in zip(fields, places)]
            factor = est[0] / est[1]
            out["gainmap_would_change_ratio_by"] = factor
            if abs(factor - 1) > FALLOFF_WARN_FRACTION:
                warnings.append(f"the file's GainMap (not applied: --no-gainmap) would change k by "
                                f"{100 * (factor - 1):+.1f} % (lit gain {est[0]:.3f}, shadow {est[1]:.3f})")
            return
        r = [pl.radius() for pl in places]
        rel = [typical_relative_illumination(x) for x in r]
        factor = rel[1] / rel[0]  # the lit/shadow ratio a typical lens adds
        out["radius_lit"], out["radius_shadow"] = r
        out["typical_ratio_bias"] = 1.0 / factor
        if abs(factor - 1) > FALLOFF_WARN_FRACTION:
            warnings.append(
                f"lens falloff is not corrected: the lit region sits at r = {r[0]:.2f} and the shadow at "
                f"r = {r[1]:.2f} of the half-diagonal, where a typical lens passes "
                f"{100 * abs(rel[0] - rel[1]) / max(rel):.0f} % {'less' if rel[1] < rel[0] else 'more'} "
                "light to the shadow; k can be off by that much (the sun's solid angle by more): give "
                "--flat FILE "
                "or --lens-profile auto, or choose regions at similar distances from the centre")


def report_rows(lit, shadow, falloff_json: dict[str, Any]) -> list[tuple[str, str]]:
    """The report's rows on the lens-falloff correction and the ROI coordinates (turned photos).

    Parameters
    ----------
    lit, shadow
        The regions' :class:`sunshade.image.regions.RegionStats`.
    falloff_json
        The run's ``falloff`` object (:meth:`FalloffRun.report`).

    Returns
    -------
    list of (label, text)
    """
    rows = []
    infos = [falloff_json.get("lit"), falloff_json.get("shadow")]
    descs = [i.get("description") for i in infos if isinstance(i, dict) and i.get("description")]
    if lit.falloff_source != "none" or shadow.falloff_source != "none":
        rows.append(("lens falloff", f"{'; '.join(dict.fromkeys(descs))}: lit x{lit.falloff_gain:.3f}, "
                                     f"shadow x{shadow.falloff_gain:.3f}"))
    else:
        why = ("--no-gainmap" if "gainmap_would_change_ratio_by" in falloff_json else
               "no GainMap in the file; give --flat or --lens-profile")
        rows.append(("lens falloff", f"not corrected ({why})"))
    for r in (lit, shadow):
        if r.roi is not None and (r.orientation != 1 or r.roi_coords == "sensor"):
            viewer, sensor = (",".join(map(str, v)) for v in (r.roi_viewer or r.roi, r.roi))
            turned = ORIENTATION_NAMES.get(r.orientation, "normal")
            rows.append((f"{r.name} ROI", f"viewer {viewer}, sensor {sensor} ({turned}; "
                                          f"given in {r.roi_coords} coordinates)"))
    return rows
