"""Image: what a decoded frame's pixels say, in the CFA domain, without a demosaic.

Colorimetry (camera RGB → XYZ, luminance), exposure normalisation, the
sample grid and its rejection masks, exact integer block sums, region
statistics, the numpy image primitives, and the automatic segmentation into
lit and shadowed ground (:mod:`sunshade.image.segment`).
"""
