"""Solving with automatic regions: one photo (or a pair) in, a :class:`~sunshade.app.result.Solution` out.

A single photo of sunlit ground with a shadow on it holds both halves of
Levoy's measurement. :func:`solve_auto` reads the frame, has
:mod:`sunshade.image.segment` find the lit and shadowed parts of the same
surface and pair them in bands along the shadow edge, measures the pairs,
and hands k with its pair-bootstrap interval to the sun's inference
(:mod:`sunshade.app.sun`); :func:`solve_auto_pair` finds the measurable part
of each image of a pair. The method, its margins and its interval are in
``docs/segmentation.md``; this module adds the flags a refusal should
suggest (``--lit-roi``/``--shadow-roi``, ``--penumbra-margin``,
``--segment-scale``).

References
----------
.. [1] Levoy, M. "How dark are outdoor shadows?", Stanford CS178 (2009).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sunshade.app.config import Settings
from sunshade.app.falloff import FalloffRequest, FalloffRun, Place, report_rows
from sunshade.app.plan import recommended_segment_scale
from sunshade.app.realsky import RunModel, RunRequest, prepare_run, report_run
from sunshade.app.result import Solution, compare_with_truth, reconcile_exposures
from sunshade.app.sun import SunParams, infer
from sunshade.concurrency import TWO_THREAD_MIN_CELLS, background, threads
from sunshade.errors import RegionError, UsageError
from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.exposure import apply_overrides
from sunshade.image.ndi import LIBRARY_MODULES
from sunshade.image.regions import measure_samples
from sunshade.image.robust import MAD_TO_SIGMA, median
from sunshade.image.samples import cell_samples
from sunshade.image.segment.bands import PairedBands, albedo_trend, paired_bands
from sunshade.image.segment.classes import NoShadowError
from sunshade.image.segment.core import Segmentation, check_grid, segment
from sunshade.image.segment.evidence import NoCastShadowError
from sunshade.image.segment.exclusions import frame_border_px, specular_mask
from sunshade.image.segment.pairs import NoEdgePairsError
from sunshade.image.segment.stats import ratio_replicates, texture_covariance
from sunshade.io.decode import read_image
from sunshade.io.response import parse_tone_curve

__all__ = [
    "AutoRequest",
    "measure_auto",
    "solve_auto",
    "solve_auto_pair",
]


@dataclass(frozen=True)
class AutoRequest:
    """What the automatic regions use of the settings, built once by :func:`solve_auto` or
    :func:`solve_auto_pair`.

    Attributes
    ----------
    segment_scale
        Side of a segmentation cell [samples], or None for the frame's recommended one.
    penumbra_margin_px
        Margin from the shadow edge [px], or None to measure it.
    band_width_px
        Depth of the paired bands beyond the margin [px].
    clip_threshold
        Fraction of the white level above which a raw value is clipped [1].
    max_clipped_fraction
        Largest clipped fraction of a region or a pair's band [1].
    max_megapixels
        Refuse larger frames [MP].
    colourspace
        RGB colourspace of RGB input [text].
    tone_curve, response
        Decoding of display-referred input [text] and its response file [path], or None.
    lit_exposure, shadow_exposure
        Exposure overrides of each image [s, 1, 1] (:meth:`Settings.exposure_overrides`).
    params
        The inference's parameters before the real sky sets the zenith and geometry.
    run
        The real sky around the run.
    falloff
        The lens-falloff correction's settings.
    """

    segment_scale: int | None
    penumbra_margin_px: float | None
    band_width_px: float | None
    clip_threshold: float
    max_clipped_fraction: float
    max_megapixels: float
    colourspace: str
    tone_curve: str | None
    response: str | None
    lit_exposure: Mapping[str, float]
    shadow_exposure: Mapping[str, float]
    params: SunParams
    run: RunRequest
    falloff: FalloffRequest = FalloffRequest()

    @classmethod
    def from_settings(cls, settings: Settings) -> AutoRequest:
        st = settings
        return cls(st.segment_scale, st.penumbra_margin_px, st.band_width_px, st.clip_threshold,
                   st.max_clipped_fraction, st.max_megapixels, st.colourspace, st.tone_curve, st.response,
                   st.exposure_overrides("lit"), st.exposure_overrides("shadow"),
                   SunParams.from_settings(st), RunRequest.from_settings(st), FalloffRequest.from_settings(st))


def _segment_options(req: AutoRequest, image, params: SunParams | None = None) -> dict:
    scale = req.segment_scale
    if not scale:
        # The coarsest grid that keeps the benchmark's error bound (docs/performance.md).
        scale = recommended_segment_scale(image.width, image.height, image.unit)
    if int(scale) >= 1:  # below 1 the settings' range check has already refused it
        try:
            check_grid(image.width, image.height, image.unit, int(scale))
        except ValueError as exc:
            raise UsageError(f"{exc}; choose a smaller --segment-scale") from None
    p = params if params is not None else req.params
    # V and the zenith enter the edges' tests: the colour signature and the plausibility bound on k.
    opts = {"scale": int(scale), "penumbra_margin_px": req.penumbra_margin_px,
            "clip_threshold": req.clip_threshold, "max_clipped_fraction": req.max_clipped_fraction,
            "sky_view": p.sky_view_factor, "sun_zenith_deg": p.zenith_deg}
    if req.band_width_px is not None:
        opts["band_px"] = req.band_width_px
    return opts


#: What the user can do when the frame shows no shadow, or no edge pair survives.
_NO_SHADOW_HINT = ("; give --lit-roi X,Y,W,H and --shadow-roi X,Y,W,H, or photograph sunlit ground "
                   "with a shadow on it")
_NO_PAIRS_HINT = "; give --penumbra-margin smaller or ROIs"
#: Largest robust sd of ln k between the edge pairs of one cast shadow [1].  Why 0.25:
#: 16-px pairs on ground of 15 % texture scatter by about 0.1, on 30 % (gravel) by
#: 0.14 (docs/segmentation.md); a landscape's rocks and slopes by 0.3 and more.
MAX_PAIR_SCATTER_LN_K = 0.25
_NO_CAST_SHADOW_HINT = ("; give --lit-roi X,Y,W,H and --shadow-roi X,Y,W,H (one surface in sun and in "
                        "shade), and --plot FILE.png to see the edges rejected")


def _segment(image, opts: dict):
    """:func:`segment`, with the regions' refusals saying which flags to give instead."""
    try:
        return segment(image, **opts)
    except NoShadowError as exc:
        raise exc.with_hint(_NO_SHADOW_HINT) from exc
    except NoEdgePairsError as exc:
        raise exc.with_hint(_NO_PAIRS_HINT) from exc
    except NoCastShadowError as exc:
        raise exc.with_hint(_NO_CAST_SHADOW_HINT) from exc


def _region_from_pairs(stats, lmean_rgb, camera_to_xyz):
    """RegionStats whose mean is the pair-weighted mean (so lit/shadow is the paired k)."""
    m = np.asarray(camera_to_xyz, dtype=np.float64)
    mean_value = float(m[1] @ lmean_rgb)
    scale = stats.exposure.scale
    return replace(stats, mean_value=mean_value, mean_rgb=tuple(float(v) for v in lmean_rgb),
                   mean_luminance=mean_value * scale,
                   mean_xyz=tuple(float(v) for v in (m @ lmean_rgb) * scale))


def _read(path, req: AutoRequest, *, preload=()):
    """Decode as :func:`sunshade.app.solve.solve` does (tone curve of display input included)."""
    opts = {"preload": preload}
    if req.tone_curve is not None or req.response is not None:
        opts["tone_curve"] = parse_tone_curve(req.tone_curve, response=req.response)
    return read_image(path, max_megapixels=req.max_megapixels, colourspace=req.colourspace, **opts)


def _sun_model(req: AutoRequest, image) -> tuple[SunParams, RunModel]:
    """SunParams and the real-sky run model (sun position from EXIF, tilt ...)."""
    model = prepare_run(req.run, getattr(image, "metadata", None), path=image.path)
    return replace(req.params, **model.sun_params()), model


def _report_model(sol, run: RunRequest, model: RunModel | None) -> None:
    if model is None:
        return

    extra, rows, notes = report_run(run, model, sol.sun, sol.lit, sol.shadow)
    sol.extra.update(extra)
    sol.extra_rows.extend(rows)
    sol.warnings.extend(notes)


def measure_auto(image, request: AutoRequest, *, exposure=None, params=None):
    """Segment one decoded image and infer the sun from its paired bands.

    Parameters
    ----------
    image
        A :class:`sunshade.io.decode.Image`.
    request
        The segmentation options and the run's parameters (:meth:`AutoRequest.from_settings`).
    exposure
        Exposure to normalise with (default: the image's own; it cancels in k).
    params
        :class:`sunshade.app.sun.SunParams`; default from ``request`` and the image's real sky.

    Returns
    -------
    lit, shadow : sunshade.image.regions.RegionStats
        Region statistics of the measured bands, with the pair-weighted means.
    sun : sunshade.app.sun.SunResult
    seg : Segmentation
    pairs : PairedBands
    warnings : list of str
    info : dict
        Bootstrap and texture variances of ln k and the widening applied
        (see :func:`ratio_replicates`), and ``global_means_ratio``: k from the
        plain means of each whole class beyond the margins, for comparison.
    """
    req = request
    warns: list[str] = []
    seg, smp = _segment(image, _segment_options(req, image, params))

    gradient = albedo_trend(seg, smp, image.camera_to_xyz)
    # The lit area's texture covariance needs only the segmentation and the
    # gradient: for a large grid it is computed on a second thread while the
    # pairs, the regions and the bootstrap are computed on this one.
    n_boot = params.bootstrap if params is not None else req.params.bootstrap
    job = (background(lambda: texture_covariance(seg, smp, image.camera_to_xyz, gradient))
           if seg.tile.size >= TWO_THREAD_MIN_CELLS and threads() >= 2 and n_boot > 0 else None)
    try:
        pairs = paired_bands(seg, smp, image.camera_to_xyz, gradient=gradient)
        if pairs.n < 2:
            raise RegionError(f"found a shadow but only {pairs.n} usable edge pair(s) after rejection; "
                              "give ROIs or a larger shadow", path=image.path)
        return _measure_pairs(image, req, seg, smp, pairs, warns, exposure, params,
                              None if job is None else job.result)
    finally:
        if job is not None:
            job.wait()  # never leave it running past a failure (it would take a core)


def _measure_pairs(image, req: AutoRequest, seg, smp, pairs, warns, exposure, params, covariance):
    """The rest of :func:`measure_auto`: regions, bootstrap and the sun, from the pairs."""
    name = Path(seg.path).name
    if pairs.n < 20:
        warns.append(f"{name}: only {pairs.n} edge pairs: the bootstrap interval is "
                     "rough (a longer shadow edge gives a better one)")
    if seg.margins is not None and seg.margins.source == "converged" and not seg.margins.converged:
        warns.append(f"{name}: k did not stop changing as the bands moved away from the edge (margins "
                     f"{seg.margin_px:.0f} / {seg.shadow_margin_px:.0f} px): a very soft penumbra or "
                     "albedo changing with the distance; check --plot, or give --penumbra-margin or ROIs")
    for why in (seg.evidence.weak if seg.evidence is not None else ()):
        warns.append(f"{name}: weak shadow evidence: {why}; the sun is not reported as resolved")
    lr = np.log(pairs.lit_mean / pairs.shadow_mean)
    scatter = MAD_TO_SIGMA * float(median(np.abs(lr - median(lr)))) if lr.size >= 3 else 0.0
    if scatter > MAX_PAIR_SCATTER_LN_K:
        # Agreement along the edge is a test, not a warning: pairs this scattered are not one
        # surface in sun and in shade (a landscape's rocks and slopes, mixed materials).
        others = seg.evidence.why_not() if seg.evidence is not None else ""
        raise NoCastShadowError(
            f"no verified cast shadow found: the {pairs.n} edge pairs of the edges that passed disagree "
            f"(robust sd of their ratios {100 * scatter:.0f} %, one surface in sun and shade gives under "
            f"{100 * MAX_PAIR_SCATTER_LN_K:.0f} %); of the other edge segments, {others}"
            f"{_NO_CAST_SHADOW_HINT}", path=image.path, evidence=seg.evidence, segmentation=seg,
            after_tests=f"their {pairs.n} pairs disagree")
    pairs_disagree = scatter > 0.15
    if pairs_disagree:
        warns.append(f"{name}: the edge pairs disagree (robust sd of their ratios {100 * scatter:.0f} %): "
                     "the edges found are not all the same surface in sun and shade; check --plot; the "
                     "sun is not reported as resolved")
    # measure_samples() sees the band cells with their clipped ones, so its counts
    # and its clipped-fraction rule are those of every other region.
    common = dict(exposure=exposure, max_clipped_fraction=req.max_clipped_fraction)
    if params is None:
        params = _sun_model(req, image)[0]
    rng = np.random.default_rng([params.seed, 4])

    lit0 = measure_samples(image, smp, name="lit", mask=seg.lit_band, where="lit bands", **common)
    sh0 = measure_samples(image, smp, name="shadow", mask=seg.shadow_band, where="shadow bands", **common)
    global_k = _global_ratio(seg, smp, image.camera_to_xyz)
    boot, boot_info = (ratio_replicates(seg, smp, image.camera_to_xyz, pairs, params.bootstrap, rng,
                                        covariance=covariance)
                       if params.bootstrap > 0 else (None, {}))
    boot, boot_info = _with_margin_uncertainty(boot, boot_info, pairs.ratio, seg.margins)
    warns.extend(lit0.warnings)
    warns.extend(sh0.warnings)
    _, _, lrgb, srgb = pairs.weighted_means()
    lit = _region_from_pairs(lit0, lrgb, image.camera_to_xyz)
    shadow = _region_from_pairs(sh0, srgb, image.camera_to_xyz)
    sun = infer(lit, shadow, params, ratio_boot=boot)
    if (seg.evidence is not None and seg.evidence.weak) or pairs_disagree:
        # Weak evidence is no resolved sun, whatever the interval says.
        sun = replace(sun, resolved=False)
    if boot is not None:
        sun = replace(sun, interval_method=(
            f"paired block bootstrap over {pairs.n} edge pairs ({seg.tile_px:g}-px tiles, "
            f"bands from {seg.margin_px:.1f} (lit) / {seg.shadow_margin_px:.1f} (shadow) px to "
            f"{seg.band_px:g} px further from the edge), {params.bootstrap} resamples of whole "
            "pairs, expanded percentile interval, widened x"
            f"{boot_info.get('inflation', 1.0):.2f} to the variance the ground's texture gives k (its "
            "autocovariance over every band cell, within and between pairs) and "
            f"x{boot_info.get('margin_inflation', 1.0):.2f} for what the penumbra "
            "margins leave uncertain (the last step's change of k, the profile's tail)"))
    warns.extend(sun.warnings)
    boot_info = dict(boot_info, global_means_ratio=global_k)
    return lit, shadow, sun, seg, pairs, warns, boot_info


def _with_margin_uncertainty(boot, info: dict, k: float, margins):
    """Replicates widened so their ln k variance also holds the margins' (:attr:`Margins.sd_ln_k`)."""
    sd = margins.sd_ln_k if margins is not None else 0.0
    info = dict(info, margin_sd_ln_k=sd, margin_inflation=1.0)
    if boot is None or boot.size < 2 or not sd > 0:
        return boot, info
    lb = np.log(boot / k)
    v = float(np.var(lb))
    if not v > 0:
        return boot, info
    f = math.sqrt((v + sd * sd) / v)
    info["margin_inflation"] = f
    return k * np.exp(f * lb), info


def _global_ratio(seg, smp, camera_to_xyz) -> float:
    used = ~smp.rejected
    # Y is linear in RGB: the ratio of mean Y is that of Y of the mean RGB.
    y = camera_to_luminance(smp.rgb, np.asarray(camera_to_xyz, dtype=np.float32))

    def mean(mask):
        return float(np.sum(y[mask & used], dtype=np.float64)) / max(int((mask & used).sum()), 1)

    return mean(seg.lit_far) / mean(seg.shadow_far)


def _seg_extra(seg: Segmentation, pairs: PairedBands, global_k: float | None) -> dict:
    return {
        "method": ("Otsu threshold on smoothed log10 luminance; paired edge bands; pair bootstrap "
                   "widened to the variance of the ground's texture covariance"),
        "segment_scale": seg.scale,
        "sample_px": seg.unit // seg.scale,
        "cell_px": seg.unit,
        "threshold_log10_luminance": seg.threshold_log10,
        "class_contrast": seg.contrast,
        "separability": seg.separability,
        "penumbra_width_10_90_px": seg.penumbra_width_px,
        "penumbra_margin_px": seg.margin_px,
        "penumbra_margin_shadow_px": seg.shadow_margin_px,
        "penumbra_margin_source": seg.margin_source,
        "band_px": seg.band_px,
        "tile_px": seg.tile_px,
        "border_px": seg.border_px,
        "pairs": pairs.n,
        "pairs_rejected_outliers": pairs.rejected_outliers,
        "albedo_gradient_per_px": list(pairs.gradient),
        "shadow_fraction": float(seg.shadow.mean()),
        "lit_band_samples": int(seg.lit_band.sum()) * seg.scale ** 2,
        "shadow_band_samples": int(seg.shadow_band.sum()) * seg.scale ** 2,
        "samples_excluded": dict(seg.excluded),
        "penumbra_margins": seg.margins.as_dict() if seg.margins is not None else None,
        "segment_px": seg.segment_px,
        "global_means_ratio": global_k,
    }


def _rows(seg, pairs, global_k, k):
    ex = seg.excluded
    excl = ", ".join(f"{v} {k_.replace('_', ' ')}" for k_, v in ex.items() if v and not k_.startswith("pairs"))
    rows = [
        ("segmentation", f"Otsu on log10 L at {seg.scale}x{seg.scale} samples: threshold "
                         f"{seg.threshold_log10:.3f}, classes x{seg.contrast:.2f} apart, shadow "
                         f"{100 * seg.shadow.mean():.1f} % of the frame"),
        ("penumbra", (f"10-90 % width {seg.penumbra_width_px:.1f} px; " if seg.penumbra_width_px is not None
                      else "") + f"margin {seg.margin_px:.1f} px lit / {seg.shadow_margin_px:.1f} px "
                                 f"shadow ({seg.margin_source}), "
                                 f"bands {seg.band_px:g} px deep"),
        ("shadow evidence", _evidence_row(seg.evidence)),
        ("edge pairs", f"{pairs.n} pairs of {seg.tile_px:g}-px tiles ({pairs.rejected_outliers} outliers, "
                       f"{ex['pairs_dropped_clipped']} clipped dropped)"),
        ("excluded samples", excl or "none"),
    ]
    if global_k is not None and math.isfinite(global_k):
        rows.append(("global means k", f"{global_k:.5g} (paired bands: {k:.5g}; a difference means "
                                       "the albedo varies across the frame)"))
    return rows


def _evidence_row(ev) -> str:
    """One line: the accepted segments, their colour signature against daylight's, the rejected."""
    if ev is None or ev.accepted_group is None:
        return "not verified"
    g = ev.accepted_group
    rej = {k: v for k, v in ev.counts().items() if k != "accepted"}
    tau = "/".join(f"{t:.3f}" for t in g.tau)
    exp = "/".join(f"{t:.3f}" for t in ev.expected_tau)
    return (f"{g.segments.size} edge segments accepted: signature R/G/B {tau} (daylight {exp}), "
            f"penumbra sigma {g.sigma_px:.1f} px, ratio scatter {100 * g.scatter_ln_k:.1f} %; rejected "
            + (", ".join(f"{v} {k.replace('_', ' ')}" for k, v in sorted(rej.items(), key=lambda kv: -kv[1]))
               or "none") + (f"; WEAK: {'; '.join(ev.weak)}" if ev.weak else ""))


def solve_auto(path, settings=None, *, truth: dict | None = None):
    """``sunshade solve IMAGE`` with no ROI: find the regions, measure, infer.

    Parameters
    ----------
    path
        The single image (RAW, EXR, TIFF, JPEG ...).
    settings
        :class:`sunshade.app.config.Settings`; defaults if None.
    truth
        Optional synthetic ``truth.json`` dict to compare with.

    Returns
    -------
    sunshade.app.result.Solution
        With ``extra["segmentation"]`` (threshold, margin, pairs, exclusion
        counts, global-means ratio) and the :class:`Segmentation` in
        ``artifacts["segmentation"]`` for plots and masks.

    Raises
    ------
    RegionError
        No shadow or no lit area large enough, or nothing left to measure.
    """
    st = settings or Settings()
    req = AutoRequest.from_settings(st)
    # Imported while LibRaw unpacks the file.
    img = _read(path, req, preload=("numpy.random", "numpy.fft", "statistics", *LIBRARY_MODULES,
                                   "sunshade.app.sun", "sunshade.physics.skymodel"))
    warns = list(img.warnings)
    falloff = FalloffRun(req.falloff)
    falloff.prepare(img, warns)
    # Before any pixels are measured: a sun below the horizon fails fast.
    params, model = _sun_model(req, img)
    exp = apply_overrides(img.exposure, req.lit_exposure)
    lit, shadow, sun, seg, pairs, w2, boot_info = measure_auto(img, req, exposure=exp, params=params)
    warns.extend(w2)
    global_k = boot_info.pop("global_means_ratio")
    kind, src = img.kind, img.matrix_source
    places = (Place(None, img.sensor_shape, seg.lit_band, seg.unit),
              Place(None, img.sensor_shape, seg.shadow_band, seg.unit))
    falloff_json = falloff.report(lit, shadow, places, (str(img.path), str(img.path)), warns)
    img.release()
    rows = [*_rows(seg, pairs, global_k, sun.ratio_lit_shadow), *report_rows(lit, shadow, falloff_json)]
    if boot_info.get("texture_var_ln_k") is not None:
        rows.append(("interval", f"pair bootstrap sd of ln k {math.sqrt(boot_info['bootstrap_var_ln_k']):.4f}"
                                 f", from the ground's texture covariance {math.sqrt(boot_info['texture_var_ln_k']):.4f}: "
                                 f"widened x{boot_info['inflation']:.2f}"))
    sol = Solution(lit=lit, shadow=shadow, sun=sun, kinds=(kind, kind), matrix_sources=(src, src),
                   warnings=warns, settings=st,
                   extra={"segmentation": dict(_seg_extra(seg, pairs, global_k), **{
                       "interval_" + key: value for key, value in boot_info.items()}),
                          "falloff": falloff_json,
                          "shadow_evidence": seg.evidence.as_dict() if seg.evidence is not None else None},
                   extra_rows=rows)
    _set_artifacts(sol, {"segmentation": seg, "orientation": (img.orientation, img.orientation)})
    _report_model(sol, req.run, model)
    if truth is not None:
        sol.truth = compare_with_truth(sol, truth)
    return sol


def _set_artifacts(sol, value: dict) -> None:
    if hasattr(sol, "artifacts") and isinstance(getattr(sol, "artifacts"), dict):
        sol.artifacts.update(value)
    else:
        sol.artifacts = dict(value)


def _auto_region_mask(image, which: str, req: AutoRequest):
    """The measurable part of one image of a pair: the requested class if a shadow is
    found, otherwise every usable sample away from the border and hot spots.

    Returns the mask, the :class:`Segmentation` (or None), how the region was
    chosen, and the samples (or cells) the mask is on.
    """
    opts = _segment_options(req, image)
    try:
        seg, smp = segment(image, **opts)
        mask = seg.lit_far if which == "lit" else seg.shadow_far
        return mask, seg, f"{which} class of a verified cast shadow's edge", smp
    except RegionError:
        pass
    s = cell_samples(image, opts["scale"], clip_threshold=req.clip_threshold)
    h, w = s.shape
    u = s.unit
    border_px = frame_border_px(image.width, image.height)
    bs = int(math.ceil(border_px / u))
    mask = np.zeros((h, w), dtype=bool)
    mask[bs:h - bs, bs:w - bs] = True
    y = camera_to_luminance(s.rgb, image.camera_to_xyz.astype(np.float32))
    good = ~s.rejected & np.isfinite(y)
    if good.any():
        mask &= ~specular_mask(y, float(median(y[good])))
    return mask, None, "whole frame less border and hot spots (one light in the frame)", s


def solve_auto_pair(lit_path, shadow_path, settings=None, *, truth: dict | None = None):
    """A LIT SHADOW pair with ``--auto-regions``: automatic regions inside each image.

    In the lit image the lit class (or, with no shadow in it, the whole
    usable frame) is measured; in the shadow image the shadow class (or the
    whole usable frame).  Border, hot spots, clipped and floor samples are
    excluded in both.  The two regions are in different frames, so the
    bootstrap resamples their blocks independently.

    Returns
    -------
    sunshade.app.result.Solution
    """
    st = settings or Settings()
    req = AutoRequest.from_settings(st)
    warns: list[str] = []
    common = dict(max_clipped_fraction=req.max_clipped_fraction)
    falloff = FalloffRun(req.falloff)
    img = _read(lit_path, req)
    warns.extend(img.warnings)
    falloff.prepare(img, warns)
    params, model = _sun_model(req, img)
    lit_exp = apply_overrides(img.exposure, req.lit_exposure)
    mask, seg_l, how_l, smp = _auto_region_mask(img, "lit", req)
    lit_pre = measure_samples(img, smp, name="lit", mask=mask, exposure=lit_exp, where=how_l, **common)
    place_l = Place(None, img.sensor_shape, mask, smp.unit)
    del smp
    kinds0, src0, lit_p, orient0 = img.kind, img.matrix_source, img.path, img.orientation
    img.release()
    img2 = _read(shadow_path, req)
    warns.extend(img2.warnings)
    falloff.prepare(img2, warns)
    sh_exp = apply_overrides(img2.exposure, req.shadow_exposure)
    lit_exp2, sh_exp2 = reconcile_exposures(lit_exp, sh_exp, lit_p, img2.path, warns)
    mask2, seg_s, how_s, smp2 = _auto_region_mask(img2, "shadow", req)
    shadow = measure_samples(img2, smp2, name="shadow", mask=mask2, exposure=sh_exp2, where=how_s, **common)
    place_s = Place(None, img2.sensor_shape, mask2, smp2.unit)
    del smp2
    kinds1, src1 = img2.kind, img2.matrix_source
    img2.release()
    lit = replace(lit_pre, exposure=lit_exp2, mean_luminance=lit_pre.mean_value * lit_exp2.scale,
                  mean_xyz=tuple(v / lit_exp.scale * lit_exp2.scale for v in lit_pre.mean_xyz))
    warns.extend(lit.warnings)
    warns.extend(shadow.warnings)
    if kinds0 != kinds1:
        warns.append(f"the lit image is {kinds0} and the shadow image {kinds1}: their units differ "
                     "unless both were calibrated alike")
    falloff_json = falloff.report(lit, shadow, (place_l, place_s), (str(lit_p), str(img2.path)), warns)
    sun = infer(lit, shadow, params)
    warns.extend(sun.warnings)
    sol = Solution(lit=lit, shadow=shadow, sun=sun, kinds=(kinds0, kinds1), matrix_sources=(src0, src1),
                   warnings=warns, settings=st,
                   extra={"auto_regions": {"lit": how_l, "shadow": how_s}, "falloff": falloff_json},
                   extra_rows=[("auto regions", f"lit image: {how_l}; shadow image: {how_s}"),
                               *report_rows(lit, shadow, falloff_json)])
    _set_artifacts(sol, {"pair_masks": (mask, mask2), "pair_segmentations": (seg_l, seg_s),
                         "orientation": (orient0, img2.orientation)})
    _report_model(sol, req.run, model)
    if truth is not None:
        sol.truth = compare_with_truth(sol, truth)
    return sol
