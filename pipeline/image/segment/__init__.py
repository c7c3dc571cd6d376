"""Automatic lit and shadow regions in one photo, on a grid of cells (docs/segmentation.md).

:func:`sunshade.image.segment.core.segment` runs nine steps, each a function
returning a small frozen dataclass that the next steps read:

1. **classes** (:func:`~sunshade.image.segment.classes.log_luminance` →
   :class:`~sunshade.image.segment.classes.LogLuminance`): CIE Y of each
   cell, the usable cells, unusable ones filled, Gaussian smoothing in
   linear units, log10, the frame border, Otsu's threshold, histogram and
   separability;
2. **cleaning** (:func:`~sunshade.image.segment.classes.clean_classes` →
   :class:`~sunshade.image.segment.classes.Classes`): opening and closing,
   small objects and holes, the specks cleaning changed, class medians and
   contrast;
3. **the split check** (:func:`~sunshade.image.segment.classes.check_split`):
   refuse a frame that looks all lit, all shadow, or has no valley;
4. **ground** (:func:`~sunshade.image.segment.ground.find_ground` →
   :class:`~sunshade.image.segment.ground.Ground`): the sky and the outside
   of a fisheye's image circle taken out;
5. **edge cells and profiles** (:func:`~sunshade.image.segment.profiles.edge_cells`,
   :func:`~sunshade.image.segment.profiles.binned_sums`,
   :func:`~sunshade.image.segment.profiles.fit_profiles`): the cells near
   the edge keyed by tile, side and distance, summed per edge segment, each
   segment's erf profile fitted;
6. **verification** (:func:`~sunshade.image.segment.evidence.verify_edges` →
   :class:`~sunshade.image.segment.evidence.ShadowEvidence`): each segment
   tested as a cast shadow on one surface (colour signature, penumbra,
   agreement, plausibility, ground); none passes:
   :class:`~sunshade.image.segment.evidence.NoCastShadowError`;
7. **margins** (:func:`~sunshade.image.segment.margins.converged_margins` →
   :class:`~sunshade.image.segment.margins.Margins`): per segment, moved
   outward until k stops changing, with the uncertainty they leave;
8. **pairs** (:func:`~sunshade.image.segment.pairs.paired_tiles` →
   :class:`~sunshade.image.segment.pairs.Pairs`): band cells of the
   accepted segments by edge tile, clipped and one-sided pairs dropped;
9. **exclusions** (:func:`~sunshade.image.segment.exclusions.excluded_counts`):
   the excluded samples by reason.

Modules, in import order (each imports only those above it):

``edges``
    Edge primitives: disc footprints and the bounded distance transform.
``classes``
    Steps 1–3.
``ground``
    Step 4.
``profiles``
    Step 5.
``margins``
    The distances and step 7.
``evidence``
    Step 6, and the ROI mode's checks (a bimodal region, a pair's colour signature).
``pairs``
    Step 8.
``exclusions``
    The frame border and the specular factor (shared with the whole-frame
    fallback region of :mod:`sunshade.app.auto`), and step 9.
``core``
    :class:`~sunshade.image.segment.core.Segmentation` and
    :func:`~sunshade.image.segment.core.segment`.
``bands``
    What is measured on a segmentation: per-pair band means with the albedo
    plane divided out, outlier pairs dropped, blocks of pairs.
``stats``
    The interval: the pair bootstrap and the variance of texture correlated
    between pairs.

The robust median and the MAD → σ factor they use live in
:mod:`sunshade.image.robust`.
"""
