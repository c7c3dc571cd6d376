"""Helpers of the segmentation tests: segment a frame and pair its bands; Ω from k and a truth."""

from __future__ import annotations

import numpy as np

from sunshade.image.segment.bands import paired_bands
from sunshade.image.segment.core import segment


def omega_from_k(k, truth):
    """Ω = (k V − 1) π / (ρ cos θz) with the truth's V, ρ and θz."""
    return (k * truth["sky_view_factor"] - 1) * np.pi / (
        truth["sun_sky_luminance_ratio"] * np.cos(np.deg2rad(truth["sun_zenith_deg"])))


def segment_pairs(img, **opts):
    """(segmentation, samples, paired bands) of a decoded image."""
    seg, smp = segment(img, **opts)
    return seg, smp, paired_bands(seg, smp, img.camera_to_xyz)
