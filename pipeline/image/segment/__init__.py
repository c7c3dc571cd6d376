"""Automatic lit and shadow regions in one photo, on a grid of cells (docs/segmentation.md).

:func:`sunshade.image.segment.core.segment` runs six steps, each a function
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
4. **margins** (:func:`~sunshade.image.segment.margins.edge_margins` →
   :class:`~sunshade.image.segment.margins.Margins` and
   :class:`~sunshade.image.segment.margins.Distances`): bounded distance
   transforms, the edge profile widened until its 10–90 % crossings fit (or
   the flag's margin), the band shortened for a thin shadow;
5. **pairs** (:func:`~sunshade.image.segment.pairs.paired_tiles` →
   :class:`~sunshade.image.segment.pairs.Pairs`): band cells keyed by the
   tile of their nearest edge point, clipped and one-sided pairs dropped,
   dense pair ids and tile centres;
6. **exclusions** (:func:`~sunshade.image.segment.exclusions.excluded_counts`):
   the excluded samples by reason.

Modules, in import order (each imports only those above it):

``edges``
    Edge primitives: disc footprints, the bounded distance transform, the
    edge profile, its 10–90 % crossings and the disc-penumbra margins.
``classes``
    Steps 1–3.
``margins``
    Step 4.
``pairs``
    Step 5.
``exclusions``
    The frame border and the specular factor (shared with the whole-frame
    fallback region of :mod:`sunshade.app.auto`), and step 6.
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
