"""The planner: decide per run what to compute, and say why.

A run of ``sunshade solve`` pays for what the scene and the question need
and nothing else.  :func:`make_plan` looks only at the command line — the
inputs' file types, the ROIs and the settings, and the products asked for
(``--json``, ``--colour``, ``--plot``, ``--timing``) — never at pixels, and
returns a :class:`Plan`: every stage the pipeline knows, each marked *run*,
*skip* or *if* (decided once the file's header is read), with the reason and
the heavy modules the stage imports.  ``sunshade solve --explain`` prints it.

The rules, and why each holds:

* **ROIs given → only ROI pixels are touched.**  Region statistics are sums
  over the region; nothing outside it can change them.
* **RAW → CFA-domain sums, never a demosaic.**  Luminance is linear in the
  raw values, so the mean of Y over a region is Y of the region's mean
  camera RGB; per-site integer sums of the uint16 mosaic give it exactly (the
  benchmark checks a full rawpy demosaic agrees to 1e-4 relative in Ω).
* **Linear input → no transfer function**; display input (JPEG, 8-bit PNG)
  is linearised, with a warning.
* **sRGB primaries or a RAW camera matrix → no colour-science**; a named
  colourspace, or ``--colour``, loads it (over a second of import here).
* **No ``--plot`` → no matplotlib**; **scipy.ndimage and scikit-image only
  for automatic regions** (their image primitives: Otsu, Gaussian,
  morphology, labelling, distances), imported while LibRaw unpacks the file;
  a pair or ROIs never load them.
* **Sun position given (``--sun-zenith``) → no solar-position library**
  (pvlib, whose import takes ~2 s); a time and a place (flags, config or the
  file's GPS and clock) need it.
* **Segmentation runs on the coarsest grid whose error stays below a
  stated bound** (see :data:`SEGMENT_SCALE_DEFAULT` and
  ``docs/performance.md``).

The plan is checked against reality: :meth:`Plan.unexpected_modules` lists
the heavy modules the plan said the run would not need but that were
imported (``--timing`` prints the check, and ``tests/cli/test_solve.py`` asserts it
is empty for each kind of input).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

from sunshade.app.config import Settings
from sunshade.app.partial import choose_readers
from sunshade.errors import UsageError
from sunshade.io.formats import image_kind

__all__ = [
    "HEAVY_MODULES",
    "IMPLIED_MODULES",
    "TIFF_RAW_SUFFIXES",
    "PRODUCTS",
    "SEGMENT_SCALE_DEFAULT",
    "SEGMENT_MIN_CELLS",
    "SEGMENT_ERROR_BOUND",
    "Stage",
    "Plan",
    "PlanRequest",
    "recommended_segment_scale",
    "plan_request",
    "make_plan",
    "requested_from_args",
]


#: Third-party modules that cost noticeable start-up time or memory, by the
#: name :data:`sys.modules` knows them under.
HEAVY_MODULES = ("rawpy", "exifread", "OpenImageIO", "colour", "scipy", "skimage", "matplotlib",
                 "pvlib", "lensfunpy")


#: Heavy modules another one imports when it is imported (measured: ``import colour``
#: loads scipy and matplotlib, scikit-image loads scipy).
IMPLIED_MODULES = {"colour": ("scipy", "matplotlib"), "skimage": ("scipy",)}


#: RAW formats built on classic TIFF, whose tags :mod:`sunshade.io.tifftags` reads
#: without exifread (it falls back to exifread for a header it does not model).
TIFF_RAW_SUFFIXES = frozenset({".dng", ".nef", ".nrw", ".arw", ".srf", ".sr2", ".cr2", ".pef", ".3fr",
                               ".erf", ".kdc", ".dcr", ".mos", ".iiq", ".tif", ".tiff"})


#: Products a caller may ask for besides the answer itself.
PRODUCTS = frozenset({"json", "table", "colour", "plot", "time", "masks", "demosaic"})


#: Segmentation grid binning [samples] of :func:`sunshade.image.segment.core.segment` when
#: called directly; a run with no ``segment_scale`` uses
#: :func:`recommended_segment_scale` for its frame instead.
SEGMENT_SCALE_DEFAULT = 1


#: Fewest cells (of ``scale`` x ``scale`` samples) for a coarser grid.  The
#: segmentation, the distances and the bands all work on the cells; over five
#: synthetic scenes per size (``benchmarks/bench_segment_seeds.py``) the
#: error a coarser grid adds to the finest grid's Ω stayed within
#: :data:`SEGMENT_ERROR_BOUND` with 375 000 cells (24 MP at 1/4, 6 MP at 1/2)
#: and exceeded it with 94 000 (24 MP at 1/8, 6 MP at 1/4): the penumbra
#: margin grows by two cells, the bands move away from the edge and fewer
#: pairs fit, so the interval widens and the texture decorrelates.
SEGMENT_MIN_CELLS = 300_000


#: Largest acceptable |ΔΩ/Ω| of the automatic regions against a synthetic
#: scene's known Ω, on every benchmark scene [1]: well inside the ±20 % that
#: ρ's own uncertainty puts on Ω, and above the noise of a 1 MP frame's bands.
SEGMENT_ERROR_BOUND = 1e-2


_SRGB_NAMES = ("srgb", "rec709", "rec.709", "itu-rbt.709", "bt709", "linearsrgb", "lin_rec709")


@dataclass(frozen=True)
class Stage:
    """One stage of a run.

    Attributes
    ----------
    name
        Short stage name, e.g. ``"decode-raw"``.
    run
        True (runs), False (skipped) or None (decided once the file's header
        has been read, e.g. the solar position from EXIF time and GPS).
    reason
        Why, in one line.
    modules
        Heavy modules (:data:`HEAVY_MODULES`) the stage imports when it runs.
    """

    name: str
    run: bool | None
    reason: str
    modules: tuple[str, ...] = ()

    @property
    def status(self) -> str:
        return {True: "run", False: "skip", None: "if"}[self.run]


@dataclass(frozen=True)
class Plan:
    """What a run computes and skips.

    Attributes
    ----------
    inputs
        ((path, kind), ...) with kind ``"raw"``, ``"linear"`` or ``"display"``.
    mode
        ``"pair"``, ``"single-roi"`` (one image, two ROIs) or ``"single-auto"``
        (one image, segmented).
    stages
        Every stage, in pipeline order.
    segment_scale
        Binning of the segmentation grid [samples], or None without segmentation.
    requested
        The products asked for.
    """

    inputs: tuple[tuple[str, str], ...]
    mode: str
    stages: tuple[Stage, ...]
    segment_scale: int | None = None
    requested: frozenset = field(default_factory=frozenset)

    def stage(self, name: str) -> Stage:
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(f"no stage {name!r}; stages are {', '.join(s.name for s in self.stages)}")

    def runs(self, name: str) -> bool | None:
        """True / False / None (decided later) for the stage ``name``."""
        return self.stage(name).run

    @property
    def modules_needed(self) -> frozenset:
        """Heavy modules of the stages that run or may run."""
        return frozenset(m for s in self.stages if s.run is not False for m in s.modules)

    @property
    def modules_skipped(self) -> frozenset:
        """Heavy modules the run does not need: no stage that runs (or may run) imports them."""
        return frozenset(HEAVY_MODULES) - self.modules_needed

    def unexpected_modules(self, loaded: Iterable[str] | None = None) -> list[str]:
        """Heavy modules the plan skipped that are loaded all the same.

        Parameters
        ----------
        loaded
            Module names (default: :data:`sys.modules`).

        Returns
        -------
        list of str
            Sorted; empty when the run followed the plan.
        """
        names = set(sys.modules if loaded is None else loaded)
        tops = {n.split(".")[0] for n in names}
        return sorted(m for m in self.modules_skipped if m in tops)

    def as_dict(self) -> dict:
        return {
            "inputs": [{"path": p, "kind": k} for p, k in self.inputs],
            "mode": self.mode,
            "segment_scale": self.segment_scale,
            "requested": sorted(self.requested),
            "stages": [{"name": s.name, "status": s.status, "reason": s.reason,
                        "modules": list(s.modules)} for s in self.stages],
            "modules_not_imported": sorted(self.modules_skipped),
        }

    def explain(self) -> str:
        """The plan as the text ``sunshade solve --explain`` prints."""
        names = ", ".join(f"{Path(p).name} [{k}]" for p, k in self.inputs)
        lines = [f"plan: {self.mode}, {len(self.inputs)} input(s): {names}"]
        width = max(len(s.name) for s in self.stages)
        for s in self.stages:
            mods = f"  ({', '.join(s.modules)})" if s.modules and s.run is not False else ""
            lines.append(f"  {s.status:<4}  {s.name:<{width}}  {s.reason}{mods}")
        skipped = sorted(self.modules_skipped)
        lines.append("not imported: " + (", ".join(skipped) if skipped else "(none)"))
        return "\n".join(lines)


def recommended_segment_scale(width: int, height: int, unit: int = 2, *,
                              min_cells: int = SEGMENT_MIN_CELLS) -> int:
    """Coarsest power-of-two segmentation binning that keeps ``min_cells`` cells.

    The benchmark's time-vs-error curve (docs/performance.md): the error of
    the automatic regions depends on how many cells the segmentation grid
    has, not on the binning factor, so the factor that is safe grows with the
    frame: 1 for a 1 MP frame, 2 for 6 MP, 4 for 24 MP (Bayer).

    Parameters
    ----------
    width, height
        Frame size [px].
    unit
        Side of a sample [px] (2 for Bayer RAW, 1 for RGB images).
    min_cells
        Fewest cells of the binned grid [1].

    Returns
    -------
    int
        1, 2, 4 or 8.

    Examples
    --------
    >>> recommended_segment_scale(6000, 4000), recommended_segment_scale(3000, 2000)
    (4, 2)
    >>> recommended_segment_scale(1200, 800)
    1
    """
    samples = (width // unit) * (height // unit)
    scale = 1
    while scale < 8 and samples / (2 * scale) ** 2 >= min_cells:
        scale *= 2
    return scale


def _given(settings, name: str, prov: Mapping[str, str]) -> str | None:
    """"flag" / "config" when ``name`` was given, else None.

    Settings built by :func:`sunshade.app.config.merge_settings` say where each
    value came from; for settings built in code, a value other than the
    default counts as given.
    """
    value = getattr(settings, name, None)
    if value is None:
        return None
    if name in prov:
        return prov[name]
    return "flag" if value != getattr(Settings(), name, None) else None


def _stage(name: str, run: bool | None, reason: str, modules=()) -> Stage:
    """A :class:`Stage` whose modules include the ones they import (:data:`IMPLIED_MODULES`)."""
    full = list(modules)
    for m in modules:
        full += [d for d in IMPLIED_MODULES.get(m, ()) if d not in full]
    return Stage(name, run, reason, tuple(full))


@dataclass(frozen=True)
class PlanRequest:
    """What :func:`make_plan` decides from: the command line, checked.

    Attributes
    ----------
    paths
        The input paths [-].
    kinds
        Their kinds, ``"raw"``, ``"linear"`` or ``"display"`` [-].
    settings
        :class:`sunshade.app.config.Settings`.
    requested
        The products asked for (``--colour`` included) [-].
    provenance
        Setting name → ``"flag"`` / ``"config"`` where the settings say [-].
    metadata
        The lit image's metadata when already read, else None.
    """

    paths: tuple[str, ...]
    kinds: tuple[str, ...]
    settings: Settings
    requested: frozenset
    provenance: Mapping[str, str]
    metadata: Mapping | None = None

    @property
    def single(self) -> bool:
        return len(self.paths) == 1

    @property
    def has_rois(self) -> bool:
        return self.settings.lit_roi is not None and self.settings.shadow_roi is not None

    @property
    def mode(self) -> str:
        if not self.single:
            return "pair"
        return "single-roi" if self.has_rois else "single-auto"

    @property
    def raw(self) -> bool:
        return "raw" in self.kinds

    @property
    def rgb(self) -> tuple[str, ...]:
        """The kinds of the inputs that are not RAW."""
        return tuple(k for k in self.kinds if k != "raw")

    @property
    def display(self) -> bool:
        return "display" in self.kinds


def plan_request(inputs, settings=None, *, requested: Iterable[str] = (),
                 metadata: Mapping | None = None) -> PlanRequest:
    """Check :func:`make_plan`'s arguments and classify the inputs.

    Parameters
    ----------
    inputs, settings, requested, metadata
        As :func:`make_plan` [-].

    Returns
    -------
    PlanRequest

    Raises
    ------
    sunshade.errors.UsageError
        No input, more than two, an unknown product or an unsupported file type.
    """
    st = settings if settings is not None else Settings()
    paths = tuple(str(p) for p in inputs)
    if not 1 <= len(paths) <= 2:
        raise UsageError(f"solve takes one or two images, got {len(paths)}")
    req = frozenset(requested)
    unknown = req - PRODUCTS
    if unknown:
        raise UsageError(f"unknown product(s) {', '.join(sorted(unknown))}; "
                         f"choose from {', '.join(sorted(PRODUCTS))}")
    if getattr(st, "colour", False):
        req = req | {"colour"}
    kinds = tuple(image_kind(p) for p in paths)
    return PlanRequest(paths=paths, kinds=kinds, settings=st, requested=req,
                       provenance=dict(getattr(st, "provenance", ()) or ()), metadata=metadata)


def _partial_stage(r: PlanRequest) -> tuple[Stage, set[str]]:
    """The partial read of the ROIs (app/partial.py), and the RAW paths it reads."""
    raw = [p for p, k in zip(r.paths, r.kinds) if k == "raw"]
    choices = choose_readers(r.settings, *r.paths) if raw else {}
    done = {p for p in raw if choices[p].partial}
    reason = "; ".join(f"{Path(p).name}: {choices[p].reason}" for p in dict.fromkeys(raw)) or "no RAW input"
    return _stage("read-regions", bool(done), reason), done


def _decode_stages(r: PlanRequest) -> list[Stage]:
    partial, done = _partial_stage(r)
    stages = []
    if r.raw and all(p in done for p, k in zip(r.paths, r.kinds) if k == "raw"):
        stages.append(_stage("decode-raw", False, "every RAW input's regions are read in part "
                             "(read-regions): LibRaw not needed; tags by tifffile (exifread's names and "
                             "values: sunshade.io.tifftags)"))
    elif r.raw:
        tiff = all(Path(p).suffix.lower() in TIFF_RAW_SUFFIXES
                   for p, k in zip(r.paths, r.kinds) if k == "raw")
        stages.append(_stage(
            "decode-raw", True, "LibRaw unpacks the CFA mosaic; statistics read it in place (no copy, "
            "no float frame); tags " + ("by tifffile (sunshade.io.tifftags in exifread's names, the DNG "
                                        "raw IFD by sunshade.io.dngtags)" if tiff else
                                        "by exifread (not a TIFF-structured RAW)")
            + "; a LinearRaw DNG or sRAW is read as camera RGB per pixel (LibRaw, or tifffile and "
              "imagecodecs for files LibRaw refuses)",
            ("rawpy",) if tiff else ("rawpy", "exifread")))
    else:
        stages.append(_stage("decode-raw", False, "no RAW input"))
    stages.append(partial)
    if r.rgb:
        stages.append(_stage("decode-rgb", True, f"{'/'.join(sorted(set(r.rgb)))} RGB read by OpenImageIO "
                             "as float32", ("OpenImageIO",)))
    else:
        stages.append(_stage("decode-rgb", False, "RAW input only: OpenImageIO not needed"))
    return stages


def _camera_stages(r: PlanRequest) -> list[Stage]:
    """Orientation and lens falloff: what the photo's own tags (or a flag) say about the camera."""
    st = r.settings
    coords = getattr(st, "roi_coords", "viewer")
    has_rois = st.lit_roi is not None or st.shadow_roi is not None
    if coords == "sensor":
        orient = _stage("orientation", True, "--roi-coords sensor: ROIs in the stored pixel order; masks and "
                        "plots still shown as a viewer shows the photo")
    else:
        orient = _stage("orientation", True, "EXIF/TIFF Orientation (LibRaw flip, OpenImageIO attribute) "
                        "read with the header: " + ("ROIs mapped from viewer to sensor coordinates, then "
                                                   "shrunk to whole CFA tiles there; " if has_rois else "")
                        + "masks and plots in viewer coordinates (sunshade.image.orient)")
    flat, lens = getattr(st, "flat", None), getattr(st, "lens_profile", None)
    if flat:
        fall = _stage("falloff", True, f"--flat {Path(flat).name}: the flat field's per-site response, "
                      "block-averaged and normalised at the centre, divides every sample (the file's "
                      "GainMaps are not applied)")
    elif lens:
        fall = _stage("falloff", True, f"--lens-profile {lens}: lensfun's vignetting model for the EXIF "
                      "camera, lens, focal length and f-number (strict lookup, reported)", ("lensfunpy",))
    elif not getattr(st, "gainmap", True):
        fall = _stage("falloff", False, "--no-gainmap: no correction; a warning estimates what the file's "
                      "GainMap would change")
    elif r.raw:
        fall = _stage("falloff", None, "if the DNG has GainMap opcodes (OpcodeList1/2/3; phones, GoPro): "
                      "applied per CFA site (sunshade.io.opcodes, sunshade.image.falloff); bad-pixel opcodes "
                      "listed as ignored, other value-changing opcodes warned about; else none, with a "
                      "warning when the regions sit at clearly different falloff")
    else:
        fall = _stage("falloff", False, "RGB input without --flat or --lens-profile: no correction (a "
                      "warning when the regions sit at clearly different falloff)")
    return [orient, fall]


def _colour_stages(r: PlanRequest) -> list[Stage]:
    """Demosaic, transfer function and colourspace: what turns the decoded values into Y."""
    stages = []
    if "demosaic" in r.requested and r.raw:
        stages.append(_stage("demosaic", True, "a per-pixel colour product was asked for", ("rawpy",)))
    elif r.raw:
        stages.append(_stage("demosaic", False, "region means are linear: CFA-domain per-site sums give "
                             "the same Y (no interpolated pixels needed)"))
    else:
        stages.append(_stage("demosaic", False, "no RAW input"))
    if r.display:
        stages.append(_stage("transfer-function", True, "display-referred input: decoded to linear "
                             "(approximate: a camera's tone curve is not sRGB)"))
    else:
        stages.append(_stage("transfer-function", False, "input is linear (RAW or scene-linear): no "
                             "transfer function"))
    st = r.settings
    cs = str(getattr(st, "colourspace", "sRGB")).replace(" ", "").lower()
    if r.rgb and cs not in _SRGB_NAMES:
        stages.append(_stage("colourspace", True, f"RGB primaries '{st.colourspace}' looked up in "
                             "colour-science", ("colour",)))
    elif r.rgb:
        stages.append(_stage("colourspace", False, "sRGB/BT.709 primaries: built-in matrix, "
                             "colour-science not needed"))
    else:
        stages.append(_stage("colourspace", False, "RAW: the camera's own matrix (DNG ColorMatrix or "
                             "LibRaw)"))
    return stages


def _auto_region_stages(r: PlanRequest) -> tuple[list[Stage], int | None]:
    """One image without ROIs: segmentation, on the grid its size allows, and its bands."""
    st = r.settings
    scale = getattr(st, "segment_scale", None)
    given = _given(st, "segment_scale", r.provenance) is not None
    if not scale:
        md = r.metadata or {}
        w, h = md.get("width"), md.get("height")
        # Without the header's size the scale is chosen when the frame is read.
        scale = recommended_segment_scale(w, h, md.get("unit", 2)) if w and h else None
    grid = f"a 1/{scale} grid of samples" if scale else "the coarsest grid the frame allows"
    return [
        _stage("segmentation", True,
               f"one image without ROIs: lit/shadow found on {grid}"
               + (" (--segment-scale)" if given else
                  f" (default: the benchmark's coarsest grid with >= {SEGMENT_MIN_CELLS:,} "
                  "cells: 4 for 24 MP, 2 for 6 MP, 1 below); image primitives from scipy.ndimage and "
                  "scikit-image, imported while LibRaw unpacks"), modules=("scipy", "skimage")),
        _stage("edge verification", True,
               "every edge segment is tested as a cast shadow on one surface (colour ratio of sun and sky "
               "through the camera matrix, soft monotone penumbra, agreement along the edge, k a clear "
               "sky can give, both sides on the ground: not sky, not outside a fisheye's circle); none "
               "passes: exit 5 (JSON shadow_evidence: each reason's count and the signature)"),
        _stage("regions", True, "the paired edge bands are measured on the same cells, beyond each "
                                "segment's own penumbra: exact cell means from integer block sums of the "
                                "mosaic, no full-resolution float plane"),
    ], scale


def _given_region_stages(r: PlanRequest) -> list[Stage]:
    """ROIs or a pair: the regions are given, and only their pixels are read."""
    st = r.settings
    why = "ROIs given" if r.has_rois or st.lit_roi or st.shadow_roi else "a LIT SHADOW pair"
    if st.lit_roi is not None or st.shadow_roi is not None:
        rois = ", ".join(f"{n} {','.join(map(str, roi))}" for n, roi in
                         (("lit", st.lit_roi), ("shadow", st.shadow_roi)) if roi is not None)
        touched = f"only the ROI pixels are read ({rois})"
        if not r.single and (st.lit_roi is None or st.shadow_roi is None):
            touched += "; the other image's whole frame"
    else:
        touched = "the whole frame of each image"
    # A falloff correction weights every sample by its gain: the per-site sums are then float64.
    if getattr(st, "flat", None) or getattr(st, "lens_profile", None):
        raw_sums = "gain-weighted float64 per-site sums of the uint16 mosaic (the falloff correction)"
    elif getattr(st, "gainmap", True):
        raw_sums = ("integer per-site sums of the uint16 mosaic (gain-weighted float64 sums where the "
                    "DNG's GainMap applies)")
    else:
        raw_sums = "integer per-site sums of the uint16 mosaic"
    how = (f"{raw_sums}, rejection masks only if min/max reach the clip level or 0" if r.raw and not r.rgb
           else "float64 sums with clipping/non-finite masks" if not r.raw else
           f"CFA-domain {raw_sums.replace(' of the uint16 mosaic', '')} (RAW) and float64 sums (RGB)")
    return [_stage("segmentation", False, f"{why}: no automatic regions"),
            _stage("regions", True, f"{touched}: {how}")]


def _region_stages(r: PlanRequest) -> tuple[list[Stage], int | None]:
    """The regions' stages and the segmentation's binning [samples] (None without segmentation)."""
    if r.mode == "single-auto":
        return _auto_region_stages(r)
    return _given_region_stages(r), None


#: What a computed solar position costs, for ``--explain``: the import dominates.
_SPA = "NREL SPA (pvlib, import ~2 s)"


def _file_time_source(md: Mapping, st) -> str | None:
    """Which of the file's metadata give the capture time (the order of
    :func:`sunshade.app.sunpos.resolve_capture_time`), or None without a time and place."""
    place = ("gps_latitude_deg" in md and "gps_longitude_deg" in md) or \
        ("exr_latitude" in md and "exr_longitude" in md)
    if not place:
        return None
    if "gps_time_utc" in md or ("gps_time_of_day_s" in md and "datetime_original" in md):
        return "the file's GPS UTC time stamps and position"
    if "datetime_original" not in md:
        return None
    if md.get("offset_time_original") is not None or md.get("exr_utcOffset") is not None:
        return "the file's capture time with its UTC offset, and its position"
    if getattr(st, "utc_offset", None) is not None:
        return "the file's capture time with --utc-offset, and its position"
    return ("the file's capture time in the time zone of its GPS position (tzfpy, ~0.5 s for the first "
            "lookup; zoneinfo)")


def _solar_position_stage(r: PlanRequest) -> Stage:
    """A flag beats the config and both beat the file's EXIF; from the same source a zenith beats a time."""
    st, prov, md = r.settings, r.provenance, r.metadata
    z_src = _given(st, "sun_zenith_deg", prov)
    t_src, l_src = _given(st, "time", prov), _given(st, "location", prov)
    if z_src == "flag":
        return _stage("solar-position", False, "sun position given (--sun-zenith): no solar-position library")
    if "flag" in (t_src, l_src) or (z_src != "config" and "config" in (t_src, l_src)):
        return _stage("solar-position", True, f"time and place given: {_SPA}", ("pvlib",))
    if z_src == "config":
        return _stage("solar-position", False, "sun position given in the config: no solar-position library")
    if md is None:
        return _stage("solar-position", None, "only if the file has a capture time and GPS position (else the "
                      f"sun at the zenith, with a warning): {_SPA}; --sun-zenith skips it", ("pvlib",))
    source = _file_time_source(md, st)
    if source is not None:
        return _stage("solar-position", True, f"{source}: {_SPA}", ("pvlib",))
    return _stage("solar-position", False,
                  "no time and place anywhere: the sun at the zenith (seed's default), with a warning of "
                  "what that does to Omega; give --sun-zenith or --time and --location")


def _sun_stages(r: PlanRequest) -> list[Stage]:
    """The sun's position and the sky model."""
    st = r.settings
    sky = str(getattr(st, "sky", "uniform") or "uniform").lower()
    tilt = float(getattr(st, "surface_tilt_deg", 0.0) or 0.0)
    if sky != "uniform" or tilt != 0.0:
        model = _stage("sky-model", True, f"{sky} sky, surface tilt {tilt:g}°: sky integrals by cubature")
    else:
        model = _stage("sky-model", False,
                       "uniform sky on a horizontal surface: closed form E_sky = pi L_sky")
    return [_solar_position_stage(r), model]


def _statistics_stages(r: PlanRequest) -> list[Stage]:
    st = r.settings
    if st.bootstrap > 0:
        return [_stage("bootstrap", True, f"{st.bootstrap} block-bootstrap resamples for the "
                       f"{100 * st.confidence:g} % interval (cost independent of the pixel count)")]
    return [_stage("bootstrap", False, "--bootstrap 0: no interval")]


def _product_stages(r: PlanRequest) -> list[Stage]:
    """What is made besides the answer: colour, figures, timing, and the report itself."""
    req = r.requested
    return [
        _stage("colour", True, "--colour: chromaticity and CCT of the light (colour-science)", ("colour",))
        if "colour" in req else _stage("colour", False, "no --colour: colour-science not imported"),
        _stage("plot", True, "--plot/masks asked for: figures and mask PNGs (matplotlib)", ("matplotlib",))
        if "plot" in req or "masks" in req else _stage("plot", False, "no --plot: matplotlib not imported"),
        _stage("timing", True, "--timing: wall time, CPU time, peak memory and the plan check on stderr")
        if "time" in req else _stage("timing", False, "no --timing"),
        _stage("report", True, "JSON object" if "json" in req else "table"),
    ]


def make_plan(inputs, settings=None, *, requested: Iterable[str] = (),
              metadata: Mapping | None = None) -> Plan:
    """Decide which stages a ``solve`` run needs.

    Parameters
    ----------
    inputs
        One or two image paths (LIT [SHADOW]); only their names are used.
    settings
        :class:`sunshade.app.config.Settings` (defaults if None).
    requested
        Products asked for, from :data:`PRODUCTS`: ``"json"``, ``"table"``,
        ``"colour"``, ``"plot"``, ``"time"``, ``"masks"``, ``"demosaic"`` (a
        per-pixel colour product).
    metadata
        The lit image's metadata (:attr:`sunshade.io.decode.Image.metadata`) when
        already read; without it, stages that depend on the file's EXIF are
        marked *if*.

    Returns
    -------
    Plan

    Raises
    ------
    sunshade.errors.UsageError
        No input, more than two, an unsupported file type or an unknown product.

    Examples
    --------
    >>> p = make_plan(["lit.dng", "shadow.dng"])
    >>> p.runs("demosaic"), p.runs("decode-raw"), "colour" in p.modules_skipped
    (False, True, True)
    """
    r = plan_request(inputs, settings, requested=requested, metadata=metadata)
    regions, scale = _region_stages(r)
    stages = (*_decode_stages(r), *_camera_stages(r), *_colour_stages(r), *regions, *_sun_stages(r),
              *_statistics_stages(r), *_product_stages(r))
    return Plan(inputs=tuple(zip(r.paths, r.kinds)), mode=r.mode, stages=stages,
                segment_scale=scale, requested=r.requested)


def requested_from_args(args) -> frozenset:
    """The products a parsed ``solve`` command line asks for (see :data:`PRODUCTS`)."""
    req = {"json" if getattr(args, "json", False) else "table"}
    if getattr(args, "timing", False):
        req.add("time")
    if getattr(args, "colour", None):
        req.add("colour")
    if getattr(args, "plot", None):
        req.add("plot")
    if getattr(args, "save_masks", None) or getattr(args, "masks", None):
        req.add("masks")
    return frozenset(req)
