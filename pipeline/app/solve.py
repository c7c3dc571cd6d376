"""``sunshade solve``: decode → exposure → luminance → regions → sun → report.

Two ways in:

* a pair ``sunshade solve LIT SHADOW``: the same target photographed in sun
  and in shadow (whole frames by default, ``--lit-roi``/``--shadow-roi`` to
  crop each);
* one image with ``--lit-roi X,Y,W,H --shadow-roi X,Y,W,H``.

Each image is decoded, measured and released before the next is read, so a
pair of 24 MP frames never holds more than one frame's buffers.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sunshade.app.config import Settings
from sunshade.app.falloff import FalloffRequest, FalloffRun, Place, report_rows
from sunshade.app.partial import choose_readers
from sunshade.app.realsky import RunRequest, prepare_run, report_run
from sunshade.app.result import Solution, compare_with_truth, reconcile_exposures
from sunshade.app.sun import SunParams, infer
from sunshade.errors import RegionError, UsageError
from sunshade.image.checks import REASONS, bimodal_region, pair_signature
from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.exposure import apply_overrides
from sunshade.image.regions import measure, place_roi
from sunshade.image.samples import samples
from sunshade.io.decode import read_image, read_raw_regions
from sunshade.io.partial import FullDecodeNeeded
from sunshade.io.response import parse_tone_curve

__all__ = [
    "Solution",
    "reconcile_exposures",
    "solve",
    "compare_with_truth",
]


@dataclass(frozen=True)
class _PairRequest:
    """What :func:`_finish` uses of the settings, built once by :func:`solve`.

    Attributes
    ----------
    lit_roi, shadow_roi
        X, Y, W, H [px] of each region, or None for the whole frame.
    lit_exposure, shadow_exposure
        Exposure overrides of each image (:meth:`Settings.exposure_overrides`) [s, 1, 1].
    params
        The inference's parameters before the real sky sets the zenith and geometry.
    run
        The real sky around the run.
    roi_coords
        "viewer" or "sensor": what the ROIs are in.
    falloff
        The lens-falloff correction's settings.
    """

    lit_roi: tuple[int, int, int, int] | None
    shadow_roi: tuple[int, int, int, int] | None
    lit_exposure: Mapping[str, float]
    shadow_exposure: Mapping[str, float]
    params: SunParams
    run: RunRequest
    roi_coords: str = "viewer"
    falloff: FalloffRequest = FalloffRequest()

    @classmethod
    def from_settings(cls, st: Settings) -> _PairRequest:
        return cls(st.lit_roi, st.shadow_roi, st.exposure_overrides("lit"), st.exposure_overrides("shadow"),
                   SunParams.from_settings(st), RunRequest.from_settings(st), st.roi_coords,
                   FalloffRequest.from_settings(st))



def solve(lit_path, shadow_path=None, settings: Settings | None = None, *,
          truth: dict | None = None, parallel_decode: bool = True) -> Solution:
    """Run the pipeline on a pair or on one image with two ROIs.

    Parameters
    ----------
    lit_path
        The lit image (or the single image).
    shadow_path
        The shadow image, or None for a single image.
    settings
        :class:`sunshade.app.config.Settings`; defaults if None.
    truth
        Optional ground-truth dict (a synthetic ``truth.json``) to compare with.
    parallel_decode
        Decode the shadow image of a pair on a second thread while the lit
        one is measured; a batch worker turns it off so that ``--jobs N``
        means N cores.

    Returns
    -------
    Solution

    Raises
    ------
    sunshade.errors.SunshadeError
        Any problem with the input, with a one-line message.
    """
    st = settings or Settings()
    warnings: list[str] = []
    single = shadow_path is None
    _check_rois(st, single, lit_path)
    if (single and st.lit_roi is None) or \
            (not single and st.auto_regions and st.lit_roi is None and st.shadow_roi is None):
        from sunshade.app import auto as segment  # lazy: a solve with ROIs needs no segmentation (start-up)

        if single:
            return segment.solve_auto(lit_path, st, truth=truth)
        return segment.solve_auto_pair(lit_path, shadow_path, st, truth=truth)

    # Imported while LibRaw unpacks the first file.
    read_opts = {"preload": ("numpy.random", "sunshade.app.sun", "sunshade.physics.skymodel")}
    if st.tone_curve is not None or st.response is not None:
        read_opts["tone_curve"] = parse_tone_curve(st.tone_curve, response=st.response)

    # Known ROIs in a DNG read exactly in part: only their strips or tiles (app/partial.py).
    readers = choose_readers(st, lit_path, shadow_path)

    def read(path):
        choice = readers.get(str(path))
        if choice is not None and choice.partial:
            try:
                return read_raw_regions(path, choice.regions, coords=st.roi_coords,
                                        max_megapixels=st.max_megapixels, layout=choice.layout)
            except FullDecodeNeeded:
                pass  # a header the layout did not show (e.g. no ColorMatrix): LibRaw decides
        return read_image(path, max_megapixels=st.max_megapixels, colourspace=st.colourspace,
                          **read_opts)

    req = _PairRequest.from_settings(st)
    falloff = FalloffRun(req.falloff)

    def load(path, pending=None):
        img = pending.result() if pending is not None else read(path)
        warnings.extend(img.warnings)
        falloff.prepare(img, warnings)
        return img

    def stats(img, name, roi, exposure):
        try:
            r = measure(img, name=name, roi=roi, exposure=exposure, clip_threshold=st.clip_threshold,
                        max_clipped_fraction=st.max_clipped_fraction, coords=req.roi_coords)
        except RegionError as exc:
            # A turned photo's ROI may have been taken in the stored order: say how to give it so.
            if roi is not None and req.roi_coords == "viewer" and img.orientation != 1 \
                    and "extends outside" in exc.message:
                raise exc.with_hint("; or --roi-coords sensor if X,Y,W,H are in the stored pixel order") \
                    from None
            raise
        warnings.extend(r.warnings)
        warnings.extend(_bimodal_warning(img, name, roi, st.clip_threshold, req.roi_coords))
        return r

    def finished(parts: dict[str, Any]) -> Solution:
        sol = Solution(settings=st, **parts)
        if truth is not None:
            sol.truth = compare_with_truth(sol, truth)
        return sol

    if single:
        return finished(_finish(load(lit_path), None, req, warnings, stats, load, falloff=falloff))
    if not parallel_decode or all(c.partial for c in readers.values()):
        # The shadow image is read only after the lit one is measured: one core, one frame
        # (and a partial read takes milliseconds: no thread pays for itself).
        return finished(_finish(load(lit_path), _Deferred(read, shadow_path), req, warnings, stats, load,
                                shadow_path, falloff=falloff))
    # LibRaw's unpack releases the GIL: the shadow file decodes on the other core
    # while the lit one is read and measured.  The pool's exit waits for it, so an
    # error in the lit image never leaves a decoder running.
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="sunshade-decode") as pool:
        pending = pool.submit(read, shadow_path)
        try:
            lit_img = load(lit_path)
            return finished(_finish(lit_img, pending, req, warnings, stats, load, shadow_path, falloff=falloff))
        finally:
            pending.cancel()


def _check_rois(st: Settings, single: bool, lit_path) -> None:
    """Refuse the region options that would otherwise be dropped without a word.

    One image needs both ROIs (or neither: automatic regions); a lone ROI used
    to run the automatic mode as if it had not been given.  ``--auto-regions``
    finds both regions of a pair, so it cannot go with an ROI either.

    Raises
    ------
    UsageError
        Exit 2, naming the flags and what to do.
    """
    rois = [flag for flag, roi in (("--lit-roi", st.lit_roi), ("--shadow-roi", st.shadow_roi))
            if roi is not None]
    if single and len(rois) == 1:
        other = "--shadow-roi" if rois[0] == "--lit-roi" else "--lit-roi"
        raise UsageError(f"{rois[0]} without {other}: one image needs both regions, or neither (then both "
                         f"are found automatically); give {other} X,Y,W,H too, or drop {rois[0]}",
                         path=lit_path)
    if not single and st.auto_regions and rois:
        raise UsageError(f"--auto-regions finds both regions of the pair, so it cannot go with "
                         f"{' and '.join(rois)}; drop one or the other", path=lit_path)


def _bimodal_warning(img, name: str, roi, clip_threshold: float, coords: str) -> list[str]:
    """A warning if an ROI's luminance has two modes: part of it lit (or part in shade)."""
    if roi is None:
        return []
    s = samples(img, place_roi(roi, img, name=name, coords=coords).sensor, clip_threshold=clip_threshold)
    y = camera_to_luminance(s.rgb, np.asarray(img.camera_to_xyz, dtype=np.float32))
    good = ~s.rejected
    factor = bimodal_region(y[good])
    if factor is None:
        return []
    return [f"{Path(str(img.path)).name}: the {name} region's luminance has two modes x{factor:.2f} apart: "
            f"part of it is probably {'in shade' if name == 'lit' else 'lit'}; choose a region of one light"]


def _signature_warning(lit, shadow, camera_to_xyz, sky_view: float) -> list[str]:
    """A warning if the lit/shadow colour ratio is not the one sun and sky give (different materials)."""
    reason, tau = pair_signature(lit.mean_rgb, shadow.mean_rgb, camera_to_xyz, sky_view=sky_view)
    if reason in (None, "no_direct_sun"):
        return []
    return [f"the lit and shadow regions' colour ratio (R/G/B {'/'.join(f'{t:.3f}' for t in tau)}) is not "
            f"the one sunlight and skylight give: {REASONS[reason]}; check they are the same surface"]


class _Deferred:
    """A read that happens when its result is asked for (the serial twin of a Future)."""

    def __init__(self, fn, *args):
        self._fn, self._args = fn, args

    def result(self):
        return self._fn(*self._args)


def _finish(lit_img, pending, req: _PairRequest, warnings, stats, load, shadow_path=None, *,
            falloff: FalloffRun) -> dict[str, Any]:
    """Everything after the lit image is decoded (``pending``: the shadow image's read).

    Returns the :class:`Solution`'s fields but its settings and truth, which
    :func:`solve` adds.
    """
    single = pending is None

    # Before any pixels are measured: a sun below the horizon fails fast.
    real_sky = prepare_run(req.run, getattr(lit_img, "metadata", None), path=lit_img.path)
    lit_exp = apply_overrides(lit_img.exposure, req.lit_exposure)
    if single:
        sh_exp = lit_exp
        lit = stats(lit_img, "lit", req.lit_roi, lit_exp)
        shadow = stats(lit_img, "shadow", req.shadow_roi, sh_exp)
        sh_img = lit_img  # one image: its exposure cancels in the ratio
    else:
        lit_pre = stats(lit_img, "lit", req.lit_roi, lit_exp)
        kinds0, src0 = lit_img.kind, lit_img.matrix_source
        lit_img.release()
        sh_img = load(shadow_path, pending)
        sh_exp = apply_overrides(sh_img.exposure, req.shadow_exposure)
        lit_exp2, sh_exp2 = reconcile_exposures(lit_exp, sh_exp, lit_img.path, sh_img.path, warnings)
        shadow = stats(sh_img, "shadow", req.shadow_roi, sh_exp2)
        lit = replace(lit_pre, exposure=lit_exp2,
                      mean_luminance=lit_pre.mean_value * lit_exp2.scale,
                      mean_xyz=tuple(v / lit_exp.scale * lit_exp2.scale for v in lit_pre.mean_xyz))
        if kinds0 != sh_img.kind:
            warnings.append(f"the lit image is {kinds0} and the shadow image {sh_img.kind}: their "
                            "units differ unless both were calibrated alike")
        lit_img_kind, lit_src = kinds0, src0
        sh_img.release()
    places = (Place(lit.roi, lit_img.sensor_shape), Place(shadow.roi, sh_img.sensor_shape))
    falloff_json = falloff.report(lit, shadow, places, (str(lit_img.path), str(sh_img.path)), warnings)
    sun = infer(lit, shadow, replace(req.params, **real_sky.sun_params()))
    warnings.extend(sun.warnings)
    warnings.extend(_signature_warning(lit, shadow, sh_img.camera_to_xyz, sun.params.sky_view_factor))
    if single:
        lit_img_kind, lit_src = lit_img.kind, lit_img.matrix_source
    kinds = (lit_img_kind, sh_img.kind)
    extra, rows, notes = report_run(req.run, real_sky, sun, lit, shadow, kinds=kinds)
    extra = dict(extra, falloff=falloff_json)
    rows = [*rows, *report_rows(lit, shadow, falloff_json)]
    return {"lit": lit, "shadow": shadow, "sun": sun, "kinds": kinds,
            "matrix_sources": (lit_src, sh_img.matrix_source), "warnings": warnings + notes,
            "extra": extra, "extra_rows": rows,
            "artifacts": {"orientation": (lit_img.orientation, sh_img.orientation),
                          "lit_metadata": lit_img.metadata,
                          "falloff_fields": {str(lit_img.path): lit_img.falloff,
                                             str(sh_img.path): sh_img.falloff}}}
